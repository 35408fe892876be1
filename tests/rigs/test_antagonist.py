"""The antagonistic joint against independent calculations (docs/joint.md)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from famsim import plant as plant_model
from famsim.config import load_plant
from famsim.integrate import method
from famsim.params import STANDARD_GRAVITY
from famsim.rigs import antagonist as joint
from famsim.rigs.antagonist_file import load_rig


@pytest.fixture(scope="module")
def rig():
    return load_rig("joint-pam-23mm")


def _static_force(muscle, contraction, pressure):
    """The muscle's static force [N] from famsim's plant, on a muscle without its stand."""
    vector = joint.muscle_alone(muscle).compiled()
    return plant_model.muscle_force(contraction, 0.0, pressure, vector)


def _torque_written_here(rig, angle, flexor_pressure, extensor_pressure):
    """Quasi-static torque [N m] from the muscles' static forces, kinematics and slack as
    docs/joint.md states them, written independently of the rig module."""
    r = rig.pulley_radius
    flexor = max(_static_force(rig.flexor, rig.flexor_precontraction + r * angle, flexor_pressure), 0.0)
    extensor = max(
        _static_force(rig.extensor, rig.extensor_precontraction - r * angle, extensor_pressure), 0.0
    )
    gravity = rig.link_mass * STANDARD_GRAVITY * rig.com_distance * math.sin(angle + rig.angle_offset)
    return r * (flexor - extensor) - gravity


def test_joint_stiffness_rises_with_the_pressure_sum_and_matches_the_torque_slope(rig):
    p = rig.parameters()
    stiffnesses = []
    for total in (100e3, 300e3, 600e3, 900e3):
        flexor, extensor = joint.resting_pressures(p, 0.0, total)
        assert flexor == pytest.approx(extensor, rel=1e-6)  # symmetric rig: equal pressures at theta = 0
        h = 1e-5  # rad
        slope = (
            _torque_written_here(rig, h, flexor, extensor) - _torque_written_here(rig, -h, flexor, extensor)
        ) / (2 * h)
        stiffness = joint.joint_stiffness(0.0, flexor, extensor, p)
        assert stiffness == pytest.approx(-slope, rel=1e-4)
        stiffnesses.append(stiffness)
    assert all(later > earlier for earlier, later in zip(stiffnesses, stiffnesses[1:]))
    assert stiffnesses[-1] > 2.0 * stiffnesses[0]


def test_the_angle_held_by_a_pressure_difference_is_the_quasi_static_torque_balance(rig):
    p = rig.parameters()._replace(damping=2.0, valve_bandwidth=0.0)  # damped: settles in a few seconds
    a, b, c, stages = method("rk4").padded()
    work = joint.work_array()
    z = joint.resting_state(p, 0.0, 400e3)
    dt = 1e-4
    # fill the flexor and vent the extensor for 50 ms, then close both valves and let it settle
    assert joint.advance(0.0, 4.0, -4.0, p, dt, a, b, c, stages, 500, z, work) == (0, 500)
    assert joint.advance(0.05, 0.0, 0.0, p, dt, a, b, c, stages, 40_000, z, work) == (0, 40_000)
    assert abs(z[joint.RATE]) < 1e-6
    assert p.angle_min < z[joint.ANGLE] < p.angle_max and z[joint.ANGLE] > 0.05  # flexed, off the stops
    balance = brentq(
        lambda angle: _torque_written_here(rig, angle, z[2], z[3]), p.angle_min, p.angle_max, xtol=1e-12
    )
    assert z[joint.ANGLE] == pytest.approx(balance, abs=1e-6)


def test_a_slack_tendon_carries_no_tension_and_the_other_muscle_moves_the_joint_alone(rig):
    p = rig.parameters()
    angle, extensor_pressure = 0.3, 300e3
    flexor_contraction = rig.flexor_precontraction + rig.pulley_radius * angle
    assert _static_force(rig.flexor, flexor_contraction, 0.0) < 0.0  # it would have to push
    flexor, extensor = joint.tensions(angle, 0.0, 0.0, extensor_pressure, p)
    assert flexor == 0.0
    assert extensor == pytest.approx(
        _static_force(
            rig.extensor, rig.extensor_precontraction - rig.pulley_radius * angle, extensor_pressure
        )
    )
    z = np.array([angle, 0.0, 0.0, extensor_pressure, 0.0, 0.0])
    alone = _torque_written_here(rig, angle, 0.0, extensor_pressure)
    assert joint.rhs(0.0, z, (0.0, 0.0), p)[joint.RATE] == pytest.approx(alone / rig.inertia, rel=1e-12)
    assert joint.outputs(0.0, z, p)[3] == 0.0


def test_hard_stops_hold_the_link_at_the_joint_limits(rig):
    p = rig.parameters()._replace(valve_bandwidth=0.0)
    a, b, c, stages = method("rk4").padded()
    z = joint.resting_state(p, 0.0, 400e3)
    assert joint.advance(0.0, 10.0, -10.0, p, 1e-4, a, b, c, stages, 10_000, z, joint.work_array())[0] == 0
    assert z[joint.ANGLE] == p.angle_max and z[joint.RATE] == 0.0


def _conservative_rig():
    """Two linear PAMs (no friction, rigid braid), adiabatic air, no joint damping."""
    muscle = load_plant("pam-23mm-linear")
    muscle = muscle.replace(fluid=dataclasses.replace(muscle.fluid, polytropic_index=1.4))
    rig = load_rig("joint-pam-23mm")
    return rig.replace(flexor=muscle, extensor=muscle, damping=0.0, valve_bandwidth=0.0)


def _chamber_volume(muscle, contraction):
    """``V(L) + V_d`` [m^3] from the braid geometry (MODEL.md section 2)."""
    g = muscle.geometry
    length = g.relaxed_length - contraction
    return length * (g.braid_length**2 - length**2) / (4 * math.pi * g.turns**2) + muscle.dead_volume


def _energy_and_invariants(rig, z):
    """Mechanical energy [J] (kinetic, gravity, tube springs, gas) and each chamber's
    ``P_abs V^gamma``: closed-form, for the conservative rig."""
    energy = 0.5 * rig.inertia * z[1] ** 2 + rig.link_mass * STANDARD_GRAVITY * rig.com_distance * (
        1 - math.cos(z[0])
    )
    invariants = []
    for muscle, x0, sign, pressure in (
        (rig.flexor, rig.flexor_precontraction, 1.0, z[2]),
        (rig.extensor, rig.extensor_precontraction, -1.0, z[3]),
    ):
        contraction = x0 + sign * rig.pulley_radius * z[0]
        volume = _chamber_volume(muscle, contraction)
        gamma, atmosphere = muscle.fluid.polytropic_index, muscle.fluid.atmospheric_pressure
        constant = (pressure + atmosphere) * volume**gamma
        invariants.append(constant)
        # the gas with the atmosphere around it: dU = -P_gauge dV
        energy += (
            0.5 * muscle.tube.stiffness * contraction**2
            + constant * volume ** (1 - gamma) / (gamma - 1)
            + (atmosphere * volume)
        )
    return energy, invariants


def _run(rig, dt, duration=0.4):
    """The largest energy drift [J] and invariant drift [-] over a free swing, sampled every 10 ms."""
    p = rig.parameters()
    a, b, c, stages = method("rk4").padded()
    z = np.array([0.2, 0.0, 300e3, 300e3, 0.0, 0.0])
    energy0, invariants0 = _energy_and_invariants(rig, z)
    work = joint.work_array()
    chunk = round(0.01 / dt)
    least_tension, drift, invariant_drift, widest = math.inf, 0.0, 0.0, 0.0
    for index in range(round(duration / 0.01)):
        assert joint.advance(index * 0.01, 0.0, 0.0, p, dt, a, b, c, stages, chunk, z, work)[0] == 0
        least_tension = min(least_tension, *joint.tensions(z[0], z[1], z[2], z[3], p))
        energy, invariants = _energy_and_invariants(rig, z)
        drift = max(drift, abs(energy - energy0))
        invariant_drift = max(invariant_drift, *(abs(i / i0 - 1) for i, i0 in zip(invariants, invariants0)))
        widest = max(widest, abs(z[0] - 0.2))
    assert least_tension > 0.0  # both tendons stay taut: the motion is smooth
    assert widest > 0.1  # it swings
    return drift, invariant_drift


def test_closed_chambers_keep_p_v_gamma_and_the_energy_is_conserved_to_fourth_order():
    rig = _conservative_rig()
    # large steps: the drift must stand above round-off
    (coarse, coarse_invariant), (fine, fine_invariant) = (_run(rig, dt) for dt in (2e-3, 1e-3))
    order = math.log2(coarse / fine)
    assert 3.5 < order < 4.6, (coarse, fine, order)
    swing = 0.5 * joint.joint_stiffness(0.0, 300e3, 300e3, rig.parameters()) * 0.2**2  # [J], about
    assert fine < 1e-5 * swing
    assert fine_invariant < 1e-7
    assert 3.5 < math.log2(coarse_invariant / fine_invariant) < 4.6
