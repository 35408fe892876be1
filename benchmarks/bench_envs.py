"""Steps per second of famsim's Gymnasium environments, beside the bare Stand loop they wrap.

Issue 15's goal: at least 20,000 ``famsim/Slider-v0`` steps a second on one core at 1 kHz
control with 10 kHz RK4 (ten integrator steps a step). Measured here, in one process and
alternating so that all see the same machine load:

- ``stand``: ``SimulatedStand.step`` in a plain loop (the peer: what the slider environment
  adds to it is the environment's own cost);
- ``slider-env``: ``SliderEnv.step`` (pam-23mm-full, ideal sensors, the default task);
- ``joint-env``: ``JointEnv.step`` (joint-pam-23mm, the default task);
- ``slider-sync-N``, ``slider-compiled-N``, ``joint-sync-N``, ``joint-compiled-N`` (issue
  17): ``N`` environments (the slider and joint cases above) as Gymnasium's synchronous
  vector (the peer: one environment after the other) and as famsim's compiled vector
  (:mod:`famsim.envs.vector`), counted in environment steps a second (``N`` per vector
  step). Both auto-reset at the task's end.

Each is warmed (compiled or loaded from the cache) and then timed ``--repeat`` times over
``--steps`` steps; best and median steps a second are printed. Run:
``.venv/bin/python benchmarks/bench_envs.py [--steps N] [--repeat N]``. Not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _timed(step, steps: int) -> float:  # noqa: ANN001 - a zero-argument step
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1500, help="steps a timing (the default task has 2000)")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--envs", type=int, nargs="*", default=[16, 64], help="vector sizes")
    arguments = parser.parse_args()

    import gymnasium

    import famsim.envs
    from famsim.config import load_plant
    from famsim.envs.joint import JointEnv
    from famsim.envs.slider import SliderEnv, default_trajectory
    from famsim.signal import SensorSettings
    from famsim.stand import SimulatedStand

    plant = load_plant("pam-23mm-full")
    task = default_trajectory(plant)
    stand = SimulatedStand(
        plant,
        SensorSettings(),
        sample_period=1e-3,
        dt=1e-4,
        duration=task.duration,
        initial_position=task.initial_position,
    )
    slider_env = SliderEnv(plant, task)
    joint_env = JointEnv("joint-pam-23mm")
    slider_action, joint_action = (
        np.array([0.05], dtype=np.float32),
        np.array([0.05, -0.05], dtype=np.float32),
    )
    cases = {
        "stand": (lambda: stand.reset(0), lambda: stand.step(0.5)),
        "slider-env": (lambda: slider_env.reset(seed=0), lambda: slider_env.step(slider_action)),
        "joint-env": (lambda: joint_env.reset(seed=0), lambda: joint_env.step(joint_action)),
    }
    per_call = dict.fromkeys(cases, 1)
    vectors = (
        ("slider", famsim.envs.SLIDER_ID, {"preset": plant, "trajectory": task}, 1),
        ("joint", famsim.envs.JOINT_ID, {"rig": "joint-pam-23mm"}, 2),
    )
    for count in arguments.envs:
        for kind, env_id, kwargs, width in vectors:
            for mode, label in (("sync", "sync"), ("vector_entry_point", "compiled")):
                vector = gymnasium.make_vec(env_id, num_envs=count, vectorization_mode=mode, **kwargs)
                actions = np.full((count, width), 0.05, dtype=np.float32)
                name = f"{kind}-{label}-{count}"
                cases[name] = (
                    lambda vector=vector, count=count: vector.reset(seed=list(range(count))),
                    lambda vector=vector, actions=actions: vector.step(actions),
                )
                per_call[name] = count
    rates: dict[str, list[float]] = {name: [] for name in cases}
    for reset, step in cases.values():  # warm: compile or load the cache
        reset()
        step()
    for _ in range(arguments.repeat):
        for name, (reset, step) in cases.items():
            reset()
            rates[name].append(per_call[name] * _timed(step, arguments.steps))
    for name, values in rates.items():
        print(f"{name:19s} best {max(values):9.0f} steps/s   median {statistics.median(values):9.0f} steps/s")


if __name__ == "__main__":
    main()
