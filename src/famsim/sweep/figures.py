"""A sweep's figures: error distributions per law, the share of runs in tolerance and in the
safe range, and the worst run of each law replayed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from famsim.plot import LAW_COLORS, _save, plt, tracking_figure
from famsim.sweep.spec import SweepSpec


def _groups(spec: SweepSpec, rows: list[dict[str, Any]]) -> list[tuple[str, list[dict[str, Any]]]]:
    groups = []
    for law in spec.laws:
        for scenario in spec.scenarios:
            chosen = [r for r in rows if r["law"] == law.name and r["scenario"] == scenario.name]
            label = law.name if len(spec.scenarios) == 1 else f"{law.name}\n{scenario.name}"
            groups.append((label, chosen))
    return groups


def error_distribution_figure(spec: SweepSpec, rows: list[dict[str, Any]], path: Path) -> Path:
    """Box plots of RMS and maximum tracking error [mm] of the completed runs, per law (and
    scenario), with every run as a dot."""
    groups = _groups(spec, rows)
    figure, axes = plt.subplots(1, 2, figsize=(max(7.0, 1.1 * len(groups) + 3), 4.2))
    for axis, metric, title in (
        (axes[0], "rms_error_m", "RMS error"),
        (axes[1], "max_abs_error_m", "max |error|"),
    ):
        data = [
            [r[metric] * 1e3 for r in chosen if r["status"] == "success" and r[metric] is not None]
            for _, chosen in groups
        ]
        positions = list(range(1, len(groups) + 1))
        shown = [(p, d) for p, d in zip(positions, data) if d]
        if shown:
            axis.boxplot([d for _, d in shown], positions=[p for p, _ in shown], widths=0.5, showfliers=False)
            for position, values in shown:
                law_index = [law.name for law in spec.laws].index(groups[position - 1][1][0]["law"])
                jitter = [position + 0.18 * ((i * 0.618) % 1 - 0.5) for i in range(len(values))]
                axis.plot(jitter, values, ".", ms=3, alpha=0.5, color=LAW_COLORS[law_index % len(LAW_COLORS)])
        tolerance = spec.tolerance.get(metric)
        if tolerance is not None:
            axis.axhline(tolerance * 1e3, color="tab:red", lw=1, ls=":", label="tolerance")
            axis.legend(fontsize=8)
        axis.set_xticks(positions, [label for label, _ in groups], fontsize=7)
        axis.set_ylabel(f"{title} [mm]")
        axis.set_yscale("log")
        axis.set_title(title, fontsize=9)
        axis.grid(True, alpha=0.3, which="both")
    figure.subplots_adjust(wspace=0.35)
    figure.suptitle(
        f"{spec.name}: {spec.experiment.name} / {spec.trajectory.name}, {len(rows)} runs", fontsize=9
    )
    return _save(figure, path)


def tolerance_figure(spec: SweepSpec, rows: list[dict[str, Any]], path: Path) -> Path:
    """Bars: the share of runs in tolerance and the share that stayed in the safe range."""
    groups = _groups(spec, rows)
    figure, axis = plt.subplots(figsize=(max(6.0, 0.9 * len(groups) + 2), 3.8))
    positions = list(range(len(groups)))
    shares_safe = [sum(bool(r["safe"]) for r in chosen) / max(len(chosen), 1) * 100 for _, chosen in groups]
    shares_ok = [
        sum(bool(r["in_tolerance"]) for r in chosen) / max(len(chosen), 1) * 100 for _, chosen in groups
    ]
    axis.bar(
        [p - 0.2 for p in positions], shares_safe, width=0.4, color="tab:blue", label="in the safe range"
    )
    axis.bar(
        [p + 0.2 for p in positions],
        shares_ok,
        width=0.4,
        color="tab:green",
        label="in tolerance" + ("" if spec.tolerance else " (no tolerance given: completed and safe)"),
    )
    axis.set_xticks(positions, [label for label, _ in groups], fontsize=7)
    axis.set_ylabel("share of runs [%]")
    axis.set_ylim(0, 105)
    axis.grid(True, axis="y", alpha=0.3)
    axis.legend(fontsize=8, loc="lower right")
    axis.set_title(f"{spec.name}: runs in tolerance and in the safe range", fontsize=9)
    return _save(figure, path)


def worst_case_figure(
    spec: SweepSpec,
    replays: list[tuple[str, Any, str]],
    path: Path,
    *,
    command_limit: float | None = None,
    valve_bandwidth: float = 0.0,
) -> Path:
    """The worst run of each law (largest maximum error), replayed: desired and actual
    contraction, the error, the command (with its limits ``+-command_limit`` [V]) and the
    pressure; the legend counts valve reversals through the valve's lag at ``valve_bandwidth`` [Hz]."""
    return tracking_figure(
        replays,
        f"{spec.name}: worst run of each law",
        path,
        command_limit=command_limit,
        valve_bandwidth=valve_bandwidth,
    )
