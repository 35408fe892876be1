"""Build and read ``rt_peer.c``: the plain C peer of famsim's real-time loop and stand.

``benchmarks/bench_realtime.py`` runs it beside ``famsim stand run`` / ``famsim stand serve``
in the same run (what this machine allows a program at best); ``tests/hardware/test_rt_peer.py``
checks that it builds and that its output parses. The host's turns are read back as the four
time arrays famsim's loop records, so that :func:`famsim.hardware.realtime.timing_summary`
judges both with the same definitions.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parent / "rt_peer.c"


def compiler() -> str | None:
    """The system's C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``), or None."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def build(folder: Path, cc: str | None = None) -> Path:
    """Compile ``rt_peer.c`` into ``folder``; the program's path (RuntimeError without a compiler
    or when the compiler refuses, with its message)."""
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install cc/gcc/clang)")
    program = Path(folder) / "rt_peer"
    done = subprocess.run(
        [cc, "-O2", "-Wall", "-o", str(program), str(SOURCE)], capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise RuntimeError(f"{cc} could not build {SOURCE.name}: {done.stderr.strip()}")
    return program


def last_json_line(text: str) -> dict:
    """The JSON summary a mode prints last."""
    lines = [line for line in text.strip().splitlines() if line.startswith("{")]
    if not lines:
        raise ValueError(f"rt_peer printed no JSON summary: {text!r}")
    return json.loads(lines[-1])


def serving_port(line: str) -> int:
    """The port of a stand's first line (``... udp://127.0.0.1:PORT``), famsim's or the peer's."""
    if "udp://127.0.0.1:" not in line:
        raise ValueError(f"not a stand's serving line: {line!r}")
    return int(line.strip().rsplit(":", 1)[1])


def read_host_times(path: Path) -> dict[str, np.ndarray]:
    """The host's turns: ``wake``, ``deadline``, ``ready``, ``sent`` [ns] and ``fresh`` (bool),
    from the file ``rt_peer host --out`` writes (a count, then five int64 arrays)."""
    raw = np.fromfile(path, dtype="<i8")
    if raw.size < 1:
        raise ValueError(f"{path}: empty")
    count = int(raw[0])
    if raw.size != 1 + 5 * count:
        raise ValueError(f"{path}: {raw.size - 1} values where 5 x {count} were announced")
    arrays = raw[1:].reshape(5, count)
    return {
        "wake": arrays[0],
        "deadline": arrays[1],
        "ready": arrays[2],
        "sent": arrays[3],
        "fresh": arrays[4].astype(bool),
    }


def host_timing(path: Path, sample_period: float, summary: dict) -> dict:
    """timing.json's entries of a peer host's run, by famsim's own :func:`timing_summary`."""
    from famsim.hardware.realtime import Scheduling, timing_summary

    times = read_host_times(path)
    scheduling = Scheduling(
        summary.get("pinned_cpu") if summary.get("pinned_cpu", -1) >= 0 else None,
        bool(summary.get("realtime_priority")),
        [],
    )
    timing = timing_summary(
        times["wake"], times["deadline"], times["ready"], times["sent"], sample_period, scheduling
    )
    timing["measurements_missing"] = int(np.count_nonzero(~times["fresh"]))
    timing["deadlines_moved_to_the_stand_clock"] = int(summary.get("resynchronized", 0))
    return timing
