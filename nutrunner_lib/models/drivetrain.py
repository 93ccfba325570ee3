"""The 4th-order drive-train model: reduced motor, flexible planetary gear, nut (tasks 6, 8).

Generalised coordinates ``q = (phi_1, phi_2)``: the motor angle (motor side) and the nut angle
(load side, after the 1:1 angle gear). Multi-mass-oscillator form (Janschek eq. 4.37)::

    M q'' + D q' + K q = B_u u

* ``M = diag(J_1, J_2)``;
* the transmission spring ``k_t`` and damper ``d_t`` act on the load-side twist
  ``phi_1/n - phi_2`` (relative);
* the nut damper ``d_j`` acts on ``phi_2'`` (absolute), and in the clamping phase the bolt adds
  the stiffness ``k_nut`` on ``phi_2`` (absolute);
* the reduced motor (task 4) contributes the electrical damping ``k_M k_E / R`` and the viscous
  friction ``b`` on ``phi_1'``, and the input ``k_M / R`` per volt.

State vector ``x = (phi_1, phi_2, phi_1', phi_2')`` [rad, rad, rad/s, rad/s].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._lazy import ct
from ..checks import ParameterError, check_dataclass, checked, require
from .gearbox import StageGeometry, gear_inertia_at_motor, planetary_stage_inertia
from .motor import MotorParams

__all__ = ["DrivetrainParams", "STATES", "OUTPUTS", "SPEED_STATE", "NUT_ANGLE_STATE",
           "NUT_SPEED_STATE", "mdk", "check_mdk", "first_order_form",
           "matrices", "state_space", "output_matrices", "steady_speeds", "static_twist", "modes",
           "undamped_torsion_frequency", "energy_parts",
           "Modes", "InertiaPart", "OutputGeometry", "inertia_budget", "total_inertias"]

STATES = ("phi_1", "phi_2", "omega_1", "omega_2")
OUTPUTS = ("phi_1", "phi_2", "omega_1", "omega_2", "twist", "T_sensed", "i")
#: The state the speed sensor measures (the motor speed), the nut angle and the nut speed.
SPEED_STATE, NUT_ANGLE_STATE, NUT_SPEED_STATE = "omega_1", "phi_2", "omega_2"


@dataclass(frozen=True)
class DrivetrainParams:
    """Mechanical parameters of the drive train, SI units.

    Parameters
    ----------
    J_1 : float
        Motor-side inertia referred to the motor shaft (rotor + gear stages) [kg·m²].
    J_2 : float
        Load-side inertia (output shafts, socket, nut) [kg·m²].
    k_t : float
        Transmission stiffness, load side [N·m/rad].
    d_t : float
        Transmission damping, load side (relative) [N·m·s/rad].
    d_j : float
        Nut damping (absolute) [N·m·s/rad].
    n : float
        Total ratio motor to nut [-].
    """

    J_1: float = checked("positive")
    J_2: float = checked("positive")
    k_t: float = checked("positive", sane=(1.0, 1e7))
    d_t: float = checked("nonnegative", sane=(0.0, 1e3))
    d_j: float = checked("nonnegative", sane=(0.0, 1e3))
    n: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)


def mdk(m: MotorParams, p: DrivetrainParams, k_nut: float = 0.0):
    """``M, D, K, B_u`` of the multi-mass oscillator.

    Parameters
    ----------
    m : MotorParams
        Motor (the reduced model is used: no inductance).
    p : DrivetrainParams
        Drive train.
    k_nut : float
        Stiffness acting on the nut angle [N·m/rad]: 0 in the rundown, the bolt's (and the thread
        friction's) in the clamping phase.
    """
    k_nut = require("k_nut", k_nut, "nonnegative", "mdk")
    n = p.n
    M = np.diag([p.J_1, p.J_2])
    D = np.array([[m.b + m.k_M * m.k_E / m.R + p.d_t / n ** 2, -p.d_t / n],
                  [-p.d_t / n, p.d_t + p.d_j]])
    K = np.array([[p.k_t / n ** 2, -p.k_t / n],
                  [-p.k_t / n, p.k_t + k_nut]])
    B = np.array([[m.k_M / m.R], [0.0]])
    return M, D, K, B


def energy_parts(m: MotorParams, p: DrivetrainParams, k_store: float = 0.0,
                 k_fric: float = 0.0):
    """``M`` and the element matrices for the energy ledger of the 4th-order model.

    Returns ``(M, D_parts, K_parts, K_fric)``: the dissipating dampers (motor friction ``b``,
    transmission ``d_t`` on the twist rate, nut ``d_j``), the springs that store energy
    (transmission ``k_t`` on the twist, the bolt ``k_store`` on the nut angle) and the thread
    friction ``k_fric`` on the nut angle (dissipative). With the electrical damping
    ``k_M k_E/R`` on ``phi_1'`` they add up to :func:`mdk`'s ``D`` and ``K``.
    """
    n = p.n
    e1, e2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    tw = np.array([1.0 / n, -1.0])
    M = np.diag([p.J_1, p.J_2])
    D_parts = {"motor_friction": m.b * np.outer(e1, e1),
               "transmission_damping": p.d_t * np.outer(tw, tw),
               "nut_damping": p.d_j * np.outer(e2, e2)}
    K_parts = {"transmission": p.k_t * np.outer(tw, tw), "bolt": k_store * np.outer(e2, e2)}
    return M, D_parts, K_parts, k_fric * np.outer(e2, e2)


def check_mdk(M, D, K, tol=1e-12, coupling_signs=None) -> dict:
    """Structural checks of a multi-mass oscillator (Janschek pp. 233, 236-237).

    Returns a dict of named booleans: M, D, K symmetric; M positive definite; D and K positive
    semi-definite; diagonal entries positive; and the coupling (off-diagonal) entries of the sign
    the structure requires. By default that is non-positive — springs and dampers between
    neighbouring masses whose coordinates point the same way. ``coupling_signs`` gives another
    pattern (+1, -1 or 0 per entry), e.g. when a coordinate is measured relative to another.
    """
    out = {}
    n = len(np.asarray(M))
    signs = -np.ones((n, n)) if coupling_signs is None else np.asarray(coupling_signs, float)
    label = "off-diagonal <= 0" if coupling_signs is None else "off-diagonal signs as required"
    for name, X in (("M", M), ("D", D), ("K", K)):
        X = np.asarray(X, float)
        scale = max(np.max(np.abs(X)), 1e-300)
        ev = np.linalg.eigvalsh((X + X.T) / 2)
        out[f"{name} symmetric"] = bool(np.allclose(X, X.T, rtol=0, atol=tol * scale))
        out[f"{name} positive semi-definite"] = bool(ev.min() >= -tol * scale)
        out[f"{name} diagonal > 0"] = bool(np.all(np.diag(X) > 0))
        off = ~np.eye(len(X), dtype=bool)
        ok = (np.abs(X) <= tol * scale) | (np.sign(X) == signs)
        out[f"{name} {label}"] = bool(np.all(ok[off]))
    out["M positive definite"] = bool(np.linalg.eigvalsh(np.asarray(M, float)).min() > 0)
    return out


def first_order_form(M, D, K, B):
    """``A, B`` of ``x' = A x + B u`` for ``x = (q, q')``."""
    n = len(M)
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n))          # filled in place: np.block costs ~50 µs a call
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ D
    Bx = np.zeros((2 * n, B.shape[1]))
    Bx[n:] = Minv @ B
    return A, Bx


def output_matrices(m: MotorParams, p: DrivetrainParams):
    """``C, D`` for the outputs ``(phi_1, phi_2, omega_1, omega_2, twist, T_sensed, i)``.

    ``twist = phi_1/n - phi_2`` [rad] (load side); ``T_sensed = k_t twist + d_t twist'`` [N·m],
    the torque in the transducer between the planetary gear and the angle gear; ``i`` [A] is the
    reduced motor's current ``(u - k_E omega_1)/R``.
    """
    n = p.n
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0],
                  [1.0 / n, -1.0, 0, 0],
                  [p.k_t / n, -p.k_t, p.d_t / n, -p.d_t],
                  [0, 0, -m.k_E / m.R, 0]])
    Dm = np.zeros((7, 1))
    Dm[6, 0] = 1.0 / m.R
    return C, Dm


def matrices(m: MotorParams, p: DrivetrainParams, k_nut: float = 0.0):
    """``A, B, C, D`` of the 4th-order model, states :data:`STATES`, outputs :data:`OUTPUTS`.

    Input ``u`` [V]; ``k_nut`` [N·m/rad] is the stiffness on the nut angle, as in :func:`mdk`
    (0 in the rundown).
    """
    A, B = first_order_form(*mdk(m, p, k_nut))
    C, D = output_matrices(m, p)
    return A, B, C, D


def state_space(m: MotorParams, p: DrivetrainParams, k_nut: float = 0.0,
                name: str = "drivetrain") -> ct.StateSpace:
    """The 4th-order model as a named state-space system (the matrices of :func:`matrices`).

    Input ``u`` [V]; outputs ``phi_1, phi_2, omega_1, omega_2, twist, T_sensed, i``.
    """
    return ct.ss(*matrices(m, p, k_nut), inputs=["u"], outputs=list(OUTPUTS),
                 states=list(STATES), name=name)


def steady_speeds(m: MotorParams, p: DrivetrainParams, u: float):
    """Closed-form steady speeds of the rundown (no bolt) for a constant voltage ``u`` [V].

    In steady state the twist is constant, the relative damper carries nothing, and the motor's
    drive ``k_M u/R`` balances its own damping and the nut damping seen through the gear:
    ``omega_1 = (k_M u/R) / (b + k_M k_E/R + d_j/n^2)``, ``omega_2 = omega_1 / n``.
    """
    u = require("u", u, "finite", "steady_speeds")
    omega_1 = (m.k_M * u / m.R) / (m.b + m.k_M * m.k_E / m.R + p.d_j / p.n ** 2)
    return omega_1, omega_1 / p.n


def static_twist(p: DrivetrainParams, T: float) -> float:
    """Load-side twist [rad] that carries the torque ``T`` [N·m] in steady state: ``T/k_t``."""
    return require("T", T, "finite", "static_twist") / p.k_t


def undamped_torsion_frequency(p: DrivetrainParams) -> float:
    """Frequency [Hz] of the single torsional mode without damping.

    The mode is that of the two inertias (the motor side referred to the load side, ``n^2 J_1``)
    on the spring ``k_t``.
    """
    J1_load = p.n ** 2 * p.J_1
    return float(np.sqrt(p.k_t * (1.0 / J1_load + 1.0 / p.J_2)) / (2 * np.pi))


@dataclass(frozen=True)
class Modes:
    """Eigen-analysis of a state matrix."""

    eigenvalues: np.ndarray       # sorted by |Re|
    frequencies_hz: list          # damped frequencies of the complex pairs [Hz]
    damping_ratios: list          # of the complex pairs [-]
    stiffness_ratio: float        # fastest / slowest nonzero |Re|

    @property
    def oscillation_hz(self) -> list:
        """Damped frequencies [Hz] of the pairs that oscillate visibly.

        Those are the pairs with a damping ratio below 1/sqrt(2), the bound below which a mode
        shows a resonance peak. A pair damped more strongly than that decays almost like a real
        pole.
        """
        return [f for f, z in zip(self.frequencies_hz, self.damping_ratios, strict=True)
                if z < 2 ** -0.5]


def modes(A) -> Modes:
    """Eigenvalues of ``A``, oscillation frequencies of complex pairs, stiffness ratio."""
    ev = np.linalg.eigvals(np.asarray(A, float))
    ev = ev[np.argsort(np.abs(ev.real))]
    pairs = [z for z in ev if z.imag > 1e-9 * max(1.0, abs(z))]
    freqs = [float(z.imag / (2 * np.pi)) for z in pairs]
    zetas = [float(-z.real / abs(z)) for z in pairs]
    re = np.abs(ev.real[np.abs(ev) > 1e-9 * max(1.0, np.max(np.abs(ev)))])
    ratio = float(re.max() / re.min()) if re.size and re.min() > 0 else float("inf")
    return Modes(ev, freqs, zetas, ratio)


@dataclass(frozen=True)
class OutputGeometry:
    """Estimated geometry of the load side (all steel), SI units.

    Parameters
    ----------
    rho : float
        Density [kg/m³].
    shaft_d, shaft_L : float
        Average diameter and combined length of the two output shafts [m].
    socket_d_out, socket_d_in, socket_L : float
        Outer and inner diameter and length of the socket [m].
    """

    rho: float = checked("positive")
    shaft_d: float = checked("positive")
    shaft_L: float = checked("positive")
    socket_d_out: float = checked("positive")
    socket_d_in: float = checked("positive")
    socket_L: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)
        if self.socket_d_in >= self.socket_d_out:
            raise ParameterError(f"OutputGeometry: socket_d_in = {self.socket_d_in} m must be "
                                 f"below socket_d_out = {self.socket_d_out} m")


@dataclass(frozen=True)
class InertiaPart:
    """One contribution to J_1 or J_2."""

    name: str
    own: float        # inertia about its own shaft [kg·m²]
    referred: float   # referred to the motor shaft (J_1) or to the nut (J_2) [kg·m²]
    side: str         # 'motor' or 'load'
    how: str


def inertia_budget(J_rotor: float, stage: StageGeometry, n_s: float,
                   out: OutputGeometry) -> list[InertiaPart]:
    """Every part of J_1 and J_2 with its origin (rotor, Roos stages, shafts, socket).

    Parameters
    ----------
    J_rotor : float
        Rotor inertia [kg·m²].
    stage : StageGeometry
        Planetary stage geometry (both stages equal).
    n_s : float
        Stage ratio [-].
    out : OutputGeometry
        Load-side geometry.
    """
    J_st = planetary_stage_inertia(stage, n_s)
    j1, j2 = gear_inertia_at_motor(stage, n_s)
    J_shaft = out.rho * np.pi * out.shaft_d ** 4 * out.shaft_L / 32.0
    J_socket = out.rho * np.pi * (out.socket_d_out ** 4 - out.socket_d_in ** 4) * \
        out.socket_L / 32.0
    return [
        InertiaPart("rotor", J_rotor, J_rotor, "motor", "data sheet row 17"),
        InertiaPart("planetary stage 1", J_st, j1, "motor",
                    "Roos' formula, referred to its sun = the motor shaft"),
        InertiaPart("planetary stage 2", J_st, j2, "motor",
                    "Roos' formula, divided by n_s² (its sun turns n_s times slower)"),
        InertiaPart("output shafts", J_shaft, J_shaft, "load",
                    "solid steel cylinder ρπd⁴L/32 (assumed d, L); angle gear 1:1"),
        InertiaPart("socket", J_socket, J_socket, "load",
                    "steel tube ρπ(D⁴−d⁴)L/32 (assumed); the nut itself is negligible"),
    ]


def total_inertias(parts) -> tuple[float, float]:
    """``(J_1, J_2)`` [kg·m²] summed from an inertia budget."""
    return (sum(p.referred for p in parts if p.side == "motor"),
            sum(p.referred for p in parts if p.side == "load"))
