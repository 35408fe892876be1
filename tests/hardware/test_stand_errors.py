"""What ``famsim stand run`` says when the stand cannot be used: one line, exit 2, no
traceback, nothing run. The stands here are sockets of the test on 127.0.0.1."""

from __future__ import annotations

import socket
import threading
from pathlib import Path

import pytest
import standkit

from famsim.cli import main
from famsim.hardware import protocol as wire

experiment = (
    standkit.experiment
)  # the short experiment file, a fixture (standkit.py says why not conftest.py)


def stand_run(capsys, experiment: Path, device: str, out: Path, *options: str) -> tuple[int, str]:
    code = main(
        ["stand", "run", str(experiment), "--device", device, "--out", str(out), "--gains", "seed", *options]
    )
    captured = capsys.readouterr()
    return code, captured.err


def one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("famsim: error")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(
    ("device", "message"),
    [
        ("tcp://127.0.0.1:9870", "famsim speaks to a stand over UDP"),
        ("udp://10.0.0.7:9870", "10.0.0.7 is not a loopback address"),
        ("udp://stand.local:9870", "is not an IP address"),
        ("udp://127.0.0.1:port", "the port must be a number"),
        ("udp://127.0.0.1", "give the stand's address and port"),
    ],
)
def test_a_bad_device_address_is_refused(capsys, experiment, tmp_path, device, message):
    code, err = stand_run(capsys, experiment, device, tmp_path / "out")
    assert code == 2
    assert message in one_error_line(err)
    assert not (tmp_path / "out").exists()


class FakeStand:
    """A socket on 127.0.0.1 that answers each datagram with ``reply`` (None: never answers)."""

    def __init__(self, reply: bytes | None) -> None:
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))
        self.socket.settimeout(0.05)
        self.reply = reply
        self.received: list[bytes] = []
        self.running = True
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @property
    def device(self) -> str:
        return f"udp://127.0.0.1:{self.socket.getsockname()[1]}"

    def _serve(self) -> None:
        while self.running:
            try:
                data, address = self.socket.recvfrom(2048)
            except (TimeoutError, OSError):
                continue
            self.received.append(data)
            if self.reply is not None:
                self.socket.sendto(self.reply, address)

    def close(self) -> None:
        self.running = False
        self.thread.join()
        self.socket.close()


GOOD = wire.MeasurementPacket(0, 0, 0, 1, 0, 0, 0.0064, (47e3, 0.0), (0.0, 0.0), (0.0, 0.0)).pack()


@pytest.mark.parametrize(
    ("reply", "message"),
    [
        (None, "did not answer within 0.3 s"),
        (
            GOOD[:2] + b"\x02" + GOOD[3:],
            "protocol version mismatch: the datagram is version 2, famsim speaks version 1",
        ),
        (b"$GPGGA,123519,4807.038,N", "malformed datagram (24 bytes"),
        (GOOD[:-8], "a measurement of version 1 is 80 bytes, this one is 72"),
    ],
)
def test_a_stand_that_does_not_speak_famsim_is_refused(capsys, experiment, tmp_path, reply, message):
    stand = FakeStand(reply)
    try:
        code, err = stand_run(capsys, experiment, stand.device, tmp_path / "out", "--answer-timeout", "0.3 s")
    finally:
        stand.close()
    assert code == 2
    assert message in one_error_line(err)
    # what the stand received was famsim's hello: a command of sequence 0, no flags
    hello = wire.unpack_command(stand.received[0])
    assert (hello.sequence, hello.flags) == (0, 0)


def test_nothing_listening_is_said(capsys, experiment, tmp_path):
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nobody on it now: loopback answers with port unreachable
    code, err = stand_run(
        capsys, experiment, f"udp://127.0.0.1:{port}", tmp_path / "out", "--answer-timeout", "0.3 s"
    )
    assert code == 2
    assert "nothing listens on that port" in one_error_line(err)


def test_a_bad_safety_table_is_refused_before_the_stand_is_touched(capsys, tmp_path):
    from standkit import short_experiment

    path = short_experiment(tmp_path, '[safety]\npressure_max = "6 m"\n')
    stand = FakeStand(None)
    try:
        code, err = stand_run(capsys, path, stand.device, tmp_path / "out")
    finally:
        stand.close()
    assert code == 2 and "safety.pressure_max" in one_error_line(err)
    assert stand.received == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--fault", 'kind = "stuck-brake", start = "1 s"'], "is not a fault kind"),
        (["--fault", "kind = stuck"], "is not a TOML inline table"),
        (["--loss", "1.5"], "--loss (1.5) must be a probability"),
        (["--silence", "1 s"], "must be START,LENGTH"),
        (["--port", "70000"], "--port (70000)"),
        (["--latency", "5 mV"], "--latency"),
    ],
)
def test_serve_refuses_bad_options_in_one_line(capsys, experiment, argv, message):
    options = ["--port", "0", *argv] if "--port" not in argv else argv
    code = main(["stand", "serve", str(experiment), *options])
    err = capsys.readouterr().err
    assert code == 2
    assert message in one_error_line(err)


def test_serve_refuses_a_joint_rig(capsys):
    code = main(["stand", "serve", "joint-pam-23mm", "--port", "0"])
    assert code == 2
    assert "is a joint rig" in one_error_line(capsys.readouterr().err)
