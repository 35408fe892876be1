"""Write SYNTHETIC "measured" force maps of a Festo DMSP-20 cut to 300 mm (issue 12).

Not a measurement. The files look like a test machine's export (time, gauge pressure in bar,
length between the fittings in mm, force in N; one row per sample, in recorded order) so
that famsim's user path (``famsim fit quasi-static``, ``famsim compare``) can be tried on
data shaped like a lab's, with a known truth:

- truth: the preset ``festo-dmsp-20`` at ``relaxed_length = 300 mm`` (its friction-free
  static force, :func:`famsim.forcemap.model_curve`), at the pressure of each sample;
- the test: per set pressure (1 to 6 bar) the machine cycles the length between a pretension
  of 3% (309 mm) and 20% of contraction (240 mm) at a constant crosshead speed, three
  cycles, the pressure held by a regulator: ripple (a sine) and a slow drift around the set
  value, plus the transducer's noise;
- hysteresis: a Maxwell-slip model (four elastic-slip elements in parallel, slip forces in
  proportion 0.4/0.3/0.2/0.1, slip travels 0.2 to 2 mm), whose saturated half-band is
  ``HALF_BAND_N + HALF_BAND_PER_KPA * P``: the force is higher while the muscle is pulled
  out (lengthened) than while it shortens, by twice that once the elements have slipped.
  The mid-line of the two saturated branches is the truth exactly;
- Mullins softening: on the first cycle of each pressure the tube is stiffer (its force
  ``F(0 bar, x)`` times ``1 + MULLINS_FIRST_CYCLE``), as virgin rubber is;
- noise: the load cell's (Gaussian), the length transducer's;
- between set pressures the machine holds the longest length while the regulator ramps the
  pressure over ``RAMP_S`` (recorded, as a test programme's export has it).

The truth's mid-line, the band and the noise levels are written beside each file in a
``.truth.json`` (for tests). Reproducible: a fixed seed.

Run: python tools/make_measured_force_map.py [--out tests/data] [--rate 1] [--speed 2]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from famsim.config import parse_plant, read_document  # noqa: E402
from famsim.forcemap import model_curve  # noqa: E402

LENGTH_MM = 300.0
SET_BAR = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
STRETCH = -0.03  # [1] contraction at the longest length (309 mm)
SHORTEST = 0.20  # [1] contraction at the shortest length (240 mm)
CYCLES = 3
HALF_BAND_N = 8.0  # [N] hysteresis half-band at 0 bar
HALF_BAND_PER_KPA = 0.07  # [N/kPa]: 50 N at 6 bar, 2.3% of the max force
SLIP_WEIGHTS = (0.4, 0.3, 0.2, 0.1)
SLIP_TRAVEL_MM = (0.2, 0.5, 1.0, 2.0)
MULLINS_FIRST_CYCLE = 0.15
RIPPLE_KPA = 4.0  # amplitude of the regulator's ripple
RIPPLE_PERIOD_S = 7.0
DRIFT_KPA = 3.0  # amplitude of the slow drift
PRESSURE_NOISE_KPA = 0.5
FORCE_NOISE_N = 2.0
LENGTH_NOISE_MM = 0.01
RAMP_S = 10.0


def truth_plant():  # noqa: ANN201
    """The preset festo-dmsp-20 at 300 mm (as `[preset] base = "festo-dmsp-20"` with the length)."""
    document, _ = read_document("festo-dmsp-20")
    document["geometry"]["relaxed_length"] = f"{LENGTH_MM:g} mm"
    document["geometry"]["contraction_stop"] = f"{0.25 * LENGTH_MM:g} mm"
    return parse_plant(document, "festo-dmsp-20 at 300 mm (synthetic truth)")


def length_program(rate_hz: float, speed_mm_s: float) -> np.ndarray:
    """[mm] the crosshead's length at each sample: from 309 mm in to 240 mm and out, CYCLES times."""
    longest, shortest = LENGTH_MM * (1 - STRETCH), LENGTH_MM * (1 - SHORTEST)
    step = speed_mm_s / rate_hz
    inward = np.arange(longest, shortest, -step)
    outward = np.arange(shortest, longest, step)
    return np.concatenate([np.concatenate([inward, outward]) for _ in range(CYCLES)] + [[longest]])


def maxwell_slip(length_mm: np.ndarray, half_band_n: float) -> np.ndarray:
    """[N] the hysteresis force along a length history: each element's spring follows the
    length until its force reaches its slip force, then slips (elastic-perfectly-plastic)."""
    slip = np.array(SLIP_WEIGHTS) * half_band_n
    stiffness = slip / np.array(SLIP_TRAVEL_MM)
    state = -slip.copy()  # arriving from a shortening: every element slipped inwards
    out = np.empty(length_mm.shape[0])
    previous = length_mm[0]
    for index, length in enumerate(length_mm):
        state = np.clip(state + stiffness * (length - previous), -slip, slip)
        previous = length
        out[index] = state.sum()
    return out


def synthesize(rate_hz: float = 1.0, speed_mm_s: float = 2.0, seed: int = 12) -> tuple[dict, dict]:
    """The file's columns and the truth (module docstring)."""
    rng = np.random.default_rng(seed)
    plant = truth_plant()
    length_m = plant.geometry.relaxed_length
    program = length_program(rate_hz, speed_mm_s)
    per_cycle = (program.shape[0] - 1) // CYCLES
    columns = {"time [s]": [], "pressure [bar]": [], "length [mm]": [], "force [N]": []}
    truth_grid = np.linspace(STRETCH, SHORTEST, 47)
    truth = {
        "note": "SYNTHETIC data written by tools/make_measured_force_map.py; not a measurement",
        "preset": "festo-dmsp-20 at relaxed_length 300 mm",
        "relaxed_length_m": length_m,
        "set_pressures_kpa": [bar * 100.0 for bar in SET_BAR],
        "relative_contraction_grid": truth_grid.tolist(),
        "mid_line_force_n": {},
        "half_band_n": {},
        "noise": {
            "force_n": FORCE_NOISE_N,
            "length_mm": LENGTH_NOISE_MM,
            "pressure_kpa": PRESSURE_NOISE_KPA,
            "ripple_kpa": RIPPLE_KPA,
            "drift_kpa": DRIFT_KPA,
        },
        "mullins_first_cycle": MULLINS_FIRST_CYCLE,
        "cycles": CYCLES,
    }
    clock = 0.0
    previous_bar = 0.0
    for bar in SET_BAR:
        ramp = np.arange(int(RAMP_S * rate_hz))
        ramp_t = clock + ramp / rate_hz
        ramp_kpa = 100.0 * (previous_bar + (bar - previous_bar) * (ramp + 1) / ramp.shape[0])
        held_x = np.full(ramp.shape, (LENGTH_MM - program[0]) / 1e3)
        ramp_force = np.array(
            [model_curve(plant, p * 1e3, np.array([xi]))[0] for p, xi in zip(ramp_kpa, held_x)]
        )
        ramp_force += (HALF_BAND_N + HALF_BAND_PER_KPA * ramp_kpa) + rng.normal(
            0.0, FORCE_NOISE_N, ramp.shape[0]
        )
        columns["time [s]"].append(ramp_t)
        columns["pressure [bar]"].append(
            (ramp_kpa + rng.normal(0.0, PRESSURE_NOISE_KPA, ramp.shape[0])) / 100.0
        )
        columns["length [mm]"].append(program[0] + rng.normal(0.0, LENGTH_NOISE_MM, ramp.shape[0]))
        columns["force [N]"].append(ramp_force)
        clock = ramp_t[-1] + 1.0 / rate_hz
        previous_bar = bar
        n = program.shape[0]
        t = clock + np.arange(n) / rate_hz
        phase = rng.uniform(0, 2 * np.pi)
        drift = DRIFT_KPA * np.sin(2 * np.pi * (t - clock) / (n / rate_hz) * rng.uniform(0.5, 1.5) + phase)
        actual_kpa = bar * 100.0 + RIPPLE_KPA * np.sin(2 * np.pi * t / RIPPLE_PERIOD_S + phase) + drift
        x = (LENGTH_MM - program) / 1e3  # [m]
        mid = np.array([model_curve(plant, p * 1e3, np.array([xi]))[0] for p, xi in zip(actual_kpa, x)])
        half = HALF_BAND_N + HALF_BAND_PER_KPA * bar * 100.0
        force = mid + maxwell_slip(program, half)
        first = np.arange(n) < per_cycle
        force[first] += MULLINS_FIRST_CYCLE * model_curve(plant, 0.0, x[first])
        force += rng.normal(0.0, FORCE_NOISE_N, n)
        columns["time [s]"].append(t)
        columns["pressure [bar]"].append((actual_kpa + rng.normal(0.0, PRESSURE_NOISE_KPA, n)) / 100.0)
        columns["length [mm]"].append(program + rng.normal(0.0, LENGTH_NOISE_MM, n))
        columns["force [N]"].append(force)
        truth["mid_line_force_n"][f"{bar * 100:g}"] = model_curve(
            plant, bar * 1e5, truth_grid * length_m
        ).tolist()
        truth["half_band_n"][f"{bar * 100:g}"] = half
        clock = t[-1] + 60.0  # a minute to change the pressure, not recorded
    return {name: np.concatenate(values) for name, values in columns.items()}, truth


def write(path: Path, columns: dict, truth: dict) -> None:
    from famsim.files import atomic_write_text

    formats = {
        "time [s]": "{:.1f}",
        "pressure [bar]": "{:.4f}",
        "length [mm]": "{:.3f}",
        "force [N]": "{:.2f}",
    }
    rows = [",".join(columns)]
    for values in zip(*columns.values()):
        rows.append(",".join(formats[name].format(v) for name, v in zip(columns, values)))
    atomic_write_text(path, "\n".join(rows) + "\n")
    atomic_write_text(path.with_suffix(".truth.json"), json.dumps(truth, indent=1) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data"))
    parser.add_argument("--rate", type=float, default=1.0, help="samples per second")
    parser.add_argument("--speed", type=float, default=2.0, help="crosshead speed [mm/s]")
    parser.add_argument("--name", default="synthetic_dmsp20_300mm.csv")
    args = parser.parse_args()
    columns, truth = synthesize(args.rate, args.speed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write(out / args.name, columns, truth)
    print(f"wrote {out / args.name} ({columns['time [s]'].shape[0]} rows) and its .truth.json")


if __name__ == "__main__":
    main()
