"""Sweeps: one experiment's closed loop run many times, under drawn and gridded parameters and
injected faults, with every finished run kept.

``run_sweep(load_sweep("study.toml"), "out/study")`` writes into the folder:

- ``journal.jsonl``: every finished run as it finishes (:mod:`famsim.sweep.journal`); a
  sweep started again on the same folder runs only what is missing;
- ``runs.parquet``: one row a run, its parameters, seed, status, safe-range verdict and
  metrics in SI (:mod:`famsim.sweep.results`);
- ``summary.json``: per law and scenario, the distributions, the shares in tolerance and in
  the safe range, and the runs that left it, with when and why;
- ``error_distributions.png``, ``tolerance.png``, ``worst_case.png``.

The runs go to threads here by default, or to a Dask cluster (``scheduler="tcp://..."``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from famsim.control.controller import Gains
from famsim.files import write_json
from famsim.progress import Progress
from famsim.sweep.execute import (
    RESULT_COLUMNS,
    RunCase,
    SweepError,
    connect,
    expand,
    in_run_order,
    make_context,
    run_dask,
    run_local,
    simulate_case,
    stand_of,
)
from famsim.sweep.journal import Journal, JournalError
from famsim.sweep.results import read_table, summarize, write_table
from famsim.sweep.spec import SweepSpec, gains_before_overrides, load_sweep, parse_sweep

__all__ = [
    "SweepError",
    "JournalError",
    "SweepOutcome",
    "load_sweep",
    "parse_sweep",
    "read_table",
    "resolve_gains",
    "run_sweep",
]


OUTPUT_FILES = ("runs.parquet", "summary.json", "error_distributions.png", "tolerance.png", "worst_case.png")
"""What a finished sweep writes beside its journal."""


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: ``rows`` (every run, in run-id order), ``summary``, how
    many runs this call carried out (``ran``) and found already done (``resumed``), the
    seconds it took, the files written and each law's gains."""

    spec: SweepSpec
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    ran: int
    resumed: int
    elapsed: float
    files: list[Path] = field(default_factory=list)
    gains: dict[str, Gains] = field(default_factory=dict)

    @property
    def runs_per_second(self) -> float:
        return self.ran / self.elapsed if self.elapsed > 0 else math.nan


def resolve_gains(spec: SweepSpec, on_progress: Callable[[str], None] | None = None) -> dict[str, Gains]:
    """Each law's gains: the seed's, the tuning start, or tuned on the nominal stand (the
    experiment's ``tune_on`` trajectory), with the sweep's ``[gains.LAW]`` overrides."""
    resolved: dict[str, Gains] = {}
    for law in spec.laws:
        gains = gains_before_overrides(law, spec.gain_source)
        if spec.gain_source == "tuned":
            from famsim.experiments.run import tune_law

            if on_progress is not None:
                on_progress(f"tuning {law.name} on the nominal stand ({law.tuning_evaluations} runs at most)")
            gains = tune_law(spec.experiment, law).gains
        resolved[law.name] = gains.replace(**spec.gain_overrides.get(law.name, {}))
    return resolved


def _gains_from_json(document: Any, spec: SweepSpec, out: Path) -> dict[str, Gains]:
    """The gains a journal's header recorded; a header famsim did not write is refused."""
    laws = {law.name for law in spec.laws}
    try:
        if not isinstance(document, dict) or set(document) != laws:
            raise TypeError(f"gains of {sorted(document) if isinstance(document, dict) else document!r}")
        gains = {name: Gains(**values) for name, values in document.items()}
        for name, value in gains.items():
            for item in dataclasses.fields(value):
                number = getattr(value, item.name)
                if item.name != "reaching" and (
                    isinstance(number, bool) or not isinstance(number, int | float)
                ):
                    raise TypeError(f"{name}.{item.name} = {number!r}")
    except (TypeError, ValueError) as error:
        raise JournalError(
            f"{out}: the journal's header records gains famsim cannot read ({' '.join(str(error).split())[:200]}); "
            "move the folder away, or --restart to discard its runs"
        ) from None
    return gains


_TEXT_COLUMNS = ("law", "scenario", "status")


def _row_check(spec: SweepSpec, cases: list[RunCase]) -> Callable[[dict[str, Any]], str | None]:
    """Why a journal row is not a run of ``spec`` (``None`` when it is one): its run id,
    law and scenario must be a case's, its status text, its metrics numbers or null."""
    from famsim.experiments.spec import METRIC_UNITS

    numeric = [name for name in METRIC_UNITS] + [name for name, unit in RESULT_COLUMNS.items() if unit]
    flags = ("safe", "in_tolerance", "command_finite", "command_within_limit")

    columns = {"run_id", "point", "sample", "law", "scenario", "seed"}
    columns |= {v.field for v in spec.variations} | set(RESULT_COLUMNS) | set(METRIC_UNITS)

    def check(row: dict[str, Any]) -> str | None:
        run_id = row["run_id"]
        if run_id >= len(cases):
            return f"run {run_id} is not one of this sweep's {len(cases)} runs"
        case = cases[run_id]
        for key in _TEXT_COLUMNS:
            if not isinstance(row.get(key), str):
                return f"run {run_id} has no {key} (got {row.get(key)!r})"
        if (row["law"], row["scenario"]) != (case.law, case.scenario):
            return f"run {run_id} is {case.law} / {case.scenario} here, not {row['law']} / {row['scenario']}"
        if set(row) != columns:
            odd = sorted(set(row) ^ columns)
            return f"run {run_id} has {'other' if set(row) - columns else 'missing'} columns ({', '.join(odd[:3])})"
        for key in numeric:
            value = row.get(key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
                return f"run {run_id}'s {key} is {value!r}, not a number"
        for key in flags:
            if row.get(key) is not None and not isinstance(row.get(key), bool):
                return f"run {run_id}'s {key} is {row.get(key)!r}, not true or false"
        for variation in spec.variations:
            value = row.get(variation.field)
            if isinstance(value, bool) or not isinstance(value, int | float):
                return f"run {run_id}'s {variation.field} is {value!r}, not a number"
        return None

    return check


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    restart: bool = False,
    figures: bool = True,
    gains: dict[str, Gains] | None = None,
    progress: bool = True,
    stop_after: int | None = None,
) -> SweepOutcome:
    """Run every run of ``spec`` not yet in ``out``'s journal, then write the table, the
    summary and the figures.

    Parameters
    ----------
    scheduler : a Dask scheduler address (``tcp://HOST:PORT``) to send the runs to; default
        the spec's ``sweep.scheduler``, else threads in this process
    workers : threads here (default: the spec's ``sweep.workers``, else the machine's cores)
    restart : discard the runs of another sweep found in ``out`` instead of refusing
    gains : each law's gains, instead of resolving them from ``spec.gain_source`` (how
        ``famsim reproduce`` reuses the gains it has just tuned)
    stop_after : stop after this many runs (the rest stays to do, as after a kill)
    """
    started = time.perf_counter()
    if gains is not None:
        relative = [
            v.field for v in spec.variations if v.field.startswith("gains.") and v.relative is not None
        ]
        if relative:
            raise ValueError(
                f"{', '.join(relative)} vary relative to the file's gains, not to the gains given "
                "here; give low and high in the sweep file instead"
            )
    out = Path(out)
    address = scheduler or spec.scheduler
    cases = expand(spec)
    client = connect(address) if address else None  # before anything is written
    try:
        return _run_sweep(
            spec, out, address, client, cases, workers, restart, figures, gains, progress, stop_after, started
        )
    finally:
        if client is not None:
            client.close()


def _run_sweep(
    spec: SweepSpec,
    out: Path,
    address: str | None,
    client: Any,
    cases: list[RunCase],
    workers: int | None,
    restart: bool,
    figures: bool,
    gains: dict[str, Gains] | None,
    progress: bool,
    stop_after: int | None,
    started: float,
) -> SweepOutcome:
    out.mkdir(parents=True, exist_ok=True)
    digest = spec.digest()
    if gains is not None:  # gains from outside the spec decide the runs too
        import hashlib
        import json

        given = json.dumps({k: v.to_dict() for k, v in sorted(gains.items())}, sort_keys=True)
        digest = hashlib.sha256((digest + given).encode()).hexdigest()[:16]
    existing = Journal.header_of(out, digest, restart)
    if restart:  # the discarded sweep's outputs must not outlive its journal
        for name in OUTPUT_FILES:
            (out / name).unlink(missing_ok=True)
    if existing is not None and "gains" in existing:
        resolved = _gains_from_json(existing["gains"], spec, out)
    else:
        resolved = (
            resolve_gains(spec, _say if progress else None)
            if gains is None
            else {name: value.replace(**spec.gain_overrides.get(name, {})) for name, value in gains.items()}
        )
    header = {
        "sweep": spec.name,
        "runs": spec.run_count,
        "gains": {k: v.to_dict() for k, v in resolved.items()},
    }
    context = make_context(spec, resolved)
    with Journal.open(out, digest, header, restart=restart, check_row=_row_check(spec, cases)) as journal:
        done = set(journal.rows)
        todo: list[RunCase] = [case for case in cases if case.run_id not in done]
        resumed = len(cases) - len(todo)
        if stop_after is not None:
            todo = todo[:stop_after]
        if progress and resumed:
            _say(f"{out}: {resumed} of {len(cases)} runs already done; running the other {len(todo)}")
        bar = Progress(len(todo), f"sweep {spec.name}") if progress else None

        def record(row: dict[str, Any]) -> None:
            journal.append(row)
            if bar is not None:
                bar.advance(f"run {row['run_id']} ({row['law']}, {row['scenario']})")

        def record_all(rows: list[dict[str, Any]]) -> None:
            for row in rows:
                record(row)

        try:
            if todo and address:
                run_dask(context, todo, address, spec.chunk_size, record_all, client=client)
            elif todo:
                run_local(context, todo, workers or spec.workers, record)
        finally:
            if bar is not None:
                bar.__exit__()
        rows = in_run_order(journal.rows.values())
    ran = len(todo)
    outcome = SweepOutcome(spec, rows, summarize(spec, rows, resolved), ran, resumed, 0.0, gains=resolved)
    if len(rows) == len(cases):
        outcome.files.append(write_table(out / "runs.parquet", spec, rows))
        outcome.files.append(out / "summary.json")
        write_json(out / "summary.json", outcome.summary)
        if figures:
            outcome.files += write_figures(spec, context, rows, cases, out)
    outcome.elapsed = time.perf_counter() - started
    return outcome


def write_figures(
    spec: SweepSpec, context: Any, rows: list[dict[str, Any]], cases: list[RunCase], out: Path
) -> list[Path]:
    """The sweep's three figures; the worst run of each law is simulated again to draw it."""
    from famsim.sweep.figures import error_distribution_figure, tolerance_figure, worst_case_figure

    files = [
        error_distribution_figure(spec, rows, out / "error_distributions.png"),
        tolerance_figure(spec, rows, out / "tolerance.png"),
    ]
    replays = []
    limits, bandwidths = [], []
    for law in spec.laws:
        completed = [
            r
            for r in rows
            if r["law"] == law.name and r["status"] == "success" and r["max_abs_error_m"] is not None
        ]
        if not completed:
            continue
        worst = max(completed, key=lambda r: r["max_abs_error_m"])
        result = simulate_case(context, cases[worst["run_id"]])
        plant, _, gains = stand_of(context, cases[worst["run_id"]])
        limits.append(min(gains.max_command, plant.valve.max_command))
        bandwidths.append(plant.valve.bandwidth)
        replays.append((f"{law.name}, run {worst['run_id']} ({worst['scenario']})", result, result.message))
    if replays:
        files.append(
            worst_case_figure(
                spec,
                replays,
                out / "worst_case.png",
                command_limit=max(limits),
                valve_bandwidth=min(bandwidths),
            )
        )
    return files


def _say(text: str) -> None:
    import sys

    print(text, file=sys.stderr, flush=True)
