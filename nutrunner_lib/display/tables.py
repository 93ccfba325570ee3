"""Tables for notebooks: parameter tables generated from data/, and comparison tables.

Each table renders as HTML in JupyterLab and as aligned plain text elsewhere (and in nbval).
"""
from __future__ import annotations

import html

from ..params import Parameters
from ..studies import results

__all__ = ["Table", "parameter_table", "key_table", "fmt", "pretty_unit"]


def fmt(value, digits=4) -> str:
    """A number with ``digits`` significant digits (lists element-wise)."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v, digits) for v in value) + "]"
    if isinstance(value, str):
        return value
    return f"{value:.{digits}g}"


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


def parameter_table(P: Parameters, prefixes=("motor.",), keys=None,
                    title="Parameters (from data/)") -> Table:
    """A table of entries of ``data/``: symbol, value as given, SI value and source.

    The entries are those named in ``keys`` (in that order), or those whose key starts with one
    of ``prefixes``; each row gives the symbol, the value and unit as printed in the source, the
    SI value used, and the source. Assumptions and design choices carry their reasoning as
    numbered notes.
    """
    if keys is not None:
        chosen = [P.entry(k) for k in keys]
    else:
        chosen = [e for e in P.entries if e.key.startswith(tuple(prefixes))]
    rows, notes = [], []
    for e in chosen:
        if e.kind == "design":
            notes.append(f"{e.key}: {e.reasoning}")
            source = f"design choice [{len(notes)}]"
        elif e.is_assumption:
            notes.append(f"{e.key}: {e.reasoning}")
            source = f"ASSUMPTION [{len(notes)}]"
        else:
            source = e.source
        printed = f"{fmt(e.value)} {e.unit}" if e.unit.strip() not in ("", "1") else fmt(e.value)
        si = f"{fmt(e.si_value)} {pretty_unit(e.si_unit)}" if pretty_unit(e.si_unit) != "-" \
            else fmt(e.si_value)
        rows.append([e.key, e.symbol, e.description, printed, si, source])
    return Table(["key", "symbol", "description", "value (as given)", "SI", "source"], rows,
                 title, notes)


def key_table(prefix: str, P: Parameters | None = None) -> Table:
    """The key results whose names start with ``prefix`` (e.g. 'task03'), as a notebook table."""
    # the task 13 Monte Carlo (seconds) only where its keys are asked for
    data = results.compute(P, studies=prefix >= "task13",
                           drivetrain=prefix >= "task06")["results"]

    def show(k, v):   # round-off: 0 below the computation's tolerance, else a bound
        if isinstance(v, float) and abs(v) < results.TOLERANCE.get(k, 0.0):
            return "0"
        tiny = isinstance(v, float) and 0 < abs(v) < results.TINY
        return f"< {results.TINY:g}" if tiny else fmt(v, 5)

    return Table(["key", "value", "unit"],
                 [[k, show(k, v), results.UNITS.get(k, "")] for k, v in data.items()
                  if k.startswith(prefix)], title=f"Key results: {prefix} (SI)")
