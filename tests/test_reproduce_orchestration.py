"""``famsim reproduce``'s orchestration: the side processes and the kept work estimate.

The reproduction itself takes a minute and is not run here; these check the pieces its
speed rests on: a job sent to a side process runs there and comes back with its warnings, a
side process that dies costs nothing but the time (its jobs run here), and the estimate kept
beside the compile cache is read back, recomputed when unreadable and kept per choice."""

from __future__ import annotations

import os
import signal

import pytest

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
