"""famsim's rigs as python-control systems: nonlinear I/O systems, equilibria, linearisation.

python-control is an optional dependency (``pip install famsim[interop]``); importing this
module without it raises an :class:`ImportError` that says so.

- :func:`to_nlsys` makes a rig (:mod:`famsim.rigs`) a ``control.NonlinearIOSystem`` with the
  rig's named states, inputs and outputs; its right-hand side *is* the rig's compiled
  ``rhs``, so what python-control simulates is what famsim simulates (the hard stops
  aside: famsim's runners project a state past a stop back onto it after every step,
  python-control's integrators do not; the rig's ``rhs`` holds the acceleration at zero on
  a stop, which is enough for trajectories that start inside the stroke).
- :func:`equilibrium` finds the commands and the state that hold a slider at a contraction,
  or a joint at an angle with a given co-contraction (the sum of its chamber pressures), and
  refuses, in one sentence naming the limit, an operating point the rig cannot hold.
- :func:`linearize` gives ``control.StateSpace`` at an operating point (an equilibrium or
  any state and input), the valve's lag included as the states ``valve`` (slider) or
  ``flexor_valve`` and ``extensor_valve`` (joint); with a valve bandwidth of 0 the valve
  follows the command at once, its states do not move and do not act, and they are left
  out of the linear model (an uncontrollable, unobservable pole at 0 that would only stop
  a Riccati solver). :func:`zero_order_hold` (or ``linearize(..., sample_period=T)``)
  discretises it at the controller's sample period.

**The valve's kink.** A valve fills through one orifice and vents through another, so the
pressure rate is ``Pd = a + b_fill u`` for ``u >= 0`` and ``a + b_vent u`` for ``u < 0``:
not differentiable at ``u = 0``, where every equilibrium of these rigs sits (a closed
chamber at rest holds its pressure). The PAM 23 mm at mid-stroke fills 3.5 times faster
per volt than it vents. :func:`linearize` takes the side: ``valve_side="mean"`` (the
default) is the central derivative, the mean of the two gains (the describing gain of a
small command of either sign); ``"fill"`` and ``"vent"`` are the one-sided ones. A
linear design must be robust to the spread; the README's LQR example shows one that is.

**How the derivatives are taken.** By central differences of the rig's compiled ``rhs``
and ``outputs`` with Richardson extrapolation (two steps, ``h`` and ``h/2``, combined to
fourth order), each variable stepped at ``1e-4`` of its natural scale (the muscle's
relaxed length, 1 m/s, the supply pressure, the command limit, 1 rad, 1 rad/s). Rows the
rig states exactly (``d(contraction)/dt = velocity``, the valve's ``2 pi f_v (u - v)``) come
out exact. tests/interop holds them to 1e-6 of plain central differences written there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

try:
    import control
except ImportError:  # pragma: no cover - exercised by tests/interop/test_missing.py in a subprocess
    raise ImportError(
        "famsim.interop.control needs python-control: install famsim's interop extra "
        "(pip install 'famsim[interop]', which brings python-control 0.10.2 and gymnasium 1.4.0)"
    ) from None

from famsim import plant as plant_model
from famsim.params import PlantParameters
from famsim.rigs import RIGS, Rig, antagonist, slider
from famsim.rigs import rig as rig_named

PARAMETERS_KEY = "rig_parameters"
"""The key under which a system made by :func:`to_nlsys` reads the rig's compiled
parameters from python-control's ``params`` (given at creation, or to
``input_output_response(..., params={PARAMETERS_KEY: ...})``)."""

VALVE_SIDES = ("mean", "fill", "vent")
_RELATIVE_STEP = 1e-4


# ---- rigs and their parameters --------------------------------------------------------------------


def _rig(rig: Rig | str) -> Rig:
    if isinstance(rig, Rig):
        return rig
    return rig_named(str(rig))


def rig_parameters(rig: Rig | str, params: Any) -> Any:
    """The compiled parameters a rig's functions read, from what a user has at hand.

    Slider: a :class:`famsim.params.PlantParameters`, a preset name or TOML path, or an
    already compiled mirror. Joint (``antagonist``): a
    :class:`famsim.rigs.antagonist.JointRig`, a rig name (``joint-pam-23mm``) or path, or its
    compiled tree (:meth:`JointRig.parameters`: the muscles without their slider stands).
    """
    rig = _rig(rig)
    if isinstance(params, str):
        if rig.module is slider:
            from famsim.config import load_plant

            params = load_plant(params)
        else:
            from famsim.rigs.antagonist_file import load_rig

            params = load_rig(params)
    if isinstance(params, PlantParameters):
        if rig.module is not slider:
            raise TypeError(
                f"the {rig.name} rig takes a joint rig (JointRig or its name), not a slider preset"
            )
        return params.compiled()
    if isinstance(params, antagonist.JointRig):
        if rig.module is not antagonist:
            raise TypeError(f"the {rig.name} rig takes a slider preset (PlantParameters), not a joint rig")
        return params.parameters()
    if params is None:
        raise ValueError(
            f"the {rig.name} rig needs its parameters: a "
            + ("preset name or PlantParameters" if rig.module is slider else "rig name or JointRig")
        )
    return params  # a compiled mirror


def _lag_rates(rig: Rig, p: Any) -> tuple[float, ...]:
    """The valves' lag rates ``2 pi f_v`` [1/s], one a valve (0: no lag)."""
    if rig.module is slider:
        return (p.valve.lag_rate,)
    return (2.0 * math.pi * p.valve_bandwidth,) * 2


def _valve_states(rig: Rig) -> tuple[int, ...]:
    return (slider.VALVE,) if rig.module is slider else (antagonist.FLEXOR_VALVE, antagonist.EXTENSOR_VALVE)


def _rhs(rig: Rig, p: Any, time: float, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    z = np.ascontiguousarray(z, dtype=float)
    if rig.module is slider:
        return slider.rhs(float(time), z, float(u[0]), p)
    return antagonist.rhs(float(time), z, np.ascontiguousarray(u, dtype=float), p)


def _outputs(rig: Rig, p: Any, time: float, z: np.ndarray) -> np.ndarray:
    z = np.ascontiguousarray(z, dtype=float)
    if rig.module is slider:
        return np.array(slider.outputs(float(time), z, p), dtype=float)
    return np.asarray(antagonist.outputs(float(time), z, p), dtype=float)


def rhs_function(rig: Rig | str, params: Any):  # noqa: ANN201 - a callable
    """``f(t, z, u) -> zdot``: the rig's compiled right-hand side over named arrays, for
    scipy, python-control or a test (``z`` in the order of ``rig.state_names``, ``u`` of
    ``rig.input_names``; SI)."""
    rig = _rig(rig)
    p = rig_parameters(rig, params)
    return lambda t, z, u: _rhs(rig, p, t, z, np.atleast_1d(u))


# ---- python-control systems ---------------------------------------------------------------------


def to_nlsys(rig: Rig | str, params: Any = None, *, name: str | None = None) -> control.NonlinearIOSystem:
    """The rig as a python-control nonlinear I/O system with its named signals.

    Parameters
    ----------
    rig : a :class:`famsim.rigs.Rig` or its name (``"slider"``, ``"antagonist"``)
    params : the rig's parameters (see :func:`rig_parameters`); ``None`` leaves them to be
        given when the system is simulated, as ``params={PARAMETERS_KEY: compiled}``
    name : the system's name (default the rig's)

    Returns
    -------
    control.NonlinearIOSystem
        States, inputs and outputs named and ordered as the rig declares them (slider:
        ``contraction`` [m], ``velocity`` [m/s], ``pressure`` [Pa gauge], ``valve`` [V];
        input ``command`` [V]; outputs ``contraction``, ``pressure``, ``tension`` [N]).
    """
    rig = _rig(rig)
    compiled = None if params is None else rig_parameters(rig, params)

    def parameters(given: dict | None) -> Any:
        p = (given or {}).get(PARAMETERS_KEY, compiled)
        if p is None:
            raise ValueError(
                f"the {rig.name} system has no parameters: make it with to_nlsys(rig, params) or "
                f"simulate it with params={{{PARAMETERS_KEY!r}: ...}}"
            )
        return p

    def update(t: float, z: np.ndarray, u: np.ndarray, given: dict) -> np.ndarray:
        return _rhs(rig, parameters(given), t, z, np.atleast_1d(u))

    def output(t: float, z: np.ndarray, u: np.ndarray, given: dict) -> np.ndarray:
        return _outputs(rig, parameters(given), t, z)

    return control.nlsys(
        update,
        output,
        states=list(rig.state_names),
        inputs=list(rig.input_names),
        outputs=list(rig.output_names),
        name=name or rig.name,
        params={} if compiled is None else {PARAMETERS_KEY: compiled},
    )


@dataclass(frozen=True)
class OperatingPoint:
    """A rig's state and inputs at one time, SI, in the rig's order (named by
    ``state_names`` and ``input_names``)."""

    rig: str
    state: np.ndarray
    input: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    time: float = 0.0

    def named(self) -> dict[str, float]:
        """Every state and input by name."""
        values = dict(zip(self.state_names, map(float, self.state)))
        values.update(zip(self.input_names, map(float, self.input)))
        return values


def operating_point(rig: Rig | str, state: Any, inputs: Any, time: float = 0.0) -> OperatingPoint:
    """Any state and inputs of ``rig`` as an operating point (need not be an equilibrium)."""
    rig = _rig(rig)
    state = np.array(state, dtype=float).reshape(-1)
    inputs = np.array(inputs, dtype=float).reshape(-1)
    if state.size != rig.state_count:
        raise ValueError(
            f"the {rig.name} rig has {rig.state_count} states ({', '.join(rig.state_names)}); got {state.size}"
        )
    if inputs.size != len(rig.input_names):
        raise ValueError(
            f"the {rig.name} rig has {len(rig.input_names)} inputs ({', '.join(rig.input_names)}); got {inputs.size}"
        )
    return OperatingPoint(rig.name, state, inputs, rig.state_names, rig.input_names, float(time))


def _holding_command(drift: float, fill: float, vent: float, limit: float, what: str) -> float:
    """The command [V] that makes ``Pd = drift + b u`` zero on the valve side it needs."""
    if drift == 0.0:
        return 0.0
    gain = fill if drift < 0.0 else vent
    if not gain > 0.0:
        raise ValueError(f"{what}: the valve has no authority left to hold the pressure there")
    command = -drift / gain
    if abs(command) > limit:
        raise ValueError(
            f"{what}: holding the pressure needs {command:.4g} V, beyond the valve's +-{limit:.4g} V"
        )
    return command


def equilibrium(
    rig: Rig | str, params: Any, target: float, *, co_contraction: float | None = None
) -> OperatingPoint:
    """The commands and the state that hold the rig at rest at ``target``.

    Parameters
    ----------
    rig : ``"slider"`` or ``"antagonist"`` (or the :class:`famsim.rigs.Rig`)
    params : the rig's parameters (see :func:`rig_parameters`)
    target : slider: the contraction [m]; joint: the angle [rad]
    co_contraction : joint only: the sum of the chamber pressures ``P_f + P_e`` [Pa gauge]
        the joint holds (it sets the joint's stiffness; required, no default)

    Returns
    -------
    OperatingPoint
        Zero velocity, the pressure(s) that balance the load, the valve(s) at the holding
        command(s) (0 V for a chamber without leakage at rest).

    Raises
    ------
    ValueError
        When the rig cannot rest there: a slider contraction beyond what the supply
        pressure holds, below the hard stop or past the braid's limit; a joint angle outside
        its limits or a co-contraction that no split between the chambers balances.
    """
    rig = _rig(rig)
    p = rig_parameters(rig, params)
    target = float(target)
    if not math.isfinite(target):
        raise ValueError(f"the target must be finite (got {target!r})")
    if rig.module is slider:
        return _slider_equilibrium(rig, p, target, co_contraction)
    return _joint_equilibrium(rig, p, target, co_contraction)


def _slider_equilibrium(rig: Rig, p: Any, contraction: float, co_contraction: float | None) -> OperatingPoint:
    from famsim.closed_loop import resting_state

    if co_contraction is not None:
        raise ValueError("the slider has one muscle: co_contraction is for the joint (antagonist) rig")
    what = f"the slider cannot hold a contraction of {contraction * 1e3:.4g} mm"
    if contraction < 0.0 and p.tube.model != plant_model.PIECEWISE_STIFFNESS:
        raise ValueError(f"{what}: it is below the hard stop at 0 mm; choose a contraction of 0 mm or more")
    if p.contraction_stop > 0.0 and contraction > p.contraction_stop:
        raise ValueError(
            f"{what}: it is past the end stop at {p.contraction_stop * 1e3:.4g} mm; choose a smaller contraction"
        )
    try:
        state = resting_state(p, contraction)
    except ValueError as error:
        if "supply pressure" not in str(error):
            raise ValueError(f"{what}: {_reason(str(error))}") from None
        most = _holdable_contraction(p, contraction)
        raise ValueError(
            f"{what}: with its supply pressure ({p.fluid.supply_pressure / 1e3:.4g} kPa gauge) it holds at most "
            f"{most * 1e3:.4g} mm at rest; choose a target between 0 and {most * 1e3:.4g} mm or lighten the load"
        ) from None
    status = slider.check_state(state, p)
    if status != 0:
        raise ValueError(
            f"{what}: the state breaks the muscle's limits there (status {status}); choose a smaller contraction"
        )
    drift, fill = plant_model.pressure_rate_coefficients(contraction, 0.0, state[slider.PRESSURE], 1.0, p)
    vent = plant_model.pressure_rate_coefficients(contraction, 0.0, state[slider.PRESSURE], -1.0, p)[1]
    command = _holding_command(drift, fill, vent, p.valve.max_command, what)
    state[slider.VALVE] = command
    return OperatingPoint(rig.name, state, np.array([command]), rig.state_names, rig.input_names)


def _reason(message: str) -> str:
    """famsim.closed_loop.resting_state's reason, without its own lead-in."""
    return (
        message.split(": ", 1)[1] if message.startswith("the plant cannot") and ": " in message else message
    )


def _holdable_contraction(p: Any, beyond: float) -> float:
    """[m] the largest contraction the slider holds at rest with its supply pressure, below
    ``beyond`` (which it cannot hold): bisection to 1 um (as famsim.preflight.holdable_stroke)."""
    from famsim.closed_loop import resting_state

    low, high = 0.0, beyond
    while high - low > 1e-6:
        middle = 0.5 * (low + high)
        try:
            resting_state(p, middle)
        except ValueError:
            high = middle
        else:
            low = middle
    return low


def _joint_equilibrium(rig: Rig, p: Any, angle: float, co_contraction: float | None) -> OperatingPoint:
    if co_contraction is None:
        raise ValueError(
            "the joint's equilibrium needs co_contraction: the sum of its chamber pressures P_f + P_e [Pa] "
            "(e.g. 400e3 for 400 kPa)"
        )
    co_contraction = float(co_contraction)
    degrees = math.degrees(angle)
    what = f"the joint cannot hold {degrees:.4g} deg at a co-contraction of {co_contraction / 1e3:.4g} kPa"
    if not p.angle_min < angle < p.angle_max:
        raise ValueError(
            f"{what}: the angle is not inside the joint's limits ({math.degrees(p.angle_min):.4g} to "
            f"{math.degrees(p.angle_max):.4g} deg); choose an angle between them"
        )
    try:
        flexor_pressure, extensor_pressure = antagonist.resting_pressures(p, angle, co_contraction)
    except ValueError as error:
        raise ValueError(f"{what}: {error}") from None
    state = np.array([angle, 0.0, flexor_pressure, extensor_pressure, 0.0, 0.0])
    status = antagonist.check_state(state, p)
    if status != 0:
        raise ValueError(f"{what}: a muscle breaks its limits there (status {status}); choose another angle")
    commands = []
    for muscle, contraction, pressure, name in (
        (p.flexor, antagonist.flexor_contraction(angle, p), flexor_pressure, "flexor"),
        (p.extensor, antagonist.extensor_contraction(angle, p), extensor_pressure, "extensor"),
    ):
        drift, fill = plant_model.pressure_rate_coefficients(contraction, 0.0, pressure, 1.0, muscle)
        vent = plant_model.pressure_rate_coefficients(contraction, 0.0, pressure, -1.0, muscle)[1]
        commands.append(_holding_command(drift, fill, vent, muscle.valve.max_command, f"{what} ({name})"))
    state[antagonist.FLEXOR_VALVE], state[antagonist.EXTENSOR_VALVE] = commands
    return OperatingPoint(rig.name, state, np.array(commands), rig.state_names, rig.input_names)


# ---- linearisation --------------------------------------------------------------------------------


def _scales(rig: Rig, p: Any) -> tuple[np.ndarray, np.ndarray]:
    """Natural scales of the states and the inputs (the difference steps are a fraction)."""
    if rig.module is slider:
        states = np.array([p.geometry.relaxed_length, 1.0, p.fluid.supply_pressure, p.valve.max_command])
        return states, np.array([p.valve.max_command])
    states = np.array(
        [
            1.0,
            1.0,
            p.flexor.fluid.supply_pressure,
            p.extensor.fluid.supply_pressure,
            p.flexor.valve.max_command,
            p.extensor.valve.max_command,
        ]
    )
    return states, np.array([p.flexor.valve.max_command, p.extensor.valve.max_command])


def _derivative(function, point: np.ndarray, index: int, step: float, side: str) -> np.ndarray:
    """d function / d point[index] by differences of ``step``: central with Richardson
    extrapolation (``side="mean"``), or one-sided of the same order (``"fill"``: forward,
    ``"vent"``: backward) for an input at the valve's kink."""

    def at(offset: float) -> np.ndarray:
        moved = point.copy()
        moved[index] += offset
        return function(moved)

    if side == "mean":
        coarse = (at(step) - at(-step)) / (2.0 * step)
        fine = (at(0.5 * step) - at(-0.5 * step)) / step
        return (4.0 * fine - coarse) / 3.0
    sign = 1.0 if side == "fill" else -1.0
    h = sign * step
    # second-order one-sided difference, then Richardson: (-3 f0 + 4 f1 - f2) / 2h is O(h^2)
    base = at(0.0)
    coarse = (-3.0 * base + 4.0 * at(h) - at(2.0 * h)) / (2.0 * h)
    fine = (-3.0 * base + 4.0 * at(0.5 * h) - at(h)) / h
    return (4.0 * fine - coarse) / 3.0


def jacobians(
    rig: Rig | str, params: Any, point: OperatingPoint, *, valve_side: str = "mean"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of the rig at ``point``, every state kept (see :func:`linearize`)."""
    rig = _rig(rig)
    p = rig_parameters(rig, params)
    if valve_side not in VALVE_SIDES:
        raise ValueError(f"valve_side {valve_side!r} is unknown; choose one of {', '.join(VALVE_SIDES)}")
    _refuse_stops(rig, p, point)
    state_scale, input_scale = _scales(rig, p)
    z0, u0, t0 = point.state.astype(float), point.input.astype(float), float(point.time)
    n, m = z0.size, u0.size
    outputs = len(rig.output_names)
    a, b = np.zeros((n, n)), np.zeros((n, m))
    c, d = np.zeros((outputs, n)), np.zeros((outputs, m))
    valves = _valve_states(rig)
    for j in range(n):
        step = _RELATIVE_STEP * state_scale[j]
        # a lagging valve's state at its kink (0 V) takes the chosen side; elsewhere the central derivative
        side = valve_side if j in valves and z0[j] == 0.0 else "mean"
        a[:, j] = _derivative(lambda z: _rhs(rig, p, t0, z, u0), z0, j, step, side)
        c[:, j] = _derivative(lambda z: _outputs(rig, p, t0, z), z0, j, step, "mean")
    for j in range(m):
        step = _RELATIVE_STEP * input_scale[j]
        # a command at the kink (0 V) takes the chosen side (it acts on the chamber only without lag)
        side = valve_side if u0[j] == 0.0 else "mean"
        b[:, j] = _derivative(lambda u: _rhs(rig, p, t0, z0, u), u0, j, step, side)
    # the rows the rig states exactly: d(position)/dt = velocity, the valves' first-order lags
    a[0, :] = 0.0
    a[0, 1] = 1.0
    b[0, :] = 0.0
    for k, (index, rate) in enumerate(zip(_valve_states(rig), _lag_rates(rig, p))):
        a[index, :] = 0.0
        b[index, :] = 0.0
        a[index, index] = -rate
        b[index, k] = rate
    return a, b, c, d


def _refuse_stops(rig: Rig, p: Any, point: OperatingPoint) -> None:
    """A rig is not differentiable on a hard stop (its acceleration is held at zero there)."""
    z = point.state
    if rig.module is slider:
        x = z[slider.CONTRACTION]
        if p.tube.model != plant_model.PIECEWISE_STIFFNESS and x <= 0.0:
            raise ValueError(
                f"the slider is on its hard stop at {x * 1e3:.4g} mm, where it is not differentiable; "
                "linearise at a contraction inside the stroke"
            )
        if p.contraction_stop > 0.0 and x >= p.contraction_stop:
            raise ValueError(
                f"the slider is on its end stop at {x * 1e3:.4g} mm, where it is not differentiable; "
                "linearise at a contraction inside the stroke"
            )
    elif not p.angle_min < z[antagonist.ANGLE] < p.angle_max:
        raise ValueError(
            f"the joint is at its limit ({math.degrees(z[antagonist.ANGLE]):.4g} deg), where it is not "
            "differentiable; linearise at an angle inside its range"
        )


def linearize(
    rig: Rig | str,
    params: Any,
    point: OperatingPoint,
    *,
    valve_side: str = "mean",
    sample_period: float | None = None,
    name: str | None = None,
) -> control.StateSpace:
    """The rig linearised at ``point``: ``control.StateSpace`` with named signals.

    Parameters
    ----------
    rig, params : the rig and its parameters (see :func:`rig_parameters`)
    point : from :func:`equilibrium` (or :func:`operating_point` for any state and input)
    valve_side : at a command of exactly 0 V (the valve's kink, where every equilibrium
        sits): ``"mean"`` the central derivative, the mean of the fill and vent gains;
        ``"fill"`` or ``"vent"`` one side's (module docstring)
    sample_period : [s] when given, the zero-order-hold discretisation at this period
        (:func:`zero_order_hold`) instead of the continuous model
    name : the system's name

    Returns
    -------
    control.StateSpace
        Deviations from ``point`` in SI: ``d/dt dz = A dz + B du``, ``dy = C dz + D du`` with
        the rig's state, input and output names. The valve states are kept when the valve
        lags (bandwidth > 0) and left out when it follows the command at once.
    """
    rig = _rig(rig)
    a, b, c, d = jacobians(rig, params, point, valve_side=valve_side)
    p = rig_parameters(rig, params)
    keep = [
        j
        for j in range(rig.state_count)
        if not (j in _valve_states(rig) and _lag_rates(rig, p)[_valve_states(rig).index(j)] == 0.0)
    ]
    system = control.ss(
        a[np.ix_(keep, keep)],
        b[keep, :],
        c[:, keep],
        d,
        states=[rig.state_names[j] for j in keep],
        inputs=list(rig.input_names),
        outputs=list(rig.output_names),
        name=name or f"{rig.name}_linear",
    )
    if sample_period is not None:
        return zero_order_hold(system, sample_period)
    return system


def zero_order_hold(system: control.StateSpace, sample_period: float) -> control.StateSpace:
    """``system`` discretised with a zero-order hold at ``sample_period`` [s] (the
    controller's: famsim's runners hold each command over one sample), names kept."""
    sample_period = float(sample_period)
    if not (math.isfinite(sample_period) and sample_period > 0.0):
        raise ValueError(f"the sample period must be positive (got {sample_period!r} s)")
    return control.c2d(system, sample_period, method="zoh")


def state_feedback_gains(
    gain: Any,
    linear: control.StateSpace,
    point: OperatingPoint,
    *,
    command_delay: int = 0,
    max_command: float = 10.0,
    params: Any = None,
    holding_range: tuple[float, float] | None = None,
    holding_points: int = 33,
):  # noqa: ANN201 - famsim.control.statefeedback.StateFeedbackGains
    """famsim's ``statefeedback`` law from a python-control design on the slider.

    Parameters
    ----------
    gain : ``K`` as ``control.lqr`` / ``control.dlqr`` / ``control.place`` return it, one
        row over ``linear``'s states, with one more column (last) when it was designed with
        ``integral_action`` on the contraction: ``u = u_0 - K (z - z_0) - k_int int(x - x_D)``
    linear : the model the design was made on, from :func:`linearize` (continuous, or its
        zero-order hold: then a ``dlqr`` integral column is a per-sample sum, and is divided
        by the sample period here to act on ``int(x - x_D) dt``)
    point : the operating point ``linear`` was taken at
    command_delay : samples (0 or 1) the stand holds a command before its valve gets it
        (the stand's ``delay_samples``), for the law's valve estimate; the law's estimate
        models one sample at most (:class:`famsim.control.statefeedback.StateFeedbackGains`
        refuses more): on a stand with ``delay_samples`` N above 1, pass 1 and the estimate
        leads the valve by N - 1 samples
    max_command : [V] the law's saturation
    params, holding_range, holding_points : with the slider's parameters and a range of
        contractions ``(low, high)`` [m], the law's pressure reference is the rig's own
        holding pressure (:func:`equilibrium`) at ``holding_points`` contractions over it,
        interpolated at ``x_D``, instead of the linear model's (see
        :mod:`famsim.control.statefeedback`)

    Returns
    -------
    famsim.control.statefeedback.StateFeedbackGains
        For ``famsim.control.Controller("statefeedback", gains, sample_period, estimator)``.
    """
    from famsim.control.statefeedback import STATE_NAMES, StateFeedbackGains

    if point.rig != "slider":
        raise ValueError(f"the statefeedback law is the slider's; this design is for the {point.rig!r} rig")
    names = list(linear.state_labels)
    gain = np.atleast_2d(np.asarray(gain, dtype=float))
    if gain.shape[0] != 1 or gain.shape[1] not in (len(names), len(names) + 1):
        raise ValueError(
            f"K must be one row over the model's {len(names)} states ({', '.join(names)}), plus one "
            f"integral column at most; got shape {gain.shape}"
        )
    discrete = control.isdtime(linear, strict=True)
    period = float(linear.dt) if discrete else 0.0
    a, b = np.asarray(linear.A, dtype=float), np.asarray(linear.B, dtype=float)
    if discrete:  # the same equilibria: (A_d - I) z + B_d u = 0
        a = a - np.eye(a.shape[0])
    integral = 0.0
    if gain.shape[1] == len(names) + 1:
        integral = float(gain[0, -1]) / (period if discrete else 1.0)
    state_gain = np.zeros(len(STATE_NAMES))
    for j, label in enumerate(names):
        state_gain[STATE_NAMES.index(label)] = gain[0, j]
    bandwidth = 0.0
    if "valve" in names:
        v = names.index("valve")
        pole = float(linear.A[v, v])
        rate = -math.log(pole) / period if discrete else -pole
        bandwidth = rate / (2.0 * math.pi)
    contractions, pressures = (), ()
    if holding_range is not None:
        if params is None:
            raise ValueError("a holding table needs the slider's parameters (params=...)")
        contractions = np.linspace(float(holding_range[0]), float(holding_range[1]), int(holding_points))
        pressures = [equilibrium("slider", params, x).state[slider.PRESSURE] for x in contractions]
    return StateFeedbackGains.from_design(
        state_gain[: len(names)],
        a,
        b[:, 0],
        point.state[: len(names)],
        float(point.input[0]),
        integral_gain=integral,
        valve_bandwidth=bandwidth,
        command_delay=command_delay,
        max_command=max_command,
        hold_contractions=contractions,
        hold_pressures=pressures,
    )


__all__ = [
    "PARAMETERS_KEY",
    "RIGS",
    "OperatingPoint",
    "equilibrium",
    "jacobians",
    "linearize",
    "operating_point",
    "rhs_function",
    "rig_parameters",
    "state_feedback_gains",
    "to_nlsys",
    "zero_order_hold",
]
