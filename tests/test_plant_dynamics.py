"""The plant in motion against closed forms: the piecewise tube's extension damping and
stiffness seen as a damped oscillation of a stretched muscle, and the hard stop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import with_changes
from famsim.config import load_plant
from famsim.params import FrictionModel, StiffnessModel
from famsim.rigs import slider
from famsim.simulate import simulate_open_loop

MASS, EXTENSION_STIFFNESS, EXTENSION_DAMPING, PULL = 0.5, 4e4, 6.0, 120.0  # kg, N/m, N s/m, N


def stretched_plant(load_damping: float = 0.0):
    """The full PAM with the piecewise tube, no friction, pulled past its rest length by a
    constant tension: below x = 0 only the extension spring and damper (and the closed,
    conservative gas column) act on the mass."""
    full = load_plant("pam-23mm-full")
    tube = dataclasses.replace(
        full.tube,
        model=StiffnessModel.PIECEWISE,
        extension_stiffness=EXTENSION_STIFFNESS,
        extension_damping=EXTENSION_DAMPING,
    )
    plant = dataclasses.replace(full, tube=tube)
    return with_changes(
        plant,
        friction={"model": FrictionModel.NONE},
        load={
            "moving_mass": MASS,
            "damping": load_damping,
            "disturbance_times": (0.0, 1.0),
            "disturbance_tensions": (PULL, PULL),
        },
    )


def peaks(time: np.ndarray, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of the local maxima of ``signal``, refined by a parabola."""
    inside = np.flatnonzero((signal[1:-1] > signal[:-2]) & (signal[1:-1] >= signal[2:])) + 1
    left, middle, right = signal[inside - 1], signal[inside], signal[inside + 1]
    shift = 0.5 * (left - right) / (left - 2 * middle + right)
    step = time[1] - time[0]
    return time[inside] + shift * step, middle - 0.25 * (left - right) * shift


def oscillation(plant, duration=0.6, dt=1e-4):
    equilibrium = -PULL / EXTENSION_STIFFNESS  # the gas column shifts it a little; the decay does not care
    z0 = slider.initial_state(equilibrium + 1e-3, 0.0, 0.0)
    commands = np.zeros(round(duration / 1e-3))
    result = simulate_open_loop(plant, z0, commands, 1e-3, dt)
    assert result.ok, result.message
    return result


def test_a_stretched_piecewise_muscle_rings_down_at_the_extension_damping():
    """A mass on a spring and damper: successive peaks of x - x_end fall by exp(-c/(2M) T_d),
    whatever the spring (here the extension stiffness plus the gas column)."""
    result = oscillation(stretched_plant())
    x = result.contraction
    assert np.all(x < 0.0)  # the whole run on the extension branch
    deviation = x - np.mean(x[-len(x) // 4 :])
    times, values = peaks(result.time, deviation)
    assert len(values) >= 4
    decay = np.log(values[:-1] / values[1:]) / np.diff(times)
    assert decay == pytest.approx(np.full_like(decay, EXTENSION_DAMPING / (2 * MASS)), rel=0.03)
    period = np.mean(np.diff(times))
    natural = 2 * math.pi / period
    assert natural**2 > EXTENSION_STIFFNESS / MASS  # the extension spring, stiffened by the gas


def test_the_load_damping_does_not_act_on_the_extension_branch():
    """The load's damping acts for x >= 0 only: a large one leaves the stretched ring-down alone."""
    gentle = oscillation(stretched_plant(load_damping=0.0), duration=0.2)
    heavy = oscillation(stretched_plant(load_damping=500.0), duration=0.2)
    np.testing.assert_array_equal(gentle.contraction, heavy.contraction)


def test_a_linear_tube_rests_on_its_hard_stop_and_leaves_it_when_filled():
    """Vented, the muscle is held at x = 0 against a pull; a filling command lifts it off."""
    plant = with_changes(
        load_plant("pam-23mm-linear"),
        load={"disturbance_times": (0.0, 1.0), "disturbance_tensions": (20.0, 20.0)},
    )
    held = simulate_open_loop(plant, slider.initial_state(0.0, 0.0, 0.0), np.zeros(50), 1e-3, 1e-4)
    assert held.ok and np.all(held.contraction == 0.0) and np.all(held.velocity == 0.0)
    lifted = simulate_open_loop(plant, slider.initial_state(0.0, 0.0, 0.0), np.full(100, 5.0), 1e-3, 1e-4)
    assert lifted.ok and lifted.contraction[-1] > 1e-4 and np.all(lifted.contraction >= 0.0)


def test_a_vented_muscle_returns_to_its_hard_stop_and_rests_there():
    """From 10 mm, vented under a 20 N pull, the linear PAM extends back and stops at x = 0."""
    plant = with_changes(
        load_plant("pam-23mm-linear"),
        load={"disturbance_times": (0.0, 1.0), "disturbance_tensions": (20.0, 20.0)},
    )
    from famsim.closed_loop import resting_state

    z0 = resting_state(plant.compiled(), 10e-3)
    result = simulate_open_loop(plant, z0, np.full(1000, -10.0), 1e-3, 2e-4)
    assert result.ok, result.message
    assert result.contraction[50] < 10e-3 - 1e-5  # it moves back at once
    assert result.contraction[-1] == 0.0 and result.velocity[-1] == 0.0
    assert np.all(result.contraction >= 0.0)


def test_the_end_stop_holds_a_muscle_pushed_against_it_and_releases_it():
    """At the end stop, pushed further (force > 0, velocity >= 0), the acceleration is zero;
    just inside it, or pulled back, it is the force over the mass."""
    from famsim.plant import acceleration, net_force

    plant = load_plant("festo-dmsp-20")
    p = plant.compiled()
    stop = p.contraction_stop
    assert stop > 0.0
    pressure = plant.fluid.supply_pressure
    assert net_force(0.0, stop, 0.0, pressure, p) > 0.0
    assert acceleration(0.0, stop, 0.0, pressure, p) == 0.0
    assert acceleration(0.0, stop, 0.01, pressure, p) == 0.0
    inside = stop * (1 - 1e-9)
    assert acceleration(0.0, inside, 0.0, pressure, p) == pytest.approx(
        net_force(0.0, inside, 0.0, pressure, p) / plant.load.moving_mass, rel=1e-12
    )
    assert acceleration(0.0, stop, -0.01, pressure, p) > 0.0  # moving away from it: free


def test_the_hard_stop_holds_only_a_mass_at_rest_on_it_and_pushed_against_it():
    """At x = 0 the acceleration is zero only while the mass does not move off (xd <= 0) and
    the net force pushes it in (F < 0); otherwise it is F / M, however small F or xd."""
    from scipy.optimize import brentq

    from famsim.plant import acceleration, net_force

    plant = with_changes(
        load_plant("pam-23mm-linear"),
        load={"disturbance_times": (0.0, 1.0), "disturbance_tensions": (20.0, 20.0)},
    )
    p = plant.compiled()
    mass = plant.load.moving_mass
    assert net_force(0.0, 0.0, 0.0, 0.0, p) < 0.0
    assert acceleration(0.0, 0.0, 0.0, 0.0, p) == 0.0  # vented, pulled onto the stop
    assert acceleration(0.0, 0.0, -0.01, 0.0, p) == 0.0
    # thrown off the stop (xd > 0) against the pull: decelerates at F / M
    assert acceleration(0.0, 0.0, 0.01, 0.0, p) == pytest.approx(
        net_force(0.0, 0.0, 0.01, 0.0, p) / mass, rel=1e-12
    )
    # a pressure whose force just exceeds the pull (by 0.3 N) lifts it at once
    lifting = brentq(lambda pressure: net_force(0.0, 0.0, 0.0, pressure, p) - 0.3, 0.0, 1e6, xtol=1e-9)
    assert acceleration(0.0, 0.0, 0.0, lifting, p) == pytest.approx(0.3 / mass, rel=1e-6)


@pytest.mark.parametrize("model, factor", [("TONDU_LOPEZ", 1.3), ("CHOU_HANNAFORD", 1.0)])
def test_with_an_end_model_the_chamber_the_dynamics_see_is_the_one_the_force_comes_from(model, factor):
    """chamber_volume's dV/dx is the derivative of its own V (a central difference here), and
    the force's pressure part is P dV/dx less the C3 term: F = -P dV/dL, the same chamber."""
    from famsim.muscle.end_effects import EndModel
    from famsim.muscle.stiffness import c3_constraint_force
    from famsim.plant import braid_state, chamber_volume, muscle_force

    # a rigid braid: with a stretching one the end models keep Gaylord's braid-stretch term
    # in dV/dx (plant.chamber_volume_at, a second-order approximation)
    plant = with_changes(
        load_plant("pam-23mm-full"),
        ends={"model": EndModel[model], "factor": factor},
        braid={"deformation": False},
    )
    p = plant.compiled()
    assert p.ends.model == int(EndModel[model])
    for x in (0.005, 0.015):
        step = 1e-7
        slope = (chamber_volume(x + step, 3e5, p)[0] - chamber_volume(x - step, 3e5, p)[0]) / (2 * step)
        assert chamber_volume(x, 3e5, p)[1] == pytest.approx(slope, rel=1e-6)
        area = (muscle_force(x, 0.0, 3e5, p) - muscle_force(x, 0.0, 0.0, p)) / 3e5
        length, braid = braid_state(x, 3e5, p)
        c3 = c3_constraint_force(1.0, length, braid, p.geometry.turns, p.tube.wall_thickness, p.tube.c3)
        assert area == pytest.approx(slope - c3, rel=1e-5)
