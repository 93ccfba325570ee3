"""Plot helpers: every figure of the workbook gets labelled axes with units and the same look."""
from __future__ import annotations

import io
import os
from binascii import b2a_base64
from dataclasses import dataclass

import matplotlib
import matplotlib.image as mimage
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from ..checks import require

__all__ = ["Trace", "apply_style", "plot_signals", "overlay", "tornado", "tornados",
           "TIME_UNITS",
           "FIGURE_CHECK_ENV", "FigureLayoutError", "overlapping_texts", "check_figure",
           "figure_check", "png_once"]

#: Set to anything but ``0`` (the test suite's ``conftest.py`` does) to check every figure a
#: notebook shows or a tuner redraws: where texts overlap, :class:`FigureLayoutError`.
FIGURE_CHECK_ENV = "NUTRUNNER_FIGURE_CHECK"

TIME_UNITS = {"s": 1.0, "ms": 1e3, "µs": 1e6}

STYLE = {
    "figure.figsize": (8.0, 5.0),
    "figure.dpi": 90,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "axes.spines.top": False,
    "axes.spines.right": False,
    # printed at 0.65 (the report's scale): ticks and legends at 5.9 pt, labels at 6.5 pt
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "lines.linewidth": 1.6,
}


def apply_style() -> None:
    """Set the workbook's matplotlib style (call once at the top of a notebook).

    With :data:`FIGURE_CHECK_ENV` set, every figure printed from then on (shown inline, saved)
    is checked by :func:`check_figure` first.
    """
    plt.rcParams.update(STYLE)
    if figure_check():
        _check_printed_figures()
    _show_inline_once()


#: How far [in] around the figure :func:`png_once` draws, for what lies outside it (a legend
#: beside the axes, a label below them).
INK_MARGIN = 3.0


def png_once(fig, dpi: float | None = None) -> bytes | None:
    """The PNG ``savefig(bbox_inches="tight")`` gives, drawn once instead of twice.

    The tight box needs the figure laid out before it is drawn, so matplotlib draws a figure
    twice for it (and lays it out a third time for the box); in this workbook that was about
    half of a notebook's figure time. Here the figure is drawn once on a canvas
    :data:`INK_MARGIN` larger on every side, and cropped to its ink plus
    ``savefig.pad_inches`` (so a drawing without axes, a block diagram, loses the white of its
    invisible axes' box). ``None`` where that may not give the figure (print it the usual
    way):

    * a figure legend, a visible edge of the figure, or a figure-level artist placed in
      inches from the canvas's corner: the larger canvas would move or frame them;
    * a text, legend or unclipped artist beyond the larger canvas (as this draw laid it out),
      or ink at its edge: the crop would cut it;
    * a canvas whose corner is not the figure's face colour, or a buffer of another size
      than the last draw's canvas (a last draw that was not the print's).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : float, optional
        Pixels per inch (default: the figure's).
    """
    edge = matplotlib.colors.to_rgba(fig.get_edgecolor())
    placed = (fig.transFigure, fig.transSubfigure)
    if fig.legends or (fig.patch.get_linewidth() > 0 and edge[3] > 0) or any(
            a.get_transform() not in placed
            for a in (*fig.texts, *fig.patches, *fig.lines, *fig.images, *fig.artists)):
        return None
    dpi = float(dpi or fig.dpi)
    width, height = fig.get_size_inches()
    m = INK_MARGIN
    box = Bbox.from_bounds(-m, -m, width + 2 * m, height + 2 * m)
    raw, beyond = io.BytesIO(), []
    # what lies beyond the larger canvas as each draw laid it out (a layout engine draws once
    # more before, on the figure's own canvas), and the canvas's size in pixels: the last
    # draw's are the print's
    cid = fig.canvas.mpl_connect("draw_event", lambda event: beyond.append(
        (_beyond(fig, event.renderer), int(event.renderer.width),
         int(event.renderer.height))))
    try:
        fig.canvas.print_figure(raw, format="rgba", dpi=dpi, bbox_inches=box,
                                facecolor=fig.get_facecolor(), edgecolor=fig.get_edgecolor())
    finally:
        fig.canvas.mpl_disconnect(cid)
    if not beyond or beyond[-1][0]:
        return None
    pixels = np.frombuffer(raw.getbuffer(), np.uint8)
    # the last draw's canvas size: the box's inches times the dpi may fall a rounding short
    # of an integer (827.9999...), which matplotlib sizes as int(size + 1e-8) = 828 and int()
    # alone truncated to 827 (7 of the workbook's figures then drew three times: declined
    # here after their draw, printed the usual way)
    _, w, h = beyond[-1]
    if pixels.size != w * h * 4:
        return None
    img = pixels.reshape(h, w, 4)
    face = np.round(np.asarray(matplotlib.colors.to_rgba(fig.get_facecolor())) * 255)
    if np.max(np.abs(img[0, 0].astype(float) - face)) > 1:
        return None                                  # the corner is not the figure's face
    words = img.view(np.uint32)[:, :, 0]
    ink = words != words[0, 0]
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    if not rows.size or rows[0] == 0 or cols[0] == 0 or rows[-1] == h - 1 or \
            cols[-1] == w - 1:
        return None
    pad = int(round(matplotlib.rcParams["savefig.pad_inches"] * dpi))
    crop = img[max(rows[0] - pad, 0):rows[-1] + pad + 1, max(cols[0] - pad, 0):cols[-1] + pad + 1]
    out = io.BytesIO()
    mimage.imsave(out, np.ascontiguousarray(crop), format="png", origin="upper", dpi=dpi)
    return out.getvalue()


def _beyond(fig, renderer) -> list[str]:
    """What of ``fig`` lies outside ``renderer``'s canvas as it laid it out, described.

    Every visible text and legend, and every artist drawn unclipped (``clip_on=False``).
    """
    def outside(extent):
        return not (extent.x0 >= 0 and extent.y0 >= 0 and extent.x1 <= renderer.width
                    and extent.y1 <= renderer.height)

    found = []
    for what, artist in [("figure text", t) for t in fig.texts] + \
            [("figure title", t) for t in (fig._suptitle, fig._supxlabel, fig._supylabel)
             if t is not None] + \
            [(f"axes {k} text", t) for k, ax in enumerate(fig.axes)
             for t in (*ax.texts, ax.title, ax._left_title, ax._right_title,
                       ax.xaxis.label, ax.yaxis.label, ax.get_legend()) if t is not None] + \
            [(f"axes {k} unclipped artist", a) for k, ax in enumerate(fig.axes)
             for a in (*ax.lines, *ax.patches, *ax.collections, *ax.images, *ax.artists)
             if not a.get_clip_on()]:
        if not artist.get_visible() or (hasattr(artist, "get_text") and not artist.get_text()):
            continue
        try:
            extent = artist.get_window_extent(renderer)
        except Exception:                    # noqa: BLE001 - no extent: cannot be sure of it
            found.append(what)
            continue
        if np.all(np.isfinite(extent.get_points())) and outside(extent):
            found.append(what)
    return found


def _inline_png(fig) -> str | None:
    """A figure as the inline backend shows it (base64 PNG), by :func:`png_once`."""
    from matplotlib_inline.config import InlineBackend

    if not fig.axes and not fig.lines:         # as IPython: an empty figure shows nothing
        return None
    kwargs = dict(InlineBackend.instance().print_figure_kwargs)
    data = png_once(fig) if kwargs == {"bbox_inches": "tight"} else None
    if data is None:
        from IPython.core.pylabtools import print_figure
        return print_figure(fig, "png", base64=True, **kwargs)
    return b2a_base64(data, newline=False).decode("ascii")


def _show_inline_once() -> None:
    """In a notebook, show figures by :func:`png_once`.

    Only where the inline backend shows figures as PNG alone, with its default print
    arguments (the tight box): a notebook that asked for SVG, retina PNGs or other arguments
    keeps what it asked for; asked for later, the backend's own formatters replace this one.
    """
    try:
        from IPython import get_ipython
    except ImportError:
        return
    shell = get_ipython()
    if shell is None or "inline" not in (matplotlib.get_backend(auto_select=False) or ""):
        return
    # the backend sets its formatters when first imported (once per kernel): before ours
    import matplotlib_inline.backend_inline  # noqa: F401
    from matplotlib_inline.config import InlineBackend

    config = InlineBackend.instance()
    if set(config.figure_formats) != {"png"} or \
            dict(config.print_figure_kwargs) != {"bbox_inches": "tight"}:
        return
    shell.display_formatter.formatters["image/png"].for_type(Figure, _inline_png)


class FigureLayoutError(AssertionError):
    """Texts of a figure overlap (labels, tick labels, titles, legends): it cannot be read."""


def figure_check() -> bool:
    """Whether figures are checked (:data:`FIGURE_CHECK_ENV` set to anything but ``0``)."""
    return os.environ.get(FIGURE_CHECK_ENV, "0") not in ("", "0")


def _texts(fig, renderer):
    """``(owner, what, bounding box)`` of every text drawn: owner is an axes' number or -1."""
    found, seen = [], set()

    def add(owner, what, artist):
        if artist is None or id(artist) in seen or not artist.get_visible():
            return
        seen.add(id(artist))
        if hasattr(artist, "get_text") and not artist.get_text().strip():
            return
        found.append((owner, what, artist.get_window_extent(renderer)))

    for k, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y")):
            if not axis.get_visible():
                continue
            add(k, f"{name} label {axis.label.get_text()!r}", axis.label)
            lo, hi = sorted(axis.get_view_interval())
            slack = 1e-9 * (abs(lo) + abs(hi))
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                loc = tick.get_loc()
                if loc is None or not lo - slack <= loc <= hi + slack or not tick.get_visible():
                    continue
                for label in (tick.label1, tick.label2):
                    add(k, f"{name} tick label {label.get_text()!r}", label)
        for title in (ax.title, ax._left_title, ax._right_title):
            add(k, f"title {title.get_text()!r}", title)
        for text in ax.texts:
            add(k, f"text {text.get_text()!r}", text)
        legend = ax.get_legend()
        if legend is not None:
            add(k, "legend", legend)
    for name in ("_suptitle", "_supxlabel", "_supylabel"):
        text = getattr(fig, name, None)
        if text is not None:
            add(-1, f"figure title {text.get_text()!r}", text)
    for text in fig.texts:
        add(-1, f"text {text.get_text()!r}", text)
    for legend in fig.legends:
        add(-1, "figure legend", legend)
    return found


def overlapping_texts(fig, renderer=None, tolerance_px: float = 1.0) -> list[str]:
    """Texts of ``fig`` that overlap another text or another axes' plot, described.

    ``[]`` where every text is clear. The texts are the axis labels, drawn tick labels,
    titles, texts and legends of every visible axes, and the figure's own titles and legends,
    as laid out by ``renderer`` (a draw's; by default the figure is laid out without
    rendering). Two boxes overlap where they share more than ``tolerance_px`` pixels both
    ways. Tick labels of one axis that touch each other count too (crowded ticks do not read
    either), and so does a text over the plotting area of another axes than its own or its
    twin's.
    """
    if renderer is None:
        fig.draw_without_rendering()
        renderer = fig.canvas.get_renderer()
    texts = _texts(fig, renderer)

    def where(own):
        return "the figure" if own < 0 else f"axes {own}"

    def overlap(a, b):
        return min(a.x1, b.x1) - max(a.x0, b.x0) > tolerance_px and \
            min(a.y1, b.y1) - max(a.y0, b.y0) > tolerance_px

    clash = []
    for i, (own_a, what_a, a) in enumerate(texts):
        clash += [f"{what_a} of {where(own_a)} overlaps {what_b} of {where(own_b)}"
                  for own_b, what_b, b in texts[i + 1:] if overlap(a, b)]
    # a text of one axes (or of the figure) over the plotting area of another
    areas = [(k, ax.get_window_extent(renderer)) for k, ax in enumerate(fig.axes)
             if ax.get_visible() and ax.axison]
    for own, what, box in texts:
        clash += [f"{what} of {where(own)} runs into the plotting area of axes {k}"
                  for k, area in areas if k != own and not _twins(fig, own, k)
                  and overlap(box, area)]
    return clash


def _twins(fig, a: int, b: int) -> bool:
    """Whether axes ``a`` and ``b`` of ``fig`` share their area (``twinx``, ``twiny``)."""
    if a < 0:
        return False
    first, second = fig.axes[a], fig.axes[b]
    return second in first._twinned_axes.get_siblings(first)


def _title_of(fig) -> str:
    suptitle = getattr(fig, "_suptitle", None)
    if suptitle is not None and suptitle.get_text():
        return suptitle.get_text()
    return next((ax.get_title() for ax in fig.axes if ax.get_title()), "untitled")


def check_figure(fig, renderer=None) -> None:
    """Raise :class:`FigureLayoutError` naming the texts of ``fig`` that overlap, if any."""
    _raise_on(fig, overlapping_texts(fig, renderer))


def _raise_on(fig, clash: list) -> None:
    if clash:
        more = f"; and {len(clash) - 3} more" if len(clash) > 3 else ""
        raise FigureLayoutError(f"figure {_title_of(fig)!r}: texts overlap: "
                                f"{'; '.join(clash[:3])}{more}")


_PRINT_FIGURE = FigureCanvasBase.print_figure


def _checked_print_figure(self, *args, **kwargs):
    """``print_figure``, and :func:`check_figure` on the texts as that print laid them out."""
    seen = []
    cid = self.mpl_connect("draw_event", lambda event: seen.append(
        overlapping_texts(self.figure, event.renderer)))
    try:
        out = _PRINT_FIGURE(self, *args, **kwargs)
    finally:
        self.mpl_disconnect(cid)
    if seen:
        _raise_on(self.figure, seen[-1])
    return out


def _check_printed_figures() -> None:
    """From now on, every figure printed in this process is checked (see :func:`apply_style`)."""
    FigureCanvasBase.print_figure = _checked_print_figure


@dataclass(frozen=True)
class Trace:
    """One signal to plot: its name in a SimResult, axis label, unit and a display scale."""

    signal: str
    label: str
    unit: str
    scale: float = 1.0


def plot_signals(result, traces, time_unit="ms", title=None, axes=None, label=None,
                 style=None, t_max=None, columns=1):
    """Plot signals of a :class:`~nutrunner_lib.sim.results.SimResult`, one axis per trace.

    Parameters
    ----------
    result : SimResult
        The simulation.
    traces : sequence of Trace
        What to plot; each axis is labelled ``label [unit]``.
    time_unit : {'s', 'ms', 'µs'}
        Unit of the time axis.
    axes : sequence of Axes, optional
        Draw into these (to overlay several results); a new figure otherwise.
    label : str, optional
        Legend label for this result.
    style : dict, optional
        Line keyword arguments (colour, linestyle, ...).
    t_max : float, optional
        Right end of the time axis [s]; only the data up to it is drawn, so the y-axes scale
        to what is shown.
    columns : int
        Axes side by side (filled row by row), for many traces: the figure stays wide rather
        than tall, and legible when printed.

    Returns
    -------
    (Figure, list of Axes, list of Line2D)
    """
    if time_unit not in TIME_UNITS:
        raise ValueError(f"plot_signals: time_unit = {time_unit!r}: expected one of "
                         f"{list(TIME_UNITS)}")
    traces = list(traces)
    if axes is None:
        columns = require("columns", columns, "count", "plot_signals")
        rows = -(-len(traces) // columns)
        # columns wide enough apart for the tick labels and a label on two lines between them
        fig, grid = plt.subplots(rows, columns, sharex=True, squeeze=False,
                                 figsize=(8.0 if columns == 1 else 5.5 * columns,
                                          (1.9 if columns == 1 else 1.6) * rows + 0.6),
                                 gridspec_kw=None if columns == 1 else {"wspace": 0.3})
        axes = list(grid.ravel()[:len(traces)])
        for ax in grid.ravel()[len(traces):]:
            ax.set_visible(False)
    else:
        axes = list(axes)
        fig = axes[0].figure
    keep = slice(None) if t_max is None else result.time <= t_max * (1 + 1e-12)
    t = result.time[keep] * TIME_UNITS[time_unit]
    lines = []
    for ax, tr in zip(axes, traces, strict=True):
        (line,) = ax.plot(t, np.asarray(result[tr.signal])[keep] * tr.scale, label=label,
                          **(style or {}))
        lines.append(line)
        _fit_ylabel(ax, tr)
    for ax in _bottom_axes(axes):
        ax.set_xlabel(f"time [{time_unit}]")
        ax.xaxis.set_tick_params(labelbottom=True)
    if t_max is not None:
        axes[-1].set_xlim(0, t_max * TIME_UNITS[time_unit])
    if title:
        axes[0].set_title(title)
    if label:
        axes[0].legend(loc="best")
    fig.align_ylabels(axes)
    return fig, axes, lines


def _fit_ylabel(ax, tr: Trace) -> None:
    """``label [unit]`` beside the axes, on two lines where one would be taller than the axes.

    One line longer than the axes' height runs into the labels of the axes above and below.
    """
    label = ax.set_ylabel(f"{tr.label} [{tr.unit}]")
    get_renderer = getattr(ax.figure.canvas, "get_renderer", None)
    if get_renderer is not None and \
            label.get_window_extent(get_renderer()).height > ax.get_window_extent().height:
        ax.set_ylabel(f"{tr.label}\n[{tr.unit}]")


def _bottom_axes(axes):
    """The lowest visible axes of each column of a grid (or of a list of axes)."""
    lowest = {}
    for ax in axes:
        spec = ax.get_subplotspec()
        col = spec.colspan.start if spec is not None else 0
        row = spec.rowspan.stop if spec is not None else 0
        if col not in lowest or row >= lowest[col][0]:
            lowest[col] = (row, ax)
    return [ax for _, ax in lowest.values()]


def overlay(results: dict, traces, time_unit="ms", title=None, t_max=None, styles=None,
            columns=1):
    """Overlay several results (``{legend label: SimResult}``) on shared axes.

    ``columns`` as for :func:`plot_signals`. One legend names the results for every panel,
    beside the top row (as the tuners have it), where it covers no curve.
    """
    axes = None
    fig = None
    styles = styles or {}
    for k, (name, res) in enumerate(results.items()):
        fig, axes, _ = plot_signals(res, traces, time_unit, title if k == 0 else None, axes,
                                    label=name, style=styles.get(name), t_max=t_max,
                                    columns=columns)
    for ax in axes:
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    axes[min(columns, len(axes)) - 1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0),
                                             borderaxespad=0)
    return fig, axes


def tornado(ax, oat, result: str, top: int = 6, label: str | None = None):
    """A tornado chart of one headline result: its change at both ends of each estimate's range.

    Parameters
    ----------
    ax : Axes
        Where to draw.
    oat : nutrunner_lib.studies.sensitivity.OneAtATime
        The one-at-a-time study.
    result : str
        The result's name (:data:`nutrunner_lib.studies.sensitivity.RESULTS`).
    top : int
        How many estimates to show, the largest elasticities first; the others are counted in
        the title.
    label : str, optional
        Title; default the result's label.

    Returns
    -------
    list of str
        The estimates shown, top first.
    """
    from ..studies import sensitivity

    r = next(x for x in sensitivity.RESULTS if x.name == result)
    ranked = oat.movers(result)[:top]
    y0 = oat.nominal.values[result][0]
    ax.set_title(label or r.label)
    ax.axvline(0.0, color="k", lw=0.8)
    if not ranked or np.isnan(y0):
        ax.text(0.5, 0.5, "no estimate moves it" if not np.isnan(y0) else
                "not reached at the nominal design", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.grid(False)
        return []
    keys = [k for k, _ in ranked][::-1]
    for row, key in enumerate(keys):
        lo, _, hi = oat.ends(result, key)
        for value, colour, name in ((lo, "tab:blue", "estimate at its low end"),
                                    (hi, "tab:orange", "estimate at its high end")):
            if np.isnan(value):
                continue
            ax.barh(row, 100 * (value - y0) / y0, color=colour, height=0.6,
                    label=name if row == len(keys) - 1 else None)
    ax.set_yticks(range(len(keys)), keys)
    span = max(len(keys), 4)             # one or two bars stay bars, centred, not blocks
    ax.set_ylim((len(keys) - 1 - span) / 2, (len(keys) - 1 + span) / 2)
    unit = "" if r.unit == "-" else f" {r.unit}"
    # on two lines: the labels of charts side by side stay apart
    ax.set_xlabel(f"change of {result} [%]\n(nominal {y0:.4g}{unit})")
    return keys[::-1]


def tornados(oat, per_figure: int = 6, top: int = 6):
    """A :func:`tornado` chart per headline result that some estimate moves; the rest named.

    Charts that would only say "no estimate moves it" take a page's room and show nothing, so
    such results get no chart: they are returned with the reason, for a line of text. The
    charts go two per row, at most ``per_figure`` per figure, each figure with one legend.

    Returns
    -------
    (list of Figure, list of (Result, str))
        The figures, and the results without a chart with why: "no estimate moves it" or "not
        reached at the nominal design".
    """
    from ..studies import sensitivity

    per_figure = int(require("per_figure", per_figure, "count", "tornados"))
    charted, left = [], []
    for r in sensitivity.RESULTS:
        if np.isnan(oat.nominal.values[r.name][0]):
            left.append((r, "not reached at the nominal design"))
        elif not oat.movers(r.name):
            left.append((r, "no estimate moves it"))
        else:
            charted.append(r)
    parts = [charted[k:k + per_figure] for k in range(0, len(charted), per_figure)]
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in ("tab:blue", "tab:orange")]
    ends = ["estimate at the low end of its range", "estimate at the high end of its range"]
    figures = []
    for k, part in enumerate(parts, 1):
        rows = (len(part) + 1) // 2
        fig, axes = plt.subplots(rows, 2, figsize=(8.6, 2.5 * rows + 0.8), squeeze=False,
                                 layout="constrained")
        for ax, r in zip(axes.ravel(), part, strict=False):
            tornado(ax, oat, r.name, top=top)
        for ax in axes.ravel()[len(part):]:
            ax.axis("off")
        fig.legend(handles, ends, loc="outside lower center", ncol=2)
        more = f", {k} of {len(parts)}" if len(parts) > 1 else ""
        fig.suptitle("Change of each headline result across the range of each estimate (one "
                     f"at a time){more}")
        figures.append(fig)
    return figures, left
