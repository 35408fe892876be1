"""Open-loop validation runs of a plant [seed appendix A].

The seed validates its model on each actuator with (a) the quasi-static free-contraction
curve, pressurizing and depressurizing, and (b) the responses to square-wave valve commands
at 0.5, 1 and 2 Hz (figures A.1-A.20). :func:`run_validation` does both for a plant and
writes the CSV files, the figures and a summary under one folder.

The square wave starts at ``+amplitude`` (filling) for half a period, then ``-amplitude``
(venting), from the relaxed, vented state ``x = 0, xd = 0, P = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from famsim.files import column_name, write_csv, write_json
from famsim.params import PlantParameters
from famsim.quasistatic import FreeContraction, free_contraction_curve, max_stroke
from famsim.rigs import slider
from famsim.simulate import SimulationResult, simulate_open_loop

SQUARE_WAVE_FREQUENCIES: tuple[float, ...] = (0.5, 1.0, 2.0)


@dataclass(frozen=True)
class ValidationSettings:
    """How the open-loop runs are made.

    Attributes
    ----------
    duration : [s] length of each square-wave run
    step : [s] integrator step (RK4)
    command_period : [s] command sample period (a whole multiple of ``step``)
    record_period : [s] spacing of the written samples (a whole multiple of ``step``)
    amplitude : [V] square-wave amplitude, at most the valve's ``max_command``
    points_per_branch : pressures on each branch of the free-contraction curve
    """

    duration: float
    step: float
    command_period: float
    record_period: float
    amplitude: float
    points_per_branch: int = 41


def square_wave(frequency: float, amplitude: float, duration: float, sample_period: float) -> np.ndarray:
    """Command samples [V]: ``+amplitude`` for the first half of each period, then ``-amplitude``.

    ``duration`` [s] must be a whole number of ``sample_period`` [s]."""
    from famsim.simulate import steps_per_sample

    samples = steps_per_sample(duration, sample_period, "duration")
    time = (np.arange(samples) + 0.5) * sample_period  # mid-sample, so edges fall between samples
    phase = (time * frequency) % 1.0
    return np.where(phase < 0.5, amplitude, -amplitude)


def frequency_label(frequency: float) -> str:
    """``0.5`` -> ``"0.5Hz"``, ``1.0`` -> ``"1Hz"``."""
    return f"{frequency:g}Hz"


@dataclass
class ValidationResult:
    free_contraction: FreeContraction
    max_stroke: float
    square_waves: dict[float, SimulationResult]
    files: list[Path]


def square_wave_response(
    plant: PlantParameters, frequency: float, settings: ValidationSettings
) -> SimulationResult:
    """The plant's response to a square-wave command at ``frequency`` [Hz]."""
    commands = square_wave(frequency, settings.amplitude, settings.duration, settings.command_period)
    return simulate_open_loop(
        plant,
        slider.initial_state(),
        commands,
        settings.command_period,
        settings.step,
        record_period=settings.record_period,
    )


def run_validation(
    plant: PlantParameters, out: Path, settings: ValidationSettings, figures: bool = True
) -> ValidationResult:
    """Run the free-contraction curve and the three square waves; write CSV, PNG and JSON."""
    if settings.amplitude > plant.valve.max_command:
        raise ValueError(
            f"the square-wave amplitude ({settings.amplitude:g} V) exceeds the valve's "
            f"max_command ({plant.valve.max_command:g} V); lower it"
        )
    out = Path(out)
    vector = plant.compiled()
    curve = free_contraction_curve(vector, plant.fluid.rated_pressure, settings.points_per_branch)
    stroke = max_stroke(vector, plant.fluid.rated_pressure)
    files = [out / "free_contraction.csv"]
    write_csv(
        files[0],
        {
            column_name("pressure", "Pa"): curve.pressure,
            column_name("contraction", "m"): curve.contraction,
            "branch": [b.value for b in curve.branch],
        },
    )
    responses: dict[float, SimulationResult] = {}
    for frequency in SQUARE_WAVE_FREQUENCIES:
        result = square_wave_response(plant, frequency, settings)
        responses[frequency] = result
        path = out / f"square_{frequency_label(frequency)}.csv"
        write_csv(
            path,
            {
                column_name("time", "s"): result.time,
                column_name("command", "V"): result.command,
                column_name("pressure", "Pa"): result.pressure,
                column_name("contraction", "m"): result.contraction,
            },
        )
        files.append(path)
    if figures:
        from famsim import plot

        files.append(plot.free_contraction_figure(curve, plant.name, out / "free_contraction.png"))
        for frequency, result in responses.items():
            files.append(
                plot.square_wave_figure(
                    result,
                    f"{plant.name}, {frequency:g} Hz square wave",
                    out / f"square_{frequency_label(frequency)}.png",
                )
            )
    summary = {
        "preset": plant.name,
        "max_stroke_m": stroke,
        "rated_pressure_pa": plant.fluid.rated_pressure,
        "settings": {
            "duration_s": settings.duration,
            "step_s": settings.step,
            "command_period_s": settings.command_period,
            "record_period_s": settings.record_period,
            "amplitude_v": settings.amplitude,
        },
        "square_waves": [square_wave_summary(f, r) for f, r in responses.items()],
        "parameters": plant.to_dict(),
    }
    files.append(out / "summary.json")
    write_json(files[-1], summary)
    return ValidationResult(curve, stroke, responses, files)


def square_wave_summary(frequency: float, result: SimulationResult) -> dict:
    """Status and the numbers a person reads off a square-wave response (SI units)."""
    settled = result.time >= result.time[-1] - 1.0 / frequency if result.time.size else np.array([], bool)
    contraction = result.contraction
    return {
        "frequency_hz": frequency,
        "status": result.status.name.lower(),
        "message": result.message,
        "failure_time_s": None if math.isnan(result.failure_time) else result.failure_time,
        "max_contraction_m": float(contraction.max()) if contraction.size else None,
        "last_period_min_contraction_m": float(contraction[settled].min()) if settled.any() else None,
        "last_period_max_contraction_m": float(contraction[settled].max()) if settled.any() else None,
        "max_pressure_pa": float(result.pressure.max()) if contraction.size else None,
    }
