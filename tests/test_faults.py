"""Faults injected into closed-loop runs: each kind against its definition, runs without
faults unchanged to the bit, every law bounded under every fault, anti-windup, the safe
range and the fault files."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from famsim.closed_loop import (
    COMMAND,
    CONTRACTION,
    MEASURED_POSITION,
    MEASURED_PRESSURE,
    MEASURED_TENSION,
    PRESSURE,
    RECORD_COLUMNS,
    SURFACE,
    TIME,
    VALVE,
    ClosedLoopResult,
    simulate_closed_loop,
)
from famsim.config import ConfigError, load_plant
from famsim.control import LAWS, Controller, Gains, Measurement, base
from famsim.faults import (
    FAULT_KINDS,
    Excursion,
    Fault,
    SafeRange,
    encode_faults,
    fault_from_table,
    first_excursion,
)
from famsim.faults import SENSORS as SENSOR_NAMES
from famsim.integrate import method
from famsim.params import StiffnessModel
from famsim.rigs import slider
from famsim.signal import PREVIOUS_POSITION, EstimatorSettings, SensorSettings, measure, sensor_noise
from famsim.simulate import Status, simulate_open_loop
from famsim.trajectory import hold, transition

PLANT = load_plant("pam-23mm-linear")
P = PLANT.compiled()
QSMC = Controller(
    "qsmc",
    Gains(lam=40.0, q=1.0, eta=50.0, phi=0.05, kp=0.001),
    1e-3,
    EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0),
)
STAND_SENSORS = SensorSettings(
    position_resolution=1e-6,
    position_noise=5e-6,
    pressure_resolution=100.0,
    pressure_noise=1e3,
    force_noise=0.05,
)
RISE = transition(8e-3, 20e-3, 1.0)
SEED, DT, PERIOD, DURATION = 2, 1e-4, 1e-3, 1.5
TENSION_TOLERANCE = 1e-9  # [N]


def run(
    *faults: Fault, sensors: SensorSettings = STAND_SENSORS, trajectory=RISE, **options
) -> ClosedLoopResult:
    options.setdefault("duration", DURATION)
    return simulate_closed_loop(
        PLANT, QSMC, trajectory, sensors=sensors, dt=DT, seed=SEED, faults=faults, **options
    )


HEALTHY = None


def healthy() -> ClosedLoopResult:
    global HEALTHY
    if HEALTHY is None:
        HEALTHY = run()
    return HEALTHY


def sensor_readings(
    result: ClosedLoopResult, sensors: SensorSettings = STAND_SENSORS, seed: int = SEED
) -> np.ndarray:
    """What healthy sensors read of the run's own true states, (samples, 3), recomputed from
    the record with the runner's seeded noise."""
    noise = sensor_noise(result.record.shape[0], seed)
    rows = zip(result.contraction, result.pressure, result.tension, noise)
    return np.array(
        [
            (
                measure(x, sensors.position_resolution, sensors.position_noise, n[0]),
                measure(pressure, sensors.pressure_resolution, sensors.pressure_noise, n[1]),
                measure(tension, sensors.force_resolution, sensors.force_noise, n[2]),
            )
            for x, pressure, tension, n in rows
        ]
    )


def window(fault: Fault, result: ClosedLoopResult) -> np.ndarray:
    """True at the samples the fault acts at."""
    return (result.time >= fault.start - 1e-12) & (result.time < fault.end - 1e-12)


# ---- runs without faults ----------------------------------------------------------------------------
def test_a_run_without_faults_is_its_sensors_controller_and_plant_composed():
    """No stored numbers: the record of a healthy run (one-sample delay, a 100 Hz valve lag)
    is rebuilt from its parts. The readings are the seeded sensor model of the recorded true
    states; the controller replayed on them gives the commands, which reach the valve one
    sample late; the plant integrated open loop under those commands gives the recorded
    states; and the muscle follows the rise."""
    sensors = dataclasses.replace(STAND_SENSORS, delay_samples=1)
    result = run(sensors=sensors, valve_bandwidth=100.0)
    record = result.record
    readings = sensor_readings(result, sensors)
    np.testing.assert_array_equal(
        record[:, [MEASURED_POSITION, MEASURED_PRESSURE, MEASURED_TENSION]], readings
    )
    reference = RISE.evaluate(result.time)
    state = QSMC.init(Measurement(*readings[0]))
    commands = []
    for k in range(record.shape[0]):
        wanted = (reference.position[k], reference.velocity[k], reference.acceleration[k], reference.jerk[k])
        command, state = QSMC.step(state, result.time[k], Measurement(*readings[k]), wanted)
        commands.append(command)
    applied = np.concatenate([[0.0], commands[:-1]])  # one sample late
    np.testing.assert_allclose(record[:, COMMAND], applied, rtol=1e-12, atol=1e-12)
    from famsim.closed_loop import resting_state, with_valve_bandwidth

    lagged = with_valve_bandwidth(PLANT, 100.0)
    z0 = resting_state(lagged.compiled(), RISE.initial_position)
    replay = simulate_open_loop(lagged, z0, applied[:-1], PERIOD, DT, record_period=PERIOD)
    assert replay.ok, replay.message
    np.testing.assert_allclose(replay.contraction, record[:, CONTRACTION], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(replay.pressure, record[:, PRESSURE], rtol=1e-9, atol=1e-6)
    assert record[-1, CONTRACTION] > 18e-3  # and the muscle did follow the rise from 8 mm to 20 mm


@pytest.mark.parametrize("kind", list(FAULT_KINDS))
def test_a_fault_that_never_acts_leaves_the_run_unchanged_to_the_bit(kind):
    magnitude = {
        "noise-burst": 1e-3,
        "encoder-glitch": 1e-3,
        "slow-valve": 5.0,
        "supply-drop": 0.5,
        "load-step": 20.0,
    }.get(kind, math.nan)
    sensors = dataclasses.replace(STAND_SENSORS, delay_samples=1)
    plain = run(sensors=sensors, valve_bandwidth=100.0)
    after_the_end = run(
        Fault(kind, start=DURATION + 1e-3, magnitude=magnitude), sensors=sensors, valve_bandwidth=100.0
    )
    between_samples = run(
        Fault(kind, start=0.3002, duration=0.0005, magnitude=magnitude),
        sensors=sensors,
        valve_bandwidth=100.0,
    )  # acts at no sample time: no effect (faults switch at samples)
    np.testing.assert_array_equal(after_the_end.record, plain.record)
    np.testing.assert_array_equal(between_samples.record, plain.record)


# ---- sensor faults --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "sensor, value", [("position", 0.0), ("position", 5e-3), ("pressure", 0.0), ("force", 3.0)]
)
def test_a_dropout_reads_its_value_in_the_window_and_the_sensor_outside(sensor, value):
    fault = Fault("sensor-dropout", 0.3, 0.2, sensor, value)
    result = run(fault)
    column = {"position": MEASURED_POSITION, "pressure": MEASURED_PRESSURE, "force": MEASURED_TENSION}[sensor]
    inside = window(fault, result)
    assert inside.sum() == 200
    np.testing.assert_array_equal(result.record[inside, column], value)
    expected = sensor_readings(result)
    np.testing.assert_array_equal(
        result.record[~inside, column], expected[~inside, SENSOR_NAMES.index(sensor)]
    )
    if sensor == "position":  # the controller acted on it
        assert np.abs(result.contraction - healthy().contraction).max() > 1e-3


def test_a_stuck_sensor_holds_the_reading_of_the_sample_before():
    fault = Fault("stuck-sensor", 0.3, 0.25, "position")
    result = run(fault)
    inside = window(fault, result)
    first = int(np.argmax(inside))
    np.testing.assert_array_equal(
        result.record[inside, MEASURED_POSITION], result.record[first - 1, MEASURED_POSITION]
    )
    assert np.ptp(result.contraction[inside]) > 1e-3  # the muscle moved; the reading did not
    np.testing.assert_array_equal(
        result.record[~inside, MEASURED_POSITION], sensor_readings(result)[~inside, 0]
    )


def test_a_sensor_stuck_from_the_start_holds_its_first_reading():
    result = run(Fault("stuck-sensor", 0.0, 0.1, "pressure"))
    np.testing.assert_array_equal(result.record[:100, MEASURED_PRESSURE], sensor_readings(result)[0, 1])


def test_an_encoder_glitch_offsets_the_position_reading_exactly():
    fault = Fault("encoder-glitch", 0.4, magnitude=-0.5e-3)  # lost counts, for the rest of the run
    result = run(fault, duration=3.0)
    inside = window(fault, result)
    expected = sensor_readings(result)[:, 0]
    np.testing.assert_array_equal(result.record[inside, MEASURED_POSITION], expected[inside] - 0.5e-3)
    np.testing.assert_array_equal(result.record[~inside, MEASURED_POSITION], expected[~inside])
    # the controller tracks the offset reading, so the muscle holds about 0.5 mm higher
    # (the loop wanders by about 0.2 mm under its sensor noise)
    higher = result.contraction[-500:] - run(duration=3.0).contraction[-500:]
    assert 0.25e-3 < np.mean(higher) < 0.75e-3


def test_a_noise_burst_adds_noise_of_its_deviation_in_the_window_only():
    fault = Fault("noise-burst", 0.3, 0.5, "pressure", 20e3)
    result = run(fault)
    inside = window(fault, result)
    added = result.record[:, MEASURED_PRESSURE] - sensor_readings(result)[:, 1]
    assert np.std(added[inside]) == pytest.approx(20e3, rel=0.1)
    assert abs(np.mean(added[inside])) < 3 * 20e3 / math.sqrt(inside.sum())
    np.testing.assert_array_equal(added[~inside], 0.0)
    # the sensors' own noise is the same stream as without the burst: the position reading is untouched
    np.testing.assert_array_equal(result.record[:, MEASURED_POSITION], sensor_readings(result)[:, 0])
    np.testing.assert_array_equal(run(fault).record, result.record)  # drawn from the seed: repeatable


@pytest.mark.parametrize("delay", [0, 1])
def test_a_sensor_fault_reaches_the_command_with_the_delay_unchanged(delay):
    sensors = dataclasses.replace(STAND_SENSORS, delay_samples=delay)
    plain = run(sensors=sensors)
    faulted = run(Fault("sensor-dropout", 0.3, 0.1), sensors=sensors)
    first = 300  # the first faulted reading; its command is applied at 300 + delay
    np.testing.assert_array_equal(faulted.command[: first + delay], plain.command[: first + delay])
    assert faulted.command[first + delay] != plain.command[first + delay]


# ---- valve faults -------------------------------------------------------------------------------------------
def test_a_stuck_valve_holds_the_plant_under_the_command_it_had_reached():
    """Without valve dynamics the valve is at the last applied command; from the fault on the
    plant must run as it would open-loop under that command held."""
    fault = Fault("stuck-valve", 0.3, 0.3)
    result = run(fault)
    first = 300
    held = result.command[first - 1]
    assert abs(held) > 0.1
    start = slider.initial_state(*result.record[first, 1:4], held)  # the valve at the command it had reached
    open_loop = simulate_open_loop(P, start, np.full(300, held), PERIOD, DT, record_period=PERIOD)
    np.testing.assert_allclose(
        open_loop.states[:, :3], result.record[first : first + 301, 1:4], rtol=1e-12, atol=1e-12
    )
    assert np.abs(np.diff(result.command[first : first + 300])).max() > 0.1  # the controller kept commanding


def test_a_stuck_valve_ignores_the_controller_behind_a_slow_valve():
    """With a 100 Hz valve the held position is not recorded: two runs whose references part
    after the fault started must keep the same plant for as long as the valve sticks."""
    before = hold(8e-3, 0.4)
    stays, moves = before.then(hold(8e-3, 0.6)), before.then(transition(8e-3, 14e-3, 0.6))
    fault = Fault("stuck-valve", 0.3, 0.4)
    one = run(fault, trajectory=stays, duration=1.0, valve_bandwidth=100.0)
    other = run(fault, trajectory=moves, duration=1.0, valve_bandwidth=100.0)
    end = 700  # the state at sample 700 is the last one the stuck valve made
    np.testing.assert_array_equal(one.record[: end + 1, 1:4], other.record[: end + 1, 1:4])
    assert np.abs(one.command[400:end] - other.command[400:end]).max() > 0.1
    assert np.abs(one.contraction[end + 50 :] - other.contraction[end + 50 :]).max() > 1e-4


def test_a_slow_valve_lags_with_its_own_corner_frequency():
    """Replayed by hand from the fault's start: the plant under the recorded commands through
    a first-order valve of 5 Hz, starting at the last command (no valve dynamics before)."""
    fault = Fault("slow-valve", 0.3, 0.2, magnitude=5.0)
    result = run(fault)
    first, last = 300, 500
    lag_rate = 2.0 * math.pi * 5.0  # [1/s]
    a, b, c, stages = method("rk4").padded()
    rates, nowhere = slider.stage_rates(), np.empty((0, slider.STATE_COUNT))
    z = slider.initial_state(*result.record[first, 1:4], result.command[first - 1])
    for k in range(first, last):
        status, _ = slider.advance(
            k * PERIOD, result.command[k], lag_rate, P, DT, a, b, c, stages, 10, rates, z, nowhere, 0, 0
        )
        assert status == 0
        np.testing.assert_allclose(z[:3], result.record[k + 1, 1:4], rtol=1e-12, atol=1e-12)
    assert np.abs(result.contraction - healthy().contraction).max() > 1e-4


def test_a_slow_valve_must_be_slower_than_the_valve():
    with pytest.raises(ValueError, match="not slower than the valve's own 100 Hz"):
        run(Fault("slow-valve", 0.3, magnitude=200.0), valve_bandwidth=100.0)


# ---- plant faults ---------------------------------------------------------------------------------------------
def test_a_supply_drop_caps_the_pressure_at_the_dropped_supply_while_it_lasts():
    fault = Fault("supply-drop", 0.2, 0.8, magnitude=0.15)
    dropped = 0.15 * PLANT.fluid.supply_pressure  # 93 kPa; the rise needs about 240 kPa
    result = run(fault)
    inside = window(fault, result)
    assert result.pressure[0] < dropped and healthy().pressure.max() > 2 * dropped
    # no valve fills above its supply; only the muscle's own motion compresses the air past it
    assert result.pressure[inside].max() <= dropped * (1.0 + 1e-6)
    assert result.pressure[inside].max() > 0.95 * dropped  # it got there: the controller asked for more
    assert result.pressure[~inside].max() > 1.5 * dropped  # and the supply came back


def test_a_load_step_adds_its_tension_to_the_load_cell_and_the_muscle():
    fault = Fault("load-step", 0.3, 0.4, magnitude=50.0)
    result = run(fault)
    inside = window(fault, result)
    np.testing.assert_array_equal(result.tension[inside], 50.0)  # the stand has no spring and no script
    np.testing.assert_array_equal(result.tension[~inside], 0.0)
    np.testing.assert_array_equal(result.record[:, MEASURED_TENSION], sensor_readings(result)[:, 2])
    # the muscle felt it: stretched by the load before the controller caught up
    assert np.min(result.contraction[inside] - healthy().contraction[inside]) < -1e-3


def test_a_load_step_adds_to_the_pushes_already_on_the_load_cell():
    from famsim.experiments.run import controller_for
    from famsim.experiments.spec import load_experiment

    spec = load_experiment("ham-impedance")
    pushes = next(t for t in spec.trajectories if t.pushes is not None)
    law = spec.laws[0]
    controller = controller_for(spec, law, law.seed_gains or law.tuning_start)
    fault = Fault("load-step", 1.0, 1.5, magnitude=-4.0)

    def one(*faults: Fault) -> ClosedLoopResult:
        return simulate_closed_loop(
            spec.plant_for(pushes),
            controller,
            pushes.trajectory,
            sensors=spec.sensors,
            dt=spec.integrator_step,
            seed=spec.noise_seed,
            duration=3.0,
            valve_bandwidth=spec.valve_bandwidth,
            faults=faults,
        )

    plain, faulted = one(), one(fault)
    assert np.ptp(plain.tension) > 1.0  # a push inside the window
    added = faulted.tension - plain.tension
    inside = window(fault, faulted)
    np.testing.assert_allclose(added[inside], -4.0, atol=TENSION_TOLERANCE)
    np.testing.assert_allclose(added[~inside], 0.0, atol=TENSION_TOLERANCE)


def test_several_faults_act_together():
    stuck = Fault("stuck-sensor", 0.3, 0.3, "position")
    step = Fault("load-step", 0.4, magnitude=30.0)
    drop = Fault("supply-drop", 0.5, 0.2, magnitude=0.2)
    result = run(stuck, step, drop)
    inside = window(stuck, result)
    np.testing.assert_array_equal(
        result.record[inside, MEASURED_POSITION], result.record[299, MEASURED_POSITION]
    )
    np.testing.assert_array_equal(result.tension, np.where(result.time >= 0.4 - 1e-12, 30.0, 0.0))
    assert result.pressure[window(drop, result)].max() <= 0.2 * PLANT.fluid.supply_pressure
    assert np.all(np.isfinite(result.record))


def test_overlapping_plant_faults_combine_into_one_plant_per_phase():
    faults = (
        Fault("supply-drop", 0.2, 0.4, magnitude=0.5),
        Fault("supply-drop", 0.3, 0.1, magnitude=0.3),
        Fault("load-step", 0.5, magnitude=10.0),
        Fault("load-step", 0.55, 0.05, magnitude=-4.0),
    )
    encoded = encode_faults(faults, PLANT, sample_period=PERIOD, samples=1000, dt=DT, seed=0)
    np.testing.assert_array_equal(encoded.phase_starts, [0, 200, 300, 400, 500, 550, 600])
    plants = [encoded.plant_variants[variant] for variant in encoded.phase_variants]
    supply = np.array([plant.fluid.supply_pressure for plant in plants])
    count = np.array([plant.load.disturbance_times_count for plant in plants])
    tension = np.array([plant.load.disturbance_tensions[0] for plant in plants])
    nominal = P.fluid.supply_pressure
    np.testing.assert_allclose(supply / nominal, [1.0, 0.5, 0.3, 0.5, 0.5, 0.5, 1.0])  # the lowest drop acts
    np.testing.assert_array_equal(count, [0, 0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(tension[4:], [10.0, 6.0, 10.0])  # steps add
    assert encoded.plant_variants[0] == P  # the healthy plant first
    assert len(encoded.plant_variants) == 6  # healthy, 0.5, 0.3, 0.5 + step, step, step - 4: no repeats


def test_sensor_faults_need_the_stands_estimator():
    exact = dataclasses.replace(QSMC, estimator=EstimatorSettings(exact=True))
    with pytest.raises(ValueError, match="exact estimator"):
        simulate_closed_loop(
            PLANT, exact, RISE, sensors=STAND_SENSORS, dt=DT, faults=[Fault("stuck-sensor", 0.1)]
        )
    # a valve or plant fault does not involve the sensors
    result = simulate_closed_loop(
        PLANT, exact, RISE, sensors=STAND_SENSORS, dt=DT, faults=[Fault("load-step", 0.1, magnitude=5.0)]
    )
    assert result.tension[-1] == 5.0


def test_faults_must_be_faults():
    with pytest.raises(TypeError, match=r"faults\[0\]"):
        run({"kind": "stuck-valve", "start": 0.1})  # type: ignore[arg-type]


# ---- every law under every fault ------------------------------------------------------------------------------
def _stands():
    from famsim.experiments.run import controller_for
    from famsim.experiments.spec import load_experiment

    for name in ("pam-case-study-1", "pam-case-study-2", "ham-impedance", "ham-position"):
        spec = load_experiment(name)
        for law in spec.laws:
            yield spec, law, controller_for(spec, law, law.seed_gains or law.tuning_start)


STANDS = list(_stands())


def _every_fault(spec) -> list[Fault]:
    scale = {"position": 1e-3, "pressure": 0.1 * spec.plant.fluid.supply_pressure, "force": 5.0}
    faults = [
        Fault(kind, 0.5, 1.0, sensor, scale[sensor] if kind == "noise-burst" else math.nan)
        for sensor in SENSOR_NAMES
        for kind in ("sensor-dropout", "stuck-sensor", "noise-burst")
    ]
    return faults + [
        Fault("encoder-glitch", 0.5, 1.0, magnitude=2e-3),
        Fault("stuck-valve", 0.5, 1.0),
        Fault("slow-valve", 0.5, 1.0, magnitude=5.0),
        Fault("supply-drop", 0.5, 1.0, magnitude=0.3),
        Fault("load-step", 0.5, 1.0, magnitude=20.0),
    ]


def test_the_stands_cover_every_law():
    # statefeedback has no experiment file: tests/interop/test_statefeedback.py runs it under every fault
    assert {law.law for _, law, _ in STANDS} == set(LAWS) - {"statefeedback"}


@pytest.mark.parametrize(
    "spec, law, controller", STANDS, ids=[f"{s.name}-{law.name}" for s, law, _ in STANDS]
)
def test_every_law_keeps_the_stand_in_its_physical_range_under_every_fault(spec, law, controller):
    """The command is clipped by construction (checked, but that proves little); what can
    fail is the plant side: the valve's own state, after its lag, within the valve's range;
    the chamber never below vacuum nor far above the supply (a sudden load on a HAM may
    push it above, which the safe range reports); every recorded state finite."""
    trajectory = spec.trajectories[0]
    limit = min(controller.gains.max_command, spec.plant.valve.max_command)
    supply, atmosphere = spec.plant.fluid.supply_pressure, spec.plant.fluid.atmospheric_pressure
    for fault in _every_fault(spec):
        result = simulate_closed_loop(
            spec.plant_for(trajectory),
            controller,
            trajectory.trajectory,
            sensors=spec.sensors,
            dt=spec.integrator_step,
            seed=spec.noise_seed,
            method=spec.method,
            valve_bandwidth=spec.valve_bandwidth,
            duration=2.0,
            faults=[fault],
        )
        assert result.record.shape[0] > 1, fault.describe()
        assert np.all(np.isfinite(result.command)), (law.name, fault.describe())
        assert np.abs(result.command).max() <= limit, (law.name, fault.describe())
        valve = result.record[:, VALVE]
        assert np.all(np.abs(valve) <= limit * (1 + 1e-12)), (law.name, fault.describe(), np.abs(valve).max())
        pressure = result.pressure[np.isfinite(result.pressure)]
        assert pressure.min() > -atmosphere, (law.name, fault.describe())
        if fault.kind != "load-step":
            assert pressure.max() <= 1.02 * supply, (law.name, fault.describe(), pressure.max() / supply)
        if result.ok:
            assert np.all(np.isfinite(result.record)), (law.name, fault.describe())


INTEGRATING = [
    ("ham-position", "pid"),
    ("pam-case-study-2", "pismc"),
    ("pam-case-study-1", "qsmc"),
    ("pam-case-study-1", "smc"),
    ("ham-position", "smc"),
]


@pytest.mark.parametrize("experiment, law_name", INTEGRATING)
def test_integrals_do_not_wind_up_while_the_position_sensor_is_out(experiment, law_name):
    """The position reads 50 mm for 1 s, far above the reference: the command saturates and
    every integral (the error's; PISMC's surface's too) must stop (conditional integration)
    instead of summing the error. The controller is replayed by hand on the recorded
    (faulted) readings, which must give the recorded commands, so its states can be read.
    Gains: the tuning starts, whose commands the fault saturates."""
    from famsim.experiments.run import controller_for
    from famsim.experiments.spec import load_experiment

    spec = load_experiment(experiment)
    law = next(law for law in spec.laws if law.name == law_name)
    controller = controller_for(spec, law, law.tuning_start)
    trajectory = spec.trajectories[0]
    fault = Fault("sensor-dropout", 0.5, 1.0, magnitude=0.05)
    result = simulate_closed_loop(
        spec.plant_for(trajectory),
        controller,
        trajectory.trajectory,
        sensors=spec.sensors,
        dt=spec.integrator_step,
        seed=spec.noise_seed,
        valve_bandwidth=spec.valve_bandwidth,
        duration=2.0,
        faults=[fault],
    )
    record, period = result.record, spec.sample_period
    reference = trajectory.trajectory.evaluate(result.time)
    state = controller.init(
        Measurement(record[0, MEASURED_POSITION], record[0, MEASURED_PRESSURE], record[0, MEASURED_TENSION])
    )
    limit = min(controller.gains.max_command, spec.plant.valve.max_command)
    slots = [base.INTEGRAL_ERROR] + ([base.INTEGRAL_SURFACE] if law.law == "pismc" else [])
    integrals, commands, errors = [], [], []
    for k in range(record.shape[0] - 1):
        wanted = (reference.position[k], reference.velocity[k], reference.acceleration[k], reference.jerk[k])
        command, state = controller.step(
            state,
            result.time[k],
            Measurement(
                record[k, MEASURED_POSITION], record[k, MEASURED_PRESSURE], record[k, MEASURED_TENSION]
            ),
            wanted,
        )
        commands.append(command)
        integrals.append([state[slot] for slot in slots])
        errors.append(state[PREVIOUS_POSITION] - wanted[0])  # the filtered position less the desired
    commands, integrals, errors = np.array(commands), np.array(integrals), np.array(errors)
    assert spec.sensors.delay_samples == 1
    np.testing.assert_allclose(commands, result.command[1:], rtol=1e-12, atol=1e-12)
    inside = window(fault, result)[:-1]
    assert np.mean(np.abs(commands[inside]) >= limit) > 0.9  # the fault saturates the law
    values = {base.INTEGRAL_ERROR: errors, base.INTEGRAL_SURFACE: record[:-1, SURFACE]}
    for column, slot in enumerate(slots):
        summed = np.abs(values[slot][inside]).sum() * period  # what an integral without anti-windup would add
        change = abs(integrals[inside][-1, column] - integrals[inside][0, column])
        assert change < 0.05 * summed, (law_name, slot, change, summed)


# ---- the safe range -------------------------------------------------------------------------------------------
def test_the_default_safe_range():
    full = load_plant("pam-23mm-full")
    safe = SafeRange.for_plant(full)
    assert safe.min_contraction == pytest.approx(-1e-6)
    assert safe.max_contraction == pytest.approx(
        full.geometry.relaxed_length - full.geometry.braid_length / math.sqrt(3)
    )
    assert safe.max_pressure == pytest.approx(1.05 * 620e3)
    piecewise = full.replace(tube=dataclasses.replace(full.tube, model=StiffnessModel.PIECEWISE))
    assert SafeRange.for_plant(piecewise).min_contraction == pytest.approx(-0.05 * 0.150)
    with pytest.raises(ValueError, match="min_contraction"):
        SafeRange(0.01, 0.005, 1e5)


def _result(contraction, pressure, status=Status.SUCCESS, failure_time=math.nan, message="completed"):
    record = np.zeros((len(contraction), RECORD_COLUMNS))
    record[:, TIME] = np.arange(len(contraction)) * 1e-3
    record[:, CONTRACTION] = contraction
    record[:, PRESSURE] = pressure
    return ClosedLoopResult(record, status, message, 1e-3, failure_time)


SAFE = SafeRange(0.0, 40e-3, 600e3)


def test_first_excursion_finds_the_first_sample_out_of_range_and_says_why():
    assert (
        first_excursion(_result([0.0, 0.02, 0.04], [0.0, 3e5, 6e5]), SAFE) is None
    )  # the limits are in range
    above = first_excursion(_result([0.01, 0.0412, 0.05, 0.01], [0.0, 7e5, 0.0, 0.0]), SAFE)
    assert above == Excursion(1e-3, "contraction 41.2 mm above the stroke limit 40 mm", "contraction")
    below = first_excursion(_result([0.01, 0.01, -0.002], [0.0, 0.0, 0.0]), SAFE)
    assert below == Excursion(2e-3, "contraction -2 mm below the stroke limit 0 mm", "contraction")
    pressure = first_excursion(_result([0.01, 0.01, 0.01], [0.0, 6.5e5, 0.0]), SAFE)
    assert pressure == Excursion(1e-3, "pressure 650 kPa above the limit 600 kPa", "pressure")
    broken = first_excursion(_result([0.01, math.nan], [0.0, 0.0]), SAFE)
    assert broken is not None and broken.quantity == "contraction" and "not finite" in broken.reason


def test_a_failed_run_is_an_excursion_at_its_failure_unless_it_left_the_range_before():
    result = simulate_closed_loop(
        PLANT,
        QSMC,
        transition(8e-3, 12e-3, 0.5),
        sensors=SensorSettings(),
        dt=DT,
        initial_state=slider.initial_state(0.05, 10.0, 0.0),
    )
    assert result.status == Status.BRAID_LIMIT
    generous = SafeRange(-1.0, 1.0, 1e9)
    assert first_excursion(result, generous) == Excursion(result.failure_time, result.message, "runner")
    tight = SafeRange(0.0, 0.045, 1e9)  # the run starts at 50 mm
    early = first_excursion(result, tight)
    assert early is not None and early.quantity == "contraction" and early.time < result.failure_time
    made = _result([0.01, 0.02], [0.0, 0.0], Status.NON_FINITE, 1.5e-3, "stopped at t = 0.0015 s: ...")
    assert first_excursion(made, SAFE) == Excursion(1.5e-3, "stopped at t = 0.0015 s: ...", "runner")


@pytest.mark.parametrize("load, leaves", [(200.0, False), (3000.0, True)])
def test_a_sudden_load_on_a_ham_overpressures_it_before_the_valve_can_vent(load, leaves):
    """A HAM's liquid barely compresses: a 3 kN step stretching it takes the pressure past
    the supply (7 MPa) within milliseconds, faster than the 100 Hz valve vents; the default
    safe range reports when and why."""
    from famsim.experiments.run import controller_for
    from famsim.experiments.spec import load_experiment

    spec = load_experiment("ham-position")
    law = spec.laws[0]
    trajectory = spec.trajectories[0]
    result = simulate_closed_loop(
        spec.plant_for(trajectory),
        controller_for(spec, law, law.seed_gains),
        trajectory.trajectory,
        sensors=spec.sensors,
        dt=spec.integrator_step,
        seed=spec.noise_seed,
        valve_bandwidth=spec.valve_bandwidth,
        duration=1.5,
        faults=[Fault("load-step", 1.0, magnitude=load)],
    )
    excursion = first_excursion(result, SafeRange.for_plant(spec.plant))
    if not leaves:
        assert excursion is None
        return
    assert excursion is not None and excursion.quantity == "pressure"
    assert 1.0 < excursion.time < 1.02
    assert re.fullmatch(r"pressure [0-9.]+ MPa above the limit 7\.35 MPa", excursion.reason), excursion.reason


# ---- faults as values and as files ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "arguments, field",
    [
        (("sensor-drop", 1.0), "kind"),
        (("stuck-sensor", -1.0), "start"),
        (("stuck-sensor", math.inf), "start"),
        (("stuck-sensor", 1.0, 0.0), "duration"),
        (("stuck-sensor", 1.0, math.nan), "duration"),
        (("stuck-sensor", 1.0, 1.0, "speed"), "sensor"),
        (("encoder-glitch", 1.0, 1.0, "pressure", 1e-3), "sensor"),
        (("stuck-sensor", 1.0, 1.0, "position", 2.0), "magnitude"),
        (("noise-burst", 1.0, 1.0, "position"), "magnitude"),
        (("noise-burst", 1.0, 1.0, "position", -1e-3), "magnitude"),
        (("slow-valve", 1.0, 1.0, "position", 0.0), "magnitude"),
        (("supply-drop", 1.0, 1.0, "position", 1.0), "magnitude"),
        (("load-step", 1.0, 1.0, "position", math.inf), "magnitude"),
    ],
)
def test_a_bad_fault_is_refused_naming_its_field(arguments, field):
    with pytest.raises(ValueError, match=field) as raised:
        Fault(*arguments)
    assert raised.value.field == field


def test_a_fault_as_a_dictionary_and_a_sentence():
    dropout = Fault("sensor-dropout", 8.0, 0.2)
    assert dropout.magnitude == 0.0 and dropout.describe() == "position sensor drops out from 8 s for 0.2 s"
    assert dropout.to_dict() == {
        "kind": "sensor-dropout",
        "start": 8.0,
        "duration": 0.2,
        "sensor": "position",
        "magnitude": 0.0,
    }
    drop = Fault("supply-drop", 2.0, magnitude=0.5)
    assert drop.to_dict() == {
        "kind": "supply-drop",
        "start": 2.0,
        "duration": None,
        "sensor": None,
        "magnitude": 0.5,
    }
    assert drop.describe() == "supply pressure drops to 50 % of nominal from 2 s on"
    assert Fault("stuck-valve", 1.0).to_dict()["magnitude"] is None
    for kind, description in FAULT_KINDS.items():
        assert description and kind in {
            "sensor-dropout",
            "stuck-sensor",
            "noise-burst",
            "encoder-glitch",
            "stuck-valve",
            "slow-valve",
            "supply-drop",
            "load-step",
        }


def test_a_fault_from_a_table_with_units():
    burst = fault_from_table(
        {
            "kind": "noise-burst",
            "sensor": "pressure",
            "start": "8 s",
            "duration": "0.5 s",
            "magnitude": "20 kPa",
        },
        "faults[0]",
    )
    assert burst == Fault("noise-burst", 8.0, 0.5, "pressure", 20e3)
    assert fault_from_table(
        {"kind": "encoder-glitch", "start": "100 ms", "magnitude": "-0.2 mm"}, "f"
    ) == Fault("encoder-glitch", 0.1, math.inf, "position", -2e-4)
    assert (
        fault_from_table({"kind": "slow-valve", "start": "1 s", "magnitude": "10 Hz"}, "f").magnitude == 10.0
    )
    assert (
        fault_from_table({"kind": "supply-drop", "start": "1 s", "magnitude": "40 %"}, "f").magnitude == 0.4
    )
    assert (
        fault_from_table({"kind": "load-step", "start": "1 s", "magnitude": "0.02 kN"}, "f").magnitude == 20.0
    )


@pytest.mark.parametrize(
    "table, where",
    [
        ({"kind": "stuck-valve", "start": "1 s", "magntude": 1}, "runs.faults[2].magntude"),
        ({"start": "1 s"}, "runs.faults[2]"),
        ({"kind": "stuck-vale", "start": "1 s"}, "runs.faults[2].kind"),
        ({"kind": "stuck-valve"}, "runs.faults[2]"),
        ({"kind": "stuck-valve", "start": 1.0}, "runs.faults[2].start"),
        (
            {"kind": "noise-burst", "sensor": "force", "start": "1 s", "magnitude": "20 kPa"},
            "runs.faults[2].magnitude",
        ),
        ({"kind": "supply-drop", "start": "1 s", "magnitude": 1.5}, "runs.faults[2].magnitude"),
        ({"kind": "stuck-sensor", "start": "1 s", "duration": "-1 s"}, "runs.faults[2].duration"),
        ({"kind": "stuck-sensor", "start": "1 s", "magnitude": "1 mm"}, "runs.faults[2].magnitude"),
        ({"kind": "stuck-sensor", "start": "1 s", "sensor": "encoder"}, "runs.faults[2].sensor"),
        (
            {"kind": "load-step", "start": "1 s", "sensor": "force", "magnitude": "2 N"},
            "runs.faults[2].sensor",
        ),
    ],
)
def test_a_bad_fault_table_names_where_the_value_and_the_fix(table, where):
    with pytest.raises(ConfigError) as raised:
        fault_from_table(table, "runs.faults[2]")
    text = str(raised.value)
    assert f"`{where}" in text, text
    assert (
        "e.g." in text
        or "choose" in text
        or "give" in text
        or "remove" in text
        or "needs" in text
        or "did you mean" in text
        or "must" in text
    ), text
