"""Running an experiment file: each law with the seed's gains and with tuned gains, on every
trajectory, judged by the same metrics.

Order of work: each law is tuned on the file's ``tune_on`` trajectory (:mod:`tuning`), then
every (law, trajectory) runs once with the seed's gains, if the seed gives them, and once
with the tuned gains. Runs known together (a global stage's sets, the final runs) go through
:func:`simulate_many`: runs of one law and trajectory in lanes (:mod:`famsim.lanes`, the same
results to the bit) when there are enough of them for lanes to pay (:data:`LANES_FROM`), the
others two at a time (the compiled runner releases the GIL). A run that fails is kept, with
its status and message, and its metrics over the part it completed.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from famsim.batch import simulate_batch
from famsim.closed_loop import ClosedLoopResult, simulate_closed_loop
from famsim.control.controller import Controller, Gains
from famsim.experiments.spec import ExperimentSpec, LawRun, TrajectorySpec
from famsim.experiments.tuning import FAILED, LIMITS, Evaluation, TuningResult, tune
from famsim.metrics import apparent_stiffness, command_activity, rms_error, tracking_metrics
from famsim.simulate import Status

SEED, TUNED = "seed", "tuned"
SEED_UNITS = "seed-units"
"""The seed's printed gains read in the seed's units (inch, lbf, the mm bracket: issue 14);
``SEED`` keeps the reading the files have always had (each printed number in SI)."""


@dataclass
class RunOutcome:
    """One (law, trajectory, gains) run of an experiment, as results.json holds it."""

    experiment: str
    law: str
    trajectory: str
    gains_kind: str
    gains: Gains
    status: str
    message: str
    metrics: dict[str, float | None]
    result: ClosedLoopResult | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {
            "experiment": self.experiment,
            "law": self.law,
            "trajectory": self.trajectory,
            "gains": self.gains_kind,
            "status": self.status,
            "message": self.message,
            "metrics": self.metrics,
            "gain_values": self.gains.to_dict(),
        }


@dataclass
class ExperimentOutcome:
    spec: ExperimentSpec
    runs: list[RunOutcome]
    tunings: dict[str, TuningResult]
    elapsed: float

    def run(self, law: str, trajectory: str, gains_kind: str) -> RunOutcome | None:
        for outcome in self.runs:
            if (outcome.law, outcome.trajectory, outcome.gains_kind) == (law, trajectory, gains_kind):
                return outcome
        return None


def controller_for(spec: ExperimentSpec, law: LawRun, gains: Gains) -> Controller:
    return Controller(law.law, gains, spec.sample_period, spec.estimator, model=law.model)


def simulate(
    spec: ExperimentSpec,
    law: LawRun,
    trajectory: TrajectorySpec,
    gains: Gains,
    *,
    stop_at_rms: float = math.inf,
) -> ClosedLoopResult:
    """One closed-loop run of the experiment's stand; ``stop_at_rms`` [m] abandons it once its
    RMS error is sure to end above that (:func:`famsim.closed_loop.simulate_closed_loop`)."""
    return simulate_closed_loop(
        spec.plant_for(trajectory),
        controller_for(spec, law, gains),
        trajectory.trajectory,
        sensors=spec.sensors,
        dt=spec.integrator_step,
        seed=spec.noise_seed,
        method=spec.method,
        stop_at_rms=stop_at_rms,
    )


LANES_FROM = 7
"""The fewest runs of one law and trajectory that :func:`simulate_many` puts in lanes, and
the fewest a batch of lanes gets. Measured on the stands of ham-position (SMC, sine-0.25)
and pam-case-study-1 (SMC, square): CPU per run in one batch of lanes on one thread
(``simulate_lanes``) against the same runs made singly, before and after the lanes' inner
functions lost numba's reference counting (:mod:`famsim.lanes`), side by side in one run,
2026-12-16 on 2 shared cores:

=====  =========  =========
lanes  before     after
=====  =========  =========
1      2.7-2.9    1.7-1.8
2      1.5-1.7    1.14-1.18
3                 1.02-1.03
4      1.13-1.16  0.96
5                 0.92-0.95
6                 0.91-0.93
7                 0.89-0.92
8      0.83-0.85  0.76-0.80
13                0.73-0.76
16     0.72-0.73  0.66-0.69
=====  =========  =========

A pair still costs about a sixth more in lanes than as two single runs, so pairs go singly;
a batch pays from 4-5 runs, and much more from 8, where more of the passes' loops take
their vector bodies. Since this is also the fewest runs a batch gets when a group is split
over the threads, 7 is the smallest number that pays and keeps the global stage's 13 sets
one batch (0.73-0.76 against about 0.9 for two batches of 6 and 7: the reproduction is
CPU-bound, its side processes share the cores)."""

RunJob = tuple[LawRun, TrajectorySpec, Gains]


def simulate_many(
    spec: ExperimentSpec,
    jobs: Sequence[RunJob],
    *,
    workers: int = 2,
    lanes: bool = True,
    stops: Sequence[float] | None = None,
) -> list[ClosedLoopResult | ValueError]:
    """:func:`simulate` for every ``(law, trajectory, gains)`` job: its result, or the
    ValueError it raises (gains the law refuses, a start the stand cannot hold), in order.

    The jobs of one law and trajectory go in lanes (:func:`famsim.batch.simulate_batch`)
    when there are at least :data:`LANES_FROM` of them and the lanes take the stand (a run
    they refuse, timing jitter say, runs singly), in at most ``workers`` batches of
    :data:`LANES_FROM` runs at least; the other jobs run singly. ``workers`` threads run the
    batches and the single runs. ``lanes`` False runs every job singly. Every result is the
    single run's, bit for bit. ``stops`` [m], one per job: the ``stop_at_rms`` of each
    (:func:`simulate`; default inf, never); a job with a finite one runs singly (the lanes
    do not stop a run early; only the tuning's pairs, which run singly anyway, have one)."""
    results: list[ClosedLoopResult | ValueError | None] = [None] * len(jobs)
    groups: dict[tuple[int, str], list[int]] = {}
    stop = [math.inf] * len(jobs) if stops is None else [float(value) for value in stops]
    stopped = [index for index in range(len(jobs)) if math.isfinite(stop[index])]
    for index, (law, trajectory, _) in enumerate(jobs):
        if not math.isfinite(stop[index]):
            groups.setdefault((id(law), trajectory.name), []).append(index)
    units: list[list[int]] = []  # a batch of lanes (several jobs) or a single run (one)
    singles: list[list[int]] = [[index] for index in stopped]
    for members in groups.values():
        if lanes and len(members) >= LANES_FROM and _lanes_take(spec, jobs[members[0]]):
            count = max(1, min(workers, len(members) // LANES_FROM))
            units.extend(members[part::count] for part in range(count))
        else:
            singles.extend([index] for index in members)
    units.extend(singles)  # the batches first: they are the longest

    def single(index: int) -> None:
        law, trajectory, gains = jobs[index]
        try:
            results[index] = simulate(spec, law, trajectory, gains, stop_at_rms=stop[index])
        except ValueError as error:
            results[index] = error

    def run(unit: list[int]) -> None:
        if len(unit) == 1:
            single(unit[0])
            return
        law, trajectory, _ = jobs[unit[0]]
        members, controllers = [], []
        for index in unit:
            try:
                controllers.append(controller_for(spec, law, jobs[index][2]))
                members.append(index)
            except ValueError as error:  # gains the law refuses: as the single run would raise
                results[index] = error
        if not members:
            return
        try:
            batch = simulate_batch(
                spec.plant_for(trajectory),
                controllers,
                trajectory.trajectory,
                sensors=spec.sensors,
                dt=spec.integrator_step,
                seeds=[spec.noise_seed] * len(members),
                method=spec.method,
                workers=1,
            )
        except ValueError:  # each run alone raises (or not) as it would
            for index in members:
                single(index)
            return
        for index, result in zip(members, batch):
            results[index] = result

    if workers > 1 and len(units) > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(run, units))
    else:
        for unit in units:
            run(unit)
    return results  # type: ignore[return-value]


def _lanes_take(spec: ExperimentSpec, job: RunJob) -> bool:
    """Whether the lanes run this job's stand, law and trajectory (every gain set of them
    alike: the lanes refuse by plant, sensors and estimator, never by gains)."""
    from famsim.lanes import lane_run
    from famsim.simulate import steps_per_sample

    law, trajectory, gains = job
    try:
        controller = controller_for(spec, law, gains)
        samples = steps_per_sample(trajectory.trajectory.duration, controller.sample_period, "run duration")
        ready = lane_run(
            spec.plant_for(trajectory),
            controller,
            trajectory.trajectory,
            spec.sensors,
            spec.integrator_step,
            spec.noise_seed,
            spec.method,
            samples,
        )
    except ValueError:  # the single runs say why
        return False
    return not isinstance(ready, str)


def run_metrics(
    trajectory: TrajectorySpec,
    result: ClosedLoopResult,
    *,
    command_limit: float | None = None,
    valve_bandwidth: float = 0.0,
) -> dict[str, float | None]:
    """The metrics of one run in SI (keys of :data:`famsim.experiments.spec.METRIC_UNITS`);
    with ``command_limit`` [V] also the command activity (:func:`famsim.metrics.command_activity`,
    the high-frequency share above ``valve_bandwidth`` [Hz])."""
    if result.record.shape[0] < 2:
        return {}
    time_ = result.time
    step = trajectory.step
    if step is not None and not (time_[0] <= step[0] <= time_[-1]):
        step = None
    if step is not None:  # lag and settling from where the muscle is when the command comes
        start = int(np.searchsorted(time_, step[0]))
        step = (step[0], float(result.contraction[start]), step[2])
        if step[1] == step[2]:
            step = None
    metrics = tracking_metrics(
        time_,
        result.contraction,
        result.desired,
        result.desired_velocity,
        rest_min_duration=trajectory.rest_min_duration,
        step=step,
    ).to_dict()
    if trajectory.step is not None:
        start, initial, final = trajectory.step
        after = time_ >= start
        if after.any():  # a run that failed before the step has no overshoot to report
            direction = 1.0 if final >= initial else -1.0
            metrics["overshoot_m"] = float(max(0.0, np.max(direction * (result.contraction[after] - final))))
    if trajectory.pushes is not None:
        pushed = np.abs(result.tension) > 0.1 * trajectory.pushes.max_force
        if np.count_nonzero(pushed) > 10:
            fit = apparent_stiffness(-result.error[pushed], result.tension[pushed])
            metrics["apparent_stiffness_n_per_m"] = fit.stiffness
    if command_limit is not None:
        metrics.update(
            command_activity(
                time_, result.command, limit=command_limit, valve_bandwidth=valve_bandwidth
            ).to_dict()
        )
    return metrics


def command_limit(spec: ExperimentSpec, gains: Gains) -> float:
    """[V] the limit a run's command saturates at: the tighter of the law's and the valve's."""
    return min(gains.max_command, spec.plant.valve.max_command)


def gains_key(gains: Gains) -> tuple:
    """Every field of ``gains`` by its exact bits (floats as their 8 bytes: -0.0 is not 0.0,
    and NaN is itself), for finding a run with the same inputs."""
    return tuple(
        np.float64(value).tobytes() if isinstance(value, float) else value
        for value in dataclasses.astuple(gains)
    )


HELD_CANDIDATES = 4
"""Candidates (:meth:`RememberedRuns.candidate`) of one law held at once, the best by RMS: a
global stage scores all its sets before it judges them, best first, and holding every run of
it would hold ``starts`` runs at once (a file may ask for 1,000; each run holds its whole
record). A set beyond the best few that becomes the record has its final runs made again:
the same numbers, a run more each."""


class RememberedRuns:
    """Closed-loop results of one experiment's tuning kept for its final runs.

    A run is deterministic: the same stand, law, trajectory and gains give the same result to
    the bit (the noise is seeded by the file). The final runs with the tuned gains repeat the
    runs the tuning made with them (on its ``tune_on`` trajectory, and on the others its
    checks ran them on), and a run with the seed's gains on ``tune_on`` repeats the tuning's
    start when the start is the seed's gains: those results are taken from here instead of
    run again. Kept per law: the start's run on ``tune_on`` and the runs of the set that is
    the tuning's record (replaced when the record moves); a candidate (a run within the
    limits better than the record) is held only until the search has judged it, at most
    :data:`HELD_CANDIDATES` of a law at once (the best). One :func:`run_experiment` call's
    store: never shared between experiments or reproductions.

    An abandoned run (the tuning's ``abandon``) is never held: it is not accepted, so it is
    never a candidate, the record or a check; the start's run is the global stage's, which
    runs whole. So the final runs taken from here are the same with and without it. Nor is a
    check stopped early (``tune_law``'s checks in stages) ever held: it stops only at a
    rejection, and a rejected set's runs are dropped whether or not its other trajectories ran.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._starts: dict[tuple[str, str, tuple], ClosedLoopResult] = {}
        self._records: dict[str, tuple[tuple, float, dict[str, ClosedLoopResult]]] = {}
        self._candidates: dict[tuple[str, tuple], tuple[float, dict[str, ClosedLoopResult]]] = {}

    def keep_start(self, law: str, trajectory: str, gains: Gains, result: ClosedLoopResult) -> None:
        """The tuning's run of its start (which may be the seed's gains)."""
        with self._lock:
            self._starts[(law, trajectory, gains_key(gains))] = result

    def candidate(
        self, law: str, trajectory: str, gains: Gains, rms: float, result: ClosedLoopResult
    ) -> None:
        """A tuning run within the limits with ``rms`` [m]: held if it beats the record so far,
        until it is judged (it becomes the record, or its check on another trajectory rejects it)."""
        with self._lock:
            if rms < self._records.get(law, ((), math.inf, {}))[1]:
                self._candidates[(law, gains_key(gains))] = (rms, {trajectory: result})
                held = [key for key in self._candidates if key[0] == law]
                if len(held) > HELD_CANDIDATES:  # the worst goes: run again if it is ever the record
                    del self._candidates[max(held, key=lambda key: self._candidates[key][0])]

    def held_results(self) -> int:
        """How many closed-loop results are held (starts, records' runs and candidates' runs)."""
        with self._lock:
            return (
                len(self._starts)
                + sum(len(results) for _, _, results in self._records.values())
                + sum(len(results) for _, results in self._candidates.values())
            )

    def checked(self, law: str, gains: Gains, results: dict[str, ClosedLoopResult], accepted: bool) -> None:
        """The candidate's runs on the other trajectories, or its end when they reject it."""
        with self._lock:
            key = (law, gains_key(gains))
            if not accepted:
                self._candidates.pop(key, None)
            elif key in self._candidates:
                self._candidates[key][1].update(results)

    def record(self, law: str, gains: Gains, rms: float) -> None:
        """``gains``, with ``rms`` [m], is the law's record now: its runs kept in place of the
        old record's, and the candidates it beats dropped."""
        with self._lock:
            key = gains_key(gains)
            _, results = self._candidates.pop((law, key), (rms, {}))
            self._records[law] = (key, rms, results)
            for name in [k for k, (r, _) in self._candidates.items() if k[0] == law and r >= rms]:
                del self._candidates[name]

    def take(self, law: str, trajectory: str, gains: Gains) -> ClosedLoopResult | None:
        """The kept result of this run if there is one (each given once), else None."""
        key = gains_key(gains)
        with self._lock:
            result = self._starts.pop((law, trajectory, key), None)
            if result is None and law in self._records and self._records[law][0] == key:
                result = self._records[law][2].pop(trajectory, None)
            return result


def outcome_of(
    spec: ExperimentSpec,
    law: LawRun,
    trajectory: TrajectorySpec,
    gains: Gains,
    gains_kind: str,
    remembered: RememberedRuns | None = None,
    *,
    result: ClosedLoopResult | ValueError | None = None,
) -> RunOutcome:
    """One run's outcome; its result taken from ``remembered`` when the tuning made the same
    run (:class:`RememberedRuns`), or given (``result``: the run's result or the ValueError
    it raised, from :func:`simulate_many`), run here otherwise."""
    if result is None and remembered is not None:
        result = remembered.take(law.name, trajectory.name, gains)
    try:
        if isinstance(result, ValueError):
            raise result
        if result is None:
            result = simulate(spec, law, trajectory, gains)
    except ValueError as error:  # a start the plant cannot rest at, say: recorded, not raised
        return RunOutcome(spec.name, law.name, trajectory.name, gains_kind, gains, "refused", str(error), {})
    status = result.status.name.lower()
    return RunOutcome(
        spec.name,
        law.name,
        trajectory.name,
        gains_kind,
        gains,
        status,
        result.message,
        run_metrics(
            trajectory, result, command_limit=command_limit(spec, gains), valve_bandwidth=spec.valve_bandwidth
        ),
        result,
    )


def _judged(
    spec: ExperimentSpec, trajectory: TrajectorySpec, result: ClosedLoopResult, gains: Gains
) -> Evaluation:
    """A tuning run's score: its time-averaged RMS error (the number results.json reports)
    and how far its command goes over :data:`LIMITS` (none on a trajectory that demands it).
    An abandoned run (``stop_at_rms``) scores its lower bound, labelled abandoned."""
    if result.status == Status.ABANDONED:
        so_far = 0.0  # the part made so far against the limits: a guess, for ordering a losing pair
        if not trajectory.demands_saturation and result.record.shape[0] >= 2:
            so_far, _ = LIMITS.violations(_activity(spec, result, gains))
        return Evaluation(
            result.rms_error_bound,
            0.0,
            f"{trajectory.name}: {result.message}",
            abandoned=True,
            ran=result.failure_time / trajectory.trajectory.duration,
            excess_so_far=so_far,
        )
    if not result.ok:
        return Evaluation(math.inf, math.inf, f"the run failed: {result.message}")
    rms = rms_error(result.error, time=result.time)
    if trajectory.demands_saturation:
        return Evaluation(rms)
    excess, reason = LIMITS.violations(_activity(spec, result, gains))
    return Evaluation(rms, excess, f"{trajectory.name}: {reason}" if reason else "")


def _activity(spec: ExperimentSpec, result: ClosedLoopResult, gains: Gains) -> dict[str, float | None]:
    """The command activity of a run's record (:func:`famsim.metrics.command_activity`)."""
    return command_activity(
        result.time, result.command, limit=command_limit(spec, gains), valve_bandwidth=spec.valve_bandwidth
    ).to_dict()


class StagedChecks:
    """One law's checks of gain sets on the other trajectories (``others``, names in the
    file's order), in stages, and each set's judged runs kept (:func:`tune_law`).

    :meth:`check` runs first, alone, the trajectory that rejected the law's last rejected
    set (the rejections of a law come mostly from one: ham-position's square-22, say); if
    that rejects the set by enough to settle it (``settled``, from :func:`tune`'s
    ``verify_in_stages``: its penalised error already at or above the set's move
    threshold) the others are not run; otherwise the rest run together. The answer is the
    worst over the trajectories judged, taken in the file's order (the first of equal
    excesses, the last failed run), so a check run whole answers what it would without
    stages, whatever order its runs came in.

    Each set's judged runs are kept (the same gains give the same runs). A check stopped
    early holds a lower bound of the worst excess: it is given again only while ``settled``
    says it settles the set; asked under a looser threshold (or with none) it runs the
    trajectories not run yet and answers the worst of all. A set any trajectory rejects is
    rejected for good, so a check stopped early is never accepted.

    Measured on :func:`run_experiment`, 2026-12-16, 2 shared cores, staged and whole
    alternated four times: ham-position (4 other trajectories) makes 89 check runs against
    116 (9 of its 38 checks stopped after square-22, 3 runs saved each; none completed
    later), process CPU 5.40-6.35 s against 6.06-6.36 s, wall 3.97-4.87 s against
    3.62-3.85 s (the lone first stage leaves a thread idle); ham-impedance saves none (each
    law's one rejection is its first, with no trajectory remembered yet): 2.75-2.86 s
    against 2.75-2.94 s.
    """

    def __init__(self, others: Sequence[str]) -> None:
        self.others = list(others)
        self._judged: dict[tuple, dict[str, Evaluation]] = {}
        self.last_rejecting = ""  # the trajectory that rejected the last rejected set
        self.runs = 0  # runs made

    def check(
        self,
        key: tuple,
        run: Callable[[list[str]], dict[str, Evaluation]],
        settled: Callable[[Evaluation], bool] | None = None,
    ) -> Evaluation:
        """The worst evaluation of set ``key`` on the other trajectories; ``run(names)``
        makes and judges those runs together (raising ValueError for gains refused), and
        ``settled`` (None: run them all at once) says whether a rejection found settles it.
        A check stopped early says so in its ``reason``."""
        judged = self._judged.setdefault(key, {})
        missing = [name for name in self.others if name not in judged]
        first = [name for name in missing if name == self.last_rejecting]
        rest = [name for name in missing if name not in first]
        for stage in [first, rest] if settled is not None and first and rest else [missing]:
            if settled is not None and judged and settled(self._worst(judged)[1]):
                break  # the runs so far settle it: the worst excess is at least theirs
            if stage:
                made = run(stage)
                judged.update(made)
                self.runs += len(made)
        name, worst = self._worst(judged)
        if not worst.accepted:
            self.last_rejecting = name
        unrun = len(self.others) - len(judged)
        if unrun:  # stopped early: its excess a lower bound of the worst
            others = "1 other trajectory" if unrun == 1 else f"{unrun} other trajectories"
            return dataclasses.replace(
                worst,
                reason=f"{worst.reason} ({others} not run: already too far over the limits to beat the best)",
            )
        return worst

    def _worst(self, judged: dict[str, Evaluation]) -> tuple[str, Evaluation]:
        name, worst = "", Evaluation(0.0)
        for other in self.others:
            value = judged.get(other)
            if value is not None and (value.excess > worst.excess or not math.isfinite(value.rms_error_m)):
                name, worst = other, value
        return name, worst


def tune_law(
    spec: ExperimentSpec,
    law: LawRun,
    workers: int = 2,
    on_evaluation: Callable[[int], None] | None = None,
    remembered: RememberedRuns | None = None,
    *,
    lanes: bool = True,
    speculate: bool = False,
    abandon: bool = True,
    stage_checks: bool = True,
) -> TuningResult:
    """Tune ``law`` on the experiment's ``tune_on`` trajectory: RMS error within the command
    limits (:mod:`famsim.experiments.tuning`), a global stage of ``law.tuning_starts`` sets,
    and every set the search keeps checked on the file's other trajectories that do not
    demand saturation. With ``remembered``, the runs the final runs will repeat are kept
    there (:class:`RememberedRuns`); the tuning is the same. The sets the search scores
    together run through :func:`simulate_many` (in lanes where they pay; ``lanes`` False:
    singly); ``speculate`` scores each round's steps ahead (:func:`tune`); ``abandon`` stops
    the search's runs that cannot change it (:func:`tune`; the closed loop's ``stop_at_rms``);
    ``stage_checks`` verifies in stages (below; :func:`tune`'s ``verify_in_stages``). None of
    them changes the tuned gains or the search's decisions.

    Checks in stages: a set the search would keep is checked first on the other trajectory
    that last rejected one of the law's sets (alone: the rejections of a law come mostly
    from one trajectory, ham-position's square-22 say), and if that rejects it by enough to
    settle it (:func:`tune`: its penalised error already at or above the set's move
    threshold) the others are not run; otherwise the rest run together and the worst of all
    is the answer, as without stages (the same one: the worst is taken over the trajectories
    in the file's order, whatever order they ran in). A set any trajectory rejects is
    rejected for good, so its candidate's runs are dropped (:meth:`RememberedRuns.checked`)
    whether it was checked whole or not, and only an accepted set, always checked whole in
    one call, gives its runs there.

    The search comes back to sets it has run (a step down after a step up, a walk's run
    ahead): the same gains give the same run, so each set's score is kept and given again.
    An abandoned score is only a lower bound, valid for any bound at or below it: a set the
    search comes back to with a looser bound (above the score's lower bound: the second
    restart's origin worse than the first restart's end, say) runs again, with the new
    bound. Likewise each set's check keeps the judged run of every other trajectory it made:
    a check stopped early is a lower bound of the worst excess, given again only while it
    settles the set; asked under a looser threshold it runs the trajectories it had not
    run and answers the worst of all."""
    trajectory = spec.trajectory(spec.tune_on)
    others = [t for t in spec.trajectories if t.name != spec.tune_on and not t.demands_saturation]

    # the search comes back to sets it has run (a step down after a step up, a walk's run ahead):
    # the same gains give the same run, so each set's score is computed once
    scores: dict[tuple, Evaluation] = {}
    checks = StagedChecks([t.name for t in others])

    def known(key: tuple, stop: float) -> bool:
        """Whether the kept score of ``key`` answers a run with bound ``stop`` [m]: a whole
        run's always, an abandoned one's only if its lower bound is at or above ``stop``."""
        return key in scores and (not scores[key].abandoned or scores[key].rms_error_m >= stop)

    def objective(gains: Gains, stop: float = math.inf) -> Evaluation:
        key = gains_key(gains)
        if not known(key, stop):
            scores[key] = _objective(gains, stop)
        return scores[key]

    def objective_many(candidates: list[Gains], stops: Sequence[float] | None = None) -> list[Evaluation]:
        """The batch objective: what ``objective`` gives each set (FAILED for a set the law
        refuses), the sets not scored before (or abandoned below their bound, ``stops`` [m],
        default inf) run together."""
        keys = [gains_key(gains) for gains in candidates]
        stops = [math.inf] * len(candidates) if stops is None else list(stops)
        fresh: dict[tuple, tuple[Gains, float]] = {}
        for key, gains, stop in zip(keys, candidates, stops):
            if not known(key, stop):  # a set twice runs once, with the looser bound
                first, earlier = fresh.get(key, (gains, stop))
                fresh[key] = (first, max(stop, earlier))
        runs = simulate_many(
            spec,
            [(law, trajectory, g) for g, _ in fresh.values()],
            workers=workers,
            lanes=lanes,
            stops=[stop for _, stop in fresh.values()],
        )
        for (key, (gains, _)), result in zip(fresh.items(), runs):
            scores[key] = FAILED if isinstance(result, ValueError) else _scored(gains, result)
        return [scores[key] for key in keys]

    def verify(gains: Gains, settled: Callable[[Evaluation], bool] | None = None) -> Evaluation:
        """The worst of ``gains``' runs on the other trajectories (:class:`StagedChecks`)."""
        ran: dict[str, ClosedLoopResult] = {}

        def run(names: list[str]) -> dict[str, Evaluation]:
            stage = [t for t in others if t.name in names]
            ran.update(_verify(gains, stage))
            return {t.name: _judged(spec, t, ran[t.name], gains) for t in stage}

        worst = checks.check(gains_key(gains), run, settled)
        if remembered is not None:
            remembered.checked(law.name, gains, ran, worst.accepted)
        return worst

    def _objective(gains: Gains, stop: float = math.inf) -> Evaluation:
        return _scored(gains, simulate(spec, law, trajectory, gains, stop_at_rms=stop))

    def _scored(gains: Gains, result: ClosedLoopResult) -> Evaluation:
        judged = _judged(spec, trajectory, result, gains)
        if remembered is not None:
            if gains is law.tuning_start:
                remembered.keep_start(law.name, trajectory.name, gains, result)
            if judged.accepted:
                remembered.candidate(law.name, trajectory.name, gains, judged.rms_error_m, result)
        return judged

    def _verify(gains: Gains, stage: list[TrajectorySpec]) -> dict[str, ClosedLoopResult]:
        """The results of ``gains`` on the ``stage``'s trajectories, run together."""
        runs = simulate_many(spec, [(law, t, gains) for t in stage], workers=workers, lanes=lanes)
        refusal = next((run for run in runs if isinstance(run, ValueError)), None)
        if refusal is not None:  # the tuning counts the gains refused
            if remembered is not None:
                remembered.checked(law.name, gains, {}, False)
            raise refusal
        return {t.name: r for t, r in zip(stage, runs)}

    return tune(
        objective,
        law.tuning_start,
        law.tuning_free,
        workers=workers,
        on_evaluation=on_evaluation,
        max_evaluations=law.tuning_evaluations,
        starts=law.tuning_starts,
        seed=spec.noise_seed,
        restarts=2,
        verify=verify if others else None,
        on_record=None
        if remembered is None
        else (lambda gains, evaluation: remembered.record(law.name, gains, evaluation.rms_error_m)),
        evaluate_many=objective_many,
        speculate=speculate,
        abandon=abandon,
        verify_in_stages=stage_checks,
    )


def _gain_sets(law: LawRun) -> int:
    return 1 + (law.seed_gains is not None) + (law.seed_units_gains is not None)


def work_units(spec: ExperimentSpec) -> int:
    """Units of progress of :func:`run_experiment`: tuning evaluations and runs."""
    runs = sum(_gain_sets(law) * len(spec.trajectories) for law in spec.laws)
    return sum(law.tuning_evaluations for law in spec.laws) + runs


def warm_started(spec: ExperimentSpec, tunings: dict[str, TuningResult], evaluations: int) -> ExperimentSpec:
    """``spec`` with each law's tuning starting where ``tunings`` (another stand's) ended,
    with a budget of ``evaluations`` runs and a small global stage: the short re-tuning of
    a law on a changed stand (the calibrated one, :mod:`famsim.calibrate`)."""
    laws = tuple(
        dataclasses.replace(
            law,
            tuning_start=tunings[law.name].gains if law.name in tunings else law.tuning_start,
            tuning_evaluations=min(law.tuning_evaluations, evaluations),
            tuning_starts=min(law.tuning_starts, 4),
        )
        for law in spec.laws
    )
    return dataclasses.replace(spec, laws=laws)


def run_experiment(
    spec: ExperimentSpec,
    *,
    workers: int = 2,
    on_progress: Callable[[int, str], None] | None = None,
    lanes: bool = True,
    speculate: bool = False,
    abandon: bool = True,
    stage_checks: bool = True,
) -> ExperimentOutcome:
    """Tune every law, then run every (law, trajectory) with seed, seed-units and tuned gains.

    ``on_progress(units, what)`` is called as work completes (units sum to
    :func:`work_units` at most). Runs known together go in lanes where they pay
    (:func:`simulate_many`; ``lanes`` False: every run singly); ``speculate`` scores each
    tuning round's steps ahead and ``abandon`` stops the tuning's runs that cannot change it
    (:func:`famsim.experiments.tuning.tune`), and ``stage_checks`` checks the sets on the
    other trajectories in stages (:func:`tune_law`). None of them changes a tuned gain or a
    final run's number (only the tuning history's abandoned entries and checks stopped early
    differ).
    """
    started = time.perf_counter()
    tunings: dict[str, TuningResult] = {}
    remembered = RememberedRuns()
    for law in spec.laws:
        done = 0

        budget = law.tuning_evaluations

        def advanced(evaluations: int, law: LawRun = law, budget: int = budget) -> None:
            nonlocal done
            if on_progress is not None and evaluations > done:
                on_progress(min(evaluations, budget) - min(done, budget), f"tuning {spec.name}/{law.name}")
            done = evaluations

        tunings[law.name] = tune_law(
            spec,
            law,
            workers,
            advanced,
            remembered,
            lanes=lanes,
            speculate=speculate,
            abandon=abandon,
            stage_checks=stage_checks,
        )
        if on_progress is not None and done < budget:
            on_progress(budget - done, f"tuned {spec.name}/{law.name}")
    jobs = []
    for law in spec.laws:
        for trajectory in spec.trajectories:
            if law.seed_gains is not None:
                jobs.append((law, trajectory, law.seed_gains, SEED))
            if law.seed_units_gains is not None:
                jobs.append((law, trajectory, law.seed_units_gains, SEED_UNITS))
            jobs.append((law, trajectory, tunings[law.name].gains, TUNED))

    # the runs the tuning made are taken from `remembered`; the others run together
    given = [remembered.take(law.name, trajectory.name, gains) for law, trajectory, gains, _ in jobs]
    missing = [index for index, result in enumerate(given) if result is None]
    made = simulate_many(spec, [jobs[index][:3] for index in missing], workers=workers, lanes=lanes)
    for index, result in zip(missing, made):
        given[index] = result

    def judged(index: int) -> RunOutcome:
        outcome = outcome_of(spec, *jobs[index], result=given[index])
        if on_progress is not None:
            on_progress(1, f"{spec.name}/{outcome.law}/{outcome.trajectory} ({outcome.gains_kind})")
        return outcome

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        runs = list(pool.map(judged, range(len(jobs))))
    return ExperimentOutcome(spec, runs, tunings, time.perf_counter() - started)
