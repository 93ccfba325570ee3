"""Symbolic derivations with sympy — the independent check of the numeric models.

The numeric matrices in :mod:`nutrunner_lib.motor` are written by hand; here the same models are
derived from the physical laws (Kirchhoff's voltage law and Newton's second law) and made
numeric by substitution, so tests can compare the two.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import sympy as sp

__all__ = ["MotorSymbols", "SYMBOLS", "motor_equations", "motor_state_space",
           "motor_transfer_function", "transfer_function_from_state_space",
           "reduced_motor_equation", "reduced_motor_transfer_function", "motor_poles",
           "numeric", "to_control_tf"]


@dataclass(frozen=True)
class MotorSymbols:
    """The symbols of the motor model (names match :class:`~nutrunner_lib.motor.MotorParams`)."""

    R: sp.Symbol
    L: sp.Symbol
    k_M: sp.Symbol
    k_E: sp.Symbol
    J: sp.Symbol
    b: sp.Symbol
    t: sp.Symbol
    s: sp.Symbol
    T_load: sp.Symbol


SYMBOLS = MotorSymbols(*sp.symbols("R L k_M k_E J b", positive=True), sp.Symbol("t", real=True),
                       sp.Symbol("s"), sp.Symbol("T_load", real=True))
_i = sp.Function("i")
_omega = sp.Function("omega")
_u = sp.Function("u")


def motor_equations():
    """The motor's differential equations, derived from the physical laws.

    Returns
    -------
    (sympy.Eq, sympy.Eq)
        Kirchhoff's voltage law around the winding (applied voltage = resistive drop + inductive
        drop + back-EMF) and Newton's second law for the rotor (inertia × acceleration = motor
        torque − viscous friction − load torque).
    """
    S = SYMBOLS
    i, omega, u = _i(S.t), _omega(S.t), _u(S.t)
    kvl = sp.Eq(u, S.R * i + S.L * i.diff(S.t) + S.k_E * omega)
    newton = sp.Eq(S.J * omega.diff(S.t), S.k_M * i - S.b * omega - S.T_load)
    return kvl, newton


def motor_state_space():
    """``A, B, C, D`` derived from :func:`motor_equations`; states (i, omega), input u,
    outputs (i, alpha, omega)."""
    S = SYMBOLS
    i, omega, u = _i(S.t), _omega(S.t), _u(S.t)
    xi, xw, uu = sp.symbols("x_i x_omega u_in")
    kvl, newton = motor_equations()
    derivs = sp.solve([kvl, newton], [i.diff(S.t), omega.diff(S.t)], dict=True)[0]
    f = sp.Matrix([derivs[i.diff(S.t)], derivs[omega.diff(S.t)]]).subs(
        {i: xi, omega: xw, u: uu, S.T_load: 0})
    x = sp.Matrix([xi, xw])
    A = f.jacobian(x)
    B = f.jacobian([uu])
    outputs = sp.Matrix([xi, f[1], xw])             # i, alpha = domega/dt, omega
    C = outputs.jacobian(x)
    D = outputs.jacobian([uu])
    return sp.simplify(A), sp.simplify(B), sp.simplify(C), sp.simplify(D)


def transfer_function_from_state_space(A, B, C, D):
    """``C (sI - A)^-1 B + D`` simplified (a matrix of transfer functions)."""
    s = SYMBOLS.s
    n = A.shape[0]
    return sp.simplify(C * (s * sp.eye(n) - A).inv() * B + D)


def motor_transfer_function():
    """``Omega(s)/U(s)`` by Laplace-transforming the equations (zero initial conditions) and
    solving the algebraic system — a route independent of the state space."""
    S = SYMBOLS
    I, W, U = sp.symbols("I Omega U")
    kvl = sp.Eq(U, S.R * I + S.L * S.s * I + S.k_E * W)
    newton = sp.Eq(S.J * S.s * W, S.k_M * I - S.b * W)
    sol = sp.solve([kvl, newton], [I, W], dict=True)[0]
    return sp.factor(sp.simplify(sol[W] / U))


def motor_poles():
    """The poles of the full model: roots of ``(L s + R)(J s + b) + k_E k_M``."""
    S = SYMBOLS
    den = sp.denom(sp.together(motor_transfer_function()))
    return sp.solve(sp.Eq(den, 0), S.s)


def reduced_motor_equation():
    """The reduced model (L = 0): the winding equation becomes algebraic, ``i = (u - k_E ω)/R``,
    and is substituted into Newton's law. Returns ``(i_expr, Eq for domega/dt)``."""
    S = SYMBOLS
    i, omega, u = _i(S.t), _omega(S.t), _u(S.t)
    kvl, newton = motor_equations()
    algebraic = kvl.subs(S.L, 0)
    i_expr = sp.solve(algebraic, i)[0]
    reduced = sp.Eq(omega.diff(S.t), sp.solve(newton.subs(i, i_expr), omega.diff(S.t))[0])
    return i_expr, reduced


def reduced_motor_transfer_function():
    """``Omega(s)/U(s)`` of the reduced model: the full one with L = 0."""
    return sp.factor(sp.simplify(motor_transfer_function().subs(SYMBOLS.L, 0)))


def numeric(expr, params):
    """Substitute a parameter dataclass (fields named like :class:`MotorSymbols`) into ``expr``."""
    values = {getattr(SYMBOLS, f.name): getattr(params, f.name) for f in fields(params)
              if hasattr(SYMBOLS, f.name)}
    out = expr.subs(values)
    if isinstance(out, sp.MatrixBase):
        return np.array(out.evalf(), dtype=float)
    return out


def to_control_tf(expr, params, inputs="u", outputs="omega"):
    """A numeric python-control transfer function from a symbolic one in ``s``."""
    import control as ct

    num, den = sp.fraction(sp.together(numeric(expr, params)))
    s = SYMBOLS.s
    num_c = [float(c) for c in sp.Poly(sp.expand(num), s).all_coeffs()]
    den_c = [float(c) for c in sp.Poly(sp.expand(den), s).all_coeffs()]
    return ct.tf(num_c, den_c, inputs=inputs, outputs=outputs)
