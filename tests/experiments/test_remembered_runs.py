"""The experiment runner's remembered runs (issue 17, reproduce speed): the final runs take
the tuning's runs of the same gains, and the tuning scores each gain set once. Neither may
change a number: the same inputs give the same bits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from famsim.control.controller import Gains
from famsim.experiments import run as run_module
from famsim.experiments.run import RememberedRuns, gains_key, run_experiment
from famsim.experiments.spec import load_experiment

SMALL = Path(__file__).with_name("small.toml")


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_remembered_runs_give_every_number_and_time_series_of_runs_made_afresh(monkeypatch):
    spec = load_experiment(SMALL)
    calls = [0]
    simulate = run_module.simulate

    def counted(*args, **kwargs):
        calls[0] += 1
        return simulate(*args, **kwargs)

    monkeypatch.setattr(run_module, "simulate", counted)
    remembered = run_experiment(spec)
    with_memory = calls[0]
    calls[0] = 0
    # a key that never matches: no run is ever found again, every one is made
    monkeypatch.setattr(run_module, "gains_key", lambda gains: object())
    afresh = run_experiment(spec)
    assert with_memory < calls[0]  # the memory saved runs...
    tuned, fresh_tuned = remembered.tunings["qsmc"], afresh.tunings["qsmc"]
    assert (
        tuned.gains == fresh_tuned.gains and tuned.objective == fresh_tuned.objective
    )  # ...and changed nothing
    assert (tuned.evaluations, tuned.verifications) == (fresh_tuned.evaluations, fresh_tuned.verifications)
    # the same entries; a run the tuning abandoned (a lower bound, valid for the bound it ran
    # with) may be one the cache answered whole, or abandoned at another bound, afresh
    assert len(tuned.history) == len(fresh_tuned.history)
    for mine, theirs in zip(tuned.history, fresh_tuned.history):
        if mine.evaluation.abandoned or theirs.evaluation.abandoned:
            assert (mine.stage, mine.gain, mine.to_dict()["value"], mine.kept) == (
                theirs.stage,
                theirs.gain,
                theirs.to_dict()["value"],
                theirs.kept,
            )
            cut, whole = sorted((mine, theirs), key=lambda step: not step.evaluation.abandoned)
            assert cut.evaluation.rms_error_m <= whole.evaluation.rms_error_m or whole.evaluation.abandoned
        else:
            assert mine.to_dict() == theirs.to_dict()
    assert [r.to_dict() for r in remembered.runs] == [r.to_dict() for r in afresh.runs]
    for mine, theirs in zip(remembered.runs, afresh.runs):
        assert _same_bits(mine.result.record, theirs.result.record)


def test_the_key_tells_apart_what_equality_would_not():
    assert gains_key(Gains(lam=1.0)) == gains_key(Gains(lam=1.0))
    assert gains_key(Gains(ki=0.0)) != gains_key(Gains(ki=-0.0))  # equal floats, different bits
    assert gains_key(Gains(lam=1.0)) != gains_key(Gains(lam=math.nextafter(1.0, 2.0)))


def test_only_the_record_and_the_start_are_kept_and_each_is_given_once():
    memory = RememberedRuns()
    start, first, second, rejected = (Gains(lam=v) for v in (1.0, 2.0, 3.0, 4.0))
    memory.keep_start("law", "move", start, "start run")
    memory.candidate("law", "move", first, 0.5, "first run")
    memory.checked("law", first, {"step": "first step"}, True)
    memory.record("law", first, 0.5)
    memory.candidate("law", "move", rejected, 0.2, "rejected run")
    memory.checked("law", rejected, {}, False)  # over a limit on another trajectory
    memory.candidate("law", "move", Gains(lam=9.0), 0.7, "worse than the record: not held")
    memory.candidate("law", "move", second, 0.4, "second run")
    memory.record("law", second, 0.4)  # the record moves: the first set's runs go
    assert memory.take("law", "move", first) is None and memory.take("law", "step", first) is None
    assert memory.take("law", "move", rejected) is None
    assert memory.take("law", "move", Gains(lam=9.0)) is None
    assert memory.take("law", "move", Gains(lam=3.0)) == "second run"  # by value, not by object
    assert memory.take("law", "move", second) is None  # given once
    assert memory.take("law", "move", Gains(lam=1.0)) == "start run"
    assert memory.take("other law", "move", second) is None


def test_a_global_stage_of_candidates_holds_only_the_best_few():
    """A global stage scores every set before it judges one: each within the limits was held
    (a 1,000-set stage of long runs held 1,000 records at once). The best few are held and
    given; a set beyond them that becomes the record is run again (None here), never given
    another's run."""
    from famsim.experiments.run import HELD_CANDIDATES

    memory = RememberedRuns()
    sets = [Gains(lam=float(n)) for n in range(1, 51)]
    rms = [0.01 * (1 + (7 * n) % 50) for n in range(50)]  # scored in any order (two threads)
    for n, gains in enumerate(sets):
        memory.candidate("law", "move", gains, rms[n], f"run {n}")
    assert memory.held_results() <= HELD_CANDIDATES
    best, worst = rms.index(min(rms)), rms.index(max(rms))
    memory.record("law", sets[worst], rms[worst])  # (the better ones rejected on another trajectory)
    assert memory.take("law", "move", sets[worst]) is None
    memory.candidate("law", "move", sets[best], rms[best], f"run {best}")
    memory.record("law", sets[best], rms[best])
    assert memory.take("law", "move", sets[best]) == f"run {best}"
