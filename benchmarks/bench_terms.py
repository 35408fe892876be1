"""What each model term costs per right-hand-side call of famsim's slider rig (issue 17 part 1).

Measuring only: famsim's compiled plant is one right-hand side with model slots
(``p.tube.model``, ``p.friction.model``, ``p.braid.deformation``, ``p.fluid.kind``,
``p.valve.model``, ``p.ends.model``) chosen at run time. This benchmark times
:func:`famsim.rigs.slider.rhs_into` on plant variants that switch one model term on at a
time against the linear PAM (``pam-23mm-linear``), then the full PAM and HAM:

- tube: linear -> Mooney-Rivlin with C3 (``pam-23mm-full``'s tube);
- friction: none -> the seed's (``pam-23mm-full``'s);
- braid: rigid -> stretching (``pam-23mm-full``'s);
- valve: linear -> orifice (``pam-23mm-full``'s);
- fluid: pneumatic with the linear valve -> hydraulic with the servo valve (``ham-a12-linear``'s);
- end model: none -> Tondu-Lopez (``end_factor`` 1.2);
- valve lag: none -> 100 Hz (the lag state's rate is part of the rhs);
- all of the PAM's at once (``pam-23mm-full``), the full HAM (``ham-a12-full``).

Each variant is a ``dataclasses.replace`` of the parameter tree, compiled to its mirror
(one compiled type: numba compiles the timing loop once). The loop calls ``rhs_into`` on the
same 20,001 states and commands for every variant (the linear PAM's closed-loop run of
``bench_c_reference.py``'s first case, so the states are realistic), copying each into the
state vector and summing two rates so nothing is optimised away; ``--passes`` times over
the states make one timed call (short, about a millisecond, so that the best of many calls
is one the other processes on the machine did not interrupt); best and median of
``--repeat`` calls, in ns of thread CPU time per rhs call (the machine is shared: CPU time
leaves out the time another process held the core).
The loop's own cost (copying the state, summing) is in every row: the differences between
rows are the terms' costs. Rounds alternate the variants so they share the machine's load.

Run: ``.venv/bin/python benchmarks/bench_terms.py [--repeat 15] [--update-readme]``.
Not a test: pytest never collects it.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
for folder in (HERE, HERE / "c_reference"):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

import c_reference as reference  # noqa: E402
from bench_open_loop import load_average, machine, update_readme  # noqa: E402

from famsim._jit import njit  # noqa: E402
from famsim.rigs.slider import rhs_into  # noqa: E402

BEGIN_MARK = "<!-- term costs:begin (written by bench_terms.py --update-readme) -->"
END_MARK = "<!-- term costs:end -->"


def variants() -> dict[str, object]:
    """Plant variants by label, one term switched on at a time (PlantParameters)."""
    from famsim.config import load_plant
    from famsim.muscle.end_effects import EndModel

    base = load_plant("pam-23mm-linear")
    full = load_plant("pam-23mm-full")
    ham_linear = load_plant("ham-a12-linear")
    return {
        "linear PAM (`pam-23mm-linear`): linear tube, no friction, rigid braid, pneumatic, linear valve": base,
        "+ tube Mooney-Rivlin with C3": base.replace(tube=full.tube),
        "+ friction (seed form)": base.replace(friction=full.friction),
        "+ braid deformation": base.replace(braid=full.braid),
        "+ orifice valve": base.replace(valve=full.valve),
        "+ hydraulic fluid and servo valve (`ham-a12-linear`'s)": base.replace(
            fluid=ham_linear.fluid, valve=ham_linear.valve
        ),
        "+ end model Tondu-Lopez (k = 1.2)": base.replace(
            ends=dataclasses.replace(base.ends, model=EndModel.TONDU_LOPEZ, factor=1.2)
        ),
        "+ valve lag 100 Hz": base.replace(valve=dataclasses.replace(base.valve, bandwidth=100.0)),
        "full PAM (`pam-23mm-full`): all of the above but hydraulic, end model and lag": full,
        "full HAM (`ham-a12-full`)": load_plant("ham-a12-full"),
    }


@njit(inline="never")
def sweep(states, commands, p, passes, chained):  # noqa: ANN001, ANN201 - compiled
    """The timing loop, compiled with famsim's settings into famsim's cache (whose folder is
    keyed by famsim's sources, so an edit there recompiles this loop with it). ``chained``:
    each call's state depends on the call before (``+ 0.0 * rate``, which IEEE arithmetic
    may not fold away), so the calls run one after the other as an RK step's stages do
    (latency); otherwise the processor may overlap independent calls (throughput)."""
    z = np.empty(4)
    out = np.zeros(4)
    total = 0.0
    for _ in range(passes):
        for i in range(states.shape[0]):
            z[0] = states[i, 0]
            z[3] = states[i, 3]
            if chained:
                z[1] = states[i, 1] + 0.0 * out[1]
                z[2] = states[i, 2] + 0.0 * out[2]
            else:
                z[1] = states[i, 1]
                z[2] = states[i, 2]
            rhs_into(0.0, z, commands[i], p, out)
            total += out[1] + out[2]
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=60, help="timed calls per variant (over the rounds)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--passes", type=int, default=1, help="passes over the 20,001 states per call")
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args()

    from famsim.closed_loop import COMMAND, CONTRACTION, PRESSURE, VALVE, VELOCITY

    record = reference.prepare(reference.cases()["pam-linear-qsmc-ideal"]).simulate().record
    states = np.ascontiguousarray(record[:, [CONTRACTION, VELOCITY, PRESSURE, VALVE]])
    commands = np.ascontiguousarray(record[:, COMMAND])
    plants = {label: plant.compiled() for label, plant in variants().items()}
    for mirror in plants.values():
        if not np.isfinite(sweep(states, commands, mirror, 1, True)):
            raise SystemExit("a variant's rhs is not finite on the sample states")
    calls = states.shape[0] * args.passes
    box = machine()
    times: dict[tuple[str, bool], list[float]] = {
        (label, chained): [] for label in plants for chained in (True, False)
    }
    per_round = max(1, args.repeat // args.rounds)
    for _ in range(args.rounds):
        for label, mirror in plants.items():
            for chained in (True, False):
                for _ in range(per_round):
                    start = time.thread_time()
                    sweep(states, commands, mirror, args.passes, chained)
                    times[label, chained].append((time.thread_time() - start) / calls * 1e9)
    load_end = load_average()
    described = ", ".join(f"{key} {value}" for key, value in box.items())
    base_label = next(iter(plants))
    base_chained, base_free = min(times[base_label, True]), min(times[base_label, False])
    lines = [
        f"Machine: {described}; load average at the end {load_end} (shared with other agents' work: "
        f"times are thread CPU time, rows were timed alternately under the same load). "
        f"{args.rounds} rounds of {per_round} calls of {calls:,} rhs calls per variant.",
        "",
        "| plant variant | chained (latency) ns per call: best / median | its best minus the linear "
        "PAM's | independent (throughput) ns per call: best / median | its best minus the linear PAM's |",
        "|---|---|---|---|---|",
    ]
    for label in plants:
        chained, free = times[label, True], times[label, False]
        extra_chained = "" if label == base_label else f"{min(chained) - base_chained:+.1f}"
        extra_free = "" if label == base_label else f"{min(free) - base_free:+.1f}"
        lines.append(
            f"| {label} | {min(chained):.1f} / {statistics.median(chained):.1f} | {extra_chained} | "
            f"{min(free):.1f} / {statistics.median(free):.1f} | {extra_free} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.update_readme:
        update_readme(text, BEGIN_MARK, END_MARK)


if __name__ == "__main__":
    main()
