"""Sympy results shown as rendered mathematics, one block for several equations.

A tuple of sympy objects at the end of a cell shows as plain text in JupyterLab; a single object
renders as LaTeX. :class:`Equations` renders several at once, aligned at their equals signs, and
has a readable plain-text form (sympy's pretty printer) for nbval and text-only readers.
"""
from __future__ import annotations

import sympy as sp

__all__ = ["Equations", "equation", "plain"]


def equation(name, expr) -> sp.Eq:
    """``name = expr`` as an unevaluated equation (``name`` a string or a sympy symbol)."""
    lhs = sp.Symbol(name) if isinstance(name, str) else name
    return sp.Eq(lhs, expr, evaluate=False)


def plain(expr) -> str:
    """A sympy expression or equation as compact one-line text, for an answer line.

    Functions of time print as their names (``i`` for ``i(t)``), first derivatives as
    ``di/dt``, an equation as ``lhs = rhs``.
    """
    if isinstance(expr, sp.Equality):
        return f"{plain(expr.lhs)} = {plain(expr.rhs)}"
    reps = {d: sp.Symbol(f"d{d.expr.func.__name__}/dt") for d in expr.atoms(sp.Derivative)
            if isinstance(d.expr, sp.core.function.AppliedUndef) and d.derivative_count == 1}
    out = expr.subs(reps)
    out = out.subs({f: sp.Symbol(f.func.__name__)
                    for f in out.atoms(sp.core.function.AppliedUndef)})
    return sp.sstr(out)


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
            if isinstance(item, sp.Equality):
                rows.append(f"{sp.latex(item.lhs)} &= {sp.latex(item.rhs)}")
            else:
                rows.append(f"& {sp.latex(item)}")
        return "$\\begin{aligned}" + " \\\\[4pt] ".join(rows) + "\\end{aligned}$"

    def __repr__(self) -> str:
        return "\n\n".join(sp.pretty(item, use_unicode=True, num_columns=100)
                           for item in self.items)
