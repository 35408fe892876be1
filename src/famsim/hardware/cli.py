"""``famsim stand serve`` and ``famsim stand run``: their options and handlers.

Registered by :func:`add_stand_commands` from :mod:`famsim.cli`. Bad input (a bad device
address, a stand that never answers, a datagram of another protocol version or none at all)
is one line and exit status 2; a run the watchdog or a limit stopped writes its files and
exits 1; an interrupted one exits 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tomllib
from pathlib import Path

EXIT_OK, EXIT_STOPPED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _usage(message: str) -> Exception:
    from famsim.cli import UsageError

    return UsageError(message)


def _quantity(text: str, unit: str, option: str, example: str) -> float:
    from famsim.cli import _quantity as quantity

    return quantity(text, unit, option, example)


def add_stand_commands(commands: argparse._SubParsersAction, parser_class: type) -> None:
    """``famsim stand serve|run`` on the command line's subparsers."""
    stand = commands.add_parser(
        "stand", help="run a law on a stand over UDP, or simulate a stand on the wire"
    )
    modes = stand.add_subparsers(dest="stand_mode", required=True, parser_class=parser_class)

    serve = modes.add_parser(
        "serve",
        help="a hardware-in-the-loop simulator of a slider or joint stand on udp://127.0.0.1:PORT",
    )
    serve.add_argument(
        "target",
        help="a slider preset (name or TOML), or an experiment (name or TOML; slider or joint) whose "
        "[stand] and [sensors] to simulate",
    )
    serve.add_argument(
        "--port", type=int, required=True, help="UDP port on 127.0.0.1 (0: any free one, printed)"
    )
    serve.add_argument(
        "--trajectory",
        default=None,
        help="experiment: rest where this trajectory starts (default: the first); a joint's also sets its load",
    )
    serve.add_argument(
        "--pressure-sum",
        default=None,
        help="joint experiment: the co-contraction P_f + P_e it rests with at the start (default: the "
        'file\'s first stand.pressure_sums), e.g. "400 kPa"',
    )
    serve.add_argument("--duration", default="600 s", help="the longest run served (default: 600 s)")
    serve.add_argument(
        "--seed", type=int, default=None, help="sensor noise seed (default: the experiment's, else 0)"
    )
    serve.add_argument(
        "--sample-period",
        default=None,
        help="the stand's sample period (default: the experiment's, else 1 ms)",
    )
    serve.add_argument(
        "--step", default=None, help="integrator step (default: the experiment's, else 0.1 ms)"
    )
    serve.add_argument(
        "--initial-position", default=None, help='contraction at rest at the start, e.g. "6.4 mm"'
    )
    serve.add_argument("--latency", default="0 s", help="one-way latency added on the wire, each direction")
    serve.add_argument("--jitter", default="0 s", help="a further uniform 0..jitter latency")
    serve.add_argument("--loss", type=float, default=0.0, help="probability a datagram is lost (0..1)")
    serve.add_argument(
        "--reorder", type=float, default=0.0, help="probability a datagram is held a period (0..1)"
    )
    serve.add_argument(
        "--silence",
        action="append",
        default=[],
        help='START,LENGTH: the stand sends nothing then, e.g. "0.5 s,50 ms" (repeatable)',
    )
    serve.add_argument(
        "--fault",
        action="append",
        default=[],
        help='a fault of famsim.faults as a TOML inline table, e.g. \'kind = "stuck-valve", start = "1 s", '
        'duration = "0.1 s"\' (repeatable)',
    )
    serve.add_argument("--command-timeout", default="50 ms", help="vent when no command arrives this long")
    serve.add_argument("--idle-timeout", default="30 s", help="give up when no host says hello this long")
    serve.add_argument(
        "--wire-seed", type=int, default=0, help="seeds the wire's loss, jitter and reordering"
    )
    serve.add_argument("--no-realtime", action="store_true", help="do not pin or ask for SCHED_FIFO")
    serve.add_argument(
        "--lockstep",
        action="store_true",
        help="take each sample only once the host has answered the one before (deterministic, "
        "for checking a loop against famsim run; says nothing about timing)",
    )
    serve.add_argument("--summary", default=None, help="also write the session's summary to this JSON file")
    serve.set_defaults(handler=cmd_stand_serve)

    run = modes.add_parser("run", help="run one law of an experiment file on a stand, in real time")
    run.add_argument("experiment", help="a built-in experiment name or an experiment TOML file")
    run.add_argument("--device", required=True, help="the stand, udp://127.0.0.1:PORT")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--law", default=None, help="the [[laws]] name to run (default: the first)")
    run.add_argument("--trajectory", default=None, help="the [[trajectories]] name (default: the first)")
    run.add_argument(
        "--gains",
        default=None,
        help="seed, tuned (famsim run's tuning, done first) or a JSON file: famsim run's results.json or "
        "a table of SI gains (default: tuned; a joint law's gains are the file's, or a JSON file)",
    )
    run.add_argument(
        "--pressure-sum",
        default=None,
        help="joint experiment: the co-contraction P_f + P_e the law holds (default: the file's first "
        'stand.pressure_sums), e.g. "400 kPa"',
    )
    run.add_argument(
        "--answer-timeout", default="2 s", help="how long to wait for the stand's first measurement"
    )
    run.add_argument("--no-realtime", action="store_true", help="do not pin or ask for SCHED_FIFO")
    run.add_argument("--no-figures", action="store_true", help="no figures in the report")
    run.set_defaults(handler=cmd_stand_run)


# ---- serve -------------------------------------------------------------------------------------------
def _is_experiment(target: str) -> bool:
    from famsim.experiments.spec import builtin_experiments

    if target in builtin_experiments():
        return True
    path = Path(target)
    if path.suffix == ".toml" and path.is_file():
        try:
            document = tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError):
            return False
        return "stand" in document and "experiment" in document
    return False


def _fault(text: str, index: int):  # noqa: ANN202 - a famsim.faults.Fault
    from famsim.faults import fault_from_table

    inner = text.strip()
    if inner.startswith("{") and inner.endswith("}"):
        inner = inner[1:-1]
    try:
        table = tomllib.loads(f"fault = {{ {inner} }}")["fault"]
    except tomllib.TOMLDecodeError as error:
        raise _usage(
            f'--fault ({text!r}) is not a TOML inline table ({error}); e.g. --fault \'kind = "stuck-valve", '
            f'start = "1 s", duration = "0.1 s"\''
        ) from None
    return fault_from_table(table, f"--fault[{index}]")


def cmd_stand_serve(args: argparse.Namespace) -> int:
    from famsim.config import load_plant
    from famsim.hardware.serve import Impairments, ServeSettings, StandSimulator, parse_silences, summary_line
    from famsim.rigs.antagonist_file import is_rig
    from famsim.signal import SensorSettings

    if not 0 <= args.port < 65536:
        raise _usage(f"--port ({args.port}) must be from 0 (any free port) to 65535")
    for name in ("loss", "reorder"):
        value = getattr(args, name)
        if not 0.0 <= value < 1.0:
            raise _usage(f"--{name} ({value}) must be a probability from 0 to below 1, e.g. 0.05")
    target = args.target
    values: dict = {}
    from famsim.experiments.joint import is_joint_experiment

    if is_joint_experiment(target):
        values, label = _joint_serve_values(args)
    elif args.pressure_sum is not None:
        raise _usage(
            "--pressure-sum is a joint experiment's co-contraction; the target is not a joint experiment"
        )
    elif _is_experiment(target):
        from famsim.experiments.spec import load_experiment

        spec = load_experiment(target)
        names = [t.name for t in spec.trajectories]
        name = args.trajectory or names[0]
        if name not in names:
            raise _usage(
                f"--trajectory ({name}) is not a trajectory of {spec.name}; choose one of {', '.join(names)}"
            )
        trajectory = spec.trajectory(name)
        values.update(
            plant=spec.plant_for(trajectory),
            sensors=spec.sensors,
            sample_period=spec.sample_period,
            dt=spec.integrator_step,
            method=spec.method,
            seed=spec.noise_seed,
            initial_position=trajectory.trajectory.initial_position,
        )
        label = f"{spec.name} ({name})"
    elif is_rig(target):
        raise _usage(
            f"{target} is a joint rig; serve a joint experiment that names it (e.g. joint-pam), which "
            f"sets its sensors, co-contraction and start"
        )
    else:
        if args.trajectory is not None:
            raise _usage(
                "--trajectory needs an experiment as the target; give --initial-position for a preset"
            )
        values.update(plant=load_plant(target), sensors=SensorSettings())
        label = values["plant"].name
    if args.seed is not None:
        values["seed"] = args.seed
    if args.sample_period is not None:
        values["sample_period"] = _quantity(args.sample_period, "s", "--sample-period", '"1 ms"')
    if args.step is not None:
        values["dt"] = _quantity(args.step, "s", "--step", '"0.1 ms"')
    if args.initial_position is not None:
        if "joint" in values:
            raise _usage(
                "--initial-position sets a slider's contraction; a joint rests where its --trajectory starts"
            )
        values["initial_position"] = _quantity(args.initial_position, "m", "--initial-position", '"6.4 mm"')
    if args.fault and "joint" in values:
        raise _usage(
            "--fault: the faults of famsim.faults act on a slider's stand; a joint is served with the wire's "
            "impairments only (--latency, --jitter, --loss, --reorder, --silence)"
        )

    def seconds(text: str, option: str) -> float:
        return _quantity(text, "s", option, '"50 ms"')

    try:
        silences = parse_silences(args.silence, seconds)
    except ValueError as error:
        raise _usage(str(error)) from None
    impairments = Impairments(
        latency=seconds(args.latency, "--latency"),
        jitter=seconds(args.jitter, "--jitter"),
        loss=args.loss,
        reorder=args.reorder,
        silences=silences,
        seed=args.wire_seed,
    )
    if impairments.latency < 0 or impairments.jitter < 0:
        raise _usage("--latency and --jitter must be zero or positive")
    faults = tuple(_fault(text, i) for i, text in enumerate(args.fault))
    settings = ServeSettings(
        **values,
        duration=seconds(args.duration, "--duration"),
        faults=faults,
        impairments=impairments,
        command_timeout=seconds(args.command_timeout, "--command-timeout"),
        idle_timeout=seconds(args.idle_timeout, "--idle-timeout"),
        realtime=not args.no_realtime,
        lockstep=args.lockstep,
    )
    from famsim.simulate import steps_per_sample

    try:
        steps_per_sample(settings.sample_period, settings.dt, "--sample-period")
        steps_per_sample(settings.duration, settings.sample_period, "--duration")
    except ValueError as error:
        raise _usage(str(error)) from None
    from famsim.cli import announce_compilation

    announce_compilation()
    _warm_up(settings)
    try:
        simulator = StandSimulator(settings, args.port)
    except OSError as error:
        raise _usage(
            f"--port {args.port}: cannot listen on 127.0.0.1 ({error.strerror}); choose another port"
        ) from None
    print(f"famsim stand: serving {label} on udp://127.0.0.1:{simulator.port}", flush=True)
    try:
        summary = simulator.serve()
    except KeyboardInterrupt:
        summary = dict(simulator.summary, ended_by="interrupted")
    finally:
        simulator.close()
    if args.summary:
        from famsim.files import write_json

        write_json(Path(args.summary), summary)
    print(summary_line(summary), flush=True)
    return EXIT_OK


def _warm_up(settings) -> None:  # noqa: ANN001 - ServeSettings
    """Compile (or load) the rig's kernels before any host waits on them: the healthy rig's,
    and those its faults act through, each fault moved to the first sample (a fault's code
    compiled when it first strikes, mid-run, stalled a cold simulator past the watchdog)."""
    from dataclasses import replace

    period = settings.sample_period
    struck = tuple(replace(fault, start=0.0, duration=period) for fault in settings.faults)
    for faults in ((), struck) if struck else ((),):
        rig = replace(settings, faults=faults).rig(duration=2 * period)
        rig.reset(0)
        rig.step((0.0, 0.0))


def _joint_pressure_sum(spec, text: str | None) -> float:  # noqa: ANN001 - JointExperimentSpec
    if text is None:
        return spec.pressure_sums[0]
    total = _quantity(text, "Pa", "--pressure-sum", '"400 kPa"')
    supplies = spec.rig.flexor.fluid.supply_pressure + spec.rig.extensor.fluid.supply_pressure
    if not 0.0 < total < supplies:
        raise _usage(
            f"--pressure-sum ({text}) must lie between 0 and the two supplies' sum ({supplies / 1e3:.4g} kPa)"
        )
    return total


def _joint_serve_values(args: argparse.Namespace) -> tuple[dict, str]:
    """The ServeSettings of a joint experiment: its rig with the trajectory's load, its
    sensors, timing and seed, at rest where the trajectory starts with the co-contraction."""
    from famsim.experiments.joint import load_joint_experiment
    from famsim.hardware.serve import JointSetup
    from famsim.rigs.antagonist import resting_state

    spec = load_joint_experiment(args.target)
    names = [t.name for t in spec.trajectories]
    name = args.trajectory or names[0]
    if name not in names:
        raise _usage(
            f"--trajectory ({name}) is not a trajectory of {spec.name}; choose one of {', '.join(names)}"
        )
    trajectory = spec.trajectories[names.index(name)]
    total = _joint_pressure_sum(spec, args.pressure_sum)
    p = spec.rig.parameters(load_torque=trajectory.load_torque, load_time=trajectory.load_time)
    try:
        rest = resting_state(p, trajectory.trajectory.initial_position, total)
    except ValueError as error:
        raise _usage(f"--pressure-sum: {error}") from None
    setup = JointSetup(p, spec.sensors, tuple(float(v) for v in rest))
    values = dict(
        joint=setup,
        sample_period=spec.sample_period,
        dt=spec.integrator_step,
        method=spec.method,
        seed=spec.noise_seed,
    )
    return values, f"{spec.name} ({name}, pressure sum {total / 1e3:g} kPa; flexor channel 0, extensor 1)"


# ---- run ---------------------------------------------------------------------------------------------
def _pick(items, name: str | None, option: str, what: str):  # noqa: ANN001, ANN202
    names = [item.name for item in items]
    if name is None:
        return items[0]
    if name not in names:
        raise _usage(
            f"{option} ({name}) is not a {what} of this experiment; choose one of {', '.join(names)}"
        )
    return items[names.index(name)]


def _gains_from_file(path: Path, law_name: str, trajectory: str):  # noqa: ANN202 - Gains
    from famsim.control.controller import Gains

    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise _usage(
            f"--gains ({path}): not a readable JSON file ({error}); give famsim run's results.json"
        ) from None
    if isinstance(document, list):  # famsim run's results.json
        entries = [
            e for e in document if isinstance(e, dict) and e.get("law") == law_name and "gain_values" in e
        ]
        tuned = [e for e in entries if e.get("gains") == "tuned"]
        same = [e for e in tuned if e.get("trajectory") == trajectory]
        chosen = (same or tuned or entries or [None])[0]
        if chosen is None:
            raise _usage(
                f"--gains ({path}) holds no run of law {law_name!r}; give the results.json of its famsim run"
            )
        document = chosen["gain_values"]
    if not isinstance(document, dict):
        raise _usage(f"--gains ({path}) must hold results.json's list of runs or one table of SI gains")
    try:
        return Gains(**document)
    except TypeError as error:
        raise _usage(f"--gains ({path}): {error}; use the gain names of results.json's gain_values") from None


def cmd_stand_run(args: argparse.Namespace) -> int:
    from famsim.cli import _output_folder, announce_compilation, warn
    from famsim.experiments.joint import is_joint_experiment
    from famsim.experiments.run import SEED, TUNED, outcome_of, tune_law
    from famsim.experiments.spec import load_experiment
    from famsim.hardware import protocol as wire
    from famsim.hardware.run import run_on_stand, write_outputs
    from famsim.hardware.stand import DeviceError, parse_device

    try:
        parse_device(args.device)
    except DeviceError as error:
        raise _usage(str(error)) from None
    if is_joint_experiment(args.experiment):
        return cmd_joint_stand_run(args)
    if args.pressure_sum is not None:
        raise _usage("--pressure-sum is a joint experiment's co-contraction; this experiment is a slider's")
    if args.gains is None:
        args.gains = TUNED
    out = _output_folder(args.out)
    spec = load_experiment(args.experiment)
    warn(spec.warnings)
    law = _pick(spec.laws, args.law, "--law", "law")
    trajectory = _pick(spec.trajectories, args.trajectory, "--trajectory", "trajectory")
    from famsim.hardware.run import safety_limits

    safety_limits(spec)  # a bad [safety] table is refused before the stand is touched
    answer_timeout = _quantity(args.answer_timeout, "s", "--answer-timeout", '"2 s"')
    announce_compilation()
    if args.gains == SEED:
        if law.seed_gains is None:
            raise _usage(f"--gains seed: the seed gives no gains for law {law.name}; use --gains tuned")
        gains, kind = law.seed_gains, SEED
    elif args.gains == TUNED:
        print(f"famsim: tuning {law.name} on {spec.tune_on} as famsim run does", file=sys.stderr, flush=True)
        gains, kind = tune_law(spec, law).gains, TUNED
    else:
        path = Path(args.gains)
        if not path.is_file():
            raise _usage(f"--gains ({args.gains}): not seed, tuned or an existing JSON file")
        gains, kind = _gains_from_file(path, law.name, trajectory.name), str(path)
    simulated = outcome_of(spec, law, trajectory, gains, kind)  # famsim run's run (and it warms the kernels)
    try:
        run = run_on_stand(
            spec,
            law,
            trajectory,
            gains,
            kind,
            args.device,
            out,
            realtime=not args.no_realtime,
            answer_timeout=answer_timeout,
        )
    except (DeviceError, wire.ProtocolError) as error:
        raise _usage(str(error)) from None
    if not run.timing["realtime_priority"] and not args.no_realtime:
        for note in run.timing["scheduling_notes"]:
            print(f"famsim: warning: {note}", file=sys.stderr)
    comparison = write_outputs(spec, run, out, args.device, simulated, figures=not args.no_figures)
    o = run.outcome
    rms = o.metrics.get("rms_error_m")
    print(
        f"{o.law} on {o.trajectory} ({o.gains_kind} gains): {o.status}; {o.message}; "
        f"RMS error {'-' if rms is None else f'{rms * 1e6:.2f} um'}"
        + (
            f" ({comparison['relative_difference']:+.1%} against famsim run)"
            if comparison["relative_difference"] is not None
            else ""
        )
    )
    print(f"wrote {out / 'log.csv'}, results.json, timing.json and report.html in {out}")
    if run.protocol_error:
        print(f"famsim: error: {run.protocol_error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if o.status == "interrupted":
        return EXIT_INTERRUPTED
    return EXIT_OK if o.status == "success" else EXIT_STOPPED


def _joint_gains_from_file(path: Path, law, trajectory: str, pressure_sum: float):  # noqa: ANN001, ANN202
    """A joint law's gains from famsim run's joint results.json (the entry of this law,
    trajectory and co-contraction, else of this law) or a table of SI gains."""
    from famsim.control.joint import JointGains, check_joint_gains

    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise _usage(
            f"--gains ({path}): not a readable JSON file ({error}); give famsim run's results.json"
        ) from None
    if isinstance(document, dict) and isinstance(document.get("runs"), list):
        entries = [e for e in document["runs"] if isinstance(e, dict) and e.get("law") == law.name]
        same = [
            e
            for e in entries
            if e.get("trajectory") == trajectory and e.get("pressure_sum_pa") == pressure_sum
        ]
        chosen = (same or entries or [None])[0]
        if chosen is None:
            raise _usage(
                f"--gains ({path}) holds no run of law {law.name!r}; give its famsim run's results.json"
            )
        document = chosen.get("gain_values")
    if not isinstance(document, dict):
        raise _usage(f"--gains ({path}) must hold famsim run's joint results.json or one table of SI gains")
    try:
        gains = JointGains(**document)
        check_joint_gains(law.law, gains)
    except (TypeError, ValueError) as error:
        raise _usage(f"--gains ({path}): {error}; use the gain names of results.json's gain_values") from None
    return gains


def cmd_joint_stand_run(args: argparse.Namespace) -> int:
    """``famsim stand run JOINT_EXPERIMENT``: one joint law on one trajectory at one
    co-contraction, on a stand serving the joint (flexor on channel 0, extensor on 1)."""
    from famsim.cli import _output_folder, announce_compilation
    from famsim.experiments.joint import load_joint_experiment, run_one
    from famsim.hardware import protocol as wire
    from famsim.hardware.joint_run import joint_safety_limits, run_joint_on_stand, write_joint_outputs
    from famsim.hardware.stand import DeviceError

    spec = load_joint_experiment(args.experiment)
    law = _pick(spec.laws, args.law, "--law", "law")
    trajectory = _pick(spec.trajectories, args.trajectory, "--trajectory", "trajectory")
    total = _joint_pressure_sum(spec, args.pressure_sum)
    joint_safety_limits(spec)  # a bad [safety] table is refused before the stand is touched
    if spec.estimator.exact:
        raise _usage("the estimator is exact (the plant's true states): a stand has only its sensors")
    if args.gains in (None, "tuned", "seed"):
        if args.gains is not None:
            raise _usage(
                f"--gains {args.gains}: a joint law's gains are fixed in the file (no seed or tuning); "
                "leave --gains out or give a JSON file of gains"
            )
        gains, kind = law.gains.replace(pressure_sum=total), "file"
    else:
        path = Path(args.gains)
        if not path.is_file():
            raise _usage(f"--gains ({args.gains}): not an existing JSON file of gains")
        gains, kind = _joint_gains_from_file(path, law, trajectory.name, total), str(path)
        gains = gains.replace(pressure_sum=total)
    out = _output_folder(args.out)
    answer_timeout = _quantity(args.answer_timeout, "s", "--answer-timeout", '"2 s"')
    announce_compilation()
    simulated = run_one(spec, dataclasses.replace(law, gains=gains), trajectory, total)  # famsim run's run
    try:
        run = run_joint_on_stand(
            spec,
            law,
            trajectory,
            gains,
            kind,
            args.device,
            out,
            realtime=not args.no_realtime,
            answer_timeout=answer_timeout,
        )
    except (DeviceError, wire.ProtocolError) as error:
        raise _usage(str(error)) from None
    if not run.timing["realtime_priority"] and not args.no_realtime:
        for note in run.timing["scheduling_notes"]:
            print(f"famsim: warning: {note}", file=sys.stderr)
    comparison = write_joint_outputs(spec, run, out, args.device, simulated, figures=not args.no_figures)
    entry = run.entry
    rms = entry["metrics"].get("rms_error_rad")
    relative = comparison["relative_difference"]
    print(
        f"{entry['law']} on {entry['trajectory']} at {total / 1e3:g} kPa ({kind} gains): {entry['status']}; "
        f"{entry['message']}; RMS error {'-' if rms is None else f'{rms * 180 / 3.141592653589793:.4g} deg'}"
        + (f" ({relative:+.1%} against famsim run)" if relative is not None else "")
    )
    print(f"wrote {out / 'log.csv'}, results.json, timing.json and report.html in {out}")
    if run.protocol_error:
        print(f"famsim: error: {run.protocol_error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if entry["status"] == "interrupted":
        return EXIT_INTERRUPTED
    return EXIT_OK if entry["status"] == "success" else EXIT_STOPPED
