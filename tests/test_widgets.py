"""The tuning component without a browser: moving a slider updates metrics and flags."""
import matplotlib.pyplot as plt
import numpy as np
import pytest

from nutrunner_lib.controllers.pd import PDGains
from nutrunner_lib.display.widgets import pd_tuner
from nutrunner_lib.studies.pd_loop import evaluate_pd


def test_slider_change_updates_metrics_like_a_direct_call(P):
    tuner = pd_tuner(P)
    assert tuner.report.violations == []
    tuner.sliders["k_p"].value = 1.0
    direct = evaluate_pd(P.motor, PDGains(tuner.gains["k_p"], tuner.gains["k_d"]),
                           P.omega_ref, P.U_max, P.I_max)
    assert tuner.report.u_max == pytest.approx(direct.u_max)
    assert tuner.report.speed.rise_time == pytest.approx(direct.speed.rise_time)
    # the figure's line shows the new simulation (updated in place, same figure), and the
    # image widget received a new PNG of it
    line = tuner.lines[0]
    assert line.get_ydata()[-1] == pytest.approx(tuner.result["omega"][-1])
    png = tuner.image.value
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    tuner.sliders["k_p"].value = 0.5
    assert tuner.image.value != png
    plt.close(tuner.fig)


def test_violation_is_flagged_in_the_panel(P):
    tuner = pd_tuner(P)
    tuner.set(k_p=5.0)
    assert "LIMIT VIOLATED" in tuner.panel.value and "voltage" in tuner.panel.value
    tuner.set(k_p=2.0)
    assert "all limits respected" in tuner.panel.value
    with pytest.raises(KeyError, match="no slider 'k_i'"):
        tuner.set(k_i=1.0)
    plt.close(tuner.fig)


def test_rundown_tuner_matches_direct_call(P):
    from nutrunner_lib.controllers.pi import PIGains
    from nutrunner_lib.display.widgets import rundown_tuner
    from nutrunner_lib.studies import tightening
    tuner = rundown_tuner(P)
    tuner.set(k_p=0.3)
    direct = tightening.rundown_report(P, tightening.rundown_run(
        P, PIGains(tuner.gains["k_p"], tuner.gains["k_i"]), method="exact"))
    assert tuner.report.u_max == pytest.approx(direct.u_max)
    assert tuner.report.max_tracking_error == pytest.approx(direct.max_tracking_error)
    assert "all limits respected" in tuner.panel.value
    plt.close(tuner.fig)


def test_rundown_report_flags_saturation_and_overshoot(P):
    from nutrunner_lib.controllers.pi import PIGains, SmoothRamp
    from nutrunner_lib.studies import tightening
    steep = SmoothRamp(tightening.rundown_reference(P).final, 1e-4)
    rep = tightening.rundown_report(P, tightening.rundown_run(P, PIGains(0.1, 270.0), 0.2, False,
                                                              steep))
    text = " ".join(rep.violations)
    assert "saturated at 24 V" in text and "overshoot" in text


def test_keep_writes_design_atomically_and_keeps_previous(P, data_copy, monkeypatch):
    import os

    from nutrunner_lib import ParameterError, load
    from nutrunner_lib.params import write_design_values
    facts, design, _ = data_copy
    facts_before = facts.read_bytes()
    tuner = pd_tuner(P, design_path=design)
    tuner.set(k_p=1.5)
    written = tuner.keep()
    assert "task03.k_p = 1.5" in written[0] and "earlier: [2.0]" in written[0]
    assert "design.toml" in tuner.keep_message.value
    again = load(facts, design)
    assert again.pd_gains.k_p == pytest.approx(1.5) and facts.read_bytes() == facts_before
    assert "history = [2.0]" in design.read_text(encoding="utf-8")
    # a crash at the moment of replacing leaves the previous file intact and no temporary file
    before = design.read_bytes()

    def crash(src, dst):
        raise OSError("simulated crash")
    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(ParameterError, match="design.toml: cannot write .*simulated crash"):
        write_design_values({"task03.k_p": 1.0}, design)
    assert design.read_bytes() == before
    assert not [p for p in design.parent.iterdir() if p.name.startswith(".design-")]
    monkeypatch.undo()
    # facts cannot be written, and values the physics forbids are refused
    with pytest.raises(ParameterError, match="'motor.R' is not a design choice"):
        write_design_values({"motor.R": 2.0}, design)
    with pytest.raises(ParameterError, match="task03.k_p: value = -1.0"):
        write_design_values({"task03.k_p": -1.0}, design)
    plt.close(tuner.fig)


def test_clamp_tuner_matches_direct_call(P):
    from nutrunner_lib.controllers.pi import PIGains
    from nutrunner_lib.display.widgets import clamp_tuner
    from nutrunner_lib.studies import tightening
    tuner = clamp_tuner(P)
    tuner.set(k_i=0.0)                      # P control: the speed droops, which is flagged
    direct = tightening.clamp_report(P, tightening.clamp_run(
        P, PIGains(tuner.gains["k_p"], 0.0), mu=0.0, t_max=10.0, method="exact"))
    assert tuner.report.report.t_stop == pytest.approx(direct.t_stop, rel=1e-12)
    # and the tuner's fast route agrees with the solver route (see also test_exact)
    solver = tightening.clamp_report(P, tightening.clamp_run(
        P, PIGains(tuner.gains["k_p"], 0.0), mu=0.0, t_max=10.0))
    assert tuner.report.report.t_stop == pytest.approx(solver.t_stop, rel=1e-8)
    assert "more than 10 % low" in tuner.panel.value
    plt.close(tuner.fig)


def test_blitted_image_equals_a_full_redraw(P):
    """The fast path (lines over a cached background) draws the same pixels as a full draw."""
    import io

    from PIL import Image
    tuner = pd_tuner(P)
    redraws = tuner.redraws
    tuner.set(k_p=1.9)                      # a small move: the limits still suit, blitted
    assert tuner.redraws == redraws
    fast = np.asarray(Image.open(io.BytesIO(tuner.image.value)))
    for artist in tuner._animated:
        artist.set_animated(False)
    tuner.fig.canvas.draw()
    full = np.asarray(tuner.fig.canvas.buffer_rgba())
    # identical but for anti-aliasing at the axes' left edge (one pixel per axis measured);
    # a stale or missing line would differ in hundreds of pixels
    assert fast.shape == full.shape
    assert np.count_nonzero(np.any(fast != full, axis=-1)) <= 10
    tuner.set(k_p=8.0)                      # the voltage leaves the axis: rescaled
    assert tuner.redraws == redraws + 1
    for artist in tuner._animated:
        artist.set_animated(True)
    plt.close(tuner.fig)


def test_bench_reports_every_tuner():
    from nutrunner_lib.workbook.bench import tuner_latency
    rows = tuner_latency(moves=2)
    assert len(rows) == 4 and all(r["p50_ms"] > 0 for r in rows)


def test_suggest_moves_the_sliders_to_the_auto_tuned_gains(P):
    from nutrunner_lib.studies import autotune
    tuned = autotune.tune_pd(P, n=(30, 30))
    tuner = pd_tuner(P, suggestion=tuned.best)
    assert not tuner.suggest_button.disabled
    tuner.suggest()
    assert tuner.gains["k_p"] == pytest.approx(tuned.best["k_p"], rel=0.02)   # slider step
    # the suggestion respects the limits (up to the sliders' snapping of the values)
    assert tuner.report.u_max <= P.U_max * 1.01
    assert tuner.report.speed.overshoot_pct < 1e-3
    assert "suggested gains" in tuner.keep_message.value
    with pytest.raises(KeyError, match="unknown sliders"):
        pd_tuner(P, suggestion={"k_i": 1.0})
    plt.close(tuner.fig)
