"""Design checks that a notebook shows, not asserts: one line per check, passed or failed.

A task notebook is a student's live document: with their own design from ``data/design.toml``
a limit may be broken, or the design may depart from the rule the notebook derives. Each such
check is a line with its numbers (``peak voltage 24 V <= 24 V``), shown as passed or failed —
never a bare ``AssertionError`` that stops the notebook. A departure from a rule is shown as
"the design against the rule", with what it means.

Under the test suite the checks are strict (``NUTRUNNER_STRICT=1``, set by ``tests/conftest.py``
for every kernel nbval starts): a failed check raises, so the committed design must pass every
check.
"""
from __future__ import annotations

import html
import json
import os
import re
from dataclasses import dataclass

import numpy as np

from .answers import records

__all__ = ["Check", "Checks", "DesignCheckFailed", "strict", "STRICT_ENV", "MIME", "collect",
           "tally"]

#: The environment variable that makes a failed check raise.
STRICT_ENV = "NUTRUNNER_STRICT"
#: The mimetype under which a table of checks also carries its rows as data (for the report).
MIME = "application/vnd.nutrunner.checks+json"


def strict() -> bool:
    """Whether failed checks raise (``NUTRUNNER_STRICT`` set to anything but ``0``)."""
    return os.environ.get(STRICT_ENV, "0") not in ("", "0")


class DesignCheckFailed(AssertionError):
    """A design check failed in strict mode (under the test suite)."""


def _num(value: float, unit: str = "") -> str:
    """A number as a check line prints it: 4 significant digits, then the unit."""
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    text = f"{value:.4g}" if np.isfinite(value) else str(value)
    return f"{text} {unit}".strip()


@dataclass(frozen=True)
class Check:
    """One design check: what is checked, whether it passed, and the numbers that say so."""

    name: str
    passed: bool
    detail: str                  # the comparison with its numbers, e.g. "24 V <= 24 V"
    kind: str = "limit"          # 'limit' or 'rule' (the design against this notebook's rule)
    consequence: str = ""        # what a failure means

    @property
    def line(self) -> str:
        """The check as one line of text."""
        mark = "passed" if self.passed else "FAILED"
        tail = "" if self.passed or not self.consequence else f" — {self.consequence}"
        return f"[{mark}] {self.name}: {self.detail}{tail}"


class Checks:
    """The design checks of one notebook section, shown as a table of pass/fail lines.

    Parameters
    ----------
    title : str
        What is checked, e.g. ``"Task 3: the chosen PD design"``.
    """

    def __init__(self, title: str):
        self.title = title
        self.items: list[Check] = []

    def _add(self, check: Check) -> Check:
        self.items.append(check)
        if strict() and not check.passed:
            raise DesignCheckFailed(f"{self.title}: {check.line}")
        return check

    def at_most(self, name: str, value: float, limit: float, unit: str = "",
                tol: float = 1e-9, consequence: str = "") -> Check:
        """Check ``value <= limit`` (with a relative tolerance ``tol``)."""
        ok = bool(value <= limit * (1 + tol) + tol * (limit == 0))
        return self._add(Check(name, ok, f"{_num(value, unit)} {'≤' if ok else '>'} "
                                         f"{_num(limit, unit)}", "limit", consequence))

    def at_least(self, name: str, value: float, limit: float, unit: str = "",
                 tol: float = 1e-9, consequence: str = "") -> Check:
        """Check ``value >= limit`` (with a relative tolerance ``tol``)."""
        ok = bool(value >= limit * (1 - tol))
        return self._add(Check(name, ok, f"{_num(value, unit)} {'≥' if ok else '<'} "
                                         f"{_num(limit, unit)}", "limit", consequence))

    def below(self, name: str, value: float, limit: float, unit: str = "",
              consequence: str = "") -> Check:
        """Check ``value < limit`` strictly (a limit the design may not touch)."""
        ok = bool(value < limit)
        return self._add(Check(name, ok, f"{_num(value, unit)} {'<' if ok else '≥'} "
                                         f"{_num(limit, unit)}", "limit", consequence))

    def agrees(self, name: str, difference: float, tol: float, unit: str = "",
               consequence: str = "") -> Check:
        """Check that two forms of one quantity agree: ``|difference| <= tol``.

        A difference far below the tolerance is round-off, whose digits differ from machine to
        machine: below ``tol / 100`` the line says so ("below 1e-11") instead of printing
        them, so that a re-executed notebook reproduces its text; above, two significant
        digits.
        """
        d = abs(float(difference))
        ok = bool(d <= tol)
        floor = tol * 1e-2
        shown = f"below {_num(floor, unit)}" if d < floor else f"{d:.2g} {unit}".strip()
        return self._add(Check(name, ok, f"{shown} {'≤' if ok else '>'} {_num(tol, unit)}",
                               "limit", consequence))

    def is_true(self, name: str, passed: bool, detail: str, consequence: str = "") -> Check:
        """A check whose comparison is given as text (``detail``)."""
        return self._add(Check(name, bool(passed), detail, "limit", consequence))

    def rule(self, name: str, design: float, rule: float, unit: str = "", rel_tol: float = 0.05,
             consequence: str = "", low: float | None = None,
             high: float | None = None) -> Check:
        """Check that the design follows this notebook's rule.

        ``design`` within ``rel_tol`` of ``rule`` (or, with ``low``/``high``, within
        ``[low, high]`` times the rule). A departure is not an error of the workbook: it is
        the student's design, shown as "the design against the rule" with ``consequence``,
        what departing means.
        """
        lo = 1 - rel_tol if low is None else low
        hi = 1 + rel_tol if high is None else high
        # a rule of 0 (a critical gain that is zero): met by 0 only
        # (a ratio to it says nothing: the line says which side of 0 the design is)
        if rule == 0:
            ok = design == 0
            side = "at it" if ok else "above it" if design > 0 else "below it"
            detail = (f"the design {_num(design, unit)}, the rule {_num(rule, unit)} "
                      f"(met by 0 only: the design is {side})")
            return self._add(Check(name, bool(ok), detail, "rule", consequence))
        ratio = design / rule
        ok = bool(lo <= ratio <= hi)
        detail = (f"the design {_num(design, unit)}, the rule {_num(rule, unit)} "
                  f"(ratio {ratio:.3g}, {'within' if ok else 'outside'} [{lo:.3g}, {hi:.3g}])")
        return self._add(Check(name, ok, detail, "rule", consequence))

    @property
    def passed(self) -> bool:
        """Whether every check passed."""
        return all(c.passed for c in self.items)

    @property
    def failed(self) -> list[Check]:
        """The checks that failed."""
        return [c for c in self.items if not c.passed]

    def summary(self) -> str:
        """One line: how many passed and failed."""
        n_bad = len(self.failed)
        return (f"{self.title}: {len(self.items) - n_bad} of {len(self.items)} checks passed"
                + (f", {n_bad} FAILED" if n_bad else ""))

    def __repr__(self) -> str:
        return "\n".join([self.summary()] + ["  " + c.line for c in self.items])

    def _repr_html_(self) -> str:
        rows = []
        for c in self.items:
            colour = "#1b5e20" if c.passed else "#b00020"
            mark = "passed" if c.passed else "FAILED"
            extra = "" if c.passed or not c.consequence else \
                f"<br><i>{html.escape(c.consequence)}</i>"
            rows.append(f"<tr><td style='color:{colour};font-weight:bold'>{mark}</td>"
                        f"<td>{html.escape(c.name)}</td><td>{_unbroken_numbers(c.detail)}{extra}"
                        f"</td>"
                        f"</tr>")
        return (f"<table class='nutrunner-checks'><caption style='text-align:left'>"
                f"<b>{html.escape(self.summary())}</b></caption>{''.join(rows)}</table>")

    def _repr_mimebundle_(self, include=None, exclude=None):
        data = {"title": self.title,
                "checks": [{"name": c.name, "passed": c.passed, "detail": c.detail,
                            "kind": c.kind, "consequence": c.consequence} for c in self.items]}
        return {"text/plain": repr(self), "text/html": self._repr_html_(),
                MIME: json.loads(json.dumps(data))}


#: A number as the check lines print it (``-3.3e-11``, ``0.04754``, ``1e-09``).
_NUMBER = re.compile(r"[-+−]?\d[\d.]*(?:e[-+]\d+)?")


def _unbroken_numbers(text: str) -> str:
    """``text`` as HTML, each number in a ``<span class='num'>`` that a line may not break.

    A browser breaks a line after a hyphen, so "1e-06" in a narrow cell printed as "1e-" and
    "06"; the report's pages keep ``span.num`` whole.
    """
    out, end = [], 0
    for m in _NUMBER.finditer(text):          # escaped piece by piece: no entity is split
        out += [html.escape(text[end:m.start()]), f"<span class='num'>{m.group(0)}</span>"]
        end = m.end()
    return "".join(out) + html.escape(text[end:])


def collect(nb) -> list[dict]:
    """The checks a notebook's outputs carry, in order: ``{"name", "passed", "detail", ...}``.

    ``nb`` as read by ``nbformat`` or ``json.load``; each displayed :class:`Checks` adds its
    lines (its record under :data:`MIME`).
    """
    return [c for data in records(nb, MIME) for c in data.get("checks", [])]


def tally(by_task: dict) -> str:
    """One line on the checks of several notebooks (``{task number: collect(nb)}``).

    How many passed, and which tasks have failed ones (how many each): '' where none printed
    any. For a report's cover: a grader sees there that a design departs from a rule or a limit
    before reading the task that says what that means.
    """
    total = sum(len(found) for found in by_task.values())
    failed = {task: sum(not c["passed"] for c in found) for task, found in by_task.items()}
    failed = {task: n for task, n in sorted(failed.items()) if n}
    if not total:
        return ""
    if not failed:
        return f"all {total} checks the notebooks print passed"
    return (f"{total - sum(failed.values())} of {total} checks the notebooks print passed; "
            "FAILED: " + ", ".join(f"task {task} ({n})" for task, n in failed.items())
            + ", each printed in its task with what it means")
