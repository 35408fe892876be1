"""The statefeedback law (famsim.control.statefeedback): the command it computes from what the
stand measures, its valve estimate, its reference gains and table, and its place among the
laws (the sampled-data runner equals the Stand loop; under every fault its command stays
finite and saturated)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from famsim.closed_loop import simulate_closed_loop, with_valve_bandwidth
from famsim.config import load_plant
from famsim.control import Controller, Gains, Measurement
from famsim.control.statefeedback import StateFeedbackGains, holding_pressure
from famsim.faults import SENSORS as SENSOR_NAMES
from famsim.faults import Fault
from famsim.signal import EstimatorSettings, SensorSettings
from famsim.stand import SimulatedStand
from famsim.trajectory import square_like

control = pytest.importorskip("control")

from famsim.interop import control as ic  # noqa: E402

PLANT = with_valve_bandwidth(load_plant("pam-23mm-full"), 100.0)
MIDDLE = ic.equilibrium("slider", PLANT, 0.017)
GAINS = StateFeedbackGains(
    state_gain=(1500.0, 2.0, 3e-4, 0.05),
    operating_state=tuple(MIDDLE.state),
    integral_gain=5e4,
    reference_state=(1.0, 0.0, 6.6e6, 0.0),
    valve_bandwidth=100.0,
)
PERIOD = 1e-3


def by_hand(gains, position, velocity, pressure, valve, desired, desired_velocity, integral):
    offset = desired - gains.operating_state[0]
    wanted = [gains.operating_state[j] + gains.reference_state[j] * offset for j in range(4)]
    wanted[1] += desired_velocity
    measured = (position, velocity, pressure, valve)
    command = gains.operating_command + gains.reference_command * offset
    command -= sum(k * (m - w) for k, m, w in zip(gains.state_gain, measured, wanted))
    return command - gains.integral_gain * integral


@pytest.mark.parametrize("delay", [0, 1])
def test_the_command_is_the_law_on_the_measured_states_and_the_valve_estimate(delay):
    """Unfiltered estimator: velocity is the difference quotient; the valve estimate follows
    the commands the valve received (one sample later with a delay) through its lag."""
    gains = GAINS.replace(command_delay=delay)
    controller = Controller("statefeedback", gains, PERIOD, EstimatorSettings())
    x0, p0 = MIDDLE.state[0], MIDDLE.state[2]
    state = controller.init(Measurement(x0, p0))
    decay = math.exp(-2 * math.pi * 100.0 * PERIOD)
    positions = [x0 + 2e-5, x0 + 5e-5, x0 + 6e-5]
    pressures = [p0 + 300.0, p0 - 200.0, p0 + 100.0]
    desired, desired_velocity = x0 + 1e-4, 0.01
    previous, commands, valve, integral = x0, [], 0.0, 0.0
    for k, (position, pressure) in enumerate(zip(positions, pressures)):
        received = (commands[k - 2] if k >= 2 else 0.0) if delay else (commands[k - 1] if k >= 1 else 0.0)
        valve = received + decay * (valve - received)
        integral += (position - desired) * PERIOD
        expected = by_hand(
            gains,
            position,
            (position - previous) / PERIOD,
            pressure,
            valve,
            desired,
            desired_velocity,
            integral,
        )
        got = controller.step_in_place(
            state, k * PERIOD, Measurement(position, pressure), (desired, desired_velocity, 0.0, 0.0)
        )
        assert got == pytest.approx(max(-10.0, min(10.0, expected)), rel=1e-12, abs=1e-12)
        commands.append(got)
        previous = position
    assert len({round(c, 9) for c in commands}) == 3  # the three samples differ: nothing is constant


def test_the_reference_gains_are_the_models_equilibrium():
    linear = ic.linearize("slider", PLANT, MIDDLE)
    gains = StateFeedbackGains.from_design(
        np.zeros(4), linear.A, linear.B[:, 0], MIDDLE.state, 0.0, valve_bandwidth=100.0
    )
    n_x, n_u = np.array(gains.reference_state), gains.reference_command
    np.testing.assert_allclose(linear.A @ n_x + linear.B[:, 0] * n_u, 0.0, atol=1e-6)
    assert n_x[0] == pytest.approx(1.0, rel=1e-12) and n_x[2] > 0.0  # more contraction needs more pressure


def test_the_holding_table_interpolates_the_rigs_equilibria():
    linear = ic.linearize("slider", PLANT, MIDDLE)
    gains = ic.state_feedback_gains(
        np.array([[1.0, 0.0, 0.0, 0.0]]),
        linear,
        MIDDLE,
        params=PLANT,
        holding_range=(0.004, 0.02),
        holding_points=5,
    )
    vector = gains.to_vector()
    for x, p in zip(gains.hold_contractions, gains.hold_pressures):
        assert holding_pressure(x, vector) == pytest.approx(p, rel=1e-12)
        assert p == pytest.approx(ic.equilibrium("slider", PLANT, x).state[2], rel=1e-12)
    middle = 0.5 * (gains.hold_contractions[1] + gains.hold_contractions[2])
    assert holding_pressure(middle, vector) == pytest.approx(
        0.5 * (gains.hold_pressures[1] + gains.hold_pressures[2])
    )
    assert holding_pressure(0.0, vector) == gains.hold_pressures[0]
    assert holding_pressure(0.03, vector) == gains.hold_pressures[-1]


def test_bad_gains_are_refused_clearly():
    with pytest.raises(ValueError, match="takes famsim.control.statefeedback.StateFeedbackGains"):
        Controller("statefeedback", Gains(kp=1.0), PERIOD)
    with pytest.raises(ValueError, match="do not go together"):
        Controller("pid", GAINS, PERIOD)
    with pytest.raises(ValueError, match="state_gain needs 4 entries"):
        GAINS.replace(state_gain=(1.0, 2.0))
    with pytest.raises(ValueError, match="valve entry but valve_bandwidth is 0"):
        GAINS.replace(valve_bandwidth=0.0)
    with pytest.raises(ValueError, match="integral_gain must not be negative"):
        GAINS.replace(integral_gain=-1.0)
    with pytest.raises(ValueError, match="increasing"):
        GAINS.replace(hold_contractions=(0.01, 0.005), hold_pressures=(1.0, 2.0))


SENSORS = SensorSettings(position_resolution=1e-6, pressure_noise=500.0, delay_samples=1)
ESTIMATOR = EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0)
TRAJECTORY = square_like(offset=0.0118, amplitude=0.0054, transition_time=0.5, cycles=1)


def test_the_sampled_data_runner_equals_the_stand_loop():
    controller = Controller("statefeedback", GAINS.replace(command_delay=1), PERIOD, ESTIMATOR)
    fused = simulate_closed_loop(PLANT, controller, TRAJECTORY, sensors=SENSORS, dt=1e-4, seed=3)
    stand = SimulatedStand(
        PLANT,
        SENSORS,
        sample_period=PERIOD,
        dt=1e-4,
        duration=TRAJECTORY.duration,
        initial_position=TRAJECTORY.initial_position,
    )
    measurement = stand.reset(seed=3)
    state = controller.init(measurement)
    commands = []
    for k in range(fused.record.shape[0] - 1):
        reference = TRAJECTORY.evaluate(k * PERIOD)
        command = controller.step_in_place(
            state,
            k * PERIOD,
            measurement,
            (reference.position[0], reference.velocity[0], reference.acceleration[0], reference.jerk[0]),
        )
        commands.append(command)
        measurement = stand.step(command)
    # the fused record's command column is what was applied: one sample later with the delay
    np.testing.assert_allclose(fused.command[1 : len(commands)], commands[:-1], rtol=0, atol=1e-9)
    assert np.abs(fused.error).max() < 2e-3  # and it tracks


def test_under_every_fault_the_command_stays_finite_and_saturated():
    """As tests/test_faults.py holds every other law to (the statefeedback law has no experiment file)."""
    controller = Controller("statefeedback", GAINS.replace(command_delay=1), PERIOD, ESTIMATOR)
    scale = {"position": 1e-3, "pressure": 0.1 * PLANT.fluid.supply_pressure, "force": 5.0}
    faults = [
        Fault(kind, 0.2, 0.4, sensor, scale[sensor] if kind == "noise-burst" else math.nan)
        for sensor in SENSOR_NAMES
        for kind in ("sensor-dropout", "stuck-sensor", "noise-burst")
    ] + [
        Fault("encoder-glitch", 0.2, 0.4, magnitude=2e-3),
        Fault("stuck-valve", 0.2, 0.4),
        Fault("slow-valve", 0.2, 0.4, magnitude=5.0),
        Fault("supply-drop", 0.2, 0.4, magnitude=0.3),
        Fault("load-step", 0.2, 0.4, magnitude=20.0),
    ]
    for fault in faults:
        result = simulate_closed_loop(
            PLANT, controller, TRAJECTORY, sensors=SENSORS, dt=1e-4, seed=1, duration=0.6, faults=[fault]
        )
        commands = result.command[np.isfinite(result.time)]
        assert np.all(np.isfinite(commands)), fault.kind
        assert np.all(np.abs(commands) <= 10.0), fault.kind


def test_an_experiment_file_cannot_name_the_law_without_its_design():
    import tomllib

    from famsim.config import ConfigError
    from famsim.experiments.spec import builtin_path, parse_experiment

    document = tomllib.loads(builtin_path("pam-case-study-1").read_text(encoding="utf-8"))
    document["laws"][1]["law"] = "statefeedback"
    with pytest.raises(ConfigError, match=r"statefeedback law's gains are a design .* made in Python"):
        parse_experiment(document, "case")


def test_it_runs_in_an_experiment_like_any_law():
    """An experiment's stand and runner take the law as a LawRun with its design as gains."""
    import dataclasses

    from famsim.experiments.run import command_limit, run_metrics, simulate
    from famsim.experiments.spec import load_experiment

    case = load_experiment("pam-case-study-1")
    design = dataclasses.replace(
        case.laws[1], name="lqr", law="statefeedback", label="LQR", seed_gains=None, tuning_start=GAINS
    )
    gains = GAINS.replace(command_delay=1)
    square = case.trajectory("square")
    run = simulate(case, design, square, gains)
    direct = simulate_closed_loop(
        case.plant,
        Controller("statefeedback", gains, case.sample_period, case.estimator),
        square.trajectory,
        sensors=case.sensors,
        dt=case.integrator_step,
        seed=case.noise_seed,
    )
    np.testing.assert_array_equal(run.record, direct.record)
    metrics = run_metrics(square, run, command_limit=command_limit(case, gains), valve_bandwidth=100.0)
    assert metrics["max_abs_error_m"] < 1e-3 and metrics["saturated_fraction"] < 0.05
