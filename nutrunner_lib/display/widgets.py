"""Slider tuning of controller gains, shared by every task that tunes a controller.

A :class:`GainTuner` holds explicit sliders (``continuous_update`` on, log scale where a gain
spans decades), one figure whose lines are updated in place on every change and sent as a PNG
to an image widget (blitted over a cached background while the axes limits still suit the
response), and a metrics panel that flags any violated limit. It is usable without a browser:
set a slider's ``value`` and read :attr:`GainTuner.report`.

Measured choice (``python -m nutrunner_lib bench``): the inline backend's redraw of a new
figure per move costs ~130 ms here (a full draw, twice, for its tight bounding box); ipympl
would add a front-end extension and a second rendering route for the same Agg drawing. Blitting
the lines into a PNG costs ~5 ms, so a move is dominated by the simulation.
"""
from __future__ import annotations

import html
import io
from dataclasses import dataclass

import ipywidgets as W
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from ..controllers import limits
from ..controllers.limits import GainRange, tuning_range
from ..controllers.pd import PDGains
from ..controllers.pi import PIGains
from ..params import Parameters, write_design_values
from ..sim.loop import simulate_pd
from ..studies.pd_loop import evaluate_pd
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
from .plotting import TIME_UNITS, Trace, plot_signals

__all__ = ["SliderSpec", "GainTuner", "pd_tuner", "rundown_tuner", "clamp_tuner", "held_tuner",
           "ClampTuning"]


@dataclass(frozen=True)
class SliderSpec:
    """One gain slider: range, start value, unit and scale."""

    name: str
    description: str
    unit: str
    value: float
    min: float
    max: float
    log: bool = True
    steps: int = 200

    @classmethod
    def of(cls, gain: GainRange, value: float) -> SliderSpec:
        """The slider of a tuned gain, its range from :mod:`nutrunner_lib.controllers.limits`."""
        return cls(gain.name, f"{gain.name} [{gain.unit}]", gain.unit, value, gain.lo, gain.hi,
                   gain.log, gain.steps)

    def widget(self):
        """A new slider widget for this gain.

        Returns
        -------
        ipywidgets.FloatLogSlider or ipywidgets.FloatSlider
            A log slider if ``log``, a linear one otherwise, with ``steps`` steps from ``min``
            to ``max``, starting at ``value``.
        """
        common = dict(value=self.value, description=self.description, continuous_update=True,
                      readout_format=".3g", style={"description_width": "initial"},
                      layout=W.Layout(width="520px"))
        if self.log:
            lo, hi = np.log10(self.min), np.log10(self.max)
            return W.FloatLogSlider(base=10, min=lo, max=hi, step=(hi - lo) / self.steps,
                                    **common)
        return W.FloatSlider(min=self.min, max=self.max, step=(self.max - self.min) / self.steps,
                             **common)


def _fits(limits, lo, hi) -> bool:
    """Whether the data range ``[lo, hi]`` lies within the axis ``limits`` and fills a third."""
    a, b = limits
    return a <= lo and hi <= b and (hi == lo or (hi - lo) >= (b - a) / 3)


class GainTuner:
    """Sliders + one live figure + a metrics panel.

    Parameters
    ----------
    sliders : sequence of SliderSpec
        The gains to tune.
    simulate : callable
        ``simulate(**gains) -> SimResult``.
    evaluate : callable
        ``evaluate(**gains) -> report`` with ``violations`` and a ``rows()`` table of metrics.
    traces : sequence of Trace
        Signals to plot.
    time_unit : str
        Time axis unit.
    guides : dict, optional
        Fixed horizontal lines per signal: ``{signal: [(value, label), ...]}`` (reference,
        limits), in the signal's plotted scale.
    design_keys : dict, optional
        ``{slider name: key in data/design.toml}``: enables the "keep these gains" button, which
        writes the current values there (atomically, keeping the previous ones).
    design_path : path, optional
        The design file to write (default ``data/design.toml``).
    suggestion : dict, optional
        ``{slider name: value}``, e.g. from :mod:`nutrunner_lib.studies.autotune`: enables the
        "Suggest" button, which moves the sliders there as a starting point.
    """

    def __init__(self, sliders, simulate, evaluate, traces, time_unit="ms", title="",
                 guides=None, design_keys=None, design_path=None, suggestion=None):
        self.specs = list(sliders)
        self.simulate, self.evaluate = simulate, evaluate
        self.traces, self.time_unit = list(traces), time_unit
        self.sliders = {s.name: s.widget() for s in self.specs}
        self.panel = W.HTML()
        self.image = W.Image(format="png")
        with plt.ioff():
            res = self.simulate(**self.gains)
            self.fig, self.axes, self.lines = plot_signals(res, self.traces, time_unit,
                                                           title=title)
        # the tuner owns its figure: detached from pyplot (no inline copy at the cell's end),
        # rendered by Agg into the image widget
        plt.close(self.fig)
        FigureCanvasAgg(self.fig)
        # a compact, low-dpi figure: it is re-rendered as a PNG on every slider move
        self.fig.set_size_inches(6.5, 1.45 * len(self.traces) + 0.7)
        self.fig.set_dpi(72)
        # the response lines, then the guides and legends over them, are drawn over a cached
        # background (blitting), in the order a full draw would use
        self._overlays = []
        self._guides = {sig: [v for v, _ in g] for sig, g in (guides or {}).items()}
        for ax, tr in zip(self.axes, self.traces, strict=True):
            over = [ax.axhline(value, color="tab:red", ls=":", lw=1, label=text)
                    for value, text in (guides or {}).get(tr.signal, [])]
            if over:
                over.append(ax.legend(loc="upper right", fontsize=7))
            self._overlays.append(over)
        for artist in self._animated:
            artist.set_animated(True)
        self._background = None
        self.redraws = 0                     # full redraws (axes rescaled), for the benchmark
        self.report = None
        self.result = None
        self.design_keys = dict(design_keys or {})
        self.design_path = design_path
        self.keep_button = W.Button(description="Keep these gains", icon="save",
                                    disabled=not self.design_keys)
        self.keep_message = W.HTML()
        self.keep_button.on_click(lambda _b: self.keep())
        self.suggestion = dict(suggestion or {})
        unknown = set(self.suggestion) - set(self.sliders)
        if unknown:
            raise KeyError(f"suggestion for unknown sliders {sorted(unknown)}; sliders: "
                           f"{list(self.sliders)}")
        self.suggest_button = W.Button(description="Suggest (auto-tuned)", icon="magic",
                                       disabled=not self.suggestion)
        self.suggest_button.on_click(lambda _b: self.suggest())
        for s in self.sliders.values():
            s.observe(self._on_change, names="value")
        self.update()

    def keep(self) -> list[str]:
        """Write the current gains to the design file; returns (and shows) what was written."""
        if not self.design_keys:
            raise RuntimeError("this tuner has no design keys to write to")
        written = write_design_values({key: self.gains[name]
                                       for name, key in self.design_keys.items()},
                                      self.design_path)
        self.keep_message.value = ("<p>wrote to data/design.toml: " +
                                   html.escape("; ".join(written)) +
                                   " — re-run the notebook to use them</p>")
        return written

    def suggest(self) -> dict:
        """Move the sliders to the suggested gains (clipped to the slider ranges)."""
        if not self.suggestion:
            raise RuntimeError("this tuner has no suggestion")
        self.set(**self.suggestion)
        self.keep_message.value = ("<p>sliders at the suggested gains: " + html.escape(
            ", ".join(f"{k} = {v:.4g}" for k, v in self.gains.items())) + "</p>")
        return self.gains

    @property
    def gains(self) -> dict:
        """Current slider values by gain name."""
        return {name: float(s.value) for name, s in self.sliders.items()}

    def set(self, **gains) -> None:
        """Move sliders programmatically (each move updates once)."""
        for name, value in gains.items():
            if name not in self.sliders:
                raise KeyError(f"no slider {name!r}; sliders: {list(self.sliders)}")
            self.sliders[name].value = value

    def _on_change(self, _change):
        self.update()

    def update(self) -> None:
        """Simulate with the current gains, update the lines in place, metrics and flags."""
        self.result = self.simulate(**self.gains)
        self.report = self.evaluate(**self.gains)
        t = self.result.time * TIME_UNITS[self.time_unit]
        rescale = self._background is None
        for line, ax, tr in zip(self.lines, self.axes, self.traces, strict=True):
            y = np.asarray(self.result[tr.signal]) * tr.scale
            line.set_data(t, y)
            # the guides are in view too (autoscaling includes them)
            span = [np.nanmin(y), np.nanmax(y), *self._guides.get(tr.signal, [])]
            rescale |= not _fits(ax.get_ylim(), min(span), max(span))
        rescale |= not _fits(self.axes[-1].get_xlim(), 0.0, t[-1])
        self.panel.value = self._panel_html()
        self.image.value = self._render(rescale)

    @property
    def _animated(self) -> list:
        return [a for line, over in zip(self.lines, self._overlays, strict=True)
                for a in (line, *over)]

    def _render(self, rescale: bool) -> bytes:
        """The figure as PNG bytes, rescaled only if ``rescale``.

        The axes keep their limits while the new response fits them well (so that consecutive
        responses compare at a glance, and only the lines are redrawn over a cached background:
        ~5 ms instead of ~130 ms for the inline backend's full redraw); they are rescaled when it
        does not.
        """
        canvas = self.fig.canvas
        if rescale:
            for ax in self.axes:
                ax.relim()
                ax.autoscale_view()
            canvas.draw()                    # everything except the animated lines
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

    def _panel_html(self) -> str:
        rows = "".join(f"<tr><td>{html.escape(k)}</td><td style='text-align:right'>"
                       f"{html.escape(v)}</td></tr>" for k, v in self.report.rows())
        bad = self.report.violations
        flag = ("<p style='color:#b00020;font-weight:bold'>LIMIT VIOLATED: " +
                html.escape("; ".join(bad)) + "</p>") if bad else \
            "<p style='color:#1b5e20;font-weight:bold'>all limits respected</p>"
        return f"<table>{rows}</table>{flag}"

    @property
    def widget(self):
        """The whole tuner as one widget (sliders, metrics, figure)."""
        return W.VBox([*self.sliders.values(), W.HBox([self.image, self.panel]),
                       W.HBox([self.suggest_button, self.keep_button, self.keep_message])])

    def _ipython_display_(self):
        display(self.widget)


def pd_tuner(params: Parameters, k_p=None, k_d=None, design_path=None,
             suggestion=None) -> GainTuner:
    """The task 3 tuner: k_p and k_d of the PD speed loop on the full motor model."""
    g0 = params.pd_gains
    m, ref = params.motor, params.omega_ref
    t = np.linspace(0.0, 4e-3, 1201)

    def simulate(k_p, k_d):
        return simulate_pd(m, PDGains(k_p, k_d), ref, t)

    def evaluate(k_p, k_d):
        return evaluate_pd(m, PDGains(k_p, k_d), ref, params.U_max, params.I_max)

    sliders = [SliderSpec.of(tuning_range("task03", "k_p"), k_p or g0.k_p),
               SliderSpec.of(tuning_range("task03", "k_d"), g0.k_d if k_d is None else k_d)]
    traces = [Trace("omega", "ω", "rad/s"), Trace("u", "u", "V"), Trace("i", "i", "A")]
    guides = {"omega": [(ref, "reference")], "u": [(params.U_max, "voltage limit")],
              "i": [(params.I_max, "current limit")]}
    return GainTuner(sliders, simulate, evaluate, traces, "ms",
                     f"PD speed loop, {ref:g} rad/s step", guides,
                     {"k_p": "task03.k_p", "k_d": "task03.k_d"}, design_path, suggestion)


def rundown_tuner(params: Parameters, design_path=None, suggestion=None) -> GainTuner:
    """The task 7 tuner: k_p and k_i of the rundown PI loop (saturation and anti-windup on)."""
    g0 = params.rundown_gains
    ref = params.rundown_reference
    n = params.drivetrain.n
    cache = {}

    def run(k_p, k_i):
        key = (k_p, k_i)
        if key not in cache:
            cache.clear()
            cache[key] = rundown_run(params, PIGains(k_p, k_i), method="exact")
        return cache[key]

    sliders = [SliderSpec.of(tuning_range("task07", "k_p"), g0.k_p),
               SliderSpec.of(tuning_range("task07", "k_i"), max(g0.k_i, 1e-2))]
    traces = [Trace("omega_nut", "nut speed", "rad/s"), Trace("u", "u", "V"),
              Trace("i", "i", "A")]
    guides = {"omega_nut": [(ref.final / n, "target")], "u": [(params.U_max, "voltage limit")],
              "i": [(params.I_max, "current limit")]}
    return GainTuner(sliders, lambda k_p, k_i: run(k_p, k_i).result,
                     lambda k_p, k_i: rundown_report(params, run(k_p, k_i)), traces, "ms",
                     "Rundown PI loop", guides, {"k_p": "task07.k_p", "k_i": "task07.k_i"},
                     design_path, suggestion)


def held_tuner(params: Parameters, design_path=None) -> GainTuner:
    """The task 11 tuner: the clamping PI loop with the operator holding the tool.

    The tool angle (the operator's discomfort) is a live metric.
    """
    g0 = params.clamp_final_gains
    cache = {}

    def run(k_p, k_i):
        if (k_p, k_i) not in cache:
            cache.clear()
            r = held_clamp_run(params, PIGains(k_p, k_i), t_max=5.0, method="exact")
            cache[(k_p, k_i)] = (r, r.result.with_signals(theta_deg=np.degrees(r["theta"])))
        return cache[(k_p, k_i)]

    sliders = [SliderSpec.of(tuning_range("task11", "k_p"), g0.k_p),
               SliderSpec.of(tuning_range("task11", "k_i"), max(g0.k_i, 1e-2))]
    traces = [Trace("omega_n", "nut speed", "rad/s"), Trace("T_sensed", "sensed torque", "N·m"),
              Trace("theta_deg", "tool angle", "°")]
    guides = {"T_sensed": [(params.design.task10.T_target_reduced, "switch-off")]}
    return GainTuner(sliders, lambda k_p, k_i: run(k_p, k_i)[1],
                     lambda k_p, k_i: held_report(params, run(k_p, k_i)[0]), traces, "s",
                     "Clamping with the operator holding the tool", guides,
                     {"k_p": "task10.k_p", "k_i": "task10.k_i"}, design_path)


def clamp_tuner(params: Parameters, design_path=None, suggestion=None) -> GainTuner:
    """The task 9 tuner: the clamping PI loop with the tool fixed (k_i = 0 gives P control).

    The loop switches off at the task 9 torque target.
    """
    g0 = params.clamp_pi_gains
    cache = {}

    def run(k_p, k_i):
        if (k_p, k_i) not in cache:
            cache.clear()
            cache[(k_p, k_i)] = clamp_run(params, PIGains(k_p, k_i), mu=0.0, t_max=10.0,
                                          method="exact")
        return cache[(k_p, k_i)]

    def evaluate(k_p, k_i):
        return ClampTuning(clamp_report(params, run(k_p, k_i)), PIGains(k_p, k_i),
                           params.design.task09.omega_ref, params.U_max, params.I_max)

    sliders = [SliderSpec.of(tuning_range("task09", "k_p"), g0.k_p),
               SliderSpec.of(tuning_range("task09", "k_i"), g0.k_i)]
    traces = [Trace("omega_nut", "nut speed", "rad/s"), Trace("T_sensed", "sensed torque", "N·m"),
              Trace("u", "u", "V")]
    guides = {"T_sensed": [(params.design.task09.T_target, "switch-off")],
              "omega_nut": [(params.design.task09.omega_ref, "target speed")],
              "u": [(params.U_max, "voltage limit")]}
    return GainTuner(sliders, lambda k_p, k_i: run(k_p, k_i).result, evaluate, traces, "s",
                     "Clamping, tool fixed: torque switch-off", guides,
                     {"k_p": "task09.pi.k_p", "k_i": "task09.pi.k_i"}, design_path,
                     suggestion)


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
        if not r.reached:
            return [("k_p", f"{self.gains.k_p:.4g} V·s/rad"),
                    ("k_i", f"{self.gains.k_i:.4g} V/rad"), ("switch-off", r.outcome),
                    ("peak voltage", f"{r.u_max:.3g} V"), ("peak current", f"{r.i_max:.3g} A")]
        return [("k_p", f"{self.gains.k_p:.4g} V·s/rad"), ("k_i", f"{self.gains.k_i:.4g} V/rad"),
                ("switch-off", f"{r.reason} at {r.t_stop:.4g} s"),
                ("torque at switch-off", f"{r.T_sensed:.4g} N·m"),
                ("nut angle at switch-off", f"{np.degrees(r.angle_stop):.4g}°"),
                ("nut speed at switch-off", f"{r.omega_nut:.3g} rad/s"),
                ("peak voltage", f"{r.u_max:.3g} V"), ("peak current", f"{r.i_max:.3g} A")]
