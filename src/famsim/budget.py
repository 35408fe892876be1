"""What a whole command will cost, checked before it starts: integrator steps and memory.

:func:`famsim.preflight.check_run_size` judges one run; a command makes many (a tuning of 60
evaluations, a sweep of 100,000 runs, a fit's hundreds of simulations of a recorded run).
Here each entry point's work is estimated from its inputs alone (arithmetic, nothing runs)
and refused past a limit, in one line naming the estimate, the limit and the fixes:

- **work**: every integrator step of every run the command makes, at most
  :data:`DEFAULT_MAX_STEPS` (about :func:`step_seconds` each; the limit is some 50 minutes
  of one core). A user who means it lifts the limit with the environment variable
  ``FAMSIM_MAX_STEPS`` (a number of steps, ``FAMSIM_MAX_STEPS=1e11``);
- **memory**: what a command keeps at once, as samples x columns x 8 bytes, at most
  :data:`famsim.preflight.MEMORY_SHARE` of the machine's memory, or ``FAMSIM_MAX_MEMORY``
  bytes (``FAMSIM_MAX_MEMORY=16e9``).

A command expected to take more than :data:`famsim.preflight.SLOW_RUN_SECONDS` gets a
warning with its estimate (long runs also show progress on standard error).
"""

from __future__ import annotations

import math
import os

from famsim.config import ConfigError
from famsim.preflight import (
    MEMORY_SHARE,
    SECONDS_PER_STAGE,
    SLOW_RUN_SECONDS,
    _duration,
    _size,
    machine_memory,
)

DEFAULT_MAX_STEPS = 5e9
"""Integrator steps one command may take without ``FAMSIM_MAX_STEPS`` (about 50 min of one core)."""
STEPS_VARIABLE = "FAMSIM_MAX_STEPS"
MEMORY_VARIABLE = "FAMSIM_MAX_MEMORY"
BYTES_PER_VALUE = 8


class BudgetError(ConfigError):
    """A command that would take more work or memory than the limit (exit status 2)."""


def _limit(variable: str, default: float) -> float:
    text = os.environ.get(variable)
    if text is None or not text.strip():
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise BudgetError(f"{variable} ({text!r}) must be a positive number, e.g. {variable}=1e10")
    return value


def max_steps() -> float:
    """Integrator steps a command may take (``FAMSIM_MAX_STEPS``, else :data:`DEFAULT_MAX_STEPS`)."""
    return _limit(STEPS_VARIABLE, DEFAULT_MAX_STEPS)


def max_memory() -> float:
    """[B] what a command may keep at once (``FAMSIM_MAX_MEMORY``, else a share of the machine's)."""
    return _limit(MEMORY_VARIABLE, MEMORY_SHARE * machine_memory())


def step_seconds(stages: int = 4) -> float:
    """[s] estimated time of one integrator step of ``stages`` right-hand-side evaluations."""
    return stages * SECONDS_PER_STAGE


def check_work(steps: float, what: str, stages: int = 4) -> list[str]:
    """Refuse ``steps`` integrator steps over the limit; warn when slow. ``what`` names the
    command and its inputs for the message (``"famsim run e.toml"``)."""
    if not math.isfinite(steps) or steps < 0:
        raise BudgetError(f"{what}: the work cannot be estimated (got {steps!r} steps); check the durations")
    limit = max_steps()
    seconds = steps * step_seconds(stages)
    if steps > limit:
        raise BudgetError(
            f"{what}: about {steps:.3g} integrator steps (about {_duration(seconds)} of one core), over the "
            f"limit of {limit:.3g}; shorten the runs, raise the integrator step or run fewer, or lift the "
            f"limit knowingly with {STEPS_VARIABLE}={_round_up(steps)}"
        )
    if seconds > SLOW_RUN_SECONDS:
        return [f"{what}: about {steps:.3g} integrator steps, expected to take about {_duration(seconds)}"]
    return []


def check_memory(samples: float, columns: int, what: str) -> None:
    """Refuse keeping ``samples`` rows of ``columns`` numbers (8 bytes each) over the limit."""
    need = samples * columns * BYTES_PER_VALUE
    limit = max_memory()
    if not math.isfinite(need) or need > limit:
        raise BudgetError(
            f"{what}: {samples:.3g} samples x {columns} columns x 8 bytes is about {_size(need)}, over the "
            f"limit of {_size(limit)}; keep fewer samples (shorter, or sampled less often), or lift the "
            f"limit knowingly with {MEMORY_VARIABLE}={_round_up(need)}"
        )


def check_file_size(path: str, size: int, bytes_per_value: float, what: str) -> None:
    """Refuse reading a file whose numbers would need more than the memory limit in memory
    (``bytes_per_value``: what one value costs as read, text and parsed)."""
    need = size * bytes_per_value
    limit = max_memory()
    if need > limit:
        raise BudgetError(
            f"{path}: {_size(size)} would need about {_size(need)} in memory to read, over the limit of "
            f"{_size(limit)} ({what}); split or resample the file, or lift the limit knowingly with "
            f"{MEMORY_VARIABLE}={_round_up(need)}"
        )


def _round_up(value: float) -> str:
    """A limit a little above ``value`` (two significant digits), as a user would type it."""
    if value <= 0 or not math.isfinite(value):
        return "1e12"
    exponent = math.floor(math.log10(value)) - 1
    return f"{math.ceil(value / 10**exponent) * 10**exponent:.2g}"


# ---- estimates of each entry point's work ----------------------------------------------------


def trajectory_steps(duration: float, integrator_step: float) -> float:
    return duration / integrator_step


def experiment_steps(spec) -> float:  # noqa: ANN001 - famsim.experiments.spec.ExperimentSpec
    """Integrator steps of ``famsim run`` on an experiment: every law's tuning (its evaluations
    on the ``tune_on`` trajectory, and the check of each kept set on the others, taken as one
    more run of each per ten evaluations) and the runs with the seed's and the tuned gains."""
    dt = spec.integrator_step
    steps = {t.name: trajectory_steps(t.trajectory.duration, dt) for t in spec.trajectories}
    tune_on = steps.get(spec.tune_on, max(steps.values(), default=0.0))
    others = sum(value for name, value in steps.items() if name != spec.tune_on)
    total = 0.0
    for law in spec.laws:
        total += law.tuning_evaluations * (tune_on + others / 10.0)
        total += (2 if law.seed_gains is not None else 1) * sum(steps.values())
    return total


def sweep_steps(spec) -> float:  # noqa: ANN001 - famsim.sweep.spec.SweepSpec
    """Integrator steps of a sweep: every run, the tuning when its gains are tuned, and the
    replay of each law's worst run for the figure."""
    run = trajectory_steps(spec.trajectory.trajectory.duration, spec.experiment.integrator_step)
    total = spec.run_count * run + len(spec.laws) * run
    if spec.gain_source == "tuned":
        total += experiment_steps(spec.experiment)
    return total


def joint_steps(spec) -> float:  # noqa: ANN001 - famsim.experiments.joint.JointExperimentSpec
    """Integrator steps of a joint experiment: each law on each trajectory at each pressure sum."""
    per_case = sum(trajectory_steps(t.trajectory.duration, spec.integrator_step) for t in spec.trajectories)
    return len(spec.laws) * len(spec.pressure_sums) * per_case


def recorded_run_steps(runs, max_step: float) -> float:  # noqa: ANN001 - famsim.data.DynamicData
    """Integrator steps of simulating each recorded run once (the command held a sample
    period, in whole steps of at most ``max_step``)."""
    total = 0.0
    for run in runs:
        per_sample = max(1.0, math.ceil(run.sample_period / max_step - 1e-9))
        total += run.time.shape[0] * per_sample
    return total


def fit_evaluations(unknowns: int) -> int:
    """Simulations a dynamic fit makes, typically: two least-squares passes of some twenty
    iterations, each with a finite-difference Jacobian of ``unknowns`` more (an estimate; a
    fit that does not converge may take more)."""
    return 2 * 20 * (unknowns + 1)
