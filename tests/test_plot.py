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


# ---- the min/max envelope of long lines, the PNG writer, the titles' placement ----


def _spans_of(x, spans):
    return np.minimum(((x - x[0]) * (spans / (x[-1] - x[0]))).astype(int), spans - 1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_envelope_keeps_each_spans_first_lowest_highest_and_last_point(seed):
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(0.0, 7.0, 20_001))
    y = np.cumsum(rng.normal(size=x.size))
    y[rng.integers(0, x.size, 30)] += rng.normal(scale=200.0, size=30)  # spikes a stride would miss
    y[5000:6000] = np.where(np.arange(1000) % 2, 10.0, -10.0)  # a chattering band
    spans = 640
    kept_x, kept_y = plot.envelope(x, y, spans)
    assert kept_x.size <= 4 * spans and kept_x.size < x.size / 5
    # the kept points are points of the line, in its order
    where = np.searchsorted(x, kept_x)
    assert (np.diff(where) > 0).all() and (x[where] == kept_x).all() and (y[where] == kept_y).all()
    span, kept_span = _spans_of(x, spans), _spans_of(kept_x, spans)
    for number in np.unique(span):
        original, kept = y[span == number], kept_y[kept_span == number]
        assert kept.min() == original.min() and kept.max() == original.max()
        assert kept[0] == original[0] and kept[-1] == original[-1]


def test_envelope_returns_a_line_it_cannot_shorten_whole():
    x = np.linspace(0.0, 1.0, 1000)
    y = np.sin(40 * x)
    for line, spans in (((x, y), 250), ((x[::-1], y), 10), ((x, np.where(x > 0.5, np.nan, y)), 10)):
        kept_x, kept_y = plot.envelope(*line, spans)
        assert kept_x.size == 1000 and np.array_equal(kept_y, line[1], equal_nan=True)


def _column_extents(pixels):
    drawn = (pixels[..., :3] < 128).all(axis=2)  # the dark line, not the light grid
    rows = np.where(drawn, np.arange(drawn.shape[0])[:, None], -1)
    return rows.max(axis=0), np.where(drawn, rows, drawn.shape[0]).min(axis=0)


@pytest.mark.parametrize("steps", [False, True])
def test_a_long_line_drawn_from_its_envelope_covers_the_same_pixel_rows(steps):
    """Each pixel column of the plot reaches the same highest and lowest row (within a pixel)
    whether the line is drawn from all 20,001 samples or from its envelope."""
    rng = np.random.default_rng(5)
    time = np.arange(20_001) * 1e-3
    values = np.cumsum(rng.normal(size=time.size)) * 0.1
    values[rng.integers(0, time.size, 20)] += 30.0  # single-sample spikes
    values[8000:9000] = np.where(np.arange(1000) % 3, 8.0, -8.0)  # chattering
    images = []
    for decimated in (False, True):
        figure, axis = plt.subplots(figsize=(7, 3))
        if decimated:
            (line,) = plot._plot_line(axis, time, values, "-", steps=steps, color="black", lw=0.8)
            assert line._famsim_envelope[0].size < time.size / 4 and line.get_xdata().size >= time.size
        elif steps:
            axis.step(time, values, where="post", color="black", lw=0.8)
        else:
            axis.plot(time, values, "-", color="black", lw=0.8)
        figure.set_dpi(plot.FIGURE_DPI)
        figure.canvas.draw()
        images.append(np.asarray(figure.canvas.buffer_rgba()).copy())
        plt.close(figure)
    (top_all, bottom_all), (top_kept, bottom_kept) = map(_column_extents, images)
    inside = top_all >= 0
    assert inside.sum() > 500 and (inside == (top_kept >= 0)).all()
    assert np.abs(top_all - top_kept)[inside].max() <= 1
    assert np.abs(bottom_all - bottom_kept)[inside].max() <= 1


def test_png_bytes_decode_to_the_same_pixels_and_resolution():
    rng = np.random.default_rng(2)
    pixels = rng.integers(0, 256, size=(37, 53, 4), dtype=np.uint8)
    image = Image.open(io.BytesIO(plot.png_bytes(pixels, 110)))
    assert image.mode == "RGBA" and np.array_equal(np.asarray(image), pixels)
    assert image.info["dpi"] == pytest.approx((110, 110), abs=0.01)


def _titled_figures():
    """Figures whose titles matplotlib places where famsim leaves them, and figures whose
    titles it moves up (an offset text on the y axis, ticks on top, a twin axes)."""

    def figure_with(extra):
        figure, axes = plt.subplots(2, 1, figsize=(5, 4), sharex=True)
        for axis in axes:
            axis.plot(np.linspace(0.0, 1.0, 30), np.linspace(0.0, 1.0, 30) ** 2)
            axis.set_title("a title\non two lines", fontsize=9)
            axis.set_title("left", loc="left", fontsize=9)  # where an offset text is
        extra(axes)
        return figure

    def offset(axes):
        axes[1].lines[0].remove()
        axes[1].plot([0.0, 1.0], [1e5, 1e5 + 1e-2])  # y labels as offsets from 1e5
        axes[1].relim()

    def twin(axes):
        axes[0].twinx().plot([0.0, 1.0], [3.0, 4.0])

    return {
        "plain": lambda axes: None,
        "offset text": offset,
        "ticks on top": lambda axes: axes[1].xaxis.tick_top(),  # the labelled x axis
        "label on top": lambda axes: (axes[0].set_xlabel("x"), axes[0].xaxis.set_label_position("top")),
        "twin": twin,
    }, figure_with


@pytest.mark.parametrize("case", ["plain", "offset text", "ticks on top", "label on top", "twin"])
def test_draw_places_titles_and_ticks_as_matplotlib_does(case):
    cases, figure_with = _titled_figures()
    drawn, heights = [], []
    for draw in (plot._draw, lambda figure: figure.canvas.draw()):
        figure = figure_with(cases[case])
        if not plot._draws_faster(figure):
            pytest.skip("this matplotlib lacks the private attributes of _draw's shortcut (it draws plainly)")
        figure.set_dpi(plot.FIGURE_DPI)
        draw(figure)
        drawn.append(np.asarray(figure.canvas.buffer_rgba()).copy())
        # the axes' own tick layout is back
        assert not any(
            "_update_ticks" in vars(a.xaxis) or "_update_ticks" in vars(a.yaxis) for a in figure.axes
        )
        heights.append([a.title.get_position()[1] for a in figure.axes])
        plt.close(figure)
    assert np.array_equal(drawn[0], drawn[1]) and heights[0] == heights[1]
    assert (max(heights[1]) > 1.0) == (case in ("offset text", "ticks on top", "label on top"))


def test_draw_without_matplotlibs_private_attributes_draws_plainly(monkeypatch):
    """A matplotlib release without one of the attributes ``_draw`` relies on: the plain draw,
    the same picture, no error."""
    cases, figure_with = _titled_figures()
    pictures = []
    for hide in (False, True):
        figure = figure_with(cases["offset text"])
        figure.set_dpi(plot.FIGURE_DPI)
        if hide:
            monkeypatch.setattr(plot, "_PRIVATE_AXES", (*plot._PRIVATE_AXES, "_not_in_any_release"))
            assert not plot._draws_faster(figure)
        plot._draw(figure)
        pictures.append(np.asarray(figure.canvas.buffer_rgba()).copy())
        plt.close(figure)
    assert np.array_equal(pictures[0], pictures[1])


def _text_figure(shift: float):
    """Texts of every kind _draw's text cache meets: the same strings at many fractions of a
    pixel, rotated, bold, in other sizes, not antialiased, mathtext, multi-line, and a legend."""
    figure, axis = plt.subplots(figsize=(5, 4))
    axis.plot([0.0, 1.0], [0.0, 1.0], label="a line ±5 %")
    for i in range(12):
        axis.text(0.05 + 0.0731 * i + shift, 0.1 + 0.0617 * i, "tick 0.25", fontsize=7 + i % 3)
    axis.text(0.5, 0.5, "rotated", rotation=90)
    axis.text(0.3, 0.7, "slanted", rotation=37, weight="bold")
    axis.text(0.6, 0.2, "not smoothed", antialiased=False)
    axis.text(0.2, 0.85, r"$\sigma^2$ and text")
    axis.set_title("two\nlines", fontsize=9)
    axis.set_ylabel("contraction [mm]")
    axis.legend(fontsize=8)
    figure.set_dpi(plot.FIGURE_DPI)
    return figure


def test_draw_caches_texts_and_glyphs_without_changing_a_pixel():
    plot._TEXTS.__init__()  # a cold cache
    for shift in (0.0, 0.0013, 0.0037):  # the first draw fills the cache, the next ones read it
        pictures = []
        for draw in (plot._draw, lambda figure: figure.canvas.draw()):
            figure = _text_figure(shift)
            draw(figure)
            pictures.append(np.asarray(figure.canvas.buffer_rgba()).copy())
            renderer = figure.canvas.get_renderer()
            assert "draw_text" not in vars(renderer)  # the renderer's own methods are back
            plt.close(figure)
        assert np.array_equal(pictures[0], pictures[1])
    if plot._draws_faster(_text_figure(0.0)) and plot._MATPLOTLIB_RELEASE == (3, 11):
        assert plot._TEXTS.glyphs and plot._TEXTS.layouts  # the cache was used
