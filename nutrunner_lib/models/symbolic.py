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
           "numeric", "to_control_tf", "DT", "drivetrain_lagrange", "drivetrain_numeric",
           "drivetrain_energies", "drivetrain_state_space", "lagrange_matrices", "HOLD",
           "hold_energies", "hold_lagrange", "hold_numeric", "drivetrain_newton",
           "hold_newton", "hold_lagrange_equations", "newton_minus_lagrange", "BOLT",
           "bolt_torque_on_nut"]


@dataclass(frozen=True)
class MotorSymbols:
    """The symbols of the motor model.

    Their names match the fields of :class:`~nutrunner_lib.models.motor.MotorParams`.
    """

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
    """``A, B, C, D`` derived from :func:`motor_equations`.

    States (i, omega), input u, outputs (i, alpha, omega).
    """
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
    """``Omega(s)/U(s)`` by Laplace-transforming the equations (zero initial conditions).

    The algebraic system in ``s`` is then solved — a route independent of the state space.
    """
    S = SYMBOLS
    I_s, W, U = sp.symbols("I Omega U")       # the Laplace transforms of i, omega, u
    kvl = sp.Eq(U, S.R * I_s + S.L * S.s * I_s + S.k_E * W)
    newton = sp.Eq(S.J * S.s * W, S.k_M * I_s - S.b * W)
    sol = sp.solve([kvl, newton], [I_s, W], dict=True)[0]
    return sp.factor(sp.simplify(sol[W] / U))


def motor_poles():
    """The poles of the full model: roots of ``(L s + R)(J s + b) + k_E k_M``."""
    S = SYMBOLS
    den = sp.denom(sp.together(motor_transfer_function()))
    return sp.solve(sp.Eq(den, 0), S.s)


def reduced_motor_equation():
    """The reduced model (L = 0): ``(i_expr, Eq for domega/dt)``.

    The winding equation becomes algebraic, ``i = (u - k_E ω)/R``, and is substituted into
    Newton's law.
    """
    S = SYMBOLS
    i, omega = _i(S.t), _omega(S.t)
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


# --- The drive train (task 6/8): Lagrange's equations --------------------------------------------

@dataclass(frozen=True)
class DrivetrainSymbols:
    """Symbols of the 4th-order drive-train model."""

    J_1: sp.Symbol
    J_2: sp.Symbol
    k_t: sp.Symbol
    d_t: sp.Symbol
    d_j: sp.Symbol
    n: sp.Symbol
    k_nut: sp.Symbol
    d_m: sp.Symbol      # motor damping seen on phi_1: b + k_M k_E / R
    g_u: sp.Symbol      # motor torque per volt: k_M / R


DT = DrivetrainSymbols(*sp.symbols("J_1 J_2 k_t d_t d_j n", positive=True),
                       sp.Symbol("k_nut", nonnegative=True), *sp.symbols("d_m g_u", positive=True))


def drivetrain_lagrange():
    """M, D, K, B of the drive train from energies (Lagrange with Rayleigh dissipation).

    Kinetic energy ``T = J_1 phi_1'^2/2 + J_2 phi_2'^2/2``; potential energy of the transmission
    spring on the load-side twist and of the bolt, ``V = k_t (phi_1/n - phi_2)^2/2 +
    k_nut phi_2^2/2``; Rayleigh function ``F = d_m phi_1'^2/2 + d_t (phi_1'/n - phi_2')^2/2 +
    d_j phi_2'^2/2``; generalised force of the motor ``Q_1 = g_u u``. Returns the matrices of
    ``M q'' + D q' + K q = B u`` and the two equations.
    """
    t = SYMBOLS.t
    u = sp.Symbol("u")
    p1, p2 = sp.Function("phi_1")(t), sp.Function("phi_2")(t)
    q = [p1, p2]
    T = DT.J_1 * p1.diff(t) ** 2 / 2 + DT.J_2 * p2.diff(t) ** 2 / 2
    V = DT.k_t * (p1 / DT.n - p2) ** 2 / 2 + DT.k_nut * p2 ** 2 / 2
    F = (DT.d_m * p1.diff(t) ** 2 / 2 + DT.d_t * (p1.diff(t) / DT.n - p2.diff(t)) ** 2 / 2
         + DT.d_j * p2.diff(t) ** 2 / 2)
    Q = [DT.g_u * u, 0]
    L = T - V
    eqs = [sp.expand(sp.diff(L.diff(qk.diff(t)), t) - L.diff(qk) + F.diff(qk.diff(t)) - Qk)
           for qk, Qk in zip(q, Q, strict=True)]
    acc = [qk.diff(t, 2) for qk in q]
    vel = [qk.diff(t) for qk in q]
    Msym = sp.Matrix([[e.coeff(a) for a in acc] for e in eqs])
    Dsym = sp.Matrix([[e.coeff(v) for v in vel] for e in eqs])
    rest = [sp.expand(e - sum(Msym[k, j] * acc[j] + Dsym[k, j] * vel[j] for j in range(2)))
            for k, e in enumerate(eqs)]
    Ksym = sp.Matrix([[r.coeff(qk) for qk in q] for r in rest])
    Bsym = sp.Matrix([[-sp.expand(r - sum(Ksym[k, j] * q[j] for j in range(2))).coeff(u)]
                      for k, r in enumerate(rest)])
    equations = [sp.Eq(sum(Msym[k, j] * acc[j] + Dsym[k, j] * vel[j] + Ksym[k, j] * q[j]
                           for j in range(2)), Bsym[k] * u) for k in range(2)]
    return Msym, Dsym, Ksym, Bsym, equations


def drivetrain_energies():
    """The kinetic energy, potential energy and Rayleigh function of the drive train.

    They are those :func:`drivetrain_lagrange` uses (returned for display).
    """
    t = SYMBOLS.t
    p1, p2 = sp.Function("phi_1")(t), sp.Function("phi_2")(t)
    T = DT.J_1 * p1.diff(t) ** 2 / 2 + DT.J_2 * p2.diff(t) ** 2 / 2
    V = DT.k_t * (p1 / DT.n - p2) ** 2 / 2 + DT.k_nut * p2 ** 2 / 2
    F = (DT.d_m * p1.diff(t) ** 2 / 2 + DT.d_t * (p1.diff(t) / DT.n - p2.diff(t)) ** 2 / 2
         + DT.d_j * p2.diff(t) ** 2 / 2)
    return T, V, F


def drivetrain_newton():
    """The drive train's equations of motion by Newton: one free body per inertia.

    The transmission torque on the load side, ``T_L = k_t (phi_1/n - phi_2) + d_t (phi_1'/n -
    phi_2')`` (spring and damper on the load-side twist), drives the load and, through the
    gear, brakes the motor with ``T_L/n``. The motor side: ``J_1 phi_1'' = g_u u - d_m phi_1' -
    T_L/n`` (motor torque per volt, its own damping — friction and back-EMF — and the gear's
    reaction). The load side: ``J_2 phi_2'' = T_L - d_j phi_2' - k_nut phi_2`` (the nut damper
    and the bolt, zero in the rundown). Returns the two equations, written as ``inertia ×
    acceleration = sum of torques``, and ``T_L``.
    """
    t = SYMBOLS.t
    u = sp.Symbol("u")
    p1, p2 = sp.Function("phi_1")(t), sp.Function("phi_2")(t)
    T_L = DT.k_t * (p1 / DT.n - p2) + DT.d_t * (p1.diff(t) / DT.n - p2.diff(t))
    motor_side = sp.Eq(DT.J_1 * p1.diff(t, 2), DT.g_u * u - DT.d_m * p1.diff(t) - T_L / DT.n)
    load_side = sp.Eq(DT.J_2 * p2.diff(t, 2), T_L - DT.d_j * p2.diff(t) - DT.k_nut * p2)
    return [motor_side, load_side], T_L


def newton_minus_lagrange(newton, lagrange):
    """Row by row, Newton's equation minus Lagrange's, simplified: zeros where they agree.

    Both are brought to the form ``lhs - rhs = 0`` with the accelerations on the left, so two
    derivations of the same model give a list of zeros.
    """
    return [sp.simplify((a.lhs - a.rhs) - (b.lhs - b.rhs))
            for a, b in zip(newton, lagrange, strict=True)]


#: Symbols of the bolt seen from the nut: axial stiffness and pitch.
BOLT = sp.symbols("k_ax P", positive=True)


def bolt_torque_on_nut():
    """The bolt's torque on the nut by Newton, and the rotational stiffness it implies.

    A nut angle ``phi`` stretches the bolt by ``x = P phi/(2 pi)``; the bolt force ``k_ax x``
    acts on the thread, whose lead turns it into the torque ``k_ax x P/(2 pi)`` against the
    nut's rotation. Returns ``(torque, k_rot)`` with ``k_rot = k_ax (P/2 pi)^2``.
    """
    k_ax, pitch = BOLT
    phi = sp.Symbol("varphi_2")
    torque = k_ax * (pitch * phi / (2 * sp.pi)) * pitch / (2 * sp.pi)
    return torque, sp.simplify(torque / phi)


def drivetrain_state_space():
    """Symbolic ``A, B`` of ``x' = A x + B u``, and the output rows of twist and sensed torque.

    The state is ``x = (phi_1, phi_2, phi_1', phi_2')``; the output rows ``C`` give the
    load-side twist and the sensed torque.
    """
    M, D, K, B, _ = drivetrain_lagrange()
    Minv = M.inv()
    A = sp.BlockMatrix([[sp.zeros(2), sp.eye(2)], [-Minv * K, -Minv * D]]).as_explicit()
    Bx = sp.Matrix.vstack(sp.zeros(2, 1), Minv * B)
    C = sp.Matrix([[1 / DT.n, -1, 0, 0], [DT.k_t / DT.n, -DT.k_t, DT.d_t / DT.n, -DT.d_t]])
    return sp.simplify(A), sp.simplify(Bx), C


def drivetrain_numeric(expr, motor, dt, k_nut=0.0):
    """Substitute motor and drive-train parameters into a drive-train expression."""
    values = {DT.J_1: dt.J_1, DT.J_2: dt.J_2, DT.k_t: dt.k_t, DT.d_t: dt.d_t, DT.d_j: dt.d_j,
              DT.n: dt.n, DT.k_nut: k_nut, DT.d_m: motor.b + motor.k_M * motor.k_E / motor.R,
              DT.g_u: motor.k_M / motor.R}
    return np.array(expr.subs(values).evalf(), dtype=float)


# --- The tool held by the operator (task 11): 6th order -----------------------------------------

def lagrange_matrices(q, T, V, F, Q, u):
    """``M, D, K, B`` of a linear model from its energies by Lagrange's equations."""
    t = SYMBOLS.t
    eqs = [sp.expand(sp.diff(T.diff(qk.diff(t)), t) - (T - V).diff(qk) + F.diff(qk.diff(t))
                     - Qk) for qk, Qk in zip(q, Q, strict=True)]
    acc = [qk.diff(t, 2) for qk in q]
    vel = [qk.diff(t) for qk in q]
    n = len(q)
    M = sp.Matrix([[e.coeff(a) for a in acc] for e in eqs])
    D = sp.Matrix([[e.coeff(v) for v in vel] for e in eqs])
    rest = [sp.expand(e - sum(M[k, j] * acc[j] + D[k, j] * vel[j] for j in range(n)))
            for k, e in enumerate(eqs)]
    K = sp.Matrix([[r.coeff(qk) for qk in q] for r in rest])
    B = sp.Matrix([[-sp.expand(r - sum(K[k, j] * q[j] for j in range(n))).coeff(u)]
                   for k, r in enumerate(rest)])
    return M, D, K, B


#: The held tool about the nut axis: inertia with the operator's mass, the operator's stiffness
#: and damping as rotational ones (k_o r², c_o r²).
HOLD = sp.symbols("J_θ k_θ d_θ", positive=True)


def hold_energies():
    """Energies of the 6th-order model, ``q = (theta, phi_m, phi_n)``.

    Kinetic: the tool with the operator's mass (``J_θ``), the rotor relative to the tool
    (its axis is orthogonal to theta), the load side absolute. Potential: the operator's spring
    on theta, the transmission spring on the twist ``theta + phi_m/n - phi_n``, the bolt on
    phi_n. Rayleigh: the operator's damper, the motor's damping on phi_m', the transmission damper
    on the twist rate, the nut damper.
    """
    t = SYMBOLS.t
    J, k_o, d_o = HOLD
    th, pm, pn = (sp.Function(f)(t) for f in ("theta", "phi_m", "phi_n"))
    tw = th + pm / DT.n - pn
    T = J * th.diff(t) ** 2 / 2 + DT.J_1 * pm.diff(t) ** 2 / 2 + DT.J_2 * pn.diff(t) ** 2 / 2
    V = k_o * th ** 2 / 2 + DT.k_t * tw ** 2 / 2 + DT.k_nut * pn ** 2 / 2
    F = (d_o * th.diff(t) ** 2 / 2 + DT.d_m * pm.diff(t) ** 2 / 2
         + DT.d_t * tw.diff(t) ** 2 / 2 + DT.d_j * pn.diff(t) ** 2 / 2)
    return (th, pm, pn), T, V, F


def hold_lagrange():
    """``M, D, K, B`` of the 6th-order model; the motor torque ``g_u u`` acts on phi_m only."""
    q, T, V, F = hold_energies()
    u = sp.Symbol("u")
    return lagrange_matrices(list(q), T, V, F, [0, DT.g_u * u, 0], u)


def hold_numeric(expr, motor, dt, hold, k_nut=0.0):
    """Substitute parameters into a 6th-order expression."""
    J, k_o, d_o = HOLD
    return drivetrain_numeric(expr.subs({J: hold.J, k_o: hold.k, d_o: hold.d}), motor, dt, k_nut)


def hold_newton():
    """The 6th-order model by Newton: free bodies of the tool, the rotor and the load side.

    The transmission torque ``T_L = k_t tw + d_t tw'`` on the twist ``tw = theta + phi_m/n -
    phi_n`` drives the nut, brakes the rotor through the gear (``T_L/n``, the rotor turning
    relative to the tool) and turns the tool back: the reaction of the gear-tooth force on the
    tool frame, ``-T_L`` about the nut axis. The operator's spring and damper hold the tool.
    Returns the three equations (``inertia × acceleration = sum of torques``) and ``T_L``.
    """
    t = SYMBOLS.t
    u = sp.Symbol("u")
    J, k_o, d_o = HOLD
    th, pm, pn = (sp.Function(f)(t) for f in ("theta", "phi_m", "phi_n"))
    tw = th + pm / DT.n - pn
    T_L = DT.k_t * tw + DT.d_t * tw.diff(t)
    tool = sp.Eq(J * th.diff(t, 2), -k_o * th - d_o * th.diff(t) - T_L)
    rotor = sp.Eq(DT.J_1 * pm.diff(t, 2), DT.g_u * u - DT.d_m * pm.diff(t) - T_L / DT.n)
    load = sp.Eq(DT.J_2 * pn.diff(t, 2), T_L - DT.d_j * pn.diff(t) - DT.k_nut * pn)
    return [tool, rotor, load], T_L


def hold_lagrange_equations():
    """The 6th-order model's equations ``M q'' + D q' + K q = B u``, row by row (from Lagrange)."""
    q, _, _, _ = hold_energies()
    M, D, K, B = hold_lagrange()
    t, u = SYMBOLS.t, sp.Symbol("u")
    return [sp.Eq(sum(M[k, j] * q[j].diff(t, 2) + D[k, j] * q[j].diff(t) + K[k, j] * q[j]
                      for j in range(3)), B[k] * u) for k in range(3)]
