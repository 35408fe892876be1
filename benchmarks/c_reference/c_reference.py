"""Build and run the C reference of famsim's closed loop (``famsim_ref.c``), and the famsim
side of the same cases; shared by ``benchmarks/bench_c_reference.py`` and
``tests/test_c_reference.py``.

A case is what famsim's benchmark runs (``benchmarks/bench_core.py``): a plant, a law with
its gains, the estimator, the sensors, a trajectory. :func:`prepare` turns it into the
arguments of famsim's compiled loop (:func:`famsim.closed_loop.run_closed_loop`) exactly as
:func:`famsim.closed_loop.simulate_closed_loop` does, and :func:`write_case` writes the same
numbers into the C reference's case file, so both loops start from identical inputs. Which
work happens outside the timed loop is the same on both sides: the parameter tree, the
filter design (scipy) and the resting state (a root find) are prepared once; the reference
trajectory is evaluated from its segment table at every sample inside both loops.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from famsim.fields import flatten_mirror

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "famsim_ref.c"
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off")
"""``-ffp-contract=off``: no fused multiply-add, so the C rounds as famsim (numba without
fastmath) does; on x86-64 without ``-march`` gcc emits no FMA anyway."""


def compiler() -> str | None:
    """The system's C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``), or None."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def specialisation(prepared: Prepared) -> tuple[str, ...]:
    """The ``-D`` flags that fix ``prepared``'s model codes and law at compile time."""
    p = prepared.plant.compiled()
    return (
        "-DSPECIALISED",
        f"-DSPEC_TUBE={int(p.tube.model)}",
        f"-DSPEC_FRICTION={int(p.friction.model)}",
        f"-DSPEC_BRAID={int(bool(p.braid.deformation))}",
        f"-DSPEC_FLUID={int(p.fluid.kind)}",
        f"-DSPEC_VALVE={int(p.valve.model)}",
        f"-DSPEC_LAW={int(prepared.controller.code)}",
    )


def build(
    folder: Path,
    cc: str | None = None,
    specialised_for: Prepared | None = None,
    name: str = "",
    reciprocals: bool = False,
) -> Path:
    """Compile ``famsim_ref.c`` into ``folder`` and return the program's path: the generic
    build (model codes read from the case file), or with ``specialised_for`` one whose model
    codes and law are that case's, fixed at compile time; ``reciprocals`` multiplies by the
    reciprocals of constant divisors (the lean build: agrees to rounding, not bit for bit)."""
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install cc/gcc/clang)")
    flags = specialisation(specialised_for) if specialised_for is not None else ()
    if reciprocals:
        flags = (*flags, "-DRECIPROCALS")
    program = Path(folder) / f"famsim_ref{name}"
    subprocess.run(
        [cc, *CFLAGS, *flags, "-o", str(program), str(SOURCE), "-lm"],
        check=True,
        capture_output=True,
        text=True,
    )
    return program


# ----------------------------------------------------------------------------- cases


def cases(duration: float | None = None) -> dict[str, dict]:
    """bench_core.py's three closed loops (names, settings); ``duration`` [s] shortens the
    trajectory (a test's short run), default each trajectory's 20 s."""
    from famsim.signal import EstimatorSettings, SensorSettings
    from famsim.trajectory import sine, square_like

    square = square_like(11.8e-3, 5.4e-3, 5.0, cycles=2)
    return {
        "pam-linear-qsmc-ideal": dict(
            plant="pam-23mm-linear",
            law="qsmc",
            model=None,
            trajectory=square,
            gains=dict(lam=40.0, q=1.0, eta=50.0, phi=0.05, kp=0.001),
            sensors=SensorSettings(),
            bandwidth=0.0,
            estimator=EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0),
            duration=duration,
        ),
        "pam-full-qsmc": dict(
            plant="pam-23mm-full",
            law="qsmc",
            model=None,
            trajectory=square,
            gains=dict(lam=40.0, q=1.0, eta=50.0, phi=0.05, kp=0.001),
            sensors=SensorSettings(position_resolution=1e-6, delay_samples=1),
            bandwidth=100.0,
            estimator=EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0),
            duration=duration,
        ),
        "ham-full-smc": dict(
            plant="ham-a12-full",
            law="smc",
            model="ham-a12-full",
            trajectory=sine(16e-3, 5e-3, 0.25, 20.0),
            gains=dict(lam=60.0, eta=50.0, phi=0.1, kp=0.5),
            sensors=SensorSettings(position_resolution=1e-6),
            bandwidth=0.0,
            estimator=EstimatorSettings(position_cutoff=100.0, derivative_cutoff=100.0),
            duration=duration,
        ),
    }


@dataclasses.dataclass
class Prepared:
    """A case made ready for both loops."""

    plant: object  # PlantParameters (valve bandwidth applied)
    controller: object  # famsim.control.Controller
    trajectory: object  # famsim.trajectory.Trajectory
    sensors: object  # famsim.signal.SensorSettings
    duration: float  # [s]
    arguments: tuple  # famsim.closed_loop.run_closed_loop's, in order

    def simulate(self):  # noqa: ANN201 - ClosedLoopResult
        """famsim's public call for this case (what a user times)."""
        from famsim.closed_loop import simulate_closed_loop

        return simulate_closed_loop(
            self.plant,
            self.controller,
            self.trajectory,
            sensors=self.sensors,
            dt=1e-4,
            duration=self.duration,
            seed=1,
        )

    def kernel(self):  # noqa: ANN201 - (record, status, step, state)
        """famsim's compiled loop alone, on prepared arguments."""
        from famsim.closed_loop import run_closed_loop

        return run_closed_loop(*self.arguments)


def prepare(case: dict) -> Prepared:
    """The case's famsim objects and the compiled loop's arguments, as
    :func:`famsim.closed_loop.simulate_closed_loop` builds them (no faults)."""
    from famsim.closed_loop import plant_list, resting_state, with_valve_bandwidth
    from famsim.config import load_plant
    from famsim.control import Controller, Gains
    from famsim.control.base import MAX_COMMAND
    from famsim.faults import no_faults
    from famsim.integrate import method
    from famsim.signal import jitter_steps, noise_for
    from famsim.simulate import steps_per_sample

    def named(plant):  # noqa: ANN001, ANN202 - a preset name or PlantParameters
        return load_plant(plant) if isinstance(plant, str) else plant

    plant = with_valve_bandwidth(named(case["plant"]), case["bandwidth"])
    model = named(case["model"]) if case["model"] else None
    controller = Controller(case["law"], Gains(**case["gains"]), 1e-3, case["estimator"], model=model)
    trajectory = case["trajectory"]
    duration = trajectory.duration if case.get("duration") is None else float(case["duration"])
    dt = 1e-4
    steps = steps_per_sample(controller.sample_period, dt)
    samples = steps_per_sample(duration, controller.sample_period)
    params = plant.compiled()
    z0 = np.ascontiguousarray(resting_state(params, trajectory.initial_position), dtype=float)
    a, b, c, stages = method("rk4").padded()
    gains = controller.gain_vector()
    gains[MAX_COMMAND] = min(gains[MAX_COMMAND], plant.valve.max_command)
    encoded = no_faults(plant)
    arguments = (
        controller.model_tree(params),
        z0,
        trajectory.segments,
        controller.code,
        gains,
        controller.filter_coefficients(),
        controller.estimator.exact,
        case["sensors"].to_vector(),
        noise_for(case["sensors"], samples + 1, 1),
        samples,
        steps,
        dt,
        a,
        b,
        c,
        stages,
        encoded.table,
        encoded.burst_noise,
        plant_list(tuple(encoded.plant_variants)),
        encoded.phase_starts,
        encoded.phase_variants,
        jitter_steps(case["sensors"], samples + 1, dt, steps, 1),
        math.inf,  # stop_at_rms: never abandoned, as simulate_closed_loop's default
    )
    return Prepared(plant, controller, trajectory, case["sensors"], duration, arguments)


# ----------------------------------------------------------------------------- the case file


def _number(value: float) -> str:
    return repr(float(value))  # shortest repr that reads back to the same double


def write_case(path: Path, prepared: Prepared) -> None:
    """The C reference's case file for ``prepared`` (the numbers famsim's loop receives)."""
    (
        model,
        z0,
        segments,
        law,
        gains,
        coefficients,
        exact,
        sensors,
        noise,
        samples,
        steps,
        dt,
        *_,
    ) = prepared.arguments
    if exact:
        raise ValueError("the C reference has the stand's estimator only (exact=False)")
    if np.any(noise != 0.0):
        raise ValueError("the C reference has no sensor noise")
    lines = []
    # the simulated plant, and for a model-based law the controller's model
    trees = [("plant", prepared.plant.compiled())]
    if prepared.controller.model is not None:
        trees.append(("model", model))
    for label, tree in trees:
        for name, value in flatten_mirror(tree).items():
            if isinstance(value, tuple):
                if name == "load.disturbance_times":
                    count = tree.load.disturbance_times_count
                elif name == "load.disturbance_tensions":
                    count = tree.load.disturbance_tensions_count
                else:
                    raise ValueError(f"unexpected array field {name}")
                lines.append(f"{label}.{name} {count} " + " ".join(_number(v) for v in value[:count]))
            else:
                lines.append(f"{label}.{name} {_number(value)}")
    lines.append(f"law {int(law)}")
    lines.append(f"samples {int(samples)}")
    lines.append(f"steps {int(steps)}")
    lines.append(f"dt {_number(dt)}")
    lines.append("gains " + " ".join(_number(v) for v in gains))
    lines.append("coefficients " + " ".join(_number(v) for v in coefficients))
    lines.append("sensors " + " ".join(_number(v) for v in sensors))
    lines.append("z0 " + " ".join(_number(v) for v in z0))
    lines.append(f"segments {segments.shape[0]} " + " ".join(_number(v) for v in segments.ravel()))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def run(program: Path, case_file: Path, repeat: int, record_file: Path | None = None) -> dict:
    """Run the C reference ``repeat`` times; ``{"times_s": [...], "status": n, "rows": n}``
    and, with ``record_file``, ``"record"``: the last run's record (famsim's 15 columns)."""
    command = [str(program), str(case_file), str(int(repeat))]
    if record_file is not None:
        command.append(str(record_file))
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the C reference failed: {done.stderr.strip()}")
    result = json.loads(done.stdout)
    if record_file is not None:
        from famsim.closed_loop import RECORD_COLUMNS

        record = np.fromfile(record_file, dtype=np.float64).reshape(-1, RECORD_COLUMNS)
        result["record"] = record[: result["rows"]]
    return result


def agreement(famsim_record: np.ndarray, c_record: np.ndarray) -> dict[str, float]:
    """Max abs differences of contraction [m], command [V] and pressure [Pa], and the
    largest of them relative to each column's range."""
    from famsim.closed_loop import COMMAND, CONTRACTION, PRESSURE

    if famsim_record.shape != c_record.shape:
        return {"rows_differ": math.inf}
    out = {}
    worst = 0.0
    for name, column in (("contraction_m", CONTRACTION), ("command_V", COMMAND), ("pressure_Pa", PRESSURE)):
        difference = float(np.max(np.abs(famsim_record[:, column] - c_record[:, column])))
        scale = float(np.max(np.abs(famsim_record[:, column]))) or 1.0
        out[name] = difference
        worst = max(worst, difference / scale)
    out["relative"] = worst
    return out
