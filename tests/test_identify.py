"""Fits recover known constants within their stated intervals; the seed's metrics flag a wrong model.

Synthetic data are made by the model itself with known constants, plus Gaussian noise of a
known size, with fixed seeds; each fit starts away from the truth.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from famsim.config import load_plant, parse_plant, read_document
from famsim.data import DynamicData, QuasiStaticData
from famsim.identify import (
    displacement_accuracy,
    fit_dynamic,
    fit_quasi_static,
    fitted_document,
    quasi_static_contractions,
    simulate_recorded,
    with_values,
)
from famsim.params import MullinsParameters
from famsim.quasistatic import Branch, equilibrium_contraction
from famsim.validation import square_wave

NOISE = 0.05e-3  # m, a string potentiometer's scatter


def sweep(rated: float, points: int, top: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Pressures 0 -> top * rated -> 0 and the pressurizing flags."""
    up = np.linspace(0.0, top * rated, points)
    pressure = np.concatenate([up, up[::-1][1:]])
    return pressure, np.arange(pressure.size) < points


def synthetic_tests(truth, loads=(0.0, 30.0), points=25, noise=NOISE, seed=0, cycles=(1.0,)):  # noqa: ANN001, ANN201
    """Quasi-static tests of ``truth`` (free and loaded), in order, with noise on the contraction."""
    rng = np.random.default_rng(seed)
    empty = []
    for load in loads:
        for top in cycles:
            pressure, pressurizing = sweep(truth.fluid.rated_pressure, points, top)
            empty.append(
                QuasiStaticData(
                    f"load{load:g}-top{top:g}",
                    pressure,
                    np.zeros_like(pressure),
                    np.full(pressure.size, load),
                    pressurizing,
                )
            )
    exact = quasi_static_contractions(truth, empty)
    noisy, start = [], 0
    for test in empty:
        count = test.pressure.size
        measured = exact[start : start + count] + rng.normal(0.0, noise, count)
        noisy.append(dataclasses.replace(test, contraction=measured))
        start += count
    return noisy


def assert_recovered(fit, truth: dict) -> None:  # noqa: ANN001
    for name, value in truth.items():
        estimate = fit.estimates[name]
        assert not estimate.at_bound, estimate
        assert estimate.contains(value), (
            f"{name}: truth {value:g} outside [{estimate.low:g}, {estimate.high:g}]"
        )


def test_the_compiled_rest_state_matches_the_reference_solver() -> None:
    plant = load_plant("ham-a12-full")
    pressure, pressurizing = sweep(plant.fluid.rated_pressure, 9)
    test = QuasiStaticData("s", pressure, np.zeros_like(pressure), np.full(pressure.size, 50.0), pressurizing)
    ours = quasi_static_contractions(plant, [test])
    reference = [
        equilibrium_contraction(
            plant.compiled(), P, Branch.PRESSURIZING if up else Branch.DEPRESSURIZING, external_tension=50.0
        )
        for P, up in zip(pressure, pressurizing)
    ]
    np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-12)


def test_mooney_rivlin_fit_recovers_c1_c2_c3_within_its_intervals() -> None:
    truth = load_plant("pam-23mm-full")
    tests = synthetic_tests(truth)
    start = with_values(truth, {"c1": 0.15e6, "c2": 0.06e6, "c3": 3.0})
    fit = fit_quasi_static(start, tests)
    assert fit.least_squares.success
    assert_recovered(fit, {"c1": truth.tube.c1, "c2": truth.tube.c2, "c3": truth.tube.c3})
    # the intervals are informative, not merely wide, and the noise estimate is the noise
    assert fit.estimates["c3"].high - fit.estimates["c3"].low < 0.02 * truth.tube.c3
    assert fit.estimates["c1"].high - fit.estimates["c1"].low < 0.2 * truth.tube.c1
    assert fit.least_squares.noise["contraction"] == pytest.approx(NOISE, rel=0.25)
    assert fit.accuracy.within_seed_accuracy and fit.accuracy.overall.max_abs_percent < 1.0


def test_mooney_rivlin_intervals_cover_the_truth_as_often_as_they_say() -> None:
    """Over 40 noise draws each 95% interval holds the truth at least 34 times (fewer has
    probability below 1%), and the standardized errors have about unit spread: the
    intervals are neither too narrow nor padded."""
    truth = load_plant("pam-23mm-full")
    start = with_values(truth, {"c1": 0.18e6, "c3": 3.2})
    values = {"c1": truth.tube.c1, "c2": truth.tube.c2, "c3": truth.tube.c3}
    covered = dict.fromkeys(values, 0)
    standardized = {name: [] for name in values}
    for seed in range(40):
        fit = fit_quasi_static(start, synthetic_tests(truth, loads=(0.0,), points=25, seed=100 + seed))
        for name, value in values.items():
            estimate = fit.estimates[name]
            covered[name] += estimate.contains(value)
            standardized[name].append((estimate.value - value) / estimate.standard_error)
    for name in values:
        assert covered[name] >= 34, (name, covered)
        assert 0.7 < np.std(standardized[name]) < 1.3, (name, np.std(standardized[name]))


def test_robust_loss_keeps_the_fit_through_outliers() -> None:
    truth = load_plant("pam-23mm-full")
    tests = synthetic_tests(truth, loads=(0.0,), points=40, seed=3)
    spoiled = tests[0].contraction.copy()
    spoiled[[5, 20, 33, 60]] += 3e-3  # four readings 60 noise levels off
    tests = [dataclasses.replace(tests[0], contraction=spoiled)]
    fit = fit_quasi_static(with_values(truth, {"c1": 0.2e6, "c2": 0.04e6, "c3": 3.5}), tests)
    assert_recovered(fit, {"c1": truth.tube.c1, "c3": truth.tube.c3})


def test_linear_fit_recovers_k_and_its_interval_covers_the_truth_as_often_as_it_says() -> None:
    truth = load_plant("pam-23mm-linear")
    start = with_values(truth, {"stiffness": 12e3})
    covered = 0
    for seed in range(12):
        fit = fit_quasi_static(start, synthetic_tests(truth, points=15, seed=seed), stiffness="linear")
        covered += fit.estimates["stiffness"].contains(truth.tube.stiffness)
    # a 95% interval: 12 draws miss at most 3 times except with probability 0.2%
    assert covered >= 9


def test_a_wrong_model_is_flagged_by_the_seed_metric() -> None:
    truth = load_plant("pam-23mm-full")
    tests = synthetic_tests(truth, loads=(0.0,))
    linear = fit_quasi_static(truth, tests, stiffness="linear")
    assert not linear.accuracy.within_seed_accuracy  # a straight spring cannot follow the rubber
    assert linear.accuracy.overall.max_abs_percent > 5.0
    right = fit_quasi_static(truth, tests)
    assert right.accuracy.within_seed_accuracy


def test_mullins_fit_recovers_the_softening_from_several_cycles() -> None:
    plant = load_plant("pam-23mm-full")
    mullins = MullinsParameters(r=2.5, m=8e3, beta=0.1, prior_contraction=0.0)
    truth = plant.replace(mullins=mullins)
    # a virgin tube cycled to 60%, 100%, 100% and 80% of the rated pressure
    tests = synthetic_tests(truth, loads=(0.0,), points=15, cycles=(0.6, 1.0, 1.0, 0.8), seed=5)
    plain = fit_quasi_static(plant, tests)
    fit = fit_quasi_static(plant, tests, mullins=True)
    assert_recovered(fit, {"c1": plant.tube.c1, "c3": plant.tube.c3, "r": 2.5, "m": 8e3, "beta": 0.1})
    assert fit.accuracy.overall.max_abs_percent < 1.0
    # without softening the same data cannot be matched: first loading and later cycles differ
    assert plain.accuracy.overall.max_abs_percent > 3.0 * fit.accuracy.overall.max_abs_percent
    # the fitted preset carries the preconditioning: the largest contraction of the tests
    assert fit.plant.mullins.prior_contraction == pytest.approx(
        max(t.contraction.max() for t in tests), abs=5 * NOISE
    )


def test_accuracy_is_error_over_the_largest_measured_contraction_by_branch() -> None:
    measured = np.array([0.0, 0.01, 0.02, 0.01])
    model = measured + np.array([0.0, 0.001, -0.0002, 0.0004])
    accuracy = displacement_accuracy(model, measured, np.array([True, True, True, False]), "quasi-static")
    assert accuracy.max_stroke == 0.02
    assert accuracy.pressurizing.max_abs_percent == pytest.approx(5.0)
    assert accuracy.pressurizing.mean_abs_percent == pytest.approx((0 + 5 + 1) / 3)
    assert accuracy.depressurizing.max_abs_percent == pytest.approx(2.0)
    assert accuracy.within_seed_accuracy  # 5.0% is the seed's bound, inclusive
    dynamic = displacement_accuracy(model, measured, np.ones(4, bool), "dynamic")
    assert dynamic.criterion == "mean" and dynamic.threshold == 10.0


def recorded_run(truth, frequency: float = 2.0, duration: float = 1.0, seed: int = 0) -> DynamicData:  # noqa: ANN001
    """A square-wave run of ``truth`` sampled at 1 kHz with sensor noise."""
    command = square_wave(frequency, truth.valve.max_command, duration, 1e-3)
    blank = DynamicData(
        "run",
        np.arange(command.size) * 1e-3,
        command,
        np.zeros(command.size),
        np.zeros(command.size),
        None,
        1e-3,
    )
    result = simulate_recorded(truth.compiled(), blank)
    assert result.ok
    rng = np.random.default_rng(seed)
    noise_p = 0.002 * truth.fluid.supply_pressure
    return dataclasses.replace(
        blank,
        contraction=result.contraction[: command.size] + rng.normal(0, NOISE, command.size),
        pressure=result.pressure[: command.size] + rng.normal(0, noise_p, command.size),
    )


@pytest.mark.parametrize(
    "name, start",
    [
        ("pam-23mm-linear", {"damping": 15.0, "flow_gain": 0.3e-3, "dead_volume": 14e-6}),
        (
            "pam-23mm-full",
            {"damping": 50.0, "coefficient": 0.6, "max_area": 1.1e-6, "dead_volume": 6e-6},
        ),  # 10 V valves
        ("ham-a12-full", {"damping": 300.0, "coefficient": 0.3, "max_area": 0.7e-6, "dead_volume": 15e-6}),
    ],
)
def test_dynamic_fit_recovers_damping_friction_valve_and_dead_volume(name: str, start: dict) -> None:
    truth = load_plant(name)
    run = recorded_run(truth)
    fit = fit_dynamic(with_values(truth, start), [run])
    assert set(fit.estimates) == set(start) | {
        "initial_pressure_0"
    }  # the friction coefficient only where the preset has friction
    assert_recovered(fit, {key: _true(truth, key) for key in start})
    assert fit.accuracy.within_seed_accuracy


def test_dynamic_intervals_cover_the_truth_as_often_as_they_say() -> None:
    """12 noise draws of the linear PAM: each 95% interval misses at most 3 times (more has
    probability 0.2%), and the standardized errors have about unit spread."""
    truth = load_plant("pam-23mm-linear")
    start = with_values(truth, {"damping": 15.0, "flow_gain": 0.3e-3, "dead_volume": 14e-6})
    names = ("damping", "flow_gain", "dead_volume")
    covered = dict.fromkeys(names, 0)
    standardized = {name: [] for name in names}
    for seed in range(12):
        fit = fit_dynamic(start, [recorded_run(truth, seed=200 + seed)])
        for name in names:
            estimate, value = fit.estimates[name], _true(truth, name)
            covered[name] += estimate.contains(value)
            standardized[name].append((estimate.value - value) / estimate.standard_error)
    for name in names:
        assert covered[name] >= 9, (name, covered)
        assert 0.5 < np.std(standardized[name]) < 1.6, (name, np.std(standardized[name]))


def _true(plant, name: str) -> float:  # noqa: ANN001
    from famsim.identify import current_value

    return current_value(plant, name)


def test_fitted_document_is_a_preset_with_the_fitted_values() -> None:
    truth = load_plant("pam-23mm-full")
    fit = fit_quasi_static(truth, synthetic_tests(truth, loads=(0.0,), points=10))
    document, _ = read_document("pam-23mm-full")
    written = fitted_document(document, fit, "my-fit")
    assert written["tube"]["c1"].endswith(" MPa")  # the source's unit is kept
    reread = parse_plant(tomllib.loads(_toml(written)))
    assert reread.name == "my-fit"
    for name, estimate in fit.estimates.items():
        assert _true(reread, name) == pytest.approx(estimate.value, rel=1e-6)
    assert reread.geometry == truth.geometry and reread.valve == truth.valve


def _toml(document: dict) -> str:
    from famsim.config import document_to_toml

    return document_to_toml(document, "a header\nof two lines")


def test_the_students_quantile_is_scipy_stats_own_to_the_bit():
    from scipy.special import stdtrit
    from scipy.stats import t as student

    for dof in list(range(1, 400)) + [1000, 4321, 100000]:
        assert float(stdtrit(dof, 0.975)).hex() == float(student.ppf(0.975, dof)).hex()
