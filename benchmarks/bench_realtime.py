"""The real-time loop's timing: 60 s runs at 1 kHz against a stand on this machine, beside a C peer.

``famsim stand serve`` (the PAM case study 1 stand) and ``famsim stand run`` (its qSMC on a
60 s, 0.25 Hz sine, gains the file's tuning start) run as two processes on loopback, with
real-time priority (each pinned to its own core at SCHED_FIFO, memory locked, when the system
grants it) and without (``--no-realtime`` for both). Beside them, in the same run, the plain C
peer ``c_reference/rt_peer.c`` (built here with the system's ``cc``; skipped with a note
without one) does the same timing work at the same pinning and priority: its loop (absolute
deadlines a quarter period after the stand's samples, sleep then spin, the same wait for a
late measurement) against its stand (a measurement every period on its own clock), and each
end paired with famsim's other end. Its loop's turns are judged by famsim's own
:func:`famsim.hardware.realtime.timing_summary`, the definitions of ``timing.json``: period
p50/p99/max (successive wake-ups), the p99 period error ``|period - 1 ms|``, wake-up latency
p99 (wake-up minus deadline), compute p99 (measurement in hand to command sent), missed
deadlines (a command leaving more than half a period after its deadline: the loop's own when
its wake-up latency plus compute exceed that, else waiting for the stand's measurement) and
their episodes (runs of consecutive misses: one stall of n periods misses about n). Last, the
machine's own stalls: the peer's idle loop (a 1 kHz absolute sleep doing nothing, SCHED_FIFO)
on every core at once, with the steal time of /proc/stat around each run. The goal of the
issue: p99 period error at most 100 us and no missed deadline with real-time priority.

The machine is shared with other work while this runs (the load average is reported): the
peer in the same run is what makes the comparison fair. ``--rounds`` repeats the runs
interleaved; ``--update-readme`` rewrites this benchmark's section of
``benchmarks/README.md``; ``--json`` keeps every number. Not a test. Network: 127.0.0.1 only.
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
if str(HERE / "c_reference") not in sys.path:
    sys.path.insert(0, str(HERE / "c_reference"))

import rt_peer as peer  # noqa: E402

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


# ---- the machine's state around a run ---------------------------------------------------------------
def steal_seconds() -> list[float]:
    """Each CPU's steal time so far [s] (/proc/stat: time the hypervisor ran something else
    while this guest's vCPU wanted to run); empty where it cannot be read."""
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        lines = Path("/proc/stat").read_text().splitlines()
    except OSError:
        return []
    values = []
    for line in lines:
        fields = line.split()
        if fields and fields[0].startswith("cpu") and fields[0] != "cpu" and len(fields) > 8:
            values.append(int(fields[8]) / tick)
    return values


class Watch:
    """The load average and the steal time at the start and the end of a run."""

    def __enter__(self) -> Watch:
        self.load_start, self.steal_start = os.getloadavg()[0], steal_seconds()
        return self

    def __exit__(self, *exc: object) -> None:
        self.load_end, steal_end = os.getloadavg()[0], steal_seconds()
        self.steal = [b - a for a, b in zip(self.steal_start, steal_end, strict=False)]

    def to_dict(self) -> dict:
        return {"load": (self.load_start, self.load_end), "steal_s": self.steal}


# ---- the two ends: famsim's and the C peer's ----------------------------------------------------------
def famsim_stand(experiment: Path, duration: float, realtime: bool) -> tuple[subprocess.Popen, int]:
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
    return server, serving_port(server, "the simulator")


def serving_port(server: subprocess.Popen, what: str) -> int:
    """The port a stand started as ``server`` says it serves on (its first line), or exit
    with its standard error."""
    line = server.stdout.readline()
    if "serving" not in line:
        raise SystemExit(f"{what} did not start: {server.stderr.read()}")
    return peer.serving_port(line)


def peer_realtime(realtime: bool, cpu: int) -> list[str]:
    """The peer's pinning and priority: famsim's (the stand on cpu 0, the loop on the last
    one, SCHED_FIFO at famsim's priority), or none."""
    from famsim.hardware.realtime import FIFO_PRIORITY

    return ["--cpu", str(cpu), "--fifo", str(FIFO_PRIORITY)] if realtime else []


def peer_stand(program: Path, duration: float, realtime: bool) -> tuple[subprocess.Popen, int]:
    server = subprocess.Popen(
        [str(program), "stand", "--port", "0", "--duration", f"{duration + 5}", "--command-timeout", "1"]
        + peer_realtime(realtime, 0),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return server, serving_port(server, "the C stand")


def famsim_host(experiment: Path, gains: Path, out: Path, port: int, realtime: bool) -> dict:
    extra = [] if realtime else ["--no-realtime"]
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
    if host.returncode != 0:
        raise SystemExit(f"the run failed ({host.returncode}): {host.stderr}{host.stdout}")
    return {
        "timing": json.loads((out / "timing.json").read_text()),
        "comparison": json.loads((out / "comparison.json").read_text()),
    }


def peer_host(program: Path, out: Path, port: int, samples: int, realtime: bool) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        [
            str(program),
            "host",
            "--port",
            str(port),
            "--samples",
            str(samples),
            "--out",
            str(out / "turns.bin"),
        ]
        + peer_realtime(realtime, (os.cpu_count() or 1) - 1),
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise SystemExit(f"the C host failed ({done.returncode}): {done.stderr}")
    summary = peer.last_json_line(done.stdout)
    return {"timing": peer.host_timing(out / "turns.bin", 1e-3, summary), "comparison": None}


ROWS = {
    # key: (host, stand, real-time)
    "famsim": ("famsim", "famsim", True),
    "famsim-normal": ("famsim", "famsim", False),
    "c": ("C", "C", True),
    "c-host": ("C", "famsim", True),
    "c-stand": ("famsim", "C", True),
    "c-normal": ("C", "C", False),
}
"""The runs: which loop (host) against which stand, with or without real-time priority."""


def one_run(
    key: str, experiment: Path, gains: Path, folder: Path, duration: float, program: Path | None
) -> dict:
    host_kind, stand_kind, realtime = ROWS[key]
    samples = int(round(duration / 1e-3))
    if stand_kind == "famsim":
        server, port = famsim_stand(experiment, duration, realtime)
    else:
        server, port = peer_stand(program, duration, realtime)
    with Watch() as watch:
        if host_kind == "famsim":
            run = famsim_host(experiment, gains, folder / f"run-{key}", port, realtime)
        else:
            run = peer_host(program, folder / f"run-{key}", port, samples, realtime)
    stand_out, stand_err = server.communicate(timeout=60)
    run.update(watch.to_dict())
    run.update(key=key, host=host_kind, stand_kind=stand_kind, realtime_asked=realtime)
    run["stand"] = (
        peer.last_json_line(stand_out)
        if stand_kind == "C"
        else json.loads(stand_out.strip().splitlines()[-1])
    )
    return run


def idle_run(program: Path, duration: float) -> dict:
    """The machine's own stalls: the peer's idle loop on every core at once, at the loop's
    priority (a 1 kHz absolute sleep doing nothing: its wake-ups late by more than 100 us)."""
    with Watch() as watch:
        loops = [
            subprocess.Popen(
                [str(program), "idle", "--duration", f"{duration}", *peer_realtime(True, cpu)],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for cpu in range(os.cpu_count() or 1)
        ]
        cores = [peer.last_json_line(loop.communicate(timeout=duration + 30)[0]) for loop in loops]
    return {"cores": cores, **watch.to_dict()}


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


def simultaneous_stalls(cores: list[dict]) -> tuple[int, int]:
    """How many of the first core's stalls over 1 ms overlapped one of the second's, of how many."""
    if len(cores) < 2:
        return (0, len(cores[0]["stalls_over_1ms_ns"]) if cores else 0)
    first, second = (sorted(core["stalls_over_1ms_ns"]) for core in cores[:2])
    overlapping = sum(
        any(start < other + other_length and other < start + length for other, other_length in second)
        for start, length in first
    )
    return (overlapping, len(first))


def episodes(timing: dict) -> str:
    """Runs of consecutive missed deadlines (timing.json of a famsim older than the entry: recounted
    as '-')."""
    if "missed_deadline_episodes" not in timing:
        return "-"
    return f"{timing['missed_deadline_episodes']} ({timing['longest_missed_run']})"


def steal_text(steal: list[float]) -> str:
    return " / ".join(f"{value * 1e3:.0f}" for value in steal) or "-"


LABELS = {"famsim": "famsim", "C": "C peer"}


def report(runs: list[dict], idle: dict | None, info: dict, duration: float, notes: list[str]) -> str:
    lines = [
        f"{duration:g} s runs at 1 kHz, loop and stand on this machine, {info['date']}, revision "
        f"{info['revision']}. Machine: {info['cpus']} CPUs, {info['cpu']}, {info['platform']}, Python "
        f"{info['python']}. famsim's stand is PAM case study 1's (its qSMC on a 0.25 Hz sine); the C peer "
        "(`c_reference/rt_peer.c`) does the same timing work with no physics, at the same pinning "
        "(stand cpu 0, loop the last cpu) and SCHED_FIFO priority, its turns judged by famsim's own "
        "`timing_summary`. Other work shares the machine: the load averages (the loop and the stand "
        "make about 1) and the steal time say how busy it was.",
        "",
        "| round | loop | stand | SCHED_FIFO | period p50 / p99 / max [us] | p99 error [us] | wake-up p99 [us] "
        "| compute p99 [us] | missed deadlines (by the loop + waiting for the stand) | episodes (longest) "
        "| measurements late or lost | stand's send lateness p50 / p99 [us], sends later than T/2 (clock slips) | steal cpu0 / cpu1 [ms] "
        "| load start / end |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        t, st = run["timing"], run["stand"]
        lines.append(
            f"| {run.get('round', 1)} | {LABELS[run['host']]} | {LABELS[run['stand_kind']]} | "
            f"{'yes' if t['realtime_priority'] else 'no'} | "
            f"{us(t['period_p50_s'])} / {us(t['period_p99_s'])} / {us(t['period_max_s'])} | "
            f"{us(t['period_error_p99_s'])} | {us(t['wakeup_latency_p99_s'])} | {us(t['compute_p99_s'])} | "
            f"**{t['missed_deadlines']}** of {t['samples']} ({t['missed_deadlines_by_the_loop']} + "
            f"{t['missed_deadlines_waiting_for_the_stand']}) | {episodes(t)} | {t['measurements_missing']} | "
            f"{us(st.get('send_lateness_p50_s'))} / {us(st.get('send_lateness_p99_s'))}, "
            f"{st.get('sends_late_over_half_period', '-')} ({st.get('clock_slips', '-')}) | "
            f"{steal_text(run['steal_s'])} | {run['load'][0]:.2f} / {run['load'][1]:.2f} |"
        )
    lines.append("")
    if idle is not None:
        lines += [
            "The machine's own stalls: the C peer's idle loop (a 1 kHz absolute `clock_nanosleep` doing "
            f"nothing, SCHED_FIFO, pinned) on every core at once for {duration:g} s:",
            "",
            "| cpu | wake-ups later than 100 us | later than 1 ms | latency p50 / p99 / max [us] | steal [ms] |",
            "|---|---|---|---|---|",
        ]
        for core in idle["cores"]:
            cpu = core["cpu"]
            steal = idle["steal_s"][cpu] * 1e3 if cpu < len(idle["steal_s"]) else float("nan")
            lines.append(
                f"| {cpu} | {core['wakeups_over_threshold']} of {core['turns']} | {core['wakeups_over_1ms']} | "
                f"{us(core['latency_p50_s'])} / {us(core['latency_p99_s'])} / {us(core['latency_max_s'])} | "
                f"{steal:.0f} |"
            )
        together = simultaneous_stalls(idle["cores"])
        lines.append(
            f"\nLoad average start / end: {idle['load'][0]:.2f} / {idle['load'][1]:.2f}. Of the stalls over 1 ms, "
            f"{together[0]} of cpu 0's overlapped one of cpu 1's ({together[1]} of cpu 0's in all): "
            "the whole machine held at once, as when the hypervisor does not run it."
        )
        lines.append("")
    for run in runs:
        c = run["comparison"]
        if run["stand_kind"] != "famsim" or c is None or c.get("relative_difference") is None:
            continue
        lines.append(
            f"- round {run.get('round', 1)}, famsim against famsim's stand, SCHED_FIFO "
            f"{'asked' if run['realtime_asked'] else 'not asked'}: "
            f"RMS error {c['stand_rms_error_m'] * 1e6:.2f} um on the stand against "
            f"{c['simulated_rms_error_m'] * 1e6:.2f} um in famsim run ({c['relative_difference']:+.2%}); the "
            f"loop moved its deadlines to the stand's clock {run['timing']['deadlines_moved_to_the_stand_clock']} "
            f"times; the stand's sends were late by up to {run['stand'].get('send_lateness_max_s', 0) * 1e3:.1f} ms."
        )
    for note in notes:
        lines.append(f"- {note}")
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
    parser.add_argument(
        "--only",
        default=",".join([*ROWS, "idle"]),
        help=f"comma-separated runs, of {', '.join([*ROWS, 'idle'])} (default all)",
    )
    parser.add_argument(
        "--update-readme", action="store_true", help="rewrite this section of benchmarks/README.md"
    )
    parser.add_argument("--json", type=Path, default=None, help="also write every run's numbers here")
    parser.add_argument(
        "--rounds", type=int, default=1, help="times the runs are repeated, interleaved (default 1)"
    )
    parser.add_argument(
        "--from-json", type=Path, default=None, help="report the runs of an earlier --json instead of running"
    )
    args = parser.parse_args(argv)
    wanted = [key.strip() for key in args.only.split(",") if key.strip()]
    unknown = [key for key in wanted if key not in ROWS and key != "idle"]
    if unknown:
        parser.error(f"--only: unknown runs {unknown}; choose among {', '.join([*ROWS, 'idle'])}")
    if args.from_json is not None:
        saved = json.loads(args.from_json.read_text())
        return finish(saved["runs"], saved["idle"], saved["machine"], saved["duration"], saved["notes"], args)
    info = machine()
    runs, idle, notes = [], None, []
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(temporary)
        experiment = experiment_file(folder, args.duration)
        gains = gains_file(folder, experiment)
        program = None
        try:
            program = peer.build(folder)
        except RuntimeError as error:
            notes.append(f"the C peer was skipped: {error}")
        for round_ in range(1, args.rounds + 1):
            for key in wanted:
                if key == "idle" or "C" in ROWS[key][:2]:
                    if program is None:
                        continue
                if key == "idle":
                    if idle is None:  # once: the machine, not a round's comparison
                        print(f"the machine's own stalls: {args.duration:g} s of the idle loop", flush=True)
                        idle = idle_run(program, args.duration)
                    continue
                host, stand, realtime = ROWS[key]
                print(
                    f"round {round_}, {args.duration:g} s: {host} loop, {stand} stand, "
                    f"{'with' if realtime else 'without'} real-time priority",
                    flush=True,
                )
                run = one_run(key, experiment, gains, folder / f"round-{round_}", args.duration, program)
                run["round"] = round_
                runs.append(run)
    if args.json is not None:
        saved = {"machine": info, "runs": runs, "idle": idle, "duration": args.duration, "notes": notes}
        args.json.write_text(json.dumps(saved, indent=1, default=str))
    return finish(runs, idle, info, args.duration, notes, args)


def finish(runs: list[dict], idle: dict | None, info: dict, duration: float, notes: list[str], args) -> int:  # noqa: ANN001
    """Print the report (and write it into the README when asked)."""
    text = report(runs, idle, info, duration, notes)
    print(text)
    if args.update_readme:
        update_readme(text)
        print(f"\nwrote the real-time section of {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
