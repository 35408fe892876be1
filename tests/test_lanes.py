"""Runs in lock step (famsim.lanes) equal the single runs, run for run and bit for bit."""

from __future__ import annotations

import dataclasses
import re
from collections import namedtuple

import numpy as np
import pytest

from conftest import count_lane_batches
from famsim import lanes
from famsim.closed_loop import simulate_closed_loop, with_valve_bandwidth
from famsim.config import load_plant
from famsim.control import Controller, Gains
from famsim.lanes import lanes_refusal, simulate_lanes
from famsim.params import FrictionModel, StiffnessModel
from famsim.signal import EstimatorSettings, SensorSettings
from famsim.simulate import Status
from famsim.stand import realistic_stand
from famsim.trajectory import transition

LINEAR = with_valve_bandwidth(load_plant("pam-23mm-linear"), 100.0)
FULL = with_valve_bandwidth(load_plant("pam-23mm-full"), 100.0)
ESTIMATOR = EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0)
QSMC = Controller("qsmc", Gains(lam=40.0, eta=20.0, phi=0.05, kp=0.002), 1e-3, ESTIMATOR)
MOVE = transition(8e-3, 12e-3, 0.5)
STAND = SensorSettings(position_resolution=1e-6, position_noise=5e-6, pressure_noise=500.0, delay_samples=1)
GUIDED_FULL = FULL.replace(
    load=dataclasses.replace(
        FULL.load, guide_friction=2.0, guide_breakaway=2.6, stribeck_velocity=2e-3, stick_velocity=5e-4
    )
)


def _varied(plant, **factors):  # noqa: ANN001, ANN202 - a PlantParameters and its copy
    """``plant`` with tube and load fields scaled (``tube_stiffness=0.8``)."""
    for name, factor in factors.items():
        table, field = name.split("_", 1)
        part = getattr(plant, table)
        plant = plant.replace(**{table: dataclasses.replace(part, **{field: getattr(part, field) * factor})})
    return plant


def _assert_same_runs(results, plants, controllers, sensors, seeds, trajectory=MOVE):  # noqa: ANN001
    """Every lane is its single run: every column of every row, the status, the failure
    time and state, the message."""
    for index, result in enumerate(results):
        single = simulate_closed_loop(
            plants[index], controllers[index], trajectory, sensors=sensors[index], dt=1e-4, seed=seeds[index]
        )
        np.testing.assert_array_equal(result.record, single.record, err_msg=f"run {index}")
        assert result.status == single.status, index
        np.testing.assert_array_equal(result.failure_time, single.failure_time)
        np.testing.assert_array_equal(result.failure_state, single.failure_state)
        assert result.message == single.message


@pytest.mark.parametrize("width", [3, 16])
def test_linear_pam_lanes_are_their_single_runs(width):
    plants = [
        _varied(LINEAR, tube_stiffness=f, load_moving_mass=m)
        for f, m in ((0.8, 1.1), (1.0, 1.0), (1.2, 0.9), (0.9, 1.2), (1.1, 0.8))
    ]
    seeds = [3, 4, 5, 6, 7]
    results = simulate_lanes(plants, QSMC, MOVE, sensors=STAND, dt=1e-4, seeds=seeds, width=width)
    _assert_same_runs(results, plants, [QSMC] * 5, [STAND] * 5, seeds)
    assert all(result.ok for result in results)
    assert not np.array_equal(results[0].record, results[2].record)  # the plants and seeds differ


def test_full_pam_lanes_with_their_own_gains_and_command_path_are_their_single_runs():
    """The full model (Mooney-Rivlin tube with C3, friction, braid deformation, orifice
    valve), per-run gains, and the command path's quantizer, dead band and hysteresis."""
    plants = [_varied(FULL, tube_c1=f, load_moving_mass=1.0 / f) for f in (0.85, 1.0, 1.15, 0.95)]
    controllers = [
        dataclasses.replace(QSMC, gains=dataclasses.replace(QSMC.gains, kp=kp))
        for kp in (0.002, 0.003, 0.0015, 0.0025)
    ]
    shaped = dataclasses.replace(STAND, dac_resolution=0.01, valve_dead_band=0.2, valve_hysteresis=0.1)
    sensors = [shaped] * 4
    seeds = [11, 12, 13, 14]
    results = simulate_lanes(plants, controllers, MOVE, sensors=sensors, dt=1e-4, seeds=seeds)
    _assert_same_runs(results, plants, controllers, sensors, seeds)
    assert all(result.ok for result in results)


def test_lanes_that_fail_mid_batch_stop_where_their_single_runs_stop_and_the_others_go_on():
    """A light moving mass makes RK4 unstable at 0.1 ms: 1 g leaves the pressure range at
    14.3 ms, 0.1 g at 1.4 ms (each in the middle of a sample)."""
    plants = [
        _varied(LINEAR, load_moving_mass=0.002),  # 1 g
        LINEAR,
        _varied(LINEAR, tube_stiffness=1.1),
        _varied(LINEAR, load_moving_mass=0.0002),  # 0.1 g
        _varied(LINEAR, tube_stiffness=0.9),
    ]
    seeds = [1, 2, 3, 4, 5]
    results = simulate_lanes(plants, QSMC, MOVE, sensors=STAND, dt=1e-4, seeds=seeds)
    _assert_same_runs(results, plants, [QSMC] * 5, [STAND] * 5, seeds)
    assert [result.status for result in results] == [
        Status.NEGATIVE_PRESSURE,
        Status.SUCCESS,
        Status.SUCCESS,
        Status.NEGATIVE_PRESSURE,
        Status.SUCCESS,
    ]
    assert 0.0 < results[3].failure_time < results[0].failure_time < 0.05


def test_runs_the_lanes_do_not_have_run_singly_with_the_same_results():
    """A model-combination mix (linear and full PAM in one call: two batches), a plant term the
    lanes refuse (the Yeoh term) and an exact-state estimator each take their own path."""
    yeoh = FULL.replace(tube=dataclasses.replace(FULL.tube, c20=1e4))
    exact = dataclasses.replace(QSMC, estimator=EstimatorSettings(exact=True))
    plants = [LINEAR, FULL, yeoh, LINEAR]
    controllers = [QSMC, QSMC, QSMC, exact]
    results = simulate_lanes(plants, controllers, MOVE, sensors=STAND, dt=1e-4, seeds=[1, 2, 3, 4])
    _assert_same_runs(results, plants, controllers, [STAND] * 4, [1, 2, 3, 4])
    assert lanes_refusal(yeoh.compiled()).startswith("plant field tube.c20")


def test_the_refusal_names_unknown_fields_and_unsupported_models():
    mirror = LINEAR.compiled()
    assert lanes_refusal(mirror) is None
    assert lanes_refusal(FULL.compiled()) is None
    extended = namedtuple("Extended", (*mirror._fields, "new_term"))(*mirror, 1.0)
    assert "new_term is unknown" in lanes_refusal(extended)
    assert lanes_refusal(load_plant("ham-a12-full").compiled()) is None
    assert lanes_refusal(GUIDED_FULL.compiled()) is None
    piecewise = FULL.replace(
        tube=dataclasses.replace(FULL.tube, model=StiffnessModel.PIECEWISE, extension_stiffness=1e4)
    )
    assert "tube.model = 2: the lanes have the linear and Mooney-Rivlin tubes only" in lanes_refusal(
        piecewise.compiled()
    )


def test_the_lanes_passes_are_compiled_to_packed_simd_instructions():
    """The lanes exist to be vectorised: the passes of the right-hand side must compile to
    packed double-precision AVX operations (ymm or zmm registers). Compiled afresh here
    (numba cannot show the machine code of a cached function), with famsim's settings."""
    import numba

    params = FULL.compiled()
    width = 8
    q = np.empty((lanes.PREPARED_FIELDS, width))
    for lane in range(width):
        lanes.prepare_lane(q, lane, params, 1e-4)
    z, t, k = np.zeros((4, width)), np.ones((lanes._SCRATCH_ROWS, width)), np.zeros((3, 4, width))
    calls = {
        lanes._geometry_and_chamber: (q, 1, z, t),
        lanes._tube_and_friction: (q, 1, 1, t),
        lanes._acceleration: (q, 0, t, k, 0),
        lanes._hydraulic_geometry_and_chamber: (q, 1, z, t),
        lanes._pressure_rate: (q, 2, 1, t, k, 0),  # the servo valve with the flow effects
    }
    for function, arguments in calls.items():
        fresh = numba.njit(error_model="numpy", cache=False)(function.py_func)
        fresh(*arguments)
        assembly = "\n".join(fresh.inspect_asm().values())
        packed = re.findall(r"\bv(?:mul|add|sub|div)pd\s+[^\n]*%[yz]mm", assembly)
        assert len(packed) > 4, function.__name__


# ---- the HAM stand, the stand's effects, Coulomb friction, a delay of N samples -------------

HAM = with_valve_bandwidth(load_plant("ham-a12-full"), 100.0)
HAM_LINEAR = with_valve_bandwidth(load_plant("ham-a12-linear"), 100.0)
HAM_MOVE = transition(8e-3, 14e-3, 0.3)
PID = Controller("pid", Gains(kp=2000.0, ki=100.0, kd=4.0, derivative_pole=100.0), 1e-3, ESTIMATOR)
HAM_SMC = Controller("ham-smc", Gains(lam=60.0, eta=20.0, phi=0.05, kp=1.0), 1e-3, ESTIMATOR, model=HAM)


def _with(plant, **changes):  # noqa: ANN001, ANN202 - a PlantParameters and its copy
    """``plant`` with fields replaced (``valve_flow_asymmetry=0.1``)."""
    tables: dict[str, dict[str, object]] = {}
    for name, value in changes.items():
        table, field = name.split("_", 1)
        tables.setdefault(table, {})[field] = value
    return plant.replace(
        **{table: dataclasses.replace(getattr(plant, table), **f) for table, f in tables.items()}
    )


def test_ham_lanes_are_their_single_runs(monkeypatch):  # noqa: ANN001
    """The full HAM (Mooney-Rivlin tube with C3, seed friction, stretching braid, hydraulic
    chamber with entrained air, servo valve with its laminar band) and the linear HAM (rigid
    braid), under PID, the HAM SMC observing with the full model and qSMC, one lane with
    air-free oil and one too light for RK4 at 0.1 ms (it fails mid-run)."""
    plants = [
        _varied(HAM, tube_c1=0.85, load_moving_mass=1.1),
        HAM,
        _with(_varied(HAM, friction_coefficient=1.2), fluid_air_fraction=0.0),
        _varied(HAM, load_moving_mass=1e-4),
        _varied(HAM_LINEAR, tube_stiffness=0.9),
        HAM_LINEAR,
        _varied(HAM, load_damping=1.1),
    ]
    ham_qsmc = dataclasses.replace(QSMC, gains=Gains(lam=40.0, eta=20.0, phi=0.05, kp=2.0))
    controllers = [PID, HAM_SMC, PID, PID, PID, PID, ham_qsmc]
    seeds = [1, 2, 3, 4, 5, 6, 7]
    sensors = [STAND] * len(plants)
    batched = count_lane_batches(monkeypatch)
    results = simulate_lanes(plants, controllers, HAM_MOVE, sensors=sensors, dt=1e-4, seeds=seeds)
    assert sorted(batched) == [1, 1, 2, 3]  # by law and model: SMC, qSMC, PID on the linear and full HAM
    _assert_same_runs(results, plants, controllers, sensors, seeds, HAM_MOVE)
    assert [result.ok for result in results] == [True, True, True, False, True, True, True]
    # both of the servo valve's branches are met: venting within its 1 MPa laminar band
    # (P - P_t below it), filling turbulent (P_s - P above it)
    pressure, command = results[0].pressure, results[0].command
    assert command.min() < 0.0 < command.max()
    assert pressure.max() < 1e6 < HAM.fluid.supply_pressure - pressure.max()
    assert not np.array_equal(results[0].record, results[1].record)


def test_the_stands_flow_effects_and_guide_friction_in_lanes_are_their_single_runs(monkeypatch):  # noqa: ANN001
    """The valve's fill/vent asymmetry, the supply's droop and the stand's guide friction
    (Stribeck and breakaway terms, its exp and tanh) on each valve (linear, orifice, servo),
    each alone and together, an orifice valve's own critical pressure ratio, Coulomb friction
    on the full PAM, and the realistic stand (famsim.stand.realistic_stand) but for its
    timing jitter (tested on its own below): lanes with and without them run in batches of
    their own, every run its single run."""
    effects = {"valve_flow_asymmetry": -0.15, "valve_supply_droop": 0.05}
    guide = {"load_guide_friction": 2.0, "load_guide_breakaway": 2.6, "load_stribeck_velocity": 2e-3}
    stick = {"load_stick_velocity": 5e-4}
    coulomb = _with(FULL, friction_model=FrictionModel.COULOMB, friction_coefficient=0.1)
    realistic, realistic_sensors = realistic_stand(GUIDED_FULL, STAND)
    realistic_sensors = dataclasses.replace(realistic_sensors, timing_jitter=0.0)
    assert realistic.valve.critical_pressure_ratio > 0.0 and realistic.valve.supply_droop > 0.0
    plants = [
        _with(LINEAR, **effects),
        _with(LINEAR, **effects, **guide, **stick),
        _with(FULL, valve_flow_asymmetry=0.1),
        _with(FULL, valve_supply_droop=0.05, **guide, **stick),
        _with(FULL, load_guide_friction=3.0, load_stick_velocity=5e-4),  # no breakaway above F_c
        _with(coulomb, friction_smoothing_velocity=1e-3),
        _with(FULL, valve_critical_pressure_ratio=0.3),
        realistic,
        _with(HAM, **effects, load_guide_friction=4.0, load_guide_breakaway=5.2,
              load_stribeck_velocity=2e-3, load_stick_velocity=2e-3),
    ]  # fmt: skip
    controllers = [QSMC] * 8 + [PID]
    shaped = dataclasses.replace(STAND, dac_resolution=0.01, valve_dead_band=0.2, valve_hysteresis=0.1)
    sensors = [shaped] * 7 + [realistic_sensors, shaped]
    seeds = list(range(21, 30))
    trajectory = transition(8e-3, 12e-3, 0.3)
    for plant in plants:
        assert lanes_refusal(plant.compiled()) is None
    batched = count_lane_batches(monkeypatch)
    results = simulate_lanes(plants, controllers, trajectory, sensors=sensors, dt=1e-4, seeds=seeds)
    assert sum(batched) == len(plants)  # every run in lanes (batches by model codes)
    _assert_same_runs(results, plants, controllers, sensors, seeds, trajectory)
    assert all(result.ok for result in results)
    plain = simulate_closed_loop(FULL, QSMC, trajectory, sensors=sensors[3], dt=1e-4, seed=seeds[3])
    assert not np.array_equal(results[3].record, plain.record)  # the effects act


def _delayed(sensors: SensorSettings, samples: int) -> SensorSettings:
    """``sensors`` with a delay of ``samples`` samples."""
    return dataclasses.replace(sensors, delay_samples=samples)


def test_a_delay_of_n_samples_applies_each_command_n_samples_late(monkeypatch):  # noqa: ANN001
    """On a stand whose valve passes no flow the plant cannot feel the command, so the law
    computes the same commands whatever the delay: with a delay of N samples, the applied
    command (and the valve lag driven by it) is the undelayed run's N samples later, 0
    before; the plant's states are the same bits."""
    blind = [
        _with(LINEAR, valve_flow_gain=0.0),
        _varied(_with(LINEAR, valve_flow_gain=0.0), load_moving_mass=1.2),
    ]
    trajectory = transition(8e-3, 12e-3, 0.05)
    batched = count_lane_batches(monkeypatch)
    runs = {
        delay: simulate_lanes(blind, QSMC, trajectory, sensors=_delayed(STAND, delay), dt=1e-4, seeds=[5, 6])
        for delay in (0, 1, 2, 3)
    }
    assert batched == [2, 2, 2, 2]
    from famsim.closed_loop import COMMAND, VALVE

    for lane in range(2):
        undelayed = runs[0][lane].record
        assert np.count_nonzero(undelayed[:, COMMAND]) > 40  # the law acts
        for delay in (1, 2, 3):
            record = runs[delay][lane].record
            others = [column for column in range(record.shape[1]) if column not in (COMMAND, VALVE)]
            np.testing.assert_array_equal(record[:, others], undelayed[:, others])
            np.testing.assert_array_equal(record[:delay, COMMAND], 0.0)
            np.testing.assert_array_equal(record[delay:, COMMAND], undelayed[:-delay, COMMAND])
            np.testing.assert_array_equal(record[:delay, VALVE], 0.0)
            np.testing.assert_array_equal(record[delay:, VALVE], undelayed[:-delay, VALVE])
    # one sample of delay is the single run's (the identity above then holds for N = 2, 3)
    _assert_same_runs(runs[1], blind, [QSMC] * 2, [_delayed(STAND, 1)] * 2, [5, 6], trajectory)


def test_the_right_hand_side_in_lanes_is_famsims_at_every_branch():
    """The lanes' right-hand side against famsim.plant.derivatives at states chosen to meet
    every branch of every model (the stops, each valve's sides, its subsonic edge within
    0.5 % of equalisation, reverse flow, the servo valve's laminar band on both sides,
    saturated commands), one state a lane: the same bits. Pressures [Pa gauge]: the PAM's
    supply is 620 kPa (the linear valve's limit band 10 kPa), the HAM's 7 MPa (laminar below
    a 1 MPa drop)."""
    import itertools

    from famsim import plant as plant_model

    effects = {"valve_flow_asymmetry": 0.1, "valve_supply_droop": 0.05}
    guide = {"load_guide_friction": 2.0, "load_guide_breakaway": 2.6, "load_stribeck_velocity": 2e-3}
    stands = [
        (LINEAR, (5e3, 2e5, 6.15e5, 6.3e5)),
        (_with(LINEAR, **effects, **guide, load_stick_velocity=5e-4), (5e3, 2e5, 6.15e5)),
        (FULL, (1e2, 3e5, 6.2e5 - 1e2, 6.3e5)),
        (_with(FULL, valve_critical_pressure_ratio=0.3, **effects), (1e2, 3e5, 6.2e5 - 1e2, 6.3e5)),
        (_with(FULL, friction_model=FrictionModel.COULOMB, friction_smoothing_velocity=1e-3), (1e2, 3e5)),
        (HAM, (-1e3, 5e5, 3e6, 6.5e6, 7.2e6, 8.5e6)),
        (_with(HAM_LINEAR, fluid_air_fraction=0.0, **effects), (5e5, 3e6, 6.5e6, 7.2e6, 8.5e6)),
    ]
    for stand, pressures in stands:
        params = stand.compiled()
        states = list(
            itertools.product(
                (0.0, 5e-3, 2e-2), (-0.05, -1e-3, 0.0, 2e-4, 0.05), pressures, (-12.0, -4.0, 0.0, 3.0, 12.0)
            )
        )
        width = len(states)
        q = np.empty((lanes.PREPARED_FIELDS, width))
        for lane in range(width):
            lanes.prepare_lane(q, lane, params, 1e-4)
        z, t, k = np.zeros((4, width)), np.zeros((lanes._SCRATCH_ROWS, width)), np.zeros((3, 4, width))
        for lane, (x, v, p, u) in enumerate(states):
            t[lanes._SX, lane], t[lanes._SV, lane], t[lanes._SP, lane], z[3, lane] = x, v, p, u
        lanes._rates(q, np.array(lanes.model_codes(params), dtype=np.int64), z, t, k, 0)
        for lane, (x, v, p, u) in enumerate(states):
            expected = plant_model.derivatives(0.0, x, v, p, u, params)
            np.testing.assert_array_equal(k[:, 0, lane], expected, err_msg=f"{stand.tube.model} {x, v, p, u}")


@pytest.mark.parametrize("delay", [2, 3])
def test_a_delay_of_n_samples_in_lanes_is_the_single_runs(monkeypatch, delay):  # noqa: ANN001
    """With a delay of N = 2, 3 samples every lane is its single run, on the full PAM under
    qSMC and the full HAM under PID, and the runs do go in lanes (a refusal of
    ``delay_samples > 1`` in famsim.lanes fails here)."""
    sensors = dataclasses.replace(STAND, delay_samples=delay)
    plants = [_varied(FULL, tube_c1=0.9), FULL, HAM, _varied(HAM, load_moving_mass=1.2)]
    controllers = [QSMC, QSMC, PID, PID]
    seeds = [31, 32, 33, 34]
    batched = count_lane_batches(monkeypatch)
    results = simulate_lanes(plants, controllers, HAM_MOVE, sensors=sensors, dt=1e-4, seeds=seeds)
    assert batched == [2, 2]
    _assert_same_runs(results, plants, controllers, [sensors] * 4, seeds, HAM_MOVE)


# ---- timing jitter: each lane's update of a sample late by its own drawn steps ---------------


def _calibrated_stand(name: str):  # noqa: ANN202 - an ExperimentSpec
    from famsim.calibrate import calibrated_spec
    from famsim.experiments.spec import load_experiment

    return calibrated_spec(load_experiment(name))


@pytest.mark.parametrize("jitter", [None, 5e-4])
def test_timing_jitter_in_lanes_is_the_single_runs(monkeypatch, jitter):  # noqa: ANN001
    """The calibrated stands of the full PAM (pam-case-study-1) and the full HAM
    (ham-impedance): the realistic stand's 0.1 ms of controller timing jitter (each sample's
    update 0 or 1 integrator step late) with the fitted valve, guide friction, dead band and
    delay; and the same with 0.5 ms (0-5 steps late). Every lane its single run, every run
    in lanes (a refusal of timing jitter in famsim.lanes fails here), and the jitter acts:
    without it the records differ."""
    from famsim.signal import jitter_steps

    pam, ham = _calibrated_stand("pam-case-study-1"), _calibrated_stand("ham-impedance")
    pam_sensors, ham_sensors = pam.sensors, ham.sensors
    assert pam_sensors.timing_jitter > 0.0 and ham_sensors.timing_jitter > 0.0
    if jitter is not None:
        pam_sensors = dataclasses.replace(pam_sensors, timing_jitter=jitter)
        ham_sensors = dataclasses.replace(ham_sensors, timing_jitter=jitter)
    pam_qsmc = Controller("qsmc", QSMC.gains, pam.sample_period, pam.estimator)
    pam_pid = Controller("pid", Gains(kp=600.0, ki=50.0, kd=2.0, derivative_pole=100.0), pam.sample_period)
    ham_pid = Controller("pid", PID.gains, ham.sample_period, ham.estimator)
    plants = [pam.plant, _varied(pam.plant, load_moving_mass=1.2), pam.plant, ham.plant,
              _varied(ham.plant, tube_c1=0.9)]  # fmt: skip
    controllers = [pam_qsmc, pam_qsmc, pam_pid, ham_pid, ham_pid]
    sensors = [pam_sensors] * 3 + [ham_sensors] * 2
    seeds = [41, 42, 43, 44, 45]
    trajectory = transition(8e-3, 12e-3, 0.3)
    lates = jitter_steps(pam_sensors, 301, 1e-4, 10, seeds[0])
    assert lates.min() == 0 and lates.max() == round(pam_sensors.timing_jitter / 1e-4)  # late and on time
    batched = count_lane_batches(monkeypatch)
    results = simulate_lanes(plants, controllers, trajectory, sensors=sensors, dt=1e-4, seeds=seeds)
    assert sorted(batched) == [1, 2, 2]  # qSMC and PID on the PAM, PID on the HAM: every run in lanes
    _assert_same_runs(results, plants, controllers, sensors, seeds, trajectory)
    assert all(result.ok for result in results)
    steady = [dataclasses.replace(s, timing_jitter=0.0) for s in sensors]
    unjittered = simulate_lanes(plants, controllers, trajectory, sensors=steady, dt=1e-4, seeds=seeds)
    for result, plain in zip(results, unjittered, strict=True):
        assert not np.array_equal(result.record, plain.record)
