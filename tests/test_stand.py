"""The Stand protocol: driving famsim's SimulatedStand sample by sample from Python gives the
fused compiled loop's numbers."""

import dataclasses

import numpy as np
import pytest

from famsim.closed_loop import simulate_closed_loop
from famsim.config import load_plant
from famsim.control import Controller, Gains
from famsim.experiments.spec import load_experiment
from famsim.faults import Fault
from famsim.signal import EstimatorSettings, SensorSettings
from famsim.stand import SimulatedStand, StandStopped
from famsim.trajectory import reference_at, square_like

PERIOD, DT = 1e-3, 1e-4
SENSORS = SensorSettings(position_resolution=1e-6, pressure_noise=500.0, force_noise=0.1, delay_samples=1)


def _drive(stand: SimulatedStand, controller: Controller, trajectory, samples: int, seed: int):
    """The loop a real stand runs: measure, compute, command; returns positions and commands."""
    measurement = stand.reset(seed)
    state = controller.init(measurement)
    positions, commands = [stand.state[0]], []
    for k in range(samples):
        time = k * PERIOD
        command = controller.step_in_place(state, time, measurement, reference_at(trajectory.segments, time))
        measurement = stand.step(command)
        positions.append(stand.state[0])
        commands.append(stand.applied)
    return np.array(positions), np.array(commands)


@pytest.mark.parametrize("law", ["qsmc", "smc"])
def test_stepping_the_stand_gives_the_fused_loop(law):
    experiment = load_experiment("pam-case-study-1")  # its stand: full PAM, 100 Hz valve, encoder, noise
    plant = experiment.plant
    assert plant.valve.bandwidth == 100.0
    law_run = next(item for item in experiment.laws if item.name == law)
    trajectory = square_like(11.8e-3, 5.4e-3, 0.5, cycles=1)
    controller = Controller(
        law_run.law, law_run.tuning_start, PERIOD, experiment.estimator, model=law_run.model
    )
    fused = simulate_closed_loop(plant, controller, trajectory, sensors=SENSORS, dt=DT, seed=7)
    assert fused.ok
    samples = fused.record.shape[0] - 1
    stand = SimulatedStand(
        plant,
        SENSORS,
        sample_period=PERIOD,
        dt=DT,
        duration=trajectory.duration,
        initial_position=trajectory.initial_position,
    )
    positions, commands = _drive(stand, controller, trajectory, samples, seed=7)
    np.testing.assert_array_equal(positions, fused.contraction)
    np.testing.assert_array_equal(commands, fused.command[:-1])
    assert np.ptp(fused.contraction) > 2e-3  # it moved: the comparison is not of two resting runs


def test_stand_with_faults_matches_the_fused_loop():
    plant = load_plant("pam-23mm-linear")
    trajectory = square_like(11.8e-3, 5.4e-3, 0.5, cycles=1)
    controller = Controller(
        "qsmc",
        Gains(lam=20.0, q=1.0, eta=5.0, phi=0.05, kp=2e-4),
        PERIOD,
        EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0),
    )
    faults = (
        Fault("noise-burst", 0.2, 0.1, "position", 2e-5),
        Fault("supply-drop", 0.4, 0.2, magnitude=0.5),
        Fault("stuck-valve", 0.7, 0.05),
        Fault("slow-valve", 0.8, 0.1, magnitude=5.0),
    )
    fused = simulate_closed_loop(plant, controller, trajectory, sensors=SENSORS, dt=DT, seed=3, faults=faults)
    stand = SimulatedStand(
        plant,
        SENSORS,
        sample_period=PERIOD,
        dt=DT,
        duration=trajectory.duration,
        initial_position=trajectory.initial_position,
        faults=faults,
    )
    positions, _ = _drive(stand, controller, trajectory, fused.record.shape[0] - 1, seed=3)
    np.testing.assert_array_equal(positions, fused.contraction)
    healthy = simulate_closed_loop(plant, controller, trajectory, sensors=SENSORS, dt=DT, seed=3)
    assert not np.array_equal(healthy.contraction, fused.contraction)  # the faults act


def test_stand_refuses_what_it_cannot_do():
    plant = load_plant("pam-23mm-linear")
    stand = SimulatedStand(plant, SensorSettings(), sample_period=PERIOD, dt=DT, duration=0.002)
    with pytest.raises(RuntimeError, match="reset"):
        stand.step(0.0)
    stand.reset(0)
    with pytest.raises(ValueError, match="finite"):
        stand.step(float("nan"))
    stand.step(1.0)
    stand.step(1.0)
    with pytest.raises(RuntimeError, match="longer duration"):
        stand.step(1.0)


def test_stand_stops_with_its_reason_when_the_rig_leaves_its_range():
    plant = load_plant("pam-23mm-linear")
    # a tube too soft to hold the braid short of its limit at full pressure
    plant = plant.replace(tube=dataclasses.replace(plant.tube, stiffness=1.0))
    stand = SimulatedStand(plant, SensorSettings(), sample_period=PERIOD, dt=DT, duration=5.0)
    stand.reset(0)
    with pytest.raises(StandStopped, match="status 3"):  # BRAID_LIMIT
        for _ in range(5000):
            stand.step(10.0)  # full filling until the braid limit
