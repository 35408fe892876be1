"""famsim.interop.control: rigs as python-control systems, their equilibria and linearisations.

The linearisation is held to plain central differences of the rigs' compiled right-hand
sides written out here (the module uses Richardson-extrapolated ones and states some rows
exactly), and the linear model's responses to a step of 1% of the stroke to the nonlinear
rig's, integrated by python-control on :func:`to_nlsys`'s system.
"""

from __future__ import annotations

import importlib.util
import math
import sys

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

control = pytest.importorskip("control")

from famsim.closed_loop import with_valve_bandwidth  # noqa: E402
from famsim.config import load_plant  # noqa: E402
from famsim.interop import control as ic  # noqa: E402
from famsim.preflight import holdable_stroke  # noqa: E402
from famsim.rigs import antagonist, slider  # noqa: E402
from famsim.rigs.antagonist_file import load_rig  # noqa: E402

PLANT = with_valve_bandwidth(load_plant("pam-23mm-full"), 100.0)  # pam-case-study-1's stand
STROKE = holdable_stroke(PLANT)
JOINT = load_rig("joint-pam-23mm")


def central_differences(function, point: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Plain central differences, one column per entry of ``point``."""
    columns = []
    for j, step in enumerate(steps):
        up, down = point.copy(), point.copy()
        up[j] += step
        down[j] -= step
        columns.append((function(up) - function(down)) / (2.0 * step))
    return np.array(columns).T


def check_against_differences(rig_name: str, params, point, state_scale, input_scale) -> None:
    compiled = ic.rig_parameters(rig_name, params)
    z0, u0 = point.state, point.input
    if rig_name == "slider":
        rhs = lambda z, u: slider.rhs(0.0, z, float(u[0]), compiled)  # noqa: E731
    else:
        rhs = lambda z, u: antagonist.rhs(0.0, z, u, compiled)  # noqa: E731
    expected_a = central_differences(lambda z: rhs(z, u0), z0, 1e-6 * np.asarray(state_scale))
    expected_b = central_differences(lambda u: rhs(z0, u), u0, 1e-6 * np.asarray(input_scale))
    a, b, _, _ = ic.jacobians(rig_name, params, point)
    for got, expected in ((a, expected_a), (b, expected_b)):
        nonzero = np.abs(expected) > 1e-9 * np.abs(expected).max()
        assert np.all(np.abs(got[nonzero] - expected[nonzero]) <= 1e-6 * np.abs(expected[nonzero]))
        assert np.all(np.abs(got[~nonzero]) <= 1e-9 * np.abs(expected).max())
    # the state-space model is those matrices (all states kept: the valve lags)
    linear = ic.linearize(rig_name, params, point)
    np.testing.assert_array_equal(linear.A, a)
    np.testing.assert_array_equal(linear.B, b)
    assert tuple(linear.state_labels) == ic._rig(rig_name).state_names


SLIDER_SCALES = ([0.15, 1.0, 620e3, 10.0], [10.0])
JOINT_SCALES = ([1.0, 1.0, 620e3, 620e3, 10.0, 10.0], [10.0, 10.0])


def test_slider_linearisation_matches_central_differences_at_rest_and_moving():
    rest = ic.equilibrium("slider", PLANT, STROKE / 2)
    check_against_differences("slider", PLANT, rest, *SLIDER_SCALES)
    moving = ic.operating_point("slider", [0.012, 0.03, 2.5e5, 2.0], [3.0])
    check_against_differences("slider", PLANT, moving, *SLIDER_SCALES)


def test_joint_linearisation_matches_central_differences_at_rest_and_moving():
    rest = ic.equilibrium("antagonist", JOINT, 0.1, co_contraction=400e3)
    check_against_differences("antagonist", JOINT, rest, *JOINT_SCALES)
    moving = ic.operating_point("antagonist", [-0.2, 0.5, 1.5e5, 2.5e5, 1.0, -2.0], [2.0, -3.0])
    check_against_differences("antagonist", JOINT, moving, *JOINT_SCALES)


def test_the_valve_kink_takes_the_chosen_side():
    """At rest the valve sits at 0 V, where the orifice's fill and vent gains differ."""
    rest = ic.equilibrium("slider", PLANT, STROKE / 2)
    from famsim import plant as plant_model

    p = PLANT.compiled()
    pressure = rest.state[slider.PRESSURE]
    fill = plant_model.pressure_rate_coefficients(rest.state[0], 0.0, pressure, 1.0, p)[1]
    vent = plant_model.pressure_rate_coefficients(rest.state[0], 0.0, pressure, -1.0, p)[1]
    assert fill > 2.0 * vent  # a real asymmetry, not a rounding
    for side, gain in (("fill", fill), ("vent", vent), ("mean", 0.5 * (fill + vent))):
        a = ic.linearize("slider", PLANT, rest, valve_side=side).A
        assert a[slider.PRESSURE, slider.VALVE] == pytest.approx(gain, rel=1e-8)


def test_without_valve_lag_the_valve_state_is_left_out():
    plant = with_valve_bandwidth(PLANT, 0.0)
    rest = ic.equilibrium("slider", plant, STROKE / 2)
    linear = ic.linearize("slider", plant, rest)
    assert list(linear.state_labels) == ["contraction", "velocity", "pressure"]
    a, _, _, _ = ic.jacobians("slider", plant, rest)
    np.testing.assert_array_equal(linear.A, a[:3, :3])
    assert not np.any(a[:, 3])  # the valve state neither moves nor acts
    # the command acts on the chamber as the lagging valve's state does
    lagging = ic.linearize("slider", PLANT, ic.equilibrium("slider", PLANT, STROKE / 2))
    assert linear.B[2, 0] == pytest.approx(lagging.A[2, 3], rel=1e-9)
    assert np.linalg.matrix_rank(control.ctrb(linear.A, linear.B)) == 3


def test_zero_order_hold_is_the_matrix_exponential():
    rest = ic.equilibrium("slider", PLANT, STROKE / 2)
    continuous = ic.linearize("slider", PLANT, rest)
    discrete = ic.linearize("slider", PLANT, rest, sample_period=1e-3)
    n = continuous.A.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n:] = continuous.A * 1e-3, continuous.B * 1e-3
    exact = scipy.linalg.expm(block)
    np.testing.assert_allclose(discrete.A, exact[:n, :n], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(discrete.B, exact[:n, n:], rtol=1e-9, atol=1e-12)
    assert discrete.dt == 1e-3
    with pytest.raises(ValueError, match="sample period must be positive"):
        ic.zero_order_hold(continuous, 0.0)


def _nonlinear(system, times, u, z0):
    return control.input_output_response(
        system,
        times,
        u,
        z0,
        solve_ivp_method="LSODA",
        solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12, "max_step": 1e-3},
    )


def test_free_response_to_a_step_of_one_percent_of_stroke_matches_the_nonlinear_rig():
    """Released 1% of the stroke past mid-stroke with the valve closed: the linear model's
    contraction within 2% of the step of the nonlinear rig's over the first second."""
    rest = ic.equilibrium("slider", PLANT, STROKE / 2)
    linear = ic.linearize("slider", PLANT, rest)
    step = 0.01 * STROKE
    times = np.linspace(0.0, 1.0, 1001)
    z0 = rest.state.copy()
    z0[slider.CONTRACTION] += step
    nonlinear = _nonlinear(ic.to_nlsys("slider", PLANT), times, np.zeros_like(times), z0)
    deviation = nonlinear.outputs[0] - rest.state[slider.CONTRACTION]
    predicted = control.initial_response(linear, times, z0 - rest.state).outputs[0]
    assert np.abs(deviation).max() > 0.9 * step  # it moved
    assert np.abs(predicted - deviation).max() <= 0.02 * step


def test_closed_loop_step_of_one_percent_of_stroke_matches_the_nonlinear_rig():
    """A set-point step of 1% of the stroke under a state feedback designed on the model: the
    command only fills (so the fill side's linearisation is the one that holds), and the
    linear closed loop's contraction is within 2% of the step of the nonlinear one's."""
    rest = ic.equilibrium("slider", PLANT, STROKE / 2)
    linear = ic.linearize("slider", PLANT, rest, valve_side="fill")
    gain, _, _ = control.lqr(linear, np.diag([1e8, 1.0, 1e-12, 0.0]), np.array([[400.0]]))
    step = 0.01 * STROKE
    target = np.array([1.0, 0.0, -linear.A[1, 0] / linear.A[1, 2], 0.0]) * step  # the model's new rest

    def command(z: np.ndarray) -> float:
        return float(rest.input[0] - gain[0] @ (z - rest.state - target))

    rhs = ic.rhs_function("slider", PLANT)
    times = np.linspace(0.0, 1.0, 1001)
    solution = solve_ivp(
        lambda t, z: rhs(t, z, command(z)),
        (0.0, 1.0),
        rest.state,
        t_eval=times,
        method="LSODA",
        rtol=1e-10,
        atol=1e-12,
        max_step=1e-3,
    )
    commands = np.array([command(z) for z in solution.y.T])
    assert commands.min() > -1e-6 and commands.max() > 0.1  # fills, never vents
    closed = control.ss(linear.A - linear.B @ gain, linear.B @ gain @ target.reshape(-1, 1), np.eye(4), 0)
    predicted = control.forced_response(closed, times, np.ones_like(times)).outputs[0]
    deviation = solution.y[0] - rest.state[slider.CONTRACTION]
    assert deviation[-1] == pytest.approx(step, rel=0.05)
    assert np.abs(predicted - deviation).max() <= 0.02 * step


def test_the_nonlinear_system_is_the_rigs_rhs_with_named_signals():
    system = ic.to_nlsys("slider", PLANT)
    assert list(system.state_labels) == ["contraction", "velocity", "pressure", "valve"]
    assert list(system.input_labels) == ["command"]
    assert list(system.output_labels) == ["contraction", "pressure", "tension"]
    z = np.array([0.012, 0.03, 2.5e5, 2.0])
    np.testing.assert_array_equal(
        system.updfcn(0.0, z, np.array([3.0]), system.params), slider.rhs(0.0, z, 3.0, PLANT.compiled())
    )
    joint = ic.to_nlsys("antagonist", JOINT)
    assert list(joint.input_labels) == ["flexor_command", "extensor_command"]
    unbound = ic.to_nlsys("slider")
    with pytest.raises(ValueError, match="has no parameters"):
        _nonlinear(unbound, np.linspace(0, 0.01, 3), np.zeros(3), z)
    bound = control.input_output_response(
        unbound, np.linspace(0, 0.01, 3), np.zeros(3), z, params={ic.PARAMETERS_KEY: PLANT.compiled()}
    )
    assert np.all(np.isfinite(bound.states))


def test_an_operating_point_that_cannot_be_held_is_refused_clearly():
    with pytest.raises(ValueError, match=r"cannot hold a contraction of 45 mm.*holds at most 34 mm at rest"):
        ic.equilibrium("slider", PLANT, 0.045)
    with pytest.raises(ValueError, match="below the hard stop"):
        ic.equilibrium("slider", PLANT, -0.001)
    with pytest.raises(ValueError, match="not inside the joint's limits"):
        ic.equilibrium("antagonist", JOINT, math.radians(60.0), co_contraction=400e3)
    with pytest.raises(ValueError, match="cannot be shared by the two chambers"):
        ic.equilibrium("antagonist", JOINT, 0.1, co_contraction=2000e3)
    with pytest.raises(ValueError, match="needs co_contraction"):
        ic.equilibrium("antagonist", JOINT, 0.1)
    with pytest.raises(ValueError, match="hard stop at 0 mm, where it is not differentiable"):
        ic.linearize("slider", PLANT, ic.equilibrium("slider", PLANT, 0.0))


def test_the_equilibrium_is_at_rest():
    for rig_name, params, point in (
        ("slider", PLANT, ic.equilibrium("slider", PLANT, 0.0118)),
        ("antagonist", JOINT, ic.equilibrium("antagonist", JOINT, -0.2, co_contraction=500e3)),
    ):
        rates = ic.rhs_function(rig_name, params)(0.0, point.state, point.input)
        scale = np.array(SLIDER_SCALES[0] if rig_name == "slider" else JOINT_SCALES[0])
        assert np.all(np.abs(rates) <= 1e-6 * scale)


def test_a_clear_message_without_python_control(monkeypatch):
    """The module imported where python-control is missing names the extra to install."""
    monkeypatch.setitem(sys.modules, "control", None)
    spec = importlib.util.spec_from_file_location("famsim_interop_control_copy", ic.__file__)
    module = importlib.util.module_from_spec(spec)
    with pytest.raises(ImportError, match=r"pip install 'famsim\[interop\]'"):
        spec.loader.exec_module(module)
