"""Runs in lock step (famsim.lanes) equal the single runs, run for run and bit for bit."""

from __future__ import annotations

import dataclasses
import re
from collections import namedtuple

import numpy as np
import pytest

from famsim import lanes
from famsim.closed_loop import simulate_closed_loop, with_valve_bandwidth
from famsim.config import load_plant
from famsim.control import Controller, Gains
from famsim.lanes import lanes_refusal, simulate_lanes
from famsim.signal import EstimatorSettings, SensorSettings
from famsim.simulate import Status
from famsim.trajectory import transition

LINEAR = with_valve_bandwidth(load_plant("pam-23mm-linear"), 100.0)
FULL = with_valve_bandwidth(load_plant("pam-23mm-full"), 100.0)
ESTIMATOR = EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0)
QSMC = Controller("qsmc", Gains(lam=40.0, eta=20.0, phi=0.05, kp=0.002), 1e-3, ESTIMATOR)
MOVE = transition(8e-3, 12e-3, 0.5)
STAND = SensorSettings(position_resolution=1e-6, position_noise=5e-6, pressure_noise=500.0, delay_samples=1)


def _varied(plant, **factors):  # noqa: ANN001, ANN202 - a PlantParameters and its copy
    """``plant`` with tube and load fields scaled (``tube_stiffness=0.8``)."""
    for name, factor in factors.items():
        table, field = name.split("_", 1)
        part = getattr(plant, table)
        plant = plant.replace(**{table: dataclasses.replace(part, **{field: getattr(part, field) * factor})})
    return plant


def _assert_same_runs(results, plants, controllers, sensors, seeds):  # noqa: ANN001
    """Every lane is its single run: every column of every row, the status, the failure
    time and state, the message."""
    for index, result in enumerate(results):
        single = simulate_closed_loop(
            plants[index], controllers[index], MOVE, sensors=sensors[index], dt=1e-4, seed=seeds[index]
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
    ham = load_plant("ham-a12-full").compiled()
    assert "fluid.kind" in lanes_refusal(ham) or "valve.model" in lanes_refusal(ham)
    guided = FULL.replace(
        load=dataclasses.replace(FULL.load, guide_friction=2.0, stick_velocity=5e-4)
    ).compiled()
    assert lanes_refusal(guided).startswith("plant field load.guide_friction = 2.0")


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
        lanes._acceleration: (q, t, k, 0),
    }
    for function, arguments in calls.items():
        fresh = numba.njit(error_model="numpy", cache=False)(function.py_func)
        fresh(*arguments)
        assembly = "\n".join(fresh.inspect_asm().values())
        packed = re.findall(r"\bv(?:mul|add|sub|div)pd\s+[^\n]*%[yz]mm", assembly)
        assert len(packed) > 4, function.__name__
