"""Gain tuning that the code runs: the seed's procedure (6.1.4) automated, with limits on
what the command may do.

The seed tunes by hand, one gain at a time in a fixed order (lam, then eta, then phi, then
Kp), raising each while the tracking improves and repeating the round. :func:`tune` does
that as a coordinate search in log space: for each free gain in the given order it tries
the gain times and divided by a factor, keeps a change that lowers the objective and keeps
going in that direction while it helps; a round that changes nothing shrinks the factor.
The two trial runs of each step run in parallel (the compiled runner releases the GIL).
A caller that can run several sets at once (in lanes, :mod:`famsim.lanes`) gives
``evaluate_many``, a batch objective: every group of sets the search knows together (the
global stage's, a step's pair, a walk's two steps ahead) goes to it in one call.

**The rule** (what a real valve survives). A gain set is judged first by whether its command
stays within :class:`CommandLimits`: at most 5 % of samples at the command limit; at most 10
valve reversals a second, a reversal being the valve's spool (the command through a
first-order lag at the valve bandwidth) crossing the valve's dead band of +-5 % of the limit
from one side to the other; and an RMS above the valve bandwidth of at most 5 % of the limit
(:mod:`famsim.metrics`). Dither inside the dead band, a well-tuned law's answer to sensor
noise at rest, never switches the valve from fill to vent and is allowed; a limit cycle
across it is not, whether or not it reaches the limit. Then by its RMS tracking error. A
set over a limit is *rejected*: it is never the result, whatever its error; the result is
the set with the lowest RMS error among those within the limits on the tuning trajectory
and on every other trajectory given to ``verify`` (checked before a set becomes the best so
far). A run that fails scores worst of all. Gains are never fitted to the seed's reported
errors.

**The search.** Every move follows the penalised error, RMS times ``1 + PENALTY * excess``
over the limits, so that the search may cross a set over them on its way to a better
basin; a move must lower it by :data:`MIN_GAIN` at least (a gain without effect is not
walked for ever). The walk along one gain runs two steps ahead at once (the two cores);
after a round that moved, a pattern move (Hooke and Jeeves) tries all the round's changes
together, once and twice again, so that the search follows a valley along a product of
gains. The first origin of the search is the best set within the limits of the global
stage.

**Not a local accident.** Before the coordinate search a global stage tries ``starts``
gain sets drawn as a Latin hypercube in log space within ``spread`` times and divided by
the file's start (seeded, so the same file tunes the same way); the coordinate search then
runs from the ``restarts`` best of them, each with an equal share of the remaining budget.
Every evaluation, and why each rejected one was rejected, is in :attr:`TuningResult.history`.

**Runs stopped early** (``abandon``, which :func:`famsim.experiments.run.run_experiment`
turns on). Most of the search's runs lose (one of a step's pair, the walk's run ahead, the
pattern's). A run's mean square error only grows as the run goes on (the trapezoid of
``e^2`` so far, over the whole duration, bounds it from below), so a run whose bound has
passed both the error it must beat to move the search and the record's is stopped there:
it could not have changed anything. The tuned gains, the evaluations and every decision are
the same as without it, bit for bit (the argument is in :func:`tune`); the history labels
such runs ``abandoned``, with the time they stopped at and their RMS error as a lower bound
(and a step's pair that both lose, one abandoned, may be listed in the other order).
Likewise ``verify_in_stages`` lets the check on the other trajectories stop at a rejection
that already leaves the set unable to move the search (see :func:`tune`): the same
decisions, the history's excess of such a set a lower bound.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from famsim.control.controller import Gains
from famsim.metrics import VALVE_DEADBAND_SHARE


@dataclass(frozen=True)
class CommandLimits:
    """What a tuned command may do on a trajectory that does not demand more: what a real
    valve survives (README, "Tuning").

    Attributes
    ----------
    max_saturated_fraction : share of samples at the command limit (0 to 1)
    max_sign_changes_per_s : [1/s] reversals of the valve (its spool, lagging the command at
        the valve bandwidth, crossing the dead band of ``VALVE_DEADBAND_SHARE`` of the limit
        from one side to the other) per second
    max_hf_rms_fraction : RMS of the command above the valve bandwidth, as a share of the
        command limit: content the valve cannot follow may not exceed its dead band
    """

    max_saturated_fraction: float = 0.05
    max_sign_changes_per_s: float = 10.0
    max_hf_rms_fraction: float = VALVE_DEADBAND_SHARE

    def violations(self, metrics: dict[str, float | None]) -> tuple[float, str]:
        """``(how far over, why)``: the sum of the relative excesses over each limit (0 within
        all of them) and a sentence naming each broken limit with its value."""
        excess, reasons = 0.0, []
        for key, limit, text, scale, unit in (
            ("saturated_fraction", self.max_saturated_fraction, "saturated", 100.0, "% of samples"),
            ("sign_changes_per_s", self.max_sign_changes_per_s, "valve reversals", 1.0, "/s"),
            (
                "command_hf_rms_fraction",
                self.max_hf_rms_fraction,
                "RMS above the valve bandwidth",
                100.0,
                "% of the limit",
            ),
        ):
            value = metrics.get(key)
            if value is not None and value > limit:
                excess += value / limit - 1.0
                reasons.append(f"{text} {value * scale:.3g}{unit} > {limit * scale:.3g}{unit}")
        return excess, "; ".join(reasons)


LIMITS = CommandLimits()
"""The limits famsim's tuning holds every law to (README, "Tuning")."""


PENALTY = 10.0
"""The search's penalty per unit of relative excess over the limits (see :meth:`Evaluation.penalised`)."""


@dataclass(frozen=True)
class Evaluation:
    """One candidate's score: ``rms_error_m`` [m] (inf for a failed run), ``excess`` over the
    command limits (0 within them) and ``reason`` (why rejected; "" if not).

    An ``abandoned`` evaluation is a run stopped early (``tune``'s ``abandon``): its
    ``rms_error_m`` is only a lower bound of the whole run's, its ``excess`` unknown (0
    here, so that :meth:`penalised` is a lower bound too), its ``reason`` says where and why
    it stopped, ``ran`` the share of the run it made (0 to 1; 1 for a whole run) and
    ``excess_so_far`` the excess of that part over the limits (a guess of the whole run's,
    for :meth:`foreseen` only); it is never accepted."""

    rms_error_m: float
    excess: float = 0.0
    reason: str = ""
    abandoned: bool = False
    ran: float = 1.0
    excess_so_far: float = 0.0

    @property
    def accepted(self) -> bool:
        return self.excess == 0.0 and math.isfinite(self.rms_error_m) and not self.abandoned

    def key(self) -> tuple[int, float, float]:
        """Sort key: failed runs last, then sets over a limit by how far over, then RMS error."""
        if not math.isfinite(self.rms_error_m):
            return (2, math.inf, math.inf)
        return (1 if self.excess > 0.0 else 0, self.excess, self.rms_error_m)

    def better_than(self, other: Evaluation) -> bool:
        return self.key() < other.key()

    def penalised(self) -> float:
        """The score the search moves on: the RMS error times ``1 + PENALTY * excess``."""
        return self.rms_error_m * (1.0 + PENALTY * self.excess) if math.isfinite(self.excess) else math.inf

    def foreseen(self) -> float:
        """:meth:`penalised`, and for an abandoned run a guess of it: its bound carried to the
        whole run at the rate it accrued (``rms / sqrt(ran)``) times ``1 + PENALTY *
        excess_so_far``, at least its lower bound. How a step's pair orders two runs that both
        lose when one of them was abandoned (:func:`tune`); no decision rests on it."""
        if not self.abandoned:
            return self.penalised()
        if not (self.ran > 0.0 and math.isfinite(self.excess_so_far)):
            return math.inf
        return self.rms_error_m / math.sqrt(self.ran) * (1.0 + PENALTY * max(0.0, self.excess_so_far))


FAILED = Evaluation(math.inf, math.inf, "the run failed or the law refused the gains")


@dataclass(frozen=True)
class Step:
    """One evaluation of the tuning: ``stage`` ("start", "global", "search", "verify"), the
    ``gain`` changed (or "" for a whole set), its new ``value`` (SI; NaN for a whole set),
    the evaluation, and whether the search ``kept`` the set. In :meth:`to_dict`,
    ``abandoned`` says the run was stopped early, its ``rms_error_m`` a lower bound."""

    stage: str
    gain: str
    value: float
    evaluation: Evaluation
    kept: bool

    def to_dict(self) -> dict:
        return {
            "stage": self.stage,
            "gain": self.gain,
            "value": None if math.isnan(self.value) else self.value,
            "rms_error_m": self.evaluation.rms_error_m
            if math.isfinite(self.evaluation.rms_error_m)
            else None,
            "over_limits": self.evaluation.excess if math.isfinite(self.evaluation.excess) else None,
            "kept": self.kept,
            "rejected_because": self.evaluation.reason,
            "abandoned": self.evaluation.abandoned,
        }


@dataclass
class TuningResult:
    """The tuned ``gains``, their ``objective`` value (RMS error [m]), whether they are
    ``within_limits``, the number of ``evaluations`` (runs on the tuning trajectory;
    ``verifications`` counts the runs on the others) and every evaluation in ``history``.
    ``speculated`` counts the sets scored ahead of the search (``speculate``) and
    ``speculation_used`` those of them the search then reached; neither is in
    ``evaluations``, which counts the search's own runs, speculation or not. ``abandoned``
    counts the search's runs stopped early (``abandon``), each one of ``evaluations``."""

    gains: Gains
    objective: float
    evaluations: int
    history: list[Step] = field(default_factory=list)
    within_limits: bool = True
    reason: str = ""
    verifications: int = 0
    speculated: int = 0
    speculation_used: int = 0

    @property
    def rejected(self) -> int:
        """Evaluations rejected (over a limit, or failed); an abandoned run is not known to be."""
        return sum(1 for step in self.history if step.evaluation.reason and not step.evaluation.abandoned)

    @property
    def abandoned(self) -> int:
        """The search's runs stopped early (:func:`tune`'s ``abandon``)."""
        return sum(1 for step in self.history if step.evaluation.abandoned)


def tune(
    objective: Callable[[Gains], Evaluation | float],
    start: Gains,
    free: Sequence[str],
    *,
    factor: float = 2.0,
    smallest_factor: float = 1.1,
    max_evaluations: int = 60,
    workers: int = 2,
    starts: int = 0,
    spread: float = 10.0,
    seed: int = 0,
    restarts: int = 1,
    verify: Callable[[Gains], Evaluation] | None = None,
    on_evaluation: Callable[[int], None] | None = None,
    on_record: Callable[[Gains, Evaluation], None] | None = None,
    evaluate_many: Callable[[list[Gains]], Sequence[Evaluation | float]] | None = None,
    speculate: bool = False,
    abandon: bool = False,
    verify_in_stages: bool = False,
) -> TuningResult:
    """Global stage, then coordinate search over the ``free`` gains (positive, in log space).

    Parameters
    ----------
    objective : gains -> :class:`Evaluation` (or a plain score, which is an RMS error
        within all limits); raising ValueError means the law refuses the gains
    start : the starting gains; every free gain must be positive
    free : names of :class:`Gains` fields to tune, in the order the seed tunes them
    factor : first multiplicative step; halved in log space after a round without progress
    smallest_factor : stop when the step is below it
    max_evaluations : stop after this many runs of ``objective`` (the global stage included)
    starts : gain sets of the global stage, drawn log-uniformly in ``[start / spread,
        start * spread]`` from ``seed``
    verify : gains -> :class:`Evaluation` on the other trajectories; a set the search would
        keep is kept only if ``verify`` finds it within the limits too
    on_record : called with each set that becomes the best within the limits (the same
        object ``objective`` and ``verify`` were given) and its evaluation, so that a caller
        may keep that set's runs; it changes nothing in the search
    evaluate_many : the batch objective: a list of gain sets -> their evaluations in order
        (what ``objective`` gives each; :data:`FAILED` for a set the law refuses). Given, it
        scores every group of sets the search knows together in one call (``objective`` is
        then not called); the search, its decisions and its result are the same
    speculate : with ``evaluate_many``, score the up and down steps of every free gain from
        each round's start in one call before the round walks them one by one, and take the
        search's runs from them where it reaches the same sets (it does until a gain moves:
        the later gains then step from the moved set, and their sets scored ahead are
        wasted). The search's decisions, ``evaluations`` and ``history`` are unchanged.
        Measured on the built-in experiments (2026-12-16): 225 sets scored ahead, 150 of them
        reached (a third wasted, 75 runs more than the search's 704), and the batches of 2-10
        sets are too narrow for the lanes to pay back the waste: 10 % more CPU in all, so
        ``run_experiment`` leaves it off
    abandon : let the search's runs stop as soon as they cannot change the search (see
        *Abandoned runs* below): ``objective`` and ``evaluate_many`` then take a second
        argument, the RMS error [m] (one per set for ``evaluate_many``; inf: run it whole)
        that the run's whole-run RMS error must stay at or below for it to matter, and may
        answer an :class:`Evaluation` with ``abandoned`` True whose ``rms_error_m`` is a
        lower bound of the run's at least that bound (anything else is refused). The tuned
        gains, ``evaluations``, ``verifications`` and every decision are those of the search
        without it. Off with ``speculate`` (the sets scored ahead have no bound yet)
    verify_in_stages : ``verify`` then takes a second argument, ``settled``: a predicate
        on an :class:`Evaluation` over the limits that says whether a rejection with at
        least that excess already settles the set (see *Verification in stages* below).
        ``verify`` may then stop at a rejection ``found`` with ``settled(found)`` True and
        answer it (its excess a lower bound of the worst). The tuned gains,
        ``evaluations``, ``verifications`` and every decision are those of the search
        without it

    Verification in stages
    ----------------------
    A rejection on another trajectory makes the set's score ``Evaluation(rms, max(excess,
    1e-9))`` (``rms`` its tuning error, ``excess`` the worst over the other trajectories).
    Whether the set becomes the record rests only on whether any trajectory rejects it; its
    excess matters only where the search compares its penalised error, which only grows
    with the excess. So a rejection found on some of the trajectories, whose penalised error
    is already at least the set's move threshold (the one ``score``'s bounds use: the pair's
    and the pattern's ``(1 - MIN_GAIN) * best``, the walk's ``(1 - MIN_GAIN)`` times that
    for its second step ahead), settles the set: the true worst excess is at least the one
    found, so the set does not help whatever the other trajectories give. A stopped set
    never moves the search, so the best (and every threshold after) is always a set
    verified whole; a pair's or a pattern's pick between a set that helps and a stopped one
    is the same (the stopped one's lower bound is at least the threshold, above the other's
    error); when neither helps the search does not move whichever is picked, and only the
    order of the pair's two history entries may differ (as for an abandoned run). The global
    stage's sets are verified whole (their penalised errors choose the restarts' origins).
    Such a set's history entry gives the excess found (a lower bound) and says the other
    trajectories were not run; one that a trajectory not run would have refused (a start
    that stand cannot hold) scores that rejection instead of :data:`FAILED`, both at or
    above the threshold.

    Abandoned runs
    --------------
    A search run changes nothing when (a) it cannot move the search: its penalised error is
    at least the move's threshold, ``(1 - MIN_GAIN)`` times the current best's (:func:`_helps`),
    and (b) it cannot become the record: it is not accepted, or its RMS error is at least the
    record's (``consider``). The penalised error is at least the RMS error, so a run whose
    RMS error is at least ``max(threshold, record's RMS error)`` changes nothing, and its
    runner may stop it as soon as a lower bound of its RMS error passes that (the closed
    loop's running trapezoid of ``e^2`` over the whole duration,
    :func:`famsim.closed_loop.simulate_closed_loop`'s ``stop_at_rms``). Each group of runs
    gets the bounds known when it starts:

    - the up/down pair of a step: ``(1 - MIN_GAIN) * best`` and the record. The pick (the
      lower penalised error of the two) compares an abandoned run's
      :meth:`Evaluation.foreseen` error, at least its lower bound: when one run is
      abandoned and the other helps, the helping one is below the threshold and the
      abandoned one above it, so the pick is the same; when neither helps the search does
      not move whichever is picked. Only the order of such a pair's two history entries
      (the search lists the worse first) rests on the foreseen error, a guess: it may differ
      from the search's without abandonment;
    - the walk's two steps ahead: the first must beat ``(1 - MIN_GAIN) * best``; the second
      is reached only if the first moved, and must then beat ``(1 - MIN_GAIN)`` times the
      first, below ``(1 - MIN_GAIN) * ((1 - MIN_GAIN) * best)``, its bound (a necessary
      condition); both are judged as records right away, against a record no worse than the
      one at launch, which bounds them;
    - the pattern move's two: both must beat ``(1 - MIN_GAIN) * best``; the pick is the
      lower penalised error, and as for the pair an abandoned run is above the threshold,
      so it is picked only when neither helps and the search stops the pattern either way;
    - the global stage (every set scored before any threshold exists) and any group before
      the first record is found run whole.

    An abandoned run is never accepted, so it is never verified, never the record and never
    the best (the best moves only to a set that helps); a caller's cache of scores must run
    an abandoned set again when the search comes back to it with a looser bound (the second
    restart's origin worse than the first's end, say), since its lower bound says nothing
    above what it stopped at (:func:`famsim.experiments.run.tune_law`). In
    :attr:`TuningResult.history` an abandoned run is labelled (``abandoned``), its
    ``reason`` says where it stopped and why, and its RMS error is a lower bound.
    """
    for name in free:
        value = getattr(start, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"tuning needs a positive starting value for gain {name!r} (got {value!r})")
    evaluations = 0
    verifications = 0
    history: list[Step] = []
    abandoning = abandon and not speculate
    safe = _safe(objective, abandoning)
    ahead_of_search: dict[tuple, Evaluation] = {}  # sets scored ahead (speculate), by their bits
    scored: set[tuple] = set()  # the bits of every set scored
    speculated = speculation_used = 0

    def run_many(candidates: list[Gains], stops: list[float] | None = None) -> list[Evaluation]:
        stops = [math.inf] * len(candidates) if stops is None else stops
        if evaluate_many is None:
            with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
                evaluated = list(pool.map(safe, candidates, stops))
        else:
            values = list(evaluate_many(candidates, stops) if abandoning else evaluate_many(candidates))
            if len(values) != len(candidates):
                raise ValueError(
                    f"evaluate_many gave {len(values)} evaluations for {len(candidates)} gain sets"
                )
            evaluated = [_checked(value) for value in values]
        for value, stop in zip(evaluated, stops):
            if value.abandoned and not value.rms_error_m >= stop:
                raise ValueError(
                    f"the objective abandoned a run at an RMS error bound of {value.rms_error_m!r} m, "
                    f"below the {stop!r} m it was given: it may stop a run only above that"
                )
        return evaluated

    def score(candidates: list[Gains], stops: list[float] | None = None) -> list[Evaluation]:
        """The evaluations of ``candidates``; ``stops`` [m] (with ``abandon``) the RMS errors
        above which each may be abandoned (default: none)."""
        nonlocal evaluations, speculation_used
        keys = [_bits(gains) for gains in candidates]
        values: list[Evaluation | None] = [ahead_of_search.pop(key, None) for key in keys]
        speculation_used += sum(value is not None for value in values)
        missing = [index for index, value in enumerate(values) if value is None]
        if missing:
            chosen = None if stops is None else [stops[index] for index in missing]
            for index, value in zip(missing, run_many([candidates[index] for index in missing], chosen)):
                values[index] = value
        scored.update(keys)
        evaluations += len(candidates)
        if on_evaluation is not None:
            on_evaluation(evaluations)
        return values  # type: ignore[return-value]

    def score_ahead(candidates: list[Gains]) -> None:
        """Score ``candidates`` the search has not scored yet, for :func:`score` to take."""
        nonlocal speculated
        fresh: dict[tuple, Gains] = {}
        for gains in candidates:
            key = _bits(gains)
            if key not in scored and key not in ahead_of_search:
                fresh.setdefault(key, gains)
        if len(fresh) < 2:  # one set is no batch: the search scores it with its pair
            return
        ahead_of_search.update(zip(fresh, run_many(list(fresh.values()))))
        speculated += len(fresh)

    record: list = [None, None]  # the best set within the limits on every trajectory, and its evaluation

    def stop_above(move: float) -> float:
        """[m] The RMS error at or above which a run changes nothing: one whose penalised error
        must be below ``move`` to move the search, and whose RMS error below the record's to
        become it (inf: run it whole; always without ``abandon`` or before any record)."""
        if not abandoning or record[1] is None:
            return math.inf
        return max(move, record[1].rms_error_m)

    def consider(gains: Gains, evaluation: Evaluation, move: float = math.inf) -> Evaluation:
        """Keep ``gains`` as the record if it is within the limits and beats it (checked on the
        other trajectories first); returns the evaluation with any rejection found there.
        ``move`` [m]: the penalised error the set must stay below to move the search (inf:
        its penalised error matters whatever it is), with ``verify_in_stages`` the bound at
        or above which a rejection settles it."""
        nonlocal verifications
        if not evaluation.accepted or (
            record[1] is not None and evaluation.rms_error_m >= record[1].rms_error_m
        ):
            return evaluation

        def rejected(other: Evaluation) -> Evaluation:
            return Evaluation(
                evaluation.rms_error_m, max(other.excess, 1e-9), f"on another trajectory: {other.reason}"
            )

        def settled(found: Evaluation) -> bool:
            """Whether a rejection with at least ``found``'s excess leaves the set unable to move
            the search (it cannot be the record either: it is rejected)."""
            return not found.accepted and math.isfinite(move) and rejected(found).penalised() >= move

        if verify is not None:
            verifications += 1
            if verify_in_stages:
                other = _safe(lambda g: verify(g, settled))(gains)
            else:
                other = _safe(verify)(gains)
            if not other.accepted:
                return rejected(other)
        record[0], record[1] = gains, evaluation
        if on_record is not None:
            on_record(gains, evaluation)
        return evaluation

    # the global stage: the file's start and `starts` draws around it
    rng = np.random.default_rng(seed)
    candidates = [start]
    draws = min(starts, max(0, max_evaluations - 1))
    if draws:  # Latin hypercube in log space: each gain's range cut in `draws` strata, each stratum used once
        strata = np.array([rng.permutation(draws) for _ in free]).T
        exponents = -1.0 + 2.0 * (strata + rng.uniform(size=strata.shape)) / draws
        for row in exponents:
            candidates.append(
                start.replace(**{name: getattr(start, name) * spread**x for name, x in zip(free, row)})
            )
    scores = score(candidates)
    for index in sorted(range(len(candidates)), key=lambda i: scores[i].rms_error_m):
        scores[index] = consider(candidates[index], scores[index])
    for index, (candidate, evaluation) in enumerate(zip(candidates, scores)):
        history.append(
            Step("start" if index == 0 else "global", "", math.nan, evaluation, candidate is record[0])
        )
    # the search moves on the penalised error, so that it may cross sets over a limit on its way;
    # it starts from the best set within the limits (if the global stage found one), then from the
    # best distinct sets by penalised error, `restarts` origins in all
    order = sorted(range(len(candidates)), key=lambda i: scores[i].penalised())
    finite = [i for i in order if math.isfinite(scores[i].penalised())]
    inside = [i for i in finite if candidates[i] is record[0]]
    origins = (inside + [i for i in finite if i not in inside])[: max(1, restarts)] or order[:1]
    first_factor = factor
    best, best_score = candidates[origins[0]], scores[origins[0]]
    for number, origin in enumerate(origins):
        budget = evaluations + (max_evaluations - evaluations) // (len(origins) - number)
        best, best_score = candidates[origin], scores[origin]
        factor = first_factor
        while factor >= smallest_factor and evaluations + 2 <= budget:
            improved = False
            round_start = best
            if speculate and evaluate_many is not None:
                reach = free[: max(0, (budget - evaluations) // 2)]  # the gains the budget lets it step
                score_ahead(
                    [
                        best.replace(**{name: getattr(best, name) * change})
                        for name in reach
                        for change in (factor, 1.0 / factor)
                    ]
                )
            for name in free:
                if evaluations + 2 > budget:  # a step costs two runs
                    break
                value = getattr(best, name)
                up, down = best.replace(**{name: value * factor}), best.replace(**{name: value / factor})
                move = (1.0 - MIN_GAIN) * best_score.penalised()
                stop = stop_above(move)
                up_score, down_score = (
                    consider(g, e, move) for g, e in zip((up, down), score([up, down], [stop] * 2))
                )
                if up_score.foreseen() <= down_score.foreseen():
                    direction, trial, trial_score, other, other_score = factor, up, up_score, down, down_score
                else:
                    direction, trial, trial_score, other, other_score = (
                        1.0 / factor,
                        down,
                        down_score,
                        up,
                        up_score,
                    )
                history.append(
                    Step(f"search {number + 1}", name, getattr(other, name), other_score, other is record[0])
                )
                pending: list[tuple[Gains, Evaluation]] = []  # runs further along the walk, in order
                while True:
                    moved = _helps(trial_score, best_score)
                    history.append(
                        Step(
                            f"search {number + 1}",
                            name,
                            getattr(trial, name),
                            trial_score,
                            trial is record[0],
                        )
                    )
                    if not moved:
                        for gains, evaluation in pending:  # run ahead, not reached
                            history.append(
                                Step(
                                    f"search {number + 1}",
                                    name,
                                    getattr(gains, name),
                                    evaluation,
                                    gains is record[0],
                                )
                            )
                        break
                    best, best_score = trial, trial_score
                    improved = True
                    if not pending:
                        if evaluations + 2 > budget:
                            break
                        # the walk runs two steps ahead at once (the two cores); the second counts only
                        # if the first helps
                        ahead = [best.replace(**{name: getattr(best, name) * direction**k}) for k in (1, 2)]
                        move = (1.0 - MIN_GAIN) * best_score.penalised()
                        moves = [move, (1.0 - MIN_GAIN) * move]
                        stops = [stop_above(bound) for bound in moves]
                        pending = [
                            (g, consider(g, e, bound))
                            for g, e, bound in zip(ahead, score(ahead, stops), moves)
                        ]
                    trial, trial_score = pending.pop(0)
            if improved and len(free) > 1:
                # a pattern move (Hooke and Jeeves): the gains the round changed move on together, once and
                # twice as far again, so that the search follows a valley no single gain runs along (the
                # loop gain of a law is often a product, kp * eta say)
                while evaluations + 2 <= budget:
                    ratio = {n: getattr(best, n) / getattr(round_start, n) for n in free}
                    if all(abs(math.log(r)) < 1e-12 for r in ratio.values()):
                        break
                    ahead = [
                        best.replace(**{n: getattr(best, n) * r**k for n, r in ratio.items()}) for k in (1, 2)
                    ]
                    move = (1.0 - MIN_GAIN) * best_score.penalised()
                    stop = stop_above(move)
                    ahead_scores = [consider(g, e, move) for g, e in zip(ahead, score(ahead, [stop] * 2))]
                    pick = min(range(2), key=lambda k: ahead_scores[k].penalised())
                    for gains, evaluation in zip(ahead, ahead_scores):
                        history.append(
                            Step(f"search {number + 1}", "pattern", math.nan, evaluation, gains is record[0])
                        )
                    if not _helps(ahead_scores[pick], best_score):
                        break
                    round_start, best, best_score = best, ahead[pick], ahead_scores[pick]
            if not improved:
                factor = math.sqrt(factor)
    if record[0] is not None:
        return TuningResult(
            record[0],
            record[1].rms_error_m,
            evaluations,
            history,
            True,
            "",
            verifications,
            speculated,
            speculation_used,
        )
    return TuningResult(
        best,
        best_score.rms_error_m,
        evaluations,
        history,
        False,
        best_score.reason or "no set within the limits found",
        verifications,
        speculated,
        speculation_used,
    )


MIN_GAIN = 1e-3
"""A move must lower the penalised error by at least this share to be taken: a gain whose
effect is nil (an integral gain the error does not need, say) is not walked for ever."""


def _helps(trial: Evaluation, than: Evaluation) -> bool:
    """Whether the search moves from ``than`` to ``trial``: a penalised error lower by
    :data:`MIN_GAIN` at least."""
    return trial.penalised() < (1.0 - MIN_GAIN) * than.penalised()


def _checked(value: Evaluation | float) -> Evaluation:
    """An objective's answer as an :class:`Evaluation`: a plain score is an RMS error within
    all limits; a failed run (no finite error) is :data:`FAILED`."""
    if not isinstance(value, Evaluation):
        value = float(value)
        return Evaluation(value) if math.isfinite(value) else FAILED
    return value if math.isfinite(value.rms_error_m) else FAILED


def _safe(objective: Callable, with_stop: bool = False) -> Callable[..., Evaluation]:
    """``objective`` answering an :class:`Evaluation` and FAILED for gains the law refuses;
    ``with_stop``: called with the run's abandonment bound [m] as its second argument."""

    def run(gains: Gains, stop: float = math.inf) -> Evaluation:
        try:
            value = objective(gains, stop) if with_stop else objective(gains)
        except ValueError:  # gains the law refuses
            return FAILED
        return _checked(value)

    return run


def _bits(gains: Gains) -> tuple:
    """Every field of ``gains`` by its exact bits (a float's 8 bytes: -0.0 is not 0.0), so
    that a set scored ahead is taken only for the very same set."""
    return tuple(
        np.float64(value).tobytes() if isinstance(value, float) else value
        for value in dataclasses.astuple(gains)
    )
