"""Figures, in the seed's style: quantities over time stacked, shared time axis, mm and kPa."""

from __future__ import annotations

import functools
import io
import struct
import threading
import zlib
from pathlib import Path
from typing import NamedTuple

import matplotlib
import matplotlib.lines
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from famsim.files import atomic_write_bytes  # noqa: E402
from famsim.quasistatic import Branch, FreeContraction  # noqa: E402
from famsim.simulate import SimulationResult  # noqa: E402

FIGURE_DPI = 110
"""Resolution of the figures' PNG files [dots per inch]."""

_PAD_INCHES = 0.1
"""Margin around the drawn content [in] (matplotlib's ``savefig.pad_inches``)."""


_KEPT = threading.local()
"""This thread's kept figures (:func:`_kept_figure`), by kind."""


def _kept_figure(kind: str, **subplots: object) -> tuple[plt.Figure, np.ndarray]:
    """``plt.subplots(**subplots)`` for a figure drawn many times in one process (a tracking
    figure per trajectory and gains, a square-wave figure per preset and frequency), made
    once a thread and cleared for each use instead of made again.

    A new figure costs its axes and, at its first draw, every tick of every axis (a tick is
    two lines, a grid line and two texts, each set up from matplotlib's settings): about 40 %
    of a tracking figure's time. The reused one is put back to what a new one is before each
    use: its lines, collections, patches, texts and legends removed, the titles emptied in
    their first colour, the colour cycle restarted, the data limits emptied and autoscaling
    on. ``_save`` draws it and leaves it open. ``kind`` names the layout, one figure per kind
    (tests/test_plot.py draws each kind new and reused and compares the PNG bytes).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    kept = getattr(_KEPT, "figures", None)
    if kept is None:
        kept = _KEPT.figures = {}
    if kind not in kept:
        figure, axes = plt.subplots(**subplots)
        # out of pyplot's list of open figures (this thread keeps it), drawn on an Agg canvas of its own
        plt.close(figure)
        FigureCanvasAgg(figure)
        colors = [tuple(t.get_color() for t in (a.title, a._left_title, a._right_title)) for a in figure.axes]
        figure._famsim_kept = colors  # type: ignore[attr-defined]
        kept[kind] = (figure, axes)
        return figure, axes
    figure, axes = kept[kind]
    for axis, colors in zip(figure.axes, figure._famsim_kept):  # type: ignore[attr-defined]
        for artist in [*axis.lines, *axis.collections, *axis.patches, *axis.texts, *axis.images]:
            artist.remove()
        if axis.legend_ is not None:
            axis.legend_.remove()
        for loc, color in zip(("center", "left", "right"), colors):
            axis.set_title("", loc=loc, color=color)
        axis.set_prop_cycle(None)
        axis.relim()
        axis.set_xlim(0.0, 1.0, auto=None)  # a new axis's limits: autoscaling moves them only for new artists
        axis.set_ylim(0.0, 1.0, auto=None)
        axis.set_autoscale_on(True)
    return figure, axes


def png_bytes(pixels: np.ndarray, dpi: float) -> bytes:
    """8-bit RGBA ``pixels`` (rows from the top, shape ``(height, width, 4)``) as the bytes of
    a PNG file whose resolution is ``dpi`` [dots per inch].

    Written here rather than by Pillow: Pillow tries the PNG row filters on every row to keep
    the best, which is most of its time, while a figure (flat background, thin lines, text)
    compresses as well unfiltered. Measured on the 105 figures of a reproduction: unfiltered,
    zlib level 3, 8.7 MB in 0.52 s of CPU; Pillow at its level 3, 8.9 MB in 1.29 s. Lossless
    either way (tests/test_plot.py decodes the file back to the same pixels).
    """
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    height, width, channels = pixels.shape
    if channels != 4:
        raise ValueError(f"png_bytes takes RGBA pixels (4 channels), got {channels}")
    rows = np.empty((height, 1 + 4 * width), dtype=np.uint8)
    rows[:, 0] = 0  # each row's filter byte: none
    rows[:, 1:] = pixels.reshape(height, 4 * width)
    per_metre = int(round(dpi / 0.0254))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return b"".join(
        (
            b"\x89PNG\r\n\x1a\n",
            chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)),  # 8-bit RGBA
            chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),  # pixels per metre
            chunk(b"IDAT", zlib.compress(rows.tobytes(), _PNG_COMPRESSION)),
            chunk(b"IEND", b""),
        )
    )


_PNG_COMPRESSION = 3
"""zlib's level for the figures' PNG files (:func:`png_bytes`): level 6 makes them 16 %
smaller in twice the time."""


def _save(figure: plt.Figure, path: Path, dpi: float = FIGURE_DPI) -> Path:
    """Write ``figure`` as a PNG cropped to what is drawn (as ``bbox_inches="tight"``), and close it.

    Drawn once: ``savefig(bbox_inches="tight")`` lays the figure out three times over (a draw
    to find its extent, the extent itself, which lays out every axis's ticks again, then the
    draw), and the layout (ticks, text) is most of a figure's cost. Here the figure is drawn
    once at ``dpi`` and the image cropped to the pixels that differ from the background, plus
    matplotlib's margin (``savefig.pad_inches``). The margins can differ from savefig's by a
    pixel or two (savefig crops to the artists' boxes, which hold a text's blank leading);
    the picture is the same. When something is drawn to the edge of the figure (it may reach
    past it, which a crop cannot show), the figure is saved by savefig as before. An artist
    placed wholly outside the figure's area (which savefig's tight box would take in) leaves
    no pixel to see and is not shown: famsim's figures draw inside theirs.
    """
    buffer = io.BytesIO()
    try:
        figure.set_dpi(dpi)
        canvas = figure.canvas
        _draw(figure)
        pixels = np.asarray(canvas.buffer_rgba())
        # one 32-bit word a pixel: compared at once, not channel by channel; the corner is background
        words = pixels.view(np.uint32).reshape(pixels.shape[:2])
        drawn = words != words[0, 0]
        rows, columns = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
        height, width = drawn.shape
        if rows.size and 0 < rows[0] and rows[-1] < height - 1 and 0 < columns[0] and columns[-1] < width - 1:
            pad = int(round(_PAD_INCHES * dpi))
            top, bottom = max(rows[0] - pad, 0), min(rows[-1] + 1 + pad, height)
            left, right = max(columns[0] - pad, 0), min(columns[-1] + 1 + pad, width)
            buffer.write(png_bytes(pixels[top:bottom, left:right], dpi))
        else:
            figure.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    finally:  # closed even when drawing fails (a text matplotlib cannot lay out): no figure left open
        if not hasattr(figure, "_famsim_kept"):
            plt.close(figure)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def _draw(figure: plt.Figure) -> None:
    """``figure.canvas.draw()``, with the axes' titles placed where matplotlib would place them
    at less cost.

    Before drawing an axes matplotlib moves its titles up past what could overlap them: the
    x axis's ticks and label when they are on top, and the y axis's offset text (``1e-3``,
    ``+5e2``), for which it lays out every tick of the y axis once more (a tenth of a
    tracking figure's time). famsim's axes have their x ticks at the bottom and rarely an
    offset text, and then the titles stay at the top of the axes (``y = 1``). So the
    figure is drawn with its titles there; when an axes with a title turns out to have
    something the titles would have been moved for (seen after the draw: an offset text,
    x ticks, tick labels or label on top, a twin or child axes), it is drawn again with matplotlib's
    placement, and the picture is the one matplotlib draws either way. Its texts are drawn
    from a cache of laid-out texts and rendered glyphs (:func:`_texts_cached`).
    """
    if not _draws_faster(figure):
        figure.canvas.draw()
        return
    placed = []
    for axes in figure.axes:
        titles = (axes.title, axes._left_title, axes._right_title)
        if axes._autotitlepos is False or not any(t.get_text() for t in titles):
            continue  # placed by hand, or nothing to place
        for title in titles:
            title.set_position((title.get_position()[0], 1.0))  # where matplotlib starts
        axes._autotitlepos = False
        placed.append(axes)
    # An axis lays out its ticks (locations, labels, their boxes) to draw them, and again to
    # place its label past them; within one draw nothing moves in between, so the second
    # layout is the first one's result (the same tick objects, the same texts).
    laid_out: dict[int, list] = {}
    axes_axis = [axis for axes in figure.axes for axis in axes._axis_map.values()]
    for axis in axes_axis:

        def update_ticks(axis: matplotlib.axis.Axis = axis, lay_out=axis._update_ticks) -> list:  # noqa: ANN001
            if id(axis) not in laid_out:
                laid_out[id(axis)] = lay_out()
            return laid_out[id(axis)]

        axis._update_ticks = update_ticks
    renderer = figure.canvas.get_renderer()  # the one the draw takes (kept while size and dpi are)
    cached = _texts_cached(renderer)
    try:
        figure.canvas.draw()
    finally:
        for axes in placed:
            axes._autotitlepos = None  # matplotlib's own placement again
        for axis in axes_axis:
            del axis._update_ticks  # the class's method again
        if cached:
            _uncache_texts(renderer)
    moved = [
        axes
        for axes in placed
        if axes.child_axes
        or len(axes._twinned_axes.get_siblings(axes)) > 1
        or len(figure._align_label_groups["title"].get_siblings(axes)) > 1
        or axes.xaxis.get_label_position() == "top"
        or any(t.tick2line.get_visible() or t.label2.get_visible() for t in _drawn_ticks(axes.xaxis))
        or (axes.yaxis.offsetText.get_visible() and axes.yaxis.offsetText.get_text())
    ]
    if moved:
        cached = _texts_cached(renderer)
        try:
            figure.canvas.draw()
        finally:
            if cached:
                _uncache_texts(renderer)


class _TextCache(threading.local):
    """This thread's laid-out texts and rendered glyphs (:func:`_texts_cached`)."""

    def __init__(self) -> None:
        self.layouts: dict = {}
        self.glyphs: dict = {}
        self.extents: dict = {}
        self.heights: dict = {}


_TEXTS = _TextCache()
_TEXT_CACHE_ENTRIES = 50_000
"""Entries a cache of :data:`_TEXTS` holds before it is emptied (a glyph bitmap is about
100 bytes: a few MB at most)."""


_MATPLOTLIB_RELEASE = tuple(int(part) for part in matplotlib.__version__.split(".")[:2] if part.isdigit())
"""matplotlib's (major, minor) release: the text cache of :func:`_draw` follows 3.11's drawing."""


def _texts_cached(renderer: object) -> bool:
    """Give the Agg ``renderer`` (for the one draw) a ``draw_text`` and a
    ``get_text_width_height_descent`` that keep what they compute: ``False`` (nothing to undo)
    when it already has them or its matplotlib lacks what they need.

    A figure's texts are mostly the same from one figure to the next (tick labels, axis
    labels, legends), and matplotlib lays each one out (FreeType's shaping) and renders each
    of its glyphs anew at every draw: a fifth of a figure's time. Kept here: a text's layout
    by its font's properties, size, resolution and string; a glyph's bitmap by its font file,
    size, resolution, transform and the position's fraction of a pixel (1/64 pixel, as
    FreeType places it), drawn where its whole pixels put it. FreeType renders an outline
    moved by whole pixels into the same bitmap moved by those pixels, so the picture is the
    one matplotlib draws (tests/test_plot.py compares the pixels with and without).
    """
    from matplotlib.backends import backend_agg

    if "draw_text" in vars(renderer) or not all(
        hasattr(renderer, name) for name in ("_prepare_font", "_renderer", "height", "dpi")
    ):
        return False
    from matplotlib import ft2font

    # matplotlib's per-glyph drawing (3.11), which _draw_text follows: an older release renders
    # a string at once, and draws its own way; a later one may change the private functions it
    # copies, so only the release it was checked on (tests/test_plot.py) takes it
    if not (
        _MATPLOTLIB_RELEASE == (3, 11)
        and all(hasattr(backend_agg, name) for name in ("get_hinting_flag", "RenderMode"))
        and hasattr(backend_agg.RendererAgg, "_draw_text_glyphs_and_boxes")
        and all(hasattr(ft2font.FT2Font, name) for name in ("_layout", "_render_glyph", "_set_transform"))
    ):
        return False
    renderer.draw_text = functools.partial(_draw_text, renderer)  # type: ignore[attr-defined]
    renderer.get_text_width_height_descent = functools.partial(_text_extent, renderer)  # type: ignore[attr-defined]
    renderer._get_font_height_metrics = functools.partial(_font_height_metrics, renderer)  # type: ignore[attr-defined]
    return True


def _uncache_texts(renderer: object) -> None:
    del renderer.draw_text  # type: ignore[attr-defined]
    del renderer.get_text_width_height_descent  # type: ignore[attr-defined]
    del renderer._get_font_height_metrics  # type: ignore[attr-defined]


def _font_key(prop: object) -> tuple | None:
    """What a FontProperties is (its ``__hash__``'s tuple), or None when it cannot be a key."""
    key = tuple(getattr(prop, "__dict__", {}).items())
    try:
        hash(key)
    except TypeError:
        return None
    return key if key else None


def _text_extent(renderer, s, prop, ismath):  # noqa: ANN001, ANN202 - matplotlib's signature
    from matplotlib.backends.backend_agg import RendererAgg, get_hinting_flag

    font = _font_key(prop) if ismath is False else None
    if font is None:
        return RendererAgg.get_text_width_height_descent(renderer, s, prop, ismath)
    key = (font, renderer.dpi, s, get_hinting_flag())
    extent = _TEXTS.extents.get(key)
    if extent is None:
        if len(_TEXTS.extents) > _TEXT_CACHE_ENTRIES:
            _TEXTS.extents.clear()
        extent = _TEXTS.extents[key] = RendererAgg.get_text_width_height_descent(renderer, s, prop, ismath)
    return extent


def _font_height_metrics(renderer, prop):  # noqa: ANN001, ANN202 - matplotlib's hook
    """A font's ascent, descent and line gap [pixels], as matplotlib 3.11's ``Text._get_layout``
    reads them from the font's tables when the renderer has no ``_get_font_height_metrics``
    (``(None, None, None)`` when the font has neither table: matplotlib then measures "lp"),
    kept by font properties and resolution."""
    from matplotlib.font_manager import fontManager, get_font

    font_key = _font_key(prop)
    key = (font_key, renderer.dpi)
    metrics = _TEXTS.heights.get(key) if font_key is not None else None
    if metrics is None:
        metrics = (None, None, None)
        font = get_font(fontManager._find_fonts_by_props(prop))
        for table_name, gap_key, ascent_key, descent_key in (
            ("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
            ("hhea", "lineGap", "ascent", "descent"),
        ):
            table = font.get_sfnt_table(table_name)
            if table is None:
                continue
            scale = (
                1 / font.get_sfnt_table("head")["unitsPerEm"] * prop.get_size_in_points() * renderer.dpi / 72
            )
            metrics = (table[ascent_key] * scale, -table[descent_key] * scale, table[gap_key] * scale)
            break
        if font_key is not None:
            _TEXTS.heights[key] = metrics
    return metrics


def _draw_text(renderer, gc, x, y, s, prop, angle, ismath=False, mtext=None):  # noqa: ANN001, ANN202
    """matplotlib 3.11's ``RendererAgg.draw_text`` for plain text, with :data:`_TEXTS`."""
    import math

    from matplotlib.backends.backend_agg import RendererAgg, RenderMode, get_hinting_flag

    font_key = _font_key(prop) if not ismath else None
    features = mtext.get_fontfeatures() if mtext is not None else None
    language = mtext.get_language() if mtext is not None else None
    try:
        key = (font_key, renderer.dpi, s, get_hinting_flag(), features, language)
        hash(key)
    except TypeError:
        font_key = None
    if font_key is None:
        return RendererAgg.draw_text(renderer, gc, x, y, s, prop, angle, ismath, mtext)
    flags = key[3]
    size = prop.get_size_in_points()
    items = _TEXTS.layouts.get(key)
    if items is None:
        if len(_TEXTS.layouts) > _TEXT_CACHE_ENTRIES:
            _TEXTS.layouts.clear()
        font = renderer._prepare_font(prop)
        items = _TEXTS.layouts[key] = [
            (item.ft_object, item.glyph_index, item.x, item.y)
            for item in font._layout(s, flags=flags, features=features, language=language)
        ]
    cos = math.cos(math.radians(angle))
    sin = math.sin(math.radians(angle))
    matrix = (0x10000 * np.array([[cos, -sin], [sin, cos]])).round().astype(int)
    matrix_key = tuple(matrix.ravel().tolist())
    antialiased = gc.get_antialiased()
    height = renderer.height
    for ft_object, glyph_index, dx, dy in items:  # dy is upwards, as FreeType's y
        across = round(0x40 * (x + dx * cos - dy * sin))
        up = round(0x40 * (height - y + dx * sin + dy * cos))
        glyph_key = (
            ft_object.fname,
            size,
            renderer.dpi,
            glyph_index,
            matrix_key,
            across & 63,
            up & 63,
            flags,
            antialiased,
        )
        glyph = _TEXTS.glyphs.get(glyph_key)
        if glyph is None:
            if len(_TEXTS.glyphs) > _TEXT_CACHE_ENTRIES:
                _TEXTS.glyphs.clear()
            ft_object.set_size(size, renderer.dpi)
            ft_object._set_transform(matrix, [across & 63, up & 63])
            bitmap = ft_object._render_glyph(
                glyph_index, flags, RenderMode.NORMAL if antialiased else RenderMode.MONO
            )
            buffer = np.array(bitmap.buffer)  # a copy: FreeType reuses its bitmap
            if not antialiased:
                buffer *= 0xFF
            glyph = _TEXTS.glyphs[glyph_key] = (buffer, bitmap.left, bitmap.top)
        buffer, left, top = glyph
        # draw_text_image's y is downwards and the bitmap's bottom side
        renderer._renderer.draw_text_image(
            buffer, left + (across >> 6), int(height) - (top + (up >> 6)) + buffer.shape[0], 0, gc
        )
    return None


_PRIVATE_AXES = ("_left_title", "_right_title", "_autotitlepos", "_axis_map", "_twinned_axes")
"""matplotlib's private attributes :func:`_draw` relies on (3.8-3.11); a release without one
draws the plain way (the same picture, at matplotlib's own cost), never fails."""


def _draws_faster(figure: plt.Figure) -> bool:
    """Whether ``figure``'s matplotlib has what :func:`_draw`'s shortcut needs."""
    return hasattr(figure, "_align_label_groups") and all(
        all(hasattr(axes, name) for name in _PRIVATE_AXES)
        and all(hasattr(axis, "_update_ticks") for axis in axes._axis_map.values())
        for axes in figure.axes
    )


def _drawn_ticks(axis: matplotlib.axis.Axis) -> list:
    """The ticks ``axis`` drew (it makes its tick objects when it first lays them out)."""
    return [
        *axis.majorTicks[: len(axis.get_majorticklocs())],
        *axis.minorTicks[: len(axis.get_minorticklocs())],
    ]


def envelope(x: np.ndarray, y: np.ndarray, spans: int) -> tuple[np.ndarray, np.ndarray]:
    """The points of the line ``(x, y)`` that draw it the same at a resolution of ``spans``
    equal spans of x: each span's first, lowest, highest and last point, in their order
    (the M4 aggregation of Jugel et al., VLDB 2014).

    With spans no wider than a pixel column, a line through the kept points covers the same
    pixels as the whole line: within a span it reaches the same lowest and highest value
    (a peak, a spike, a chattering band stay as they are, where a stride would drop them),
    and from one span to the next it takes the original segment (last point to first). A
    20 s run at 1 kHz has 20,001 samples for a plot about 640 pixels wide: the kept line has
    at most 4 points a span. ``x`` must be finite and non-decreasing and ``y`` finite;
    otherwise (or when there are no more than 4 points a span) the line is returned whole.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    count = x.shape[0]
    if count <= 4 * spans or y.shape != x.shape or not (np.isfinite(x).all() and np.isfinite(y).all()):
        return x, y
    reach = x[-1] - x[0]
    if not reach > 0.0 or (np.diff(x) < 0.0).any():
        return x, y
    span = np.minimum(((x - x[0]) * (spans / reach)).astype(np.int64), spans - 1)
    starts = np.flatnonzero(np.concatenate(([True], span[1:] != span[:-1])))
    ends = np.concatenate((starts[1:], [count])) - 1
    lengths = ends - starts + 1
    index = np.arange(count)
    lowest = np.minimum.reduceat(
        np.where(y == np.repeat(np.minimum.reduceat(y, starts), lengths), index, count), starts
    )
    highest = np.minimum.reduceat(
        np.where(y == np.repeat(np.maximum.reduceat(y, starts), lengths), index, count), starts
    )
    kept = np.zeros(count, dtype=bool)
    for chosen in (starts, lowest, highest, ends):
        kept[chosen] = True
    return x[kept], y[kept]


def _plot_line(
    axis: plt.Axes,
    x: np.ndarray,
    y: np.ndarray,
    *style: str,
    steps: bool = False,
    dpi: float = FIGURE_DPI,
    **line: object,
) -> list:
    """``axis.plot(x, y, *style, **line)`` (``axis.step(x, y, where="post", ...)`` with
    ``steps``), drawn through :func:`envelope` with spans of half the axis's pixel column at
    ``dpi`` (a figure's layout is set before its lines are drawn: its axes keep their
    positions), so that a line of tens of thousands of samples is drawn from a few thousand
    points and looks the same.

    Only the drawing takes the envelope: the line keeps all its samples for everything else
    matplotlib does with it (the data limits, and a legend at ``loc="best"``, which counts
    the samples under each place it could go; from the envelope's points it could choose
    another). Steps are the path matplotlib's ``steps-post`` draws: each value held until
    the next sample's time."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if steps and x.shape[0] > 1:
        x, y = np.repeat(x, 2)[1:], np.repeat(y, 2)[:-1]
    lines = axis.plot(x, y, *style, **line)
    columns = axis.get_position().width * axis.figure.get_figwidth() * dpi
    drawn = envelope(x, y, int(np.ceil(2.0 * columns)))
    if drawn[0].shape[0] < x.shape[0]:
        (kept,) = lines
        kept._famsim_envelope = drawn  # type: ignore[attr-defined]
        kept.draw = functools.partial(_draw_envelope, kept)  # type: ignore[method-assign]
    return lines


def _draw_envelope(line: matplotlib.lines.Line2D, renderer: object) -> None:
    """Draw ``line`` from its envelope (:func:`_plot_line`), then give it its samples back."""
    samples = line.get_xdata(orig=True), line.get_ydata(orig=True)
    line.set_data(*line._famsim_envelope)  # type: ignore[attr-defined]
    try:
        matplotlib.lines.Line2D.draw(line, renderer)
    finally:
        line.set_data(*samples)


def free_contraction_figure(curve: FreeContraction, title: str, path: Path) -> Path:
    """Contraction [mm] against pressure [kPa], one line per branch."""
    figure, axis = _kept_figure("free contraction", figsize=(6, 4))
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
    figure, axes = _kept_figure("square wave", nrows=3, ncols=1, figsize=(7, 6), sharex=True)
    _plot_line(axes[0], result.time, result.command, steps=True)
    axes[0].set_ylabel("command [V]")
    _plot_line(axes[1], result.time, result.pressure / 1e3)
    axes[1].set_ylabel("pressure [kPa]")
    _plot_line(axes[2], result.time, result.contraction * 1e3)
    axes[2].set_ylabel("contraction [mm]")
    axes[2].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    heading = title if result.ok else f"{title}\n{result.message}"
    axes[0].set_title(heading, fontsize=9 if not result.ok else None)
    return _save(figure, path)


LAW_COLORS = ("tab:red", "goldenrod", "tab:green", "tab:purple")
"""One colour per law, in the order of the seed's figures (red dashed, then yellow dashed)."""


def tracking_figure(
    runs: list, title: str, path: Path, *, command_limit: float | None = None, valve_bandwidth: float = 0.0
) -> Path:
    """The seed's control figures and what drives them: desired and actual contraction [mm]
    on top, the tracking error [mm], then the valve command [V] and the gauge pressure
    [kPa], one line per law. ``runs`` holds ``(label, result, message)`` with ``result`` a
    :class:`famsim.closed_loop.ClosedLoopResult` (or None for a refused run).

    The command limits ``+-command_limit`` [V] are drawn as dotted lines, so a saturated or
    chattering command (a band filled between them) shows at a glance; each law's legend
    entry gives its share of samples at the limit and its valve reversals per second (through
    the valve's dead band, the spool lagging at ``valve_bandwidth`` [Hz]; :mod:`famsim.metrics`)."""
    from famsim.metrics import command_activity

    figure, (top, error_axis, command_axis, pressure_axis) = _kept_figure(
        "tracking",
        nrows=4,
        ncols=1,
        figsize=(7.5, 8.5),
        sharex=True,
        gridspec_kw={"height_ratios": [3, 2, 2, 2]},
    )
    drawn_reference = False
    notes = []
    for index, (label, result, message) in enumerate(runs):
        color = LAW_COLORS[index % len(LAW_COLORS)]
        if result is None or result.record.shape[0] == 0:
            notes.append(f"{label}: {message}")
            continue
        if not drawn_reference:
            _plot_line(top, result.time, result.desired * 1e3, "-", color="black", lw=1.2, label="desired")
            drawn_reference = True
        _plot_line(top, result.time, result.contraction * 1e3, "--", lw=1.2, color=color, label=label)
        _plot_line(error_axis, result.time, result.error * 1e3, "--", lw=1.0, color=color, label=label)
        command_label = label
        if command_limit is not None and result.record.shape[0] > 1:
            activity = command_activity(
                result.time, result.command, limit=command_limit, valve_bandwidth=valve_bandwidth
            )
            command_label = (
                f"{label}: {activity.saturated_fraction:.0%} saturated, "
                f"{activity.sign_changes_per_s:.3g} valve reversals/s"
            )
        _plot_line(
            command_axis,
            result.time,
            result.command,
            steps=True,
            lw=0.7,
            color=color,
            alpha=0.85,
            label=command_label,
        )
        _plot_line(pressure_axis, result.time, result.pressure / 1e3, "-", lw=0.9, color=color, label=label)
        if not result.ok:
            notes.append(f"{label}: {result.message}")
    if command_limit is not None:
        # scaled to the commands, so that a small chatter shows; the limits when they are reached
        largest = max(
            [float(abs(r.command).max()) for _, r, _ in runs if r is not None and r.record.shape[0]] + [0.0]
        )
        reach = min(1.1 * command_limit, max(1.15 * largest, 0.02 * command_limit))
        if largest >= 0.5 * command_limit:
            for level in (command_limit, -command_limit):
                command_axis.axhline(level, color="0.3", ls=":", lw=0.9)
        command_axis.set_ylim(-reach, reach)
        command_axis.set_title(
            f"command limits ±{command_limit:g} V"
            + ("" if largest >= 0.5 * command_limit else " (off the scale)"),
            fontsize=7,
        )
    top.set_ylabel("contraction [mm]")
    error_axis.set_ylabel("error [mm]")
    command_axis.set_ylabel("command [V]")
    pressure_axis.set_ylabel("pressure [kPa]")
    pressure_axis.set_xlabel("time [s]")
    for axis in (top, error_axis, command_axis, pressure_axis):
        axis.grid(True, alpha=0.3)
    top.legend(fontsize=8, loc="best")
    if command_limit is not None:
        command_axis.legend(fontsize=7, loc="lower right")
    top.set_title(title, fontsize=9)
    if notes:
        error_axis.set_title("\n".join(notes), fontsize=7, color="tab:red")
    return _save(figure, path)


def stiffness_figure(runs: list, title: str, path: Path) -> Path:
    """Load-cell tension [N] against lengthening ``-e`` [mm], with the desired stiffness
    line; ``runs`` holds ``(label, result, desired stiffness [N/m])``."""
    figure, axis = _kept_figure("stiffness", figsize=(6, 4.5))
    for label, result, stiffness in runs:
        if result is None or result.record.shape[0] == 0:
            continue
        (line,) = axis.plot(-result.error * 1e3, result.tension, ".", ms=1.5, label=f"{label}")
        span = max(abs(result.tension).max(), 1e-9)
        if stiffness == stiffness and stiffness > 0:  # not NaN
            reach = span / stiffness * 1e3
            axis.plot(
                [-reach, reach],
                [-span, span],
                "-",
                color=line.get_color(),
                lw=0.8,
                label=f"{label} desired {stiffness:.4g} N/m",
            )
    axis.set_xlabel("lengthening -e [mm]")
    axis.set_ylabel("load-cell tension [N]")
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    axis.set_title(title, fontsize=9)
    return _save(figure, path)


# ---- model against data (famsim compare, famsim fit; seed figures A.1-A.4, A.11-A.14) ----


def _branch_masks(pressurizing):  # noqa: ANN001, ANN202 - bool array
    flags = np.asarray(pressurizing, dtype=bool)
    return ((Branch.PRESSURIZING, flags), (Branch.DEPRESSURIZING, ~flags))


def quasi_static_comparison_figure(
    pressure,
    measured,
    model,
    pressurizing,
    title: str,
    path: Path,
    load=None,  # noqa: ANN001 - arrays
) -> Path:
    """Measured (markers) and modelled (lines) contraction [mm] against pressure [kPa], by
    branch; with ``load`` [N], one curve per load held (a series) and branch, so that no line
    runs from one load's curve into the next."""
    figure, axis = plt.subplots(figsize=(6, 4))
    load = np.zeros_like(np.asarray(pressure, dtype=float)) if load is None else np.asarray(load, dtype=float)
    series = np.zeros(load.shape[0], dtype=int)
    series[1:] = np.cumsum(load[1:] != load[:-1])
    labels = list(dict.fromkeys(series.tolist()))
    for number, label in enumerate(labels):
        in_series = series == label
        held = f", {load[in_series][0]:.4g} N" if len(labels) > 1 else ""
        for (branch, mask), colour, marker in zip(_branch_masks(pressurizing), ("C0", "C1"), ("o", "s")):
            if len(labels) > 1:
                colour = f"C{number % 10}"
            rows = mask & in_series
            if not rows.any():
                continue
            axis.plot(
                pressure[rows] / 1e3,
                measured[rows] * 1e3,
                marker,
                ms=3,
                color=colour,
                label=f"data, {branch.value}{held}",
            )
            axis.plot(
                pressure[rows] / 1e3,
                model[rows] * 1e3,
                "-" if branch == Branch.PRESSURIZING else "--",
                color=colour,
                lw=1,
                label=f"model, {branch.value}{held}",
            )
    axis.set_xlabel("pressure [kPa]")
    axis.set_ylabel("contraction [mm]")
    axis.set_title(title, fontsize=9)
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=6 if len(labels) > 1 else 7)
    return _save(figure, path)


def quasi_static_error_figure(
    pressure, error_percent, pressurizing, threshold: float, title: str, path: Path
) -> Path:  # noqa: ANN001
    """Model minus data as % of the maximum stroke against pressure, by branch, with the seed's band."""
    figure, axis = plt.subplots(figsize=(6, 3.5))
    for (branch, mask), style in zip(_branch_masks(pressurizing), ("o", "s")):
        axis.plot(pressure[mask] / 1e3, error_percent[mask], style, ms=3, label=branch.value)
    _error_axis(axis, threshold, "pressure [kPa]", f"{title} (dashed: seed's {threshold:g}%)")
    axis.legend(fontsize=7)
    return _save(figure, path)


def _error_axis(axis: plt.Axes, threshold: float, x_label: str, title: str) -> None:
    """The seed's accuracy band and the labels of an error-against-x axis."""
    for level in (threshold, -threshold):
        axis.axhline(level, color="0.5", ls="--", lw=0.8)
    axis.set_xlabel(x_label)
    axis.set_ylabel("error [% of max stroke]")
    axis.set_title(title, fontsize=9)
    axis.grid(True, alpha=0.3)


def dynamic_comparison_figure(
    time,
    command,
    pressure,
    model_pressure,
    contraction,
    model_contraction,  # noqa: ANN001
    title: str,
    path: Path,
) -> Path:
    """Command, then measured and modelled pressure and contraction against time."""
    figure, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    _plot_line(axes[0], time, command, steps=True)
    axes[0].set_ylabel("command [V]")
    _plot_line(axes[1], time, pressure / 1e3, label="data")
    _plot_line(axes[1], time, model_pressure / 1e3, "--", label="model")
    axes[1].set_ylabel("pressure [kPa]")
    _plot_line(axes[2], time, contraction * 1e3, label="data")
    _plot_line(axes[2], time, model_contraction * 1e3, "--", label="model")
    axes[2].set_ylabel("contraction [mm]")
    axes[2].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    axes[1].legend(fontsize=7)
    axes[0].set_title(title, fontsize=9)
    return _save(figure, path)


def dynamic_error_figure(time, error_percent, threshold: float, title: str, path: Path) -> Path:  # noqa: ANN001
    """Model minus data contraction as % of the maximum stroke against time."""
    figure, axis = plt.subplots(figsize=(7, 3))
    _plot_line(axis, time, error_percent)
    _error_axis(axis, threshold, "time [s]", f"{title} (dashed: seed's mean {threshold:g}%)")
    return _save(figure, path)


class ForceMapCurve(NamedTuple):
    """One pressure of a force map, for the figures: the data, the model on a fine grid, and
    the errors at the data's points."""

    pressure: float  # [Pa] gauge
    contraction: np.ndarray  # [m] held lengths of the data
    force: np.ndarray  # [N] measured
    grid: np.ndarray  # [m] the model's contractions
    model_force: np.ndarray  # [N] the model along grid
    force_error_percent: np.ndarray  # model minus data, % of max force
    stroke_error_percent: np.ndarray  # holding length minus data, % of stroke (NaN at P = 0)


def _relative(contraction, relaxed_length: float):  # noqa: ANN001, ANN202
    return contraction / relaxed_length * 100.0


def force_map_figure(curves: list[ForceMapCurve], relaxed_length: float, title: str, path: Path) -> Path:
    """Force [N] against relative contraction [% of L0], one colour per pressure: the data as
    markers, the model as a line over the same lengths (no line joins two pressures)."""
    figure, axis = plt.subplots(figsize=(6.5, 4.5))
    for index, curve in enumerate(curves):
        colour = f"C{index % 10}"
        axis.plot(
            _relative(curve.contraction, relaxed_length),
            curve.force,
            "o",
            ms=3.5,
            color=colour,
            label=f"{curve.pressure / 1e3:.0f} kPa",
        )
        axis.plot(_relative(curve.grid, relaxed_length), curve.model_force, "-", lw=1, color=colour)
    axis.axhline(0.0, color="0.6", lw=0.6)
    axis.set_xlabel("contraction [% of L0]")
    axis.set_ylabel("force [N]")
    axis.set_title(f"{title} (markers: data; lines: model)", fontsize=9)
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=7, ncol=2)
    return _save(figure, path)


def force_map_error_figure(
    curves: list[ForceMapCurve], relaxed_length: float, threshold: float, title: str, path: Path
) -> Path:
    """The model's errors on a force map against relative contraction, per pressure: force as
    % of the largest measured force (top) and holding length as % of stroke (bottom, P > 0)."""
    figure, axes = plt.subplots(2, 1, figsize=(6.5, 5.5), sharex=True)
    for index, curve in enumerate(curves):
        colour = f"C{index % 10}"
        x = _relative(curve.contraction, relaxed_length)
        label = f"{curve.pressure / 1e3:.0f} kPa"
        axes[0].plot(x, curve.force_error_percent, "o-", ms=3, lw=0.8, color=colour, label=label)
        if curve.pressure > 0.0:
            axes[1].plot(x, curve.stroke_error_percent, "o-", ms=3, lw=0.8, color=colour, label=label)
    for axis, unit in zip(axes, ("% of max force", "% of stroke")):
        for level in (threshold, -threshold):
            axis.axhline(level, color="0.5", ls="--", lw=0.8)
        axis.set_ylabel(f"error [{unit}]")
        axis.grid(True, alpha=0.3)
    axes[1].set_xlabel("contraction [% of L0]")
    axes[0].set_title(f"{title} (dashed: {threshold:g}%)", fontsize=9)
    axes[0].legend(fontsize=7, ncol=2)
    return _save(figure, path)


def c3_figures(regression, out: Path) -> list[Path]:  # noqa: ANN001 - famsim.c3.C3Regression
    """C3 against L0, theta0 and D0 with their power laws (seed figures 9.2-9.4), and the
    combined regression's prediction against each fitted C3."""
    import math

    import numpy as np

    from famsim.c3 import DISPLAY_SCALE, VARIABLE_LABELS

    paths = []
    samples = regression.samples
    c3 = np.array([s.c3 for s in samples])
    for variable, name in (
        ("relaxed_length", "length"),
        ("braid_angle", "angle"),
        ("relaxed_diameter", "diameter"),
    ):
        values = np.array([s.value(variable) for s in samples])
        figure, axis = plt.subplots(figsize=(5, 3.5))
        axis.plot(values * DISPLAY_SCALE[variable], c3, "o")
        law = regression.single.get(variable)
        if law is not None:
            grid = np.linspace(values.min(), values.max(), 50)
            fitted = np.exp(law.intercept + law.exponents[variable] * np.log(grid))
            axis.plot(
                grid * DISPLAY_SCALE[variable],
                fitted,
                "-",
                label=f"C3 ~ {variable}^{law.exponents[variable]:.3g} (R^2 {law.r_squared:.2f})",
            )
            axis.legend(fontsize=7)
        else:
            axis.set_title("the same on every actuator: no fit", fontsize=8)
        axis.set_xlabel(VARIABLE_LABELS[variable])
        axis.set_ylabel("C3 [-]")
        axis.grid(True, alpha=0.3)
        paths.append(_save(figure, Path(out) / f"c3_vs_{name}.png"))
    law = regression.combined
    predicted = np.array([math.exp(law.predict_log({v: s.value(v) for v in law.variables})) for s in samples])
    figure, axis = plt.subplots(figsize=(4.5, 4))
    axis.plot(c3, predicted, "o")
    span = [min(c3.min(), predicted.min()), max(c3.max(), predicted.max())]
    axis.plot(span, span, "k--", lw=0.8)
    axis.set_xlabel("fitted C3 [-]")
    axis.set_ylabel("combined regression C3 [-]")
    axis.set_title(f"combined power law in {', '.join(law.variables)}", fontsize=8)
    axis.grid(True, alpha=0.3)
    paths.append(_save(figure, Path(out) / "c3_combined.png"))
    return paths
