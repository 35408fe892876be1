"""The tuning procedure on objectives whose minimum is known."""

from __future__ import annotations

import math

import pytest

from famsim.control import Gains
from famsim.experiments.tuning import tune


def test_coordinate_search_finds_a_known_minimum():
    target = {"lam": 37.0, "kp": 2.6}

    def objective(gains: Gains) -> float:
        return sum(math.log(getattr(gains, k) / v) ** 2 for k, v in target.items())

    result = tune(objective, Gains(lam=5.0, kp=0.2, eta=1.0, phi=1.0), ["lam", "kp"], max_evaluations=200)
    assert result.gains.lam == pytest.approx(37.0, rel=0.1)
    assert result.gains.kp == pytest.approx(2.6, rel=0.1)
    assert result.objective < objective(Gains(lam=5.0, kp=0.2))
    assert result.evaluations <= 200


def test_failed_runs_score_infinity_and_are_avoided():
    def objective(gains: Gains) -> float:  # "unstable" above lam = 50
        return math.inf if gains.lam > 50.0 else (gains.lam - 50.0) ** 2

    result = tune(objective, Gains(lam=10.0), ["lam"], max_evaluations=80)
    assert 25.0 <= result.gains.lam <= 50.0


def test_a_free_gain_without_a_positive_start_is_refused():
    with pytest.raises(ValueError, match="positive starting value for gain 'eta'"):
        tune(lambda g: 0.0, Gains(lam=1.0), ["lam", "eta"])


# ---- command limits, the global stage and restarts ------------------------------------------------

from famsim.experiments.tuning import FAILED, LIMITS, CommandLimits, Evaluation  # noqa: E402


def _chattering_above(threshold: float):
    """RMS error falls as lam rises, and the command's sign changes rise with it: 10/s, the
    limit, at ``threshold``."""

    def objective(gains: Gains) -> Evaluation:
        rms = 1.0 / gains.lam
        chatter = 10.0 * gains.lam / threshold
        excess, reason = LIMITS.violations({"sign_changes_per_s": chatter, "saturated_fraction": 0.0})
        return Evaluation(rms, excess, reason)

    return objective


def test_a_set_over_the_limits_never_wins_however_small_its_error():
    result = tune(_chattering_above(40.0), Gains(lam=10.0), ["lam"], max_evaluations=60)
    assert result.within_limits
    assert 20.0 <= result.gains.lam <= 40.0  # as far up as the limit lets it go, within a factor of two
    rejected = [step for step in result.history if step.evaluation.reason]
    assert rejected and all(
        "valve reversals" in step.evaluation.reason and "/s > 10/s" in step.evaluation.reason
        for step in rejected
    )
    assert not any(step.kept for step in rejected)


def test_a_start_over_the_limits_walks_back_inside():
    result = tune(_chattering_above(40.0), Gains(lam=200.0), ["lam"], max_evaluations=60)
    assert result.within_limits and result.gains.lam <= 40.0


def test_the_limits_name_each_excess():
    excess, reason = CommandLimits().violations(
        {"saturated_fraction": 0.10, "sign_changes_per_s": 5.0, "command_hf_rms_fraction": 0.2}
    )
    assert excess == pytest.approx(0.10 / 0.05 - 1 + 0.2 / 0.05 - 1)
    assert reason == (
        "saturated 10% of samples > 5% of samples; "
        "RMS above the valve bandwidth 20% of the limit > 5% of the limit"
    )
    assert CommandLimits().violations({"saturated_fraction": 0.01, "command_hf_rms_fraction": None}) == (
        0.0,
        "",
    )


def _two_basins(gains: Gains) -> float:
    """A shallow minimum at lam = 2 and a deeper one at lam = 60, a ridge between them."""
    x = math.log(gains.lam)
    return min(1.0 + (x - math.log(2.0)) ** 2, 0.1 + (x - math.log(60.0)) ** 2)


def test_the_global_stage_finds_the_deeper_basin_a_local_search_misses():
    local = tune(_two_basins, Gains(lam=1.5), ["lam"], max_evaluations=60, factor=1.5)
    assert local.gains.lam == pytest.approx(2.0, rel=0.15)  # the coordinate search alone stays local
    found = tune(
        _two_basins,
        Gains(lam=1.5),
        ["lam"],
        max_evaluations=60,
        factor=1.5,
        starts=12,
        spread=100.0,
        restarts=2,
    )
    assert found.gains.lam == pytest.approx(60.0, rel=0.15)
    assert found.objective < local.objective


def test_a_set_the_other_trajectories_reject_is_not_kept():
    def verify(gains: Gains) -> Evaluation:  # another trajectory chatters above lam = 20
        return Evaluation(0.0, 1.0, "sign changes 30/s > 10/s") if gains.lam > 20.0 else Evaluation(0.0)

    result = tune(lambda g: 1.0 / g.lam, Gains(lam=5.0), ["lam"], max_evaluations=40, verify=verify)
    assert result.within_limits and 10.0 <= result.gains.lam <= 20.0
    assert result.verifications > 0
    assert any(
        "on another trajectory: sign changes 30/s" in step.evaluation.reason for step in result.history
    )


# ---- the batch objective (runs in lanes) and speculation --------------------------------------


def _a_valley(gains: Gains) -> Evaluation:
    """A valley along lam * kp with a limit on lam, refused gains below lam = 0.5: a search
    that moves on both gains, crosses a limit and meets a refusal."""
    if gains.lam < 0.5:
        raise ValueError("the law refuses lam below 0.5")
    x, y = math.log(gains.lam), math.log(gains.kp)
    excess, reason = LIMITS.violations({"sign_changes_per_s": gains.lam / 3.0})
    return Evaluation(0.1 + (x + y - 1.0) ** 2 + 0.1 * (x - y) ** 2, excess, reason)


def _steps(result) -> list[dict]:
    return [step.to_dict() for step in result.history]


def test_a_batch_objective_and_speculation_make_the_very_same_search():
    """The batch objective scores what the search knows together in one call (the whole
    global stage); speculation scores each round's steps ahead. Neither may change a
    decision: the same history, counts and result as the plain objective's."""
    calls: list[int] = []

    def many(candidates: list[Gains]) -> list[Evaluation]:
        calls.append(len(candidates))
        out = []
        for gains in candidates:
            try:
                out.append(_a_valley(gains))
            except ValueError:
                out.append(FAILED)
        return out

    def verify(gains: Gains) -> Evaluation:
        return Evaluation(0.0, 0.5, "too fast") if gains.kp > 8.0 else Evaluation(0.0)

    options = dict(max_evaluations=70, starts=8, spread=20.0, restarts=2, verify=verify)
    start = Gains(lam=2.0, kp=0.5)
    plain = tune(_a_valley, start, ["lam", "kp"], **options)
    batched = tune(_a_valley, start, ["lam", "kp"], evaluate_many=many, **options)
    assert calls[0] == 9  # the start and the 8 draws in one call
    calls.clear()
    ahead = tune(_a_valley, start, ["lam", "kp"], evaluate_many=many, speculate=True, **options)
    assert any(count == 4 for count in calls)  # both gains' steps from a round's start at once
    assert any(step.evaluation == FAILED for step in plain.history)  # the search met a refused set
    assert any(step.evaluation.excess > 0.0 for step in plain.history)  # and sets over a limit
    assert plain.gains.lam != start.lam and plain.gains.kp != start.kp  # it moved on both gains
    for other in (batched, ahead):
        assert _steps(other) == _steps(plain)
        assert (other.gains, other.objective, other.within_limits) == (
            plain.gains,
            plain.objective,
            plain.within_limits,
        )
        assert (other.evaluations, other.verifications) == (plain.evaluations, plain.verifications)
    assert 0 < ahead.speculation_used <= ahead.speculated
    assert batched.speculated == plain.speculated == 0


def test_a_batch_objective_must_answer_every_set():
    with pytest.raises(ValueError, match="gave 1 evaluations for 3 gain sets"):
        tune(lambda g: 0.0, Gains(lam=1.0), ["lam"], starts=2, evaluate_many=lambda sets: [0.0])


# ---- runs stopped early (abandon) ---------------------------------------------------------------

import numpy as np  # noqa: E402

SAMPLES = 200


def _accumulating(gains: Gains, stop: float = math.inf) -> Evaluation:
    """:func:`_a_valley`'s landscape as a run: its squared error accrues over ``SAMPLES``
    unevenly (how much early depends on the gains), its RMS error the trapezoid's; with a
    finite ``stop`` [m] the run stops at the first sample before the last where the running
    trapezoid over the whole run exceeds ``stop^2``, scoring that lower bound, abandoned."""
    if gains.lam < 0.5:
        raise ValueError("the law refuses lam below 0.5")
    x, y = math.log(gains.lam), math.log(gains.kp)
    level = 0.1 + (x + y - 1.0) ** 2 + 0.1 * (x - y) ** 2
    squares = level**2 * (1.0 + 0.9 * np.sin(3.0 * x + y + np.arange(SAMPLES + 1) / 15.0))
    sums = np.cumsum(0.5 * (squares[1:] + squares[:-1]))
    over = np.flatnonzero(sums[:-1] > stop * stop * SAMPLES * (1.0 + 1e-9))
    if over.size:
        k = int(over[0]) + 1
        return Evaluation(
            math.sqrt(sums[k - 1] / SAMPLES), 0.0, f"abandoned at sample {k}", abandoned=True, ran=k / SAMPLES
        )
    excess, reason = LIMITS.violations({"sign_changes_per_s": gains.lam / 3.0})
    return Evaluation(math.sqrt(sums[-1] / SAMPLES), excess, reason)


def _verify_kp(gains: Gains) -> Evaluation:
    return Evaluation(0.0, 0.5, "too fast") if gains.kp > 8.0 else Evaluation(0.0)


def _batch(objective, bounds: list | None = None):  # noqa: ANN001, ANN202
    def many(candidates: list[Gains], stops: list[float] | None = None) -> list[Evaluation]:
        stops = [math.inf] * len(candidates) if stops is None else stops
        if bounds is not None:
            bounds.extend(stops)
        out = []
        for gains, stop in zip(candidates, stops):
            try:
                out.append(objective(gains, stop))
            except ValueError:
                out.append(FAILED)
        return out

    return many


def _decision(step) -> tuple:  # noqa: ANN001 - a Step
    return (step.stage, step.gain, step.to_dict()["value"], step.kept)


def _aligned(cut: list, whole: list) -> list:
    """``cut``'s history in ``whole``'s order: the same decisions, entry by entry, except that
    the two entries of a step's pair that both lost, one of them abandoned, may come in the
    other order (the search lists the worse first, which an abandoned run only foresees)."""
    cut = list(cut)
    for index in range(len(cut)):
        if _decision(cut[index]) == _decision(whole[index]):
            continue
        pair = cut[index : index + 2]
        assert len(pair) == 2 and [_decision(s) for s in pair[::-1]] == [
            _decision(s) for s in whole[index : index + 2]
        ]
        assert pair[0].gain == pair[1].gain and not (pair[0].kept or pair[1].kept)
        assert pair[0].evaluation.abandoned or pair[1].evaluation.abandoned
        cut[index : index + 2] = pair[::-1]
    return cut


def test_abandoning_runs_that_cannot_change_the_search_changes_no_decision():
    """With ``abandon`` the search's losing runs stop early; the result, the counts and every
    decision (each history entry's set and whether it was kept) are the whole runs' search's,
    and each abandoned entry's error is a lower bound of the whole run's."""
    options = dict(max_evaluations=90, starts=8, spread=20.0, restarts=2, verify=_verify_kp)
    start = Gains(lam=2.0, kp=0.5)
    whole = tune(_accumulating, start, ["lam", "kp"], evaluate_many=_batch(_accumulating), **options)
    bounds: list[float] = []
    batched = tune(
        _accumulating,
        start,
        ["lam", "kp"],
        evaluate_many=_batch(_accumulating, bounds),
        abandon=True,
        **options,
    )
    single = tune(_accumulating, start, ["lam", "kp"], abandon=True, **options)
    assert whole.abandoned == 0 and not any(
        math.isfinite(b) for b in bounds[:9]
    )  # the global stage runs whole
    assert any(step.evaluation.excess > 0.0 for step in whole.history)  # the search crossed a limit
    assert whole.gains != start
    for cut in (batched, single):
        assert cut.abandoned >= 10  # most losing runs stop early
        assert (cut.gains, cut.objective, cut.within_limits, cut.reason) == (
            whole.gains,
            whole.objective,
            whole.within_limits,
            whole.reason,
        )
        assert (cut.evaluations, cut.verifications) == (whole.evaluations, whole.verifications)
        assert len(cut.history) == len(whole.history)
        for kept, step in zip(whole.history, _aligned(cut.history, whole.history)):
            if step.evaluation.abandoned:
                assert not kept.kept and step.evaluation.reason.startswith("abandoned at sample")
                assert step.evaluation.rms_error_m <= kept.evaluation.rms_error_m
                assert step.to_dict()["abandoned"] is True
            else:
                assert step.to_dict() == kept.to_dict()


def test_a_run_abandoned_below_its_bound_is_refused():
    def early(gains: Gains, stop: float = math.inf) -> Evaluation:
        return (
            Evaluation(0.5 * stop, 0.0, "too early", abandoned=True)
            if math.isfinite(stop)
            else Evaluation(1.0)
        )

    with pytest.raises(ValueError, match="abandoned a run at an RMS error bound of 0.5 m, below the 1.0 m"):
        tune(early, Gains(lam=1.0), ["lam"], abandon=True)


def test_speculation_runs_every_set_whole():
    bounds: list[float] = []
    ahead = tune(
        _accumulating,
        Gains(lam=2.0, kp=0.5),
        ["lam", "kp"],
        evaluate_many=_batch(_accumulating, bounds),
        speculate=True,
        abandon=True,
        max_evaluations=40,
    )
    assert ahead.abandoned == 0 and bounds and all(b == math.inf for b in bounds)
