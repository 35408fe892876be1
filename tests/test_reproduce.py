"""``famsim reproduce``'s schedule: each experiment's run on the calibrated stand goes to the
side processes as soon as that experiment is done (it needs nothing else), ahead of the side
jobs waiting; a job is sent only when a side process is free, so that this process can run
the ones still waiting once its own work is done."""

from __future__ import annotations

import json
import os
from types import SimpleNamespace

import pytest

from conftest import wait_for_file
from famsim import experiments, reproduce
from famsim.control import Gains
from famsim.experiments.run import ExperimentOutcome, RunOutcome
from famsim.sweep import robustness


def test_each_calibrated_run_is_submitted_as_soon_as_its_experiment_is_done(monkeypatch, tmp_path):  # noqa: ANN001
    """Three experiments, the second without a calibrated stand or a robustness sweep: after
    each experiment runs (here a stand-in that records it), its calibrated run (if any), its
    robustness sweeps and then its files go to the side work, before the next experiment
    runs; the calibrated jobs carry their outcome's index and the outcome without its time
    series, the sweeps' jobs come back in the sweeps' order."""
    events: list[tuple[str, str]] = []
    specs = [
        SimpleNamespace(name="a", calibration="pam"),
        SimpleNamespace(name="b", calibration=""),
        SimpleNamespace(name="c", calibration="ham"),
    ]

    def run_experiment(spec, on_progress=None):  # noqa: ANN001, ANN202
        events.append(("run", spec.name))
        run = RunOutcome(spec.name, "pid", "step", "tuned", Gains(kp=1.0), "success", "", {}, "a time series")
        return ExperimentOutcome(spec, [run], {"law": spec.name}, 0.0)  # type: ignore[arg-type]

    monkeypatch.setattr(experiments, "run_experiment", run_experiment)
    monkeypatch.setattr(experiments, "work_units", lambda spec: 1)
    # the robustness sweeps, in their own order: two of c's before a's, none of b's
    sweeps = [
        SimpleNamespace(name=f"{e}-{i}", experiment=SimpleNamespace(name=e)) for e, i in ("c1", "a1", "c2")
    ]
    monkeypatch.setattr(robustness, "studies_for", lambda names: sweeps if names == ["a", "b", "c"] else [])

    class Side:
        def submit(self, function, *args, urgent=False):  # noqa: ANN001, ANN002, ANN202
            what = args[0].name if function is robustness.run_study else args[0].spec.name
            events.append((function.__name__ + (" (urgent)" if urgent else ""), what))
            return reproduce._SideJob(function, args, None)

    outcomes, writes, calibrated, studies = reproduce._run_experiments(specs, tmp_path, Side())
    assert events == [
        ("run", "a"),
        ("_calibrated_one (urgent)", "a"),
        ("run_study", "a-1"),
        ("write_experiment_files", "a"),
        ("run", "b"),
        ("write_experiment_files", "b"),
        ("run", "c"),
        ("_calibrated_one (urgent)", "c"),
        ("run_study", "c-1"),
        ("run_study", "c-2"),
        ("write_experiment_files", "c"),
    ]
    # the studies' jobs in studies_for's order, each with its experiment's outcome, no time series
    assert [job.args[0].name for job in studies] == ["c-1", "a-1", "c-2"]
    assert [job.args[1].spec.name for job in studies] == ["c", "a", "c"]
    assert [run.result for job in studies for run in job.args[1].runs] == [None] * 3
    assert all(job.args[2] == tmp_path for job in studies)
    assert [index for index, _ in calibrated] == [0, 2]
    assert [outcomes[index].spec.name for index, _ in calibrated] == ["a", "c"]
    sent = [job.args[0] for _, job in calibrated]
    assert [o.tunings for o in sent] == [{"law": "a"}, {"law": "c"}]
    assert [run.result for o in sent for run in o.runs] == [None, None]  # no time series sent
    assert [run.result for o in outcomes for run in o.runs] == ["a time series"] * 3  # the writes keep them
    assert len(writes) == 3
    rows = json.loads((tmp_path / "results.json").read_text())
    assert [row["experiment"] for row in rows] == ["a", "b", "c"]


def _note(folder: str, name: str) -> int:
    """A side job that notes its name (in the order the jobs ran) and returns its process."""
    with open(os.path.join(folder, "order.txt"), "a") as notes:
        notes.write(name + "\n")
    return os.getpid()


def _held(folder: str) -> int:
    """A side job that runs until ``folder/release`` appears (at most 20 s)."""
    import time

    open(os.path.join(folder, "held.started"), "w").close()
    for _ in range(2000):
        if os.path.exists(os.path.join(folder, "release")):
            break
        time.sleep(0.01)
    return os.getpid()


def test_urgent_side_jobs_go_first_and_waiting_ones_can_run_here(tmp_path, monkeypatch):  # noqa: ANN001
    """One side process, held busy: three jobs wait, the last submitted urgent. The waiting
    job taken here (:meth:`_SideWork.take`: the last of the queue) runs here, once; released,
    the side process runs the urgent job before the one submitted before it."""
    if os.name != "posix":
        pytest.skip("forked side processes are Linux's")
    monkeypatch.setattr(reproduce, "_start_method", lambda: "fork")  # this module's jobs, not imported again
    folder = str(tmp_path)
    side = reproduce._SideWork(processes=1)
    try:
        held = side.submit(_held, folder)
        wait_for_file(os.path.join(folder, "held.started"))
        first = side.submit(_note, folder, "first")
        last = side.submit(_note, folder, "last")
        urgent = side.submit(_note, folder, "urgent", urgent=True)
        assert side.take() is last
        assert last.run_here() == os.getpid()
        assert side.waiting == [urgent, first]
        open(os.path.join(folder, "release"), "w").close()
        side_pid = held.result()
        assert side_pid != os.getpid()
        assert urgent.result() == side_pid and first.result() == side_pid
        assert last.result() == os.getpid()  # run once, here
        order = (tmp_path / "order.txt").read_text().split()
        assert order == ["last", "urgent", "first"]
        assert side.take() is None
    finally:
        side.close()
