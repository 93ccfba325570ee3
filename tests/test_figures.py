"""Figures that read: no text of a figure runs into another (labels, ticks, titles, legends).

Under the suite every figure a notebook shows, and every tuner's full redraw, is checked
(``NUTRUNNER_FIGURE_CHECK``, set by ``conftest.py`` and inherited by nbval's kernels); these
tests check the check, and the layouts that needed it.
"""
import base64
import io
import os
import subprocess
import sys
import types

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.backend_bases import FigureCanvasBase

from nutrunner_lib.controllers.pd import pd_block_diagram
from nutrunner_lib.display import plotting, widgets
from nutrunner_lib.display.diagrams import draw
from nutrunner_lib.display.plotting import (
    FIGURE_CHECK_ENV,
    FigureLayoutError,
    Trace,
    check_figure,
    overlapping_texts,
    plot_signals,
)
from nutrunner_lib.models import motor
from nutrunner_lib.sim.results import SimResult
from nutrunner_lib.workbook.pages import figure_print_width, png_size

#: Task 6's every-state figure: seven traces in two columns, labels up to 28 characters.
TASK06_TRACES = [Trace("a", "φ_1 motor", "rad"), Trace("b", "φ_2 nut", "rad"),
                 Trace("c", "φ̇_1 motor", "rad/s"), Trace("d", "φ̇_2 nut", "rad/s"),
                 Trace("e", "twist φ_1/n − φ_2", "mrad"), Trace("f", "transmission torque", "N·m"),
                 Trace("g", "current", "A")]


@pytest.fixture
def figures():
    yield
    plt.close("all")


#: The sizes of task 6's signals: the nut's angle has the widest tick labels (0.006).
SCALES = (0.5, 0.006, 20.0, 0.25, 0.5, 0.37, 0.7)


def _result(names):
    t = np.linspace(0.0, 0.03, 301)
    return SimResult(t, types.MappingProxyType({n: SCALES[k] * (1 - np.exp(-200 * t))
                                                for k, n in enumerate(names)}), ())


def test_long_labels_of_stacked_axes_are_found_and_short_ones_pass(figures):
    fig, axes = plt.subplots(4, 1, figsize=(4, 6), sharex=True)
    for ax in axes:
        ax.set_ylabel("a label much longer than its axes [N·m]")
    clash = overlapping_texts(fig)
    assert "y label 'a label much longer than its axes [N·m]' of axes 0 overlaps y label 'a " \
        "label much longer than its axes [N·m]' of axes 1" in clash
    with pytest.raises(FigureLayoutError, match="texts overlap: y label"):
        check_figure(fig)
    for ax in axes:
        ax.set_ylabel("T [N·m]")
    assert overlapping_texts(fig) == []
    check_figure(fig)


def test_crowded_tick_labels_are_found_but_twins_and_ticks_off_the_axis_are_not(figures):
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], [0, 1])
    ax.set_xticks(np.linspace(0, 1, 11), [f"{v:.6f}" for v in np.linspace(0, 1, 11)])
    assert any("x tick label" in c for c in overlapping_texts(fig))
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot([0, 100], [0, 1])
    ax.set_ylabel("torque [N·m]")
    twin = ax.twinx()                      # its x axis repeats the ticks, hidden
    twin.plot([0, 100], [5, 3])
    twin.set_ylabel("speed [rad/s]")
    ax.set_yticks([-5.0, 0.0, 0.5, 1.0, 7.0])   # two ticks beyond the limits: not drawn
    ax.set_ylim(0, 1)
    assert overlapping_texts(fig) == []


def test_plot_signals_puts_a_label_longer_than_its_axes_on_two_lines(figures):
    fig, axes, _ = plot_signals(_result("abcdefg"), TASK06_TRACES, "ms", title="every state",
                                columns=2)
    assert overlapping_texts(fig) == []
    labels = {ax.get_ylabel() for ax in axes}
    assert "twist φ_1/n − φ_2\n[mrad]" in labels        # 28 characters on 1.1 in of axes
    assert "current [A]" in labels                      # a short one stays on one line
    fig, axes, _ = plot_signals(_result("ab"), [Trace("a", "handle displacement r·θ", "mm"),
                                                Trace("b", "sensed torque", "N·m")], "s")
    assert overlapping_texts(fig) == []


def test_block_diagrams_name_each_sum_clear_of_its_signs(P, figures):
    for diagram in (motor.block_diagram(P.motor), motor.reduced_block_diagram(P.motor),
                    pd_block_diagram(P.motor, P.pd_gains)):
        ax = draw(diagram)
        assert overlapping_texts(ax.figure) == [], diagram.name
        names = [t.get_text() for t in ax.texts]
        assert all(b.name in names for b in diagram.blocks)   # every block still named


def test_block_diagrams_print_their_signals_and_blocks_legibly(P, figures):
    """Printed at the report's scale (the text width bounds the widest, task 3's, to 0.56 of
    its size), a diagram's block labels and signal names print at 6.5 and 5.5 pt or more, its
    blocks' grey names at 4.4 pt: before, task 3's printed at 5.6, 4.5 and 3.4 pt. A
    derivative's name reads as one (i with a dot, not di with a subscript dt)."""
    for diagram in (motor.block_diagram(P.motor), motor.reduced_block_diagram(P.motor),
                    pd_block_diagram(P.motor, P.pd_gains)):
        ax = draw(diagram)
        png = io.BytesIO()
        ax.figure.savefig(png, format="png", bbox_inches="tight")
        width_mm = png_size(png.getvalue())[0]
        scale = figure_print_width(png.getvalue()) / width_mm
        labels = {b.label for b in diagram.blocks if b.kind != "sum"}
        block_pt = [t.get_fontsize() * scale for t in ax.texts if t.get_text() in labels]
        signal_pt = [t.get_fontsize() * scale for t in ax.texts if t.get_color() == "tab:blue"]
        name_pt = [t.get_fontsize() * scale for t in ax.texts if t.get_color() == "0.5"]
        assert len(block_pt) >= len(labels) and len(signal_pt) >= len(diagram.inputs) + 3
        assert len(name_pt) == len(diagram.blocks)
        assert min(block_pt) >= 6.5, (diagram.name, min(block_pt))
        assert min(signal_pt) >= 5.5, (diagram.name, min(signal_pt))
        assert min(name_pt) >= 4.4, (diagram.name, min(name_pt))
    assert "$\\dot{i}$" in [t.get_text() for t in draw(motor.block_diagram(P.motor)).texts]


def test_figures_printed_after_apply_style_are_checked_where_the_suite_asks(figures,
                                                                           monkeypatch):
    # apply_style replaces print_figure for the process: put the original back afterwards
    monkeypatch.setattr(FigureCanvasBase, "print_figure", FigureCanvasBase.print_figure)
    assert plotting.figure_check()                 # conftest.py sets it for nbval's kernels

    def bad():
        fig, axes = plt.subplots(3, 1, figsize=(4, 2.5))
        for ax in axes:
            ax.set_ylabel("a label longer than its axes [N·m]")
        return fig

    monkeypatch.setenv(FIGURE_CHECK_ENV, "0")
    plotting.apply_style()
    bad().savefig(io.BytesIO(), format="png", bbox_inches="tight")       # not checked
    monkeypatch.setenv(FIGURE_CHECK_ENV, "1")
    plotting.apply_style()
    with pytest.raises(FigureLayoutError, match="y label 'a label longer"):
        bad().savefig(io.BytesIO(), format="png", bbox_inches="tight")
    fig, ax = plt.subplots()
    ax.set_ylabel("T [N·m]")
    fig.savefig(io.BytesIO(), format="png", bbox_inches="tight")          # a clear one prints


def test_a_fresh_process_of_the_suite_checks_what_it_shows():
    # what a kernel nbval starts does: the notebook's first cell, then a figure shown
    code = ("import matplotlib; matplotlib.use('Agg'); import io\n"
            "import matplotlib.pyplot as plt\n"
            "from nutrunner_lib.display.plotting import apply_style\n"
            "apply_style()\n"
            "fig, axes = plt.subplots(3, 1, figsize=(4, 2.5))\n"
            "[ax.set_ylabel('a label longer than its axes [N·m]') for ax in axes]\n"
            "fig.savefig(io.BytesIO(), format='png')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ))
    assert proc.returncode != 0 and "FigureLayoutError" in proc.stderr, proc.stderr[-2000:]


def test_a_tuners_full_redraw_is_checked(P, figures, monkeypatch):
    calls = []
    monkeypatch.setattr(widgets, "check_figure", lambda fig, renderer=None: calls.append(fig))
    tuner = widgets.pd_tuner(P)
    assert calls == [tuner.fig]                     # the first, full drawing
    redraws = tuner.redraws
    tuner.set(k_p=1.9)                              # blitted: nothing new is laid out
    assert tuner.redraws == redraws and len(calls) == 1
    monkeypatch.setenv(FIGURE_CHECK_ENV, "0")
    tuner.set(k_p=0.2)                              # a full redraw, not checked
    assert tuner.redraws > redraws and len(calls) == 1


def _draws(fig, make):
    """What ``make()`` returns, and how many times it drew ``fig``."""
    count = []
    cid = fig.canvas.mpl_connect("draw_event", lambda event: count.append(1))
    try:
        return make(), len(count)
    finally:
        fig.canvas.mpl_disconnect(cid)


def _legend_beside(figsize=(6, 3)):
    fig, ax = plt.subplots(figsize=figsize)
    ax.plot([0, 1], [0, 1], label="a label that runs past the figure's right edge")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel("torque T [N·m]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    return fig


def test_png_once_prints_the_tight_box_with_one_draw_instead_of_two(figures):
    from PIL import Image

    fig = _legend_beside()
    tight, tight_draws = _draws(fig, lambda: _png(fig, bbox_inches="tight"))
    once, once_draws = _draws(fig, lambda: plotting.png_once(fig))
    assert (tight_draws, once_draws) == (2, 1)
    a, b = (np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), int) for data in (tight, once))
    # the legend beside the axes is in both (wider than the figure); the boxes differ by less
    # than the pad (savefig.pad_inches: the artists' boxes against the ink)
    pad = plt.rcParams["savefig.pad_inches"] * fig.dpi
    assert b.shape[1] > 6 * fig.dpi
    assert abs(a.shape[0] - b.shape[0]) < pad and abs(a.shape[1] - b.shape[1]) < pad
    # and the same drawing: the extent of the dark pixels alike to a pixel
    spans = []
    for img in (a, b):
        dark = img.sum(axis=2) < 200
        rows, cols = np.flatnonzero(dark.any(axis=1)), np.flatnonzero(dark.any(axis=0))
        spans.append((rows[-1] - rows[0], cols[-1] - cols[0]))
    assert np.all(np.abs(np.subtract(*spans)) <= 1), spans


def test_png_once_takes_the_canvas_size_the_renderer_rounded_to(figures):
    """A size whose larger canvas is a rounding short of whole pixels is still printed once.

    (9 + 6) x (3.2 + 6) in at 90 dpi is 827.9999... pixels high, which the renderer rounds to
    828: taken as 827, seven of the workbook's figures fell back to the two-pass print.
    """
    from matplotlib.transforms import Bbox
    from PIL import Image

    m = plotting.INK_MARGIN
    for size in ((9, 3.2), (10, 4.2)):
        fig = plt.figure(figsize=size, dpi=90)
        fig.add_subplot().plot([0, 1], [0, 1])
        height = Bbox.from_bounds(-m, -m, size[0] + 2 * m, size[1] + 2 * m).height * 90
        assert int(height) != round(height), size            # the case this test is about
        data, draws = _draws(fig, lambda f=fig: plotting.png_once(f))
        assert data is not None and draws == 1, size
        tight = np.asarray(Image.open(io.BytesIO(_png(fig, bbox_inches="tight"))))
        once = np.asarray(Image.open(io.BytesIO(data)))
        assert np.all(np.abs(np.subtract(tight.shape[:2], once.shape[:2]))
                      < plt.rcParams["savefig.pad_inches"] * 90), size
        plt.close(fig)


def _figure_legend_below(legend=True):
    fig, axes = plt.subplots(1, 2, figsize=(6, 3), layout="constrained")
    for ax in axes:
        ax.barh([0, 1], [1, -2], label="low end")
        ax.set_xlabel("change [%]")
    if legend:
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center")
    return fig


def _png(fig, **kwargs):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **kwargs)
    return buf.getvalue()


def test_png_once_declines_what_its_canvas_would_move_or_cut(figures, monkeypatch):
    fig = _legend_beside()
    fig.legend(["a figure legend"], loc="lower center")      # placed in the canvas's box
    assert plotting.png_once(fig) is None
    far = _legend_beside()
    far.text(1.0 + (plotting.INK_MARGIN + 1.0) / 6, 0.5, "far out", transform=far.transFigure)
    assert plotting.png_once(far) is None                    # ink at the larger canvas's edge
    from matplotlib.patches import Rectangle

    framed = _legend_beside()
    framed.patch.set(edgecolor="k", linewidth=2)             # a frame around the larger canvas
    patched = _legend_beside()                               # an unclipped patch beyond it
    patched.axes[0].add_patch(Rectangle((3.0, 0.2), 0.05, 0.5, clip_on=False,
                                        transform=patched.axes[0].transAxes))
    inches = _legend_beside()                                # placed from the canvas's corner
    inches.text(0.1, 0.1, "note", transform=inches.dpi_scale_trans)
    assert [plotting.png_once(f) for f in (framed, patched, inches)] == [None] * 3
    # a text beside a constrained layout's figure is judged on the print's own canvas
    caption = _figure_legend_below(legend=False)
    caption.text(0.5, -0.08, "a caption below the figure", ha="center")
    assert plotting.png_once(caption) is not None
    # the inline formatter then prints it the usual way (two draws), and an empty figure not
    from IPython.core import pylabtools

    shown = []
    monkeypatch.setattr(pylabtools, "print_figure",
                        lambda fig_, fmt, base64, **kw: shown.append((fig_, fmt, base64, kw))
                        or "png")
    # with the inline backend's own print arguments (the tight box by default)
    assert plotting._inline_png(far) == "png"
    assert shown == [(far, "png", True, {"bbox_inches": "tight"})]
    assert plotting._inline_png(plt.figure()) is None


def test_a_notebook_shows_its_figures_drawn_once(tmp_path, code_notebook):
    from nutrunner_lib.workbook import notebooks

    path = code_notebook(
        tmp_path / "shown.ipynb",
        "from nutrunner_lib.display import plotting\nimport matplotlib.pyplot as plt\n"
        "plotting.apply_style()\nfig, ax = plt.subplots(); ax.plot([0, 1])\ndraws = []\n"
        "fig.canvas.mpl_connect('draw_event', lambda e: draws.append(1))\nplt.show()",
        "print(len(draws))",
        # a notebook that asks for retina PNGs keeps them, apply_style run again or not
        "%config InlineBackend.figure_formats = ['retina']\n"
        "plotting.apply_style()\nfrom matplotlib.figure import Figure\n"
        "print(get_ipython().display_formatter.formatters['image/png']"
        ".lookup_by_type(Figure) is plotting._inline_png)\n"
        "fig, ax = plt.subplots(figsize=(4, 2)); ax.plot([0, 1]); plt.show()")
    (out,) = notebooks.execute_all([path], 1)
    assert out.ok, out.error
    assert any("image/png" in o.get("data", {}) for o in out.notebook.cells[0].outputs)
    assert out.notebook.cells[1].outputs[0]["text"] == "1\n"
    last = out.notebook.cells[2].outputs
    assert last[0]["text"] == "False\n"
    from PIL import Image

    png = next(o["data"]["image/png"] for o in last if "image/png" in o.get("data", {}))
    assert Image.open(io.BytesIO(base64.b64decode(png))).size[0] > 4 * 90 * 1.5   # 2x pixels
