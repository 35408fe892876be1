"""C3 against geometry: power laws recover known exponents; predictions carry honest intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import t as student

from famsim.c3 import C3RegressionError, C3Sample, fit_c3_regression
from famsim.config import load_plant

EXPONENTS = {"relaxed_length": -0.6, "braid_angle": 2.0, "relaxed_diameter": 1.1}
SCALE = 40.0


def true_c3(length: float, angle: float, diameter: float) -> float:
    return (
        SCALE
        * length ** EXPONENTS["relaxed_length"]
        * angle ** EXPONENTS["braid_angle"]
        * diameter ** EXPONENTS["relaxed_diameter"]
    )


def actuators(
    count: int = 12, scatter: float = 0.03, seed: int = 0, angle: float | None = None
) -> list[C3Sample]:
    rng = np.random.default_rng(seed)
    samples = []
    for index in range(count):
        length, diameter = rng.uniform(0.12, 0.25), rng.uniform(0.01, 0.04)
        theta = angle if angle is not None else math.radians(rng.uniform(18.0, 32.0))
        c3 = true_c3(length, theta, diameter) * math.exp(rng.normal(0.0, scatter))
        samples.append(C3Sample(f"a{index}", length, theta, diameter, c3))
    return samples


def test_combined_power_law_recovers_the_exponents_within_their_intervals() -> None:
    regression = fit_c3_regression(actuators())
    law = regression.combined
    assert law.variables == ("relaxed_length", "braid_angle", "relaxed_diameter")
    quantile = student.ppf(0.975, law.samples - 4)
    for name, truth in EXPONENTS.items():
        half = quantile * law.standard_errors[name]
        assert abs(law.exponents[name] - truth) <= half, (name, law.exponents[name], half)
        assert half < 0.5  # informative
    assert law.residual_sd == pytest.approx(0.03, rel=0.5)
    assert law.r_squared > 0.95


def test_prediction_interval_covers_new_actuators_as_often_as_it_says() -> None:
    regression = fit_c3_regression(actuators(seed=1))
    rng = np.random.default_rng(2)
    covered, trials = 0, 40
    for _ in range(trials):
        length, angle, diameter = (
            rng.uniform(0.13, 0.24),
            math.radians(rng.uniform(19, 31)),
            rng.uniform(0.012, 0.038),
        )
        actual = true_c3(length, angle, diameter) * math.exp(rng.normal(0.0, 0.03))
        prediction = regression.predict(length, angle, diameter)
        assert prediction.low < prediction.value < prediction.high
        covered += prediction.low <= actual <= prediction.high
    assert covered >= 34  # 95% intervals: fewer than 34 of 40 has probability below 1%


def test_single_variable_laws_and_a_constant_angle_left_out() -> None:
    regression = fit_c3_regression(actuators(angle=math.radians(25.0)))
    assert regression.constant == ("braid_angle",)
    assert set(regression.single) == {"relaxed_length", "relaxed_diameter"}
    assert regression.single["relaxed_diameter"].exponents["relaxed_diameter"] > 0  # grows with D0 (seed 9.3)
    prediction = regression.predict(0.19, math.radians(25.0), 0.0127)
    assert "braid_angle" in prediction.note


def test_too_few_or_collinear_actuators_are_refused() -> None:
    with pytest.raises(C3RegressionError, match="at least 3"):
        fit_c3_regression(actuators(count=2))
    tied = [C3Sample(f"t{i}", 0.1 * (i + 1), 0.4, 0.01 * (i + 1), 1.0 + i) for i in range(5)]  # D0 = L0 / 10
    with pytest.raises(C3RegressionError, match="vary together"):
        fit_c3_regression(tied)
    with pytest.raises(C3RegressionError, match="linear tube, no C3"):
        C3Sample.from_plant(load_plant("pam-23mm-linear"))


def test_presets_give_samples_with_their_geometry() -> None:
    """The sample carries the numbers written in the preset file, read here with tomllib."""
    import tomllib
    from importlib import resources

    text = resources.files("famsim").joinpath("presets", "ham-a12-full.toml").read_text()
    document = tomllib.loads(text)
    assert document["geometry"]["relaxed_length"] == "190 mm"
    assert document["geometry"]["braid_angle"] == "25 deg"
    sample = C3Sample.from_plant(load_plant("ham-a12-full"))
    assert sample.relaxed_length == pytest.approx(0.190, rel=1e-12)
    assert sample.braid_angle == pytest.approx(25.0 * math.pi / 180.0, rel=1e-12)
    assert sample.relaxed_diameter == pytest.approx(12.7e-3, rel=1e-12)
    assert sample.c3 == document["tube"]["c3"]
