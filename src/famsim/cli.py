"""The ``famsim`` command line.

Bad input (an unknown preset, a malformed file, an impossible option) prints one line and
exits with status 2, no traceback. A run that fails numerically is reported with its time,
state and cause, its files are still written, and the command exits with status 1.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from famsim import __version__
from famsim.config import ConfigError, load_plant, preset_names, to_si
from famsim.files import OutputPathError, json_text
from famsim.params import PlantParameters
from famsim.quasistatic import EquilibriumError

if TYPE_CHECKING:
    from famsim.validation import ValidationSettings

EXIT_OK, EXIT_FAILED_RUN, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(Exception):
    """Bad input from the command line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse would print usage and exit 2 itself
        raise UsageError(message)


def _quantity(text: str, unit: str, option: str, example: str) -> float:
    try:
        return to_si(text, unit, option, example)
    except ConfigError as error:
        raise UsageError(str(error)) from None


def cmd_presets(args: argparse.Namespace) -> int:
    for name in preset_names():
        plant = load_plant(name)
        print(f"{name:18s} {plant.description}")
    from famsim.rigs.antagonist_file import load_rig, rig_names  # hook: joint rigs

    for name in rig_names():
        print(f"{name:18s} {load_rig(name).description}")
    return EXIT_OK


def derived_quantities(plant: PlantParameters) -> dict:
    """``b``, ``n``, ``theta0`` and ``max_stroke`` (SI) and the plant kind of a preset."""
    from famsim.plant import plant_kind
    from famsim.quasistatic import max_stroke

    g = plant.geometry
    return {
        "b": g.braid_length,
        "n": g.turns,
        "theta0": g.relaxed_braid_angle,
        "theta0_deg": math.degrees(g.relaxed_braid_angle),
        "contraction_limit": g.contraction_limit,
        "max_stroke": max_stroke(plant, plant.fluid.rated_pressure),
        "plant_kind": plant_kind(plant),
    }


def cmd_show(args: argparse.Namespace) -> int:
    from famsim.rigs.antagonist_file import is_rig, show_rig  # hook: joint rigs

    if is_rig(args.preset):
        print(show_rig(args.preset, args.json))
        return EXIT_OK
    plant = load_plant(args.preset)
    announce_compilation()
    data = plant.to_dict()
    data["derived"] = derived_quantities(plant)
    if args.json:
        print(json_text(data))
        return EXIT_OK
    d = data["derived"]
    print(f"{plant.name} ({d['plant_kind']}): {plant.description}")
    print(f"  braid length b      {d['b'] * 1e3:9.3f} mm")
    print(f"  turns n             {d['n']:9.4f}")
    print(f"  braid angle theta0  {d['theta0_deg']:9.3f} deg")
    print(f"  contraction limit   {d['contraction_limit'] * 1e3:9.3f} mm  (rigid braid, 54.74 deg)")
    print(
        f"  max stroke          {d['max_stroke'] * 1e3:9.3f} mm  (free, at {plant.fluid.rated_pressure / 1e3:g} kPa)"
    )
    print(f"  dead volume         {plant.dead_volume * 1e6:9.3f} cm^3")
    from famsim.fields import declared_fields

    for section in (
        ("tube", "friction", "braid", "fluid", "valve", "load")
        + (("mullins",) if plant.mullins.enabled else ())
        + (("ends",) if plant.ends.model != 0 else ())  # the end model's keys, in [geometry]
    ):
        print(f"  [{'geometry' if section == 'ends' else section}]  (SI units)")
        values = getattr(plant, section)
        for entry in declared_fields(type(values)):  # each key with its unit, as declared in famsim.params
            unit = entry.declaration.unit or ""
            if (
                section == "friction"
                and entry.key == "coefficient"
                and plant.friction.model.name == "COULOMB"
            ):
                unit = ""
            print(f"    {entry.key} = {data[section][entry.attribute]}{' ' + unit if unit else ''}")
    return EXIT_OK


def _validation_settings(args: argparse.Namespace, plant: PlantParameters) -> ValidationSettings:
    from famsim.validation import ValidationSettings

    amplitude = (
        plant.valve.max_command
        if args.amplitude is None
        else _quantity(args.amplitude, "V", "--amplitude", '"10 V"')
    )
    settings = ValidationSettings(
        duration=_quantity(args.duration, "s", "--duration", '"10 s"'),
        step=_quantity(args.step, "s", "--step", '"0.1 ms"'),
        command_period=_quantity(args.command_period, "s", "--command-period", '"1 ms"'),
        record_period=_quantity(args.record_period, "s", "--record-period", '"1 ms"'),
        amplitude=amplitude,
    )
    if settings.amplitude <= 0:
        raise UsageError(f"--amplitude ({args.amplitude}) must be positive")
    if settings.duration < settings.command_period:
        raise UsageError(
            f"--duration ({args.duration}) must be at least one command period "
            f"(--command-period {args.command_period})"
        )
    from famsim.preflight import PreflightError, check_run_size

    try:
        warn(
            check_run_size(
                settings.duration, settings.record_period, settings.step, runs=3, where="--duration/--step"
            )
        )
    except PreflightError as error:
        raise UsageError(str(error)) from None
    from famsim.budget import check_memory
    from famsim.validation import SQUARE_WAVE_FREQUENCIES

    runs = len(SQUARE_WAVE_FREQUENCIES)
    check_memory(runs * (settings.duration / settings.record_period + 1), 8, "--duration/--record-period")
    args.estimate = _check_work(runs * settings.duration / settings.step, "--duration/--step")
    if settings.amplitude > plant.valve.max_command:
        raise UsageError(
            f"--amplitude ({settings.amplitude:g} V) exceeds the valve's max_command "
            f"({plant.valve.max_command:g} V); lower it"
        )
    from famsim.simulate import steps_per_sample

    try:
        steps_per_sample(settings.command_period, settings.step, "--command-period")
        steps_per_sample(settings.record_period, settings.step, "--record-period")
        steps_per_sample(settings.duration, settings.command_period, "--duration")  # as a number of commands
        steps_per_sample(settings.duration, settings.record_period, "--duration")
    except ValueError as error:
        raise UsageError(str(error)) from None
    return settings


def _output_folder(text: str) -> Path:
    """The folder to write into; refused before any work when it cannot be one
    (:func:`famsim.files.check_output_folder`: a file, a folder that cannot be made, '')."""
    from famsim.files import check_output_folder

    return check_output_folder(text, "--out")


def _check_work(steps: float, what: str) -> float:
    """Refuse a command over the work limit before it starts; warn when it is long
    (:mod:`famsim.budget`). Returns the estimated seconds."""
    from famsim.budget import check_work, step_seconds

    warn(check_work(steps, what))
    return steps * step_seconds()


class _Heartbeat:
    """For a command without a progress bar of its own (validate, fit, compare) expected to
    take long: a line on standard error every ``every`` seconds with the time spent and the
    estimate, from a daemon thread, until the work ends."""

    def __init__(self, label: str, estimate: float, every: float = 10.0) -> None:
        import threading

        from famsim.preflight import SLOW_RUN_SECONDS

        self.label, self.estimate, self.every = label, estimate, every
        self._done = threading.Event()
        self._thread = (
            threading.Thread(target=self._beat, daemon=True) if estimate > SLOW_RUN_SECONDS else None
        )

    def _beat(self) -> None:
        import time

        start = time.perf_counter()
        while not self._done.wait(self.every):
            print(
                f"{self.label}: {time.perf_counter() - start:.0f} s so far (estimate {self.estimate:.0f} s)",
                file=sys.stderr,
                flush=True,
            )

    def __enter__(self) -> _Heartbeat:
        if self._thread is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join()


def cmd_validate(args: argparse.Namespace) -> int:
    from famsim.validation import run_validation

    out = _output_folder(args.out)
    plant = load_plant(args.preset)
    settings = _validation_settings(args, plant)
    announce_compilation()
    with _Heartbeat(f"validating {plant.name}", getattr(args, "estimate", 0.0)):
        result = run_validation(plant, out, settings, figures=not args.no_figures)
    print(
        f"{plant.name}: max stroke {result.max_stroke * 1e3:.3f} mm at {plant.fluid.rated_pressure / 1e3:g} kPa"
    )
    failed = 0
    for frequency, run in result.square_waves.items():
        print(
            f"  {frequency:g} Hz square wave: {run.message}; "
            f"contraction up to {run.contraction.max() * 1e3:.3f} mm"
        )
        failed += not run.ok
    print(f"wrote {len(result.files)} files to {args.out}")
    return EXIT_FAILED_RUN if failed else EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    from famsim.experiments.joint import joint_experiments  # hook: joint experiments
    from famsim.experiments.spec import builtin_experiments
    from famsim.reproduce import reproduce, reproduce_steps

    out = _output_folder(args.out)
    chosen = None
    if args.experiments is not None:
        chosen = [name.strip() for name in args.experiments.split(",") if name.strip()]
        for name in chosen:
            if name not in builtin_experiments() + joint_experiments():
                raise UsageError(
                    f"--experiments: {name!r} is not a built-in experiment; choose from "
                    f"{', '.join(builtin_experiments() + joint_experiments())} (comma-separated)"
                )
    _check_work(reproduce_steps(chosen), "famsim reproduce")
    announce_compilation()
    return reproduce(out, chosen, settle=True)


def cmd_experiments(args: argparse.Namespace) -> int:
    from famsim.experiments.spec import builtin_experiments, builtin_path, load_experiment

    for name in builtin_experiments():
        spec = load_experiment(name)
        print(f"{name:18s} {spec.title}")
        if args.paths:
            print(f"{'':18s} {builtin_path(name)}")
    from famsim.experiments.joint import (
        joint_experiment_folder,
        joint_experiments,
        load_joint_experiment,
    )  # hook

    for name in joint_experiments():
        print(f"{name:18s} {load_joint_experiment(name).title}")
        if args.paths:
            print(f"{'':18s} {joint_experiment_folder() / (name + '.toml')}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    from famsim.experiments import figure_folders, run_and_write
    from famsim.experiments.joint import is_joint_experiment  # hook: joint experiments
    from famsim.experiments.report import render_report
    from famsim.experiments.spec import load_experiment
    from famsim.files import atomic_write_text
    from famsim.report import markdown_to_html

    if is_joint_experiment(args.experiment):
        return _run_joint(args)
    spec = load_experiment(args.experiment)
    out = _output_folder(args.out)
    warn(spec.warnings)
    from famsim.budget import experiment_steps

    _check_work(experiment_steps(spec), f"famsim run {args.experiment}")
    announce_compilation()
    outcomes = run_and_write(
        [spec], out, nested=False, figures=not args.no_figures, label=f"running {spec.name}"
    )
    heading = f"famsim: {spec.title}"
    markdown = render_report(outcomes, heading, figure_folders(outcomes, nested=False))
    atomic_write_text(out / "report.md", markdown)
    atomic_write_text(out / "report.html", markdown_to_html(markdown, heading))
    runs = outcomes[0].runs
    failed = [r for r in runs if r.status != "success"]
    print(f"wrote {out / 'report.html'} and {out / 'results.json'} ({len(runs)} runs, {len(failed)} failed)")
    for run in failed:
        print(f"  {run.law} on {run.trajectory} ({run.gains_kind} gains): {run.message}")
    tuned_failed = [r for r in failed if r.gains_kind == "tuned"]
    return EXIT_FAILED_RUN if tuned_failed else EXIT_OK


def _run_joint(args: argparse.Namespace) -> int:
    """``famsim run`` of a joint experiment (hook: its runner is famsim.experiments.joint)."""
    from famsim.experiments.joint import load_joint_experiment, run_and_write_joint
    from famsim.files import atomic_write_text
    from famsim.report import markdown_to_html

    spec = load_joint_experiment(args.experiment)
    out = _output_folder(args.out)
    from famsim.budget import joint_steps

    _check_work(joint_steps(spec), f"famsim run {args.experiment}")
    announce_compilation()
    outcome, section = run_and_write_joint(spec, out, figures=not args.no_figures)
    markdown = "\n".join([f"# famsim: {spec.title}", ""] + section)
    atomic_write_text(out / "report.md", markdown)
    atomic_write_text(out / "report.html", markdown_to_html(markdown, spec.title))
    failed = [r for r in outcome.runs if r.status != "success"]
    print(
        f"wrote {out / 'report.html'} and {out / 'results.json'} ({len(outcome.runs)} runs, {len(failed)} failed)"
    )
    for run in failed:
        print(f"  {run.law} on {run.trajectory} at {run.pressure_sum / 1e3:g} kPa: {run.message}")
    return EXIT_FAILED_RUN if failed else EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    from famsim.sweep import JournalError, SweepError, load_sweep, run_sweep
    from famsim.sweep.spec import check_scheduler

    spec = load_sweep(args.spec)
    warn([w for w in spec.experiment.warnings if f"({spec.trajectory.name})" in w])
    if args.scheduler is not None:
        check_scheduler(args.scheduler, "--scheduler")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers ({args.workers}) must be at least 1")
    out = _output_folder(args.out)
    from famsim.budget import check_memory, sweep_steps

    check_memory(spec.run_count, 64, f"{args.spec}: the table of {spec.run_count} runs")
    _check_work(sweep_steps(spec), f"famsim sweep {args.spec}")
    print(
        f"{spec.name}: {spec.run_count} runs ({spec.grid_points} grid points x {spec.samples} samples x "
        f"{len(spec.laws)} laws x {len(spec.scenarios)} scenarios) of {spec.experiment.name} / "
        f"{spec.trajectory.name}",
        flush=True,
    )
    announce_compilation()
    try:
        outcome = run_sweep(
            spec,
            out,
            scheduler=args.scheduler,
            workers=args.workers,
            restart=args.restart,
            figures=not args.no_figures,
        )
    except (JournalError, SweepError) as error:
        raise UsageError(str(error)) from None
    except KeyboardInterrupt:
        print(
            f"famsim: interrupted; the finished runs are in {out / 'journal.jsonl'}: run the same command "
            "again to resume",
            file=sys.stderr,
        )
        return 130
    print(
        f"ran {outcome.ran} runs in {outcome.elapsed:.1f} s ({outcome.runs_per_second:.1f} runs/s)"
        + (f"; {outcome.resumed} were already done" if outcome.resumed else "")
    )
    print(
        f"{'law':12s} {'scenario':22s} {'runs':>5s} {'safe':>6s} {'in tol':>6s} {'RMS median':>11s} "
        f"{'RMS p95':>9s} {'max |e|':>9s}"
    )
    for group in outcome.summary["groups"]:
        rms, peak = group["rms_error_m"], group["max_abs_error_m"]

        def mm(value: float | None) -> str:
            return "-" if value is None else f"{value * 1e3:.4g}"

        print(
            f"{group['law']:12s} {group['scenario'][:22]:22s} {group['runs']:5d} {group['share_safe']:6.0%} "
            f"{group['share_in_tolerance']:6.0%} {mm(rms['median']):>8s} mm {mm(rms['p95']):>6s} mm "
            f"{mm(peak['max']):>6s} mm"
        )
        for excursion in group["excursions"][:3]:
            when = "" if excursion["time_s"] is None else f" at {excursion['time_s']:.3f} s"
            print(f"    run {excursion['run_id']} left the safe range{when}: {excursion['reason']}")
    if outcome.files:
        print(f"wrote {', '.join(str(path) for path in outcome.files)}")
    else:
        missing = spec.run_count - len(outcome.rows)
        print(
            f"{missing} runs still to do: run the same command again to finish (nothing written but the journal)"
        )
    errors = [row for row in outcome.rows if row["status"] == "error"]
    for row in errors[:5]:
        print(f"  run {row['run_id']} raised: {row['message']}", file=sys.stderr)
    refused = [row for row in outcome.rows if row["status"] == "refused"]
    if outcome.rows and len(refused) == len(outcome.rows):
        print(f"famsim: every run was refused, e.g. run 0: {refused[0]['message']}", file=sys.stderr)
        return EXIT_FAILED_RUN
    return EXIT_FAILED_RUN if errors else EXIT_OK


def _add_validation_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", default="10 s", help="length of each square-wave run (default: 10 s)")
    parser.add_argument("--step", default="0.1 ms", help="RK4 integrator step (default: 0.1 ms)")
    parser.add_argument("--command-period", default="1 ms", help="command sample period (default: 1 ms)")
    parser.add_argument("--record-period", default="1 ms", help="spacing of written samples (default: 1 ms)")
    parser.add_argument(
        "--amplitude", default=None, help="square-wave amplitude (default: the valve's max_command)"
    )
    parser.add_argument("--no-figures", action="store_true", help="write CSV and JSON only")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="famsim", description="Model, simulate and validate fluidic artificial muscles.")
    parser.add_argument("--version", action="version", version=f"famsim {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    listing = commands.add_parser("presets", help="list the built-in presets")
    listing.set_defaults(handler=cmd_presets)

    show = commands.add_parser("show", help="print a preset's resolved parameters (SI units)")
    show.add_argument("preset", help="a preset name or the path of a TOML file")
    show.add_argument("--json", action="store_true", help="one JSON object, SI units")
    show.set_defaults(handler=cmd_show)

    validate = commands.add_parser("validate", help="open-loop validation runs (seed appendix A)")
    validate.add_argument("preset", help="a preset name or the path of a TOML file")
    validate.add_argument("--out", required=True, help="output folder")
    _add_validation_options(validate)
    validate.set_defaults(handler=cmd_validate)

    experiments = commands.add_parser(
        "experiments", help="list the built-in experiment files (the seed's chapter 7)"
    )
    experiments.add_argument("--paths", action="store_true", help="also print where each file is, to copy it")
    experiments.set_defaults(handler=cmd_experiments)

    run = commands.add_parser(
        "run", help="run one experiment file: tune, run, write results.json and a report"
    )
    run.add_argument("experiment", help="a built-in experiment name or the path of an experiment TOML file")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--no-figures", action="store_true", help="write CSV and JSON only")
    run.set_defaults(handler=cmd_run)

    reproduce = commands.add_parser(
        "reproduce", help="run every validation and seed experiment and write a report"
    )
    reproduce.add_argument("--out", default="out", help="output folder (default: out)")
    reproduce.add_argument(
        "--experiments",
        default=None,
        help="comma-separated built-in experiments to run (default: all; see famsim experiments)",
    )
    reproduce.set_defaults(handler=cmd_reproduce)
    from famsim.calibrate import add_parser as add_calibrate  # famsim calibrate (issue 14)

    add_calibrate(commands)
    from famsim.warmup import add_parser as add_warmup  # famsim warmup (issue 17)

    add_warmup(commands)
    sweep = commands.add_parser(
        "sweep", help="Monte Carlo and grid sweeps of an experiment, with faults; resumable"
    )
    sweep.add_argument("spec", help="the sweep TOML file")
    sweep.add_argument("--out", required=True, help="output folder (started again on it, a sweep resumes)")
    sweep.add_argument(
        "--scheduler",
        default=None,
        help="a Dask scheduler address, tcp://HOST:PORT (default: the "
        "spec's sweep.scheduler, else threads here)",
    )
    sweep.add_argument(
        "--workers", type=int, default=None, help="threads here (default: the machine's cores)"
    )
    sweep.add_argument(
        "--restart",
        action="store_true",
        help="discard every run already in --out (this sweep's or another's) and start again",
    )
    sweep.add_argument("--no-figures", action="store_true", help="write the table and summary only")
    sweep.set_defaults(handler=cmd_sweep)
    _add_fit_commands(commands)
    from famsim.hardware.cli import add_stand_commands  # hook: famsim stand serve|run (issue 11)

    add_stand_commands(commands, _Parser)
    return parser


# ---- fit and compare (issue 4): handlers dispatch to famsim.identify and famsim.c3 ----------


def _fitted_out_path(text: str) -> Path:
    from famsim.files import check_output_file

    path = Path(text)
    if path.suffix != ".toml":
        raise UsageError(
            f"--out ({text}) must name a .toml file, e.g. --out fitted.toml, so that "
            f"famsim show and famsim validate accept it"
        )
    if path.is_dir():
        raise UsageError(f"--out ({text}) is a folder; give the path of the fitted preset file")
    return check_output_file(text, "--out")


def _fit_start(args: argparse.Namespace) -> PlantParameters:
    """The fit's starting muscle: ``--preset`` itself, or with ``--muscle`` one muscle of the
    rig ``--preset`` names (its preset is what the fitted file is written from)."""
    from famsim.rigs.antagonist_file import is_rig, load_rig, rig_folder, rig_names

    args.start_document = args.preset
    if args.muscle is None:
        if is_rig(args.preset):
            raise UsageError(
                f"--preset {args.preset} is a rig of two muscles; fit one of them with --muscle flexor "
                f"or --muscle extensor"
            )
        return load_plant(args.preset)
    if not is_rig(args.preset):
        raise UsageError(
            f"--muscle {args.muscle}: --preset {args.preset} is one muscle, not a rig; leave --muscle out"
        )
    rig = load_rig(args.preset)
    reference = rig.flexor_name if args.muscle == "flexor" else rig.extensor_name
    if reference not in preset_names():  # a file named relative to the rig file
        folder = rig_folder() if str(args.preset) in rig_names() else Path(str(args.preset)).parent
        reference = str(folder / reference)
    args.start_document = reference
    return rig.flexor if args.muscle == "flexor" else rig.extensor


def _finish_fit(args: argparse.Namespace, fit: object) -> int:
    """Write the fitted preset, print the summary; exit 1 when the optimizer did not converge."""
    from famsim.config import document_to_toml, read_document
    from famsim.files import atomic_write_text
    from famsim.identify import fit_report_lines, fitted_document

    out = Path(args.out)
    document, _ = read_document(getattr(args, "start_document", args.preset))
    lines = fit_report_lines(fit)
    text = document_to_toml(fitted_document(document, fit, out.stem), "\n".join(lines))
    import tomllib

    from famsim.config import parse_plant

    parse_plant(tomllib.loads(text), str(out))  # famsim must accept what it writes; checked before writing
    atomic_write_text(out, text)
    if args.json:
        print(json_text({**fit.to_dict(), "written": str(out)}))
    else:
        print("\n".join(lines))
        print(f"wrote {out}")
    if not fit.accuracy.within_seed_accuracy:
        print(
            f"famsim: warning: the fitted model is outside the seed's accuracy: {fit.accuracy.summary()}",
            file=sys.stderr,
        )
    return EXIT_OK if fit.least_squares.success else EXIT_FAILED_RUN


def cmd_fit_quasi_static(args: argparse.Namespace) -> int:
    from famsim.data import read_quasi_static
    from famsim.identify import fit_quasi_static

    _fitted_out_path(args.out)
    plant = _fit_start(args)
    from famsim.identify import fit_name

    names = (
        tuple(fit_name(n.strip()) for n in args.parameters.split(",") if n.strip())
        if args.parameters
        else None
    )
    from famsim.data import is_force_map
    from famsim.forcemap import read_force_map  # a test machine's record read as its mid-line

    maps = [path for path in args.data if is_force_map(path)]
    if maps:
        if len(maps) != len(args.data):
            raise UsageError(
                "give force maps (files with a force column) or load-at-equilibrium files, not both"
            )
        if args.mullins:
            raise UsageError(
                "--mullins: a force map carries no loading history (no recorded order of loading) "
                "to inform the Mullins softening; fit without --mullins"
            )
        if args.stiffness != "mooney-rivlin":
            raise UsageError(
                "--stiffness linear: a force map stretches the muscle past L0; fit a Mooney-Rivlin tube"
            )
        from famsim.forcemap import fit_force_map

        data = [read_force_map(path) for path in args.data]
        announce_compilation()
        fit = fit_force_map(
            plant,
            data,
            names,
            fit_geometry=args.fit_geometry,
            starts_deg=(20.0, 30.0) if args.fit_geometry or (names and "braid_angle" in names) else (),
        )
        return _finish_fit(args, fit)
    if names is not None or args.fit_geometry:
        raise UsageError(
            "--parameters and --fit-geometry are implemented for force maps (a force column) only; "
            "fit load-at-equilibrium files with --stiffness and --mullins"
        )
    tests = [read_quasi_static(path) for path in args.data]
    announce_compilation()
    fit = fit_quasi_static(plant, tests, stiffness=args.stiffness, mullins=args.mullins)
    return _finish_fit(args, fit)


def cmd_fit_dynamic(args: argparse.Namespace) -> int:
    from famsim.data import read_dynamic
    from famsim.identify import fit_dynamic

    _fitted_out_path(args.out)
    plant = _fit_start(args)
    which = tuple(name.strip() for name in args.parameters.split(",") if name.strip())
    runs = [read_dynamic(path) for path in args.data]
    from famsim.budget import fit_evaluations, recorded_run_steps
    from famsim.identify import MAX_INTEGRATOR_STEP

    estimate = _check_work(
        fit_evaluations(len(which) + len(runs)) * recorded_run_steps(runs, MAX_INTEGRATOR_STEP),
        "famsim fit dynamic (the recorded runs, simulated once per evaluation)",
    )
    announce_compilation()
    with _Heartbeat("fitting", estimate):
        fit = fit_dynamic(plant, runs, which)
    return _finish_fit(args, fit)


def cmd_fit_c3(args: argparse.Namespace) -> int:
    from famsim.c3 import C3Sample, fit_c3_regression
    from famsim.files import write_json

    out = _output_folder(args.out)
    samples = [C3Sample.from_plant(load_plant(preset)) for preset in args.presets]
    regression = fit_c3_regression(samples)
    summary = regression.to_dict()
    if args.predict:
        length, angle, diameter = args.predict
        prediction = regression.predict(
            _quantity(length, "m", "--predict L0", '"190 mm"'),
            _quantity(angle, "rad", "--predict THETA0", '"25 deg"'),
            _quantity(diameter, "m", "--predict D0", '"12.7 mm"'),
        )
        summary["prediction"] = prediction.to_dict()
    from famsim import plot

    figures = plot.c3_figures(regression, out)
    write_json(out / "c3_regression.json", summary)
    if args.json:
        print(json_text(summary))
        return EXIT_OK
    law = regression.combined
    terms = " ".join(f"{v}^{law.exponents[v]:.4g}" for v in law.variables)
    print(
        f"C3 = {math.exp(law.intercept):.6g} {terms}  (SI; {law.samples} actuators, R^2 {law.r_squared:.3f})"
    )
    if regression.constant:
        print(f"  left out, the same on every actuator: {', '.join(regression.constant)}")
    if args.predict:
        p = summary["prediction"]
        print(
            f"  predicted C3 = {p['c3']:.6g}, 95% prediction interval [{p['interval_95'][0]:.6g}, "
            f"{p['interval_95'][1]:.6g}]"
        )
    print(f"wrote {len(figures) + 1} files to {out}")
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from famsim.identify import compare, read_measurements

    out = _output_folder(args.out)
    plant = load_plant(args.preset)
    tests, runs, maps = read_measurements(args.data)
    from famsim.budget import recorded_run_steps
    from famsim.identify import MAX_INTEGRATOR_STEP

    estimate = _check_work(
        recorded_run_steps(runs, MAX_INTEGRATOR_STEP), "famsim compare (the recorded runs, simulated)"
    )
    announce_compilation()
    with _Heartbeat("comparing", estimate):
        metrics = compare(plant, tests, runs, out, figures=not args.no_figures, maps=maps)
    if args.json:
        print(json_text(metrics))
        return EXIT_OK
    for kind in ("quasi_static", "dynamic"):
        if kind in metrics:
            m = metrics[kind]
            verdict = "within" if m["within_seed_accuracy"] else "OUTSIDE"
            print(
                f"{plant.name}, {kind.replace('_', '-')}: error % of max stroke {m['max_stroke_m'] * 1e3:.3f} mm: "
                f"max {m['overall']['max_abs_percent']:.2f}, mean {m['overall']['mean_abs_percent']:.2f}; "
                f"{verdict} the seed's {m['rule']}"
            )
    if "force_map" in metrics:
        m = metrics["force_map"]
        verdict = "within" if m["within_target"] else "OUTSIDE"
        print(
            f"{plant.name}, force map: max {m['max_abs_percent_of_max_force']:.2f}% of max force "
            f"{m['max_force_n']:.0f} N, max {m['max_abs_percent_of_stroke']:.2f}% of stroke "
            f"{m['stroke_m'] * 1e3:.2f} mm (the largest contraction in the data; P > 0 curves); "
            f"{verdict} {m['threshold_percent']:g}% in both"
            + (
                f"; against the branches' mid-line, hysteresis half-band up to "
                f"{m['max_hysteresis_half_band_n']:.1f} N left by the model"
                if "max_hysteresis_half_band_n" in m
                else ""
            )
        )
        for note in m.get("reading", ()):
            print(f"  reading {note}")
    print(f"wrote {len(metrics['written'])} files to {args.out}")
    return EXIT_OK


def _add_fit_options(parser: argparse.ArgumentParser, preset_help: str) -> None:
    parser.add_argument("--preset", required=True, help=preset_help + "; or a rig, with --muscle")
    parser.add_argument(
        "--muscle",
        choices=("flexor", "extensor"),
        default=None,
        help="fit one muscle of the rig --preset names (its own preset is written back fitted)",
    )
    parser.add_argument("--out", required=True, help="the fitted preset to write (.toml)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object, SI units")


def _add_fit_commands(commands: argparse._SubParsersAction) -> None:
    fit = commands.add_parser("fit", help="fit model constants to measurements (quasi-static, dynamic, C3)")
    modes = fit.add_subparsers(dest="mode", required=True, parser_class=_Parser)
    quasi = modes.add_parser(
        "quasi-static", help="tube constants C1, C2, C3 (or k), optionally Mullins r, m, beta"
    )
    quasi.add_argument(
        "data", nargs="+", help="quasi-static CSV or Parquet files, in the order they were run"
    )
    _add_fit_options(quasi, "the starting preset (name or TOML file)")
    quasi.add_argument(
        "--stiffness",
        choices=("mooney-rivlin", "linear"),
        default="mooney-rivlin",
        help="tube model to fit (default: mooney-rivlin)",
    )
    quasi.add_argument("--mullins", action="store_true", help="also fit Ogden-Roxburgh r, m, beta")
    quasi.add_argument(
        "--parameters",
        default=None,
        help="force maps: which to fit, comma-separated, by their TOML keys, from braid_angle, relaxed_length "
        "(files of lengths), c1, c2, c3, c20, wall_thickness, end_factor, end_deficit, end_decay (default: c1,c2,c3, and c20 when "
        "the preset has it; theta0 is accepted for braid_angle)",
    )
    quasi.add_argument(
        "--fit-geometry",
        action="store_true",
        help="force maps: also fit the braid angle (b and n follow at fixed L0, D0), the end "
        "model's constants (wall_thickness, end_factor, or end_deficit and end_decay)",
    )
    quasi.set_defaults(handler=cmd_fit_quasi_static)
    dynamic = modes.add_parser(
        "dynamic", help="damping, friction, valve gain and dead volume from dynamic runs"
    )
    dynamic.add_argument("data", nargs="+", help="dynamic CSV or Parquet files")
    _add_fit_options(dynamic, "the starting preset, e.g. a quasi-static fit's output")
    dynamic.add_argument(
        "--parameters",
        default="damping,coefficient,valve,dead_volume",
        help="which to fit, comma-separated (default: damping,coefficient,valve,dead_volume; valve is "
        "flow_gain or max_area by the valve; the older c, mu_k are accepted)",
    )
    dynamic.set_defaults(handler=cmd_fit_dynamic)
    c3 = modes.add_parser("c3", help="C3 against L0, theta0 and D0 from several fitted presets")
    c3.add_argument("presets", nargs="+", help="fitted presets (names or TOML files), at least 3")
    c3.add_argument("--out", required=True, help="output folder for the figures and c3_regression.json")
    c3.add_argument(
        "--predict",
        nargs=3,
        metavar=("L0", "THETA0", "D0"),
        help='predict C3 for a geometry, e.g. --predict "190 mm" "25 deg" "12.7 mm"',
    )
    c3.add_argument("--json", action="store_true", help="print the summary as one JSON object, SI units")
    c3.set_defaults(handler=cmd_fit_c3)

    comparison = commands.add_parser(
        "compare", help="a preset against measurements: figures and seed accuracy"
    )
    comparison.add_argument("data", nargs="+", help="quasi-static and/or dynamic CSV or Parquet files")
    comparison.add_argument("--preset", required=True, help="a preset name or the path of a TOML file")
    comparison.add_argument("--out", required=True, help="output folder")
    comparison.add_argument("--no-figures", action="store_true", help="write CSV and JSON only")
    comparison.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    comparison.set_defaults(handler=cmd_compare)


COMPILING_NOTICE = (
    "famsim: compiling the model for this machine (once after an install or upgrade, about 20 s)"
)


def warn(warnings: Sequence[str]) -> None:
    """Each warning of the checks before a run, one line on standard error."""
    for warning in warnings:
        print(f"famsim: warning: {warning}", file=sys.stderr, flush=True)


def announce_compilation() -> None:
    """Say so on standard error when a compilation pause is ahead (input already validated)."""
    from famsim._jit import cache_is_warm

    if not cache_is_warm():
        print(COMPILING_NOTICE, file=sys.stderr, flush=True)


EXIT_INTERNAL = 70
"""A defect of famsim's own (EX_SOFTWARE): one line naming it, no traceback unless
``FAMSIM_TRACEBACK=1``."""
MAX_MESSAGE = 2000
"""Characters of an error message printed (a file's 100 kB cell is not repeated whole)."""


def error_line(error: object) -> str:
    """``famsim: error: ...`` on one line: a message that spans lines (pyarrow's) is joined."""
    text = " ".join(str(error).split())
    if len(text) > MAX_MESSAGE:
        text = text[: MAX_MESSAGE - 3] + "..."
    return f"famsim: error: {text}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.handler(args))
    except (UsageError, ConfigError, OutputPathError) as error:
        print(error_line(error), file=sys.stderr)
        return EXIT_BAD_INPUT
    except EquilibriumError as error:  # valid syntax, but parameters the muscle cannot rest with
        print(error_line(error), file=sys.stderr)
        return EXIT_BAD_INPUT
    except (BrokenPipeError, KeyboardInterrupt, SystemExit, MemoryError) as error:
        return _special(error)
    except OSError as error:  # a file that cannot be read or written (after the checks before the work)
        where = f"{error.filename}: " if error.filename else ""
        print(
            error_line(f"{where}{error.strerror or error}; check the path and its permissions"),
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except Exception as error:  # noqa: BLE001 - a defect: named on one line, not a traceback
        import os

        if os.environ.get("FAMSIM_TRACEBACK"):
            raise
        print(
            f"famsim: internal error: {type(error).__name__}: {' '.join(str(error).split())[:500]} "
            "(a defect of famsim; FAMSIM_TRACEBACK=1 shows where)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def _special(error: BaseException) -> int:
    """Interrupted, out of memory, or the reader went away (``famsim show X | head``)."""
    if isinstance(error, SystemExit):
        raise error
    if isinstance(error, MemoryError):
        print(error_line("out of memory; shorten the run or sample less often"), file=sys.stderr)
        return EXIT_BAD_INPUT
    if isinstance(error, KeyboardInterrupt):
        print("famsim: interrupted", file=sys.stderr)
        return 130
    import os

    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the reader went away: stop quietly
    return EXIT_OK


if __name__ == "__main__":
    # ``python -m famsim.cli`` runs this file as ``__main__``; the modules it imports import
    # ``famsim.cli`` again under its own name, with its own UsageError class, which this copy's
    # handler would not recognise (usage errors came out as internal errors, exit 70). So the
    # command runs the module under its own name, as the installed ``famsim`` does.
    from famsim.cli import main as installed_main

    sys.exit(installed_main())
