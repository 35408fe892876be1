"""Speed benchmark: the antagonistic joint's closed loop against the full slider's, same run.

The target (issue 10, "Speed"): the joint's closed loop with two full PAMs, 20 s, 1 kHz
control, 10 kHz RK4, at most 2.5 times the full slider's closed loop at the same rates.

- **slider**: ``pam-23mm-full`` on the existing closed-loop benchmark's setup (1 um encoder,
  LPF1 300 Hz, 300 Hz derivative filters, the square-like trajectory of seed table 7.1 over
  20 s), under qSMC with the benchmark's gains (model-free) and under the model-based SMC
  observing with the full model itself.
- **joint**: rig ``joint-pam-23mm`` (two pam-23mm-full, 100 Hz valves as rig states), a 16-bit
  encoder, 1 kHz control, 10 kHz RK4, the 0.5 Hz sine of 20 deg over 20 s at a 600 kPa pressure
  sum, under joint-pid and joint-smc with the joint-pam experiment's gains.

Each run is timed after a first (compiling or cache-loading) call: ``--repeat`` calls, best
and median, with ``time.perf_counter``. The ratios pair the model-free laws (joint-pid /
slider qSMC) and the model-based ones (joint-smc / slider SMC). Run:
``.venv/bin/python benchmarks/bench_joint.py [--repeat N]``. Not a test.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np


def _timed(call, repeat: int):
    call()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times), result


def slider_cases():
    from famsim.closed_loop import simulate_closed_loop
    from famsim.config import load_plant
    from famsim.control import Controller, Gains
    from famsim.signal import EstimatorSettings, SensorSettings
    from famsim.trajectory import square_like

    plant = load_plant("pam-23mm-full")
    estimator = EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0)
    sensors = SensorSettings(position_resolution=1e-6)
    trajectory = square_like(11.8e-3, 5.4e-3, 5.0, cycles=2)
    cases = {
        "slider qsmc": Controller(
            "qsmc", Gains(lam=40.0, q=1.0, eta=50.0, phi=0.05, kp=0.001), 1e-3, estimator
        ),
        "slider smc": Controller(
            "smc", Gains(lam=40.0, eta=20.0, phi=0.05, kp=1.0), 1e-3, estimator, model=plant
        ),
    }
    for name, controller in cases.items():
        yield (
            name,
            lambda controller=controller: simulate_closed_loop(
                plant, controller, trajectory, sensors=sensors, dt=1e-4
            ),
        )


def joint_cases():
    from famsim.control.joint import JointController
    from famsim.experiments.joint import load_joint_experiment
    from famsim.rigs.antagonist_file import load_rig
    from famsim.rigs.joint_loop import JointSensors, simulate_joint_closed_loop
    from famsim.signal import EstimatorSettings
    from famsim.trajectory import sine

    rig = load_rig("joint-pam-23mm")
    p = rig.parameters()
    estimator = EstimatorSettings(position_cutoff=300.0, derivative_cutoff=100.0, derivative_order=1)
    sensors = JointSensors(angle_resolution=2 * math.pi / 2**16)
    trajectory = sine(0.0, math.radians(20.0), 0.5, 20.0)
    # the experiment file's gains (the laws' gains have changed units and terms since this
    # benchmark was written; taking them from the file keeps it in step)
    laws = {law.law: law.gains for law in load_joint_experiment("joint-pam").laws}
    cases = {
        name: JointController(law, dataclasses.replace(laws[law], pressure_sum=600e3), 1e-3, estimator)
        for name, law in (("joint pid", "joint-pid"), ("joint smc", "joint-smc"))
    }
    for name, controller in cases.items():
        yield (
            name,
            lambda controller=controller: simulate_joint_closed_loop(
                p, controller, trajectory, model=p, sensors=sensors, dt=1e-4
            ),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=10)
    args = parser.parse_args()
    rows = {}
    for name, call in list(slider_cases()) + list(joint_cases()):
        best, median, result = _timed(call, args.repeat)
        ok = result.ok if hasattr(result, "ok") else True
        samples = result.record.shape[0]
        rows[name] = (best, median)
        print(
            f"{name:12s} best {best * 1e3:7.1f} ms  median {median * 1e3:7.1f} ms  samples {samples}  "
            f"{'completed' if ok else result.message}",
            flush=True,
        )
    for joint, slider in (("joint pid", "slider qsmc"), ("joint smc", "slider smc")):
        print(f"{joint} / {slider}: {rows[joint][1] / rows[slider][1]:.2f} (medians), goal at most 2.5")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
