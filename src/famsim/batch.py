"""Many closed-loop runs at once: parameter sets and seeds of one closed loop, in parallel.

The runs that fit them go in lanes (:func:`famsim.lanes.simulate_lanes`: runs of one law
and model combination in lock step, SIMD across runs), the others (a model term or estimator
the lanes do not have) through :func:`famsim.closed_loop.simulate_closed_loop`, a run a job;
the compiled loops release the GIL, so threads run the jobs side by side on the machine's
cores. Each result is the very result of the single run (tests hold them equal to the last
bit). The batch is the unit issue 5's sweeps build on.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from famsim.closed_loop import ClosedLoopResult, simulate_closed_loop
from famsim.control.controller import Controller
from famsim.params import PlantParameters
from famsim.signal import SensorSettings
from famsim.trajectory import Trajectory

Item = TypeVar("Item")


def _broadcast(value: Item | Sequence[Item], count: int, name: str, single: type) -> list[Item]:
    if isinstance(value, single):
        return [value] * count
    values = list(value)  # type: ignore[arg-type]
    if len(values) != count:
        raise ValueError(
            f"{name} has {len(values)} entries for a batch of {count} runs; give one, or {count}"
        )
    return values


def simulate_batch(
    plants: PlantParameters | Sequence[PlantParameters],
    controllers: Controller | Sequence[Controller],
    trajectory: Trajectory,
    *,
    sensors: SensorSettings | Sequence[SensorSettings],
    dt: float,
    seeds: Sequence[int],
    method: str = "rk4",
    workers: int | None = None,
    on_result: Callable[[int, ClosedLoopResult], None] | None = None,
    lanes: bool = True,
) -> list[ClosedLoopResult]:
    """Run ``len(seeds)`` closed loops, run ``i`` with ``plants[i]``, ``controllers[i]``,
    ``sensors[i]`` and ``seeds[i]`` (a single plant, controller or sensor set is shared).

    Each plant carries its valve's lag (``valve.bandwidth``). ``workers``: threads (default: the machine's cores). ``on_result(i, result)`` is called
    as each run finishes, from a worker thread (the runs of one batch of lanes finish
    together). ``lanes`` False runs every run alone (the same results, more time). Results
    come back in run order; a run that fails is a result with its status, like a single
    run's.
    """
    count = len(seeds)
    if count == 0:
        raise ValueError("a batch needs at least one seed")
    plant_list = _broadcast(plants, count, "plants", PlantParameters)
    controller_list = _broadcast(controllers, count, "controllers", Controller)
    sensor_list = _broadcast(sensors, count, "sensors", SensorSettings)
    threads = workers or os.cpu_count() or 1
    if threads < 1:
        raise ValueError(f"workers must be at least 1 (got {workers})")
    if lanes:
        from famsim.lanes import simulate_lanes

        return simulate_lanes(
            plant_list,
            controller_list,
            trajectory,
            sensors=sensor_list,
            dt=dt,
            seeds=seeds,
            method=method,
            workers=threads,
            on_result=on_result,
        )

    def run(index: int) -> ClosedLoopResult:
        result = simulate_closed_loop(
            plant_list[index],
            controller_list[index],
            trajectory,
            sensors=sensor_list[index],
            dt=dt,
            seed=int(seeds[index]),
            method=method,
        )
        if on_result is not None:
            on_result(index, result)
        return result

    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(run, range(count)))
