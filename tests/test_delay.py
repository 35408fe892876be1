"""The controller's computational delay of N samples (``SensorSettings.delay_samples``).

The semantics every runner shares: the command the law computes at sample k is applied over
sample k + N; over samples 0 to N - 1 the applied command is 0 V. Checked against the
definition (a shifted sequence), between the runners that implement it apart (the fused
compiled loop, the stand stepped from Python, the served rigs), and at the configuration
boundary. N = 0 and 1 keep their numbers (the 72-run baseline, docs/calibration.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from famsim.calibrate import (
    DELAY_KEY,
    calibrated_stand,
    load_calibrations,
    parse_delays,
)
from famsim.closed_loop import simulate_closed_loop
from famsim.config import ConfigError, load_plant
from famsim.control import Controller
from famsim.experiments.spec import load_experiment
from famsim.hardware.serve import ServeSettings, rig_delay
from famsim.rigs.joint_loop import JointSensors
from famsim.signal import MAX_DELAY_SAMPLES, DelayLine, SensorSettings, delayed_command
from famsim.stand import SimulatedStand
from famsim.trajectory import reference_at, square_like

PERIOD, DT = 1e-3, 1e-4


def _shifted(commands: np.ndarray, delay: int) -> np.ndarray:
    """The definition: the command of k - N, 0 before."""
    return np.concatenate([np.zeros(delay), commands[: len(commands) - delay]]) if delay else commands


@pytest.mark.parametrize("delay", [0, 1, 2, 5, MAX_DELAY_SAMPLES])
def test_the_ring_applies_each_command_n_samples_later(delay):
    commands = np.random.default_rng(delay).uniform(-10.0, 10.0, 60)
    history = np.zeros(max(delay, 1))
    compiled = np.array([delayed_command(history, k, delay, u) for k, u in enumerate(commands)])
    line = DelayLine(delay)
    stepped = np.array([line.push((u,))[0] for u in commands])
    np.testing.assert_array_equal(compiled, _shifted(commands, delay))
    np.testing.assert_array_equal(stepped, _shifted(commands, delay))
    line.reset()  # a new run starts from 0 V again
    assert line.push((1.0,)) == ((0.0,) if delay else (1.0,))


def test_the_stand_applies_the_command_of_n_samples_before():
    plant = load_plant("pam-23mm-full")
    stand = SimulatedStand(
        plant,
        SensorSettings(delay_samples=3),
        sample_period=PERIOD,
        dt=DT,
        duration=0.05,
        initial_position=0.006,
    )
    stand.reset(0)
    commands = np.linspace(-2.0, 3.0, 40)
    applied = []
    for u in commands:
        stand.step(u)
        applied.append(stand.applied)
    np.testing.assert_array_equal(applied, _shifted(commands, 3))


def _drive(stand: SimulatedStand, controller: Controller, trajectory, samples: int, seed: int):
    measurement = stand.reset(seed)
    state = controller.init(measurement)
    positions, computed, applied = [stand.state[0]], [], []
    for k in range(samples):
        time = k * PERIOD
        command = controller.step_in_place(state, time, measurement, reference_at(trajectory.segments, time))
        computed.append(command)
        measurement = stand.step(command)
        positions.append(stand.state[0])
        applied.append(stand.applied)
    return np.array(positions), np.array(computed), np.array(applied)


@pytest.mark.parametrize("delay", [3, 7])
def test_the_fused_loop_with_n_samples_of_delay_is_the_stand_stepped_sample_by_sample(delay):
    """The compiled loop's ring against the stand's own, with noise and an encoder: the same
    bits; the record's command column is the applied command, the law's of N samples before."""
    experiment = load_experiment("pam-case-study-1")
    law = next(item for item in experiment.laws if item.name == "smc")
    sensors = SensorSettings(position_resolution=1e-6, pressure_noise=500.0, delay_samples=delay)
    trajectory = square_like(11.8e-3, 5.4e-3, 0.3, cycles=1)
    controller = Controller(law.law, law.tuning_start, PERIOD, experiment.estimator, model=law.model)
    fused = simulate_closed_loop(experiment.plant, controller, trajectory, sensors=sensors, dt=DT, seed=3)
    assert fused.ok
    samples = fused.record.shape[0] - 1
    stand = SimulatedStand(
        experiment.plant,
        sensors,
        sample_period=PERIOD,
        dt=DT,
        duration=trajectory.duration,
        initial_position=trajectory.initial_position,
    )
    positions, computed, applied = _drive(stand, controller, trajectory, samples, seed=3)
    np.testing.assert_array_equal(positions, fused.contraction)
    np.testing.assert_array_equal(applied, fused.command[:-1])
    limit = experiment.plant.valve.max_command
    np.testing.assert_array_equal(applied, _shifted(np.clip(computed, -limit, limit), delay))
    assert np.ptp(fused.contraction) > 2e-3 and np.ptp(computed) > 1.0  # it moved
    # the delay acts: a longer one tracks differently from one sample
    one = simulate_closed_loop(
        experiment.plant,
        controller,
        trajectory,
        sensors=dataclasses.replace(sensors, delay_samples=1),
        dt=DT,
        seed=3,
    )
    assert not np.array_equal(one.contraction, fused.contraction)


def _slider_rig(delay: int):
    settings = ServeSettings(
        plant=load_plant("ham-a12-full"),
        sensors=SensorSettings(delay_samples=delay),
        duration=0.05,
        initial_position=0.01,
    )
    return settings.rig()


def test_a_served_rig_holds_all_but_the_wires_sample():
    """The wire makes one sample of the delay; a served rig holds each command N - 1 samples
    more: the rig at N = 4 fed u_k is the rig at N = 1 fed u_(k-3)."""
    assert [rig_delay(n) for n in (0, 1, 2, 5)] == [0, 0, 1, 4]
    commands = np.random.default_rng(1).uniform(-3.0, 3.0, 30)
    late, prompt = _slider_rig(4), _slider_rig(1)
    late.reset(0)
    rest = prompt.reset(0)
    for u, v in zip(commands, _shifted(commands, 3), strict=True):
        assert late.step((u, 0.0)) == prompt.step((v, 0.0))
    np.testing.assert_array_equal(late.stand.state, prompt.stand.state)
    assert abs(prompt.stand.state[2] - rest.pressure[0]) > 1e4  # the chamber moved off rest [Pa]


def test_delay_settings_are_refused_outside_their_range():
    for bad in (-1, MAX_DELAY_SAMPLES + 1, 1.5, True):
        with pytest.raises(ValueError, match="delay_samples"):
            SensorSettings(delay_samples=bad)
    assert SensorSettings(delay_samples=2.0).delay_samples == 2  # a sweep's float, whole
    with pytest.raises(ConfigError, match=r"`sensors.delay_samples` must be a whole number .* \(got 21\)"):
        JointSensors(delay_samples=21)
    assert JointSensors(delay_samples=4).to_vector()[-1] == 4.0


def test_the_calibrate_delay_option():
    assert parse_delays("3") == (3,)
    assert parse_delays("1-3,5") == (1, 2, 3, 5)
    assert parse_delays("scan") == (1, 2, 3, 4, 5, 6)
    for bad in ("", "x", "2-25", "-1"):
        with pytest.raises(ConfigError, match="--delay"):
            parse_delays(bad)


def test_a_calibrated_latency_reaches_the_stand_and_round_trips(tmp_path):
    spec = load_experiment("ham-impedance")
    assert spec.sensors.delay_samples == 1
    assert calibrated_stand(spec, {}).sensors.delay_samples == 1  # none given: the file's
    stand = calibrated_stand(spec, {DELAY_KEY: 3})
    assert stand.sensors.delay_samples == 3 and stand.stand.sensors.delay_samples == 3
    calibration = dataclasses.replace(load_calibrations()["ham"])
    calibration = dataclasses.replace(calibration, values={**calibration.values, DELAY_KEY: 3})
    path = tmp_path / "stands.toml"
    path.write_text(calibration.to_toml())
    assert "delay_samples = 3\n" in path.read_text()
    assert load_calibrations(path)["ham"].values[DELAY_KEY] == 3
    path.write_text(calibration.to_toml().replace("delay_samples = 3", "delay_samples = 2.5"))
    with pytest.raises(ConfigError, match="delay_samples"):
        load_calibrations(path)


def test_the_joint_loop_with_n_samples_of_delay_is_the_served_joint_stepped_from_python():
    """The compiled joint loop's rings against the served joint rig driven by the joint law's
    own step from Python, the wire's sample applied here and the rig's N - 1 by the rig: the
    same commands (the law's of 3 samples before) and the same angle read."""
    from famsim.experiments.joint import load_joint_experiment, run_one
    from famsim.hardware.joint_run import JointStep
    from famsim.hardware.serve import JointSetup
    from famsim.rigs import joint_loop
    from famsim.rigs.antagonist import resting_state

    spec = load_joint_experiment("joint-pam")
    spec = dataclasses.replace(spec, sensors=dataclasses.replace(spec.sensors, delay_samples=3))
    law, trajectory, total = spec.laws[0], spec.trajectories[0], spec.pressure_sums[0]
    simulated = run_one(spec, law, trajectory, total)
    assert simulated.status == "success"
    record = simulated.result.record
    p = spec.rig.parameters(load_torque=trajectory.load_torque, load_time=trajectory.load_time)
    rest = resting_state(p, trajectory.trajectory.initial_position, total)
    settings = ServeSettings(
        joint=JointSetup(p, spec.sensors, tuple(float(v) for v in rest)),
        sample_period=spec.sample_period,
        dt=spec.integrator_step,
        method=spec.method,
        seed=spec.noise_seed,
        duration=trajectory.trajectory.duration,
    )
    rig = settings.rig()
    step = JointStep(spec, law, law.gains.replace(pressure_sum=total))
    reading = rig.reset(spec.noise_seed)
    state = step.init(reading.position)
    wire = (0.0, 0.0)  # the wire's sample: the answer to k acts from k + 1
    computed, angles = [], []
    for k in range(record.shape[0] - 1):
        time = k * step.sample_period
        angles.append(reading.position)
        answer = step.step(
            state,
            time,
            reading.position,
            *reading.pressure,
            reference_at(trajectory.trajectory.segments, time),
        )
        computed.append(answer)
        reading = rig.step(wire)
        wire = answer
    computed = np.array(computed)
    np.testing.assert_array_equal(angles, record[:-1, joint_loop.MEASURED_ANGLE])
    np.testing.assert_array_equal(record[:-1, joint_loop.FLEXOR_COMMAND], _shifted(computed[:, 0], 3))
    np.testing.assert_array_equal(record[:-1, joint_loop.EXTENSOR_COMMAND], _shifted(computed[:, 1], 3))
    assert np.ptp(record[:, joint_loop.ANGLE]) > 0.5  # it moved [rad]


def test_calibrate_refuses_a_bad_delay_in_one_line(tmp_path, capsys):
    from famsim.cli import main

    assert main(["calibrate", "ham-impedance", "--delay", "25", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert "--delay ('25')" in error and "\n" not in error and "Traceback" not in error
    assert not (tmp_path / "out" / "stands.toml").exists()
