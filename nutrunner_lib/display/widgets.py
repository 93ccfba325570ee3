"""Slider tuning of controller gains, shared by every task that tunes a controller.

A :class:`GainTuner` holds one :class:`GainSlider` per gain, one figure whose lines are updated
in place on every change and sent as a PNG to an image widget (blitted over a cached background
while the axes still suit the response), a metrics panel that flags every violated limit, a
"Suggest" button (the constrained auto-tuning of task 14) and a "Keep" button that writes the
gains to ``data/design.toml``. It is usable without a browser: call :meth:`GainTuner.set` and
read :attr:`GainTuner.report`.

What a student sees is what is simulated and what is kept:

* a gain is a number held by its :class:`GainSlider`, not a slider position: the tuner opens at
  the design values exactly, a typed value is used exactly, Suggest sets exactly the suggested
  value; the slider's position follows the value (it is the nearest of its positions);
* dragging or the arrow keys move by a fixed ratio (:data:`STEP_RATIO`, log scale); a gain whose
  range starts at 0 has a position for exactly 0 (P control);
* the readout, the metrics panel and Keep use the same 4 significant digits.

Measured choice (``python -m nutrunner_lib bench``): the inline backend's redraw of a new figure
per move costs ~130 ms here (a full draw, twice, for its tight bounding box). Blitting the lines
into a PNG costs a few ms, so a move is dominated by the simulation. The PNG is rendered for a
display with twice the CSS pixel density (crisp on HiDPI screens) and shown at its CSS size.
"""
from __future__ import annotations

import html
import io
import math
from dataclasses import dataclass
from pathlib import Path

import ipywidgets as W
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from ..checks import ParameterError
from ..controllers import limits
from ..controllers.limits import GainRange, tuning_range
from ..controllers.pd import PDGains, settling_estimate
from ..controllers.pi import PIGains
from ..params import (
    DATA_DIR,
    Parameters,
    design_file,
    design_label,
    load,
    tasks_reading,
    write_design_values,
)
from ..sim.loop import simulate_pd
from ..sim.solver import time_grid
from ..studies import autotune
from ..studies.pd_loop import measure_pd
from ..studies.tightening import (
    ClampReport,
    clamp_report,
    clamp_run,
    held_clamp_run,
    held_report,
    rundown_report,
    rundown_run,
    stop_violations,
)
from .plotting import TIME_UNITS, Trace, check_figure, figure_check, plot_signals
from .tables import as_given, exactly

__all__ = ["GainSlider", "GainTuner", "pd_tuner", "rundown_tuner", "clamp_tuner", "held_tuner",
           "ClampTuning", "STEP_RATIO", "DIGITS", "rounded", "PIXEL_RATIO", "NOTE"]

#: One slider step (an arrow key) multiplies the gain by this ratio: 3.5 % at any value.
STEP_RATIO = 1.035
#: Significant digits of the readout, the metrics panel and the values Keep writes.
DIGITS = 4
#: Why Suggest is off when the constrained auto-tuning (task 14) found nothing.
NO_FEASIBLE = "the auto-tuning found no gains within every limit"
#: The tuner's figure is rendered for this many device pixels per CSS pixel.
PIXEL_RATIO = 2
#: What a reader of the committed notebook sees where the live tuner would be.
NOTE = ("[a live tuner: run the notebook in JupyterLab to use it; the static figure above "
        "shows the design]")


def notebook_paths(tasks) -> list[str]:
    """The task notebooks of ``tasks`` as paths from the repository root."""
    folder = DATA_DIR.parent / "notebooks"
    out = []
    for t in tasks:
        found = sorted(folder.glob(f"task{t:02d}_*.ipynb"))
        out += [f"notebooks/{p.name}" for p in found] or [f"notebooks/task{t:02d}_*.ipynb"]
    return out


def rounded(value: float, digits: int = DIGITS) -> float:
    """``value`` to ``digits`` significant digits: as the readout shows it and Keep writes it."""
    return float(f"{value:.{digits}g}")


class GainSlider:
    """One gain: its exact value, a slider of positions and a readout a value can be typed in.

    Parameters
    ----------
    gain : GainRange
        The gain's name, unit and range (from :mod:`nutrunner_lib.controllers.limits`).
    value : float
        The starting value (the design's), kept exactly.
    on_change : callable, optional
        Called with no argument after every change of the value.
    """

    def __init__(self, gain: GainRange, value: float, on_change=None):
        self.gain = gain
        lo, hi = gain.log_range
        self._n_log = max(2, math.ceil(math.log(hi / lo) / math.log(STEP_RATIO)))
        self._zero = gain.lo == 0                  # position 0 is exactly 0
        n_pos = self._n_log + (1 if self._zero else 0)
        self.slider = W.IntSlider(min=0, max=n_pos, step=1, readout=False,
                                  continuous_update=True, description=f"{gain.name} [{gain.unit}]",
                                  style={"description_width": "9em"},
                                  layout=W.Layout(width="420px"))
        self.text = W.Text(continuous_update=False, layout=W.Layout(width="8em"))
        self.message = W.HTML()
        self.box = W.HBox([self.slider, self.text, self.message])
        self._on_change = on_change
        self._quiet = False
        self.value = self._checked(value)
        self._show()
        self.slider.observe(self._slid, names="value")
        self.text.observe(self._typed, names="value")

    # position <-> value
    def position_value(self, pos: int) -> float:
        """The gain at slider position ``pos`` (``STEP_RATIO`` apart; 0 for a range from 0)."""
        lo, _ = self.gain.log_range
        if self._zero:
            if pos == 0:
                return 0.0
            pos -= 1
        return lo * STEP_RATIO ** pos if pos < self._n_log else self.gain.log_range[1]

    def nearest_position(self, value: float) -> int:
        """The slider position nearest (on the log scale) to ``value``."""
        lo, hi = self.gain.log_range
        if value <= 0:
            return 0
        if self._zero and value < lo / math.sqrt(STEP_RATIO):
            return 0
        k = int(round(math.log(min(max(value, lo), hi) / lo) / math.log(STEP_RATIO)))
        return min(k, self._n_log) + (1 if self._zero else 0)

    def _checked(self, value) -> float:
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"{self.gain.name} = {value!r}: expected a number") from None
        lo, hi = self.gain.lo, self.gain.hi
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ParameterError(f"{self.gain.name} = {value!r}: expected a value in "
                                 f"[{lo:g}, {hi:g}] {self.gain.unit} (the tuner's range)")
        return value

    def _show(self) -> None:
        """Put the readout and the slider's position at the value, without a change event."""
        self._quiet = True
        try:
            self.text.value = f"{self.value:.{DIGITS}g}"
            self.slider.value = self.nearest_position(self.value)
        finally:
            self._quiet = False

    def set(self, value: float) -> None:
        """Set the gain to exactly ``value`` (in the tuner's range) and update."""
        self.value = self._checked(value)
        self.message.value = ""
        self._show()
        if self._on_change:
            self._on_change()

    def _slid(self, change) -> None:
        if self._quiet or change["new"] == self.nearest_position(self.value):
            return                          # an echo of a typed value's position
        self.set(rounded(self.position_value(change["new"])))

    def _typed(self, change) -> None:
        if self._quiet:
            return
        try:
            self.set(change["new"].replace(",", ".").strip())
        except (ValueError, ParameterError) as exc:
            self.message.value = (f"<span style='color:#b00020'>{html.escape(str(exc))}"
                                  f"</span>")
            self._show()


def _fits(limits_, lo, hi) -> bool:
    """Whether the data range ``[lo, hi]`` lies within the axis ``limits_``, filling a third."""
    a, b = limits_
    return a <= lo and hi <= b and (hi == lo or (hi - lo) >= (b - a) / 3)


#: The tuner figure's look: at least 10 CSS pixels for every text (at PIXEL_RATIO).
_TUNER_STYLE = {"font.size": 10, "axes.labelsize": 10, "axes.titlesize": 11,
                "xtick.labelsize": 10, "ytick.labelsize": 10, "legend.fontsize": 10}


class GainTuner:
    """Gain sliders + one live figure + a metrics panel + Suggest and Keep.

    Parameters
    ----------
    gains : sequence of (GainRange, float)
        The gains to tune and their starting values.
    run : callable
        ``run(**gains) -> (SimResult, report)``: one simulation per change, and its metrics
        (``report.violations``: the limits broken; ``report.rows()``: the panel's rows).
    traces : sequence of Trace
        Signals to plot.
    time_unit : str
        Time axis unit.
    title : str
        Figure title.
    guides : dict, optional
        Fixed horizontal lines per signal: ``{signal: [(value, label), ...]}`` (reference,
        limits), in the signal's plotted scale.
    design_keys : dict, optional
        ``{gain name: key in data/design.toml}``: enables Keep.
    design_path : path, optional
        The design file Keep writes (default: the one in use, ``data/design.toml``).
    suggest : callable or dict, optional
        The suggested gains (``{gain name: value}``), or a function that computes them (the
        auto-tuning, run when Suggest is pressed; it may return None: no gains meet every
        limit). None: Suggest is disabled, with ``no_suggest`` as the reason shown on hover; an
        empty dict: disabled too, as the auto-tuning found no gains within every limit.
    keep_label : str
        The Keep button's label.
    """

    def __init__(self, gains, run, traces, time_unit="ms", title="", guides=None,
                 design_keys=None, design_path=None, suggest=None,
                 keep_label="Keep these gains", no_suggest="no automatic tuning for this loop"):
        self.run = run
        self.traces, self.time_unit = list(traces), time_unit
        self.design_keys = dict(design_keys or {})
        self.design_path = design_path
        self.sliders = {g.name: GainSlider(g, v, self.update) for g, v in gains}
        self.panel = W.HTML()
        self.image = W.Image(format="png")
        self.result, self.report = self.run(**self.gains)
        self.moves = 0
        with plt.ioff(), plt.rc_context(_TUNER_STYLE):
            self.fig, self.axes, self.lines = plot_signals(self.result, self.traces, time_unit,
                                                           title=title)
            # the tuner owns its figure: detached from pyplot (no inline copy at the cell's
            # end), rendered by Agg into the image widget
            plt.close(self.fig)
            FigureCanvasAgg(self.fig)
            width, height = 7.2, 1.6 * len(self.traces) + 0.8
            self.fig.set_size_inches(width, height)
            self.fig.set_dpi(72 * PIXEL_RATIO)
            self.fig.subplots_adjust(left=0.12, right=0.72, top=0.92, bottom=0.1, hspace=0.35)
            self.image.layout = W.Layout(width=f"{72 * width:.0f}px",
                                         height=f"{72 * height:.0f}px")
            # the response lines, then the guides, drawn over a cached background (blitting);
            # the legends sit right of the axes, clear of the lines and limits
            self._overlays = []
            self._guides = {sig: [v for v, _ in g] for sig, g in (guides or {}).items()}
            for ax, tr in zip(self.axes, self.traces, strict=True):
                over = [ax.axhline(value, color="tab:red", ls=":", lw=1, label=text)
                        for value, text in (guides or {}).get(tr.signal, [])]
                if over:
                    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0,
                              frameon=False)
                self._overlays.append(over)
        for artist in self._animated:
            artist.set_animated(True)
        self._background = None
        self.redraws = 0                     # full redraws (axes rescaled), for the benchmark
        if suggest == {}:
            suggest, no_suggest = None, NO_FEASIBLE
        self._suggest = suggest
        self.keep_button = W.Button(description=keep_label, icon="save",
                                    layout=W.Layout(width="auto"))
        self.keep_button.on_click(lambda _b: self.keep())
        self.suggest_button = W.Button(description="Suggest (auto-tuned)", icon="magic",
                                       layout=W.Layout(width="auto"), disabled=suggest is None,
                                       tooltip=no_suggest if suggest is None else
                                       "move the sliders to the constrained auto-tuning's gains "
                                       "(task 14)")
        self.suggest_button.on_click(lambda _b: self.suggest())
        self.message = W.HTML()
        self.update()

    # --- values ---------------------------------------------------------------------------------
    @property
    def gains(self) -> dict:
        """The current gains by name (exactly as set)."""
        return {name: s.value for name, s in self.sliders.items()}

    def set(self, **gains) -> None:
        """Set gains programmatically (each one updates once)."""
        for name, value in gains.items():
            if name not in self.sliders:
                raise KeyError(f"no gain {name!r}; gains: {list(self.sliders)}")
            self.sliders[name].set(value)

    def suggest(self) -> dict:
        """Set the gains to exactly the suggested ones (computing them if needed)."""
        if self._suggest is None:
            raise RuntimeError(f"this tuner has no suggestion: {self.suggest_button.tooltip}")
        if callable(self._suggest):
            self.message.value = "<p>auto-tuning …</p>"
            found = self._suggest()
            if found is None:
                self._suggest = None
                self.suggest_button.disabled, self.suggest_button.tooltip = True, NO_FEASIBLE
                self.message.value = f"<p>{html.escape(NO_FEASIBLE)}: nothing to suggest</p>"
                return {}
            self._suggest = dict(found)
        unknown = set(self._suggest) - set(self.sliders)
        if unknown:
            raise KeyError(f"suggestion for unknown gains {sorted(unknown)}; gains: "
                           f"{list(self.sliders)}")
        self.set(**self._suggest)
        self.message.value = ("<p>at the suggested gains: " + html.escape(", ".join(
            f"{k} = {v:.{DIGITS}g}" for k, v in self._suggest.items())) + "</p>")
        return dict(self._suggest)

    # --- keep -------------------------------------------------------------------------------------
    def keep(self) -> list[str]:
        """Write the current gains, rounded as the readout shows them, to the design file.

        Refused (nothing written) while a limit is violated. Shows and returns what was
        written, which notebooks read the changed keys and the command that re-runs them; an
        error (a read-only file, a value the file cannot hold) is shown, not raised.
        """
        if not self.design_keys:
            self._say("this tuner has no design keys to write to", bad=True)
            return []
        bad = self.report.violations
        if bad:
            self._say("not kept — a limit is violated: " + "; ".join(bad), bad=True)
            return []
        values = {key: rounded(self.gains[name]) for name, key in self.design_keys.items()}
        path = Path(self.design_path or design_file())
        try:
            written = write_design_values(values, path)
        except ParameterError as exc:
            self._say(f"not kept: {exc}", bad=True)
            return []
        if not written:
            self._say(f"nothing to write: {design_label(path)} already holds these values")
            return []
        tasks = tasks_reading([k for k in values if any(line.startswith(k + " ")
                                                        for line in written)])
        cmd = "python -m nutrunner_lib refresh " + " ".join(notebook_paths(tasks))
        self._say(f"wrote to {design_label(path)}: " + "; ".join(written) + ". "
                  + _stale_reasoning(path, list(values)) + f"Read by task notebook(s) "
                  f"{', '.join(map(str, tasks))}; re-execute them with: {cmd}")
        return written

    def _say(self, text: str, bad: bool = False) -> None:
        colour = "#b00020" if bad else "#1b5e20"
        self.message.value = f"<p style='color:{colour}'>{html.escape(text)}</p>"

    # --- the live figure --------------------------------------------------------------------------
    def update(self) -> None:
        """Simulate with the current gains (once), update the lines, metrics and buttons."""
        self.result, self.report = self.run(**self.gains)
        self.moves += 1
        t = self.result.time * TIME_UNITS[self.time_unit]
        rescale = self._background is None
        for line, ax, tr in zip(self.lines, self.axes, self.traces, strict=True):
            y = np.asarray(self.result[tr.signal]) * tr.scale
            line.set_data(t, y)
            # the guides are in view too (autoscaling includes them)
            span = [np.nanmin(y), np.nanmax(y), *self._guides.get(tr.signal, [])]
            rescale |= not _fits(ax.get_ylim(), min(span), max(span))
        rescale |= not _fits(self.axes[-1].get_xlim(), 0.0, t[-1])
        bad = self.report.violations
        self.panel.value = self._panel_html(bad)
        if hasattr(self, "keep_button"):
            self.keep_button.disabled = bool(bad) or not self.design_keys
            self.keep_button.tooltip = ("disabled: " + "; ".join(bad)) if bad else \
                (f"write these gains to {design_label(self.design_path)}" if self.design_keys else
                 "this tuner writes no design choice")
        self.image.value = self._render(rescale)

    @property
    def _animated(self) -> list:
        return [a for line, over in zip(self.lines, self._overlays, strict=True)
                for a in (line, *over)]

    def _render(self, rescale: bool) -> bytes:
        """The figure as PNG bytes, rescaled only if ``rescale``.

        The axes keep their limits while the new response fits them well (so that consecutive
        responses compare at a glance, and only the lines are redrawn over a cached background),
        and are rescaled when it does not.
        """
        canvas = self.fig.canvas
        if rescale:
            for ax in self.axes:
                ax.relim()
                ax.autoscale_view()
            canvas.draw()                    # everything except the animated lines
            if figure_check():
                check_figure(self.fig, canvas.get_renderer())
            self._background = canvas.copy_from_bbox(self.fig.bbox)
            self.redraws += 1
        else:
            canvas.restore_region(self._background)
        for ax, line, over in zip(self.axes, self.lines, self._overlays, strict=True):
            for artist in (line, *over):
                ax.draw_artist(artist)
        buf = io.BytesIO()
        Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba()) \
            .save(buf, format="png", compress_level=1)
        return buf.getvalue()

    def _panel_html(self, bad) -> str:
        rows = "".join(f"<tr><td>{html.escape(k)}</td><td style='text-align:right'>"
                       f"{html.escape(v)}</td></tr>" for k, v in self.report.rows())
        flag = ("<p style='color:#b00020;font-weight:bold'>LIMIT VIOLATED: " +
                html.escape("; ".join(bad)) + "</p>") if bad else \
            "<p style='color:#1b5e20;font-weight:bold'>all limits respected</p>"
        return f"<table>{rows}</table>{flag}"

    @property
    def widget(self):
        """The whole tuner as one widget (sliders, figure and metrics, buttons, messages)."""
        return W.VBox([*(s.box for s in self.sliders.values()), W.HBox([self.image, self.panel]),
                       W.HBox([self.suggest_button, self.keep_button]), self.message])

    def _repr_mimebundle_(self, include=None, exclude=None):
        bundle = self.widget._repr_mimebundle_(include=include, exclude=exclude)
        bundle["text/plain"] = NOTE
        return bundle


def _pd_run(params: Parameters):
    """The task 3 loop for the tuner: one simulation per move, measured from that same run.

    On a horizon long enough for the slowest pole to settle (the time axis follows it).
    """
    m, ref = params.motor, params.omega_ref

    def run(k_p, k_d):
        gains = PDGains(k_p, k_d)
        # the horizon in powers of 2 ms: the time axis changes only when the response needs it
        t_end = 1e-3 * 2.0 ** max(2, math.ceil(math.log2(8e3 * settling_estimate(m, gains))))
        res = simulate_pd(m, gains, ref, time_grid(min(t_end, 2.048), 1201), method="exact")
        return res, measure_pd(m, gains, ref, params.U_max, params.I_max, res)
    return run


def _suggestion(given, tune, params):
    """The tuner's suggestion: ``given`` if there is one, else the auto-tuning on press.

    ``given``: gains, or ``{}`` (none feasible); ``tune``'s ``best`` is None when no gains meet
    every limit.
    """
    if given is not None:
        return dict(given)
    return lambda: tune(params).best


def pd_tuner(params: Parameters, k_p=None, k_d=None, design_path=None,
             suggestion: dict | None = None) -> GainTuner:
    """The task 3 tuner: k_p and k_d of the PD speed loop on the full motor model.

    Suggest runs the constrained auto-tuning of task 14 (:func:`autotune.tune_pd`) when it is
    pressed, unless the ``suggestion`` is given.
    """
    g0 = params.pd_gains
    ref = params.omega_ref
    gains = [(tuning_range("task03", "k_p"), g0.k_p if k_p is None else k_p),
             (tuning_range("task03", "k_d"), g0.k_d if k_d is None else k_d)]
    traces = [Trace("omega", "ω", "rad/s"), Trace("u", "u", "V"), Trace("i", "i", "A")]
    guides = {"omega": [(ref, "reference")], "u": [(params.U_max, "voltage limit")],
              "i": [(params.I_max, "current limit")]}
    return GainTuner(gains, _pd_run(params), traces, "ms", f"PD speed loop, {ref:g} rad/s step",
                     guides, {"k_p": "task03.k_p", "k_d": "task03.k_d"}, design_path,
                     suggest=_suggestion(suggestion, autotune.tune_pd, params))


def rundown_tuner(params: Parameters, design_path=None,
                  suggestion: dict | None = None) -> GainTuner:
    """The task 7 tuner: k_p and k_i of the rundown PI loop (saturation and anti-windup on).

    Suggest runs :func:`autotune.tune_rundown` when pressed, unless ``suggestion`` is given.
    """
    g0 = params.rundown_gains
    ref = params.rundown_reference
    n = params.drivetrain.n

    def run(k_p, k_i):
        r = rundown_run(params, PIGains(k_p, k_i), method="exact")
        return r.result, rundown_report(params, r)

    gains = [(tuning_range("task07", "k_p"), g0.k_p), (tuning_range("task07", "k_i"), g0.k_i)]
    traces = [Trace("omega_nut", "nut speed", "rad/s"), Trace("u", "u", "V"),
              Trace("i", "i", "A")]
    guides = {"omega_nut": [(ref.final / n, "target")], "u": [(params.U_max, "voltage limit")],
              "i": [(params.I_max, "current limit")]}
    return GainTuner(gains, run, traces, "ms", "Rundown PI loop", guides,
                     {"k_p": "task07.k_p", "k_i": "task07.k_i"}, design_path,
                     suggest=_suggestion(suggestion, autotune.tune_rundown, params))


def held_tuner(params: Parameters, design_path=None) -> GainTuner:
    """The task 11 tuner: the clamping PI loop with the operator holding the tool.

    The tool angle (the operator's discomfort) is a live metric. The gains are task 10's (the
    same controller, now with the operator): Keep writes them as task 10's, and says so.
    """
    g0 = params.clamp_final_gains

    def run(k_p, k_i):
        r = held_clamp_run(params, PIGains(k_p, k_i), t_max=5.0, method="exact")
        return r.result.with_signals(theta_deg=np.degrees(r["theta"])), held_report(params, r)

    gains = [(tuning_range("task11", "k_p"), g0.k_p), (tuning_range("task11", "k_i"), g0.k_i)]
    traces = [Trace("omega_n", "nut speed", "rad/s"), Trace("T_sensed", "sensed torque", "N·m"),
              Trace("theta_deg", "tool angle", "°")]
    guides = {"T_sensed": [(params.design.task10.T_target_reduced, "switch-off")]}
    return GainTuner(gains, run, traces, "s", "Clamping with the operator holding the tool",
                     guides, {"k_p": "task10.k_p", "k_i": "task10.k_i"}, design_path,
                     keep_label="Keep as the task 10 gains (tasks 10-13)",
                     no_suggest="no automatic tuning with the operator model: task 14 tunes "
                                "the loops of tasks 3, 7 and 9")


def clamp_tuner(params: Parameters, design_path=None,
                suggestion: dict | None = None) -> GainTuner:
    """The task 9 tuner: the clamping PI loop with the tool fixed (k_i = 0 gives P control).

    The loop switches off at the task 9 torque target. Suggest runs
    :func:`autotune.tune_clamp` when pressed, unless ``suggestion`` is given.
    """
    g0 = params.clamp_pi_gains

    def run(k_p, k_i):
        r = clamp_run(params, PIGains(k_p, k_i), mu=0.0, t_max=10.0, method="exact")
        return r.result, ClampTuning(clamp_report(params, r), PIGains(k_p, k_i),
                                     params.design.task09.omega_ref, params.U_max,
                                     params.I_max)

    gains = [(tuning_range("task09", "k_p"), g0.k_p), (tuning_range("task09", "k_i"), g0.k_i)]
    traces = [Trace("omega_nut", "nut speed", "rad/s"), Trace("T_sensed", "sensed torque", "N·m"),
              Trace("u", "u", "V")]
    guides = {"T_sensed": [(params.design.task09.T_target, "switch-off")],
              "omega_nut": [(params.design.task09.omega_ref, "target speed")],
              "u": [(params.U_max, "voltage limit")]}
    return GainTuner(gains, run, traces, "s", "Clamping, tool fixed: torque switch-off", guides,
                     {"k_p": "task09.pi.k_p", "k_i": "task09.pi.k_i"}, design_path,
                     suggest=_suggestion(suggestion, autotune.tune_clamp, params))


@dataclass(frozen=True)
class ClampTuning:
    """Metrics of a task 9 clamping run for the tuner."""

    report: ClampReport
    gains: PIGains
    omega_target: float
    U_limit: float
    I_limit: float

    @property
    def violations(self) -> list[str]:
        """The limits the run breaks, one message each (empty if it respects them all).

        Those of :func:`~nutrunner_lib.studies.tightening.stop_violations` (target not reached,
        voltage at its limit, current above it), and a nut speed at the switch-off more than
        10 % below the target.
        """
        r = self.report
        out = stop_violations(r.reached, r.u_max, r.i_max, self.U_limit, self.I_limit)
        if r.reached and limits.speed_low_at_switch_off(r.omega_nut, self.omega_target):
            out.append(f"nut speed at switch-off {r.omega_nut:.3g} rad/s, more than 10 % low")
        return out

    def rows(self):
        """The tuner's metrics panel: ``(name, value with its unit)`` pairs.

        Returns
        -------
        list of (str, str)
            The gains, the switch-off (reason, time, torque, nut angle and speed) and the peak
            voltage and current.
        """
        r = self.report
        head = [("k_p", f"{self.gains.k_p:.{DIGITS}g} V·s/rad"),
                ("k_i", f"{self.gains.k_i:.{DIGITS}g} V/rad")]
        peaks = [("peak voltage", f"{r.u_max:.3g} V"), ("peak current", f"{r.i_max:.3g} A")]
        if not r.reached:
            return head + [("switch-off", r.outcome)] + peaks
        return head + [("switch-off", f"{r.reason} at {r.t_stop:.4g} s"),
                       ("torque at switch-off", f"{r.T_sensed:.4g} N·m"),
                       ("nut angle at switch-off", f"{np.degrees(r.angle_stop):.4g}°"),
                       ("nut speed at switch-off", f"{r.omega_nut:.3g} rad/s")] + peaks


def _stale_reasoning(path: Path, keys) -> str:
    """Keep's sentences, one per kept key whose reasoning is another value's.

    Empty where each kept value is the one its entry's reasoning was written for.
    """
    try:
        entries = load(design=path).entries
    except ParameterError:          # changed by another program since the write: say nothing
        return ""
    stale = [e for e in entries if e.key in keys and e.reasoning_is_stale]
    return "".join(f"The reasoning of {e.key} in {path.name} was written for "
                   f"{as_given(e.reasoning_for, e.unit)}: write your reasons for "
                   f"{as_given(e.value, e.unit)} there and set its reasoning_for to "
                   f"{exactly(e.value)}. " for e in stale)
