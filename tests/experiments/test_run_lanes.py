"""The experiment runner's runs in lanes (issue 17, reproduce speed): the tuning's sets known
together, its speculation and the final runs go through famsim.lanes where they pay. None of
it may change a number: the same tuned gains, search history and metrics as runs made one at
a time, to the bit."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from famsim.experiments import run as run_module
from famsim.experiments.run import simulate, simulate_many
from famsim.experiments.spec import load_experiment

SMALL = Path(__file__).with_name("small.toml")


@pytest.fixture
def batches(monkeypatch):
    """The sizes of the batches the runner gives the lanes."""
    sizes: list[int] = []
    batch = run_module.simulate_batch

    def counted(*args, **kwargs):
        sizes.append(len(kwargs["seeds"]))
        return batch(*args, **kwargs)

    monkeypatch.setattr(run_module, "simulate_batch", counted)
    return sizes


def _everything(outcome) -> tuple:
    tunings = [
        (name, t.gains, t.objective, t.evaluations, t.verifications, [s.to_dict() for s in t.history])
        for name, t in outcome.tunings.items()
    ]
    runs = [run.to_dict() for run in outcome.runs]
    records = [None if run.result is None else run.result.record.tobytes() for run in outcome.runs]
    return tunings, runs, records


def test_runs_in_lanes_give_the_tuning_and_the_runs_made_one_at_a_time(monkeypatch, batches):
    spec = load_experiment(SMALL)
    alone = run_module.run_experiment(spec, lanes=False)
    assert batches == []  # lanes=False: no run in lanes
    laned = run_module.run_experiment(spec)
    assert batches == [13]  # the global stage: the start and 12 draws in one batch
    batches.clear()
    # every group of two or more in lanes: each step's pair, the walks' runs ahead, the speculation,
    # the final runs (seed and tuned gains of one trajectory)
    monkeypatch.setattr(run_module, "LANES_FROM", 2)
    everywhere = run_module.run_experiment(spec, speculate=True)
    assert len(batches) > 10 and max(batches) > 2
    assert everywhere.tunings["qsmc"].speculation_used > 0
    reference = _everything(alone)
    assert _everything(laned) == reference
    # speculation runs every set whole (no bound yet): the history of whole runs
    assert _everything(everywhere) == _everything(run_module.run_experiment(spec, lanes=False, abandon=False))
    assert alone.tunings["qsmc"].evaluations > 13  # a search after the global stage was compared


def test_runs_the_lanes_refuse_run_alone_with_the_same_numbers(batches):
    spec = load_experiment(SMALL)
    exact = dataclasses.replace(spec, estimator=dataclasses.replace(spec.estimator, exact=True))
    refused = run_module.run_experiment(exact)
    assert batches == []  # the exact-state estimator is not in the lanes: every run alone
    assert _everything(refused) == _everything(run_module.run_experiment(exact, lanes=False))


def test_a_batch_gives_each_run_or_its_refusal_as_the_single_run_would(monkeypatch, batches):
    monkeypatch.setattr(run_module, "LANES_FROM", 2)
    spec = load_experiment(SMALL)
    law, trajectory = spec.laws[0], spec.trajectory("step")
    good, other = law.tuning_start, law.tuning_start.replace(lam=2.0 * law.tuning_start.lam)
    refused = law.tuning_start.replace(lam=-1.0)
    jobs = [(law, trajectory, gains) for gains in (good, refused, other)]
    results = simulate_many(spec, jobs)
    assert batches == [2]  # the two runs the law takes, in lanes
    with pytest.raises(ValueError) as alone:
        simulate(spec, law, trajectory, refused)
    assert isinstance(results[1], ValueError) and str(results[1]) == str(alone.value)
    for index, gains in ((0, good), (2, other)):
        assert results[index].record.tobytes() == simulate(spec, law, trajectory, gains).record.tobytes()
