"""Turning a sweep into runs and running them: here on threads, or on a Dask cluster.

:func:`expand` lists every run of a sweep as a :class:`RunCase` (small: ids, seed and the
drawn values). :func:`execute` runs one case and returns its table row. Both backends call
the same :func:`execute`, so a row does not depend on where it ran:

- the embedded default runs the cases on a thread pool in this process (the compiled
  closed loop releases the GIL, so threads use every core; no server is started);
- with a scheduler address, chunks of cases go to an existing Dask cluster
  (``distributed.Client``), whose workers need famsim installed.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from famsim.closed_loop import ClosedLoopResult, simulate_closed_loop
from famsim.control.controller import Controller, Gains
from famsim.experiments.run import run_metrics
from famsim.experiments.spec import METRIC_UNITS, ExperimentSpec, LawRun, TrajectorySpec
from famsim.faults import Fault, SafeRange, first_excursion
from famsim.params import PlantParameters
from famsim.signal import SensorSettings
from famsim.sweep.spec import SweepSpec, apply_values

CONNECT_TIMEOUT = "5s"  # to reach a scheduler; a live one answers in milliseconds


class SweepError(RuntimeError):
    """A sweep could not be carried out (e.g. the Dask scheduler cannot be reached)."""


@dataclass(frozen=True)
class RunCase:
    """One run of a sweep: its id (its row), grid point, Monte Carlo sample, law run name,
    scenario name, sensor-noise seed and the varied fields' values (SI)."""

    run_id: int
    point: int
    sample: int
    law: str
    scenario: str
    noise_seed: int
    values: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class SweepContext:
    """What every run of a sweep shares; sent once to each Dask worker."""

    experiment: ExperimentSpec
    trajectory: TrajectorySpec
    plant: PlantParameters  # the stand with the trajectory's pushes, before the varied fields
    laws: dict[str, LawRun]
    gains: dict[str, Gains]
    scenarios: dict[str, tuple[Fault, ...]]
    safe_overrides: dict[str, float]  # the file's [safe] limits; the rest follow each drawn stand
    tolerance: dict[str, float]
    # each law's controller by its gains, made once (its filters are designed when it is made)
    controllers: dict[tuple[str, Gains], Controller] = field(default_factory=dict, compare=False, repr=False)


def make_context(spec: SweepSpec, gains: dict[str, Gains]) -> SweepContext:
    return SweepContext(
        experiment=spec.experiment,
        trajectory=spec.trajectory,
        plant=spec.experiment.plant_for(spec.trajectory),
        laws={law.name: law for law in spec.laws},
        gains=dict(gains),
        scenarios={scenario.name: scenario.faults for scenario in spec.scenarios},
        safe_overrides=dict(spec.safe_overrides),
        tolerance=dict(spec.tolerance),
    )


def expand(spec: SweepSpec) -> list[RunCase]:
    """Every run of the sweep, in run-id order: grid point, then sample, then law, then scenario.

    Sample ``s`` draws its values and its sensor-noise seed from the sweep's seed and ``s``
    alone (``SeedSequence(seed, spawn_key=(s,))``), so draws do not depend on the order runs
    are carried out in, and every grid point, law and scenario of a sample meets the same
    plant and noise: comparisons along every axis are paired.
    """
    grid = spec.grid_variations
    random = spec.random_variations
    points = list(itertools.product(*[v.values for v in grid])) if grid else [()]
    draws = []
    for sample in range(spec.samples):
        sequence = np.random.SeedSequence(spec.seed, spawn_key=(sample,))
        values_sequence, noise_sequence = sequence.spawn(2)
        rng = np.random.default_rng(values_sequence)
        draws.append(
            (tuple((v.field, v.draw(rng)) for v in random), int(noise_sequence.generate_state(1)[0]))
        )
    cases = []
    for point, grid_values in enumerate(points):
        for sample in range(spec.samples):
            drawn, noise_seed = draws[sample]
            values = tuple((v.field, float(x)) for v, x in zip(grid, grid_values)) + drawn
            for law in spec.laws:
                for scenario in spec.scenarios:
                    cases.append(
                        RunCase(len(cases), point, sample, law.name, scenario.name, noise_seed, values)
                    )
    return cases


def stand_of(context: SweepContext, case: RunCase) -> tuple[PlantParameters, SensorSettings, Gains]:
    """The case's plant (its valve's lag included), sensors and gains: the experiment's,
    with the case's drawn and gridded values."""
    return apply_values(context.plant, context.experiment.sensors, context.gains[case.law], dict(case.values))


def controller_of(context: SweepContext, law_name: str, gains: Gains) -> Controller:
    """The law's controller with ``gains``: made on first use and kept, so that the runs of a
    sweep that share their gains share one controller (its filters designed once). The
    controller keeps the law's nominal model: the varied stand is what it does not know."""
    key = (law_name, gains)
    controller = context.controllers.get(key)
    if controller is None:
        law, experiment = context.laws[law_name], context.experiment
        controller = Controller(
            law.law, gains, experiment.sample_period, experiment.estimator, model=law.model
        )
        (
            controller.filter_coefficients(),
            controller.gain_vector(),
            controller.model_tree(),
        )  # made now, read after
        if len(context.controllers) >= 256:  # gains drawn per run: keep the memory bounded
            context.controllers.clear()
        controller = context.controllers.setdefault(key, controller)
    return controller


def simulate_case(
    context: SweepContext,
    case: RunCase,
    stand: tuple[PlantParameters, SensorSettings, Gains] | None = None,
) -> ClosedLoopResult:
    """The closed-loop run of one case (raises ValueError for a stand the run refuses, e.g. a
    drawn plant that cannot rest where the trajectory starts); ``stand``: the case's
    :func:`stand_of`, when the caller has it already."""
    experiment = context.experiment
    plant, sensors, gains = stand_of(context, case) if stand is None else stand
    controller = controller_of(context, case.law, gains)
    return simulate_closed_loop(
        plant,
        controller,
        context.trajectory.trajectory,
        sensors=sensors,
        dt=experiment.integrator_step,
        seed=case.noise_seed,
        method=experiment.method,
        faults=context.scenarios[case.scenario],
    )


RESULT_COLUMNS: dict[str, str] = {
    "status": "",
    "message": "",
    "failure_time_s": "s",
    "safe": "",
    "excursion_time_s": "s",
    "excursion_quantity": "",
    "excursion_reason": "",
    "in_tolerance": "",
    "command_finite": "",
    "command_within_limit": "",
    "max_abs_command_v": "V",
}
"""Columns of a run's outcome after its parameters, with their SI units ("" for none)."""


def _finite_or_none(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def execute(context: SweepContext, case: RunCase) -> dict[str, Any]:
    """Run one case; its row of the sweep's table (JSON-able, SI, ``None`` for missing)."""
    try:
        stand = stand_of(context, case)
        result = simulate_case(context, case, stand)
    except Exception as error:  # noqa: BLE001 - a bug in one run is recorded, not allowed to lose the sweep
        return row_of(context, case, error=error)
    return row_of(context, case, stand, result)


def row_of(
    context: SweepContext,
    case: RunCase,
    stand: tuple[PlantParameters, SensorSettings, Gains] | None = None,
    result: ClosedLoopResult | None = None,
    error: Exception | None = None,
) -> dict[str, Any]:
    """The case's row from its run's ``result`` on ``stand``, or from the ``error`` that
    stopped it (a ValueError: the run was refused; anything else: an error)."""
    row: dict[str, Any] = {
        "run_id": case.run_id,
        "point": case.point,
        "sample": case.sample,
        "law": case.law,
        "scenario": case.scenario,
        "seed": case.noise_seed,
    }
    row.update({name: value for name, value in case.values})
    outcome = dict.fromkeys(RESULT_COLUMNS)
    metrics: dict[str, float | None] = {}
    if isinstance(error, ValueError):
        outcome.update(
            status="refused", message=str(error), in_tolerance=False
        )  # not run: neither safe nor not
    elif error is not None:
        outcome.update(status="error", message=f"{type(error).__name__}: {error}", in_tolerance=False)
    else:
        assert stand is not None and result is not None
        plant, _, gains = stand
        metrics = run_metrics(
            context.trajectory,
            result,
            command_limit=min(gains.max_command, plant.valve.max_command),
            valve_bandwidth=plant.valve.bandwidth,
        )
        # the default limits follow the drawn stand (its supply pressure, say); the file's override them
        safe = dataclasses.replace(SafeRange.for_plant(plant), **context.safe_overrides)
        excursion = first_excursion(result, safe)
        commands = result.command
        limit = min(gains.max_command, plant.valve.max_command)
        finite = bool(np.all(np.isfinite(commands)))
        outcome.update(
            status=result.status.name.lower(),
            message=result.message,
            failure_time_s=_finite_or_none(result.failure_time),
            safe=excursion is None,
            excursion_time_s=None if excursion is None else _finite_or_none(excursion.time),
            excursion_quantity=None if excursion is None else excursion.quantity,
            excursion_reason=None if excursion is None else excursion.reason,
            command_finite=finite,
            command_within_limit=bool(finite and np.all(np.abs(commands) <= limit * (1 + 1e-12))),
            max_abs_command_v=_finite_or_none(np.max(np.abs(commands))) if commands.size else None,
        )
        within = all(
            metrics.get(name) is not None and abs(metrics[name]) <= bound  # type: ignore[arg-type]
            for name, bound in context.tolerance.items()
        )
        outcome["in_tolerance"] = bool(result.ok and excursion is None and within)
    row.update(outcome)
    row.update({name: _finite_or_none(metrics.get(name)) for name in METRIC_UNITS})
    return row


LANE_WIDTH = 64
"""Runs per lock-step batch (:mod:`famsim.lanes`) when a sweep runs here (on Dask, a batch is
at most a chunk, ``chunk_size`` runs); 0 or 1: every run alone. The lanes' rows are the
single runs' to the last bit (tests/sweep)."""

LANE_RECORD_BYTES = 256 * 2**20
"""[bytes] the most a batch's records may hold: a batch of long runs gets fewer lanes
(64 lanes of a 20 s run at 1 kHz hold 154 MB; a run alone holds 1/64 of it)."""


def lane_batches(context: SweepContext, cases: Sequence[RunCase], width: int) -> list[list[RunCase]]:
    """``cases`` in batches of at most ``width`` that share their law and scenario (what a
    batch of lanes must share besides its stands' model codes), each in run-id order. A group
    whose runs cannot be lanes (a scenario with faults, or a first run the lanes refuse: a
    model term they do not have, the exact-state estimator, ...) goes a run a batch, so that
    it keeps every thread."""
    groups: dict[tuple[str, str], list[RunCase]] = {}
    for case in cases:
        groups.setdefault((case.law, case.scenario), []).append(case)
    batches: list[list[RunCase]] = []
    for group in groups.values():
        size = width if _fits_lanes(context, group[0]) else 1
        batches += [group[start : start + size] for start in range(0, len(group), size)]
    return batches


def _lane_ready(context: SweepContext, case: RunCase) -> tuple[Any, Any, int]:
    """``(ready, stand, samples)``: the case prepared for the lanes (a
    :func:`famsim.lanes.lane_run`, or a string saying why not) with its drawn stand and its
    sample count."""
    from famsim import lanes
    from famsim.simulate import steps_per_sample

    if context.scenarios[case.scenario]:
        return "faults", None, 0
    try:
        stand = stand_of(context, case)
        plant, sensors, gains = stand
        controller = controller_of(context, case.law, gains)
        period = controller.sample_period
        steps_per_sample(period, context.experiment.integrator_step, "controller sample period")
        samples = steps_per_sample(context.trajectory.trajectory.duration, period, "run duration")
        ready = lanes.lane_run(
            plant,
            controller,
            context.trajectory.trajectory,
            sensors,
            context.experiment.integrator_step,
            case.noise_seed,
            context.experiment.method,
            samples,
        )
    except Exception:  # noqa: BLE001 - the single run says why, in its own words
        return "not prepared", None, 0
    return ready, stand, samples


def _fits_lanes(context: SweepContext, case: RunCase) -> bool:
    return not isinstance(_lane_ready(context, case)[0], str)


def execute_lanes(
    context: SweepContext, cases: Sequence[RunCase], width: int | None = None
) -> list[dict[str, Any]]:
    """The rows of ``cases``, in their order: those that fit the lanes (no faults, a stand and
    controller :func:`famsim.lanes.lane_run` accepts) run in lock step, ``width`` at a time
    (default :data:`LANE_WIDTH`), grouped by what a batch must share; the others, and any
    case whose preparation fails (its row is then the single run's refusal or error), run
    alone through :func:`execute`. Every row is the single run's."""
    from famsim import lanes
    from famsim.closed_loop import RECORD_COLUMNS

    width = LANE_WIDTH if width is None else width
    if width < 2 or len(cases) < 2:
        return [execute(context, case) for case in cases]
    trajectory = context.trajectory.trajectory
    dt, method = context.experiment.integrator_step, context.experiment.method
    rows: dict[int, dict[str, Any]] = {}
    groups: dict[tuple, list[tuple[RunCase, tuple, Any]]] = {}
    longest: dict[tuple, int] = {}
    for case in cases:
        ready, stand, samples = _lane_ready(context, case)
        if isinstance(ready, str):
            rows[case.run_id] = execute(context, case)
        else:
            groups.setdefault(ready.key, []).append((case, stand, ready))
            longest[ready.key] = max(longest.get(ready.key, 0), samples)
    for key, members in groups.items():
        lane_bytes = (longest[key] + 1) * RECORD_COLUMNS * 8
        size = max(2, min(width, LANE_RECORD_BYTES // lane_bytes))
        for start in range(0, len(members), size):
            part = members[start : start + size]
            first_case, first_stand, first = part[0]
            try:
                results = lanes.run_batch(
                    [ready for _, _, ready in part], trajectory, first_stand[1], dt, method, first.key[-1]
                )
            except Exception:  # noqa: BLE001 - a failing batch: its runs alone record what went wrong
                results = None
            for index, (case, stand, _) in enumerate(part):
                rows[case.run_id] = (
                    execute(context, case)
                    if results is None
                    else row_of(context, case, stand, results[index])
                )
    return [rows[case.run_id] for case in cases]


def run_chunk(context: SweepContext, cases: Sequence[RunCase]) -> list[dict[str, Any]]:
    """Rows of a chunk of cases (the unit of work a Dask worker gets), in lanes where they fit
    (:func:`execute_lanes`)."""
    return execute_lanes(context, cases)


def chunks(cases: Sequence[RunCase], size: int) -> list[list[RunCase]]:
    return [list(cases[start : start + size]) for start in range(0, len(cases), size)]


def run_local(
    context: SweepContext,
    cases: Sequence[RunCase],
    workers: int | None,
    on_row: Callable[[dict[str, Any]], None],
    width: int | None = None,
) -> None:
    """Run ``cases`` on ``workers`` threads here (default: the machine's cores), calling
    ``on_row`` from this thread as each run finishes. The cases go in batches of lanes
    (:func:`lane_batches`, ``width`` runs, default :data:`LANE_WIDTH`; below 2, one run a
    job), each batch's rows as it finishes. At most two jobs per thread are queued ahead.
    Interrupted (Ctrl-C, or ``on_row`` failing), the jobs not started are cancelled and the
    running ones are waited for and their rows recorded before the interruption goes on, so
    no finished run is lost; a second interruption, or a kill, loses the jobs in flight (at
    most a batch a thread), which a resume runs again."""
    threads = workers or os.cpu_count() or 1
    width = LANE_WIDTH if width is None else width
    if width >= 2:
        jobs = [(execute_lanes, batch) for batch in lane_batches(context, cases, width)]
    else:
        jobs = [(_execute_one, [case]) for case in cases]
    pending = iter(jobs)

    def submit(pool: ThreadPoolExecutor, job: tuple) -> Any:
        function, batch = job
        return pool.submit(function, context, batch)

    recorded: set[int] = set()

    def record(future: Any) -> None:
        for row in future.result():
            if row["run_id"] not in recorded:
                on_row(row)
                recorded.add(row["run_id"])

    with ThreadPoolExecutor(max_workers=threads) as pool:
        running = {submit(pool, job) for job in itertools.islice(pending, 2 * threads)}
        done: set[Any] = set()
        try:
            while running:
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    record(future)
                    following = next(pending, None)
                    if following is not None:
                        running.add(submit(pool, following))
        except BaseException:
            started = [future for future in running if not future.cancel()]
            try:  # what has run, or is running and cannot be stopped, goes to the journal
                for future in (*done, *started):
                    if future.exception() is None:
                        record(future)
            except BaseException:  # noqa: BLE001 - a second interruption or a failing journal
                pass
            raise


def _execute_one(context: SweepContext, cases: Sequence[RunCase]) -> list[dict[str, Any]]:
    return [execute(context, case) for case in cases]


def connect(address: str) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``; a :class:`SweepError` when it
    cannot be reached (called before anything is written, so a refused sweep leaves nothing)."""
    try:
        from distributed import Client
    except ImportError as error:  # pragma: no cover - distributed is a dependency
        raise SweepError(
            f"--scheduler needs Dask's distributed package ({error}); pip install distributed"
        ) from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as error:
        raise SweepError(
            f"cannot reach the Dask scheduler at {address} ({' '.join(str(error).split())}); start one "
            "(`dask scheduler`, then `dask worker ADDRESS` on each machine) or leave out --scheduler to run here"
        ) from None


def run_dask(
    context: SweepContext,
    cases: Sequence[RunCase],
    address: str,
    chunk_size: int,
    on_rows: Callable[[list[dict[str, Any]]], None],
    client: Any = None,
) -> None:
    """Send ``cases`` in chunks to the Dask scheduler at ``address`` (through ``client`` when
    given, from :func:`connect`); ``on_rows`` gets each chunk's rows as it comes back."""
    from distributed import as_completed

    client = connect(address) if client is None else client
    with client:
        futures = []
        try:
            shared = client.scatter(context, broadcast=True)
            futures = [
                client.submit(run_chunk, shared, chunk, pure=False) for chunk in chunks(cases, chunk_size)
            ]
            for future in as_completed(futures):
                on_rows(future.result())
        except (KeyboardInterrupt, SystemExit):
            client.cancel(futures)
            raise
        except Exception as error:  # noqa: BLE001 - no workers, a worker without famsim, a worker lost
            client.cancel(futures)
            raise SweepError(
                f"the Dask cluster at {address} failed the sweep ({type(error).__name__}: {error}); "
                "check that it has workers and that each has famsim installed (`dask worker "
                f"{address}`). The runs finished so far are kept: run the same command again to "
                "resume"
            ) from None


def in_run_order(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows in run-id order."""
    return sorted(rows, key=lambda row: int(row["run_id"]))
