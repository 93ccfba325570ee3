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
