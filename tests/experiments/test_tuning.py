"""The tuning procedure on objectives whose minimum is known."""

from __future__ import annotations

import math

import pytest

from famsim.control import Gains
from famsim.experiments.tuning import tune


def test_coordinate_search_finds_a_known_minimum():
    target = {"lam": 37.0, "kp": 2.6}

    def objective(gains: Gains) -> float:
        return sum(math.log(getattr(gains, k) / v) ** 2 for k, v in target.items())

    result = tune(objective, Gains(lam=5.0, kp=0.2, eta=1.0, phi=1.0), ["lam", "kp"], max_evaluations=200)
    assert result.gains.lam == pytest.approx(37.0, rel=0.1)
    assert result.gains.kp == pytest.approx(2.6, rel=0.1)
    assert result.objective < objective(Gains(lam=5.0, kp=0.2))
    assert result.evaluations <= 200


def test_failed_runs_score_infinity_and_are_avoided():
    def objective(gains: Gains) -> float:  # "unstable" above lam = 50
        return math.inf if gains.lam > 50.0 else (gains.lam - 50.0) ** 2

    result = tune(objective, Gains(lam=10.0), ["lam"], max_evaluations=80)
    assert 25.0 <= result.gains.lam <= 50.0


def test_a_free_gain_without_a_positive_start_is_refused():
    with pytest.raises(ValueError, match="positive starting value for gain 'eta'"):
        tune(lambda g: 0.0, Gains(lam=1.0), ["lam", "eta"])
