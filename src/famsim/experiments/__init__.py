"""The seed's chapter-7 experiments as data files, their runner and their report.

:func:`run_and_write` runs experiment files and writes ``results.json``, the time series,
figures and report sections under one folder; ``famsim run`` and ``famsim reproduce`` use it.
"""

from __future__ import annotations

from pathlib import Path

from famsim.experiments.run import ExperimentOutcome, run_experiment, work_units
from famsim.experiments.spec import ExperimentSpec, builtin_experiments, load_experiment
from famsim.files import write_json
from famsim.progress import Progress

__all__ = [
    "ExperimentOutcome",
    "ExperimentSpec",
    "builtin_experiments",
    "load_experiment",
    "run_and_write",
    "run_experiment",
]


def run_and_write(
    specs: list[ExperimentSpec], out: Path, *, nested: bool, figures: bool = True, label: str = "experiments"
) -> list[ExperimentOutcome]:
    """Run each experiment with one progress bar, then write its files.

    ``nested``: each experiment's files go to ``out/experiments/<name>/`` (several files);
    otherwise straight into ``out`` (one file). ``out/results.json`` holds every run.
    """
    from famsim.experiments.report import results_document, write_experiment_files

    out = Path(out)
    outcomes = []
    with Progress(sum(work_units(s) for s in specs), label) as progress:
        for spec in specs:
            outcome = run_experiment(spec, on_progress=lambda count, what: progress.advance(what, count))
            write_experiment_files(
                outcome, out / "experiments" / spec.name if nested else out, figures=figures
            )
            outcomes.append(outcome)
    write_json(out / "results.json", results_document(outcomes))
    return outcomes


def figure_folders(outcomes: list[ExperimentOutcome], nested: bool) -> dict[str, str]:
    """Where the report finds each experiment's figures, relative to the report."""
    return {o.spec.name: (f"experiments/{o.spec.name}" if nested else ".") for o in outcomes}
