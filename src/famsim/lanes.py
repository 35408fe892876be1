"""Runs in lock step: many closed loops of the slider rig advanced together, SIMD across runs
(issue 17, part 2).

A sweep's runs of one law, trajectory and integrator differ only in their numbers (the drawn
stand, the gains, the noise seed). :func:`simulate_lanes` runs such a group as *lanes* of one
compiled loop: the plants are a *prepared plant*, one float64 array ``[field, lane]`` whose
rows are the parameters and the parameter-only subexpressions (``1 / (4 pi n^2)``, the
braid's stiffness, ``sqrt(T)``, ...) computed once per run; each RK stage of the right-hand
side is a few loops over the lanes, branch-free (the model's branches are selects), which
LLVM compiles to packed AVX instructions. The model codes (tube, friction, braid, valve) are
the same for every lane of a batch and are branched on once per pass over the lanes, not per
lane: the inner loops carry no code or slot for a model the batch does not use (issue 17
part 1's specialisation per model combination, here per pass). The per-sample work (sensors,
the estimator's filters and the law: famsim's own :func:`controller_step`, the command path)
stays scalar, lane by lane.

The models the lanes have: the pneumatic and the hydraulic chamber (the oil's entrained air
included); the linear, orifice (with or without its own critical pressure ratio) and servo
valves (the laminar band included); the linear and Mooney-Rivlin tubes with C3; no friction,
the seed's and Coulomb's; the rigid and the stretching braid; the stand's flow effects (the
valve's fill/vent asymmetry, the supply's droop) and its guide friction; the command path
(a delay of N samples, DAC step, dead band, hysteresis) and the controller's timing jitter
(each lane's update of a sample late by its own drawn number of integrator steps).

Every lane's record, status, failure step and state are bit-identical to
:func:`famsim.closed_loop.simulate_closed_loop`'s for the same run: the same expressions in
the same order (no fastmath), the transcendental functions (the orifice valve's logarithm
and exponential, the guide friction's exponential and tanh, Coulomb's tanh) taken by the
scalar libm lane by lane in loops of their own between vectorised passes (vector forms of
them round differently; see benchmarks/README.md). A plant this module does not implement is refused
by :func:`lanes_refusal` field by field (an unknown field is refused too, so that a model
term added to famsim later cannot be silently left out); :func:`simulate_lanes` runs refused
or unfitting runs singly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from famsim._jit import njit
from famsim.closed_loop import (
    RECORD_COLUMNS,
    ClosedLoopResult,
    simulate_closed_loop,
    write_sample,
)
from famsim.control.base import CONTROLLER_STATE, PREVIOUS_COMMAND, limited_command
from famsim.control.base import MAX_COMMAND as MAX_COMMAND_GAIN
from famsim.control.controller import Controller, LawCode, controller_settle, controller_step
from famsim.control.smc import qsmc_command
from famsim.fields import flatten_mirror
from famsim.fluid.pneumatic import _EDGE_FLOW
from famsim.integrate import method as integration_method
from famsim.params import PlantParameters
from famsim.signal import (
    ACCELERATION_FILTER,
    DAC_RESOLUTION,
    DELAY_SAMPLES,
    ESTIMATOR_STATE,
    FILTER_COEFFICIENTS,
    FILTER_STATES,
    FORCE_NOISE,
    FORCE_RATE_FILTER,
    FORCE_RESOLUTION,
    OBSERVER_ACCELERATION_FILTER,
    OBSERVER_VELOCITY_FILTER,
    POSITION_FILTER,
    POSITION_NOISE,
    POSITION_RESOLUTION,
    PRESSURE_NOISE,
    PRESSURE_RESOLUTION,
    PREVIOUS_FORCE,
    PREVIOUS_POSITION,
    PREVIOUS_VELOCITY,
    VALVE_DEAD_BAND,
    VALVE_HYSTERESIS,
    VELOCITY_FILTER,
    SensorSettings,
    dead_band,
    jitter_steps,
    measure,
    play,
    quantize,
)
from famsim.simulate import Status, _failure_message, steps_per_sample
from famsim.trajectory import Trajectory, reference_at

LANES = 64
"""Runs per lock-step call (measured best of 16, 32 and 64 on this machine: benchmarks/README.md)."""

# ---- the prepared plant: rows of a float64 array [field, lane] -----------------------------
(
    RELAXED_LENGTH,
    BRAID_LENGTH,
    PER_AREA,
    DEAD_VOLUME,
    TUBE_STIFFNESS,
    C1,
    C2,
    C3,
    WALL_THICKNESS,
    RUBBER_VOLUME,
    RELAXED_LENGTH_SQUARED,
    HOOP_DENOMINATOR_SQUARED,
    DIAMETER_DENOMINATOR,
    FRICTION_NORMAL,
    BRAID_STIFFNESS,
    BRAID_VOLUME_DENOMINATOR,
    SUPPLY_PRESSURE,
    ATMOSPHERIC_PRESSURE,
    POLYTROPIC_INDEX,
    GAS_CONSTANT,
    TEMPERATURE,
    FLOW_GAIN,
    LIMIT_BAND,
    VALVE_AREA,
    SQRT_TEMPERATURE,
    MAX_COMMAND,
    MOVING_MASS,
    DAMPING,
    ENVIRONMENT_STIFFNESS,
    ENVIRONMENT_REST,
    GRAVITY_FORCE,
    CONTRACTION_STOP,
    LAG_DECAY,
    BULK_MODULUS,
    AIR_FRACTION,
    AIR_ATMOSPHERIC,
    LIQUID_FRACTION,
    DENSITY,
    TANK_PRESSURE,
    LAMINAR_DROP,
    LAMINAR_SLOPE,
    SUPPLY_DROOP,
    FILL_FACTOR,
    VENT_FACTOR,
    GUIDE_KINETIC,
    GUIDE_BREAKAWAY,
    BREAKAWAY_EXCESS,
    STRIBECK_VELOCITY,
    STICK_VELOCITY,
    SMOOTHING_VELOCITY,
    CRITICAL_RATIO,
    ONE_MINUS_CRITICAL,
    EDGE_SHAPE,
) = range(53)
PREPARED_FIELDS = 53

# model codes (famsim.plant's)
_LINEAR_TUBE, _MOONEY_RIVLIN = 0, 1
_NO_FRICTION, _SEED_FRICTION, _COULOMB_FRICTION = 0, 1, 2
_PNEUMATIC, _HYDRAULIC = 0, 1
_LINEAR_VALVE, _ORIFICE_VALVE, _SERVO_VALVE = 0, 1, 2
_OWN_RATIO_VALVE = 3  # the lanes' own code: an orifice valve with its own critical pressure ratio
(TUBE_CODE, FRICTION_CODE, BRAID_CODE, VALVE_CODE, FLUID_CODE, GUIDE_CODE, FLOW_EFFECTS_CODE) = range(7)

_INVERSE_SQRT3 = 1.0 / math.sqrt(3.0)  # famsim.geometry's
_CRITICAL_PRESSURE_RATIO = 0.528
_CHOKED_FLOW_CONSTANT = 0.0404
_SUBSONIC_FLOW_CONSTANT = 0.156
_SUBSONIC_LINEAR_RATIO = 0.995

# the plant fields the lanes read (directly or through a derived row), and the values they support
_READ_FIELDS = frozenset(
    {
        "geometry.relaxed_length",
        "geometry.relaxed_diameter",
        "geometry.braid_length",
        "geometry.turns",
        "dead_volume",
        "tube.model",
        "tube.stiffness",
        "tube.c1",
        "tube.c2",
        "tube.c3",
        "tube.wall_thickness",
        "friction.model",
        "friction.coefficient",
        "friction.contact_points",
        "friction.contact_area",
        "braid.deformation",
        "braid.fiber_count",
        "braid.fiber_area",
        "braid.fiber_modulus",
        "fluid.kind",
        "fluid.supply_pressure",
        "fluid.atmospheric_pressure",
        "fluid.polytropic_index",
        "fluid.gas_constant",
        "fluid.temperature",
        "fluid.bulk_modulus",
        "fluid.air_fraction",
        "fluid.density",
        "fluid.tank_pressure",
        "valve.model",
        "valve.max_command",
        "valve.flow_gain",
        "valve.limit_band",
        "valve.area_gain",
        "valve.discharge_coefficient",
        "valve.lag_rate",
        "valve.laminar_pressure_drop",
        "valve.flow_asymmetry",
        "valve.supply_droop",
        "valve.critical_pressure_ratio",
        "friction.smoothing_velocity",
        "load.guide_friction",
        "load.guide_breakaway",
        "load.stribeck_velocity",
        "load.stick_velocity",
        "load.moving_mass",
        "load.damping",
        "load.environment_stiffness",
        "load.environment_rest_contraction",
        "load.gravity_force",
        "contraction_stop",
    }
)
_ZERO_FIELDS = {
    # field: what it is (refused unless 0; famsim's model adds a term for any other value)
    "tube.c20": "the tube's second-order (Yeoh) term",
    "mullins.r": "Mullins softening",
    "ends.model": "end effects",
    "load.disturbance_times_count": "a scripted disturbance",
    "load.disturbance_tensions_count": "a scripted disturbance",
}
_UNREAD_FIELDS = frozenset(
    {
        # derived into read fields (braid angle, valve area and bandwidth, mounting), not in the
        # right-hand side (rated pressure), or only read by a model refused above or by its code
        "geometry.relaxed_braid_angle",
        "fluid.rated_pressure",
        "valve.max_area",
        "valve.bandwidth",
        "load.mounting",
        "load.disturbance_times",
        "load.disturbance_tensions",
        "tube.extension_stiffness",
        "tube.extension_damping",
        "mullins.m",
        "mullins.beta",
        "mullins.prior_contraction",
        "ends.factor",
        "ends.deficit",
        "ends.decay",
    }
)
_SUPPORTED_CODES = {
    "tube.model": ((_LINEAR_TUBE, _MOONEY_RIVLIN), "the linear and Mooney-Rivlin tubes"),
    "friction.model": (
        (_NO_FRICTION, _SEED_FRICTION, _COULOMB_FRICTION),
        "no friction, the seed's and the Coulomb friction",
    ),
    "fluid.kind": ((_PNEUMATIC, _HYDRAULIC), "the pneumatic and hydraulic chambers"),
    "valve.model": ((_LINEAR_VALVE, _ORIFICE_VALVE, _SERVO_VALVE), "the linear, orifice and servo valves"),
}


def lanes_refusal(params) -> str | None:  # noqa: ANN001 - a compiled plant mirror
    """Why the lanes cannot run the compiled plant ``params`` (one line), or None when they can.

    Every field of the mirror must be one the lanes read, one that must be zero (a model term
    they do not implement), or one they may ignore; a field this module does not know is
    refused, so that a term added to famsim's plant is never silently left out."""
    for name, value in flatten_mirror(params).items():
        if name in _SUPPORTED_CODES:
            codes, what = _SUPPORTED_CODES[name]
            if int(value) not in codes:
                return f"plant field {name} = {value!r}: the lanes have {what} only"
        elif name in _ZERO_FIELDS:
            if value != 0:
                return f"plant field {name} = {value!r}: {_ZERO_FIELDS[name]} is not in the lanes"
        elif name not in _READ_FIELDS and name not in _UNREAD_FIELDS:
            return f"plant field {name} is unknown to famsim.lanes (add it there before running lanes)"
    return None


def model_codes(params) -> tuple[int, ...]:  # noqa: ANN001 - a compiled plant mirror
    """``(tube, friction, braid deformation, valve, fluid, guide friction, flow effects)``
    model codes (the valve's 3 for an orifice valve with its own critical pressure ratio; the
    last two 0 or 1: a guide friction; a valve asymmetry or supply droop):
    a batch shares them, so that a pass carries no code for a term its batch does not have."""
    valve = params.valve
    return (
        int(params.tube.model),
        int(params.friction.model),
        int(bool(params.braid.deformation)),
        _OWN_RATIO_VALVE
        if int(valve.model) == _ORIFICE_VALVE and valve.critical_pressure_ratio > 0.0
        else int(valve.model),
        int(params.fluid.kind),
        int(params.load.guide_friction > 0.0),
        int(valve.flow_asymmetry != 0.0 or valve.supply_droop != 0.0),
    )


def prepare_lane(prepared: np.ndarray, lane: int, params, dt: float) -> None:  # noqa: ANN001
    """Write the compiled plant ``params``' rows of lane ``lane`` into ``prepared``: its
    parameters and the subexpressions famsim's model derives from parameters alone, computed
    with the same operations in the same order as the compiled model (so the same bits)."""
    g, tube, friction, braid, fluid, valve, load = (
        params.geometry,
        params.tube,
        params.friction,
        params.braid,
        params.fluid,
        params.valve,
        params.load,
    )
    turns, pi = g.turns, math.pi
    column = prepared[:, lane]
    column[RELAXED_LENGTH] = g.relaxed_length
    column[BRAID_LENGTH] = g.braid_length
    column[PER_AREA] = 1.0 / (4.0 * pi * turns * turns)
    column[DEAD_VOLUME] = params.dead_volume
    column[TUBE_STIFFNESS] = tube.stiffness
    column[C1] = tube.c1
    column[C2] = tube.c2
    column[C3] = tube.c3
    column[WALL_THICKNESS] = tube.wall_thickness
    column[RUBBER_VOLUME] = pi * g.relaxed_diameter * tube.wall_thickness * g.relaxed_length
    column[RELAXED_LENGTH_SQUARED] = g.relaxed_length * g.relaxed_length
    hoop = turns * pi * g.relaxed_diameter
    column[HOOP_DENOMINATOR_SQUARED] = hoop * hoop
    column[DIAMETER_DENOMINATOR] = turns * pi
    column[FRICTION_NORMAL] = friction.coefficient * friction.contact_points * friction.contact_area
    column[BRAID_STIFFNESS] = (
        2.0 * pi * turns * turns * braid.fiber_count * braid.fiber_modulus * braid.fiber_area
    )
    column[BRAID_VOLUME_DENOMINATOR] = 2.0 * pi * turns * turns
    column[SUPPLY_PRESSURE] = fluid.supply_pressure
    column[ATMOSPHERIC_PRESSURE] = fluid.atmospheric_pressure
    column[POLYTROPIC_INDEX] = fluid.polytropic_index
    column[GAS_CONSTANT] = fluid.gas_constant
    column[TEMPERATURE] = fluid.temperature
    column[FLOW_GAIN] = valve.flow_gain
    column[LIMIT_BAND] = valve.limit_band
    column[VALVE_AREA] = valve.discharge_coefficient * valve.area_gain
    column[SQRT_TEMPERATURE] = math.sqrt(fluid.temperature)
    column[MAX_COMMAND] = valve.max_command
    column[MOVING_MASS] = load.moving_mass
    column[DAMPING] = load.damping
    column[ENVIRONMENT_STIFFNESS] = load.environment_stiffness
    column[ENVIRONMENT_REST] = load.environment_rest_contraction
    column[GRAVITY_FORCE] = load.gravity_force
    column[CONTRACTION_STOP] = params.contraction_stop
    lag_rate = valve.lag_rate
    column[LAG_DECAY] = math.exp(-lag_rate * dt) if lag_rate > 0.0 else 0.0
    # the hydraulic chamber (famsim.fluid.hydraulic.effective_bulk_modulus's parameter-only terms)
    column[BULK_MODULUS] = fluid.bulk_modulus
    column[AIR_FRACTION] = fluid.air_fraction
    column[AIR_ATMOSPHERIC] = fluid.air_fraction * fluid.atmospheric_pressure
    column[LIQUID_FRACTION] = 1.0 - fluid.air_fraction
    # the servo valve (famsim.fluid.hydraulic.orifice_velocity's laminar slope, under numba's
    # error model: a zero laminar band gives an infinite slope, which is then never taken)
    column[DENSITY] = fluid.density
    column[TANK_PRESSURE] = fluid.tank_pressure
    column[LAMINAR_DROP] = valve.laminar_pressure_drop
    with np.errstate(all="ignore"):
        column[LAMINAR_SLOPE] = np.sqrt(np.divide(2.0, fluid.density * valve.laminar_pressure_drop))
    # the stand's flow effects (famsim.fluid.supply): 1 +- a is exactly 1 without asymmetry
    column[SUPPLY_DROOP] = valve.supply_droop
    column[FILL_FACTOR] = 1.0 + valve.flow_asymmetry
    column[VENT_FACTOR] = 1.0 - valve.flow_asymmetry
    # the stand's guide friction (famsim.muscle.friction.guide_friction_force) and the Coulomb
    # friction's smoothing velocity (famsim.muscle.friction.friction_force)
    column[GUIDE_KINETIC] = load.guide_friction
    column[GUIDE_BREAKAWAY] = load.guide_breakaway
    column[BREAKAWAY_EXCESS] = load.guide_breakaway - load.guide_friction
    column[STRIBECK_VELOCITY] = load.stribeck_velocity
    column[STICK_VELOCITY] = load.stick_velocity
    column[SMOOTHING_VELOCITY] = friction.smoothing_velocity
    # an orifice valve's own critical pressure ratio b (famsim.fluid.pneumatic.valve_flow_function,
    # _elliptic_shape at the subsonic edge)
    critical = valve.critical_pressure_ratio
    column[CRITICAL_RATIO] = critical
    column[ONE_MINUS_CRITICAL] = 1.0 - critical
    with np.errstate(all="ignore"):
        reduced = np.divide(_SUBSONIC_LINEAR_RATIO - critical, 1.0 - critical)
        column[EDGE_SHAPE] = np.sqrt(max(1.0 - reduced * reduced, 0.0))


# ---- the right-hand side over the lanes: famsim.plant.derivatives, pass by pass -------------
# scratch rows
(
    _COMMAND,
    _LENGTH,
    _BRAID,
    _DRIFT,
    _PER_FLOW,
    _ACTUATION,
    _TUBE,
    _FRICTION,
    _SCALE,
    _RATIO,
    _SEVENTH,
    _FORCE,
    _GUIDE,
    _SUPPLY,
    _FACTOR,
) = range(15)
_SX, _SV, _SP = 15, 16, 17
_SCRATCH_ROWS = 18
"""Rows of the lanes' scratch array ``t`` [row, lane]: what one pass of the right-hand side
hands the next, and the stage's state (``_SX``, ``_SV``, ``_SP``). The passes index these
arrays directly: a view of an array costs numba a reference count at every pass. Each pass
is compiled once on its own (``inline="never"``), not inlined into the loop: inlined, the
HAM's and the stand's passes took the lanes' first compilation from 17 to 28 s of CPU; on
their own the whole process's compilation is 16 s shorter, and a call per pass and stage
costs nothing measurable (benchmarks/README.md).

The passes, :func:`_advance_lanes` (a sample's integrator steps) and :func:`_sense_and_estimate`
are compiled without numba's reference counting (``_nrt=False``: they allocate nothing, and
read and write arrays their caller owns). With it, every array handed to a function or
bound to a name in inlined code cost an atomic increment and decrement, dozens per
integrator step whatever the lane count: measured with perf on 2026-12-16, a 1-lane batch
of pam-case-study-1 spent a quarter of its process's samples (imports included) in
``NRT_incref``/``NRT_decref``. That was most of the fixed cost per batch that made small
batches lose to single runs (famsim.experiments.run.LANES_FROM)."""


@njit(inline="never", _nrt=False)
def _geometry_and_chamber(q, braid_deformation, z, t):
    """Saturated command, length, braid, the chamber's pressure drift and per-flow gain and
    the Gaylord force, for every lane (famsim.plant.braid_state, chamber_volume_at,
    famsim.fluid.pneumatic.chamber_pressure_coefficients, gaylord_area)."""
    lanes = t.shape[1]
    if braid_deformation:
        for lane in range(lanes):
            limit = q[MAX_COMMAND, lane]
            pressure = t[_SP, lane]
            length = q[RELAXED_LENGTH, lane] - t[_SX, lane]
            braid0 = q[BRAID_LENGTH, lane]
            stiffness = q[BRAID_STIFFNESS, lane]
            denominator = 1.0 - braid0 * max(pressure, 0.0) * length / stiffness
            braid = math.inf if denominator <= 0.0 else braid0 / denominator
            per_area = q[PER_AREA, lane]
            along_length = (braid * braid - 3.0 * length * length) * per_area
            total = length * (braid * braid - length * length) * per_area + q[DEAD_VOLUME, lane]
            loaded = not (pressure <= 0.0)
            scale = braid * braid / stiffness
            braid_per_pressure = scale * length if loaded else 0.0
            braid_per_length = scale * pressure if loaded else 0.0
            along_braid = braid * length / q[BRAID_VOLUME_DENOMINATOR, lane]
            per_contraction = -(along_length + along_braid * braid_per_length)
            per_pressure = along_braid * braid_per_pressure
            absolute = pressure + q[ATMOSPHERIC_PRESSURE, lane]
            gamma = q[POLYTROPIC_INDEX, lane]
            factor = gamma / (total + gamma * absolute * per_pressure)
            t[_DRIFT, lane] = -factor * absolute * per_contraction * t[_SV, lane]
            t[_PER_FLOW, lane] = factor * q[GAS_CONSTANT, lane] * q[TEMPERATURE, lane]
            t[_ACTUATION, lane] = pressure * ((3.0 * length * length - braid * braid) * per_area)
            t[_COMMAND, lane] = min(max(z[3, lane], -limit), limit)
            t[_LENGTH, lane] = length
            t[_BRAID, lane] = braid
    else:
        for lane in range(lanes):
            limit = q[MAX_COMMAND, lane]
            pressure = t[_SP, lane]
            length = q[RELAXED_LENGTH, lane] - t[_SX, lane]
            braid = q[BRAID_LENGTH, lane]
            per_area = q[PER_AREA, lane]
            along_length = (braid * braid - 3.0 * length * length) * per_area
            total = length * (braid * braid - length * length) * per_area + q[DEAD_VOLUME, lane]
            per_contraction = -along_length
            absolute = pressure + q[ATMOSPHERIC_PRESSURE, lane]
            gamma = q[POLYTROPIC_INDEX, lane]
            factor = gamma / (total + gamma * absolute * 0.0)
            t[_DRIFT, lane] = -factor * absolute * per_contraction * t[_SV, lane]
            t[_PER_FLOW, lane] = factor * q[GAS_CONSTANT, lane] * q[TEMPERATURE, lane]
            t[_ACTUATION, lane] = pressure * ((3.0 * length * length - braid * braid) * per_area)
            t[_COMMAND, lane] = min(max(z[3, lane], -limit), limit)
            t[_LENGTH, lane] = length
            t[_BRAID, lane] = braid


@njit(inline="never", _nrt=False)
def _hydraulic_geometry_and_chamber(q, braid_deformation, z, t):
    """:func:`_geometry_and_chamber` for the hydraulic chamber (famsim.plant.chamber_volume_at,
    famsim.fluid.hydraulic.effective_bulk_modulus and chamber_pressure_coefficients): the
    same geometry, the oil's bulk modulus instead of the gas law, its air-free branch a
    select. (No helper function in the loops: a call left in a loop keeps it scalar.)"""
    lanes = t.shape[1]
    if braid_deformation:
        for lane in range(lanes):
            limit = q[MAX_COMMAND, lane]
            pressure = t[_SP, lane]
            length = q[RELAXED_LENGTH, lane] - t[_SX, lane]
            braid0 = q[BRAID_LENGTH, lane]
            stiffness = q[BRAID_STIFFNESS, lane]
            denominator = 1.0 - braid0 * max(pressure, 0.0) * length / stiffness
            braid = math.inf if denominator <= 0.0 else braid0 / denominator
            per_area = q[PER_AREA, lane]
            along_length = (braid * braid - 3.0 * length * length) * per_area
            total = length * (braid * braid - length * length) * per_area + q[DEAD_VOLUME, lane]
            loaded = not (pressure <= 0.0)
            scale = braid * braid / stiffness
            braid_per_pressure = scale * length if loaded else 0.0
            braid_per_length = scale * pressure if loaded else 0.0
            along_braid = braid * length / q[BRAID_VOLUME_DENOMINATOR, lane]
            per_contraction = -(along_length + along_braid * braid_per_length)
            per_pressure = along_braid * braid_per_pressure
            liquid_modulus = q[BULK_MODULUS, lane]
            absolute = max(pressure + q[ATMOSPHERIC_PRESSURE, lane], 1.0)
            air = q[AIR_ATMOSPHERIC, lane] / absolute
            liquid = q[LIQUID_FRACTION, lane]
            mixed = liquid_modulus * (liquid + air) / (liquid + air * liquid_modulus / absolute)
            modulus = liquid_modulus if q[AIR_FRACTION, lane] <= 0.0 else mixed
            flow_scale = modulus / total / (1.0 + modulus * per_pressure / total)
            t[_DRIFT, lane] = -flow_scale * per_contraction * t[_SV, lane]
            t[_PER_FLOW, lane] = flow_scale
            t[_ACTUATION, lane] = pressure * ((3.0 * length * length - braid * braid) * per_area)
            t[_COMMAND, lane] = min(max(z[3, lane], -limit), limit)
            t[_LENGTH, lane] = length
            t[_BRAID, lane] = braid
    else:
        for lane in range(lanes):
            limit = q[MAX_COMMAND, lane]
            pressure = t[_SP, lane]
            length = q[RELAXED_LENGTH, lane] - t[_SX, lane]
            braid = q[BRAID_LENGTH, lane]
            per_area = q[PER_AREA, lane]
            along_length = (braid * braid - 3.0 * length * length) * per_area
            total = length * (braid * braid - length * length) * per_area + q[DEAD_VOLUME, lane]
            per_contraction = -along_length
            liquid_modulus = q[BULK_MODULUS, lane]
            absolute = max(pressure + q[ATMOSPHERIC_PRESSURE, lane], 1.0)
            air = q[AIR_ATMOSPHERIC, lane] / absolute
            liquid = q[LIQUID_FRACTION, lane]
            mixed = liquid_modulus * (liquid + air) / (liquid + air * liquid_modulus / absolute)
            modulus = liquid_modulus if q[AIR_FRACTION, lane] <= 0.0 else mixed
            flow_scale = modulus / total / (1.0 + modulus * 0.0 / total)
            t[_DRIFT, lane] = -flow_scale * per_contraction * t[_SV, lane]
            t[_PER_FLOW, lane] = flow_scale
            t[_ACTUATION, lane] = pressure * ((3.0 * length * length - braid * braid) * per_area)
            t[_COMMAND, lane] = min(max(z[3, lane], -limit), limit)
            t[_LENGTH, lane] = length
            t[_BRAID, lane] = braid


@njit(inline="never", _nrt=False)
def _tube_and_friction(q, tube_model, friction_model, t):
    """The tube's force (famsim.muscle.stiffness) and the braid's friction
    (famsim.muscle.friction: the seed's form, or Coulomb's with its tanh taken by the scalar
    libm in a loop of its own) for every lane."""
    lanes = t.shape[1]
    if tube_model == _LINEAR_TUBE:
        for lane in range(lanes):
            t[_TUBE, lane] = q[TUBE_STIFFNESS, lane] * t[_SX, lane]
    else:
        for lane in range(lanes):
            length = t[_LENGTH, lane]
            braid = t[_BRAID, lane]
            free = braid * braid - length * length
            inverse_length = 1.0 / length
            ratio = length / free
            relaxed_squared = q[RELAXED_LENGTH_SQUARED, lane]
            axial_squared = length * length / relaxed_squared
            hoop_squared = free / q[HOOP_DENOMINATOR_SQUARED, lane]
            radial_squared = 1.0 / (axial_squared * hoop_squared)
            inverse_axial_squared = relaxed_squared * inverse_length * inverse_length
            inverse_hoop_squared = axial_squared * radial_squared
            radial_rate = ratio - inverse_length
            first_rate = 2.0 * (
                axial_squared * inverse_length - ratio * hoop_squared + radial_rate * radial_squared
            )
            second_rate = -2.0 * (
                inverse_length * inverse_axial_squared
                - ratio * inverse_hoop_squared
                + radial_rate * axial_squared * hoop_squared
            )
            elastic = -q[RUBBER_VOLUME, lane] * (q[C1, lane] * first_rate + q[C2, lane] * second_rate)
            diameter = math.sqrt(braid * braid - length * length) / q[DIAMETER_DENOMINATOR, lane]
            constraint = q[C3, lane] * t[_SP, lane] * math.pi * diameter * q[WALL_THICKNESS, lane]
            t[_TUBE, lane] = elastic + constraint
    if friction_model == _SEED_FRICTION:
        for lane in range(lanes):
            length = t[_LENGTH, lane]
            braid = t[_BRAID, lane]
            sliding = t[_SV, lane] * (1.0 + length / math.sqrt(braid * braid - length * length))
            t[_FRICTION, lane] = q[FRICTION_NORMAL, lane] * max(t[_SP, lane], 0.0) * sliding
    elif friction_model == _COULOMB_FRICTION:
        for lane in range(lanes):
            length = t[_LENGTH, lane]
            braid = t[_BRAID, lane]
            sliding = t[_SV, lane] * (1.0 + length / math.sqrt(braid * braid - length * length))
            t[_FRICTION, lane] = sliding / q[SMOOTHING_VELOCITY, lane]
        for lane in range(lanes):
            normal = q[FRICTION_NORMAL, lane] * max(t[_SP, lane], 0.0)
            t[_FRICTION, lane] = normal * math.tanh(t[_FRICTION, lane])
    else:
        for lane in range(lanes):
            t[_FRICTION, lane] = 0.0


@njit(inline="never", _nrt=False)
def _acceleration(q, guided, t, k, s):
    """The load's acceleration, held at zero against a stop (famsim.plant._stopped_acceleration);
    with ``guided`` (every lane has a guide friction) the stand's guide friction
    (famsim.muscle.friction.guide_friction_force) acts on the force first, its exp and tanh
    taken by the scalar libm in a loop of its own."""
    lanes = t.shape[1]
    if not guided:
        for lane in range(lanes):
            contraction, velocity = t[_SX, lane], t[_SV, lane]
            spring = q[ENVIRONMENT_STIFFNESS, lane] * (contraction - q[ENVIRONMENT_REST, lane])
            external = q[GRAVITY_FORCE, lane] + (spring + 0.0)
            force = (
                t[_ACTUATION, lane]
                - t[_TUBE, lane]
                - q[DAMPING, lane] * velocity
                - t[_FRICTION, lane]
                - external
            )
            stop = q[CONTRACTION_STOP, lane]
            resting = (contraction <= 0.0) & (velocity <= 0.0) & (force < 0.0)
            stopped = (stop > 0.0) & (contraction >= stop) & (velocity >= 0.0) & (force > 0.0)
            k[0, s, lane] = velocity
            k[1, s, lane] = 0.0 if resting | stopped else force / q[MOVING_MASS, lane]
        return
    for lane in range(lanes):
        contraction, velocity = t[_SX, lane], t[_SV, lane]
        spring = q[ENVIRONMENT_STIFFNESS, lane] * (contraction - q[ENVIRONMENT_REST, lane])
        external = q[GRAVITY_FORCE, lane] + (spring + 0.0)
        t[_FORCE, lane] = (
            t[_ACTUATION, lane] - t[_TUBE, lane] - q[DAMPING, lane] * velocity - t[_FRICTION, lane] - external
        )
    for lane in range(lanes):
        velocity = t[_SV, lane]
        level = q[GUIDE_KINETIC, lane]
        if q[GUIDE_BREAKAWAY, lane] > level:
            ratio = velocity / q[STRIBECK_VELOCITY, lane]
            level += q[BREAKAWAY_EXCESS, lane] * math.exp(-ratio * ratio)
        t[_GUIDE, lane] = level * math.tanh(velocity / q[STICK_VELOCITY, lane])
    for lane in range(lanes):
        force = t[_FORCE, lane] - t[_GUIDE, lane]
        contraction, velocity = t[_SX, lane], t[_SV, lane]
        stop = q[CONTRACTION_STOP, lane]
        resting = (contraction <= 0.0) & (velocity <= 0.0) & (force < 0.0)
        stopped = (stop > 0.0) & (contraction >= stop) & (velocity >= 0.0) & (force > 0.0)
        k[0, s, lane] = velocity
        k[1, s, lane] = 0.0 if resting | stopped else force / q[MOVING_MASS, lane]


@njit(inline="never", _nrt=False)
def _pressure_rate(q, valve_model, flow_effects, t, k, s):
    """``Pd = drift + per_flow * valve gain * u`` for every lane (famsim.plant.valve_gain:
    the linear valve; the orifice valve in three passes, its logarithm and exponential in
    the middle one by the scalar libm, lane by lane; an orifice valve with its own critical
    pressure ratio, square roots only; the servo valve with its laminar band).
    With ``flow_effects`` (famsim.fluid.supply) a first pass gives each lane its drooped
    supply and its side's asymmetry factor (exactly 1 without asymmetry)."""
    lanes = t.shape[1]
    if flow_effects:
        for lane in range(lanes):
            command = t[_COMMAND, lane]
            supply = q[SUPPLY_PRESSURE, lane]
            droop = q[SUPPLY_DROOP, lane]
            opening = abs(command) / q[MAX_COMMAND, lane]
            drooped = supply * (1.0 - droop * min(max(opening, 0.0), 1.0))
            t[_SUPPLY, lane] = drooped if droop != 0.0 else supply  # read on the filling side only
            t[_FACTOR, lane] = q[FILL_FACTOR, lane] if command >= 0.0 else q[VENT_FACTOR, lane]
    if valve_model == _LINEAR_VALVE:
        for lane in range(lanes):
            command = t[_COMMAND, lane]
            pressure = t[_SP, lane]
            supply = t[_SUPPLY, lane] if flow_effects else q[SUPPLY_PRESSURE, lane]
            margin = supply - pressure if command >= 0.0 else pressure
            fraction = min(max(margin / q[LIMIT_BAND, lane], 0.0), 1.0)
            valve = q[FLOW_GAIN, lane] * fraction
            valve = valve * t[_FACTOR, lane] if flow_effects else valve
            gain = t[_PER_FLOW, lane] * valve
            k[2, s, lane] = t[_DRIFT, lane] + gain * command
        return
    if valve_model == _OWN_RATIO_VALVE:  # famsim.fluid.pneumatic.valve_flow_function (ISO 6358)
        for lane in range(lanes):
            atmospheric = q[ATMOSPHERIC_PRESSURE, lane]
            chamber = t[_SP, lane] + atmospheric
            command = t[_COMMAND, lane]
            fill = command >= 0.0
            supply = t[_SUPPLY, lane] if flow_effects else q[SUPPLY_PRESSURE, lane]
            upstream = supply + atmospheric if fill else chamber
            downstream = chamber if fill else atmospheric
            reverse = downstream > upstream
            high = downstream if reverse else upstream
            low = upstream if reverse else downstream
            choked = (-1.0 if reverse else 1.0) * _CHOKED_FLOW_CONSTANT * high / q[SQRT_TEMPERATURE, lane]
            ratio = low / high
            critical = q[CRITICAL_RATIO, lane]
            reduced = (ratio - critical) / q[ONE_MINUS_CRITICAL, lane]
            subsonic = choked * math.sqrt(max(1.0 - reduced * reduced, 0.0))
            edge = choked * q[EDGE_SHAPE, lane] * (1.0 - ratio) / (1.0 - _SUBSONIC_LINEAR_RATIO)
            inner = subsonic if ratio <= _SUBSONIC_LINEAR_RATIO else edge
            flux = choked if ratio <= critical else inner
            valve = q[VALVE_AREA, lane] * flux
            valve = valve * t[_FACTOR, lane] if flow_effects else valve
            gain = t[_PER_FLOW, lane] * valve
            k[2, s, lane] = t[_DRIFT, lane] + gain * command
        return
    if valve_model == _SERVO_VALVE:  # famsim.fluid.hydraulic.servo_valve_gain, orifice_velocity
        for lane in range(lanes):
            command = t[_COMMAND, lane]
            pressure = t[_SP, lane]
            supply = t[_SUPPLY, lane] if flow_effects else q[SUPPLY_PRESSURE, lane]
            drop = supply - pressure if command >= 0.0 else pressure - q[TANK_PRESSURE, lane]
            magnitude = abs(drop)
            turbulent = math.copysign(math.sqrt(2.0 * magnitude / q[DENSITY, lane]), drop)
            laminar = drop * q[LAMINAR_SLOPE, lane]
            velocity = turbulent if magnitude >= q[LAMINAR_DROP, lane] else laminar
            valve = q[VALVE_AREA, lane] * velocity
            valve = valve * t[_FACTOR, lane] if flow_effects else valve
            gain = t[_PER_FLOW, lane] * valve
            k[2, s, lane] = t[_DRIFT, lane] + gain * command
        return
    for lane in range(lanes):
        atmospheric = q[ATMOSPHERIC_PRESSURE, lane]
        chamber = t[_SP, lane] + atmospheric
        fill = t[_COMMAND, lane] >= 0.0
        supply = t[_SUPPLY, lane] if flow_effects else q[SUPPLY_PRESSURE, lane]
        upstream = supply + atmospheric if fill else chamber
        downstream = chamber if fill else atmospheric
        reverse = downstream > upstream
        high = downstream if reverse else upstream
        low = upstream if reverse else downstream
        t[_SCALE, lane] = (-1.0 if reverse else 1.0) * high / q[SQRT_TEMPERATURE, lane]
        t[_RATIO, lane] = low / high
    for lane in range(lanes):
        ratio = t[_RATIO, lane]
        if ratio > _CRITICAL_PRESSURE_RATIO and ratio <= _SUBSONIC_LINEAR_RATIO:
            t[_SEVENTH, lane] = math.exp(math.log(ratio) * (1.0 / 7.0))
        else:
            t[_SEVENTH, lane] = 0.0
    for lane in range(lanes):
        ratio, scale, seventh = t[_RATIO, lane], t[_SCALE, lane], t[_SEVENTH, lane]
        two_sevenths = seventh * seventh
        shape = two_sevenths * two_sevenths * seventh * math.sqrt(1.0 - two_sevenths)
        choked = _CHOKED_FLOW_CONSTANT * scale
        subsonic = _SUBSONIC_FLOW_CONSTANT * scale * shape
        edge = scale * _EDGE_FLOW * (1.0 - ratio) / (1.0 - _SUBSONIC_LINEAR_RATIO)
        inner = subsonic if ratio <= _SUBSONIC_LINEAR_RATIO else edge
        flux = choked if ratio <= _CRITICAL_PRESSURE_RATIO else inner
        valve = q[VALVE_AREA, lane] * flux
        valve = valve * t[_FACTOR, lane] if flow_effects else valve
        gain = t[_PER_FLOW, lane] * valve
        k[2, s, lane] = t[_DRIFT, lane] + gain * t[_COMMAND, lane]


@njit(inline="never", _nrt=False)
def _linear_pam_rates(q, z, t, k, s):
    """:func:`_rates` for the linear tube, no friction, a rigid braid and the linear valve (the
    seed's linear PAM) in one pass: the same expressions as the passes, without handing
    intermediates from one pass to the next (15 % of the linear stand's steps, measured)."""
    for lane in range(t.shape[1]):
        x, velocity, pressure = t[_SX, lane], t[_SV, lane], t[_SP, lane]
        limit = q[MAX_COMMAND, lane]
        length = q[RELAXED_LENGTH, lane] - x
        braid = q[BRAID_LENGTH, lane]
        per_area = q[PER_AREA, lane]
        along_length = (braid * braid - 3.0 * length * length) * per_area
        total = length * (braid * braid - length * length) * per_area + q[DEAD_VOLUME, lane]
        per_contraction = -along_length
        absolute = pressure + q[ATMOSPHERIC_PRESSURE, lane]
        gamma = q[POLYTROPIC_INDEX, lane]
        factor = gamma / (total + gamma * absolute * 0.0)
        drift = -factor * absolute * per_contraction * velocity
        per_flow = factor * q[GAS_CONSTANT, lane] * q[TEMPERATURE, lane]
        actuation = pressure * ((3.0 * length * length - braid * braid) * per_area)
        command = min(max(z[3, lane], -limit), limit)
        spring = q[ENVIRONMENT_STIFFNESS, lane] * (x - q[ENVIRONMENT_REST, lane])
        external = q[GRAVITY_FORCE, lane] + (spring + 0.0)
        force = actuation - q[TUBE_STIFFNESS, lane] * x - q[DAMPING, lane] * velocity - 0.0 - external
        stop = q[CONTRACTION_STOP, lane]
        resting = (x <= 0.0) & (velocity <= 0.0) & (force < 0.0)
        stopped = (stop > 0.0) & (x >= stop) & (velocity >= 0.0) & (force > 0.0)
        k[0, s, lane] = velocity
        k[1, s, lane] = 0.0 if resting | stopped else force / q[MOVING_MASS, lane]
        margin = q[SUPPLY_PRESSURE, lane] - pressure if command >= 0.0 else pressure
        fraction = min(max(margin / q[LIMIT_BAND, lane], 0.0), 1.0)
        gain = per_flow * (q[FLOW_GAIN, lane] * fraction)
        k[2, s, lane] = drift + gain * command


@njit
def _rates(q, codes, z, t, k, s):
    """famsim.plant.derivatives for every lane (no scripted disturbance: the stage time is
    not needed), the stage's state in ``t``'s rows ``_SX``, ``_SV``, ``_SP`` and the valve in
    ``z[3]``; the rates go to ``k[:, s]``."""
    if codes[TUBE_CODE] == _LINEAR_TUBE and codes[FRICTION_CODE] == _NO_FRICTION and not codes[BRAID_CODE]:
        plain = codes[FLUID_CODE] == _PNEUMATIC and not codes[GUIDE_CODE] and not codes[FLOW_EFFECTS_CODE]
        if plain and codes[VALVE_CODE] == _LINEAR_VALVE:  # the seed's linear PAM: one pass
            _linear_pam_rates(q, z, t, k, s)
            return
    if codes[FLUID_CODE] == _HYDRAULIC:
        _hydraulic_geometry_and_chamber(q, codes[BRAID_CODE], z, t)
    else:
        _geometry_and_chamber(q, codes[BRAID_CODE], z, t)
    _tube_and_friction(q, codes[TUBE_CODE], codes[FRICTION_CODE], t)
    _acceleration(q, codes[GUIDE_CODE], t, k, s)
    _pressure_rate(q, codes[VALVE_CODE], codes[FLOW_EFFECTS_CODE], t, k, s)


@njit
def _lane_status(q, braid_deformation, lane, x, v, P, valve):
    """famsim.rigs.slider.check_state for one lane's state: 0 or the first broken limit
    (a non-finite state, vacuum, a non-finite braid, the braid's neutral angle), written
    with selects so that the check vectorises across lanes."""
    length = q[RELAXED_LENGTH, lane] - x
    braid0 = q[BRAID_LENGTH, lane]
    braid = braid0
    if braid_deformation:
        denominator = 1.0 - braid0 * max(P, 0.0) * length / q[BRAID_STIFFNESS, lane]
        braid = math.inf if denominator <= 0.0 else braid0 / denominator
    finite = (x - x == 0.0) & (v - v == 0.0) & (P - P == 0.0) & (valve - valve == 0.0)  # no inf, no nan
    code = 3 if length <= braid * _INVERSE_SQRT3 else 0  # STATUS_BRAID_LIMIT
    code = code if braid - braid == 0.0 else 1  # STATUS_NON_FINITE
    code = 2 if P + q[ATMOSPHERIC_PRESSURE, lane] < 0.0 else code  # STATUS_NEGATIVE_PRESSURE
    return code if finite else 1


@njit(inline="never", _nrt=False)
def _advance_lanes(
    q,
    codes,
    commands,
    dt,
    a,
    b,
    stages,
    steps,
    first_step,
    z,
    status,
    failed_step,
    k,
    t,
    jittered,
    late,
    held,
):
    """famsim.rigs.slider.advance for every lane still running (``status`` 0): ``steps`` RK
    steps under each lane's held command, the valve's lag split off, the stops and the range
    check after every step. A lane that breaks a limit keeps the state that broke it, its
    status and ``failed_step``, and is left alone from then on. ``z`` [state, lane], ``k``
    [rate, stage, lane], ``t`` the scratch rows. With ``jittered`` (timing jitter), lane
    ``i``'s first ``late[i]`` steps hold ``held[i]``, the sample before's valve target, and
    the rest ``commands[i]``: the single run's sample in two parts
    (famsim.closed_loop.run_closed_loop), as one loop, since the lanes' right-hand side does
    not read the time."""
    lanes = z.shape[1]
    braid_deformation = codes[BRAID_CODE]
    for step in range(steps):
        if jittered:
            for lane in range(lanes):
                command = commands[lane] if step >= late[lane] else held[lane]
                moved = command + q[LAG_DECAY, lane] * (z[3, lane] - command)
                z[3, lane] = moved if status[lane] == 0 else z[3, lane]
        else:
            for lane in range(lanes):
                command = commands[lane]
                moved = command + q[LAG_DECAY, lane] * (z[3, lane] - command)
                z[3, lane] = moved if status[lane] == 0 else z[3, lane]
        for lane in range(lanes):  # one loop, not 12: a loop's entry is paid per step, not per lane
            for rate in range(3):
                for stage in range(4):
                    k[rate, stage, lane] = 0.0
        for s in range(stages):
            a0, a1, a2 = a[s, 0], a[s, 1], a[s, 2]
            for lane in range(lanes):
                t[_SX, lane] = z[0, lane] + dt * (
                    a0 * k[0, 0, lane] + a1 * k[0, 1, lane] + a2 * k[0, 2, lane]
                )
                t[_SV, lane] = z[1, lane] + dt * (
                    a0 * k[1, 0, lane] + a1 * k[1, 1, lane] + a2 * k[1, 2, lane]
                )
                t[_SP, lane] = z[2, lane] + dt * (
                    a0 * k[2, 0, lane] + a1 * k[2, 1, lane] + a2 * k[2, 2, lane]
                )
            _rates(q, codes, z, t, k, s)
        b0, b1, b2, b3 = b[0], b[1], b[2], b[3]
        failing_step = first_step + step + 1
        for lane in range(lanes):
            x, v, P = z[0, lane], z[1, lane], z[2, lane]
            new_x = x + dt * (
                b0 * k[0, 0, lane] + b1 * k[0, 1, lane] + b2 * k[0, 2, lane] + b3 * k[0, 3, lane]
            )
            new_v = v + dt * (
                b0 * k[1, 0, lane] + b1 * k[1, 1, lane] + b2 * k[1, 2, lane] + b3 * k[1, 3, lane]
            )
            new_p = P + dt * (
                b0 * k[2, 0, lane] + b1 * k[2, 1, lane] + b2 * k[2, 2, lane] + b3 * k[2, 3, lane]
            )
            # famsim.rigs.slider.enforce_stop (the tube is never piecewise here)
            below = new_x < 0.0
            new_v = 0.0 if below & (new_v < 0.0) else new_v
            new_x = 0.0 if below else new_x
            stop = q[CONTRACTION_STOP, lane]
            beyond = (stop > 0.0) & (new_x > stop)
            new_v = 0.0 if beyond & (new_v > 0.0) else new_v
            new_x = stop if beyond else new_x
            running = status[lane] == 0
            z[0, lane] = new_x if running else x
            z[1, lane] = new_v if running else v
            z[2, lane] = new_p if running else P
            broken = _lane_status(q, braid_deformation, lane, new_x, new_v, new_p, z[3, lane])
            failed = running & (broken != 0)
            status[lane] = broken if running else status[lane]
            failed_step[lane] = failing_step if failed else failed_step[lane]


@njit
def _filter_lane(coefficients, block, estimator, lane, value):
    """famsim.signal.filter_step for one lane, its states in ``estimator`` [slot, lane]: the
    same arithmetic, the pass-through (a cutoff of 0) as a select."""
    c, s = block * FILTER_COEFFICIENTS, block * FILTER_STATES
    passing = coefficients[c + 1] == 0.0 and coefficients[c + 4] == 0.0
    output = coefficients[c] * value + estimator[s, lane]
    first = coefficients[c + 1] * value - coefficients[c + 4] * output + estimator[s + 1, lane]
    second = coefficients[c + 2] * value - coefficients[c + 5] * output + estimator[s + 2, lane]
    third = coefficients[c + 3] * value - coefficients[c + 6] * output
    estimator[s, lane] = estimator[s, lane] if passing else first
    estimator[s + 1, lane] = estimator[s + 1, lane] if passing else second
    estimator[s + 2, lane] = estimator[s + 2, lane] if passing else third
    return coefficients[c] * value if passing else output


@njit
def _quantized(value, resolution):
    """famsim.signal.quantize as a select."""
    rounded = resolution * math.floor(value / resolution + 0.5)
    return value if resolution <= 0.0 else rounded


# rows of the per-sample array ``m`` [row, lane]
_MEASURED_POSITION, _MEASURED_PRESSURE, _MEASURED_TENSION, _TENSION, _POSITION, _VELOCITY, _ACCELERATION = (
    range(7)
)


@njit(inline="never", _nrt=False)
def _sense_and_estimate(q, z, sensors, noise, row, coefficients, estimator, sample_period, m):
    """The sensors (famsim.signal.measure) and the stand's estimator
    (famsim.signal.estimator_step) for every lane at once, the estimator's states in
    ``estimator`` [slot, lane]; the readings and the estimates go to ``m``."""
    position_resolution, position_noise = sensors[POSITION_RESOLUTION], sensors[POSITION_NOISE]
    pressure_resolution, pressure_noise = sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE]
    force_resolution, force_noise = sensors[FORCE_RESOLUTION], sensors[FORCE_NOISE]
    for lane in range(z.shape[1]):
        x = z[0, lane]
        tension = q[ENVIRONMENT_STIFFNESS, lane] * (x - q[ENVIRONMENT_REST, lane]) + 0.0
        measured_position = _quantized(x + position_noise * noise[lane, row, 0], position_resolution)
        measured_pressure = _quantized(z[2, lane] + pressure_noise * noise[lane, row, 1], pressure_resolution)
        measured_tension = _quantized(tension + force_noise * noise[lane, row, 2], force_resolution)
        position = _filter_lane(coefficients, POSITION_FILTER, estimator, lane, measured_position)
        velocity = _filter_lane(
            coefficients,
            VELOCITY_FILTER,
            estimator,
            lane,
            (position - estimator[PREVIOUS_POSITION, lane]) / sample_period,
        )
        acceleration = _filter_lane(
            coefficients,
            ACCELERATION_FILTER,
            estimator,
            lane,
            (velocity - estimator[PREVIOUS_VELOCITY, lane]) / sample_period,
        )
        _filter_lane(coefficients, OBSERVER_VELOCITY_FILTER, estimator, lane, velocity)
        _filter_lane(coefficients, OBSERVER_ACCELERATION_FILTER, estimator, lane, acceleration)
        _filter_lane(
            coefficients,
            FORCE_RATE_FILTER,
            estimator,
            lane,
            (measured_tension - estimator[PREVIOUS_FORCE, lane]) / sample_period,
        )
        estimator[PREVIOUS_POSITION, lane] = position
        estimator[PREVIOUS_VELOCITY, lane] = velocity
        estimator[PREVIOUS_FORCE, lane] = measured_tension
        m[_MEASURED_POSITION, lane] = measured_position
        m[_MEASURED_PRESSURE, lane] = measured_pressure
        m[_MEASURED_TENSION, lane] = measured_tension
        m[_TENSION, lane] = tension
        m[_POSITION, lane] = position
        m[_VELOCITY, lane] = velocity
        m[_ACCELERATION, lane] = acceleration


@njit(inline="never", nogil=True)
def run_lanes(
    q,
    codes: np.ndarray,
    p_model,
    z0: np.ndarray,
    segments: np.ndarray,
    law: int,
    gains: np.ndarray,
    coefficients: np.ndarray,
    sensors: np.ndarray,
    noise: np.ndarray,
    samples: int,
    steps: int,
    dt: float,
    a: np.ndarray,
    b: np.ndarray,
    stages: int,
    jitter: np.ndarray,
):
    """famsim.closed_loop.run_closed_loop for the lanes of the prepared plant ``q``
    ([field, lane]), without faults: ``z0`` [lane, state], ``gains`` [lane, slot], ``noise``
    [lane, sample, channel], ``jitter`` [sample, lane] the integrator steps by which each
    lane's update of each sample comes late (:func:`famsim.signal.jitter_steps`; no rows:
    no timing jitter); the law, filter coefficients, sensors, trajectory and integrator are
    the batch's. Returns ``(records [lane, sample, column],
    rows, status, failed step, state [state, lane])``: lane ``i``'s record is
    ``records[i, :rows[i]]``."""
    lanes = q.shape[1]
    records = np.full((lanes, samples + 1, RECORD_COLUMNS), np.nan)
    z = np.empty((4, lanes))
    rows = np.zeros(lanes, dtype=np.int64)
    status = np.zeros(lanes, dtype=np.int64)
    failed_step = np.zeros(lanes, dtype=np.int64)
    states = np.zeros((lanes, CONTROLLER_STATE))
    commands = np.zeros(lanes)
    spool = np.zeros(lanes)
    t = np.zeros((_SCRATCH_ROWS, lanes))
    k = np.zeros((3, 4, lanes))
    # qSMC/PISMC: the sensors and the estimator run across the lanes, the law lane by lane
    across = law == LawCode.QSMC
    estimator = np.zeros((ESTIMATOR_STATE, lanes))
    m = np.zeros((7, lanes))
    sample_period = steps * dt
    braid_deformation = codes[BRAID_CODE]
    # the command path's delay of N samples: lane i's command of sample k waits in
    # delayed[k % N, i] until sample k + N applies it; before that the applied command is 0
    delay = int(sensors[DELAY_SAMPLES])
    delayed = np.zeros((max(delay, 1), lanes))
    dac = sensors[DAC_RESOLUTION]
    valve_dead_band = sensors[VALVE_DEAD_BAND]
    valve_hysteresis = sensors[VALVE_HYSTERESIS]
    shaped = valve_dead_band > 0.0 or valve_hysteresis > 0.0
    # timing jitter: this sample's late steps and the valve target before (0 V at the start)
    jittered = jitter.shape[0] > 0
    late = np.zeros(lanes, dtype=np.int64)
    held = np.zeros(lanes)
    running = 0
    for lane in range(lanes):
        x, v, P, valve = z0[lane, 0], z0[lane, 1], z0[lane, 2], z0[lane, 3]
        # famsim.rigs.slider.enforce_stop (the tube is never piecewise here)
        if x < 0.0:
            x = 0.0
            if v < 0.0:
                v = 0.0
        stop = q[CONTRACTION_STOP, lane]
        if stop > 0.0 and x > stop:
            x = stop
            if v > 0.0:
                v = 0.0
        z[0, lane], z[1, lane], z[2, lane], z[3, lane] = x, v, P, valve
        tension = q[ENVIRONMENT_STIFFNESS, lane] * (x - q[ENVIRONMENT_REST, lane]) + 0.0
        settled_position = measure(
            x, sensors[POSITION_RESOLUTION], sensors[POSITION_NOISE], noise[lane, 0, 0]
        )
        settled_tension = measure(tension, sensors[FORCE_RESOLUTION], sensors[FORCE_NOISE], noise[lane, 0, 2])
        controller_settle(coefficients, states[lane], settled_position, settled_tension)
        for slot in range(ESTIMATOR_STATE):
            estimator[slot, lane] = states[lane, slot]
        status[lane] = _lane_status(q, braid_deformation, lane, x, v, P, valve)
        if status[lane] == 0:
            running += 1
    last_row = noise.shape[1] - 1
    for k_sample in range(samples + 1):
        if running == 0:
            break
        time = k_sample * sample_period
        reference = reference_at(segments, time)
        row = min(k_sample, last_row)
        slot = k_sample % delay if delay > 0 else 0  # the delay ring's slot of this sample
        if across:
            _sense_and_estimate(q, z, sensors, noise, row, coefficients, estimator, sample_period, m)
        for lane in range(lanes):
            if status[lane] != 0:
                continue
            x = z[0, lane]
            if across:  # famsim.control.controller.controller_step's qSMC branch on the estimates
                tension = m[_TENSION, lane]
                measured_position = m[_MEASURED_POSITION, lane]
                measured_pressure = m[_MEASURED_PRESSURE, lane]
                measured_tension = m[_MEASURED_TENSION, lane]
                lane_gains, lane_state = gains[lane], states[lane]
                command, surface = qsmc_command(
                    lane_state,
                    m[_POSITION, lane] - reference[0],
                    m[_VELOCITY, lane] - reference[1],
                    m[_ACCELERATION, lane] - reference[2],
                    reference[3],
                    sample_period,
                    lane_gains,
                )
                command = limited_command(command, lane_gains)
                lane_state[PREVIOUS_COMMAND] = command
            else:
                tension = q[ENVIRONMENT_STIFFNESS, lane] * (x - q[ENVIRONMENT_REST, lane]) + 0.0
                measured_position = measure(
                    x, sensors[POSITION_RESOLUTION], sensors[POSITION_NOISE], noise[lane, row, 0]
                )
                measured_pressure = measure(
                    z[2, lane], sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE], noise[lane, row, 1]
                )
                measured_tension = measure(
                    tension, sensors[FORCE_RESOLUTION], sensors[FORCE_NOISE], noise[lane, row, 2]
                )
                command, surface = controller_step(
                    law,
                    gains[lane],
                    coefficients,
                    states[lane],
                    time,
                    measured_position,
                    measured_pressure,
                    measured_tension,
                    reference,
                    sample_period,
                    p_model,
                    False,
                    (0.0, 0.0, 0.0, 0.0),
                )
            if dac > 0.0:
                command = quantize(command, dac)
            applied = command
            if delay > 0:
                applied = delayed[slot, lane]
                delayed[slot, lane] = command
            limit = q[MAX_COMMAND, lane]
            write_sample(
                records[lane, k_sample], time, (x, z[1, lane], z[2, lane], z[3, lane]),
                min(max(applied, -limit), limit), reference, measured_position,
                measured_pressure, measured_tension, surface, tension,
            )  # fmt: skip
            rows[lane] = k_sample + 1
            valve_command = applied
            if shaped:
                spool[lane] = play(min(max(applied, -limit), limit), spool[lane], valve_hysteresis)
                valve_command = dead_band(spool[lane], valve_dead_band, limit)
            commands[lane] = valve_command
        if k_sample == samples:
            break
        if jittered:
            for lane in range(lanes):
                late[lane] = jitter[k_sample, lane]
        _advance_lanes(
            q, codes, commands, dt, a, b, stages, steps, k_sample * steps, z, status, failed_step, k, t,
            jittered, late, held,
        )  # fmt: skip
        if jittered:
            for lane in range(lanes):
                held[lane] = commands[lane]
        running = 0
        for lane in range(lanes):
            if status[lane] == 0:
                running += 1
    for lane in range(lanes):
        if status[lane] == 0:
            failed_step[lane] = samples * steps
    return records, rows, status, failed_step, z


# ---- the Python side ------------------------------------------------------------------------


class LaneRun:
    """One run made ready for the lanes: its compiled plant, controller, initial state,
    gains, noise, timing jitter (``None`` without) and seed (what
    :func:`famsim.closed_loop.simulate_closed_loop` prepares)."""

    __slots__ = ("params", "controller", "z0", "gains", "noise", "key", "codes", "jitter")

    def __init__(self, params, controller, z0, gains, noise, key, codes, jitter=None) -> None:  # noqa: ANN001
        self.params, self.controller, self.z0, self.gains = params, controller, z0, gains
        self.noise, self.key, self.codes, self.jitter = noise, key, codes, jitter


def lane_run(
    plant: PlantParameters,
    controller: Controller,
    trajectory: Trajectory,
    sensors: SensorSettings,
    dt: float,
    seed: int,
    method: str,
    samples: int,
) -> LaneRun | str:
    """The run prepared for the lanes, or why it cannot be a lane (one line: it then runs
    singly). Its ``key`` names what a batch must share."""
    from famsim.closed_loop import _remembered_noise, _remembered_resting_state

    if controller.estimator.exact:
        return "the exact-state estimator is not in the lanes"
    params = plant.compiled()
    refusal = lanes_refusal(params)
    if refusal is not None:
        return refusal
    z0 = np.ascontiguousarray(_remembered_resting_state(params, trajectory.initial_position), dtype=float)
    noise = _remembered_noise(sensors, samples + 1, seed)
    gains = controller.gain_vector()
    gains[MAX_COMMAND_GAIN] = min(gains[MAX_COMMAND_GAIN], plant.valve.max_command)
    codes = model_codes(params)
    jitter = None  # the batch shares its sensors, so every lane has jitter or none
    if sensors.timing_jitter > 0.0:
        steps = steps_per_sample(controller.sample_period, dt, "controller sample period")
        jitter = jitter_steps(sensors, samples + 1, dt, steps, seed)
    key = (
        codes,
        controller.code,
        id(controller.model),
        controller.filter_coefficients().tobytes(),
        sensors.to_vector().tobytes(),
        method,
        float(dt),
        int(samples),
    )
    return LaneRun(params, controller, z0, gains, noise, key, codes, jitter)


def run_batch(
    runs: Sequence[LaneRun],
    trajectory: Trajectory,
    sensors: SensorSettings,
    dt: float,
    method: str,
    samples: int,
) -> list[ClosedLoopResult]:
    """The lanes' results for ``runs`` (all of one ``key``), in order."""
    lanes = len(runs)
    first = runs[0]
    q = np.empty((PREPARED_FIELDS, lanes))
    for lane, run in enumerate(runs):
        prepare_lane(q, lane, run.params, dt)
    z0 = np.ascontiguousarray(np.stack([run.z0 for run in runs]))
    gains = np.ascontiguousarray(np.stack([run.gains for run in runs]))
    noise = np.ascontiguousarray(np.stack([run.noise for run in runs]))
    if first.jitter is None:
        jitter = np.zeros((0, lanes), dtype=np.int64)
    else:  # [sample, lane]: a sample's lanes side by side
        jitter = np.ascontiguousarray(np.stack([run.jitter for run in runs], axis=1), dtype=np.int64)
    a, b, _, stages = integration_method(method).padded()
    controller = first.controller
    sample_period = controller.sample_period
    steps = steps_per_sample(sample_period, dt)
    records, rows, status, failed_step, state = run_lanes(
        q,
        np.array(first.codes, dtype=np.int64),
        controller.model_tree(first.params),
        z0,
        trajectory.segments,
        controller.code,
        gains,
        controller.filter_coefficients(),
        sensors.to_vector(),
        noise,
        samples,
        steps,
        dt,
        a,
        b,
        stages,
        jitter,
    )
    results = []
    for lane in range(lanes):
        code = Status(int(status[lane]))
        failed = code != Status.SUCCESS
        failure_time = failed_step[lane] * dt if failed else math.nan
        failure_state = state[:, lane].copy() if failed else np.full(4, np.nan)
        results.append(
            ClosedLoopResult(
                records[lane, : rows[lane]],
                code,
                _failure_message(code, failure_time, failure_state),
                sample_period,
                failure_time,
                failure_state,
            )
        )
    return results


RECORD_BYTES = 256 * 2**20
"""[bytes] the most one batch's records may hold in :func:`simulate_lanes` (the sweeps' bound,
``famsim.sweep.execute.LANE_RECORD_BYTES``): a batch of long runs gets fewer lanes."""


def simulate_lanes(
    plants: Sequence[PlantParameters],
    controllers: Controller | Sequence[Controller],
    trajectory: Trajectory,
    *,
    sensors: SensorSettings | Sequence[SensorSettings],
    dt: float,
    seeds: Sequence[int],
    method: str = "rk4",
    width: int = LANES,
    workers: int = 1,
    on_result: Callable[[int, ClosedLoopResult], None] | None = None,
) -> list[ClosedLoopResult]:
    """:func:`famsim.closed_loop.simulate_closed_loop` for every run ``i`` (``plants[i]``,
    ``controllers[i]``, ``sensors[i]``, ``seeds[i]``; a single controller or sensor set is
    shared), the runs that fit the lanes in lock step, grouped by what a batch must share
    (model codes, law, filters, sensors) in batches of at most ``width`` runs (fewer for long
    runs: :data:`RECORD_BYTES`; a group smaller than ``workers`` full batches is split evenly
    over the threads); the others (:func:`lane_run`'s refusals) singly, a run a job.
    ``workers`` threads run the jobs (the compiled loops release the GIL);
    ``on_result(i, result)`` is called from the thread that ran it as each run's result is
    ready (a batch's together). Each result is the single run's, bit for bit."""
    count = len(plants)
    controller_list = [controllers] * count if isinstance(controllers, Controller) else list(controllers)
    sensor_list = [sensors] * count if isinstance(sensors, SensorSettings) else list(sensors)
    if len(controller_list) != count or len(sensor_list) != count or len(seeds) != count:
        raise ValueError("plants, controllers, sensors and seeds must be as many")
    results: list[ClosedLoopResult | None] = [None] * count
    groups: dict[tuple, list[tuple[int, LaneRun]]] = {}
    jobs: list[int | list[tuple[int, LaneRun]]] = []  # a run alone, or a batch of lanes
    for index in range(count):
        samples = steps_per_sample(trajectory.duration, controller_list[index].sample_period, "run duration")
        ready = lane_run(
            plants[index],
            controller_list[index],
            trajectory,
            sensor_list[index],
            dt,
            int(seeds[index]),
            method,
            samples,
        )
        if isinstance(ready, str):
            jobs.append(index)
        else:
            groups.setdefault(ready.key, []).append((index, ready))
    for members in groups.values():
        samples = members[0][1].key[-1]
        size = max(1, min(width, RECORD_BYTES // ((samples + 1) * RECORD_COLUMNS * 8)))
        if workers > 1:  # keep every thread busy: a small group goes in one batch a thread
            size = min(size, max(1, -(-len(members) // workers)))
        jobs[:0] = [members[start : start + size] for start in range(0, len(members), size)]

    def run(job: int | list[tuple[int, LaneRun]]) -> None:
        if isinstance(job, int):
            index = job
            done = [
                (
                    index,
                    simulate_closed_loop(
                        plants[index],
                        controller_list[index],
                        trajectory,
                        sensors=sensor_list[index],
                        dt=dt,
                        seed=int(seeds[index]),
                        method=method,
                    ),
                )
            ]
        else:
            first_index, first = job[0]
            outcome = run_batch(
                [run for _, run in job], trajectory, sensor_list[first_index], dt, method, first.key[-1]
            )
            done = [(index, result) for (index, _), result in zip(job, outcome)]
        for index, result in done:
            results[index] = result
            if on_result is not None:
                on_result(index, result)

    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(run, jobs))
    else:
        for job in jobs:
            run(job)
    return results  # type: ignore[return-value]


def warm_up() -> None:
    """Compile the lanes into the cache (``famsim warmup``'s "sweep lanes" group): a 0.1 s
    batch of two linear PAM runs under qSMC. One compiled signature serves every model
    combination and law the lanes have (the model codes and the law are run-time values)."""
    from famsim.config import load_plant
    from famsim.control import Gains
    from famsim.signal import EstimatorSettings
    from famsim.trajectory import transition

    plant = load_plant("pam-23mm-linear")
    controller = Controller("qsmc", Gains(lam=40.0, eta=20.0, phi=0.05, kp=0.002), 1e-3, EstimatorSettings())
    simulate_lanes(
        [plant, plant],
        controller,
        transition(8e-3, 9e-3, 0.1),
        sensors=SensorSettings(),
        dt=1e-4,
        seeds=[1, 2],
    )
