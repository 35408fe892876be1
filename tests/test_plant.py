"""The assembled plant: affine form, conservation laws, hard stop, saturation, loads."""

import math

import numpy as np
import pytest

from conftest import PRESETS, with_changes
from famsim.config import load_plant
from famsim.muscle.friction import relative_braid_velocity
from famsim.params import Mounting
from famsim.plant import (
    acceleration,
    affine_form,
    braid_state,
    chamber_volume,
    disturbance_tension,
    interaction_force,
    muscle_force,
)
from famsim.quasistatic import equilibrium_contraction, max_stroke
from famsim.rigs import slider
from famsim.simulate import simulate_open_loop


def seed_linear_pam_affine_form(plant, x, xd, xdd, pressure):
    """Seed 6.22 and 6.23 as printed, with L = L0 - x and Ld = -xd."""
    g = plant.geometry
    b, n, mass = g.braid_length, g.turns, plant.load.moving_mass
    length, length_rate = g.relaxed_length - x, -xd
    k, c = plant.tube.stiffness, plant.load.damping
    rt_psi = plant.fluid.gas_constant * plant.fluid.temperature * plant.valve.flow_gain
    f = (
        3 * length * pressure * length_rate / (2 * math.pi * n**2)
        + pressure
        * (3 * length**2 - b**2) ** 2
        * length_rate
        / (4 * math.pi * n**2 * (b**2 * length - length**3))
        - c * xdd
        - k * xd
    ) / mass
    g_seed = (3 * length**2 - b**2) / (b**2 * length - length**3) * rt_psi / mass
    return f, g_seed


@pytest.mark.parametrize(
    "state", [(0.005, 0.02, 3.0, 2e5), (0.02, -0.05, -10.0, 4e5), (0.03, 0.1, 25.0, 5.5e5)]
)
def test_linear_pam_affine_form_is_the_seeds_closed_form(state):
    """In the seed's setting (P absolute: P_atm -> 0, no dead volume, isothermal) famsim's f and g,
    computed from the model's own partial derivatives, equal seed 6.22 and 6.23."""
    plant = load_plant("pam-23mm-linear")
    plant = with_changes(plant, fluid={"atmospheric_pressure": 0.0, "polytropic_index": 1.0}, dead_volume=0.0)
    x, xd, xdd, pressure = state
    f, g = affine_form(0.0, x, xd, xdd, pressure, 1.0, plant.compiled())
    f_seed, g_seed = seed_linear_pam_affine_form(plant, x, xd, xdd, pressure)
    assert f == pytest.approx(f_seed, rel=1e-6, abs=1e-6 * abs(g_seed))
    assert g == pytest.approx(g_seed, rel=1e-7)


def rhs(time, z, command, p):
    """The rates of (x, xd, P) of the slider rig at the 3-state ``z`` (valve state = command;
    the presets have no valve lag, so the valve acts on the command at once)."""
    return slider.rhs(time, slider.initial_state(*z, command), command, p)[:3]


def flow_derivative_of_acceleration(p, time, z, command, h=1e-8):
    """d/dt of xdd along the simulated ODE: a central difference along the vector field."""
    zdot = rhs(time, z, command, p)
    ahead = z + h * zdot
    behind = z - h * zdot
    return (acceleration(time + h, *ahead, p) - acceleration(time - h, *behind, p)) / (2 * h)


def operating_state(plant):
    stroke = max_stroke(plant.compiled(), plant.fluid.rated_pressure)
    return np.array([0.4 * stroke, 0.02, 0.5 * plant.fluid.rated_pressure])


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_affine_form_matches_finite_differences_of_the_ode(name, side):
    """xddd = f + g u, held against the rate of change of the simulated acceleration, on
    both sides of the valve, for every preset (full models included)."""
    plant = load_plant(name)
    p = plant.compiled()
    z = operating_state(plant)
    commands = (2.0 * side, 6.0 * side)
    jerks = [flow_derivative_of_acceleration(p, 0.0, z, u) for u in commands]
    accel = acceleration(0.0, *z, p)
    f, g = affine_form(0.0, *z[:2], accel, z[2], side, p)
    g_numeric = (jerks[1] - jerks[0]) / (commands[1] - commands[0])
    f_numeric = jerks[0] - g_numeric * commands[0]
    assert g == pytest.approx(g_numeric, rel=1e-4)
    assert f == pytest.approx(f_numeric, rel=1e-4, abs=1e-4 * abs(g) * 10.0)


def test_affine_form_includes_time_varying_disturbance():
    plant = load_plant("ham-a12-linear")
    plant = with_changes(plant, load={"disturbance_times": (0.0, 1.0), "disturbance_tensions": (0.0, 400.0)})
    p = plant.compiled()
    z = operating_state(plant)
    jerk = flow_derivative_of_acceleration(p, 0.5, z, 3.0)
    f, g = affine_form(0.5, z[0], z[1], acceleration(0.5, *z, p), z[2], 1.0, p)
    assert f + 3.0 * g == pytest.approx(jerk, rel=1e-4)


def adiabatic_invariant(plant, result):
    p = plant.compiled()
    gamma = plant.fluid.polytropic_index
    atmosphere = plant.fluid.atmospheric_pressure
    volumes = np.array([chamber_volume(x, P, p)[0] for x, P in zip(result.contraction, result.pressure)])
    return (result.pressure + atmosphere) * volumes**gamma


@pytest.mark.parametrize("name", ["pam-23mm-full", "pam-39mm-linear"])
def test_closed_gas_chamber_keeps_p_v_gamma(name):
    """With the valve shut the gas is a closed polytropic system: P_abs V_t^gamma stays
    constant while the muscle swings, braid stretch included."""
    plant = load_plant(name)
    plant = with_changes(plant, fluid={"polytropic_index": 1.4})
    result = simulate_open_loop(
        plant.compiled(), slider.initial_state(0.0, 0.0, 3e5), np.zeros(50), 1e-3, 1e-5
    )
    assert result.ok
    assert np.ptp(result.contraction) > 5e-3  # it really moved
    invariant = adiabatic_invariant(plant, result)
    assert np.ptp(invariant) / invariant[0] < 1e-8


@pytest.mark.parametrize("name", ["ham-a12-full", "ham-a15-linear"])
def test_closed_liquid_chamber_keeps_its_mass(name):
    """Pure liquid (no air) with the valve shut: dP = -beta dV/V, so P + beta ln V_t is constant."""
    plant = load_plant(name)
    plant = with_changes(plant, fluid={"air_fraction": 0.0})
    p = plant.compiled()
    # oil is stiff: start 10 um off the equilibrium at 3 MPa (a millimetre would cavitate it)
    start = equilibrium_contraction(p, 3e6, external_tension=0.0) - 1e-5
    result = simulate_open_loop(p, slider.initial_state(start, 0.0, 3e6), np.zeros(20), 1e-3, 1e-6)
    assert result.ok
    assert np.ptp(result.pressure) > 1e3  # the oil column rang
    volumes = np.array([chamber_volume(x, P, p)[0] for x, P in zip(result.contraction, result.pressure)])
    invariant = result.pressure + plant.fluid.bulk_modulus * np.log(volumes)
    assert np.ptp(invariant) < 1e-6 * np.ptp(result.pressure)


def test_hard_stop_holds_a_vented_muscle_at_rest():
    """Gravity pulls a hanging load toward x < 0; only the stop keeps it at x = 0."""
    plant = with_changes(
        load_plant("pam-23mm-linear"), load={"moving_mass": 2.0, "mounting": Mounting.HANGING}
    )
    result = simulate_open_loop(plant.compiled(), slider.initial_state(), np.full(100, -10.0), 1e-3, 1e-4)
    assert result.ok
    assert np.all(result.contraction == 0.0) and np.all(result.velocity == 0.0)


def test_command_saturates_at_the_valve_limit():
    plant = load_plant("ham-a15-full")
    p = plant.compiled()
    z = operating_state(plant)
    limit = plant.valve.max_command
    assert np.array_equal(rhs(0.0, z, 3 * limit, p), rhs(0.0, z, limit, p))
    assert np.array_equal(rhs(0.0, z, -3 * limit, p), rhs(0.0, z, -limit, p))
    assert not np.array_equal(rhs(0.0, z, 0.5 * limit, p), rhs(0.0, z, limit, p))


def test_loads_gravity_spring_and_scripted_disturbance():
    plant = load_plant("pam-23mm-linear")
    loaded = with_changes(
        plant,
        load={
            "mounting": Mounting.HANGING,
            "environment_stiffness": 1e4,
            "environment_rest_contraction": 0.01,
            "disturbance_times": (1.0, 2.0, 4.0),
            "disturbance_tensions": (0.0, 50.0, -10.0),
        },
    )
    p = loaded.compiled()
    assert disturbance_tension(0.5, p) == 0.0
    assert disturbance_tension(1.5, p) == pytest.approx(25.0)
    assert disturbance_tension(3.0, p) == pytest.approx(20.0)
    assert disturbance_tension(9.0, p) == pytest.approx(-10.0)
    assert interaction_force(1.5, 0.02, p) == pytest.approx(1e4 * 0.01 + 25.0)
    z = np.array([0.02, 0.0, 3e5])
    free = rhs(1.5, z, 0.0, plant.compiled())[1]
    held = rhs(1.5, z, 0.0, p)[1]
    mass = plant.load.moving_mass
    assert (free - held) * mass == pytest.approx(mass * 9.80665 + 1e4 * 0.01 + 25.0, rel=1e-12)


def test_the_mirror_built_twice_gives_the_same_rhs():
    """The compiled mirror is a pure function of the parameters: two builds give the same rhs
    (core migration: the array/tuple parameter forms are gone; the mirror is the one form)."""
    plant = load_plant("ham-a12-full")
    p = plant.compiled()
    z = operating_state(plant)
    assert np.array_equal(rhs(0.0, z, 4.0, p), rhs(0.0, z, 4.0, load_plant("ham-a12-full").compiled()))


@pytest.mark.parametrize("name", ["ham-a12-linear", "pam-23mm-full"])
def test_damping_and_friction_oppose_the_motion(name):
    """Moving either way, the muscle's force changes by -(c v + mu_k N A_b P v_rel) (seed form)."""
    plant = load_plant(name)
    p = plant.compiled()
    x, pressure = operating_state(plant)[[0, 2]]
    at_rest = muscle_force(x, 0.0, pressure, p)
    fr = plant.friction
    for velocity in (0.05, -0.05):
        sliding = relative_braid_velocity(velocity, *braid_state(x, pressure, p))
        expected = (
            plant.load.damping * velocity
            + fr.coefficient * fr.contact_points * fr.contact_area * pressure * sliding
        )
        assert at_rest - muscle_force(x, velocity, pressure, p) == pytest.approx(expected, rel=1e-9)
        assert (at_rest - muscle_force(x, velocity, pressure, p)) * velocity > 0  # dissipates


@pytest.mark.parametrize("name", ["pam-23mm-full", "pam-23mm-linear", "ham-a15-full"])
def test_a_negative_command_vents_and_a_positive_one_fills(name):
    plant = load_plant(name)
    p = plant.compiled()
    z = operating_state(plant)
    z[1] = 0.0
    shut = rhs(0.0, z, 0.0, p)[2]
    assert rhs(0.0, z, -5.0, p)[2] < shut < rhs(0.0, z, 5.0, p)[2]
