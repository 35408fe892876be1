"""famsim.budget: each entry point's work, estimated from its inputs, against a count by
hand; the limits and their environment variables."""

from __future__ import annotations

from pathlib import Path

import pytest

from famsim.budget import (
    BudgetError,
    check_memory,
    check_work,
    experiment_steps,
    max_steps,
    recorded_run_steps,
    sweep_steps,
)
from famsim.data import DynamicData

HERE = Path(__file__).parent


def test_an_experiments_work_is_its_tunings_and_its_runs() -> None:
    from famsim.experiments.spec import load_experiment

    spec = load_experiment(HERE / "sweep" / "stand.toml")
    # one 2 s move at 0.2 ms: 1e4 steps; two laws, each 6 tuning evaluations and 1 tuned run
    assert experiment_steps(spec) == pytest.approx(2 * (6 + 1) * 1e4, rel=1e-12)


def test_a_sweeps_work_is_every_run_and_each_laws_replay() -> None:
    from famsim.sweep import load_sweep

    spec = load_sweep(HERE / "sweep" / "small_sweep.toml")
    # 2 grid points x 6 samples x 2 laws x 2 scenarios = 48 runs, plus a replay per law, of 1e4 steps
    assert spec.run_count == 48
    assert sweep_steps(spec) == pytest.approx((48 + 2) * 1e4, rel=1e-12)


def test_a_recorded_runs_work_is_its_samples_in_whole_steps() -> None:
    def run(samples: int, period: float) -> DynamicData:
        import numpy as np

        time = np.arange(samples) * period
        return DynamicData("x", time, time, time, time, None, period)

    # 1 ms in steps of at most 0.1 ms: 10 a sample; 0.25 ms: 3 (0.0833 ms each)
    assert recorded_run_steps([run(100, 1e-3), run(40, 2.5e-4)], 1e-4) == 100 * 10 + 40 * 3


def test_the_limits_come_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FAMSIM_MAX_STEPS", raising=False)
    assert max_steps() == 5e9
    assert check_work(1e5, "x") == []  # a tenth of a second: no warning
    assert "expected to take" in check_work(1e8, "x")[0]
    monkeypatch.setenv("FAMSIM_MAX_STEPS", "1e3")
    with pytest.raises(BudgetError, match=r"over the limit of 1e\+03.*FAMSIM_MAX_STEPS=1\.1e\+03"):
        check_work(1.05e3, "x")
    monkeypatch.setenv("FAMSIM_MAX_MEMORY", "800")
    check_memory(10, 10, "x")  # 800 bytes: at the limit
    with pytest.raises(BudgetError, match="FAMSIM_MAX_MEMORY=8.8e"):
        check_memory(11, 10, "x")
    monkeypatch.setenv("FAMSIM_MAX_MEMORY", "-1")
    with pytest.raises(BudgetError, match="must be a positive number"):
        check_memory(1, 1, "x")
