"""``famsim reproduce``'s schedule: each experiment's run on the calibrated stand goes to the
side processes as soon as that experiment is done (it needs nothing else)."""

from __future__ import annotations

import json
from types import SimpleNamespace

from famsim import experiments, reproduce
from famsim.control import Gains
from famsim.experiments.run import ExperimentOutcome, RunOutcome


def test_each_calibrated_run_is_submitted_as_soon_as_its_experiment_is_done(monkeypatch, tmp_path):  # noqa: ANN001
    """Three experiments, the second without a calibrated stand: after each experiment runs
    (here a stand-in that records it), its calibrated run (if any) and then its files go to
    the side work, before the next experiment runs; the calibrated jobs carry their
    outcome's index and the outcome without its time series."""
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

    class Side:
        def submit(self, function, *args):  # noqa: ANN001, ANN002, ANN202
            events.append((function.__name__, args[0].spec.name))
            return reproduce._SideJob(function, args, None)

    outcomes, writes, calibrated = reproduce._run_experiments(specs, tmp_path, Side())
    assert events == [
        ("run", "a"),
        ("_calibrated_one", "a"),
        ("write_experiment_files", "a"),
        ("run", "b"),
        ("write_experiment_files", "b"),
        ("run", "c"),
        ("_calibrated_one", "c"),
        ("write_experiment_files", "c"),
    ]
    assert [index for index, _ in calibrated] == [0, 2]
    assert [outcomes[index].spec.name for index, _ in calibrated] == ["a", "c"]
    sent = [job.args[0] for _, job in calibrated]
    assert [o.tunings for o in sent] == [{"law": "a"}, {"law": "c"}]
    assert [run.result for o in sent for run in o.runs] == [None, None]  # no time series sent
    assert [run.result for o in outcomes for run in o.runs] == ["a time series"] * 3  # the writes keep them
    assert len(writes) == 3
    rows = json.loads((tmp_path / "results.json").read_text())
    assert [row["experiment"] for row in rows] == ["a", "b", "c"]
