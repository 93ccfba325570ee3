"""Tables for notebooks: parameter tables generated from data/, and comparison tables.

Each table renders as HTML in JupyterLab and as aligned plain text elsewhere (and in nbval).
"""
from __future__ import annotations

import html

import numpy as np

from ..params import Parameters
from ..studies import results, sensitivity
from .answers import positional

__all__ = ["Table", "parameter_table", "key_table", "fmt", "as_given", "exactly",
           "pretty_unit", "estimates_table", "elasticity_table", "spread_table",
           "conclusions_table", "check_table", "Bullets"]


def fmt(value, digits=4) -> str:
    """A number with ``digits`` significant digits (lists element-wise).

    Magnitudes from 1e-4 to 1e7 are written out (``113660``, not ``1.1366e+05``), as the
    answers write them; others in scientific notation. A truth value as yes or no: a report
    reads "yes", not Python's ``True``.
    """
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v, digits) for v in value) + "]"
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (complex, np.complexfloating)):
        re_, im = float(value.real), float(value.imag)
        if im == 0.0:                                   # a real pole, written as one
            return _g(re_, digits)
        return f"{_g(re_, digits)} {'+' if im > 0 else '-'} {_g(abs(im), digits)}j"
    return _g(value, digits)


def _g(value, digits: int) -> str:
    """``value`` to ``digits`` significant digits, positional from 1e-4 to 1e7 (as answers)."""
    text = f"{value:.{digits}g}"
    if "e" in text and 1e-4 <= abs(float(value)) < 1e7:
        text = positional(value, digits)
    return text



def pretty_unit(unit: str) -> str:
    """``kg*m**2`` -> ``kg·m²``; a dimensionless ``1`` -> ``-``."""
    if unit.strip() in ("", "1"):
        return "-"
    for old, new in (("**2", "²"), ("**3", "³"), ("*", "·"), ("ohm", "Ω")):
        unit = unit.replace(old, new)
    return unit


class Table:
    """A small table with HTML and text forms, and optional numbered notes below it."""

    def __init__(self, headers, rows, title="", notes=()):
        self.headers = [str(h) for h in headers]
        self.rows = [[fmt(c) for c in row] for row in rows]
        self.title = title
        self.notes = list(notes)

    def _repr_html_(self):
        head = "".join(f"<th style='text-align:left'>{html.escape(h)}</th>" for h in self.headers)
        body = "".join("<tr>" + "".join(f"<td style='text-align:left'>{html.escape(c)}</td>"
                                        for c in row) + "</tr>" for row in self.rows)
        cap = f"<caption style='text-align:left'><b>{html.escape(self.title)}</b></caption>" \
            if self.title else ""
        notes = "".join(f"<li>{html.escape(n)}</li>" for n in self.notes)
        notes = f"<ol style='font-size:85%'>{notes}</ol>" if notes else ""
        return (f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
                f"{notes}")

    def __repr__(self):
        widths = [max(len(r[k]) for r in [self.headers] + self.rows)
                  for k in range(len(self.headers))]

        def line(cells):
            return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

        out = ([self.title] if self.title else []) + [line(self.headers),
                                                      line(["-" * w for w in widths])]
        notes = [f"[{k}] {n}" for k, n in enumerate(self.notes, 1)]
        return "\n".join(out + [line(r) for r in self.rows] + notes)


class Bullets:
    """Sentences shown as a bulleted list (HTML) and as one line each (text, for nbval).

    For generated prose, such as task 16's findings: read as text, not as a code-font block.
    """

    def __init__(self, lines):
        self.lines = [str(line) for line in lines]

    def _repr_html_(self) -> str:
        items = "".join(f"<li>{html.escape(line)}</li>" for line in self.lines)
        return f"<ul class='bullets'>{items}</ul>"

    def __repr__(self) -> str:
        return "\n".join(self.lines)


def exactly(value: float) -> str:
    """A value as it must be typed into the data file to equal it: every digit kept."""
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def as_given(value: float, unit: str) -> str:
    """A value of ``data/`` with the unit it is written in (none for a pure number).

    A whole pure number (a seed, a sample size) is printed with every digit: a reader who
    types the printed seed must get the same draws.
    """
    if unit.strip() in ("", "1"):
        return _pure(value)
    return f"{fmt(value)}{'' if unit == '°' else ' '}{unit}"       # 5°, as an angle is written


def _pure(value: float) -> str:
    """A pure number: a whole one with every digit, any other to :func:`fmt`'s digits."""
    whole = float(value).is_integer() and abs(value) < 1e15
    return exactly(value) if whole else fmt(value)


def parameter_table(P: Parameters, prefixes=("motor.",), keys=None,
                    title="Parameters (from data/)") -> Table:
    """A table of entries of ``data/``: symbol, value as given, SI value and source.

    The entries are those named in ``keys`` (in that order), or those whose key starts with one
    of ``prefixes``; each row gives the symbol, the value and unit as printed in the source, the
    SI value used, and the source. Assumptions and design choices carry their reasoning as
    numbered notes; a design choice changed since its reasoning was written (a tuner's Keep
    records ``reasoning_for``) is labelled so, its note naming the value that reasoning
    explains instead of quoting it.
    """
    if keys is not None:
        chosen = [P.entry(k) for k in keys]
    else:
        chosen = [e for e in P.entries if e.key.startswith(tuple(prefixes))]
    rows, notes = [], []
    for e in chosen:
        if e.kind == "design" and e.reasoning_is_stale:
            # the reasoning in the file explains the earlier value: not quoted for this one
            was, now = as_given(e.reasoning_for, e.unit), as_given(e.value, e.unit)
            notes.append(f"{e.key}: changed to {now} from {was}, the value its reasoning in "
                         f"{e.file} explains; the reasons for {now} are yet to be written there "
                         f"(then set its reasoning_for to {exactly(e.value)}).")
            source = f"changed design choice [{len(notes)}]"
        elif e.kind == "design":
            rests = P.reasoning_rests_on(e.key)
            notes.append(f"{e.key}: {e.reasoning}" + (
                " (Written when " + ", ".join(f"{d.key} was {as_given(d.reasoning_for, d.unit)}"
                                              for d in rests)
                + f"; this design changed {'them' if len(rests) > 1 else 'it'}, so these "
                "reasons may need rewriting too.)" if rests else ""))
            source = f"design choice [{len(notes)}]" + (", reasoned on a changed one"
                                                          if rests else "")
        elif e.is_assumption:
            notes.append(f"{e.key}: {e.reasoning}")
            source = f"estimate [{len(notes)}]"  # as the report's front marks it
        else:
            source = e.source
        printed = as_given(e.value, e.unit)
        si = f"{fmt(e.si_value)} {pretty_unit(e.si_unit)}" if pretty_unit(e.si_unit) != "-" \
            else _pure(e.si_value)
        rows.append([e.key, e.symbol, e.description, printed, si, source])
    return Table(["key", "symbol", "description", "value (as given)", "SI", "source"], rows,
                 title, notes)


def key_table(prefix: str, P: Parameters | None = None) -> Table:
    """The key results whose names start with ``prefix`` (e.g. 'task03'), as a notebook table."""
    # the studies that take seconds (task 13's Monte Carlo, task 16) only where their keys are
    # asked for
    studies = [t for t in results.STUDIES if t.startswith(prefix) or prefix.startswith(t)]
    data = results.compute(P, studies=studies, drivetrain=prefix >= "task06")["results"]

    def empty(v):     # as on the front page: "none", and why, without a unit
        return isinstance(v, (list, tuple)) and not v

    def show(k, v):   # round-off: 0 below the computation's tolerance, else a bound
        if empty(v):
            return results.key_info(k).none()
        if isinstance(v, float) and abs(v) < results.TOLERANCE.get(k, 0.0):
            return "0"
        if isinstance(v, (list, tuple)):                   # its values, not Python's list
            return ", ".join(fmt(x, 5) for x in v)
        tiny = isinstance(v, float) and 0 < abs(v) < results.TINY
        return f"< {results.TINY:g}" if tiny else fmt(v, 5)

    return Table(["key", "value", "unit"],
                 [[k, show(k, v), "" if empty(v) else results.unit_of(k)]
                  for k, v in data.items()
                  if k.startswith(prefix)], title=f"Key results: {prefix} (SI)")


# --- task 16 ----------------------------------------------------------------------------------

def estimates_table(P: Parameters, title="The estimates and their plausible ranges") -> Table:
    """Every input of the sensitivity study: value and range as given, kind, and why."""
    rows, notes = [], []
    for inp in sensitivity.inputs(P):
        e = P.entry(inp.key)
        if e.has_range:
            low, high, unit = e.low, e.high, e.unit
        else:                   # the design's friction: its range is the data's typical one
            low, high, unit = inp.low, inp.high, e.unit
        unit = "" if unit.strip() in ("", "1") else f" {unit}"
        notes.append(f"{inp.key}: {inp.reasoning}")
        rows.append([inp.key, inp.symbol, inp.kind, f"{fmt(e.value)}{unit}",
                     f"{fmt(low)} … {fmt(high)}{unit}", f"[{len(notes)}]"])
    return Table(["key", "symbol", "kind", "value", "plausible range", "why"], rows, title,
                 notes)


def _cell(value: float) -> str:
    if np.isnan(value):
        return "n/r"
    return "0" if abs(value) <= sensitivity.NEGLIGIBLE else fmt(value, 3)


def elasticity_table(oat, title="Elasticities: ln(y_high/y_low) / ln(x_high/x_low) of each "
                                "result y against each estimate x, across its range") -> Table:
    """Inputs (rows) x headline results (columns); 0 below the rounding level, n/r: not reached."""
    headers = ["estimate"] + [r.name for r in sensitivity.RESULTS]
    rows = [[inp.key] + [_cell(oat.elasticity(r.name, inp.key)) for r in sensitivity.RESULTS]
            for inp in oat.inputs]
    notes = [f"0: |elasticity| <= {sensitivity.NEGLIGIBLE:g}, the rounding level of the routes; "
             f"n/r: a run at an end of the range does not reach its target"]
    notes += [f"{r.name}: {r.label} [{r.unit}], task {r.task}" for r in sensitivity.RESULTS]
    return Table(headers, rows, title, notes)


def spread_table(study, title=None) -> Table:
    """Each headline result over the Monte Carlo draws: nominal, mean, 5-95 %, spread."""
    mc = study.mc
    rows = []
    for r in sensitivity.RESULTS:
        sp = mc.spread(r.name)
        y0 = study.oat.nominal.values[r.name][0]
        cov = sp["cov"]
        # a count (tightenings per charge) in whole ones, the nominal floored as task 12 does
        count = r.name.startswith("n_")
        rows.append([r.name, r.unit, _count(y0, np.floor) if count else _num(y0)]
                    + [_count(sp[k], np.round) if count else _num(sp[k])
                       for k in ("mean", "p05", "p95")]
                    + ["—" if np.isnan(cov) else "0" if cov < 1e-8 else fmt(100 * cov, 3),
                       fmt(sp["reached_pct"], 4)])
    return Table(["result", "unit", "nominal", "mean", "5 %", "95 %", "CoV [%]", "reached [%]"],
                 rows, title or f"Spread over {mc.samples} Monte Carlo draws (seed {mc.seed})",
                 ["CoV: standard deviation over |mean|; 0 below 1e-6 % (rounding), — without "
                  "draws. Statistics over the draws whose run reached its target."])


def _num(x: float) -> str:
    return "not reached" if np.isnan(x) else fmt(x)


def _count(x: float, to_whole) -> str:
    """A count in whole ones, by ``to_whole`` (``np.floor``: as a charge holds them)."""
    return "not reached" if np.isnan(x) else f"{to_whole(x):.0f}"


def conclusions_table(study, title=None) -> Table:
    """Each conclusion: at the nominal design, its share of the draws, where it flips."""
    rows = []
    for c in sensitivity.CONCLUSIONS:
        nominal = bool(study.oat.nominal.conclusions[c.name][0])
        flips = [f"{k} ({end})" for k in (i.key for i in study.oat.inputs)
                 for name, end, _ in study.oat.flips(k) if name == c.name]
        rows.append([c.name, "holds" if nominal else "fails", fmt(study.mc.held_pct(c.name), 4),
                     ", ".join(flips) or "—"])
    notes = [f"{c.name}: {c.label}" for c in sensitivity.CONCLUSIONS]
    return Table(["conclusion", "nominal design", "held in draws [%]",
                  "flips at an end of the range of"], rows,
                 title or f"The workbook's conclusions over {study.mc.samples} draws", notes)


#: Relative differences below this are shown as a bound in :func:`check_table`.
CHECK_TINY = 1e-9


def check_table(study, data: dict, title="The study's nominal design against the key results "
                                         "(the notebooks' own routes)") -> Table:
    """The study's nominal values next to the key-results table's (``results.compute``)."""
    rows = []
    for r in sensitivity.RESULTS:
        if not r.key:
            continue
        mine = study.oat.nominal.values[r.name][0]
        mine = np.floor(mine) if r.whole else mine
        theirs = data["results"].get(r.key)
        if theirs is None or not np.isfinite(mine):        # a stop the design does not reach
            diff = ("none: neither reached" if theirs is None and not np.isfinite(mine)
                    else "DIFFER: reached by one route only")
        else:
            rel = abs(mine - theirs) / abs(theirs) if theirs else (0.0 if mine == 0 else np.inf)
            diff = f"< {CHECK_TINY:g}" if rel < CHECK_TINY else f"{rel:.1e}"
        rows.append([r.name, r.key, fmt(mine, 8) if np.isfinite(mine) else "not reached",
                     "not reached" if theirs is None else fmt(theirs, 8), diff])
    notes = [f"{r.name}: rounded down here as in the key; the study keeps it exact"
             for r in sensitivity.RESULTS if r.whole]
    notes += [f"{r.name}: {r.remark}" for r in sensitivity.RESULTS if r.remark]
    notes.append(f"< {CHECK_TINY:g}: agreement at the level of the routes' tolerances (the "
                 f"exact digits there depend on the machine's arithmetic)")
    return Table(["result", "key", "this study", "key results", "relative difference"], rows,
                 title, notes)
