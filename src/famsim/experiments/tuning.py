"""Gain tuning that the code runs: the seed's procedure (6.1.4) automated.

The seed tunes by hand, one gain at a time in a fixed order (lam, then eta, then phi, then
Kp), raising each while the tracking improves and repeating the round. :func:`tune` does
that as a coordinate search in log space: for each free gain in the given order it tries
the gain times and divided by a factor, keeps a change that lowers the objective and keeps
going in that direction while it helps; a round that changes nothing shrinks the factor.
The two trial runs of each step run in parallel (the compiled runner releases the GIL).

The objective is the RMS tracking error on one trajectory, as the seed tuned on one and
judged on all; a run that fails scores infinity. Gains are never fitted to the seed's
reported errors.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Sequence

from famsim.control.controller import Gains


@dataclass
class TuningResult:
    """The tuned ``gains``, their ``objective`` value, the number of ``evaluations`` and the
    accepted steps as ``(gain name, new value, objective)``."""

    gains: Gains
    objective: float
    evaluations: int
    history: list[tuple[str, float, float]] = field(default_factory=list)


def tune(
    objective: Callable[[Gains], float],
    start: Gains,
    free: Sequence[str],
    *,
    factor: float = 2.0,
    smallest_factor: float = 1.1,
    max_evaluations: int = 60,
    workers: int = 2,
    on_evaluation: Callable[[int], None] | None = None,
) -> TuningResult:
    """Coordinate search over the ``free`` gains (positive, searched in log space).

    Parameters
    ----------
    objective : gains -> score to minimize (``math.inf`` for a failed run)
    start : the starting gains; every free gain must be positive
    free : names of :class:`Gains` fields to tune, in the order the seed tunes them
    factor : first multiplicative step; halved in log space after a round without progress
    smallest_factor : stop when the step is below it
    max_evaluations : stop after this many runs
    """
    for name in free:
        value = getattr(start, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"tuning needs a positive starting value for gain {name!r} (got {value!r})")
    evaluations = 0

    def score(candidates: list[Gains]) -> list[float]:
        nonlocal evaluations
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            values = list(pool.map(_safe(objective), candidates))
        evaluations += len(candidates)
        if on_evaluation is not None:
            on_evaluation(evaluations)
        return values

    best = start
    best_score = score([start])[0]
    history: list[tuple[str, float, float]] = [("start", math.nan, best_score)]
    while factor >= smallest_factor and evaluations + 2 <= max_evaluations:
        improved = False
        for name in free:
            if evaluations + 2 > max_evaluations:  # a step costs two runs
                break
            value = getattr(best, name)
            up, down = best.replace(**{name: value * factor}), best.replace(**{name: value / factor})
            up_score, down_score = score([up, down])
            direction = factor if up_score <= down_score else 1.0 / factor
            trial_score = min(up_score, down_score)
            while trial_score < best_score:
                best = best.replace(**{name: getattr(best, name) * direction})
                best_score = trial_score
                history.append((name, getattr(best, name), best_score))
                improved = True
                if evaluations + 1 > max_evaluations:
                    break
                trial_score = score([best.replace(**{name: getattr(best, name) * direction})])[0]
        if not improved:
            factor = math.sqrt(factor)
    return TuningResult(best, best_score, evaluations, history)


def _safe(objective: Callable[[Gains], float]) -> Callable[[Gains], float]:
    def run(gains: Gains) -> float:
        try:
            value = float(objective(gains))
        except ValueError:  # gains the law refuses
            return math.inf
        return value if math.isfinite(value) else math.inf

    return run
