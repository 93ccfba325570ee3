"""Tables for notebooks: parameter tables generated from data/, and comparison tables.

Each table renders as HTML in JupyterLab and as aligned plain text elsewhere (and in nbval).
"""
from __future__ import annotations

import html

__all__ = ["Table", "parameter_table", "fmt"]


def fmt(value, digits=4) -> str:
    """A number with ``digits`` significant digits (lists element-wise)."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v, digits) for v in value) + "]"
    if isinstance(value, str):
        return value
    return f"{value:.{digits}g}"


class Table:
    """A small table with HTML and text forms."""

    def __init__(self, headers, rows, title=""):
        self.headers = [str(h) for h in headers]
        self.rows = [[fmt(c) for c in row] for row in rows]
        self.title = title

    def _repr_html_(self):
        head = "".join(f"<th style='text-align:left'>{html.escape(h)}</th>" for h in self.headers)
        body = "".join("<tr>" + "".join(f"<td style='text-align:left'>{html.escape(c)}</td>"
                                        for c in row) + "</tr>" for row in self.rows)
        cap = f"<caption style='text-align:left'><b>{html.escape(self.title)}</b></caption>" \
            if self.title else ""
        return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"

    def __repr__(self):
        widths = [max(len(r[k]) for r in [self.headers] + self.rows)
                  for k in range(len(self.headers))]
        line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()
        out = ([self.title] if self.title else []) + [line(self.headers),
                                                      line(["-" * w for w in widths])]
        return "\n".join(out + [line(r) for r in self.rows])


def parameter_table(P, prefixes=("motor.",), keys=None, title="Parameters (from data/)") -> Table:
    """The entries of ``data/`` whose key starts with one of ``prefixes`` (or the given keys):
    symbol, value and unit as printed in the source, the SI value used, and the source."""
    chosen = [e for e in P.entries if (keys is not None and e.key in keys) or
              (keys is None and e.key.startswith(tuple(prefixes)))]
    rows = []
    for e in chosen:
        source = e.source if not e.is_assumption else f"ASSUMPTION: {e.reasoning}"
        if e.kind == "design":
            source = f"design choice ({e.source}): {e.reasoning}"
        rows.append([e.key, e.symbol, e.description, f"{fmt(e.value)} {e.unit}",
                     f"{fmt(e.si_value)} {e.si_unit}", source])
    return Table(["key", "symbol", "description", "as printed", "SI", "source"], rows, title)
