"""``famsim reproduce``'s orchestration: the side processes and the kept work estimate.

The reproduction itself takes a minute and is not run here; these check the pieces its
speed rests on: a job sent to a side process runs there and comes back with its warnings, a
side process that dies or cannot start costs nothing but the time (its jobs run here), Ctrl-C
is the reproduction's alone and stops its side jobs, and the estimate kept beside the compile
cache is read back, recomputed when unreadable and kept per choice."""

from __future__ import annotations

import os
import signal

import pytest

from conftest import wait_for_file
from famsim import reproduce


def test_side_jobs_run_in_another_process_pass_on_warnings_and_run_here_when_it_dies(capfd):
    from famsim.cli import warn

    side = reproduce._SideWork(processes=1)  # one process started for both halves (seconds)
    try:
        pid = side.submit(os.getpid).result()
        warned = side.submit(warn, ["a side job's warning"])
        value = side.submit(reproduce._mm, 0.0123).result()
        assert warned.result() is None
        assert pid != os.getpid()
        assert value == "12.300"
        assert "famsim: warning: a side job's warning" in capfd.readouterr().err
        os.kill(pid, signal.SIGKILL)
        # whether the pool has noticed yet (the job's future breaks) or not (the submission
        # fails), the job runs in this process
        assert side.submit(os.getpid).result() == os.getpid()
        assert side.submit(reproduce._mm, 0.001).result() == "1.000"
    finally:
        side.close()


@pytest.fixture
def counted_estimate(monkeypatch, tmp_path):
    """reproduce_steps on an empty cache folder, the estimate itself replaced by a counter."""
    monkeypatch.setenv("FAMSIM_CACHE_DIR", str(tmp_path))
    calls = []

    def estimate(chosen):
        calls.append(chosen)
        return 1000.0 * len(calls)

    monkeypatch.setattr(reproduce, "_work_steps", estimate)
    return calls


def test_the_work_estimate_is_computed_once_and_read_back(counted_estimate):
    assert reproduce.reproduce_steps(None) == 1000.0
    assert reproduce.reproduce_steps(None) == 1000.0
    assert counted_estimate == [None]
    # another choice of experiments is another estimate, kept beside the first
    assert reproduce.reproduce_steps(["pam-case-study-2"]) == 2000.0
    assert reproduce.reproduce_steps(None) == 1000.0
    assert reproduce.reproduce_steps(["pam-case-study-2"]) == 2000.0
    assert counted_estimate == [None, ["pam-case-study-2"]]


def test_an_unreadable_kept_estimate_is_recomputed(counted_estimate):
    from famsim._jit import cache_folder

    reproduce.reproduce_steps(None)
    kept = os.path.join(cache_folder(), "reproduce-steps.json")
    with open(kept, "w") as file:
        file.write("{not json")
    assert reproduce.reproduce_steps(None) == 2000.0
    assert reproduce.reproduce_steps(None) == 2000.0
    assert len(counted_estimate) == 2


def test_the_kept_estimate_is_keyed_on_the_data_files(counted_estimate, monkeypatch):
    reproduce.reproduce_steps(None)
    monkeypatch.setattr(reproduce, "_data_digest", lambda: "an edited experiment file")
    assert reproduce.reproduce_steps(None) == 2000.0
    assert len(counted_estimate) == 2


def test_warmup_refuses_a_number_of_processes_below_one(capsys):
    from famsim.cli import main

    assert main(["warmup", "--processes", "0"]) == 2
    error = capsys.readouterr().err
    assert "--processes" in error and "0" in error and "1 or more" in error
    assert "Traceback" not in error


def _held_job(folder: str, name: str) -> str:
    """A side job that runs until ``folder/release`` appears (at most 20 s), noting that it
    started and, however it ends, that it unwound."""
    import time

    marks = os.path.join(folder, name)
    open(marks + ".started", "w").close()
    try:
        for _ in range(2000):
            if os.path.exists(os.path.join(folder, "release")):
                break
            time.sleep(0.01)
    finally:
        open(marks + ".unwound", "w").close()
    return name


def _queued_job(folder: str) -> None:
    open(os.path.join(folder, "queued.ran"), "w").close()


@pytest.fixture
def forked(monkeypatch):
    """Side processes forked (the jobs here are this module's functions, which a spawned
    process would have to import again)."""
    if not os.name == "posix":
        pytest.skip("forked side processes are Linux's")
    monkeypatch.setattr(reproduce, "_start_method", lambda: "fork")


def test_an_interrupted_reproduction_stops_its_side_jobs_and_runs_none_queued(tmp_path, forked, monkeypatch):
    """Ctrl-C (or a failure) in the reproduction stops the side processes' jobs (each unwinds
    first: a file it was writing leaves no temporary file) and drops the queued ones; before,
    the interrupted process waited for the running jobs to end and the side processes then
    ran every job already queued, writing into the output folder after the interruption."""
    folder = str(tmp_path)

    def interrupted(out, experiments, joint_names, side):
        jobs = [side.submit(_held_job, folder, f"held{i}") for i in range(reproduce.SIDE_PROCESSES)]
        side.submit(_queued_job, folder)  # queued behind the held ones
        for i in range(len(jobs)):
            wait_for_file(os.path.join(folder, f"held{i}.started"))
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce, "_reproduce", interrupted)
    with pytest.raises(KeyboardInterrupt):
        reproduce.reproduce(tmp_path / "out", [])
    for i in range(reproduce.SIDE_PROCESSES):
        assert os.path.exists(os.path.join(folder, f"held{i}.unwound"))  # stopped, and unwound
    assert not os.path.exists(os.path.join(folder, "release"))  # (nothing released them)
    assert not os.path.exists(os.path.join(folder, "queued.ran"))


def test_ctrl_c_is_left_to_the_reproduction_not_its_waiting_side_process(forked, capfd):
    """The terminal sends Ctrl-C to every process of the group: a side process waiting for
    a job died of it with a traceback on the terminal (and its next job ran here)."""
    side = reproduce._SideWork(processes=1)
    try:
        pid = side.submit(os.getpid).result()
        os.kill(pid, signal.SIGINT)
        assert side.submit(os.getpid).result() == pid  # the same side process, still there
    finally:
        side.close()
    assert "Traceback" not in capfd.readouterr().err


def test_no_choice_of_experiments_passes_for_another(counted_estimate):
    """The kept estimate's key names the choice exactly: ["*"] is not every experiment, and
    ["a", "b"] is not ["a,b"] (a choice joined by commas was both)."""
    assert reproduce.reproduce_steps(None) == 1000.0
    assert reproduce.reproduce_steps(["*"]) == 2000.0
    assert reproduce.reproduce_steps(["a", "b"]) == 3000.0
    assert reproduce.reproduce_steps(["a,b"]) == 4000.0
    assert reproduce.reproduce_steps(None) == 1000.0


def test_side_processes_that_cannot_start_leave_their_jobs_here(forked, monkeypatch):
    """A fork the system refuses (memory, a process limit) raised OSError out of the
    reproduction (a "file" error, exit 2); the jobs run here instead, as the docstring says."""
    import errno

    def refused():
        raise OSError(errno.ENOMEM, "Cannot allocate memory")

    side = reproduce._SideWork(processes=2)
    monkeypatch.setattr(os, "fork", refused)
    try:
        jobs = [side.submit(os.getpid), side.submit(reproduce._mm, 0.002)]
        assert jobs[0].result() == os.getpid() and jobs[1].result() == "2.000"
    finally:
        side.close()


def _warns_then_fails(message: str) -> None:
    from famsim.cli import warn

    warn([message])
    raise ValueError("the job's own error")


def test_a_failing_side_job_passes_on_its_warnings_and_its_error(forked, capfd):
    side = reproduce._SideWork(processes=1)
    try:
        job = side.submit(_warns_then_fails, "what led to the failure")
        with pytest.raises(ValueError, match="the job's own error"):
            job.result()
    finally:
        side.close()
    assert "famsim: warning: what led to the failure" in capfd.readouterr().err


SETTLED_CHECK = r"""
import ctypes, gc, json, sys
import numpy as np
from famsim import reproduce

class MallInfo2(ctypes.Structure):  # glibc >= 2.33
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]

libc = ctypes.CDLL(None)
try:
    libc.mallinfo2.restype = MallInfo2
except AttributeError:
    print("no mallinfo2"); sys.exit(0)

def mapped_alone(megabytes):
    # blocks mapped from the system on their own for a record of that size, while it is alive
    earlier = libc.mallinfo2().hblks
    record = np.ones(megabytes * 131072)
    count = libc.mallinfo2().hblks - earlier
    del record
    return count

before = mapped_alone(48)
reproduce._settle_process()
after = [mapped_alone(megabytes) for megabytes in (5, 48, 5)]
print(json.dumps({"before": before, "after": after, "threshold": gc.get_threshold()[0],
                  "frozen": gc.get_freeze_count()}))
"""


@pytest.mark.skipif(not os.uname().sysname == "Linux", reason="glibc's mallopt and mallinfo2 (Linux)")
def test_a_settled_process_keeps_records_on_its_heap_and_collects_less_often():
    import json
    import subprocess
    import sys

    # in a process of its own: the settings stay for the life of the process that takes them
    done = subprocess.run([sys.executable, "-c", SETTLED_CHECK], capture_output=True, text=True, check=True)
    if done.stdout.startswith("no mallinfo2"):
        pytest.skip("this C library has no mallinfo2")
    found = json.loads(done.stdout)
    # by default a 48 MB block is mapped on its own; settled, records below 64 MiB come from the heap
    assert found["before"] >= 1
    assert found["after"] == [0, 0, 0]
    assert found["threshold"] == reproduce.YOUNG_OBJECTS_PER_COLLECTION
    assert found["frozen"] > 0
