"""Experiment files: one simulated test stand, its trajectories, and the laws run on it.

An experiment file is TOML with unit strings, validated here once into SI dataclasses;
every error names the field, the value and the fix. The built-in files (the seed's chapter
7, in ``famsim/experiments/data``) are the documentation of the format; a user copies one
and changes its trajectory, law, gains, sensors or plant. Tables:

``[experiment]``  ``name``, ``title``, ``seed_tables``, ``description``, ``tune_on`` (the
                  trajectory the tuning runs on)
``[stand]``       ``plant`` and ``model`` (preset names or TOML paths, relative to the file),
                  ``sample_period``, ``integrator_step``, ``method``, ``valve_bandwidth``,
                  ``noise_seed``, ``realistic`` (every stand effect left off at its typical
                  value, :func:`famsim.stand.realistic_stand`), ``calibration`` (the actuator
                  whose calibrated stand, :mod:`famsim.calibrate`, the file's runs also use)
``[sensors]``     :class:`famsim.signal.SensorSettings` fields with units
``[estimator]``   :class:`famsim.signal.EstimatorSettings` fields with units
``[safety]``      optional limits of a run on a stand (``famsim stand run``): ``position_min``,
                  ``position_max``, ``pressure_max``, ``command_rate_max``, ``watchdog_samples``,
                  ``stale_samples`` (:class:`famsim.hardware.run.SafetyLimits`)
``[[trajectories]]``  ``name``, ``label``, ``kind`` and the kind's fields; optional ``pushes``
``[[laws]]``      ``name`` (the run's label), ``law`` (:data:`famsim.control.LAWS`), ``label``,
                  ``reaching`` (of the tuned law; default the seed's 6.29, "proportional"),
                  ``seed_reaching`` (the form the seed's gain units imply), optional ``model``; ``[laws.seed_gains]`` (as the seed prints
                  them, converted here), ``seed_gain_notes``; ``[laws.seed_units_gains]`` (the printed numbers read in
                  the seed's units: inch, lbf, the mm bracket) and ``seed_units_notes``; ``[laws.tuning]`` ``start``, ``free`` and ``max_evaluations`` (default 60)
``[[reported]]``  the seed's numbers: ``trajectory``, ``law`` and metrics with units
``[[claims]]``    the seed's claims as checks (see :class:`Claim`)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from famsim import trajectory as tr
from famsim.config import ConfigError, _suggest, load_plant, to_si
from famsim.control.controller import LAWS, REACHING_FORMS, Gains, check_gains
from famsim.fields import declared_fields
from famsim.integrate import method as _integration_method
from famsim.params import MAX_DISTURBANCE_POINTS, PlantParameters
from famsim.preflight import PreflightError, check_run_size, check_trajectory
from famsim.signal import MAX_DELAY_SAMPLES, EstimatorSettings, SensorSettings
from famsim.stand import StandSettings

METRIC_UNITS: dict[str, str] = {
    "max_abs_error_m": "m",
    "rms_error_m": "m",
    "mean_error_m": "m",
    "steady_state_error_m": "m",
    "steady_state_band_m": "m",
    "settling_time_s": "s",
    "lag_s": "s",
    "powered_max_error_m": "m",
    "unpowered_max_error_m": "m",
    "overshoot_m": "m",
    "apparent_stiffness_n_per_m": "N/m",
    "saturated_fraction": "",
    "sign_changes_per_s": "1/s",
    "command_variation_V_per_s": "V/s",
    "command_hf_fraction": "",
    "command_hf_rms_fraction": "",
}
"""Every metric famsim reports for a run, with its SI unit (results.json keys)."""


@dataclass(frozen=True)
class Pushes:
    """Random pushes and pulls on the load cell: ``count`` triangles of up to ``max_force``
    [N] each lasting ``duration`` [s], at random times after ``start`` [s], from ``seed``."""

    count: int
    max_force: float
    duration: float
    start: float
    seed: int

    def table(self, end: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(times [s], tensions [N])`` for the plant's disturbance table."""
        rng = np.random.default_rng(self.seed)
        slots = np.linspace(self.start, end - self.duration, self.count + 1)[:-1]
        spacing = slots[1] - slots[0] if self.count > 1 else end - self.start - self.duration
        times: list[float] = [0.0]
        tensions: list[float] = [0.0]
        for slot in slots:
            begin = slot + rng.uniform(0.0, max(spacing - self.duration, 0.0) * 0.8)
            force = rng.uniform(0.3, 1.0) * self.max_force * rng.choice([-1.0, 1.0])
            times += [begin, begin + self.duration / 2, begin + self.duration]
            tensions += [0.0, force, 0.0]
        return tuple(times), tuple(tensions)


@dataclass(frozen=True)
class TrajectorySpec:
    """One trajectory of an experiment and how its run is judged."""

    name: str
    label: str
    trajectory: tr.Trajectory
    kind: str
    step: tuple[float, float, float] | None = None  # (time [s], initial [m], final [m]) for settling and lag
    rest_min_duration: float | None = None  # [s] holds at least this long count for the steady state
    pushes: Pushes | None = None
    demands_saturation: bool = (
        False  # a step, or more flow than the valve gives: the command limits do not apply
    )


@dataclass(frozen=True)
class LawRun:
    """A law as an experiment runs it: with the seed's gains (if the seed gives them) and
    with gains from the tuning procedure."""

    name: str
    law: str
    label: str
    seed_gains: Gains | None
    seed_gain_notes: str
    tuning_start: Gains
    tuning_free: tuple[str, ...]
    model: PlantParameters | None
    model_name: str | None
    tuning_evaluations: int = 80
    tuning_starts: int = 12  # gain sets of the tuning's global stage
    seed_units_gains: Gains | None = None  # the seed's printed gains read in the seed's units (issue 14)
    seed_units_notes: str = ""  # the reading and its evidence


@dataclass(frozen=True)
class Reported:
    """Numbers the seed reports for one (trajectory, law), in SI."""

    trajectory: str
    law: str
    metrics: dict[str, float]


@dataclass(frozen=True)
class Claim:
    """A claim of the seed, as a check on the results.

    ``kind = "lower"``: ``metric`` of ``law`` is below that of ``than`` on each of
    ``trajectories``. ``kind = "below"``: ``metric`` of each of ``laws`` is at most
    ``value`` on each of ``trajectories``.
    """

    text: str
    kind: str
    metric: str
    trajectories: tuple[str, ...]
    law: str = ""
    than: str = ""
    laws: tuple[str, ...] = ()
    value: float = math.nan


@dataclass(frozen=True)
class ExperimentSpec:
    """A validated experiment file, SI inside."""

    name: str
    title: str
    seed_tables: tuple[str, ...]
    description: str
    source: str
    plant: PlantParameters
    plant_name: str
    model: PlantParameters | None
    model_name: str | None
    stand: StandSettings
    estimator: EstimatorSettings
    trajectories: tuple[TrajectorySpec, ...]
    laws: tuple[LawRun, ...]
    tune_on: str
    reported: tuple[Reported, ...] = ()
    claims: tuple[Claim, ...] = ()
    document: dict = field(default_factory=dict, repr=False)
    warnings: tuple[str, ...] = ()  # from the checks before any run (famsim.preflight), each naming its fix
    calibration: str = ""  # the stand calibration this file's stand takes (famsim.calibrate), "" for none

    # the stand's settings under the names experiment code has always used
    sample_period = property(lambda self: self.stand.sample_period, doc="[s] the controller's sample period")
    integrator_step = property(lambda self: self.stand.integrator_step, doc="[s]")
    method = property(lambda self: self.stand.method, doc="the fixed-step integrator")
    valve_bandwidth = property(lambda self: self.stand.valve_bandwidth, doc="[Hz] (plant.valve.bandwidth)")
    noise_seed = property(lambda self: self.stand.noise_seed, doc="seeds the sensor noise")
    sensors = property(lambda self: self.stand.sensors, doc="the stand's sensors")

    def trajectory(self, name: str) -> TrajectorySpec:
        return next(t for t in self.trajectories if t.name == name)

    def plant_for(self, trajectory: TrajectorySpec) -> PlantParameters:
        """The stand's plant, with the trajectory's pushes on its load cell."""
        if trajectory.pushes is None:
            return self.plant
        times, tensions = trajectory.pushes.table(trajectory.trajectory.duration)
        load = dataclasses.replace(self.plant.load, disturbance_times=times, disturbance_tensions=tensions)
        return self.plant.replace(load=load)


# ---- reading -------------------------------------------------------------------------------------
_TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "experiment": ("name", "title", "seed_tables", "description", "tune_on"),
    "stand": (
        "plant",
        "model",
        "sample_period",
        "integrator_step",
        "method",
        "valve_bandwidth",
        "noise_seed",
        "realistic",
        "calibration",
    ),
    "sensors": tuple(entry.key for entry in declared_fields(SensorSettings)),
    "estimator": tuple(
        entry.key for entry in declared_fields(EstimatorSettings) if entry.declaration.in_toml
    ),
    "safety": (  # a stand's limits (famsim stand run; checked by famsim.hardware.run.safety_limits)
        "position_min",
        "position_max",
        "pressure_max",
        "command_rate_max",
        "watchdog_samples",
        "stale_samples",
    ),
    "trajectories": (),
    "laws": (),
    "reported": (),
    "claims": (),
}
_SENSOR_UNITS = {
    entry.key: entry.declaration.unit
    for entry in declared_fields(SensorSettings)
    if entry.declaration.unit not in (None, "")
}
"""The sensors' dimensional fields and their SI units, from their declarations."""
_SENSOR_EXAMPLES = {entry.key: entry.declaration.example for entry in declared_fields(SensorSettings)}
_TRAJECTORY_FIELDS: dict[str, dict[str, str]] = {
    "square-like": {"offset": "m", "amplitude": "m", "transition_time": "s", "rest_time": "s", "cycles": ""},
    "sine": {"offset": "m", "amplitude": "m", "frequency": "Hz", "duration": "s"},
    "step": {"initial": "m", "final": "m", "step_time": "s", "duration": "s"},
    "hold": {"position": "m", "duration": "s"},
}
_OPTIONAL_TRAJECTORY_FIELDS = {"rest_time"}
_PUSH_FIELDS = {"count": "", "max_force": "N", "duration": "s", "start": "s", "seed": ""}


def gain_unit(law: str, gain: str, reaching: str) -> str:
    """The SI unit of a gain of a law (pint syntax; "" is dimensionless)."""
    family = LAWS[law].code.name
    if gain == "kp":
        return {"SMC": "", "SMIC": "", "QSMC": "V*s^3/m", "LIC": "V/N", "PID": "V/m"}[family]
    if gain == "ki":
        return "1/s^2" if family == "QSMC" else "V/(m*s)"
    if gain == "eta":
        surface = "m/s^2"
        return f"{surface}/s" if reaching == "classical" else "1/s"
    if gain == "phi":
        return "m/s^2"
    return {
        "lam": "1/s",
        "q": "",
        "kd": "V*s/m",
        "derivative_pole": "1/s",
        "virtual_mass": "kg",
        "virtual_damping": "N*s/m",
        "virtual_stiffness": "N/m",
        "desired_force": "N",
        "max_command": "V",
    }[gain]


_GAIN_EXAMPLES = {
    "": "1.0",
    "1/s": '"20 1/s"',
    "m/s^2": '"0.05 m/s^2"',
    "m/s^2/s": '"25 mm/s^3"',
    "V*s^3/m": '"0.002 V*s^3/m"',
    "V/N": '"0.05 V/N"',
    "V/m": '"4 V/mm"',
    "1/s^2": '"0.1 1/s^2"',
    "V/(m*s)": '"0.08 V/(mm*s)"',
    "V*s/m": '"4e-3 V*s/mm"',
    "kg": '"0.5 kg"',
    "N*s/m": '"1.75 N*s/m"',
    "N/m": '"876 N/m"',
    "N": '"0 N"',
    "V": '"10 V"',
}


def gains_from_table(table: Any, law: str, reaching: str, where: str, check: bool = True) -> Gains:
    """Gains of ``law`` from a TOML table of unit strings (``where`` names it in errors);
    ``check=False`` accepts a partial table (overrides of other gains)."""
    if not isinstance(table, dict):
        raise ConfigError(f'`{where}` must be a table of gains, e.g. {{ lam = "20 1/s", kp = 1.0 }}')
    known = [f.name for f in dataclasses.fields(Gains) if f.name != "reaching"]
    values: dict[str, Any] = {"reaching": reaching}
    for key, raw in table.items():
        if key not in known:
            raise ConfigError(
                f"`{where}.{key}` is not a gain; {_suggest(key, known)}gains: {', '.join(known)}"
            )
        unit = gain_unit(law, key, reaching)
        values[key] = to_si(raw, unit, f"{where}.{key}", _GAIN_EXAMPLES.get(unit, '"1.0"'))
    gains = Gains(**values)
    if check:
        try:
            check_gains(law, gains)
        except ValueError as error:
            raise ConfigError(f"`{where}`: {error}") from None
    return gains


def _require(table: dict, key: str, where: str, example: str) -> Any:
    if key not in table:
        raise ConfigError(f"`{where}.{key}` is missing; add it, e.g. {key} = {example}")
    return table[key]


def _text(table: dict, key: str, where: str, default: str | None = None) -> str:
    value = table.get(key, default) if default is not None else _require(table, key, where, '"..."')
    if not isinstance(value, str):
        raise ConfigError(f"`{where}.{key}` ({value!r}) must be a string")
    return value


def _integer(value: Any, where: str, low: int, high: int | None = None) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < low
        or (high is not None and value > high)
    ):
        span = f"from {low} to {high}" if high is not None else f"at least {low}"
        raise ConfigError(f"`{where}` ({value!r}) must be a whole number {span}")
    return value


def _check_keys(table: dict, allowed: tuple[str, ...] | set[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(
                f"`{where}.{key}` is not a known key; {_suggest(key, list(allowed))}"
                f"known: {', '.join(allowed)}"
            )


def _plant(reference: str, folder: Path | None, where: str) -> PlantParameters:
    if folder is not None and reference.endswith(".toml") and not Path(reference).is_absolute():
        reference = str(folder / reference)
    try:
        return load_plant(reference)
    except ConfigError as error:
        raise ConfigError(f"`{where}`: {error}") from None


def _planned_duration(kind: str, values: dict[str, float]) -> float:
    """[s] how long a trajectory of ``kind`` lasts, from its fields, before it is built."""
    if kind == "square-like":
        return (
            values["cycles"] * 2.0 * (values["transition_time"] + values["rest_time"]) + values["rest_time"]
        )
    return values["duration"]


def _trajectory(table: Any, index: int, run: tuple[float, float, int] | None = None) -> TrajectorySpec:
    """One [[trajectories]] table; ``run`` = (sample period [s], integrator step [s], stages)
    checks the size of a run on it before the trajectory is built (:mod:`famsim.preflight`)."""
    where = f"trajectories[{index}]"
    if not isinstance(table, dict):
        raise ConfigError(f"`{where}` must be a table ([[trajectories]])")
    name = _text(table, "name", where)
    kind = _text(table, "kind", where)
    if kind not in _TRAJECTORY_FIELDS:
        raise ConfigError(
            f"`{where}.kind` ({kind!r}) is not a trajectory kind; {_suggest(kind, list(_TRAJECTORY_FIELDS))}"
            f"choose one of {', '.join(_TRAJECTORY_FIELDS)}"
        )
    fields_ = _TRAJECTORY_FIELDS[kind]
    _check_keys(table, set(fields_) | {"name", "label", "kind", "pushes", "rest_min_duration"}, where)
    values: dict[str, float] = {}
    for key, unit in fields_.items():
        if key not in table and key in _OPTIONAL_TRAJECTORY_FIELDS:
            values[key] = 0.0
            continue
        raw = _require(table, key, where, '"5 mm"' if unit == "m" else '"5 s"' if unit == "s" else "1")
        if unit == "":
            values[key] = _integer(raw, f"{where}.{key}", 1)
        else:
            values[key] = to_si(raw, unit, f"{where}.{key}", '"5 mm"' if unit == "m" else '"5 s"')
            if key in ("amplitude", "rest_time") and values[key] < 0.0:
                raise ConfigError(f"`{where}.{key}` ({raw!r}) must not be negative; correct it")
    step = None
    if run is not None:
        try:
            check_run_size(
                _planned_duration(kind, values), run[0], run[1], stages=run[2], where=f"`{where}` ({name})"
            )
        except PreflightError as error:
            raise ConfigError(str(error)) from None
    try:
        if kind == "square-like":
            trajectory = tr.square_like(
                values["offset"],
                values["amplitude"],
                values["transition_time"],
                int(values["cycles"]),
                rest_time=values["rest_time"],
                name=name,
            )
        elif kind == "sine":
            trajectory = tr.sine(
                values["offset"], values["amplitude"], values["frequency"], values["duration"], name=name
            )
        elif kind == "step":
            trajectory = tr.step(
                values["initial"], values["final"], values["step_time"], values["duration"], name
            )
            step = (values["step_time"], values["initial"], values["final"])
        else:
            trajectory = tr.hold(values["position"], values["duration"], name)
    except ValueError as error:
        raise ConfigError(f"`{where}` ({name}): {error}") from None
    if trajectory.initial_position < 0.0:
        raise ConfigError(
            f"`{where}` ({name}) starts at {trajectory.initial_position * 1e3:.4g} mm; a contraction "
            "cannot be negative: raise the offset or lower the amplitude"
        )
    rest = table.get("rest_min_duration")
    if rest is not None:
        rest_min: float | None = to_si(rest, "s", f"{where}.rest_min_duration", '"1 s"')
        if rest_min <= 0.0:
            raise ConfigError(f"`{where}.rest_min_duration` ({rest!r}) must be positive; correct it")
    else:  # steps, holds and waves that rest are judged on their rests of at least a second
        rest_min = 1.0 if kind in ("step", "hold") or values.get("rest_time", 0.0) > 0.0 else None
    pushes = None
    if "pushes" in table:
        raw = table["pushes"]
        pwhere = f"{where}.pushes"
        if not isinstance(raw, dict):
            raise ConfigError(f'`{pwhere}` must be a table, e.g. {{ count = 5, max_force = "40 N", ... }}')
        _check_keys(raw, set(_PUSH_FIELDS), pwhere)
        count = _integer(
            _require(raw, "count", pwhere, "5"), f"{pwhere}.count", 1, (MAX_DISTURBANCE_POINTS - 1) // 3
        )
        pushes = Pushes(
            count,
            to_si(_require(raw, "max_force", pwhere, '"40 N"'), "N", f"{pwhere}.max_force", '"40 N"'),
            to_si(_require(raw, "duration", pwhere, '"0.6 s"'), "s", f"{pwhere}.duration", '"0.6 s"'),
            to_si(raw.get("start", "1 s"), "s", f"{pwhere}.start", '"1 s"'),
            _integer(raw.get("seed", 0), f"{pwhere}.seed", 0),
        )
        for key, value in (
            ("max_force", pushes.max_force),
            ("duration", pushes.duration),
            ("start", pushes.start),
        ):
            if value <= 0.0:
                raise ConfigError(f"`{pwhere}.{key}` ({raw.get(key)!r}) must be positive; correct it")
        if pushes.start + (pushes.count + 1) * pushes.duration > trajectory.duration:
            raise ConfigError(
                f"`{pwhere}`: {pushes.count} pushes of {pushes.duration:g} s after {pushes.start:g} s do "
                f"not fit apart in the trajectory's {trajectory.duration:g} s; use fewer or shorter "
                f"pushes (start + (count + 1) * duration must not exceed the duration)"
            )
    return TrajectorySpec(
        name,
        _text(table, "label", where, name),
        trajectory,
        kind,
        step,
        rest_min,
        pushes,
        demands_saturation=kind == "step",
    )


def _law(
    table: Any, index: int, folder: Path | None, stand_model: tuple[PlantParameters | None, str | None]
) -> LawRun:
    where = f"laws[{index}]"
    if not isinstance(table, dict):
        raise ConfigError(f"`{where}` must be a table ([[laws]])")
    _check_keys(
        table,
        {
            "name",
            "law",
            "label",
            "reaching",
            "seed_reaching",
            "model",
            "seed_gains",
            "seed_gain_notes",
            "seed_units_gains",
            "seed_units_notes",
            "tuning",
        },
        where,
    )
    law = _text(table, "law", where)
    if law not in LAWS:
        raise ConfigError(
            f"`{where}.law` ({law!r}) is not a famsim law; {_suggest(law, list(LAWS))}"
            f"choose one of {', '.join(LAWS)}"
        )
    if law == "statefeedback":
        raise ConfigError(
            f"`{where}.law`: the statefeedback law's gains are a design (K about an operating point), made "
            "in Python (famsim.interop.control.state_feedback_gains) and run with famsim.experiments.run.simulate"
        )
    name = _text(table, "name", where, law)
    reaching = _text(table, "reaching", where, "proportional")
    seed_reaching = _text(table, "seed_reaching", where, reaching)
    for key, form in (("reaching", reaching), ("seed_reaching", seed_reaching)):
        if form not in REACHING_FORMS:
            raise ConfigError(f"`{where}.{key}` ({form!r}) must be one of {', '.join(REACHING_FORMS)}")
    model, model_name = stand_model
    if "model" in table:
        model_name = _text(table, "model", where)
        model = _plant(model_name, folder, f"{where}.model")
    if LAWS[law].model_based and model is None:
        raise ConfigError(
            f"`{where}`: law {law!r} is model-based; give `stand.model` or `{where}.model` "
            "(a preset name or TOML path)"
        )
    seed_gains = (
        gains_from_table(table["seed_gains"], law, seed_reaching, f"{where}.seed_gains")
        if "seed_gains" in table
        else None
    )
    seed_units_gains = (
        gains_from_table(table["seed_units_gains"], law, seed_reaching, f"{where}.seed_units_gains")
        if "seed_units_gains" in table
        else None
    )
    tuning = _require(table, "tuning", where, '{ start = { ... }, free = ["lam", "eta"] }')
    if not isinstance(tuning, dict):
        raise ConfigError(f"`{where}.tuning` must be a table with `start` and `free`")
    _check_keys(tuning, {"start", "free", "max_evaluations", "starts"}, f"{where}.tuning")
    evaluations = _integer(tuning.get("max_evaluations", 80), f"{where}.tuning.max_evaluations", 1, 10000)
    starts = _integer(tuning.get("starts", 12), f"{where}.tuning.starts", 0, 1000)
    start = gains_from_table(
        _require(tuning, "start", f"{where}.tuning", '{ lam = "20 1/s", ... }'),
        law,
        reaching,
        f"{where}.tuning.start",
    )
    free = _require(tuning, "free", f"{where}.tuning", '["lam", "eta", "phi", "kp"]')
    if not isinstance(free, list) or not free:
        raise ConfigError(f'`{where}.tuning.free` must be a non-empty list of gain names, e.g. ["lam", "kp"]')
    if len(set(map(str, free))) != len(free):
        raise ConfigError(f"`{where}.tuning.free` ({free!r}) names a gain twice; list each once")
    for gain in free:
        if isinstance(gain, str) and gain not in LAWS[law].required:
            raise ConfigError(
                f"`{where}.tuning.free`: law {law!r} does not use gain {gain!r}; tune only "
                f"{', '.join(LAWS[law].required)}"
            )
        value = getattr(start, gain, None) if isinstance(gain, str) else None
        if value is None or not (isinstance(value, float) and math.isfinite(value) and value > 0.0):
            raise ConfigError(
                f"`{where}.tuning.free`: {gain!r} needs a positive starting value in "
                f"`{where}.tuning.start`; add it"
            )
    return LawRun(
        name,
        law,
        _text(table, "label", where, name),
        seed_gains,
        _text(table, "seed_gain_notes", where, ""),
        start,
        tuple(free),
        model,
        model_name,
        evaluations,
        starts,
        seed_units_gains,
        _text(table, "seed_units_notes", where, ""),
    )


def _reported(table: Any, index: int) -> Reported:
    where = f"reported[{index}]"
    if not isinstance(table, dict):
        raise ConfigError(f"`{where}` must be a table ([[reported]])")
    metrics = {}
    for key, raw in table.items():
        if key in ("trajectory", "law"):
            continue
        if key not in METRIC_UNITS:
            raise ConfigError(
                f"`{where}.{key}` is not a metric; {_suggest(key, list(METRIC_UNITS))}"
                f"metrics: {', '.join(METRIC_UNITS)}"
            )
        metrics[key] = to_si(raw, METRIC_UNITS[key], f"{where}.{key}", '"292 um"')
    return Reported(_text(table, "trajectory", where), _text(table, "law", where), metrics)


def _claim(table: Any, index: int) -> Claim:
    where = f"claims[{index}]"
    if not isinstance(table, dict):
        raise ConfigError(f"`{where}` must be a table ([[claims]])")
    _check_keys(table, {"text", "kind", "metric", "trajectories", "law", "than", "laws", "value"}, where)
    kind = _text(table, "kind", where)
    if kind not in ("lower", "below"):
        raise ConfigError(f'`{where}.kind` ({kind!r}) must be "lower" or "below"')
    metric = _text(table, "metric", where)
    if metric not in METRIC_UNITS:
        raise ConfigError(
            f"`{where}.metric` ({metric!r}) is not a metric; {_suggest(metric, list(METRIC_UNITS))}"
            f"metrics: {', '.join(METRIC_UNITS)}"
        )
    trajectories = _require(table, "trajectories", where, '["sine-0.25"]')
    if (
        not isinstance(trajectories, list)
        or not trajectories
        or not all(isinstance(t, str) for t in trajectories)
    ):
        raise ConfigError(f"`{where}.trajectories` must be a non-empty list of trajectory names")
    value = math.nan
    if kind == "below":
        value = to_si(
            _require(table, "value", where, '"0.3 mm"'), METRIC_UNITS[metric], f"{where}.value", '"0.3 mm"'
        )
        laws = _require(table, "laws", where, '["smc", "qsmc"]')
        if not isinstance(laws, list) or not laws or not all(isinstance(name, str) for name in laws):
            raise ConfigError(f"`{where}.laws` must be a non-empty list of law names")
        return Claim(
            _text(table, "text", where), kind, metric, tuple(trajectories), laws=tuple(laws), value=value
        )
    law, than = _text(table, "law", where), _text(table, "than", where)
    if law == than:
        raise ConfigError(
            f"`{where}`: `law` and `than` are both {law!r}; a claim compares two different laws"
        )
    if "value" in table or "laws" in table:
        raise ConfigError(f'`{where}`: a "lower" claim takes `law` and `than`, not `value` or `laws`')
    return Claim(_text(table, "text", where), kind, metric, tuple(trajectories), law=law, than=than)


def parse_experiment(
    document: dict[str, Any], source: str = "<document>", folder: Path | None = None
) -> ExperimentSpec:
    """Validate an experiment document (parsed TOML) into SI."""
    try:
        return _parse(document, source, folder)
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def _parse(document: dict[str, Any], source: str, folder: Path | None) -> ExperimentSpec:
    for table in document:
        if table not in _TABLE_KEYS:
            raise ConfigError(
                f"`{table}` is not a known table; {_suggest(table, list(_TABLE_KEYS))}"
                f"known tables: {', '.join(_TABLE_KEYS)}"
            )
    for table, keys in _TABLE_KEYS.items():
        if keys and table in document:
            if not isinstance(document[table], dict):
                raise ConfigError(f"`{table}` must be a table ([{table}])")
            _check_keys(document[table], keys, table)
    experiment = document.get("experiment", {})
    stand = _require(document, "stand", "experiment file", '[stand] plant = "pam-23mm-full"')
    name = _text(experiment, "name", "experiment")
    plant_name = _text(stand, "plant", "stand")
    plant = _plant(plant_name, folder, "stand.plant")
    model_name = stand.get("model")
    model = _plant(_text(stand, "model", "stand"), folder, "stand.model") if model_name is not None else None
    sample_period = to_si(
        _require(stand, "sample_period", "stand", '"1 ms"'), "s", "stand.sample_period", '"1 ms"'
    )
    step = to_si(
        _require(stand, "integrator_step", "stand", '"0.1 ms"'), "s", "stand.integrator_step", '"0.1 ms"'
    )
    for value, key in ((sample_period, "sample_period"), (step, "integrator_step")):
        if value <= 0.0:
            raise ConfigError(f"`stand.{key}` must be positive")
    ratio = sample_period / step
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError(
            f"`stand.sample_period` ({stand['sample_period']}) is not a whole multiple of "
            f"`stand.integrator_step` ({stand['integrator_step']}); make it N times the step"
        )
    method = _text(stand, "method", "stand", "rk4")
    from famsim.integrate import METHODS

    if method not in METHODS:
        raise ConfigError(f"`stand.method` ({method!r}) must be one of {', '.join(METHODS)}")
    if "valve_bandwidth" in stand:  # the stand's valve lag, over the preset's own valve.bandwidth
        valve_bandwidth = to_si(stand["valve_bandwidth"], "Hz", "stand.valve_bandwidth", '"100 Hz"')
        if valve_bandwidth < 0.0:
            raise ConfigError(
                f"`stand.valve_bandwidth` ({stand['valve_bandwidth']!r}) must be zero (no lag) or positive"
            )
        plant = plant.replace(valve=dataclasses.replace(plant.valve, bandwidth=valve_bandwidth))
    noise_seed = _integer(stand.get("noise_seed", 0), "stand.noise_seed", 0)

    sensor_table = document.get("sensors", {})
    sensor_values: dict[str, Any] = {
        k: to_si(v, _SENSOR_UNITS[k], f"sensors.{k}", _SENSOR_EXAMPLES[k])
        for k, v in sensor_table.items()
        if k in _SENSOR_UNITS
    }
    if "delay_samples" in sensor_table:
        sensor_values["delay_samples"] = _integer(
            sensor_table["delay_samples"], "sensors.delay_samples", 0, MAX_DELAY_SAMPLES
        )
    try:
        sensors = SensorSettings(**sensor_values)
    except ValueError as error:  # "sensor position_noise must be zero or positive ..."
        raise ConfigError(f"`sensors`: {error}; correct it") from None
    realistic = stand.get("realistic", False)
    if not isinstance(realistic, bool):
        raise ConfigError(f"`stand.realistic` ({realistic!r}) must be true or false")
    if realistic:  # every stand effect the file leaves off at its typical value (famsim.stand)
        from famsim.stand import realistic_stand

        plant, sensors = realistic_stand(plant, sensors)
    calibration = _text(stand, "calibration", "stand", "")

    estimator_table = document.get("estimator", {})
    estimator_values: dict[str, Any] = {}
    for key, raw in estimator_table.items():
        if key.endswith("_order"):
            estimator_values[key] = _integer(raw, f"estimator.{key}", 1, 3)
        else:
            estimator_values[key] = to_si(raw, "Hz", f"estimator.{key}", '"300 Hz"')
            if estimator_values[key] and not 0.0 < estimator_values[key] < 0.5 / sample_period:
                raise ConfigError(
                    f"`estimator.{key}` ({raw}) must lie between 0 and the Nyquist frequency "
                    f"{0.5 / sample_period:g} Hz of the sample period, or be 0 (no filter)"
                )
    estimator = EstimatorSettings(**estimator_values)

    stages = _integration_method(method).padded()[3]
    trajectories = tuple(
        _trajectory(t, i, (sample_period, step, stages))
        for i, t in enumerate(_list(document, "trajectories"))
    )
    warnings: list[str] = []
    checked = []
    for index, item in enumerate(trajectories):
        where = f"`trajectories[{index}]` ({item.name})"
        try:
            found, demands = check_trajectory(
                plant,
                item.trajectory,
                sample_period=sample_period,
                valve_bandwidth=plant.valve.bandwidth,
                where=where,
            )
            warnings += found
        except PreflightError as error:
            raise ConfigError(str(error)) from None
        checked.append(dataclasses.replace(item, demands_saturation=item.demands_saturation or demands))
    trajectories = tuple(checked)
    for index, item in enumerate(trajectories):
        samples = item.trajectory.duration / sample_period
        if abs(samples - round(samples)) > 1e-9 * samples:
            raise ConfigError(
                f"`trajectories[{index}]` ({item.name}) lasts {item.trajectory.duration:g} s, not a whole "
                f"number of sample periods ({sample_period:g} s); round its duration"
            )
    names = [t.name for t in trajectories]
    if not trajectories:
        raise ConfigError("`trajectories` is empty; add at least one [[trajectories]] table")
    if len(set(names)) != len(names):
        raise ConfigError(f"trajectory names must be unique (got {', '.join(names)})")
    laws = tuple(_law(t, i, folder, (model, model_name)) for i, t in enumerate(_list(document, "laws")))
    if not laws:
        raise ConfigError("`laws` is empty; add at least one [[laws]] table")
    law_names = [law.name for law in laws]
    if len(set(law_names)) != len(law_names):
        raise ConfigError(
            f"law names must be unique (got {', '.join(law_names)}); give each [[laws]] its own `name`"
        )
    tune_on = _text(experiment, "tune_on", "experiment", names[0])
    if tune_on not in names:
        raise ConfigError(
            f"`experiment.tune_on` ({tune_on!r}) is not a trajectory of this file; "
            f"{_suggest(tune_on, names)}trajectories: {', '.join(names)}"
        )
    reported = tuple(_reported(t, i) for i, t in enumerate(_list(document, "reported")))
    claims = tuple(_claim(t, i) for i, t in enumerate(_list(document, "claims")))
    for item in reported:
        _known(item.trajectory, names, "reported", "trajectory")
        _known(item.law, law_names, "reported", "law")
    for claim in claims:
        for trajectory in claim.trajectories:
            _known(trajectory, names, "claims", "trajectory")
        for law in (claim.law, claim.than, *claim.laws):
            if law:
                _known(law, law_names, "claims", "law")
    seed_tables = experiment.get("seed_tables", [])
    if not isinstance(seed_tables, list) or not all(isinstance(t, str) for t in seed_tables):
        raise ConfigError(
            f'`experiment.seed_tables` ({seed_tables!r}) must be a list of strings, e.g. ["7.1", "7.2"]'
        )
    return ExperimentSpec(
        name=name,
        title=_text(experiment, "title", "experiment", name),
        seed_tables=tuple(str(s) for s in seed_tables),
        description=_text(experiment, "description", "experiment", ""),
        source=source,
        plant=plant,
        plant_name=plant_name,
        model=model,
        model_name=model_name,
        stand=StandSettings(plant, sensors, sample_period, step, method, noise_seed),
        estimator=estimator,
        trajectories=trajectories,
        laws=laws,
        tune_on=tune_on,
        reported=reported,
        claims=claims,
        document=document,
        warnings=tuple(warnings),
        calibration=calibration,
    )


def _list(document: dict, key: str) -> list:
    value = document.get(key, [])
    if not isinstance(value, list):
        raise ConfigError(f"`{key}` must be an array of tables ([[{key}]])")
    return value


def _known(name: str, names: list[str], table: str, what: str) -> None:
    if name not in names:
        raise ConfigError(
            f"`{table}` names {what} {name!r}, which this file does not define; "
            f"{_suggest(name, names)}known: {', '.join(names)}"
        )


# ---- the built-in files ---------------------------------------------------------------------------
def builtin_experiments() -> list[str]:
    """Names of the built-in experiment files (the seed's chapter 7)."""
    folder = resources.files("famsim") / "experiments" / "data"
    return sorted(item.name[:-5] for item in folder.iterdir() if item.name.endswith(".toml"))


def builtin_path(name: str) -> Path:
    return Path(str(resources.files("famsim") / "experiments" / "data" / f"{name}.toml"))


def package_data_digest() -> str:
    """A hash of the package's TOML files (the presets, experiments, sweeps, joints, stands):
    what a built-in experiment is read from (a few ms to compute)."""
    import hashlib

    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.toml")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


_BUILTIN_LOADED: dict[str, tuple[str, ExperimentSpec]] = {}
"""``name -> (package_data_digest(), spec)`` of the built-in experiments this process has read:
a reproduction reads each twice (its experiments, then their robustness sweeps), and reading one
costs a tenth of a second (the checks of each trajectory: rest states, the valve's flow)."""


def load_experiment(name_or_path: str | Path) -> ExperimentSpec:
    """A built-in experiment by name, or an experiment file by path, validated.

    A built-in experiment is read once per process and the same (frozen) spec returned after,
    for as long as none of the package's TOML files changes (:func:`package_data_digest`);
    a file given by path is read every time."""
    text_name = str(name_or_path)
    if text_name in builtin_experiments():
        digest = package_data_digest()
        kept = _BUILTIN_LOADED.get(text_name)
        if kept is not None and kept[0] == digest:
            return kept[1]
        spec = _load_experiment_file(builtin_path(text_name), f"experiment {text_name}")
        _BUILTIN_LOADED[text_name] = (digest, spec)
        return spec
    path = Path(text_name)
    if not path.is_file():
        hint = _suggest(text_name, builtin_experiments())
        raise ConfigError(
            f"{text_name}: no such experiment file; {hint}built-in experiments: "
            f"{', '.join(builtin_experiments())}"
        )
    return _load_experiment_file(path, text_name)


def _load_experiment_file(path: Path, source: str) -> ExperimentSpec:
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{source}: not valid TOML ({error})") from None
    except UnicodeDecodeError as error:
        raise ConfigError(
            f"{source}: not a UTF-8 text file ({error.reason}); save it as UTF-8 TOML"
        ) from None
    return parse_experiment(document, source, path.parent)
