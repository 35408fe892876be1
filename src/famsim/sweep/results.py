"""What a sweep writes: ``runs.parquet`` (one row a run) and ``summary.json``.

Columns are SI; the unit of each is in the Parquet file's metadata (key ``famsim``) and in
``summary.json``. Missing values (metrics of a refused run, the excursion of a safe one) are
nulls. The table holds only what the runs decide, never timings, so a sweep resumed after
a kill ends with the very table of an uninterrupted one.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from famsim.experiments.spec import METRIC_UNITS
from famsim.files import atomic_write_bytes
from famsim.sweep.execute import RESULT_COLUMNS
from famsim.sweep.spec import SweepSpec

IDENTITY_COLUMNS: dict[str, str] = {
    "run_id": "",
    "point": "",
    "sample": "",
    "law": "",
    "scenario": "",
    "seed": "",
}
_INTEGER_COLUMNS = {"run_id", "point", "sample", "seed"}
_TEXT_COLUMNS = {"law", "scenario", "status", "message", "excursion_quantity", "excursion_reason"}
_FLAG_COLUMNS = {"safe", "in_tolerance", "command_finite", "command_within_limit"}
QUANTILES = {"median": 0.5, "p95": 0.95}


def column_units(spec: SweepSpec) -> dict[str, str]:
    """Every column of the table, in order, with its SI unit ("" for none, "SI" for a
    varied field whose unit differs between laws)."""
    units = dict(IDENTITY_COLUMNS)
    units.update({v.field: (v.unit if v.unit is not None else "SI") for v in spec.variations})
    units.update(RESULT_COLUMNS)
    units.update(METRIC_UNITS)
    return units


def arrow_table(spec: SweepSpec, rows: list[dict[str, Any]]):  # noqa: ANN201 - pyarrow.Table
    import pyarrow as pa

    units = column_units(spec)
    arrays, fields = [], []
    for name in units:
        values = [row.get(name) for row in rows]
        if name in _INTEGER_COLUMNS:
            kind = pa.int64()
        elif name in _TEXT_COLUMNS:
            kind = pa.string()
        elif name in _FLAG_COLUMNS:
            kind = pa.bool_()
        else:
            kind = pa.float64()
            values = [
                None if v is None or (isinstance(v, float) and not math.isfinite(v)) else float(v)
                for v in values
            ]
        arrays.append(pa.array(values, type=kind))
        fields.append(pa.field(name, kind))
    metadata = {"famsim": json.dumps({"units": units, "sweep": spec.name, "digest": spec.digest()})}
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=metadata))


def write_table(path: Path, spec: SweepSpec, rows: list[dict[str, Any]]) -> Path:
    """``runs.parquet``, written atomically."""
    import pyarrow.parquet as pq

    buffer = io.BytesIO()
    pq.write_table(arrow_table(spec, rows), buffer)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def read_table(path: Path) -> list[dict[str, Any]]:
    """The rows of a ``runs.parquet`` as dictionaries."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def _statistics(values: list[float]) -> dict[str, float | None]:
    finite = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if finite.size == 0:
        return {"median": None, "p95": None, "max": None}
    out: dict[str, float | None] = {name: float(np.quantile(finite, q)) for name, q in QUANTILES.items()}
    out["max"] = float(finite.max())
    return out


EXCURSIONS_LISTED = 20


def summarize(
    spec: SweepSpec, rows: list[dict[str, Any]], gains: dict[str, Any] | None = None
) -> dict[str, Any]:
    """``summary.json``: per law and scenario, how many runs completed, stayed in the safe
    range and in tolerance, the distribution of RMS and maximum error (completed runs), the
    worst run, and the runs that left the safe range with when and why; ``gains`` (each law's
    :class:`~famsim.control.controller.Gains`) are recorded as used."""
    groups = []
    for law in spec.laws:
        for scenario in spec.scenarios:
            chosen = [r for r in rows if r["law"] == law.name and r["scenario"] == scenario.name]
            if not chosen:
                continue
            unsafe = [r for r in chosen if r["safe"] is False]
            safe = sum(r["safe"] is True for r in chosen)
            not_run = sum(r["status"] in ("refused", "error") for r in chosen)
            completed = [r for r in chosen if r["status"] == "success"]
            worst = max(
                completed,
                key=lambda r: r["max_abs_error_m"] if r["max_abs_error_m"] is not None else -1,
                default=None,
            )
            groups.append(
                {
                    "law": law.name,
                    "scenario": scenario.name,
                    "faults": [fault.describe() for fault in scenario.faults],
                    "runs": len(chosen),
                    "completed": len(completed),
                    "not_run": not_run,
                    "safe": safe,
                    "in_tolerance": sum(bool(r["in_tolerance"]) for r in chosen),
                    "share_safe": safe / len(chosen),
                    "share_in_tolerance": sum(bool(r["in_tolerance"]) for r in chosen) / len(chosen),
                    "commands_finite_and_saturated": all(
                        bool(r["command_finite"]) and bool(r["command_within_limit"]) for r in completed
                    ),
                    "rms_error_m": _statistics([r["rms_error_m"] for r in completed]),
                    "max_abs_error_m": _statistics([r["max_abs_error_m"] for r in completed]),
                    "worst_run": None
                    if worst is None
                    else {
                        "run_id": worst["run_id"],
                        "max_abs_error_m": worst["max_abs_error_m"],
                        "values": {v.field: worst.get(v.field) for v in spec.variations},
                    },
                    "statuses": {
                        status: sum(r["status"] == status for r in chosen)
                        for status in sorted({r["status"] for r in chosen})
                    },
                    "excursions": [
                        {
                            "run_id": r["run_id"],
                            "time_s": r["excursion_time_s"],
                            "quantity": r["excursion_quantity"],
                            "reason": r["excursion_reason"] or r["message"],
                        }
                        for r in unsafe[:EXCURSIONS_LISTED]
                    ],
                }
            )
    return {
        "sweep": spec.name,
        "description": spec.description,
        "experiment": spec.experiment.name,
        "trajectory": spec.trajectory.name,
        "laws": [law.name for law in spec.laws],
        "scenarios": [s.name for s in spec.scenarios],
        "gains": spec.gain_source,
        "samples": spec.samples,
        "grid_points": spec.grid_points,
        "runs": spec.run_count,
        "recorded": len(rows),
        "seed": spec.seed,
        "digest": spec.digest(),
        "variations": [v.describe() for v in spec.variations],
        "tolerance": spec.tolerance,
        "gain_values": {name: value.to_dict() for name, value in (gains or {}).items()},
        "safe_range": {
            "nominal_stand": {
                "min_contraction_m": spec.safe.min_contraction,
                "max_contraction_m": spec.safe.max_contraction,
                "max_pressure_pa": spec.safe.max_pressure,
            },
            "given": spec.safe_overrides,
            "note": "limits not given in [safe] follow each drawn stand (famsim.faults.SafeRange.for_plant)",
        },
        "units": column_units(spec),
        "groups": groups,
    }
