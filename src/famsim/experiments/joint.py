"""Joint experiments: the antagonistic joint under the joint laws (``famsim run joint-pam``).

A joint experiment file (``famsim/experiments/data/joint``) names a rig, its sensors and
estimator, the co-contraction levels (``stand.pressure_sums``), trajectories of the joint
angle and the laws with fixed gains (how they were chosen is in each law's
``gain_notes``). Every (law, trajectory, co-contraction) runs once; ``results.json`` holds
the metrics in radians and the valves' activity; figures show angle, error, both pressures
and both tensions, and the joint stiffness against the co-contraction.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from famsim import trajectory as tr
from famsim.config import ConfigError, _suggest, to_si
from famsim.control.joint import JOINT_GAIN_UNITS, JOINT_LAWS, JointController, JointGains, check_joint_gains
from famsim.metrics import command_activity
from famsim.rigs import joint_loop
from famsim.rigs.antagonist import JointRig, joint_stiffness, resting_pressures
from famsim.rigs.antagonist_file import load_rig
from famsim.signal import EstimatorSettings

METRIC_UNITS: dict[str, str] = {
    "max_abs_error_rad": "rad",
    "rms_error_rad": "rad",
    "mean_error_rad": "rad",
    "final_error_rad": "rad",
    "max_abs_error_after_load_rad": "rad",
}
"""The joint runs' tracking metrics, SI (results.json keys); the valves' activity is reported beside them."""


@dataclass(frozen=True)
class JointTrajectory:
    name: str
    label: str
    trajectory: tr.Trajectory
    load_torque: float = 0.0  # [N m]
    load_time: float = 0.0  # [s]


@dataclass(frozen=True)
class JointLaw:
    name: str
    law: str
    label: str
    gains: JointGains
    gain_notes: str


@dataclass(frozen=True)
class JointExperimentSpec:
    name: str
    title: str
    description: str
    source: str
    rig: JointRig
    rig_name: str
    sample_period: float
    integrator_step: float
    method: str
    noise_seed: int
    pressure_sums: tuple[float, ...]
    sensors: joint_loop.JointSensors
    estimator: EstimatorSettings
    trajectories: tuple[JointTrajectory, ...]
    laws: tuple[JointLaw, ...]
    safety: dict = field(default_factory=dict)  # [safety] as written: famsim stand run's limits


SAFETY_KEYS = (
    "angle_min",
    "angle_max",
    "pressure_max",
    "command_rate_max",
    "watchdog_samples",
    "stale_samples",
)
"""The keys of a joint file's optional ``[safety]`` table (``famsim stand run``; their units
and defaults: :func:`famsim.hardware.joint_run.joint_safety_limits`)."""


def joint_experiment_folder() -> Path:
    return Path(str(resources.files("famsim") / "experiments" / "data" / "joint"))


def joint_experiments() -> list[str]:
    """Names of the built-in joint experiments."""
    return sorted(path.stem for path in joint_experiment_folder().glob("*.toml"))


def is_joint_experiment(name_or_path: str | Path) -> bool:
    text = str(name_or_path)
    if text in joint_experiments():
        return True
    path = Path(text)
    if path.suffix == ".toml" and path.is_file():
        try:
            return (
                tomllib.loads(path.read_text(encoding="utf-8")).get("experiment", {}).get("kind") == "joint"
            )
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError, AttributeError):
            return False
    return False


def _si(table: dict, key: str, unit: str, where: str, example: str) -> float:
    if key not in table:
        raise ConfigError(f"`{where}.{key}` is missing; add it, e.g. {key} = {example}")
    return to_si(table[key], unit, f"{where}.{key}", example)


def _keys(table: Any, allowed: tuple[str, ...], where: str) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"`{where}` must be a table")
    for key in table:
        if key not in allowed:
            raise ConfigError(
                f"`{where}.{key}` is not a known key; {_suggest(key, list(allowed))}"
                f"known keys: {', '.join(allowed)}"
            )
    return table


def _trajectory(table: Any, index: int) -> JointTrajectory:
    where = f"trajectories[{index}]"
    table = _keys(
        table,
        (
            "name",
            "label",
            "kind",
            "initial",
            "final",
            "duration",
            "hold",
            "offset",
            "amplitude",
            "frequency",
            "angle",
            "load_torque",
            "load_time",
        ),
        where,
    )
    kind = table.get("kind")
    name = str(table.get("name", f"trajectory-{index}"))
    label = str(table.get("label", name))
    if kind == "move":
        initial, final = (_si(table, k, "rad", where, '"30 deg"') for k in ("initial", "final"))
        move = tr.transition(initial, final, _si(table, "duration", "s", where, '"1 s"'), name=name)
        hold = to_si(table.get("hold", "0 s"), "s", f"{where}.hold", '"1 s"')
        trajectory = move.then(tr.hold(final, hold), name=name) if hold > 0 else move
    elif kind == "sine":
        trajectory = tr.sine(
            _si(table, "offset", "rad", where, '"0 deg"'),
            _si(table, "amplitude", "rad", where, '"20 deg"'),
            _si(table, "frequency", "Hz", where, '"0.5 Hz"'),
            _si(table, "duration", "s", where, '"4 s"'),
            name=name,
        )
    elif kind == "hold":
        trajectory = tr.hold(
            _si(table, "angle", "rad", where, '"10 deg"'),
            _si(table, "duration", "s", where, '"3 s"'),
            name=name,
        )
    else:
        raise ConfigError(
            f'`{where}.kind` ({kind!r}) is not a joint trajectory; use "move", "sine" or "hold"'
        )
    torque = to_si(table.get("load_torque", "0 N*m"), "N*m", f"{where}.load_torque", '"1 N*m"')
    start = to_si(table.get("load_time", "0 s"), "s", f"{where}.load_time", '"1 s"')
    return JointTrajectory(name, label, trajectory, torque, start)


def _law(table: Any, index: int) -> JointLaw:
    where = f"laws[{index}]"
    table = _keys(table, ("name", "law", "label", "gains", "gain_notes"), where)
    law = table.get("law")
    if law not in JOINT_LAWS:
        raise ConfigError(
            f"`{where}.law` ({law!r}) is not a joint law; {_suggest(str(law), list(JOINT_LAWS))}"
            f"choose one of {', '.join(JOINT_LAWS)}"
        )
    raw = _keys(table.get("gains", {}), tuple(JOINT_GAIN_UNITS), f"{where}.gains")
    units = {"kp": "" if law == "joint-smc" else "Pa/rad", "eta": "1/s"}
    values = {}
    for key, value in raw.items():
        unit = units.get(key, JOINT_GAIN_UNITS[key])
        values[key] = to_si(value, unit, f"{where}.gains.{key}", f'"1 {unit}"' if unit else "1.0")
    gains = JointGains(pressure_sum=1.0, **values)  # the experiment's pressure sums replace it per run
    try:
        check_joint_gains(law, gains)
    except ValueError as error:
        raise ConfigError(f"`{where}.gains`: {error}") from None
    return JointLaw(
        str(table.get("name", law)),
        law,
        str(table.get("label", law)),
        gains,
        str(table.get("gain_notes", "")),
    )


def parse_joint_experiment(
    document: dict[str, Any], source: str, folder: Path | None = None
) -> JointExperimentSpec:
    try:
        return _parse(document, source, folder)
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def _parse(document: dict[str, Any], source: str, folder: Path | None) -> JointExperimentSpec:
    _keys(document, ("experiment", "stand", "sensors", "estimator", "trajectories", "laws", "safety"), "")
    safety = _keys(document.get("safety", {}), SAFETY_KEYS, "safety")
    head = _keys(document.get("experiment", {}), ("name", "kind", "title", "description"), "experiment")
    stand = _keys(
        document.get("stand", {}),
        ("rig", "sample_period", "integrator_step", "method", "noise_seed", "pressure_sums"),
        "stand",
    )
    reference = stand.get("rig")
    if not isinstance(reference, str):
        raise ConfigError('`stand.rig` is missing; name a rig, e.g. rig = "joint-pam-23mm"')
    rig_path = Path(reference)
    rig = load_rig(
        reference if folder is None or rig_path.is_absolute() or not rig_path.suffix else folder / rig_path
    )
    sums = stand.get("pressure_sums")
    if not isinstance(sums, list) or not sums:
        raise ConfigError(
            '`stand.pressure_sums` must be a non-empty list of pressures, e.g. ["400 kPa", "800 kPa"]'
        )
    pressure_sums = tuple(
        to_si(v, "Pa", f"stand.pressure_sums[{i}]", '"400 kPa"') for i, v in enumerate(sums)
    )
    supplies = rig.flexor.fluid.supply_pressure + rig.extensor.fluid.supply_pressure
    for i, total in enumerate(pressure_sums):
        if not 0.0 < total < supplies:
            raise ConfigError(
                f"`stand.pressure_sums[{i}]` ({sums[i]!r}) must lie between 0 and the two supplies' "
                f"sum ({supplies / 1e3:.4g} kPa); lower it"
            )
    sensors = _keys(
        document.get("sensors", {}),
        ("angle_resolution", "angle_noise", "pressure_resolution", "pressure_noise", "delay_samples"),
        "sensors",
    )
    estimator = _keys(
        document.get("estimator", {}),
        ("position_cutoff", "derivative_cutoff", "derivative_order"),
        "estimator",
    )
    trajectories = document.get("trajectories", [])
    laws = document.get("laws", [])
    if not trajectories or not laws:
        raise ConfigError("a joint experiment needs at least one [[trajectories]] and one [[laws]]")
    return JointExperimentSpec(
        name=str(head.get("name", Path(source).stem)),
        title=str(head.get("title", "")),
        description=str(head.get("description", "")),
        source=source,
        rig=rig,
        rig_name=reference,
        sample_period=to_si(stand.get("sample_period", "1 ms"), "s", "stand.sample_period", '"1 ms"'),
        integrator_step=to_si(
            stand.get("integrator_step", "0.1 ms"), "s", "stand.integrator_step", '"0.1 ms"'
        ),
        method=str(stand.get("method", "rk4")),
        noise_seed=int(stand.get("noise_seed", 0)),
        pressure_sums=pressure_sums,
        sensors=joint_loop.JointSensors(
            angle_resolution=to_si(
                sensors.get("angle_resolution", "0 deg"), "rad", "sensors.angle_resolution", '"0.0055 deg"'
            ),
            angle_noise=to_si(
                sensors.get("angle_noise", "0 deg"), "rad", "sensors.angle_noise", '"0.01 deg"'
            ),
            pressure_resolution=to_si(
                sensors.get("pressure_resolution", "0 kPa"), "Pa", "sensors.pressure_resolution", '"0.1 kPa"'
            ),
            pressure_noise=to_si(
                sensors.get("pressure_noise", "0 kPa"), "Pa", "sensors.pressure_noise", '"1 kPa"'
            ),
            delay_samples=sensors.get("delay_samples", 0),  # JointSensors checks it (1.5 is no delay)
        ),
        estimator=EstimatorSettings(
            position_cutoff=to_si(
                estimator.get("position_cutoff", "0 Hz"), "Hz", "estimator.position_cutoff", '"300 Hz"'
            ),
            derivative_cutoff=to_si(
                estimator.get("derivative_cutoff", "0 Hz"), "Hz", "estimator.derivative_cutoff", '"100 Hz"'
            ),
            derivative_order=int(estimator.get("derivative_order", 3)),
        ),
        trajectories=tuple(_trajectory(t, i) for i, t in enumerate(trajectories)),
        laws=tuple(_law(t, i) for i, t in enumerate(laws)),
        safety=dict(safety),
    )


def load_joint_experiment(name_or_path: str | Path) -> JointExperimentSpec:
    text = str(name_or_path)
    path = joint_experiment_folder() / f"{text}.toml" if text in joint_experiments() else Path(text)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as error:
        raise ConfigError(f"{text}: cannot be read as a joint experiment ({error})") from None
    return parse_joint_experiment(document, text, path.parent)


# ---- running -----------------------------------------------------------------------------------


@dataclass
class JointRun:
    law: str
    trajectory: str
    pressure_sum: float
    status: str
    message: str
    metrics: dict[str, float | None]
    activity: dict[str, float]
    gains: JointGains
    result: joint_loop.JointLoopResult | None = field(default=None, repr=False)

    def to_dict(self, experiment: str) -> dict:
        return {
            "experiment": experiment,
            "law": self.law,
            "trajectory": self.trajectory,
            "pressure_sum_pa": self.pressure_sum,
            "status": self.status,
            "message": self.message,
            "metrics": self.metrics,
            "command_activity": self.activity,
            "gain_values": self.gains.to_dict(),
        }


@dataclass
class JointOutcome:
    spec: JointExperimentSpec
    runs: list[JointRun]
    stiffness: dict[str, list[float]]


def _metrics(trajectory: JointTrajectory, result: joint_loop.JointLoopResult) -> dict[str, float | None]:
    error = result.error
    if error.size == 0:
        return {}
    metrics: dict[str, float | None] = {
        "max_abs_error_rad": float(np.max(np.abs(error))),
        "rms_error_rad": float(np.sqrt(np.mean(error**2))),
        "mean_error_rad": float(np.mean(error)),
        "final_error_rad": float(error[-1]),
    }
    if trajectory.load_torque != 0.0:
        after = result.time >= trajectory.load_time
        metrics["max_abs_error_after_load_rad"] = float(np.max(np.abs(error[after]))) if after.any() else None
    return metrics


def _activity(
    result: joint_loop.JointLoopResult, limit: float, valve_bandwidth: float
) -> dict[str, float | None]:
    """Each valve's command activity (:func:`famsim.metrics.command_activity`, the tuning's
    rule: reversals through the valve's lag at ``valve_bandwidth`` [Hz] across its dead band,
    RMS above the bandwidth, saturation), keys prefixed ``flexor_``/``extensor_``."""
    activity: dict[str, float | None] = {}
    for name, column in (("flexor", joint_loop.FLEXOR_COMMAND), ("extensor", joint_loop.EXTENSOR_COMMAND)):
        if result.time.size < 2:
            continue
        metrics = command_activity(
            result.time, result.record[:, column], limit=limit, valve_bandwidth=valve_bandwidth
        )
        activity.update({f"{name}_{key}": value for key, value in metrics.to_dict().items()})
    return activity


def run_one(
    spec: JointExperimentSpec, law: JointLaw, trajectory: JointTrajectory, pressure_sum: float
) -> JointRun:
    gains = law.gains.replace(pressure_sum=pressure_sum)
    p = spec.rig.parameters(load_torque=trajectory.load_torque, load_time=trajectory.load_time)
    model = spec.rig.parameters()
    controller = JointController(law.law, gains, spec.sample_period, spec.estimator)
    try:
        result = joint_loop.simulate_joint_closed_loop(
            p,
            controller,
            trajectory.trajectory,
            model=model,
            sensors=spec.sensors,
            dt=spec.integrator_step,
            seed=spec.noise_seed,
            method=spec.method,
        )
    except ValueError as error:
        return JointRun(law.name, trajectory.name, pressure_sum, "refused", str(error), {}, {}, gains)
    limit = min(gains.max_command, p.flexor.valve.max_command, p.extensor.valve.max_command)
    return JointRun(
        law.name,
        trajectory.name,
        pressure_sum,
        "success" if result.ok else "failed",
        result.message,
        _metrics(trajectory, result),
        _activity(result, limit, p.valve_bandwidth),
        gains,
        result,
    )


def run_joint_experiment(spec: JointExperimentSpec) -> JointOutcome:
    from concurrent.futures import ThreadPoolExecutor

    jobs = [
        (law, trajectory, total)
        for law in spec.laws
        for trajectory in spec.trajectories
        for total in spec.pressure_sums
    ]
    with ThreadPoolExecutor(max_workers=2) as pool:  # the compiled loop releases the GIL
        runs = list(pool.map(lambda job: run_one(spec, *job), jobs))
    p = spec.rig.parameters()
    supplies = spec.rig.flexor.fluid.supply_pressure + spec.rig.extensor.fluid.supply_pressure
    sums = list(np.linspace(0.05, 0.95, 19) * supplies)
    stiffness = [joint_stiffness(0.0, *resting_pressures(p, 0.0, total), p) for total in sums]
    return JointOutcome(
        spec,
        runs,
        {"pressure_sum_pa": [float(s) for s in sums], "stiffness_n_m_per_rad": [float(k) for k in stiffness]},
    )


# ---- writing -----------------------------------------------------------------------------------


JOINT_FIGURE_DPI = 100
"""Resolution of the joint experiments' PNG files [dots per inch]."""


def _figures(outcome: JointOutcome, folder: Path) -> list[str]:
    """The joint's figures (angle, error, pressures and tensions over time per trajectory and
    pressure sum; stiffness against the pressure sum) into ``folder``: their names.

    Drawn once and cropped by :func:`famsim.plot._save` (not ``savefig(bbox_inches="tight")``,
    which lays a figure out three times), the runs' lines through :func:`famsim.plot._plot_line`
    (each pixel column's lowest and highest value kept, from a few thousand points)."""
    from famsim.plot import _plot_line, _save, plt

    def save(figure, name: str) -> str:  # noqa: ANN001
        _save(figure, folder / name, dpi=JOINT_FIGURE_DPI)
        return name

    def line(axis, time, values, *style, **kwargs) -> None:  # noqa: ANN001
        _plot_line(axis, time, values, *style, dpi=JOINT_FIGURE_DPI, **kwargs)

    names = []
    for trajectory in outcome.spec.trajectories:
        for total in outcome.spec.pressure_sums:
            runs = [
                r
                for r in outcome.runs
                if r.trajectory == trajectory.name and r.pressure_sum == total and r.result is not None
            ]
            if not runs:
                continue
            figure, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
            first = runs[0].result
            line(axes[0], first.time, np.degrees(first.desired), "k--", label="desired")
            for run in runs:
                record = run.result.record
                line(axes[0], run.result.time, np.degrees(run.result.angle), label=run.law)
                line(axes[1], run.result.time, np.degrees(run.result.error), label=run.law)
                line(
                    axes[2],
                    run.result.time,
                    record[:, joint_loop.FLEXOR_PRESSURE] / 1e3,
                    label=f"{run.law} flexor",
                )
                line(
                    axes[2],
                    run.result.time,
                    record[:, joint_loop.EXTENSOR_PRESSURE] / 1e3,
                    "--",
                    label=f"{run.law} extensor",
                )
                line(
                    axes[3], run.result.time, record[:, joint_loop.FLEXOR_TENSION], label=f"{run.law} flexor"
                )
                line(
                    axes[3],
                    run.result.time,
                    record[:, joint_loop.EXTENSOR_TENSION],
                    "--",
                    label=f"{run.law} extensor",
                )
            for axis, label in zip(axes, ("angle [deg]", "error [deg]", "pressure [kPa]", "tension [N]")):
                axis.set_ylabel(label)
                axis.grid(True, alpha=0.3)
                axis.legend(fontsize=7)
            axes[-1].set_xlabel("time [s]")
            axes[0].set_title(f"{trajectory.label}, pressure sum {total / 1e3:g} kPa")
            names.append(save(figure, f"{trajectory.name}_{total / 1e3:g}kPa.png"))
    figure, axis = plt.subplots(figsize=(6, 4))
    axis.plot(
        np.array(outcome.stiffness["pressure_sum_pa"]) / 1e3, outcome.stiffness["stiffness_n_m_per_rad"], "o-"
    )
    axis.set_xlabel("pressure sum P_f + P_e [kPa] (co-contraction)")
    axis.set_ylabel("joint stiffness at theta = 0 [N m/rad]")
    axis.grid(True, alpha=0.3)
    names.append(save(figure, "stiffness.png"))
    return names


def results_document(outcome: JointOutcome) -> dict:
    spec = outcome.spec
    return {
        "experiment": spec.name,
        "title": spec.title,
        "rig": spec.rig.name,
        "metric_units": METRIC_UNITS,
        "runs": [run.to_dict(spec.name) for run in outcome.runs],
        "stiffness": outcome.stiffness,
        "gain_notes": {law.name: law.gain_notes for law in spec.laws},
    }


def render_section(outcome: JointOutcome, figure_folder: str, figures: list[str]) -> list[str]:
    spec = outcome.spec
    lines = [
        f"## {spec.title}",
        "",
        spec.description,
        "",
        "| law | trajectory | pressure sum [kPa] | status | max abs e [deg] | RMS e [deg] | after load [deg] | "
        "valve reversals/s (f, e) | RMS above valve bandwidth (f, e) | saturated (f, e) |",
        "|---|---|---:|---|---:|---:|---:|---|---|---|",
    ]
    for run in outcome.runs:
        m, a = run.metrics, run.activity

        def deg(key: str, m: dict = m) -> str:
            value = m.get(key)
            return "–" if value is None else f"{math.degrees(value):.3f}"

        def pair(key: str, form: str, a: dict = a) -> str:
            values = [a.get(f"{side}_{key}") for side in ("flexor", "extensor")]
            return ", ".join("–" if v is None else format(v, form) for v in values)

        lines.append(
            f"| {run.law} | {run.trajectory} | {run.pressure_sum / 1e3:g} | {run.status} | {deg('max_abs_error_rad')} | "
            f"{deg('rms_error_rad')} | {deg('max_abs_error_after_load_rad')} | {pair('sign_changes_per_s', '.1f')} | "
            f"{pair('command_hf_rms_fraction', '.1%')} | {pair('saturated_fraction', '.1%')} |"
        )
    lines += ["", "Gains (fixed; how they were chosen):", ""]
    lines += [
        f"- {law.label}: {', '.join(f'{k}={v:g}' for k, v in law.gains.to_dict().items() if k != 'pressure_sum' and isinstance(v, float))}. {law.gain_notes}"
        for law in spec.laws
    ]
    lines += [""] + [f"![{name}]({figure_folder}/{name})" for name in figures] + [""]
    return lines


def run_and_write_joint(
    spec: JointExperimentSpec, out: Path, *, figures: bool = True, figure_folder: str = "."
) -> tuple[JointOutcome, list[str]]:
    """Run a joint experiment and write ``results.json`` (and figures) into ``out``."""
    from famsim.files import write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    outcome = run_joint_experiment(spec)
    names = _figures(outcome, out) if figures else []
    write_json(out / "results.json", results_document(outcome))
    return outcome, render_section(outcome, figure_folder, names)
