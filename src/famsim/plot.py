"""Figures, in the seed's style: quantities over time stacked, shared time axis, mm and kPa."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from famsim.files import atomic_write_bytes  # noqa: E402
from famsim.quasistatic import Branch, FreeContraction  # noqa: E402
from famsim.simulate import SimulationResult  # noqa: E402


def _save(figure: plt.Figure, path: Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def free_contraction_figure(curve: FreeContraction, title: str, path: Path) -> Path:
    """Contraction [mm] against pressure [kPa], one line per branch."""
    figure, axis = plt.subplots(figsize=(6, 4))
    for branch, style in ((Branch.PRESSURIZING, "-"), (Branch.DEPRESSURIZING, "--")):
        chosen = [b == branch for b in curve.branch]
        axis.plot(curve.pressure[chosen] / 1e3, curve.contraction[chosen] * 1e3, style, label=branch.value)
    axis.set_xlabel("pressure [kPa]")
    axis.set_ylabel("contraction [mm]")
    axis.set_title(f"{title}: free contraction")
    axis.grid(True, alpha=0.3)
    axis.legend()
    return _save(figure, path)


def square_wave_figure(result: SimulationResult, title: str, path: Path) -> Path:
    """Command, pressure and contraction against time."""
    figure, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    axes[0].step(result.time, result.command, where="post")
    axes[0].set_ylabel("command [V]")
    axes[1].plot(result.time, result.pressure / 1e3)
    axes[1].set_ylabel("pressure [kPa]")
    axes[2].plot(result.time, result.contraction * 1e3)
    axes[2].set_ylabel("contraction [mm]")
    axes[2].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    heading = title if result.ok else f"{title}\n{result.message}"
    axes[0].set_title(heading, fontsize=9 if not result.ok else None)
    return _save(figure, path)
