"""The Answers section of a task notebook: one line per question, generated from the values.

Every task notebook opens with the task's questions (paraphrased, numbered, in a markdown cell
headed ``## Questions``) and ends its task part with ``## Answers``: a code cell that builds an
:class:`Answers` from the computed values. Each answer is one line — the value with its unit,
a one-sentence reason, and the key result it quotes (``task06.tau_mech``), so that

* the prose cannot drift from the numbers (nothing is typed: a student's design changes the
  answers with it);
* a test can compare each quoted value with the key results of
  :func:`nutrunner_lib.studies.results.compute` (``tests/test_answers.py``);
* the report's front matter can collect the answers of every task from the executed notebooks:
  :func:`collect` (from a notebook's JSON) or :func:`collect_files` (from files).

An answer's record, as :func:`collect` returns it (and as the notebook's output carries it under
the mimetype :data:`MIME`), is a dict with ``label`` (``"Q2"``, ``"hint (c)"``), ``question``
(what is answered, short), ``shown`` (the value as printed, with its unit), ``value_si`` (the
value in SI — a number, a list of numbers, or None where there is none, e.g. a target that is
not reached), ``unit`` and ``scale`` (``shown = value_si * scale`` in ``unit``), ``zero_below``
(magnitudes below it [SI] are shown as 0), ``key`` (the key result it quotes, or None),
``reason`` and ``line`` (the whole line as text).
"""
from __future__ import annotations

import html
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Answer", "Answers", "MIME", "UNIT_SCALE", "number", "poles", "all_real",
           "positional", "collect", "collect_files", "records", "readable", "SUPERSCRIPT"]

#: The mimetype under which an Answers output carries its records (for tests and the report).
MIME = "application/vnd.nutrunner.answers+json"

#: Display unit -> factor from the SI value (``shown = value_si * factor``).
UNIT_SCALE = {"ms": 1e3, "µs": 1e6, "°": 180.0 / math.pi, "mrad": 1e3, "kN": 1e-3,
              "MPa": 1e-6, "mm": 1e3, "kJ": 1e-3, "mN·m": 1e3, "mA": 1e3,
              "rpm": 60.0 / (2.0 * math.pi), "kHz": 1e-3}


def number(value: float, digits: int = 4) -> str:
    """A number as the answers print it: ``digits`` significant digits, no exponent if avoidable.

    Whole numbers print whole (``10367``), magnitudes from 1e-4 to 1e7 in positional notation
    (``0.003751``, ``113700``), others in scientific notation (``2.818e+09``).
    """
    v = float(value)
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    if v == round(v) and abs(v) < 1e7:
        return str(int(round(v)))
    if 1e-4 <= abs(v) < 1e7:
        return positional(v, digits)
    return f"{v:.{digits - 1}e}"


def poles(values, digits: int = 4) -> str:
    """Poles as the notebooks print them, each part by :func:`number`.

    Real ones in ascending order (``-14330, -9403``), a complex pair once (``-9887 ± 4875j``).
    A pole whose imaginary part is within rounding (1e-9) of its magnitude counts as real; a
    complex pair is never shown by its real parts alone (which would read as a double pole).
    """
    p = np.asarray(values, complex).ravel()
    real = _real(p)
    shown = [number(v, digits) for v in np.sort(p[real].real)]
    shown += [f"{number(v.real, digits)} ± {number(v.imag, digits)}j"
              for v in sorted(p[~real & (p.imag > 0)], key=lambda v: (v.real, v.imag))]
    return ", ".join(shown)


def _real(p: np.ndarray) -> np.ndarray:
    """Per value, whether its imaginary part is within rounding (1e-9) of its magnitude."""
    return np.abs(p.imag) <= 1e-9 * np.abs(p)


def all_real(values) -> bool:
    """Whether every pole is real (as :func:`poles` judges it)."""
    return bool(np.all(_real(np.asarray(values, complex).ravel())))


def positional(value: float, digits: int) -> str:
    """``value`` to ``digits`` significant digits, written out (``113660``, ``0.003751``)."""
    return np.format_float_positional(float(value), precision=digits, unique=False,
                                      fractional=False, trim="-")


#: Digits and the minus sign as superscripts (s² for s**2, 10⁻⁶).
SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_POWER = re.compile(r"\*\*(\d+)")
#: A letter (a dotted one: φ̇) and its subscript, which may end in a decimal (R_p0.2).
_SUBSCRIPT = re.compile(r"(?<![\w.])([A-Za-zΑ-Ωα-ω]\u0307?)_([A-Za-z0-9]+(?:\.\d+)?)\b")
_LEADING_LIST = re.compile(r"^\[([^\[\]]*)\](?=\s|$)")


def readable(text: str, value: bool = True) -> str:
    """An answer's value as a reader writes it, as HTML (task pages and the front page).

    A sympy-style expression's ``s**2`` as s², its ``*`` as ·, ``k_M`` as k with a subscript
    M (``φ̇_1`` and ``R_p0.2`` too; a key such as ``task12.E_tightening`` stays as it is), a
    leading list without its brackets (``[-12960, -223.3] 1/s`` -> ``-12960, -223.3 1/s``).
    Questions and reasons are written the same way (``k_d with …``), with ``value=False``:
    their leading brackets are kept.
    """
    out = html.escape(_LEADING_LIST.sub(r"\1", text) if value else text, quote=False)
    out = _POWER.sub(lambda m: m.group(1).translate(SUPERSCRIPT), out).replace("*", "·")
    return _SUBSCRIPT.sub(r"\1<sub>\2</sub>", out)


def _round_si(v):
    """The SI value as the record stores it: 10 significant digits (stable across runs)."""
    if v is None or isinstance(v, str):
        return v
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_round_si(x) for x in v]
    return float(f"{float(v):.10g}")


@dataclass(frozen=True)
class Answer:
    """One answer: a computed value with its unit, why it is so, and the key result it quotes.

    Parameters
    ----------
    label : str
        The question it answers, as numbered in the Questions section (``"Q2"``, ``"hint (c)"``).
    question : str
        What is answered, in a few words.
    value : float, list of float, str or None
        The value in SI units (a list for list-valued keys); a text answer where the answer is
        not a number; None where there is no value (``missing`` says why).
    unit : str
        The display unit (``"ms"``, ``"°"``, ``"N·m"``); SI values are scaled to it by
        :data:`UNIT_SCALE` unless ``scale`` is given.
    reason : str
        One sentence: why the value is what it is.
    key : str, optional
        The key result the value quotes (``"task06.tau_mech"``).
    scale : float, optional
        Factor from the SI value to the displayed one.
    zero_below : float
        Magnitudes [SI] below this are the computation's round-off: shown as 0.
    digits : int
        Significant digits shown.
    missing : str
        What to show where ``value`` is None (e.g. ``"not reached"``).
    """

    label: str
    question: str
    value: object
    unit: str = ""
    reason: str = ""
    key: str | None = None
    scale: float | None = None
    zero_below: float = 0.0
    digits: int = 4
    missing: str = "none"

    @property
    def factor(self) -> float:
        """Factor from the SI value to the displayed one."""
        return self.scale if self.scale is not None else UNIT_SCALE.get(self.unit, 1.0)

    def _one(self, v) -> str:
        v = float(v)
        return number(0.0 if abs(v) < self.zero_below else v * self.factor, self.digits)

    @property
    def shown(self) -> str:
        """The value as printed, with its unit."""
        v = self.value
        if v is None:
            return self.missing
        if isinstance(v, str):
            return v
        if isinstance(v, (list, tuple, np.ndarray)):
            # a list as a reader writes it: its values and their unit, no Python brackets
            text = ", ".join(self._one(x) for x in v) if len(v) else "none"
        else:
            text = self._one(v)
        sep = "" if self.unit == "°" else " "          # 5°, but 5 % as 5 V (SI)
        return f"{text}{sep}{self.unit}".strip() if self.unit else text

    @property
    def line(self) -> str:
        """The answer as one line of text."""
        key = f" [{self.key}]" if self.key else ""
        reason = f" — {self.reason}" if self.reason else ""
        return f"{self.label}. {self.question}: {self.shown}{reason}{key}"

    def record(self) -> dict:
        """The answer as a plain dict (see the module's docstring)."""
        return {"label": self.label, "question": self.question, "shown": self.shown,
                "value_si": _round_si(self.value), "unit": self.unit,
                "scale": self.factor, "zero_below": self.zero_below, "key": self.key,
                "reason": self.reason, "line": self.line}


class Answers:
    """The answers of one task notebook, shown as a numbered list.

    Parameters
    ----------
    task : int
        The task number.
    title : str, optional
        A caption (default ``"Task N: answers"``).
    """

    def __init__(self, task: int, title: str | None = None):
        self.task = int(task)
        self.title = title or f"Task {self.task}: answers"
        self.items: list[Answer] = []

    def add(self, label: str, question: str, value, unit: str = "", reason: str = "",
            key: str | None = None, **kwargs) -> Answer:
        """Add an answer (arguments as :class:`Answer`); returns it."""
        answer = Answer(label, question, value, unit, reason, key, **kwargs)
        self.items.append(answer)
        return answer

    def records(self) -> list[dict]:
        """The answers as plain dicts."""
        return [a.record() for a in self.items]

    def __repr__(self) -> str:
        return "\n".join([self.title] + [a.line for a in self.items])

    def _repr_html_(self) -> str:
        rows = []
        for a in self.items:
            key = f" <code>{html.escape(a.key)}</code>" if a.key else ""
            reason = f" — {readable(a.reason, value=False)}" if a.reason else ""
            rows.append(f"<li><b>{html.escape(a.label)}. {readable(a.question, value=False)}:</b> "
                        f"{readable(a.shown)}{reason}{key}</li>")
        return (f"<div class='nutrunner-answers'><p><b>{html.escape(self.title)}</b></p>"
                f"<ul style='list-style:none;padding-left:0'>{''.join(rows)}</ul></div>")

    def _repr_mimebundle_(self, include=None, exclude=None):
        data = {"task": self.task, "title": self.title, "answers": self.records()}
        return {"text/plain": repr(self), "text/html": self._repr_html_(),
                MIME: json.loads(json.dumps(data))}


def collect(nb) -> dict:
    """The answers a notebook's outputs carry: ``{"task": n, "title": ..., "answers": [...]}``.

    ``nb`` is a notebook as read by ``nbformat`` or by ``json.load`` (a dict). An executed
    task notebook has one Answers output; where there are several (or none), their answers are
    joined (or the list is empty, with ``task`` None).
    """
    out = {"task": None, "title": None, "answers": []}
    for data in records(nb, MIME):
        out["task"] = out["task"] if out["task"] is not None else data["task"]
        out["title"] = out["title"] or data["title"]
        out["answers"].extend(data["answers"])
    return out


def records(nb, mime: str) -> list[dict]:
    """The records a notebook's code outputs carry under ``mime``, in order (decoded).

    ``nb`` as read by ``nbformat`` or by ``json.load``; a record saved as a JSON string is
    read as JSON. The answers (:data:`MIME`) and the checks' records are collected by it.
    """
    found = []
    for cell in nb["cells"]:
        if cell.get("cell_type") != "code":
            continue
        for output in cell.get("outputs", []):
            data = output.get("data", {}).get(mime)
            if data is not None:
                found.append(json.loads(data) if isinstance(data, str) else data)
    return found


def collect_files(paths) -> list[dict]:
    """:func:`collect` for each notebook file in ``paths`` (read as JSON), with its ``path``.

    For the report's front matter: ``collect_files(sorted(folder.glob("task*.ipynb")))`` gives
    the answers task by task, from the executed notebooks.
    """
    found = []
    for path in paths:
        with open(path, encoding="utf-8") as f:
            rec = collect(json.load(f))
        rec["path"] = str(Path(path))
        found.append(rec)
    return found
