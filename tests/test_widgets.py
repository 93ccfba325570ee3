"""The tuning component without a browser: exact values, one simulation per move, flags, Keep."""
import io
import math
import tomllib

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from nutrunner_lib import load
from nutrunner_lib.controllers.limits import tuning_range
from nutrunner_lib.controllers.pd import PDGains
from nutrunner_lib.controllers.pi import PIGains
from nutrunner_lib.display import widgets
from nutrunner_lib.display.widgets import (
    DIGITS,
    NOTE,
    PIXEL_RATIO,
    STEP_RATIO,
    GainSlider,
    clamp_tuner,
    held_tuner,
    pd_tuner,
    rundown_tuner,
)
from nutrunner_lib.studies import tightening
from nutrunner_lib.studies.pd_loop import evaluate_pd

TUNERS = [pd_tuner, rundown_tuner, clamp_tuner, held_tuner]


@pytest.fixture
def close():
    made = []
    yield made.append
    for tuner in made:
        plt.close(tuner.fig)


def _design_value(path, key):
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    for part in key.split("."):
        data = data[part]
    return data


@pytest.mark.parametrize("make", TUNERS)
def test_a_tuner_opens_at_the_design_values_exactly(P, make, close):
    tuner = make(P)
    close(tuner)
    design = {pd_tuner: P.pd_gains, rundown_tuner: P.rundown_gains,
              clamp_tuner: P.clamp_pi_gains, held_tuner: P.clamp_final_gains}[make]
    for name, value in tuner.gains.items():
        assert value == getattr(design, name)              # not the nearest slider position
        assert tuner.sliders[name].text.value == f"{value:.{DIGITS}g}"
    assert tuner.report.violations == []
    # the panel shows the same value with the same precision as the readout
    for s in tuner.sliders.values():
        assert f"{s.value:.{DIGITS}g} " in tuner.panel.value


def test_typing_sets_exactly_the_typed_value_and_the_slider_follows(P, close):
    tuner = pd_tuner(P)
    close(tuner)
    s = tuner.sliders["k_p"]
    s.text.value = "1.2345"
    assert tuner.gains["k_p"] == 1.2345
    assert s.slider.value == s.nearest_position(1.2345)
    assert tuner.report.gains.k_p == 1.2345               # the simulation used it exactly
    assert s.text.value == "1.234"                        # shown to 4 significant digits
    s.text.value = "abc"                                  # not a number: said, value kept
    assert tuner.gains["k_p"] == 1.2345 and "expected a number" in s.message.value
    s.text.value = "1e6"                                  # outside the tuner's range
    assert tuner.gains["k_p"] == 1.2345 and "expected a value in" in s.message.value


@pytest.mark.parametrize("task, gain", [("task03", "k_p"), ("task03", "k_d"),
                                        ("task07", "k_i"), ("task09", "k_i")])
def test_each_arrow_key_step_is_a_fixed_ratio(task, gain):
    s = GainSlider(tuning_range(task, gain), tuning_range(task, gain).log_range[0] * 10)
    p0 = s.slider.value
    values = [s.position_value(p) for p in range(p0, p0 + 5)]
    ratios = np.array(values[1:]) / np.array(values[:-1])
    np.testing.assert_allclose(ratios, STEP_RATIO, rtol=1e-12)
    s.slider.value = p0 + 1                               # one arrow key
    assert s.value == pytest.approx(values[0] * STEP_RATIO, rel=1e-3)   # rounded to 4 digits
    if tuning_range(task, gain).lo == 0:
        s.slider.value = 0
        assert s.value == 0.0                             # P control is one position away


def test_one_simulation_per_move_and_it_is_the_plotted_one(P, close, monkeypatch):
    tuner = pd_tuner(P)
    close(tuner)
    calls = []
    run = tuner.run
    monkeypatch.setattr(tuner, "run", lambda **g: calls.append(g) or run(**g))
    tuner.set(k_p=1.0)
    assert len(calls) == 1
    direct = evaluate_pd(P.motor, PDGains(1.0, tuner.gains["k_d"]), P.omega_ref, P.U_max,
                         P.I_max, t=tuner.result.time)
    assert tuner.report.u_max == pytest.approx(direct.u_max, rel=1e-9)
    assert tuner.report.speed.rise_time == pytest.approx(direct.speed.rise_time, rel=1e-9)
    assert tuner.lines[0].get_ydata()[-1] == pytest.approx(tuner.result["omega"][-1])


def test_the_time_axis_follows_a_slow_response(P, close):
    tuner = pd_tuner(P)
    close(tuner)
    tuner.set(k_p=0.05, k_d=0.0)                          # a slow loop: settles in tens of ms
    rep = tuner.report
    assert np.isfinite(rep.speed.settling_time)
    assert tuner.result.time[-1] > 1.5 * rep.speed.settling_time
    assert tuner.axes[-1].get_xlim()[1] >= tuner.result.time[-1] * 1e3 * 0.99


def test_violation_is_flagged_and_keep_is_disabled_with_the_reason(P, close):
    tuner = pd_tuner(P)
    close(tuner)
    tuner.set(k_p=5.0)
    assert "LIMIT VIOLATED" in tuner.panel.value and "voltage" in tuner.panel.value
    assert tuner.keep_button.disabled and "voltage" in tuner.keep_button.tooltip
    tuner.set(k_p=2.0)
    assert "all limits respected" in tuner.panel.value and not tuner.keep_button.disabled
    with pytest.raises(KeyError, match="no gain 'k_i'"):
        tuner.set(k_i=1.0)


@pytest.mark.parametrize("make, check", [
    (rundown_tuner, lambda P, g: tightening.rundown_report(
        P, tightening.rundown_run(P, PIGains(**g), method="exact")).max_tracking_error),
    (clamp_tuner, lambda P, g: tightening.clamp_report(
        P, tightening.clamp_run(P, PIGains(**g), mu=0.0, t_max=10.0, method="exact")).t_stop),
])
def test_the_pi_tuners_match_a_direct_call(P, make, check, close):
    tuner = make(P)
    close(tuner)
    tuner.set(k_p=0.3)
    got = tuner.report.max_tracking_error if make is rundown_tuner else tuner.report.report.t_stop
    assert got == pytest.approx(check(P, tuner.gains), rel=1e-12)


def test_p_control_in_the_clamp_tuner_flags_the_speed_droop(P, close):
    tuner = clamp_tuner(P)
    close(tuner)
    tuner.set(k_i=0.0)
    assert tuner.gains["k_i"] == 0.0 and "more than 10 % low" in tuner.panel.value


def test_rundown_report_flags_saturation_and_overshoot(P):
    from nutrunner_lib.controllers.pi import SmoothRamp
    steep = SmoothRamp(tightening.rundown_reference(P).final, 1e-4)
    rep = tightening.rundown_report(P, tightening.rundown_run(P, PIGains(0.1, 270.0), 0.2, False,
                                                              steep))
    text = " ".join(rep.violations)
    assert "saturated at 24 V" in text and "overshoot" in text


def test_the_image_is_rendered_for_a_2x_display_and_matches_a_full_redraw(P, close):
    tuner = pd_tuner(P)
    close(tuner)
    png = Image.open(io.BytesIO(tuner.image.value))
    css_w = float(tuner.image.layout.width.rstrip("px"))
    assert png.size[0] == pytest.approx(PIXEL_RATIO * css_w, abs=2)
    # every text is at least 10 CSS px: its size in points at 72 points per CSS inch
    texts = [t for ax in tuner.axes for t in ax.get_xticklabels() + ax.get_yticklabels()]
    texts += [t for ax in tuner.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert min(t.get_fontsize() for t in texts) >= 10
    # legends sit right of the axes, clear of the lines and limits
    for ax in tuner.axes:
        if ax.get_legend():
            tuner.fig.canvas.draw()
            box = ax.get_legend().get_window_extent()
            assert box.x0 >= ax.get_window_extent().x1
    redraws = tuner.redraws
    tuner.set(k_p=1.9)                      # a small move: the limits still suit, blitted
    assert tuner.redraws == redraws
    fast = np.asarray(Image.open(io.BytesIO(tuner.image.value)))
    for artist in tuner._animated:
        artist.set_animated(False)
    tuner.fig.canvas.draw()
    full = np.asarray(tuner.fig.canvas.buffer_rgba())
    assert fast.shape == full.shape
    assert np.count_nonzero(np.any(fast != full, axis=-1)) <= 40   # anti-aliasing at edges
    for artist in tuner._animated:
        artist.set_animated(True)


def test_buttons_show_their_whole_label_and_explain_when_disabled(P, close):
    tuners = [make(P) for make in TUNERS]
    for t in tuners:
        close(t)
        assert t.keep_button.layout.width == "auto" and t.suggest_button.layout.width == "auto"
    held = tuners[3]
    assert held.suggest_button.disabled and "task 14" in held.suggest_button.tooltip
    assert "task 10" in held.keep_button.description        # it writes task 10's keys
    assert all(not t.suggest_button.disabled for t in tuners[:3])


def test_a_committed_tuner_reads_as_a_note_without_a_kernel(P, close):
    tuner = pd_tuner(P)
    close(tuner)
    bundle = tuner._repr_mimebundle_()
    assert bundle["text/plain"] == NOTE
    assert "application/vnd.jupyter.widget-view+json" in bundle


def test_suggest_sets_exactly_the_suggested_values(P, close):
    from nutrunner_lib.studies import autotune
    tuned = autotune.tune_pd(P, n=(30, 30))
    tuner = pd_tuner(P, suggestion=tuned.best)
    close(tuner)
    tuner.suggest()
    assert tuner.gains == tuned.best                      # exactly, not a slider position
    assert "suggested gains" in tuner.message.value


# --- Keep -------------------------------------------------------------------------------------

def test_keep_writes_rounded_values_with_a_history_and_the_command(P, data_copy, close):
    facts, design, _ = data_copy
    tuner = pd_tuner(P, design_path=design)
    close(tuner)
    tuner.set(k_p=1.234567)
    written = tuner.keep()
    entry = _design_value(design, "task03.k_p")
    assert entry["value"] == 1.235 and entry["history"] == [2.0]     # as the readout shows it
    assert "task03.k_d" not in " ".join(written)                     # unchanged: not written
    msg = tuner.message.value
    assert "notebooks/task03_pd_speed_control.ipynb" in msg and "refresh" in msg
    assert "notebooks/task14_constrained_tuning.ipynb" in msg
    # the reasoning beside the kept value is the committed value's: the message says so
    assert ("The reasoning of task03.k_p in design.toml was written for 2 V·s/rad: write your "
            "reasons for 1.235 V·s/rad there and set its reasoning_for to 1.235. Read by") in msg
    tuner.set(k_p=1.5)
    tuner.keep()
    assert _design_value(design, "task03.k_p")["history"] == [2.0, 1.235]   # all reachable
    assert load(facts, design).pd_gains.k_p == 1.5
    tuner.set(k_p=2.0)                       # back at the value the reasoning is written for
    tuner.keep()
    assert "wrote to" in tuner.message.value and "reasoning of" not in tuner.message.value


def test_keep_writes_nothing_when_unchanged(P, data_copy, close):
    facts, design, _ = data_copy
    before = design.read_bytes()
    tuner = pd_tuner(P, design_path=design)
    close(tuner)
    assert tuner.keep() == [] and design.read_bytes() == before
    assert "already holds these values" in tuner.message.value
    tuner.set(k_p=2.0000001)                               # the same to 4 digits
    assert tuner.keep() == [] and design.read_bytes() == before


def test_keep_refuses_a_design_that_violates_a_limit(P, data_copy, close):
    facts, design, _ = data_copy
    before = design.read_bytes()
    tuner = pd_tuner(P, design_path=design)
    close(tuner)
    tuner.set(k_p=5.0)
    assert tuner.keep() == [] and design.read_bytes() == before
    assert "not kept" in tuner.message.value and "voltage" in tuner.message.value


def _refusing(message: str):
    """A stand-in that raises the ParameterError ``message``, whatever it is called with."""
    def refuse(*a, **k):
        from nutrunner_lib import ParameterError
        raise ParameterError(message)
    return refuse


def test_keep_shows_a_write_error_instead_of_raising(P, data_copy, close, monkeypatch):
    facts, design, _ = data_copy
    tuner = pd_tuner(P, design_path=design)
    close(tuner)
    monkeypatch.setattr(widgets, "write_design_values", _refusing(
        f"{design}: cannot write the design file (Permission denied)"))
    tuner.set(k_p=1.5)
    assert tuner.keep() == []
    assert "not kept" in tuner.message.value and "Permission denied" in tuner.message.value


def test_keep_says_it_wrote_when_the_file_is_changed_right_after(P, data_copy, close,
                                                                monkeypatch):
    """Another program breaking the file between the write and the message's reading of it:
    the write is reported, without the reasoning's sentence, and nothing raises."""
    facts, design, _ = data_copy
    tuner = pd_tuner(P, design_path=design)
    close(tuner)
    monkeypatch.setattr(widgets, "load", _refusing(f"{design}: not valid TOML"))
    tuner.set(k_p=1.5)
    assert tuner.keep()
    assert f"wrote to {design}:" in tuner.message.value       # the file written, by its path
    assert "reasoning of" not in tuner.message.value


def test_keep_names_the_design_file_it_writes_never_the_checkouts_for_another(P, data_copy,
                                                                           close, monkeypatch):
    """A student's own design file (the tuner's, or $NUTRUNNER_DESIGN) is named by its path in
    Keep's tooltip; the checkout's own is data/design.toml."""
    from nutrunner_lib.params import DESIGN_ENV, DESIGN_FILE, design_label
    facts, design, _ = data_copy
    tuner = pd_tuner(P, design_path=design)
    close(tuner)
    assert tuner.keep_button.tooltip == f"write these gains to {design}"
    monkeypatch.setenv(DESIGN_ENV, str(design))
    assert design_label() == str(design) != "data/design.toml"
    monkeypatch.delenv(DESIGN_ENV)
    assert design_label() == design_label(DESIGN_FILE) == "data/design.toml"
    default = pd_tuner(P)
    close(default)
    assert default.keep_button.tooltip == "write these gains to data/design.toml"


def test_the_held_tuner_keeps_task_10_keys(P, data_copy, close):
    facts, design, _ = data_copy
    tuner = held_tuner(P, design_path=design)
    close(tuner)
    tuner.set(k_p=0.12)
    tuner.keep()
    assert _design_value(design, "task10.k_p")["value"] == 0.12
    for t in (10, 11, 12, 13):
        assert f"task{t:02d}_" in tuner.message.value


def test_bench_reports_every_tuner():
    from nutrunner_lib.workbook.bench import tuner_latency
    rows = tuner_latency(moves=2)
    assert len(rows) == 4 and all(r["p50_ms"] > 0 for r in rows)
    assert not math.isnan(rows[0]["p95_ms"])
