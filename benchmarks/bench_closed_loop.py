"""Speed benchmark: famsim's compiled sampled-data closed loop against python-control.

The targets (from the project's issue, "Speed"), after compilation, on this 2-core machine:

- **PAM qSMC**: the PAM linear plant (``pam-23mm-linear``) under qSMC on the square-like
  trajectory of seed table 7.1 (offset 11.8 mm, amplitude 5.4 mm, 5 s transitions, no rest,
  two cycles: 20 s), 1 kHz control, 10 kHz RK4, a 1 um encoder, LPF1 300 Hz and 300 Hz
  derivative filters: at most 30 ms.
- **HAM SMC**: the full-model HAM (``ham-a12-full``) under the HAM position SMC with the same
  full model as the controller's model, on the 0.25 Hz sine (16 mm offset, 5 mm amplitude,
  20 s), same rates and sensor, 100 Hz derivative filters (seed 7.2.2): at most 60 ms.

Each is reported beside python-control's ``input_output_response`` on the same closed loop
folded into one continuous ``NonlinearIOSystem``: the plant is famsim's compiled
``famsim.plant.rhs`` called from Python, the law is written out below as continuous-time
Python on the exact states (no sensors, no filters, no sampling), same gains, the reference
from ``Trajectory.evaluate``; solved by python-control's default (scipy ``solve_ivp`` RK45 at
scipy's default tolerances) over the same 20 s, output on a 1 ms grid.

What one run does:

1. famsim: ``simulate_closed_loop`` for each case; the first call (compilation into a fresh
   numba cache, or loading the cache with ``--use-cache``) is timed on its own, then
   ``--repeat`` calls, best and median. An extra row runs the issue's first qSMC gains.
2. where the time goes: the plant alone, ``simulate_open_loop`` replaying the closed-loop
   run's own command sequence (same ZOH, same RK4 steps), best and median.
3. a fresh process's first call (loads the on-disk cache).
4. peer: python-control, after a short warm-up run (compiles famsim's functions for the
   peer), ``--peer-repeat`` runs; the number of update-function calls and their cost.
5. agreement: max |contraction difference| famsim vs the peer on the 1 ms grid, for famsim
   as benchmarked (sampled at 1 kHz, encoder, filters) and for famsim with exact states and
   ideal sensors (still sampled and held at 1 kHz), which tells how much of the difference
   is the estimator.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_closed_loop.py``;
``--update-readme`` rewrites this benchmark's results section of ``benchmarks/README.md``;
``--famsim-src DIR`` imports famsim from ``DIR`` (a clean clone of a commit, say) instead of
the installed working tree. Not a test: pytest never collects it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

# the machine, revision, digest and timing helpers are the open-loop benchmark's
from bench_open_loop import (  # noqa: E402 (after the sys.path line that finds it)
    load_average,
    machine,
    max_difference,
    ms,
    s,
    source_digest,
    summary,
    timed,
    update_readme,
)

README = HERE / "README.md"
BEGIN_MARK = "<!-- closed-loop results:begin (written by bench_closed_loop.py --update-readme) -->"
END_MARK = "<!-- closed-loop results:end -->"

SAMPLE_PERIOD = 1e-3  # s, 1 kHz control
STEP = 1e-4  # s, 10 kHz RK4
OUTPUT_GRID = 1e-3  # s, the peer's output grid
PEER_VERSION = "0.10.2"
PEER_INSTALL = f"{sys.executable} -m pip install control=={PEER_VERSION}"

# ---- the gains (SI). Edit here; the README section says which were used. -------------------
# The issue's first qSMC gains complete the PAM run, but at 1 kHz with the filters the sampled
# loop chatters between the rails (most samples at +-10 V) and tracks to about 1.8 mm; a small
# grid search (lam 10-60, eta 5-80, phi 0.05-5, kp 0.0005-0.02) gave these, which do not
# saturate. The HAM gains come from a small grid search in lam 20-60, eta 5-50, phi 0.01-1,
# kp 0.2-1 (phi hardly matters there: |s| is mostly outside the boundary layer).
ISSUE_PAM_GAINS = {"lam": 25.0, "q": 1.0, "eta": 20.0, "phi": 0.05, "kp": 0.02}
PAM_GAINS = {"lam": 40.0, "q": 1.0, "eta": 50.0, "phi": 0.05, "kp": 0.001}
HAM_GAINS = {"lam": 60.0, "eta": 50.0, "phi": 0.1, "kp": 0.5}


@dataclass(frozen=True)
class Case:
    key: str
    preset: str
    law: str
    gains: dict
    trajectory_text: str
    make_trajectory: Callable
    position_cutoff: float
    derivative_cutoff: float
    target_s: float | None  # None: an extra row, no target
    note: str = ""

    def build(self, exact: bool = False):
        """``(plant, controller, trajectory, sensors)`` of this case; ``exact``: the
        controller reads the plant's true states and the sensors are ideal."""
        from famsim.config import load_plant
        from famsim.control import LAWS, Controller, Gains
        from famsim.signal import EstimatorSettings, SensorSettings

        plant = load_plant(self.preset)
        estimator = (
            EstimatorSettings(exact=True)
            if exact
            else EstimatorSettings(
                position_cutoff=self.position_cutoff, derivative_cutoff=self.derivative_cutoff
            )
        )
        model = plant if LAWS[self.law].model_based else None
        controller = Controller(self.law, Gains(**self.gains), SAMPLE_PERIOD, estimator, model=model)
        sensors = SensorSettings() if exact else SensorSettings(position_resolution=1e-6)
        return plant, controller, self.make_trajectory(), sensors


def _pam_trajectory():
    from famsim.trajectory import square_like

    return square_like(11.8e-3, 5.4e-3, 5.0, cycles=2)


def _ham_trajectory():
    from famsim.trajectory import sine

    return sine(16e-3, 5e-3, 0.25, 20.0)


PAM_TEXT = (
    "square-like, seed table 7.1: 11.8 mm offset, 5.4 mm amplitude, 5 s transitions, no rest, 2 cycles (20 s)"
)
HAM_TEXT = "sine 16 mm offset, 5 mm amplitude, 0.25 Hz, 20 s"
CASES = (
    Case("pam-qsmc", "pam-23mm-linear", "qsmc", PAM_GAINS, PAM_TEXT, _pam_trajectory, 300.0, 300.0, 0.030),
    Case("ham-smc", "ham-a12-full", "ham-smc", HAM_GAINS, HAM_TEXT, _ham_trajectory, 300.0, 100.0, 0.060),
    Case(
        "pam-qsmc-issue-gains",
        "pam-23mm-linear",
        "qsmc",
        ISSUE_PAM_GAINS,
        PAM_TEXT,
        _pam_trajectory,
        300.0,
        300.0,
        None,
        "the issue's first qSMC gains (extra row)",
    ),
)
TARGETS = [case for case in CASES if case.target_s is not None]


def famsim_revision() -> str:
    """The git commit of the famsim that is imported, whether its ``src/`` differs from it,
    and where it comes from when that is not this checkout's ``src/``."""
    import famsim

    src = Path(famsim.__file__).resolve().parent.parent
    where = "" if src == (HERE.parent / "src").resolve() else f", imported from `{src}`"

    def git(*arguments: str) -> str:
        return subprocess.run(
            ["git", "-C", str(src), *arguments], capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--", ".")
    except (OSError, subprocess.CalledProcessError):
        return f"unknown (not a git checkout){where}"
    return commit + (" with uncommitted changes in src/" if dirty else " (src/ clean)") + where


def gains_text(gains: dict) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in gains.items())


def tracking(time: np.ndarray, contraction: np.ndarray, trajectory) -> tuple[float, float]:
    """(max |e|, RMS e) [m] against the trajectory at the given times."""
    error = np.asarray(contraction) - trajectory.evaluate(np.asarray(time)).position
    return float(np.max(np.abs(error))), float(np.sqrt(np.mean(error**2)))


# --------------------------------------------------------------------------- famsim


def bench_famsim(case: Case, repeat: int) -> dict:
    from famsim.closed_loop import simulate_closed_loop

    plant, controller, trajectory, sensors = case.build()

    def call():
        return simulate_closed_loop(plant, controller, trajectory, sensors=sensors, dt=STEP)

    first, result = timed(call)
    times = []
    for _ in range(repeat):
        elapsed, result = timed(call)
        times.append(elapsed)
    peak, rms = tracking(result.time, result.contraction, trajectory)
    saturated = float(np.mean(np.abs(result.command) >= controller.gains.max_command * (1 - 1e-9)))
    return {
        "case": case.key,
        "first_call_s": first,
        **summary(times),
        "repeat": repeat,
        "status": result.status.name,
        "ok": bool(result.ok),
        "message": result.message,
        "samples": int(result.time.size),
        "max_abs_error_m": peak,
        "rms_error_m": rms,
        "saturated_fraction": saturated,
        "_result": result,
    }


def bench_plant_only(case: Case, result, repeat: int) -> dict:
    """The plant alone: ``simulate_open_loop`` replaying the closed-loop run's commands."""
    from famsim.closed_loop import resting_state
    from famsim.simulate import simulate_open_loop

    plant, _, trajectory, _ = case.build()
    vector = plant.compiled()
    z0 = resting_state(vector, trajectory.initial_position)
    commands = np.ascontiguousarray(result.command[:-1])  # the last row is the final sample, no step after it

    def call():
        return simulate_open_loop(vector, z0, commands, SAMPLE_PERIOD, STEP, record_period=SAMPLE_PERIOD)

    first, replay = timed(call)
    times = []
    for _ in range(repeat):
        elapsed, replay = timed(call)
        times.append(elapsed)
    count = min(replay.contraction.size, result.contraction.size)
    same = float(np.max(np.abs(replay.contraction[:count] - result.contraction[:count])))
    return {
        "case": case.key,
        "first_call_s": first,
        **summary(times),
        "repeat": repeat,
        "status": replay.status.name,
        "replay_difference_m": same,
    }


def exact_state_run(case: Case):
    """famsim with exact states and ideal sensors (untimed): what is left of the difference
    to the continuous peer is sampling and holding at 1 kHz."""
    from famsim.closed_loop import simulate_closed_loop

    plant, controller, trajectory, sensors = case.build(exact=True)
    return simulate_closed_loop(plant, controller, trajectory, sensors=sensors, dt=STEP)


def cache_load_main(args: argparse.Namespace) -> None:
    """The subprocess: the first call of each target case in a fresh process."""
    from famsim.closed_loop import simulate_closed_loop

    def first_two(case: Case) -> tuple[float, float]:
        plant, controller, trajectory, sensors = case.build()

        def call():
            return simulate_closed_loop(plant, controller, trajectory, sensors=sensors, dt=STEP)

        return timed(call)[0], timed(call)[0]

    records = []
    for case in TARGETS:
        first, second = first_two(case)
        records.append({"case": case.key, "first_call_s": first, "second_call_s": second})
    print("\n" + json.dumps({"records": records, "source_digest": source_digest()}))


# --------------------------------------------------------------------------- python-control peer


def peer_available() -> tuple[bool, str]:
    try:
        import control
    except ImportError:
        return False, (
            "python-control is not installed in this environment, so the peer is skipped; "
            f"install it with `{PEER_INSTALL}` (`make bench` does)"
        )
    if control.__version__ != PEER_VERSION:
        return (
            True,
            f"python-control {control.__version__} is installed; the recorded numbers used {PEER_VERSION}",
        )
    return True, ""


def peer_system(case: Case):
    """``(system, x0, counter, trajectory)``: the closed loop as one continuous
    ``NonlinearIOSystem`` with the states ``(x, xd, P, int e)`` and the output ``x``.

    The law, continuous and on the exact states (``a`` is the plant's own acceleration at
    the state, which does not depend on the command), with ``Lq = lam^q`` and ``e = x - x_D``:

        s    = edd + 3 Lq ed + 3 Lq^2 e + Lq^3 int(e)
        core = xddd_D - 3 Lq edd - 3 Lq^2 ed - Lq^3 e - eta |s| sat(s / phi)
        qSMC:      u = kp core
        (HAM) SMC: u = kp (core - f) / g, with (f, g) the controller's model's affine form at
                   the state, on the filling side unless that asks for venting (as famsim)

    then ``u`` clipped to +-max_command; ``d int(e)/dt = e`` except while ``u`` sits at a
    limit and ``e`` would drive it further in (famsim's conditional integration).
    """
    import control
    from famsim import plant as plant_model
    from famsim.closed_loop import resting_state
    from famsim.rigs import slider

    plant, controller, trajectory, _ = case.build()
    p = plant.compiled()
    p_model = controller.model_tree(p)
    gains = controller.gains
    rate = gains.lam**gains.q
    eta, phi, kp, limit = gains.eta, gains.phi, gains.kp, gains.max_command
    model_based = controller.law in ("smc", "ham-smc")
    rhs, acceleration, affine_form = slider.rhs, plant_model.acceleration, plant_model.affine_form
    evaluate = trajectory.evaluate
    counter = [0]

    def law(t: float, x: float, v: float, pressure: float, integral: float) -> tuple[float, float]:
        r = evaluate(t)
        desired, desired_velocity, desired_accel, desired_jerk = (
            r.position[0],
            r.velocity[0],
            r.acceleration[0],
            r.jerk[0],
        )
        accel = acceleration(t, x, v, pressure, p)
        e, ed, edd = x - desired, v - desired_velocity, accel - desired_accel
        surface = edd + 3 * rate * ed + 3 * rate**2 * e + rate**3 * integral
        core = (
            desired_jerk
            - 3 * rate * edd
            - 3 * rate**2 * ed
            - rate**3 * e
            - eta * abs(surface) * min(1.0, max(-1.0, surface / phi))
        )
        if model_based:
            f, g = affine_form(t, x, v, accel, pressure, 1.0, p_model)
            demand = core - f
            if demand < 0.0:
                f, g = affine_form(t, x, v, accel, pressure, -1.0, p_model)
                demand = core - f
            u = math.copysign(1e30, demand) if (g <= 0.0 or not math.isfinite(g)) else kp * demand / g
        else:
            u = kp * core
        u = min(limit, max(-limit, u)) if math.isfinite(u) else 0.0
        return u, e

    def update(t, z, _u, _params):
        counter[0] += 1
        u, e = law(t, z[0], z[1], z[2], z[3])
        # the presets' valve has no lag: the slider's valve state is the command itself
        zdot = rhs(t, np.array([z[0], z[1], z[2], u]), u, p)
        integral_rate = 0.0 if (abs(u) >= limit and e * u < 0.0) else e
        return np.array([zdot[0], zdot[1], zdot[2], integral_rate])

    def output(_t, z, _u, _params):
        return z[0:1]

    system = control.NonlinearIOSystem(
        update, output, states=4, inputs=0, outputs=1, name=f"famsim {case.key}"
    )
    x0 = np.append(resting_state(p, trajectory.initial_position)[:3], 0.0)  # (x, xd, P, int(e))
    return system, x0, counter, trajectory, update


def peer_grid(duration: float) -> np.ndarray:
    return np.arange(0.0, duration + 1e-3 * OUTPUT_GRID, OUTPUT_GRID)


def bench_peer(case: Case, repeat: int, duration: float) -> dict:
    import control

    system, x0, counter, trajectory, update = peer_system(case)
    warmup, _ = timed(lambda: control.input_output_response(system, peer_grid(0.01), 0.0, x0))
    grid = peer_grid(duration)
    times, calls = [], 0
    for _ in range(repeat):
        counter[0] = 0
        elapsed, response = timed(lambda: control.input_output_response(system, grid, 0.0, x0))
        times.append(elapsed)
        calls = counter[0]
    states = np.asarray(response.states)
    picks = np.linspace(0, states.shape[1] - 1, 200).astype(int)
    samples = [(float(response.time[k]), np.ascontiguousarray(states[:, k])) for k in picks]
    rounds = 25

    def loop():
        for _ in range(rounds):
            for t, z in samples:
                update(t, z, None, None)

    cost, _ = timed(loop)
    per_call = cost / (rounds * len(samples))
    contraction = np.asarray(response.outputs).ravel()
    peak, rms = tracking(response.time, contraction, trajectory)
    return {
        "case": case.key,
        "warmup_s": warmup,
        **summary(times),
        "repeat": repeat,
        "success": bool(getattr(response, "success", True)),
        "update_calls": calls,
        "update_call_s": per_call,
        "max_abs_error_m": peak,
        "rms_error_m": rms,
        "time": np.asarray(response.time).tolist(),
        "contraction": contraction.tolist(),
    }


# --------------------------------------------------------------------------- report


def verdict(case: Case, row: dict) -> str:
    if not row["ok"]:
        return f"**not judged** (run {row['status'].lower()})"
    return "**met**" if row["median_s"] <= case.target_s else "**not met**"


def report(
    info: dict,
    rows: dict,
    plant_only: dict,
    cache_load: dict | None,
    peers: dict,
    agreement: dict,
    fresh_cache: bool,
    command: str,
    peer_note: str,
) -> str:
    lines = []
    add = lines.append
    add(f"Run of `{command}` on {info['date']}.")
    add("")
    add(
        f"Machine: {info['nproc']} CPUs (`nproc`), {info['cpu']} (`/proc/cpuinfo` model name), {info['platform']}; "
        f"Python {info['python']}, numpy {info['numpy']}, numba {info['numba']}, scipy {info['scipy']}, "
        f"python-control {info['control']}."
    )
    add(
        f"famsim: commit {info['revision']}, source digest {info['digest_start']}. "
        f"Load average (1, 5, 15 min) at the start {info['load_start']}, at the end {info['load_end']}."
    )
    if info["digests_seen"] != [info["digest_start"]]:
        add("")
        add(
            f"**Warning: famsim's source changed during this run** (digests seen: {', '.join(info['digests_seen'])}); "
            f"the rows may mix versions of the code and a subprocess may have recompiled. Run it again."
        )
    if peer_note:
        add("")
        add(f"**{peer_note}.**")
    add("")
    add(
        f"Every run: 20 s, control every {SAMPLE_PERIOD * 1e3:g} ms, RK4 every {STEP * 1e3:g} ms; famsim with a "
        "1 um encoder (`SensorSettings(position_resolution=1e-6)`) and the estimator "
        "`EstimatorSettings(position_cutoff=300, derivative_cutoff=...)` (third-order Butterworth filters)."
    )
    add("")
    add("| case | plant | law, gains (SI) | derivative filter [Hz] | trajectory |")
    add("|---|---|---|---:|---|")
    for case in CASES:
        add(
            f"| {case.key} | `{case.preset}` | {case.law}: {gains_text(case.gains)} | {case.derivative_cutoff:g} | "
            f"{case.trajectory_text} |"
        )
    add("")
    add("**Targets** (median after compilation):")
    add("")
    add(
        "| case | target [ms] | famsim median [ms] | best [ms] | runs | verdict | median / target | status | "
        "max abs e [mm] | RMS e [mm] | samples at +-u_max | python-control median [s] | python-control / famsim |"
    )
    add("|---|---:|---:|---:|---:|---|---:|---|---:|---:|---:|---:|---:|")
    for case in CASES:
        row = rows[case.key]
        peer = peers.get(case.key)
        target = f"{case.target_s * 1e3:g}" if case.target_s else "-"
        judged = verdict(case, row) if case.target_s else "(extra row)"
        over = f"{row['median_s'] / case.target_s:.2f}" if case.target_s else "-"
        peer_median = s(peer["median_s"]) if peer else "skipped"
        ratio = f"{peer['median_s'] / row['median_s']:.0f}x" if peer else "-"
        add(
            f"| {case.key} | {target} | {ms(row['median_s'])} | {ms(row['best_s'])} | {row['repeat']} | {judged} | "
            f"{over} | {row['status'].lower()} | {row['max_abs_error_m'] * 1e3:.3f} | {row['rms_error_m'] * 1e3:.3f} | "
            f"{row['saturated_fraction']:.0%} | {peer_median} | {ratio} |"
        )
    add("")
    kind = (
        "compiles into an empty numba cache"
        if fresh_cache
        else "uses famsim's ordinary on-disk cache, which may be warm"
    )
    firsts = ", ".join(f"{key} {s(row['first_call_s'])} s" for key, row in rows.items())
    add(
        f"famsim's first calls, in the order run: {firsts}. The first {kind}; the cases share one compiled "
        "runner (the law is a number, the parameters a tuple of floats), so the later first calls are warm."
    )
    if cache_load is not None:
        add(
            "A fresh process loading that cache from disk: "
            + ", ".join(
                f"{r['case']} first call {s(r['first_call_s'])} s, second {ms(r['second_call_s'])} ms"
                for r in cache_load["records"]
            )
            + "."
        )
    add("")
    add(
        "**Where famsim's time goes**: the plant alone is `simulate_open_loop` replaying the closed-loop run's own "
        "command sequence (the same held commands and RK4 steps; the replay's contraction matches the closed loop's "
        "to the last column); the rest is the controller, sensors, estimator, reference and runner."
    )
    add("")
    add(
        "| case | closed loop median [ms] | plant alone median [ms] | plant alone first call [s] | rest [ms] | "
        "plant share | plant alone / target | replay vs closed loop [m] |"
    )
    add("|---|---:|---:|---:|---:|---:|---:|---:|")
    for case in TARGETS:
        row, plant = rows[case.key], plant_only[case.key]
        add(
            f"| {case.key} | {ms(row['median_s'])} | {ms(plant['median_s'])} | {s(plant['first_call_s'])} | "
            f"{ms(row['median_s'] - plant['median_s'])} | {plant['median_s'] / row['median_s']:.0%} | "
            f"{plant['median_s'] / case.target_s:.2f} | {plant['replay_difference_m']:.1e} |"
        )
    add("")
    if peers:
        add(
            "**python-control** `input_output_response` (its default: scipy `solve_ivp` RK45, rtol 1e-3, atol 1e-6), "
            "the closed loop folded into one continuous `NonlinearIOSystem` (states x, xd, P, int e): famsim's compiled "
            "`famsim.plant.rhs` and `acceleration` (and `affine_form` for the SMC) called from Python, the law in "
            "continuous-time Python on the exact states, the reference from `Trajectory.evaluate`; the same 20 s, "
            "`T = np.arange(0, 20.001, 1e-3)`:"
        )
        add("")
        add(
            "| case | best [s] | median [s] | runs | success | update calls | update call [us] | update share | "
            "warm-up [s] | max abs e [mm] | RMS e [mm] |"
        )
        add("|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|")
        for key, peer in peers.items():
            share = peer["update_calls"] * peer["update_call_s"] / peer["median_s"]
            add(
                f"| {key} | {s(peer['best_s'])} | {s(peer['median_s'])} | {peer['repeat']} | {peer['success']} | "
                f"{peer['update_calls']} | {peer['update_call_s'] * 1e6:.1f} | {share:.0%} | {s(peer['warmup_s'])} | "
                f"{peer['max_abs_error_m'] * 1e3:.3f} | {peer['rms_error_m'] * 1e3:.3f} |"
            )
        add("")
        add(
            "update calls: evaluations of the update function in one run; update call: its cost from Python, over "
            "states of the run (the Python law, `Trajectory.evaluate` and famsim's compiled functions); update share: "
            "calls x cost / median, the rest being `solve_ivp`'s and python-control's own overhead. warm-up: a 10 ms "
            "run first, which compiles famsim's functions for the peer's argument types."
        )
        add("")
        add(
            "**Agreement**: max |contraction difference| between famsim and the peer on the common 1 ms grid. They are "
            "not the same system and should differ somewhat: famsim samples at 1 kHz, holds each command for 1 ms and "
            "(as benchmarked) reads a quantizing encoder through filters, while the peer's law is continuous on the "
            "exact states. The second column runs famsim with exact states and ideal sensors (untimed), which "
            "leaves only the sampling and hold."
        )
        add("")
        add(
            "| case | famsim as benchmarked vs peer [m] | at t [s] | famsim exact states, ideal sensors vs peer [m] | "
            "samples |"
        )
        add("|---|---:|---:|---:|---:|")
        for key, values in agreement.items():
            add(
                f"| {key} | {values['benchmarked_m']:.2e} | {values['at_s']:.3f} | {values['exact_m']:.2e} | "
                f"{values['samples']} |"
            )
    return "\n".join(lines)


# --------------------------------------------------------------------------- main


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=20, help="timed famsim runs per case (default 20)")
    parser.add_argument(
        "--peer-repeat",
        type=int,
        default=2,
        help="timed python-control runs per target case (default 2; the extra row runs once)",
    )
    parser.add_argument("--no-peer", action="store_true", help="skip python-control")
    parser.add_argument(
        "--use-cache",
        action="store_true",
        help="use famsim's ordinary numba cache instead of a fresh temporary one",
    )
    parser.add_argument(
        "--famsim-src",
        type=Path,
        help="import famsim from this src/ folder (e.g. a clean clone of a commit) "
        "instead of the installed one",
    )
    parser.add_argument("--json", type=Path, help="also write the measurements to this JSON file")
    parser.add_argument(
        "--update-readme",
        action="store_true",
        help=f"rewrite this benchmark's results section of {README.relative_to(HERE.parent)}",
    )
    parser.add_argument("--cache-load", action="store_true", help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def subprocess_json(arguments: list[str], env: dict[str, str]) -> dict:
    completed = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *arguments],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if completed.returncode != 0:
        sys.stderr.write(completed.stderr)
        raise SystemExit(f"subprocess {' '.join(arguments)} failed with status {completed.returncode}")
    return json.loads(completed.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    args = parse(argv)
    if args.famsim_src is not None:
        source = str(args.famsim_src.resolve())
        if not (args.famsim_src / "famsim" / "__init__.py").is_file():
            raise SystemExit(f"--famsim-src {args.famsim_src}: no famsim package there")
        sys.path.insert(0, source)  # before famsim is imported; the subprocess inherits it below
        os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [source, os.environ.get("PYTHONPATH")]))
    if args.cache_load:
        return cache_load_main(args)

    command = " ".join(["benchmarks/bench_closed_loop.py", *(sys.argv[1:] if argv is None else argv)])
    cache = None
    if not args.use_cache:
        cache = tempfile.mkdtemp(prefix="famsim-bench-cache-")
        os.environ["FAMSIM_CACHE_DIR"] = cache  # before famsim is imported
    os.environ.pop("FAMSIM_NOJIT", None)
    try:
        import famsim._jit

        if not famsim._jit.JIT_ENABLED:
            raise SystemExit("famsim's jit is disabled in this process; unset FAMSIM_NOJIT")
        have_peer, peer_note = (
            (False, "python-control skipped (--no-peer)") if args.no_peer else peer_available()
        )
        if peer_note:
            print(peer_note, flush=True)
        info = machine()
        info["revision"] = famsim_revision()
        if have_peer:
            import control

            info["control"] = control.__version__
        else:
            info["control"] = "not installed" if not args.no_peer else "not run"
        info["digest_start"] = source_digest()
        digests = [info["digest_start"]]
        print(
            f"famsim closed-loop benchmark, {info['date']}, {info['nproc']} CPUs, {info['cpu']}", flush=True
        )

        rows = {}
        for case in CASES:
            print(f"  famsim {case.key} ...", end="", flush=True)
            rows[case.key] = bench_famsim(case, args.repeat)
            row = rows[case.key]
            print(
                f" first {s(row['first_call_s'])} s, best {ms(row['best_s'])} ms, median {ms(row['median_s'])} ms, "
                f"{row['status'].lower()}, max|e| {row['max_abs_error_m'] * 1e3:.3f} mm",
                flush=True,
            )

        plant_only = {}
        for case in TARGETS:
            print(f"  plant alone (open-loop replay) {case.key} ...", end="", flush=True)
            plant_only[case.key] = bench_plant_only(case, rows[case.key]["_result"], args.repeat)
            print(f" median {ms(plant_only[case.key]['median_s'])} ms", flush=True)

        print("  famsim, first calls in a new process (on-disk cache) ...", end="", flush=True)
        cache_load = subprocess_json(["--cache-load"], dict(os.environ))
        digests.append(cache_load["source_digest"])
        print(
            " " + ", ".join(f"{r['case']} {s(r['first_call_s'])} s" for r in cache_load["records"]),
            flush=True,
        )

        peers, agreement = {}, {}
        if have_peer:
            for case in CASES:
                repeat = args.peer_repeat if case.target_s is not None else 1
                print(f"  python-control {case.key} ({repeat} run(s)) ...", end="", flush=True)
                peer = bench_peer(case, repeat, 20.0)
                peers[case.key] = peer
                result = rows[case.key]["_result"]
                exact = exact_state_run(case)
                worst, at, count = max_difference(
                    result.time, result.contraction, peer["time"], peer["contraction"]
                )
                exact_worst, _, _ = max_difference(
                    exact.time, exact.contraction, peer["time"], peer["contraction"]
                )
                agreement[case.key] = {
                    "benchmarked_m": worst,
                    "at_s": at,
                    "samples": count,
                    "exact_m": exact_worst,
                }
                print(
                    f" warm-up {s(peer['warmup_s'])} s, median {s(peer['median_s'])} s, "
                    f"{peer['update_calls']} update calls, max |famsim - peer| {worst:.2e} m",
                    flush=True,
                )

        digests.append(source_digest())
        info["digests_seen"] = list(dict.fromkeys(digests))
        info["load_end"] = load_average()
        text = report(
            info, rows, plant_only, cache_load, peers, agreement, cache is not None, command, peer_note
        )
        print()
        print(text)
        if args.json:
            args.json.write_text(
                json.dumps(
                    {
                        "machine": info,
                        "gains": {case.key: case.gains for case in CASES},
                        "famsim": [
                            {k: v for k, v in r.items() if not k.startswith("_")} for r in rows.values()
                        ],
                        "plant_only": list(plant_only.values()),
                        "cache_load": cache_load,
                        "python_control": list(peers.values()),
                        "agreement": agreement,
                    },
                    indent=1,
                ),
                encoding="utf-8",
            )
        if args.update_readme:
            update_readme(text, BEGIN_MARK, END_MARK)
            print(f"\nwrote the closed-loop results section of {README}")
    finally:
        if cache is not None:
            shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    main()
