"""The antagonistic joint: two muscles on a pulley driving a revolute joint (docs/joint.md).

A flexor and an extensor (any famsim muscles, each with its own fluid and valve) pull on
tendons wound in opposite senses around a pulley of radius ``r``. With the joint angle
``theta`` [rad] (positive: flexion) the muscles' contractions are

    x_f = x0_f + r theta,      x_e = x0_e - r theta

with the pre-contractions ``x0_f``, ``x0_e`` [m] at ``theta = 0``. A tendon carries the
muscle's force while it is positive and goes slack otherwise: ``T_i = max(F_i, 0)``. The
equation of motion about the joint axis is

    I theta_dd = r (T_f - T_e) - c theta_d - m g l sin(theta + phi) + tau_load(t)

and each chamber's pressure follows its muscle's own chamber and valve model
(:func:`famsim.plant.pressure_rate_coefficients`) at the muscle's contraction rate
``x_i_d = +-r theta_d``. Each valve reaches its command as a first-order lag, which is a
state: ``v_i_d = 2 pi f_v (sat(u_i) - v_i)`` (``f_v = 0``: the valve follows the command
at once and the valve states stay put). The joint limits are hard stops.

State ``z = (theta [rad], theta_d [rad/s], P_f [Pa], P_e [Pa], v_f [V], v_e [V])``,
inputs ``u = (u_f [V], u_e [V])``, outputs ``(theta, P_f, P_e, T_f [N], T_e [N])``.

[reconstructed] The seed has no joint; this rig is the textbook antagonistic pair
(e.g. Caldwell et al. 1995, Tondu and Lopez 2000) built from famsim's muscle models. Two
choices are famsim's, argued in docs/joint.md: a slack muscle's contraction (and so its
chamber volume) follows the tendon kinematics while its tension is zero (a massless muscle
whose tendon is guided so that it cannot buckle), and the muscles' presets' load tables
(moving mass, damping, mounting, environment spring, disturbance) describe the slider's
stand and are not used: the joint has its own inertia and damping.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from famsim import plant
from famsim._jit import njit
from famsim.fields import ALL, compile_tree, declared, mirror_type
from famsim.integrate import MAX_STAGES, combine_stages, stage_state
from famsim.params import STANDARD_GRAVITY, LoadParameters, PlantParameters

NAME = "antagonist"
STATE_NAMES: tuple[str, ...] = (
    "angle",
    "angular_rate",
    "flexor_pressure",
    "extensor_pressure",
    "flexor_valve",
    "extensor_valve",
)
STATE_UNITS: tuple[str, ...] = ("rad", "rad/s", "Pa", "Pa", "V", "V")
ANGLE, RATE, FLEXOR_PRESSURE, EXTENSOR_PRESSURE, FLEXOR_VALVE, EXTENSOR_VALVE = range(6)
STATE_COUNT = 6
INPUT_NAMES: tuple[str, ...] = ("flexor_command", "extensor_command")
INPUT_UNITS: tuple[str, ...] = ("V", "V")
OUTPUT_NAMES: tuple[str, ...] = (
    "angle",
    "flexor_pressure",
    "extensor_pressure",
    "flexor_tension",
    "extensor_tension",
)
OUTPUT_UNITS: tuple[str, ...] = ("rad", "Pa", "Pa", "N", "N")

# status codes: the muscle's (famsim.plant) for the flexor, + EXTENSOR_STATUS for the extensor
STATUS_SUCCESS = plant.STATUS_SUCCESS
EXTENSOR_STATUS = 10

# central-difference steps of the affine form (as famsim.plant's: about eps^(1/3) of the scale)
_CONTRACTION_STEP = 1e-7  # m
_VELOCITY_STEP = 1e-7  # m/s
_RELATIVE_PRESSURE_STEP = 1e-6  # of the supply pressure


def muscle_alone(muscle: PlantParameters) -> PlantParameters:
    """A muscle preset without its slider stand: no load damping, gravity, environment
    spring or disturbance (the joint brings its own inertia and damping)."""
    return muscle.replace(load=LoadParameters(moving_mass=muscle.load.moving_mass, damping=0.0))


def muscle_parameters(muscle: PlantParameters):
    """The compiled parameters of one muscle, as famsim's plant functions take them (its
    compiled mirror, read by name)."""
    return muscle.compiled()


@dataclass(frozen=True)
class JointRig:
    """An antagonistic joint as a rig file declares it, SI inside; each ``[joint]`` field is
    declared here once with its unit, bounds and meaning (:mod:`famsim.fields`), and the
    rig file's reader, ``famsim show`` and the README's reference come from that. The
    compiled parameters are its mirror (:data:`JointParameters`), read by name in the loop:
    ``p.pulley_radius``, ``p.flexor.fluid.supply_pressure`` (each muscle is its own
    compiled preset)."""

    name: str
    description: str
    flexor_name: str
    extensor_name: str
    flexor: PlantParameters
    extensor: PlantParameters
    pulley_radius: float = declared(
        unit="m",
        example='"15 mm"',
        minimum=0.0,
        strict=True,
        needed_by=ALL,
        description="pulley radius r the tendons wind on",
    )
    inertia: float = declared(
        unit="kg*m^2",
        example='"0.02 kg*m^2"',
        minimum=0.0,
        strict=True,
        needed_by=ALL,
        description="moment of inertia about the joint axis, link included",
    )
    damping: float = declared(
        unit="N*m*s/rad",
        example='"0.05 N*m*s/rad"',
        minimum=0.0,
        needed_by=ALL,
        description="viscous damping at the joint",
    )
    link_mass: float = declared(
        unit="kg",
        example='"0.5 kg"',
        minimum=0.0,
        needed_by=ALL,
        description="link mass, for the gravity torque",
    )
    com_distance: float = declared(
        unit="m",
        example='"100 mm"',
        minimum=0.0,
        needed_by=ALL,
        description="distance from the axis to the link's centre of mass",
    )
    angle_offset: float = declared(
        unit="rad",
        example='"0 deg"',
        needed_by=ALL,
        description="the link hangs straight down at theta = -offset",
    )
    flexor_precontraction: float = declared(
        unit="m", example='"14 mm"', needed_by=ALL, description="flexor contraction x0_f at theta = 0"
    )
    extensor_precontraction: float = declared(
        unit="m", example='"14 mm"', needed_by=ALL, description="extensor contraction x0_e at theta = 0"
    )
    angle_min: float = declared(
        unit="rad", example='"-40 deg"', needed_by=ALL, description="lower joint limit (hard stop)"
    )
    angle_max: float = declared(
        unit="rad", example='"40 deg"', needed_by=ALL, description="upper joint limit (hard stop)"
    )
    valve_bandwidth: float = declared(
        unit="Hz",
        example='"100 Hz"',
        minimum=0.0,
        needed_by=ALL,
        description="first-order corner of both valves (0: the valve follows at once)",
    )
    load_torque: float = declared(
        0.0,
        unit="N*m",
        example='"1 N*m"',
        in_toml=False,
        description="a step load torque on the joint (positive flexes), set by an experiment",
    )
    load_time: float = declared(
        0.0, unit="s", example='"1 s"', in_toml=False, description="when the load torque starts"
    )

    def parameters(self, *, load_torque: float | None = None, load_time: float | None = None):  # noqa: ANN201
        """The compiled parameter tree (:data:`JointParameters`): the muscles without their
        slider stands, and a step load torque [N m] from ``load_time`` [s] when given."""
        rig = self.replace(flexor=muscle_alone(self.flexor), extensor=muscle_alone(self.extensor))
        if load_torque is not None:
            rig = rig.replace(load_torque=float(load_torque))
        if load_time is not None:
            rig = rig.replace(load_time=float(load_time))
        return compile_tree(rig)

    def replace(self, **changes: object) -> JointRig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-able: the joint's fields in SI, the muscles by preset name and in full."""
        data = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("flexor", "extensor")
        }
        data["flexor_parameters"] = self.flexor.to_dict()
        data["extensor_parameters"] = self.extensor.to_dict()
        return data


JointParameters = mirror_type(JointRig)
PARAMETERS = JointRig
"""What the compiled joint reads, all SI: the mirror of :class:`JointRig`, its muscles
compiled presets (generated from the declarations, :func:`famsim.fields.mirror_type`)."""


# ---- kinematics and forces --------------------------------------------------------------------


@njit
def flexor_contraction(angle: float, p) -> float:
    """``x_f = x0_f + r theta`` [m]."""
    return p.flexor_precontraction + p.pulley_radius * angle


@njit
def extensor_contraction(angle: float, p) -> float:
    """``x_e = x0_e - r theta`` [m]."""
    return p.extensor_precontraction - p.pulley_radius * angle


@njit
def tendon_tension(contraction: float, velocity: float, pressure: float, muscle) -> float:
    """Tension of a tendon [N]: the muscle's force while it pulls, 0 when slack."""
    force = plant.muscle_force(contraction, velocity, pressure, muscle)
    return force if force > 0.0 else 0.0


@njit
def tensions(angle: float, rate: float, flexor_pressure: float, extensor_pressure: float, p):
    """``(T_f, T_e)`` [N] at a joint state and the chamber pressures [Pa]."""
    r = p.pulley_radius
    return (
        tendon_tension(flexor_contraction(angle, p), r * rate, flexor_pressure, p.flexor),
        tendon_tension(extensor_contraction(angle, p), -r * rate, extensor_pressure, p.extensor),
    )


@njit
def load_torque(time: float, p) -> float:
    """The scripted step load torque [N m] at ``time`` [s]."""
    return p.load_torque if time >= p.load_time else 0.0


@njit
def external_torque(time: float, angle: float, rate: float, p) -> float:
    """Torque on the link other than the tendons' [N m]: damping, gravity, load."""
    gravity = p.link_mass * STANDARD_GRAVITY * p.com_distance * math.sin(angle + p.angle_offset)
    return -p.damping * rate - gravity + load_torque(time, p)


@njit(inline="never")
def net_torque(
    time: float, angle: float, rate: float, flexor_pressure: float, extensor_pressure: float, p
) -> float:
    """Net torque on the link [N m], ignoring the hard stops. Compiled once and called (the
    observer, the exact-state acceleration and the rest states use it, once a sample at
    most): each inlined copy is both muscles' force model (compile time)."""
    flexor, extensor = tensions(angle, rate, flexor_pressure, extensor_pressure, p)
    return p.pulley_radius * (flexor - extensor) + external_torque(time, angle, rate, p)


@njit
def _stopped_acceleration(angle: float, rate: float, torque: float, p) -> float:
    """``theta_dd`` [rad/s^2], zero while the link rests on a stop and is pushed into it."""
    if angle <= p.angle_min and rate <= 0.0 and torque < 0.0:
        return 0.0
    if angle >= p.angle_max and rate >= 0.0 and torque > 0.0:
        return 0.0
    return torque / p.inertia


@njit
def _muscle_rates(contraction: float, velocity: float, pressure: float, valve: float, muscle):
    """``(T [N], Pd [Pa/s])`` of one muscle with its valve at ``valve`` [V]."""
    side = 1.0 if valve >= 0.0 else -1.0
    length, braid_length = plant.braid_state(contraction, pressure, muscle)
    force = plant.muscle_force_at(contraction, velocity, pressure, length, braid_length, muscle)
    drift, gain = plant.pressure_rate_coefficients_at(
        contraction, velocity, pressure, side, length, braid_length, muscle
    )
    return (force if force > 0.0 else 0.0), drift + gain * valve


@njit
def rhs_into(time: float, z, u, p, out) -> None:
    """Write ``zdot`` for state ``z`` and commands ``u = (u_f, u_e)`` [V] into ``out``."""
    angle, rate = z[ANGLE], z[RATE]
    command_f = plant.saturate_command(u[0], p.flexor)
    command_e = plant.saturate_command(u[1], p.extensor)
    if p.valve_bandwidth > 0.0:
        valve_f, valve_e = z[FLEXOR_VALVE], z[EXTENSOR_VALVE]
        corner = 2.0 * math.pi * p.valve_bandwidth
        out[FLEXOR_VALVE] = corner * (command_f - valve_f)
        out[EXTENSOR_VALVE] = corner * (command_e - valve_e)
    else:
        valve_f, valve_e = command_f, command_e
        out[FLEXOR_VALVE] = 0.0
        out[EXTENSOR_VALVE] = 0.0
    r = p.pulley_radius
    tension_f, rate_f = _muscle_rates(
        flexor_contraction(angle, p), r * rate, z[FLEXOR_PRESSURE], valve_f, p.flexor
    )
    tension_e, rate_e = _muscle_rates(
        extensor_contraction(angle, p), -r * rate, z[EXTENSOR_PRESSURE], valve_e, p.extensor
    )
    torque = r * (tension_f - tension_e) + external_torque(time, angle, rate, p)
    out[ANGLE] = rate
    out[RATE] = _stopped_acceleration(angle, rate, torque, p)
    out[FLEXOR_PRESSURE] = rate_f
    out[EXTENSOR_PRESSURE] = rate_e


@njit
def rhs(time: float, z, u, p) -> np.ndarray:
    """``zdot = rhs(t, z, u, p)``: the joint as a pure function."""
    out = np.empty(STATE_COUNT)
    rhs_into(time, z, u, p, out)
    return out


@njit
def outputs(time: float, z, p) -> np.ndarray:
    """``(theta [rad], P_f [Pa], P_e [Pa], T_f [N], T_e [N])`` at state ``z``."""
    flexor, extensor = tensions(z[ANGLE], z[RATE], z[FLEXOR_PRESSURE], z[EXTENSOR_PRESSURE], p)
    out = np.empty(5)
    out[0] = z[ANGLE]
    out[1] = z[FLEXOR_PRESSURE]
    out[2] = z[EXTENSOR_PRESSURE]
    out[3] = flexor
    out[4] = extensor
    return out


@njit
def enforce_limits(z, p) -> None:
    """The joint's hard stops, applied to a state after an integrator step (in place)."""
    if z[ANGLE] < p.angle_min:
        z[ANGLE] = p.angle_min
        if z[RATE] < 0.0:
            z[RATE] = 0.0
    elif z[ANGLE] > p.angle_max:
        z[ANGLE] = p.angle_max
        if z[RATE] > 0.0:
            z[RATE] = 0.0


@njit
def check_state(z, p) -> int:
    """0 when ``z`` is physical, else the first broken limit: famsim.plant's code for the
    flexor, that code + :data:`EXTENSOR_STATUS` for the extensor."""
    for value in z:
        if not math.isfinite(value):
            return plant.STATUS_NON_FINITE
    status = plant.muscle_limits(flexor_contraction(z[ANGLE], p), z[FLEXOR_PRESSURE], p.flexor)
    if status != 0:
        return status
    status = plant.muscle_limits(extensor_contraction(z[ANGLE], p), z[EXTENSOR_PRESSURE], p.extensor)
    if status != 0:
        return status + EXTENSOR_STATUS
    return STATUS_SUCCESS


def work_array() -> np.ndarray:
    """Scratch for :func:`advance`: a row per stage, one for the stage state, one for checks."""
    return np.zeros((MAX_STAGES + 2, STATE_COUNT))


@njit
def advance(
    time: float, command_f: float, command_e: float, p, dt: float, a, b, c, stages: int, steps: int, z, work
) -> tuple[int, int]:
    """Advance ``z`` in place by ``steps`` explicit Runge-Kutta steps of ``dt`` [s] under held
    commands [V], the hard stops and the range check after each step. ``a, b, c, stages``
    from :meth:`famsim.integrate.Tableau.padded`, ``work`` from :func:`work_array`. Returns
    ``(status, steps taken)``; on a failure ``z`` is the state that broke the check."""
    commands = (command_f, command_e)
    stage_row = MAX_STAGES
    rates = work[: MAX_STAGES + 1]
    for step in range(steps):
        start = time + step * dt
        for s in range(stages):
            stage_state(z, rates, a, s, dt)
            rhs_into(start + c[s] * dt, rates[stage_row], commands, p, rates[s])
        combine_stages(z, rates, b, dt, z)
        enforce_limits(z, p)
        status = check_state(z, p)
        if status != 0:
            return status, step + 1
    return 0, steps


# ---- what the controllers use: stiffness and the affine form --------------------------------


@njit(inline="never")
def _outlined_force(contraction: float, velocity: float, pressure: float, muscle) -> float:
    """The muscle force compiled once and called: the affine form differences it six times."""
    return plant.muscle_force(contraction, velocity, pressure, muscle)


@njit
def _tension_partials(contraction: float, velocity: float, pressure: float, muscle, pressure_scale: float):
    """``(T, dT/dx [N/m], dT/dxd [N s/m], dT/dP [N/Pa])`` by central differences of the
    muscle's own force; all zero while the tendon is slack."""
    force = _outlined_force(contraction, velocity, pressure, muscle)
    if force <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    hx, hv, hp = _CONTRACTION_STEP, _VELOCITY_STEP, _RELATIVE_PRESSURE_STEP * pressure_scale
    per_x = (
        _outlined_force(contraction + hx, velocity, pressure, muscle)
        - _outlined_force(contraction - hx, velocity, pressure, muscle)
    ) / (2.0 * hx)
    per_v = (
        _outlined_force(contraction, velocity + hv, pressure, muscle)
        - _outlined_force(contraction, velocity - hv, pressure, muscle)
    ) / (2.0 * hv)
    per_p = (
        _outlined_force(contraction, velocity, pressure + hp, muscle)
        - _outlined_force(contraction, velocity, pressure - hp, muscle)
    ) / (2.0 * hp)
    return force, per_x, per_v, per_p


@njit
def torque_partials(angle: float, rate: float, flexor_pressure: float, extensor_pressure: float, p):
    """``(dtau/dtheta [N m/rad], dtau/dtheta_d [N m s/rad], dtau/dP_f, dtau/dP_e [N m/Pa])``
    of the net torque at fixed pressures (hard stops and load steps aside)."""
    r = p.pulley_radius
    _, fx, fv, fp = _tension_partials(
        flexor_contraction(angle, p), r * rate, flexor_pressure, p.flexor, p.flexor.fluid.supply_pressure
    )
    _, ex, ev, ep = _tension_partials(
        extensor_contraction(angle, p),
        -r * rate,
        extensor_pressure,
        p.extensor,
        p.extensor.fluid.supply_pressure,
    )
    gravity = p.link_mass * STANDARD_GRAVITY * p.com_distance * math.cos(angle + p.angle_offset)
    return r * r * (fx + ex) - gravity, r * r * (fv + ev) - p.damping, r * fp, -r * ep


@njit
def joint_stiffness(angle: float, flexor_pressure: float, extensor_pressure: float, p) -> float:
    """Static joint stiffness ``-dtau/dtheta`` [N m/rad] at rest with the pressures held."""
    return -torque_partials(angle, 0.0, flexor_pressure, extensor_pressure, p)[0]


@njit
def affine_form(angle: float, rate: float, accel: float, flexor_pressure: float, extensor_pressure: float, p):
    """The joint's third-order affine form, ``theta_ddd = f + g_f u_f + g_e u_e``, in parts.

    Returns ``(f [rad/s^3], c_f, c_e [N m/Pa], a_f, a_e [Pa/s], b_f_fill, b_f_vent, b_e_fill,
    b_e_vent [Pa/(s V)])`` with ``Pd_i = a_i + b_i u_i`` on the valve side of ``u_i`` and
    ``g_i = c_i b_i / I``. Differentiating ``I theta_dd = tau(theta, theta_d, P_f, P_e)``:

        I theta_ddd = tau_theta theta_d + tau_theta_d theta_dd + c_f Pd_f + c_e Pd_e

    ``accel`` is the acceleration the caller has (estimated, or the model's own). The valve
    lag, the hard stops and a slack tendon's kink are outside this form.
    """
    r = p.pulley_radius
    per_angle, per_rate, c_f, c_e = torque_partials(angle, rate, flexor_pressure, extensor_pressure, p)
    a_f, b_f_fill = plant.pressure_rate_coefficients(
        flexor_contraction(angle, p), r * rate, flexor_pressure, 1.0, p.flexor
    )
    b_f_vent = plant.pressure_rate_coefficients(
        flexor_contraction(angle, p), r * rate, flexor_pressure, -1.0, p.flexor
    )[1]
    a_e, b_e_fill = plant.pressure_rate_coefficients(
        extensor_contraction(angle, p), -r * rate, extensor_pressure, 1.0, p.extensor
    )
    b_e_vent = plant.pressure_rate_coefficients(
        extensor_contraction(angle, p), -r * rate, extensor_pressure, -1.0, p.extensor
    )[1]
    f = (per_angle * rate + per_rate * accel + c_f * a_f + c_e * a_e) / p.inertia
    return f, c_f, c_e, a_f, a_e, b_f_fill, b_f_vent, b_e_fill, b_e_vent


# ---- rest states -------------------------------------------------------------------------------


def resting_pressures(
    p: JointParameters, angle: float, pressure_sum: float, time: float = 0.0
) -> tuple[float, float]:
    """``(P_f, P_e)`` [Pa] with ``P_f + P_e = pressure_sum`` that hold the joint at rest at
    ``angle`` [rad] (the torque balance, solved by brentq on ``P_f``)."""
    from scipy.optimize import brentq

    def torque(flexor_pressure: float) -> float:
        return net_torque(time, angle, 0.0, flexor_pressure, pressure_sum - flexor_pressure, p)

    low = max(0.0, pressure_sum - p.extensor.fluid.supply_pressure)
    high = min(p.flexor.fluid.supply_pressure, pressure_sum)
    if not low < high:
        raise ValueError(
            f"a pressure sum of {pressure_sum / 1e3:.4g} kPa cannot be shared by the two chambers "
            f"(supplies {p.flexor.fluid.supply_pressure / 1e3:.4g} and {p.extensor.fluid.supply_pressure / 1e3:.4g} "
            "kPa); choose a co-contraction between 0 and their sum"
        )
    if torque(low) > 0.0 or torque(high) < 0.0:
        raise ValueError(
            f"the joint cannot rest at {math.degrees(angle):.4g} deg with a pressure sum of "
            f"{pressure_sum / 1e3:.4g} kPa: no split of it balances the torque; raise the "
            "co-contraction or move the start angle"
        )
    flexor = brentq(torque, low, high, xtol=1e-6)
    return flexor, pressure_sum - flexor


def resting_state(p: JointParameters, angle: float, pressure_sum: float) -> np.ndarray:
    """The state at rest at ``angle`` [rad] with the chambers sharing ``pressure_sum`` [Pa]."""
    flexor, extensor = resting_pressures(p, angle, pressure_sum)
    return np.array([angle, 0.0, flexor, extensor, 0.0, 0.0])


def failure_message(status: int, time: float, z: np.ndarray) -> str:
    """What broke, when and where, for a status of :func:`check_state`."""
    muscle = "extensor" if status >= EXTENSOR_STATUS else "flexor"
    code = status - EXTENSOR_STATUS if status >= EXTENSOR_STATUS else status
    cause = {
        plant.STATUS_NON_FINITE: "a state became NaN or infinite",
        plant.STATUS_NEGATIVE_PRESSURE: f"the {muscle}'s absolute pressure fell below zero",
        plant.STATUS_BRAID_LIMIT: f"the {muscle} reached its braid's contraction limit",
    }.get(code, f"status {status}")
    state = ", ".join(f"{name} {value:.6g} {unit}" for name, value, unit in zip(STATE_NAMES, z, STATE_UNITS))
    return f"failed at t = {time:.6g} s: {cause} (state: {state})"
