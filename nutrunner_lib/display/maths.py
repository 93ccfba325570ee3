"""Sympy results shown as rendered mathematics, one block for several equations.

A tuple of sympy objects at the end of a cell shows as plain text in JupyterLab; a single object
renders as LaTeX. :class:`Equations` renders several at once, aligned at their equals signs, and
has a readable plain-text form (sympy's pretty printer) for nbval and text-only readers.
"""
from __future__ import annotations

import numpy as np
import sympy as sp
from sympy.printing.pretty.pretty_symbology import greek_unicode

__all__ = ["Equations", "equation", "plain", "numeric_matrix", "transfer_function"]

#: Significant digits of the numbers in :func:`numeric_matrix` and :func:`transfer_function`.
DIGITS = 4


def equation(name, expr) -> sp.Eq:
    """``name = expr`` as an unevaluated equation (``name`` a string or a sympy symbol)."""
    lhs = sp.Symbol(name) if isinstance(name, str) else name
    return sp.Eq(lhs, expr, evaluate=False)


def _number(value: float, digits: int):
    """A number as sympy shows it: an exact zero or integer as such, else ``digits`` digits."""
    value = float(f"{float(value):.{digits}g}")
    if value.is_integer() and abs(value) < 10 ** digits:
        return sp.Integer(int(value))
    return sp.Float(value, digits)


def numeric_matrix(name: str, values, digits: int = DIGITS) -> sp.Eq:
    """``name = [values]`` as mathematics, each entry to ``digits`` significant digits.

    For a printed matrix a reader can read (``1.318·10⁴``, not numpy's ``1.31818e+04``); a
    1-D ``values`` is a column.
    """
    array = np.asarray(values, dtype=float)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2 or not np.all(np.isfinite(array)):
        raise ValueError(f"numeric_matrix: {name} = {values!r}: expected a finite vector or "
                         f"matrix")
    return equation(name, sp.Matrix([[_number(v, digits) for v in row] for row in array]))


def transfer_function(name: str, G, digits: int = DIGITS, var: str = "s") -> sp.Eq:
    """``name(s) = num(s)/den(s)`` of a SISO python-control transfer function.

    Its coefficients to ``digits`` significant digits, as a reader reads them (python-control's
    own display leads with a ``<TransferFunction …>`` line).
    """
    if G.ninputs != 1 or G.noutputs != 1:
        raise ValueError(f"transfer_function: {name}: expected a SISO transfer function, got "
                         f"{G.noutputs} outputs and {G.ninputs} inputs")
    s = sp.Symbol(var)

    def poly(coefficients):
        c = np.atleast_1d(np.asarray(coefficients, dtype=float))
        n = len(c) - 1
        return sp.Add(*(_number(a, digits) * s ** (n - k) for k, a in enumerate(c) if a != 0))

    return equation(sp.Function(name)(s), sp.Mul(poly(G.num[0][0]),
                                                 sp.Pow(poly(G.den[0][0]), -1), evaluate=False))


def plain(expr) -> str:
    """A sympy expression or equation as compact one-line text, for an answer line.

    Functions of time print as their names (``i`` for ``i(t)``), first derivatives as
    ``di/dt``, Greek names as their letters (``dω/dt``, ``φ_1``), an equation as
    ``lhs = rhs``, a matrix row by row as MATLAB writes it (``[a, b; c, d]``, a column
    ``[a; b]``), not as Python's nested lists.
    """
    if isinstance(expr, sp.Equality):
        return f"{plain(expr.lhs)} = {plain(expr.rhs)}"
    if isinstance(expr, sp.MatrixBase):
        return "[" + "; ".join(", ".join(plain(v) for v in expr.row(k))
                               for k in range(expr.rows)) + "]"
    reps = {d: sp.Symbol(f"d{_greek(d.expr.func.__name__)}/dt")
            for d in expr.atoms(sp.Derivative)
            if isinstance(d.expr, sp.core.function.AppliedUndef) and d.derivative_count == 1}
    out = expr.subs(reps)
    out = out.subs({f: sp.Symbol(_greek(f.func.__name__))
                    for f in out.atoms(sp.core.function.AppliedUndef)})
    out = out.subs({x: sp.Symbol(_greek(x.name)) for x in out.free_symbols
                    if _greek(x.name) != x.name})
    return sp.sstr(out)


def _greek(name: str) -> str:
    """``omega`` as ω, ``phi_1`` as φ_1 (sympy's plain text keeps the names)."""
    head, sep, rest = name.partition("_")
    return greek_unicode.get(head, head) + sep + rest


#: Longest row of an equation, in characters of sympy's plain form (which is longer than what
#: is drawn): a long sum is continued on further rows, so that the rendered rows fit a page.
ROW_WIDTH = 80


def _term_groups(expr, first_width: int) -> list[list]:
    """The terms of a sum in rows of at most ``ROW_WIDTH`` characters (of their plain form)."""
    terms = expr.as_ordered_terms() if isinstance(expr, sp.Add) else [expr]
    groups, current, width = [], [], first_width
    for term in terms:
        w = len(sp.sstr(term)) + 3
        if current and width + w > ROW_WIDTH:
            groups.append(current)
            current, width = [], 8
        current.append(term)
        width += w
    groups.append(current)
    return groups


def _signed(group, first: bool) -> str:
    """LaTeX of a row of terms, each with its sign (the very first without a ``+``)."""
    text = ""
    for j, term in enumerate(group):
        negative = term.could_extract_minus_sign()
        body = sp.latex(-term if negative else term)
        if first and j == 0:
            text = f"-{body}" if negative else body
        else:
            text += f" {'-' if negative else '+'} {body}"
    return text


def _rows(item) -> list[str]:
    r"""The aligned LaTeX rows of one item: ``lhs &= ...`` then ``&\quad + ...`` rows.

    A long sum on the right is continued on further rows; a long sum on the left of a short
    right side (Newton's ``... = 0``) likewise, with ``= rhs`` at the end of its last row.
    """
    if not isinstance(item, sp.Equality):
        return [f"& {sp.latex(item)}"]
    lhs, rhs = item.lhs, item.rhs
    if len(sp.sstr(lhs)) > ROW_WIDTH and len(sp.sstr(rhs)) < 20:
        groups = _term_groups(lhs, 0)
        rows = [("& " if k == 0 else "&\\quad ") + _signed(g, k == 0)
                for k, g in enumerate(groups)]
        rows[-1] += f" = {sp.latex(rhs)}"
        return rows
    groups = _term_groups(rhs, len(sp.sstr(lhs)) + 3)
    return [f"{sp.latex(lhs)} &= {_signed(g, True)}" if k == 0 else
            f"&\\quad {_signed(g, False)}" for k, g in enumerate(groups)]


class Equations:
    """Several sympy equations or expressions, displayed as one aligned block.

    Parameters
    ----------
    *items : sympy.Eq or sympy.Basic
        The equations (aligned at ``=``) or expressions (shown as they are).
    """

    def __init__(self, *items):
        self.items = list(items)

    def _repr_latex_(self) -> str:
        rows = []
        for item in self.items:
            rows += _rows(item)
        return "$\\begin{aligned}" + " \\\\[4pt] ".join(rows) + "\\end{aligned}$"

    def __repr__(self) -> str:
        return "\n\n".join(sp.pretty(item, use_unicode=True, num_columns=100)
                           for item in self.items)
