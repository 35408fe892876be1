"""famsim.plot's PNG writer and the CSV writers' one-call formatting."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
from PIL import Image

from famsim import files, plot
from famsim.plot import plt


def _line_figure():
    figure, axis = plt.subplots(figsize=(4, 3))
    axis.plot(np.linspace(0.0, 1.0, 50), np.linspace(0.0, 1.0, 50) ** 2)
    axis.set_title("a title")
    return figure


def test_save_crops_to_the_drawn_pixels_plus_the_margin(tmp_path):
    path = plot._save(_line_figure(), tmp_path / "f.png")
    pixels = np.asarray(Image.open(path).convert("RGBA"))
    drawn = (pixels != pixels[0, 0]).any(axis=2)
    rows, columns = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
    margin = round(plot._PAD_INCHES * plot.FIGURE_DPI)
    assert rows[0] == margin and pixels.shape[0] - 1 - rows[-1] == margin
    assert columns[0] == margin and pixels.shape[1] - 1 - columns[-1] == margin
    # the same picture as savefig's tight crop: its size within a few pixels
    buffer = io.BytesIO()
    _line_figure().savefig(buffer, format="png", dpi=plot.FIGURE_DPI, bbox_inches="tight")
    reference = Image.open(io.BytesIO(buffer.getvalue()))
    assert abs(reference.width - pixels.shape[1]) <= 4 and abs(reference.height - pixels.shape[0]) <= 4


def test_save_falls_back_to_savefig_when_the_drawing_reaches_the_edge(tmp_path):
    figure = _line_figure()
    figure.text(0.5, 0.99, "a note across the top edge", ha="center")  # a crop would cut it
    path = plot._save(figure, tmp_path / "f.png")
    pixels = np.asarray(Image.open(path).convert("RGBA"))
    drawn = (pixels != pixels[0, 0]).any(axis=2)
    assert not drawn.any(axis=1)[0]  # savefig's tight box grew to hold the whole note
    assert Image.open(path).height > 3 * plot.FIGURE_DPI


@pytest.mark.parametrize("scale", [1e-12, 1.0, 1e9])
def test_write_csv_float_columns_write_the_rows_text(tmp_path, scale):
    rng = np.random.default_rng(3)
    columns = {f"c{i} [m]": rng.normal(size=200) * scale for i in range(3)}
    columns["c0 [m]"][:5] = [np.nan, np.inf, -np.inf, -0.0, 0.0]
    files.write_csv(tmp_path / "fast.csv", columns)
    files.write_csv(tmp_path / "rows.csv", {k: list(v) for k, v in columns.items()})  # row by row
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "rows.csv").read_bytes()
    rows = list(csv.reader((tmp_path / "fast.csv").read_text().splitlines()))
    assert len(rows) == 201 and float(rows[7][1]) == pytest.approx(columns["c1 [m]"][6], rel=1e-11)


def test_time_series_is_savetxt_text(tmp_path):
    from types import SimpleNamespace

    from famsim.experiments.report import write_time_series

    rng = np.random.default_rng(4)
    fields = ("time", "desired", "contraction", "error", "command", "pressure", "tension", "surface")
    result = SimpleNamespace(**{name: rng.normal(size=300) * 10.0 ** rng.integers(-9, 9) for name in fields})
    write_time_series(tmp_path / "run.csv", SimpleNamespace(result=result))
    text = (tmp_path / "run.csv").read_text()
    expected = io.StringIO()
    np.savetxt(expected, np.column_stack([getattr(result, n) for n in fields]), delimiter=",", fmt="%.10g")
    assert text.split("\n", 1)[1] == expected.getvalue()


def _closed_loop_result(seed: int, samples: int = 400, ok: bool = True):
    from famsim.closed_loop import RECORD_COLUMNS, TIME, ClosedLoopResult
    from famsim.simulate import Status

    rng = np.random.default_rng(seed)
    record = np.cumsum(rng.normal(size=(samples, RECORD_COLUMNS)), axis=0) * 10.0 ** rng.integers(-3, 3)
    record[:, TIME] = np.arange(samples) * 1e-3
    return ClosedLoopResult(
        record, Status.SUCCESS if ok else Status.NON_FINITE, "" if ok else "diverged at 0.3 s", 1e-3
    )


def _figure_cases(seed: int):
    """Each figure ``plot`` keeps for reuse, drawn from data drawn from ``seed`` (the odd
    seeds with what the even ones lack: a failed run, command limits, a second branch)."""
    from famsim.quasistatic import Branch, FreeContraction
    from famsim.simulate import SimulationResult, Status

    rng = np.random.default_rng(seed)
    odd = seed % 2 == 1
    runs = [("smc", _closed_loop_result(seed)), ("qsmc", _closed_loop_result(seed + 7, ok=not odd))]
    time = np.arange(500) * 1e-3
    wave = SimulationResult(
        time,
        np.cumsum(rng.normal(size=(500, 4)), axis=0),
        np.sign(np.sin(20 * time)) * (3.0 + seed),
        Status.SUCCESS if not odd else Status.NON_FINITE,
        "" if not odd else "diverged",
    )
    pressure = np.linspace(0.0, 5e5 + 1e5 * seed, 20)
    curve = FreeContraction(
        np.concatenate([pressure, pressure[::-1]]),
        np.concatenate([np.sqrt(pressure), np.sqrt(pressure[::-1]) * (1.1 if odd else 1.0)]) * 1e-5,
        (Branch.PRESSURIZING,) * 20 + (Branch.DEPRESSURIZING,) * 20,
    )
    return {
        "tracking": lambda path: plot.tracking_figure(
            [(label, result, "") for label, result in runs],
            f"tracking {seed}",
            path,
            command_limit=None if not odd else 0.5 * abs(runs[0][1].command).max(),
            valve_bandwidth=50.0,
        ),
        "square wave": lambda path: plot.square_wave_figure(wave, f"wave {seed}", path),
        "free contraction": lambda path: plot.free_contraction_figure(curve, f"preset {seed}", path),
        "stiffness": lambda path: plot.stiffness_figure(
            [(label, result, 100.0 * (seed + 1)) for label, result in runs], f"pushes {seed}", path
        ),
    }


@pytest.mark.parametrize("kind", ["tracking", "square wave", "free contraction", "stiffness"])
@pytest.mark.parametrize("seeds", [(1, 2), (2, 1)])
def test_a_reused_figure_is_a_new_one_to_the_byte(tmp_path, kind, seeds):
    first, second = seeds
    plot._KEPT.figures = {}
    _figure_cases(first)[kind](tmp_path / "first.png")
    _figure_cases(second)[kind](tmp_path / "reused.png")  # the first one's figure, cleared
    plot._KEPT.figures = {}
    _figure_cases(second)[kind](tmp_path / "new.png")
    assert (tmp_path / "reused.png").read_bytes() == (tmp_path / "new.png").read_bytes()
    assert (tmp_path / "first.png").read_bytes() != (tmp_path / "new.png").read_bytes()


@pytest.mark.filterwarnings("ignore:No artists with labels found")  # nothing to draw is the point
def test_a_reused_figure_with_nothing_to_draw_is_a_new_one(tmp_path):
    """A kept figure cleared for a run that drew nothing (every run refused) must not keep the
    previous content's axis limits: the same PNG bytes as a new figure."""
    plot._KEPT.figures = {}
    plot.stiffness_figure([("a", _closed_loop_result(1), 100.0)], "t", tmp_path / "first.png")
    plot.stiffness_figure([("a", None, 100.0)], "t", tmp_path / "reused.png")
    plot._KEPT.figures = {}
    plot.stiffness_figure([("a", None, 100.0)], "t", tmp_path / "new.png")
    assert (tmp_path / "reused.png").read_bytes() == (tmp_path / "new.png").read_bytes()


def test_a_figure_that_cannot_be_drawn_is_closed_and_writes_nothing(tmp_path):
    before = plt.get_fignums()
    figure, axis = plt.subplots(figsize=(3, 2))
    axis.set_title(r"$\frac{1}$")  # mathtext cannot lay it out: the draw fails
    with pytest.raises(ValueError):
        plot._save(figure, tmp_path / "f.png")
    assert plt.get_fignums() == before  # not left open in pyplot's list
    assert list(tmp_path.iterdir()) == []
