"""Support modules: tables, plotting, battery, checks, simulation entry points, refresh."""
import json
import subprocess
import sys

import matplotlib.pyplot as plt
import nbformat
import numpy as np
import pytest
import sympy as sp
from nbformat.v4 import new_code_cell, new_notebook

from nutrunner_lib import ParameterError, load
from nutrunner_lib.checks import check_kwargs, require
from nutrunner_lib.display.maths import plain
from nutrunner_lib.display.plotting import Trace, overlay, plot_signals
from nutrunner_lib.display.tables import Table, as_given, parameter_table
from nutrunner_lib.models import motor
from nutrunner_lib.models.energy import Battery
from nutrunner_lib.sim import compare
from nutrunner_lib.sim.solver import (
    simulate_lti,
    simulate_ode,
    step_by_partial_fractions,
    time_grid,
)


def test_parameter_table_is_generated_from_data(P):
    table = parameter_table(P, keys=["motor.k_E", "gear.n_stage", "gear.n_stage_max"])
    text = repr(table)
    assert "4.555 mV/rpm" in text and "0.0435 V·s/rad" in text
    # an estimate is named as the report's front names it (not "ASSUMPTION" here, "estimate" there)
    sources = {row[0]: row[-1] for row in table.rows}
    assert sources["gear.n_stage"].startswith("design choice [")
    assert sources["gear.n_stage_max"].startswith("estimate [") and "ASSUMPTION" not in text
    assert "<table>" in table._repr_html_()
    assert len(table.rows) == 3


def test_table_numbers_are_written_out_where_a_reader_writes_them_so():
    """1.1366e+05 rad/s² reads as 113660; magnitudes outside 1e-4 to 1e7 keep the exponent."""
    from nutrunner_lib.display.tables import fmt

    assert fmt(113660.3, 5) == "113660" and fmt(1.2e5, 2) == "120000"
    assert fmt(-440860.0, 5) == "-440860" and fmt(-242.23 - 68.265j, 5) == "-242.23 - 68.265j"
    assert fmt(0.00012345, 3) == "0.000123" and fmt(1.5) == "1.5" and fmt(2.0) == "2"
    assert fmt(3.619e8) == "3.619e+08" and fmt(1e-5) == "1e-05"
    assert float(fmt(113660.3, 5)) == pytest.approx(113660.3, rel=1e-5)


def test_an_angle_as_given_is_written_as_angles_are():
    """5°, not "5 deg" (pint's name) or "5 °"; other units keep their space."""
    assert as_given(5.0, "°") == "5°"
    assert as_given(5.0, "mm") == "5 mm"
    assert as_given(20261216.0, "1") == "20261216"


def test_a_matrix_answer_is_written_row_by_row():
    """A matrix in an answer line reads as MATLAB writes it, not as Python's nested lists."""
    R, L, k = sp.symbols("R L k_E")
    assert plain(sp.Matrix([[-R / L, -k / L], [1, 0]])) == "[-R/L, -k_E/L; 1, 0]"
    assert plain(sp.Matrix([[1 / L], [0]])) == "[1/L; 0]"
    assert plain(sp.Eq(sp.Symbol("A"), sp.Matrix([[R]]), evaluate=False)) == "A = [R]"


def test_an_answers_expression_writes_greek_names_as_letters():
    """sympy's plain text spells a symbol omega as "omega": an answer writes ω (dω/dt)."""
    t, b, J = sp.symbols("t b J")
    omega, i = sp.Function("omega")(t), sp.Function("i")(t)
    assert plain(sp.Eq(omega.diff(t), -b * omega / J + i / J)) == "dω/dt = -b*ω/J + i/J"
    assert plain(sp.Symbol("phi_1") * sp.Symbol("tau")) == "τ*φ_1"
    assert plain(sp.Symbol("omega_ss") * b) == "b*ω_ss"
    assert plain(sp.Symbol("k_E")) == "k_E"          # not a Greek name: as it is


def test_a_seed_and_a_sample_size_are_printed_with_every_digit(P):
    """A reader who types the printed seed gets the same draws: whole pure numbers keep every
    digit (4 significant digits printed the seed 20261213 as 2.026e+07); others keep 4."""
    keys = ["task13.seed", "task13.samples", "bolt.mu", "task16.seed"]
    table = parameter_table(P, keys=keys)
    for row, key in zip(table.rows, keys, strict=True):
        value = P.entry(key).value
        assert float(row[3]) == float(row[4]) == value, (key, row[3:5])
        if float(value).is_integer():
            assert row[3] == row[4] == str(int(value))
    assert P.entry("task13.seed").value > 1e4         # more digits than fmt's 4

def test_a_kept_value_is_labelled_with_the_value_its_reasoning_is_for(P, data_copy,
                                                                      monkeypatch):
    """After a Keep, the notebooks' tables and the report's front page say that the reasoning
    in design.toml is the earlier value's; the committed design shows no such label."""
    from nutrunner_lib.params import DESIGN_ENV, write_design_values
    from nutrunner_lib.workbook.report import _parameter_html

    facts, design, _ = data_copy
    write_design_values({"task03.k_p": 1.8}, design)
    kept = load(facts, design)
    table = parameter_table(kept, keys=["task03.k_p", "task03.k_d"])
    # k_d's reasoning names task03.k_p (the critical value for it): marked as resting on it
    assert [r[-1] for r in table.rows] == ["changed design choice [1]",
                                           "design choice [2], reasoned on a changed one"]
    text = repr(table)
    assert ("[1] task03.k_p: changed to 1.8 V·s/rad from 2 V·s/rad, the value its reasoning in "
            "design.toml explains; the reasons for 1.8 V·s/rad are yet to be written there "
            "(then set its reasoning_for to 1.8).") in text
    assert "The largest gain" not in text               # the earlier value's, not quoted
    assert "[2] task03.k_d: The critical value" in text
    assert "(Written when task03.k_p was 2 V·s/rad; this design changed it" in text
    front = _parameter_html(kept)
    assert "changed C1" in front and front.count("class='changed'") == 1
    assert "C1 <b>task03.k_p</b> = 1.8 V·s/rad (reasoned for 2 V·s/rad)." in front
    assert "whose reasoning in <code>design.toml</code> is that of an earlier value" in front
    assert "changed" not in _parameter_html(P) and "changed" not in repr(
        parameter_table(P, keys=["task03.k_p"]))
    # the seeds' note names the design file in use: the workbook's, or the student's copy
    assert "<code>data/design.toml</code>).</p>" in _parameter_html(P)
    mine = design.with_name("mine.toml")
    design.rename(mine)
    monkeypatch.setenv(DESIGN_ENV, str(mine))
    assert "<code>mine.toml</code>).</p>" in _parameter_html(load(facts, mine))


def test_table_writes_truth_values_as_yes_and_no():
    import numpy as np

    from nutrunner_lib.display.tables import fmt
    t = Table(["property", "holds"], [["symmetric", True], ["definite", np.False_]])
    assert [r[1] for r in t.rows] == ["yes", "no"] and "True" not in repr(t)
    assert fmt(1.0) == "1" and fmt([True, 0.5]) == "[yes, 0.5]"
    assert fmt(0j) == "0" and fmt(np.complex128(-3 + 0j)) == "-3"
    assert fmt(-1.5 - 2.25j) == "-1.5 - 2.25j" and fmt(complex(0.0, 4.0)) == "0 + 4j"


def test_a_notebooks_key_table_reads_an_empty_list_as_none_and_why(P, monkeypatch):
    """As the front page does: not "[]" (task 6's oscillation frequencies, where no mode
    rings), but "none" with the reason the key's description gives."""
    from nutrunner_lib.display import tables
    from nutrunner_lib.studies import results

    real = results.compute

    def with_empty(*args, **kwargs):
        data = real(*args, **kwargs)
        data["results"] = {**data["results"], "task06.f_osc": [], "task06.f_damped_pairs": []}
        return data

    monkeypatch.setattr(results, "compute", with_empty)
    rows = {r[0]: r[1:] for r in tables.key_table("task06", P).rows}
    assert rows["task06.f_osc"] == [f"none ({results.key_info('task06.f_osc').empty})", ""]
    assert rows["task06.f_damped_pairs"] == ["none (all poles are real)", ""]
    assert rows["task06.tau_mech"][1] == "s"                  # a number keeps its unit
    assert "[]" not in repr(tables.key_table("task06", P))


def test_table_escapes_html():
    assert "&lt;b&gt;" in Table(["a"], [["<b>"]])._repr_html_()


def test_plot_signals_labels_units(P):
    res = simulate_lti(motor.state_space(P.motor), time_grid(0.01, 101), 24.0)
    fig, axes, lines = plot_signals(res, [Trace("omega", "speed", "rad/s"),
                                          Trace("i", "current", "A", 1e3)], "ms")
    assert axes[0].get_ylabel() == "speed [rad/s]" and axes[-1].get_xlabel() == "time [ms]"
    np.testing.assert_allclose(lines[1].get_ydata(), res["i"] * 1e3)
    np.testing.assert_allclose(lines[0].get_xdata(), res.time * 1e3)
    fig2, axes2 = overlay({"a": res, "b": res}, [Trace("omega", "speed", "rad/s"),
                                                 Trace("i", "current", "A")])
    # one legend for the panels, beside them: it covers no curve
    legends = [ax.get_legend() for ax in axes2 if ax.get_legend() is not None]
    assert len(legends) == 1 and [t.get_text() for t in legends[0].get_texts()] == ["a", "b"]
    fig2.draw_without_rendering()
    renderer = fig2.canvas.get_renderer()
    box = legends[0].get_window_extent(renderer)
    assert all(box.x0 > ax.get_window_extent(renderer).x1 for ax in axes2)
    with pytest.raises(ValueError, match="time_unit = 'h'"):
        plot_signals(res, [Trace("omega", "speed", "rad/s")], "h")
    plt.close("all")


def test_plot_signals_in_columns_labels_each_columns_bottom_axis(P):
    res = simulate_lti(motor.state_space(P.motor), time_grid(0.01, 101), 24.0)
    traces = [Trace("omega", "speed", "rad/s"), Trace("i", "current", "A"),
              Trace("alpha", "acceleration", "rad/s²")]
    fig, axes, lines = plot_signals(res, traces, "ms", columns=2)
    assert len(axes) == 3 and len(fig.axes) == 4 and not fig.axes[3].get_visible()
    # 2 x 2: the bottom of the left column is the third trace, of the right one the second
    assert [ax.get_xlabel() for ax in axes] == ["", "time [ms]", "time [ms]"]
    assert axes[1].xaxis.get_tick_params()["labelbottom"]
    assert fig.get_size_inches()[0] > fig.get_size_inches()[1]        # wide, not tall
    np.testing.assert_allclose(lines[2].get_ydata(), res["alpha"])
    fig2, axes2 = overlay({"a": res, "b": res}, traces, columns=2)
    assert len(axes2) == 3 and all(len(ax.lines) == 2 for ax in axes2)
    with pytest.raises(ParameterError, match="columns"):
        plot_signals(res, traces, columns=0)
    plt.close("all")


def test_png_size_and_print_width_follow_the_pngs_own_dpi():
    import io

    from nutrunner_lib.workbook import pages
    fig = plt.figure(figsize=(8.0, 5.0))
    for dpi in (90, 200):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        w, h = pages.png_size(buf.getvalue())
        assert w == pytest.approx(8.0 * 25.4, rel=2e-3) and h == pytest.approx(5.0 * 25.4,
                                                                           rel=2e-3)
        # 8 x 5 in at 0.65 is 132 mm wide, within the text width and 120 mm of height
        assert pages.figure_print_width(buf.getvalue()) == pytest.approx(
            8.0 * 25.4 * pages.PRINT_SCALE, rel=2e-3)
    tall = io.BytesIO()
    plt.figure(figsize=(6.0, 12.0)).savefig(tall, format="png", dpi=90)
    assert pages.figure_print_width(tall.getvalue()) == pytest.approx(
        6.0 * pages.PRINT_MAX_HEIGHT_MM / 12.0, rel=2e-3)          # bounded by the height
    assert pages.png_size(b"GIF89a....") is None and pages.figure_print_width(b"") is None
    plt.close("all")


def test_battery_energy(P):
    assert P.battery.energy == pytest.approx(30 * 2.6 * 3600)
    with pytest.raises(ParameterError, match="Battery: V = -30.0"):
        Battery(V=-30.0, Q=1.0)


def test_require_and_kwargs():
    assert require("x", 3) == 3.0
    with pytest.raises(ParameterError, match=r"f: x = 0.0: expected a finite number > 0"):
        require("x", 0.0, "positive", "f")
    with pytest.raises(TypeError, match=r"g\(\) got unknown keyword argument\(s\) \['rtoll'\]"):
        check_kwargs("g", {"rtoll": 1}, ("rtol",))


def test_require_takes_real_numbers_of_any_type_and_nothing_else():
    import fractions

    import numpy as np
    for value in (3, 3.0, np.float64(3.0), np.float32(3.0), np.int64(3), fractions.Fraction(3)):
        assert require("x", value) == 3.0 and type(require("x", value)) is float
    assert type(require("n", np.int64(5), "count")) is int
    for value, kind in ((True, "bool"), ("3", "str"), (None, "NoneType"), (3 + 0j, "complex")):
        with pytest.raises(ParameterError, match=rf"x = .*: expected .*, got a {kind}"):
            require("x", value)
    with pytest.raises(ParameterError, match="x = nan: expected"):
        require("x", np.float64("nan"))


def test_simulate_ode_input_checks(P):
    t = time_grid(1e-3, 11)
    with pytest.raises(ParameterError, match=r"x0 has shape \(3,\), expected \(2,\)"):
        simulate_ode(motor.rhs, [0, 0, 0], t, 1.0, P.motor, motor.STATES)
    with pytest.raises(ParameterError, match="increasing"):
        simulate_ode(motor.rhs, [0, 0], t[::-1], 1.0, P.motor, motor.STATES)
    with pytest.raises(TypeError, match="unknown keyword"):
        simulate_ode(motor.rhs, [0, 0], t, 1.0, P.motor, motor.STATES, rtoll=1e-3)
    with pytest.raises(ParameterError, match="t_end = -1"):
        time_grid(-1)


def test_partial_fractions_refuses_improper_or_repeated():
    import control as ct
    with pytest.raises(ParameterError, match="strictly proper"):
        step_by_partial_fractions(ct.tf([1, 1], [1, 2]), [0, 1])
    with pytest.raises(ParameterError, match="distinct"):
        step_by_partial_fractions(ct.tf([1], [1, 2, 1]), [0, 1])
    # a first-order lag: 1 - exp(-t)
    t = np.linspace(0, 5, 51)
    np.testing.assert_allclose(step_by_partial_fractions(ct.tf([1], [1, 1]), t), 1 - np.exp(-t),
                               atol=1e-12)


def test_datasheet_checks_name_every_compared_figure(P):
    from nutrunner_lib.studies import results
    checks = compare.datasheet_checks(P.motor, P.ratings, results.task02_step(P))
    names = {c.quantity.split(" (")[0] for c in checks}
    assert {"stall torque", "no-load speed", "mechanical time constant",
            "max. angular acceleration"} <= names
    stall = next(c for c in checks if c.quantity == "stall torque")
    assert abs(stall.deviation_pct) < 0.5


def _tiny_notebook(path, source):
    nb = new_notebook(cells=[new_code_cell(source)])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nbformat.write(nb, path)


def test_refresh_executes_in_place_and_names_failures(tmp_path):
    good, bad = tmp_path / "good.ipynb", tmp_path / "bad.ipynb"
    _tiny_notebook(good, "print(6 * 7)")
    _tiny_notebook(bad, "1 / 0")
    proc = subprocess.run([sys.executable, "-m", "nutrunner_lib", "refresh", str(good), str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 1
    assert f"FAILED {bad}" in proc.stderr and "ZeroDivisionError" in proc.stderr
    out = nbformat.read(good, as_version=4).cells[0].outputs[0].text
    assert out == "42\n"
    assert json.loads(bad.read_text())["cells"][0]["outputs"] == []   # left unchanged


def test_the_report_floor_imports_what_a_notebook_loads_only_later(tmp_path):
    """The floor's kernels import every module a notebook has loaded by its end, also those
    its import lines do not name (the library imports its solvers where first used)."""
    from nutrunner_lib.workbook import bench

    nb = new_notebook(cells=[new_code_cell("import json"),
                             new_code_cell("def later():\n    import fractions\n    return 1\n"
                                           "later()")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    path = tmp_path / "task99_lazy.ipynb"
    nbformat.write(nb, path)
    loaded = bench.loaded_modules([path], jobs=1)[path.name]
    assert "fractions" in loaded and "json" in loaded
    assert not any(m.startswith("_") or "._" in m for m in loaded)
    cell = bench._floor_cell(path, loaded)
    assert cell.startswith("import json\n") and "'fractions'" in cell
    lines_only = bench._floor_cell(path)
    assert lines_only == "import json"
    code = cell + "\nimport sys\nprint('fractions' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.stdout.strip() == "True", proc.stderr
    assert bench.kernel_floor(1, [path], {path.name: loaded}) > 0


def test_a_notebooks_key_table_writes_a_list_as_its_values(P):
    """Task 4's poles and task 6's damped pairs: their values, joined, without Python's
    brackets (as the answers and the front page write them)."""
    from nutrunner_lib.display import tables
    from nutrunner_lib.studies import results

    poles = results.compute(P, studies=False)["results"]["task04.poles"]
    assert isinstance(poles, list) and len(poles) == 2
    rows = {r[0]: r[1:] for r in tables.key_table("task04", P).rows}
    assert rows["task04.poles"][0] == ", ".join(tables.fmt(p, 5) for p in poles)
    assert "[" not in rows["task04.poles"][0]


def test_bullets_show_sentences_as_a_list_and_one_line_each():
    """Generated prose (task 16's findings) reads as a list in the pages and as lines in the
    text form nbval compares; its text is escaped."""
    from nutrunner_lib.display.tables import Bullets

    b = Bullets(["k_p < 2 <b>", "the second"])
    assert b._repr_html_() == ("<ul class='bullets'><li>k_p &lt; 2 &lt;b&gt;</li>"
                               "<li>the second</li></ul>")
    assert repr(b) == "k_p < 2 <b>\nthe second"
