"""The real-time loop's timing: a 60 s run at 1 kHz against the stand simulator on this machine.

``famsim stand serve`` (the PAM case study 1 stand) and ``famsim stand run`` (its qSMC on a
60 s, 0.25 Hz sine, gains the file's tuning start) run as two processes on loopback, twice:
with real-time priority (each pinned to its own core at SCHED_FIFO, when the system grants
it) and without (``--no-realtime`` for both). The loop's own ``timing.json`` gives the
numbers: period p50/p99/max (successive wake-ups), the p99 period error ``|period - 1 ms|``,
wake-up latency p99 (wake-up minus deadline), compute p99 (measurement in hand to command
sent), missed deadlines (a command leaving more than half a period after its deadline), and
the measurements that did not arrive in time. The goal of the issue: p99 period error at most
100 us and no missed deadline with real-time priority.

The machine is shared with other work while this runs (the load average is reported):
numbers of a quiet machine would be better, never worse. ``--update-readme`` rewrites this
benchmark's section of ``benchmarks/README.md``. Not a test. Network: 127.0.0.1 only.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
README = HERE / "README.md"
BEGIN_MARK = "<!-- realtime results:begin (written by bench_realtime.py --update-readme) -->"
END_MARK = "<!-- realtime results:end -->"

TRAJECTORY = """[[trajectories]]
name = "sine-60s"
label = "0.25 Hz sine, 60 s"
kind = "sine"
offset = "11.8 mm"
amplitude = "4 mm"
frequency = "0.25 Hz"
duration = "{duration} s"
"""


def experiment_file(folder: Path, duration: float) -> Path:
    """PAM case study 1's stand and qSMC on one sine of ``duration`` [s]."""
    sys.path.insert(0, str(HERE.parent / "src"))
    from famsim.experiments.spec import builtin_path

    text = builtin_path("pam-case-study-1").read_text(encoding="utf-8")
    head = text.split("[[trajectories]]")[0].replace('tune_on = "square"', 'tune_on = "sine-60s"')
    qsmc = next(block for block in text.split("[[laws]]") if block.strip().startswith('name = "qsmc"'))
    qsmc = qsmc.split("[[reported]]")[0].split("[[claims]]")[0]
    path = folder / "bench-realtime.toml"
    # a watchdog that measures through stalls instead of stopping at the first (the timing is the point)
    head += "\n[safety]\nwatchdog_samples = 1000\nstale_samples = 1000\n\n"
    path.write_text(head + TRAJECTORY.format(duration=duration) + "\n[[laws]]" + qsmc, encoding="utf-8")
    return path


def gains_file(folder: Path, experiment: Path) -> Path:
    from famsim.experiments.spec import load_experiment

    gains = load_experiment(experiment).laws[0].tuning_start.to_dict()
    path = folder / "gains.json"
    path.write_text(json.dumps(gains), encoding="utf-8")
    return path


def famsim(*argv: str) -> list[str]:
    return [sys.executable, "-m", "famsim.cli", *argv]


def one_run(experiment: Path, gains: Path, out: Path, duration: float, realtime: bool) -> dict:
    extra = [] if realtime else ["--no-realtime"]
    server = subprocess.Popen(
        famsim(
            "stand",
            "serve",
            str(experiment),
            "--port",
            "0",
            "--duration",
            f"{duration + 5} s",
            "--idle-timeout",
            "300 s",
            "--command-timeout",
            "1 s",  # as the run's watchdog: measure through a stall, do not stop at it
            *extra,
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = server.stdout.readline()
    if "serving" not in line:
        raise SystemExit(f"the simulator did not start: {server.stderr.read()}")
    port = int(line.strip().rsplit(":", 1)[1])
    load_start = os.getloadavg()
    host = subprocess.run(
        famsim(
            "stand",
            "run",
            str(experiment),
            "--device",
            f"udp://127.0.0.1:{port}",
            "--out",
            str(out),
            "--gains",
            str(gains),
            *extra,
        ),
        capture_output=True,
        text=True,
    )
    load_end = os.getloadavg()
    stand_out, _ = server.communicate(timeout=60)
    if host.returncode != 0:
        raise SystemExit(f"the run failed ({host.returncode}): {host.stderr}{host.stdout}")
    timing = json.loads((out / "timing.json").read_text())
    comparison = json.loads((out / "comparison.json").read_text())
    return {
        "realtime_asked": realtime,
        "timing": timing,
        "comparison": comparison,
        "stand": json.loads(stand_out.strip().splitlines()[-1]),
        "load": (load_start, load_end),
    }


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        revision = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE, check=False
        ).stdout.strip()
    except OSError:
        revision = "unknown"
    return {
        "date": datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "cpu": cpu,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "revision": revision,
    }


def us(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e6:.0f}"


def report(runs: list[dict], info: dict, duration: float) -> str:
    lines = [
        f"A {duration:g} s run at 1 kHz (PAM case study 1's stand and qSMC, a 0.25 Hz sine), simulator and loop "
        f"on this machine, {info['date']}, revision {info['revision']}. Machine: {info['cpus']} CPUs, {info['cpu']}, "
        f"{info['platform']}, Python {info['python']}. Other work may share the machine: the load averages "
        "below say how busy it was (the simulator and the loop themselves make about 1).",
        "",
        "| | period p50 [us] | p99 [us] | max [us] | p99 error [us] | wake-up p99 [us] | compute p99 [us] "
        "| missed deadlines | measurements late or lost | SCHED_FIFO | load (1 min) start/end |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        t = run["timing"]
        label = "real-time asked" if run["realtime_asked"] else "`--no-realtime`"
        lines.append(
            f"| {label} | {us(t['period_p50_s'])} | {us(t['period_p99_s'])} | {us(t['period_max_s'])} | "
            f"{us(t['period_error_p99_s'])} | {us(t['wakeup_latency_p99_s'])} | {us(t['compute_p99_s'])} | "
            f"{t['missed_deadlines']} of {t['samples']} ({t['missed_deadlines_by_the_loop']} by the loop, "
            f"{t['missed_deadlines_waiting_for_the_stand']} waiting for the stand) | {t['measurements_missing']} | "
            f"{'yes' if t['realtime_priority'] else 'no'} (pinned cpu {t['pinned_cpu']}) | "
            f"{run['load'][0][0]:.2f} / {run['load'][1][0]:.2f} |"
        )
    lines.append("")
    for run in runs:
        c = run["comparison"]
        label = "real-time asked" if run["realtime_asked"] else "--no-realtime"
        notes = "; ".join(run["timing"]["scheduling_notes"]) or "none"
        lines.append(
            f"- {label}: RMS error {c['stand_rms_error_m'] * 1e6:.2f} um on the stand against "
            f"{c['simulated_rms_error_m'] * 1e6:.2f} um in famsim run ({c['relative_difference']:+.2%}); "
            f"the simulator's clock slipped {run['stand']['clock_slips']} times; the loop moved its deadlines to "
            f"the stand's clock {run['timing']['deadlines_moved_to_the_stand_clock']} times; scheduling notes: {notes}."
        )
    return "\n".join(lines)


def update_readme(text: str) -> None:
    content = README.read_text(encoding="utf-8")
    start, end = content.find(BEGIN_MARK), content.find(END_MARK)
    if start < 0 or end < start:
        raise SystemExit(f"{README}: the markers {BEGIN_MARK!r} and {END_MARK!r} are missing; add them")
    README.write_text(
        content[: start + len(BEGIN_MARK)] + "\n\n" + text + "\n\n" + content[end:], encoding="utf-8"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of each run (default 60)")
    parser.add_argument("--only", choices=("realtime", "normal"), default=None, help="one of the two runs")
    parser.add_argument(
        "--update-readme", action="store_true", help="rewrite this section of benchmarks/README.md"
    )
    args = parser.parse_args(argv)
    info = machine()
    runs = []
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(temporary)
        experiment = experiment_file(folder, args.duration)
        gains = gains_file(folder, experiment)
        for realtime in (True, False):
            if args.only is not None and (args.only == "realtime") != realtime:
                continue
            print(
                f"running {args.duration:g} s {'with' if realtime else 'without'} real-time priority",
                flush=True,
            )
            runs.append(one_run(experiment, gains, folder / f"run-{realtime}", args.duration, realtime))
    text = report(runs, info, args.duration)
    print(text)
    if args.update_readme:
        update_readme(text)
        print(f"\nwrote the real-time section of {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
