"""The slider rig: its valve state, and the runners' splitting of the valve's lag."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from famsim import plant as plant_model
from famsim.config import load_plant
from famsim.integrate import method
from famsim.rigs import RIGS, slider
from famsim.simulate import simulate_open_loop


def _with_bandwidth(name: str, bandwidth: float):
    plant = load_plant(name)
    return plant.replace(valve=dataclasses.replace(plant.valve, bandwidth=bandwidth))


def test_rig_declares_its_signals():
    rig = RIGS["slider"]
    assert rig.state_names == ("contraction", "velocity", "pressure", "valve")
    assert len(rig.state_units) == rig.state_count == 4
    assert rig.input_names == ("command",) and rig.output_names == ("contraction", "pressure", "tension")


def test_valve_state_is_a_first_order_lag_in_the_rhs():
    plant = _with_bandwidth("pam-23mm-full", 100.0)
    p = plant.compiled()
    z = slider.initial_state(0.01, 0.02, 2e5, 3.0)
    rates = slider.rhs(0.0, z, 7.0, p)
    assert rates[3] == pytest.approx(2 * math.pi * 100.0 * (7.0 - 3.0), rel=1e-15)
    # the chamber sees the valve's state, not the command
    expected = plant_model.derivatives(0.0, 0.01, 0.02, 2e5, 3.0, p)
    np.testing.assert_array_equal(rates[:3], expected)


def test_without_lag_the_command_acts_at_once():
    p = load_plant("pam-23mm-full").compiled()
    z = slider.initial_state(0.01, 0.02, 2e5, -4.0)  # the valve state is ignored
    rates = slider.rhs(0.0, z, 7.0, p)
    np.testing.assert_array_equal(rates[:3], plant_model.derivatives(0.0, 0.01, 0.02, 2e5, 7.0, p))
    assert rates[3] == 0.0


def test_split_valve_lag_converges_to_the_coupled_rhs_at_first_order():
    """The fixed-step runner advances the valve exactly and holds it over each step: at
    first order in the coupling it approaches the rig's coupled ODE (solved here by scipy on
    slider.rhs at tight tolerances), halving the error as the step halves."""
    plant = _with_bandwidth("pam-23mm-linear", 50.0)
    p = plant.compiled()
    commands = np.array([6.0] * 20 + [-3.0] * 20)  # 40 ms of a step up and down
    period = 1e-3
    reference = solve_ivp(
        lambda t, z: slider.rhs(t, z, 6.0 if t < 0.02 else -3.0, p),
        (0.0, 0.04),
        slider.initial_state(),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        t_eval=[0.04],
        max_step=1e-4,
    )
    errors = []
    for dt in (1e-4, 5e-5, 2.5e-5):
        run = simulate_open_loop(plant, slider.initial_state(), commands, period, dt, record_period=period)
        errors.append(abs(run.pressure[-1] - reference.y[2, -1]))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert errors[-1] < 1e-3 * abs(reference.y[2, -1])
    assert all(0.8 < order < 1.3 for order in orders), (errors, orders)


def test_advance_holds_a_stuck_valve_exactly():
    plant = _with_bandwidth("pam-23mm-linear", 100.0)
    p = plant.compiled()
    a, b, c, stages = method("rk4").padded()
    state = slider.initial_state(0.005, 0.0, 1e5, 2.5)
    slider.advance(
        0.0,
        state[3],
        p.valve.lag_rate,
        p,
        1e-4,
        a,
        b,
        c,
        stages,
        10,
        slider.stage_rates(),
        state,
        np.empty((0, 4)),
        0,
        0,
    )
    assert state[3] == 2.5


def test_end_stop_holds_the_contraction_at_the_rated_stroke():
    """Festo rates its muscles to 25 % of L0; the presets' end stop holds them there, where
    the catalog's own force (and famsim's model) would still pull them further."""
    from famsim.quasistatic import equilibrium_contraction, max_stroke

    plant = load_plant("festo-dmsp-20")
    stop = plant.contraction_stop
    assert stop == pytest.approx(0.25 * plant.geometry.relaxed_length)
    free = plant.replace(contraction_stop=0.0)
    assert max_stroke(free, plant.fluid.rated_pressure) > stop  # without the stop it contracts past it
    assert max_stroke(plant, plant.fluid.rated_pressure) == stop
    assert equilibrium_contraction(plant, 50e3) == pytest.approx(
        equilibrium_contraction(free, 50e3)
    )  # below it
    fixed = simulate_open_loop(
        plant, slider.initial_state(), np.full(600, 10.0), 1e-3, 1e-4, record_period=1e-3
    )
    assert fixed.ok and fixed.contraction.max() == stop and fixed.velocity[-1] == 0.0
    reference = simulate_open_loop(
        plant, slider.initial_state(), np.full(600, 10.0), 1e-3, 1e-4, record_period=1e-3, method="RK45"
    )
    assert reference.ok and reference.contraction.max() == pytest.approx(stop, abs=1e-9)
    first = int(np.argmax(fixed.contraction >= stop))
    assert abs(first - int(np.argmax(reference.contraction >= stop - 1e-9))) <= 1  # they reach it together
