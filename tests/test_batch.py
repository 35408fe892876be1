"""Batches of closed-loop runs equal the single runs, run for run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import count_lane_batches
from famsim.batch import simulate_batch
from famsim.closed_loop import simulate_closed_loop
from famsim.config import load_plant
from famsim.control import Controller, Gains
from famsim.signal import EstimatorSettings, SensorSettings
from famsim.trajectory import transition

PLANT = load_plant("pam-23mm-linear")
CONTROLLER = Controller(
    "qsmc",
    Gains(lam=40.0, eta=20.0, phi=0.05, kp=0.002),
    1e-3,
    EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0),
)
MOVE = transition(8e-3, 12e-3, 0.5)
NOISY = SensorSettings(position_resolution=1e-6, position_noise=5e-6)


def _softer(factor: float):
    return PLANT.replace(tube=dataclasses.replace(PLANT.tube, stiffness=PLANT.tube.stiffness * factor))


@pytest.mark.parametrize("lanes", [True, False])
def test_a_batch_equals_its_single_runs_bit_for_bit(lanes):  # noqa: ANN001
    plants = [_softer(f) for f in (0.8, 1.0, 1.2, 0.9)]
    seeds = [3, 4, 5, 6]
    batch = simulate_batch(
        plants, CONTROLLER, MOVE, sensors=NOISY, dt=1e-4, seeds=seeds, workers=2, lanes=lanes
    )
    for plant, seed, result in zip(plants, seeds, batch):
        single = simulate_closed_loop(plant, CONTROLLER, MOVE, sensors=NOISY, dt=1e-4, seed=seed)
        np.testing.assert_array_equal(result.record, single.record)
    assert not np.array_equal(batch[0].record, batch[2].record)  # the parameter sets differ


def test_results_come_back_in_run_order_and_are_reported_as_they_finish():
    finished = []
    batch = simulate_batch(
        PLANT,
        CONTROLLER,
        MOVE,
        sensors=NOISY,
        dt=1e-4,
        seeds=[1, 2, 3],
        on_result=lambda index, result: finished.append(index),
    )
    assert sorted(finished) == [0, 1, 2]
    singles = [
        simulate_closed_loop(PLANT, CONTROLLER, MOVE, sensors=NOISY, dt=1e-4, seed=s) for s in (1, 2, 3)
    ]
    for result, single in zip(batch, singles):
        np.testing.assert_array_equal(result.record, single.record)


def test_mismatched_lengths_are_refused():
    with pytest.raises(ValueError, match="plants has 2 entries for a batch of 3 runs"):
        simulate_batch([PLANT, PLANT], CONTROLLER, MOVE, sensors=NOISY, dt=1e-4, seeds=[1, 2, 3])
    with pytest.raises(ValueError, match="at least one seed"):
        simulate_batch(PLANT, CONTROLLER, MOVE, sensors=NOISY, dt=1e-4, seeds=[])


def test_a_batch_runs_in_lanes_what_fits_them_and_the_rest_alone(monkeypatch):  # noqa: ANN001
    """Runs of one law go in lanes, split over the two threads (two batches of two); a run the
    lanes refuse (the exact-state estimator) goes alone; every result is its single run's and
    is reported once, from the thread that ran it."""
    import threading

    sizes = count_lane_batches(monkeypatch)
    exact = dataclasses.replace(CONTROLLER, estimator=EstimatorSettings(exact=True))
    plants = [_softer(f) for f in (0.8, 1.0, 1.2, 0.9, 1.1)]
    controllers = [CONTROLLER, CONTROLLER, exact, CONTROLLER, CONTROLLER]
    seeds = [3, 4, 5, 6, 7]
    reported = []
    batch = simulate_batch(
        plants,
        controllers,
        MOVE,
        sensors=NOISY,
        dt=1e-4,
        seeds=seeds,
        workers=2,
        on_result=lambda index, result: reported.append((index, threading.current_thread().name, result)),
    )
    assert sizes == [2, 2]
    assert sorted(index for index, _, _ in reported) == [0, 1, 2, 3, 4]
    assert all(name != threading.main_thread().name for _, name, _ in reported)
    assert all(result is batch[index] for index, _, result in reported)
    for plant, controller, seed, result in zip(plants, controllers, seeds, batch):
        single = simulate_closed_loop(plant, controller, MOVE, sensors=NOISY, dt=1e-4, seed=seed)
        np.testing.assert_array_equal(result.record, single.record)
        assert result.status == single.status
