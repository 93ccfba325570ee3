"""Plot helpers: every figure of the workbook gets labelled axes with units and the same look."""
from __future__ import annotations

from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np

from ..checks import require

__all__ = ["Trace", "apply_style", "plot_signals", "overlay", "tornado", "TIME_UNITS"]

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
    """Set the workbook's matplotlib style (call once at the top of a notebook)."""
    plt.rcParams.update(STYLE)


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
        fig, grid = plt.subplots(rows, columns, sharex=True, squeeze=False,
                                 figsize=(8.0 if columns == 1 else 5.5 * columns,
                                          (1.9 if columns == 1 else 1.6) * rows + 0.6))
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
        ax.set_ylabel(f"{tr.label} [{tr.unit}]")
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

    ``columns`` as for :func:`plot_signals`.
    """
    axes = None
    fig = None
    styles = styles or {}
    for k, (name, res) in enumerate(results.items()):
        fig, axes, _ = plot_signals(res, traces, time_unit, title if k == 0 else None, axes,
                                    label=name, style=styles.get(name), t_max=t_max,
                                    columns=columns)
    for ax in axes:
        ax.legend(loc="best")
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
    ranked = [(k, e) for k, e in oat.ranking(result)
              if not np.isnan(e) and abs(e) > sensitivity.NEGLIGIBLE][:top]
    y0 = oat.nominal.values[result][0]
    ax.set_title(label or r.label, fontsize=9)
    ax.axvline(0.0, color="k", lw=0.8)
    if not ranked or np.isnan(y0):
        ax.text(0.5, 0.5, "no estimate moves it" if not np.isnan(y0) else
                "not reached at the nominal design", ha="center", va="center",
                transform=ax.transAxes, fontsize=8)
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
    ax.set_yticks(range(len(keys)), keys, fontsize=8)
    unit = "" if r.unit == "-" else f" {r.unit}"
    # on two lines: the labels of charts side by side stay apart
    ax.set_xlabel(f"change of {result} [%]\n(nominal {y0:.4g}{unit})")
    return keys[::-1]
