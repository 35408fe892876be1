"""Batches of closed-loop runs equal the single runs, run for run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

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


def test_a_batch_equals_its_single_runs_bit_for_bit():
    plants = [_softer(f) for f in (0.8, 1.0, 1.2, 0.9)]
    seeds = [3, 4, 5, 6]
    batch = simulate_batch(plants, CONTROLLER, MOVE, sensors=NOISY, dt=1e-4, seeds=seeds, workers=2)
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
