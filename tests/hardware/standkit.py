"""Helpers of the stand tests: a shortened PAM case study 1 file, simulators on loopback
(``famsim stand serve`` subprocesses, started together: each takes seconds to import) and
in-process runs of ``famsim stand run``."""

from __future__ import annotations

import contextlib
import json
import select
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from famsim.experiments.spec import builtin_path
from famsim.hardware import protocol as wire
from famsim.hardware.serve import ServeSettings, StandSimulator

SHORT_TRAJECTORY = """[[trajectories]]
name = "short"
label = "square-like, 1 s transitions, 0.25 s rests"
kind = "square-like"
offset = "11.8 mm"
amplitude = "5.4 mm"
transition_time = "1 s"
rest_time = "0.25 s"
cycles = 1
"""


# A host whose watchdog waits 1 s, for runs whose test is not the watchdog (the comparisons
# against a --lockstep stand, the limit breaches, the injected fault): this VM stalls for up to
# 90 ms even when quiet, which would stop them for the wrong reason (the watchdog's own test
# keeps the file's 20 samples). Their stands get a --command-timeout of 2 s for the same reason.
PATIENT = "[safety]\nwatchdog_samples = 1000\nstale_samples = 1000\n"


def short_experiment(folder: Path, safety: str = "", name: str = "short.toml") -> Path:
    """PAM case study 1 (its stand, sensors, estimator, qSMC with its seed gains and tuning)
    on one 2.75 s trajectory, with an optional ``[safety]`` table."""
    text = builtin_path("pam-case-study-1").read_text(encoding="utf-8")
    head = text.split("[[trajectories]]")[0].replace('tune_on = "square"', 'tune_on = "short"')
    laws = text.split("[[laws]]")
    qsmc = next(block for block in laws if block.strip().startswith('name = "qsmc"'))
    qsmc = qsmc.split("[[reported]]")[0].split("[[claims]]")[0]
    path = folder / name
    path.write_text(head + (safety + "\n" if safety else "") + SHORT_TRAJECTORY + "\n[[laws]]" + qsmc)
    return path


def famsim_command(*argv: str) -> list[str]:
    return [sys.executable, "-m", "famsim.cli", *argv]


@dataclass
class Server:
    """A ``famsim stand serve`` subprocess on 127.0.0.1:port."""

    process: subprocess.Popen
    port: int

    @property
    def device(self) -> str:
        return f"udp://127.0.0.1:{self.port}"

    def summary(self, timeout: float = 60.0) -> dict:
        """The session's summary (the last line it prints), once it has ended."""
        out, err = self.process.communicate(timeout=timeout)
        assert self.process.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])


def start_servers(experiment: Path, options: dict[str, list[str]]) -> dict[str, Server]:
    """One simulator per entry, started at once, each waiting up to 15 minutes for a host (the first runs compile and tune, and a loaded machine on a cold cache took over two)."""
    processes = {
        name: subprocess.Popen(
            famsim_command(
                "stand",
                "serve",
                str(experiment),
                "--port",
                "0",
                "--idle-timeout",
                "900 s",
                "--duration",
                "10 s",
                *extra,
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, extra in options.items()
    }
    servers = {}
    for name, process in processes.items():
        line = process.stdout.readline()
        assert "serving" in line, process.stderr.read() if process.poll() is not None else line
        servers[name] = Server(process, int(line.strip().rsplit(":", 1)[1]))
    return servers


def stop_servers(servers: dict[str, Server]) -> None:
    for server in servers.values():
        if server.process.poll() is None:
            server.process.kill()
            server.process.communicate()


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The short experiment file the stand tests run (a module's own copy). Defined here and
    imported by the test modules, not in a conftest.py: a second conftest module would shadow
    tests/conftest.py, which other test modules import helpers from by name."""
    return short_experiment(tmp_path_factory.mktemp("stand"))


@contextlib.contextmanager
def served_in_a_thread(settings: ServeSettings) -> Iterator[tuple[socket.socket, threading.Thread, dict]]:
    """A simulator serving one session in a thread of the test, and a bare UDP socket on
    127.0.0.1 connected to it, for tests that speak the wire by hand: (host socket, the
    simulator's thread, its summary, filled when the session ends)."""
    simulator = StandSimulator(settings)
    summary: dict = {}
    thread = threading.Thread(target=lambda: summary.update(simulator.serve()), daemon=True)
    thread.start()
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        host.bind(("127.0.0.1", 0))
        host.connect(("127.0.0.1", simulator.port))
        yield host, thread, summary
    finally:
        host.close()
        simulator.close()


def next_measurement(host: socket.socket, timeout: float = 5.0) -> wire.MeasurementPacket | None:
    """The next measurement datagram on ``host``, or None when none comes within ``timeout`` [s]."""
    readable, _, _ = select.select([host], [], [], timeout)
    return wire.unpack_measurement(host.recv(2048)) if readable else None
