"""The notebooks' design checks: pass/fail lines with their numbers, strict under the tests."""
import pytest

from nutrunner_lib.display.checks import STRICT_ENV, Checks, DesignCheckFailed


def test_agreement_shows_round_off_as_a_bound_and_fails_beyond_the_tolerance(monkeypatch):
    monkeypatch.setenv(STRICT_ENV, "0")
    c = Checks("two forms")
    assert c.agrees("tiny", 2.4e-17, 1e-9, "s").line == "[passed] tiny: below 1e-11 s ≤ 1e-09 s"
    assert c.agrees("small", -3.3e-11, 1e-9).line == "[passed] small: 3.3e-11 ≤ 1e-09"
    bad = c.agrees("large", 2e-9, 1e-9, consequence="not one model")
    assert bad.line == "[FAILED] large: 2e-09 > 1e-09 — not one model"
    assert not c.passed and c.failed == [bad]


def test_a_failed_check_raises_under_the_tests(monkeypatch):
    monkeypatch.setenv(STRICT_ENV, "1")
    with pytest.raises(DesignCheckFailed, match=r"two forms: \[FAILED\] large: 2e-09 > 1e-09"):
        Checks("two forms").agrees("large", 2e-9, 1e-9)


def test_the_html_keeps_each_number_whole_and_the_text_as_it_is(monkeypatch):
    import html
    import re

    from nutrunner_lib.workbook import pages
    monkeypatch.setenv(STRICT_ENV, "0")
    c = Checks("two forms")
    c.agrees("difference, 5 joints", 2.4e-17, 1e-6)                # below 1e-08 ≤ 1e-06
    c.is_true("the user's <own> text", True, "it's 3 & 4")
    page = c._repr_html_()
    for number in ("1e-08", "1e-06"):
        assert f"<span class='num'>{number}</span>" in page
    # the text a reader (or a copy) gets is unchanged, entities intact
    assert "it&#x27;s <span class='num'>3</span> &amp; <span class='num'>4</span>" in page
    assert html.unescape(re.sub(r"<[^>]+>", "", page)).count("below 1e-08 ≤ 1e-06") == 1
    # the report's pages do not break a line inside such a number
    assert re.search(r"span\.num\s*\{\s*white-space:\s*nowrap", pages.CSS)


def test_a_rule_of_zero_is_met_by_zero_only(monkeypatch):
    """A critical gain can be 0 (task 3's k_d for a small k_p: the poles are real without it):
    a design of 0 is then at its rule, any other value off it, never a division by zero."""
    from nutrunner_lib.controllers.pd import kd_critical
    from nutrunner_lib.params import load
    monkeypatch.setenv(STRICT_ENV, "0")
    rule = kd_critical(load().motor, 0.01)
    assert rule == 0.0
    c = Checks("task 3")
    assert c.rule("k_d", 0.0, rule, low=1.0, high=1.1).passed
    above = c.rule("k_d", 1e-4, rule, low=1.0, high=1.1)
    assert not above.passed and "(met by 0 only: the design is above it)" in above.line
    assert "ratio" not in above.line                 # no ratio to 0 (inf) is printed
    below = c.rule("k_d", -1e-4, rule)
    assert not below.passed and "the design is below it" in below.line
    assert "the design is at it" in c.items[0].line


def test_the_studys_check_table_says_where_neither_route_reaches_a_stop():
    """Task 16's check of its nominal design against the key results: a stop the design does
    not reach reads "not reached" in both columns and "neither reached", not nan; where only
    one route reaches it the table says they differ."""
    import types

    import numpy as np

    from nutrunner_lib.display.tables import check_table
    from nutrunner_lib.studies import sensitivity
    keyed = [r for r in sensitivity.RESULTS if r.key]
    gone, other = keyed[0], keyed[1]
    values = {r.name: [2.0] for r in sensitivity.RESULTS}
    values[gone.name] = [np.nan]
    values[other.name] = [np.nan]
    study = types.SimpleNamespace(oat=types.SimpleNamespace(
        nominal=types.SimpleNamespace(values=values)))
    data = {"results": {r.key: 2.0 for r in keyed}}
    data["results"][gone.key] = None                  # neither route reaches it
    rows = {row[0]: row for row in check_table(study, data).rows}
    assert rows[gone.name][2:] == ["not reached", "not reached", "none: neither reached"]
    assert rows[other.name][2:] == ["not reached", "2", "DIFFER: reached by one route only"]
    assert rows[keyed[2].name][4] == "< 1e-09"


def test_poles_print_a_complex_pair_as_a_pair_never_as_its_real_parts():
    """Task 3's closed-loop poles with k_d below its critical value are a complex pair: printed
    by their real parts alone they read as a double real pole. Checked against the eigenvalues
    of the loop and against the damping the pair must have."""
    import numpy as np

    from nutrunner_lib.controllers import pd as ctl
    from nutrunner_lib.controllers.pd import PDGains, kd_critical
    from nutrunner_lib.display.answers import all_real, number, poles
    from nutrunner_lib.params import load
    m = load().motor
    assert poles([-9403.2, -14330.1]) == "-14330, -9403"          # real: ascending, as before
    kd = 0.5 * kd_critical(m, 1.8)
    eig = np.linalg.eigvals(ctl.pd_state_space(m, PDGains(1.8, kd)).A)
    assert np.all(eig.imag != 0) and not all_real(eig)             # below critical: complex
    upper = eig[eig.imag > 0][0]
    assert poles(eig) == f"{number(upper.real)} ± {number(upper.imag)}j"
    assert poles(eig).count("±") == 1 and "," not in poles(eig)
    crit = np.linalg.eigvals(ctl.pd_state_space(m, PDGains(1.8, 1.5 * kd_critical(m, 1.8))).A)
    assert "±" not in poles(crit) and poles(crit).count(",") == 1  # above critical: two real
    assert all_real(crit)
    assert poles([-5.0, -1 + 2j, -1 - 2j]) == "-5, -1 ± 2j"


def test_the_checks_a_notebook_prints_are_collected_and_tallied_per_task(monkeypatch):
    """What the report's cover counts: each displayed Checks' lines, from the notebook's
    outputs (as nbformat or JSON holds them), and per task how many failed."""
    import json

    import nbformat
    from nbformat.v4 import new_code_cell, new_notebook, new_output

    from nutrunner_lib.display import checks as chk
    monkeypatch.setenv(STRICT_ENV, "0")

    def shown(c):
        bundle = c._repr_mimebundle_()
        return new_output("display_data", data=bundle)

    ok = Checks("a")
    ok.is_true("one", True, "fine")
    ok.is_true("two", True, "fine")
    bad = Checks("b")
    bad.is_true("three", False, "not fine", consequence="it breaks")
    nb = new_notebook(cells=[new_code_cell("ok", outputs=[shown(ok)]),
                             new_code_cell("bad", outputs=[shown(bad)]), new_code_cell("x")])
    found = chk.collect(json.loads(nbformat.writes(nb)))
    assert [c["name"] for c in found] == ["one", "two", "three"]
    assert [c["passed"] for c in found] == [True, True, False]
    clean = new_notebook(cells=[new_code_cell("ok", outputs=[shown(ok)])])
    assert chk.tally({3: chk.collect(clean)}) == "all 2 checks the notebooks print passed"
    assert chk.tally({3: chk.collect(clean), 10: found}) == (
        "4 of 5 checks the notebooks print passed; FAILED: task 10 (1), each printed in its "
        "task with what it means")
    assert chk.tally({1: []}) == ""
