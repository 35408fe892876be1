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


def tracking_figure(runs: list, title: str, path: Path) -> Path:
    """The seed's control figures: desired and actual contraction [mm] on top, the tracking
    error [mm] below, one dashed line per law. ``runs`` holds ``(label, result, message)``
    with ``result`` a :class:`famsim.closed_loop.ClosedLoopResult` (or None for a refused run)."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True,
                                         gridspec_kw={"height_ratios": [3, 2]})
    drawn_reference = False
    notes = []
    for label, result, message in runs:
        if result is None or result.record.shape[0] == 0:
            notes.append(f"{label}: {message}")
            continue
        if not drawn_reference:
            top.plot(result.time, result.desired * 1e3, "-", color="tab:blue", lw=1.5, label="desired")
            drawn_reference = True
        line, = top.plot(result.time, result.contraction * 1e3, "--", lw=1.2, label=label)
        bottom.plot(result.time, result.error * 1e3, "--", lw=1.0, color=line.get_color(), label=label)
        if not result.ok:
            notes.append(f"{label}: {result.message}")
    top.set_ylabel("contraction [mm]")
    bottom.set_ylabel("error [mm]")
    bottom.set_xlabel("time [s]")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
    top.legend(fontsize=8, loc="best")
    top.set_title(title, fontsize=9)
    if notes:
        bottom.set_title("\n".join(notes), fontsize=7, color="tab:red")
    return _save(figure, path)


def stiffness_figure(runs: list, title: str, path: Path) -> Path:
    """Load-cell tension [N] against lengthening ``-e`` [mm], with the desired stiffness
    line; ``runs`` holds ``(label, result, desired stiffness [N/m])``."""
    figure, axis = plt.subplots(figsize=(6, 4.5))
    for label, result, stiffness in runs:
        if result is None or result.record.shape[0] == 0:
            continue
        line, = axis.plot(-result.error * 1e3, result.tension, ".", ms=1.5, label=f"{label}")
        span = max(abs(result.tension).max(), 1e-9)
        if stiffness == stiffness and stiffness > 0:  # not NaN
            reach = span / stiffness * 1e3
            axis.plot([-reach, reach], [-span, span], "-", color=line.get_color(), lw=0.8,
                      label=f"{label} desired {stiffness:.4g} N/m")
    axis.set_xlabel("lengthening -e [mm]")
    axis.set_ylabel("load-cell tension [N]")
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    axis.set_title(title, fontsize=9)
    return _save(figure, path)
