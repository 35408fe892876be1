"""The C peer of the real-time benchmark (benchmarks/c_reference/rt_peer.c) builds, speaks
famsim's wire protocol and writes what the benchmark reads. No timing is asserted: the runs
are short and at normal priority; only what must hold on any machine (the order of each
turn's times, the counts, the protocol) is checked. Skipped without a C compiler."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks" / "c_reference"))

import rt_peer as peer  # noqa: E402

from famsim.hardware import protocol as wire  # noqa: E402
from famsim.hardware.stand import HardwareStand  # noqa: E402

pytestmark = pytest.mark.skipif(peer.compiler() is None, reason="no C compiler (cc, gcc or clang)")


@pytest.fixture(scope="module")
def program(tmp_path_factory) -> Path:
    return peer.build(tmp_path_factory.mktemp("rt-peer"))


def _stand(program: Path, seconds: float) -> tuple[subprocess.Popen, int]:
    server = subprocess.Popen(
        [str(program), "stand", "--port", "0", "--duration", str(seconds), "--command-timeout", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return server, peer.serving_port(server.stdout.readline())


def test_the_c_loop_against_the_c_stand_writes_turns_famsims_timing_summary_reads(program, tmp_path):
    server, port = _stand(program, 2.0)
    out = tmp_path / "turns.bin"
    done = subprocess.run(
        [str(program), "host", "--port", str(port), "--samples", "200", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    stand_out, _ = server.communicate(timeout=30)
    assert done.returncode == 0, done.stderr
    summary = peer.last_json_line(done.stdout)
    assert summary["newest"] >= 200 and not summary["realtime_priority"]
    times = peer.read_host_times(out)
    assert times["wake"].shape[0] == summary["turns"] > 100  # a stall may bring several samples in one turn
    # each turn: woken at or after its deadline (it spins to it), then the measurement, then the command
    assert np.all(times["wake"][1:] >= times["deadline"][1:])
    assert np.all(times["ready"] >= times["wake"]) and np.all(times["sent"] >= times["ready"])
    assert np.all(np.diff(times["deadline"][1:]) >= 1_000_000)  # absolute deadlines, moved only later
    timing = peer.host_timing(out, 1e-3, summary)
    assert timing["samples"] == summary["turns"]
    assert timing["measurements_missing"] == int(np.count_nonzero(~times["fresh"]))
    assert 0 <= timing["missed_deadlines"] <= timing["samples"]
    stand = peer.last_json_line(stand_out)
    assert stand["vented"] and stand["samples"] >= 200  # the loop's stop vents the stand


def test_the_c_stand_speaks_famsims_protocol(program):
    """famsim's own HardwareStand reads the C stand's measurements, and the C stand holds and
    reports the commands it is sent (what lets the benchmark pair either end with famsim's)."""
    server, port = _stand(program, 2.0)
    stand = HardwareStand(f"udp://127.0.0.1:{port}", 1e-3, samples=100)
    try:
        first = stand.reset()
        assert stand.latest.sequence == 0 and first.position > 0.0
        for _ in range(20):
            stand.step(1.5)
        latest = stand.latest
        assert latest.sequence >= 10 and latest.status & wire.STATUS_ENABLED
        assert latest.held[0] == 1.5 and latest.command_sequence > 0
    finally:
        stand.vent(stop=True)
        stand.close()
    summary = peer.last_json_line(server.communicate(timeout=30)[0])
    assert summary["vented"]


def test_the_idle_loop_reports_every_turn(program):
    done = subprocess.run(
        [str(program), "idle", "--duration", "0.2"], capture_output=True, text=True, timeout=30, check=True
    )
    summary = peer.last_json_line(done.stdout)
    assert summary["turns"] == 200
    assert 0 <= summary["wakeups_over_1ms"] <= summary["wakeups_over_threshold"] <= 200
    assert summary["latency_p50_s"] <= summary["latency_p99_s"] <= summary["latency_max_s"] + 1e-6
