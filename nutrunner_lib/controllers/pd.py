"""Task 3: P and PD control of the motor speed — the loop, its closed forms and the hint's rule.

The PD law of the assignment feeds back the measured speed and acceleration::

    u = k_p (omega_ref - omega) - k_d * domega/dt

Because ``domega/dt = (k_M i - b omega)/J``, the derivative term feeds back the current through
``k_d k_M / J`` [V/A]: in the damping (first-order) term of the closed loop's characteristic
polynomial it acts like an extra series resistance of that size, which is the hint's starting
point for ``k_d`` (:func:`kd_resistance_equivalent`). Unlike a real resistance it leaves the
static gain unchanged (its ``k_d b omega / J`` part cancels the extra ``R b``). The closed loop is
second order with no zero, so its step response overshoots if and only if its poles are complex
(:func:`kd_critical`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._lazy import ct
from ..checks import check_dataclass, checked, require
from ..models.blockdiagram import BlockDiagram, gain, summer
from ..models.motor import MotorParams, block_diagram, matrices
from .limits import GAIN_SANITY

__all__ = ["PDGains", "pd_block_diagram", "pd_state_space", "pd_characteristic",
           "kd_critical", "kp_critical_p_only", "kd_resistance_equivalent", "kp_voltage_limit",
           "pd_steady_state", "pd_reduced_state_space", "settling_estimate", "pd_matrices",
           "PD_STATES", "PD_OUTPUTS"]


@dataclass(frozen=True)
class PDGains:
    """Gains of the speed PD controller.

    Parameters
    ----------
    k_p : float
        Proportional gain [V·s/rad] (volts per rad/s of speed error).
    k_d : float
        Derivative gain on the measured acceleration [V·s²/rad]; 0 gives a P controller.
    """

    k_p: float = checked("positive", sane=GAIN_SANITY["k_p"])
    k_d: float = checked("nonnegative", default=0.0, sane=GAIN_SANITY["k_d"])

    def __post_init__(self):
        check_dataclass(self)


def pd_block_diagram(p: MotorParams, gains: PDGains) -> BlockDiagram:
    """The motor's block diagram with the PD speed controller wired around it.

    Input ``omega_ref`` [rad/s]; outputs ``omega``, ``u``, ``i``, ``alpha``.
    """
    plant = block_diagram(p)
    controller = (
        summer("sum_e", ["omega_ref", "-omega"], "e", pos=(-3.4, 0.0)),
        gain("k_p", "e", "u_p", gains.k_p, r"$k_p$", pos=(-2.3, 0.0)),
        gain("k_d", "alpha", "u_d", gains.k_d, r"$k_d$", pos=(0.0, 1.3), flip=True),
        summer("sum_pd", ["u_p", "-u_d"], "u", pos=(-1.0, 0.0)),
    )
    return plant.extend("DC motor with PD speed control", controller, ("omega_ref",),
                        ("omega", "u", "i", "alpha"), input_pos={"omega_ref": (-4.6, 0.0)},
                        lanes={("omega", "sum_e"): -3.4})


#: States and outputs of the closed PD loop.
PD_STATES, PD_OUTPUTS = ("i", "omega"), ("i", "alpha", "omega", "u")


def pd_matrices(p: MotorParams, gains: PDGains):
    """``A, B, C, D`` of the PD speed loop (input ``omega_ref``; outputs ``i, alpha, omega, u``).

    Derived by substituting the control law ``u = k_p (r - omega) - k_d alpha`` into the
    motor's matrices.
    """
    A, B, C, _ = matrices(p)
    K = gains.k_p * C[2] + gains.k_d * C[1]          # u = k_p r - K x
    A_cl = A - B @ K[None, :]
    B_cl = B * gains.k_p
    alpha_row = C[1]
    C_cl = np.vstack([[1.0, 0.0], alpha_row, [0.0, 1.0], -K])
    D_cl = np.array([[0.0], [0.0], [0.0], [gains.k_p]])
    return A_cl, B_cl, C_cl, D_cl


def pd_state_space(p: MotorParams, gains: PDGains) -> ct.StateSpace:
    """The PD speed loop in state space (input ``omega_ref``; outputs ``i, alpha, omega, u``).

    The matrices of :func:`pd_matrices` as a named python-control system.
    """
    return ct.ss(*pd_matrices(p, gains), inputs=["omega_ref"], outputs=list(PD_OUTPUTS),
                 states=list(PD_STATES), name="pd_loop")


def pd_reduced_state_space(p: MotorParams, gains: PDGains) -> ct.StateSpace:
    """The PD loop around the *reduced* motor (L = 0), for judging the reduction in closed loop.

    With ``i = (u - k_E omega)/R`` the loop is first order:
    ``(J + k_M k_d/R) omega' = k_M k_p/R omega_ref - (k_M (k_p + k_E)/R + b) omega``.
    Outputs ``i, alpha, omega, u``.
    """
    Jeff = p.J + p.k_M * gains.k_d / p.R
    a = -(p.k_M * (gains.k_p + p.k_E) / p.R + p.b) / Jeff
    bb = p.k_M * gains.k_p / p.R / Jeff
    # u = k_p (r - omega) - k_d alpha, alpha = a omega + bb r, i = (u - k_E omega)/R
    u_x, u_r = -gains.k_p - gains.k_d * a, gains.k_p - gains.k_d * bb
    C = np.array([[(u_x - p.k_E) / p.R], [a], [1.0], [u_x]])
    D = np.array([[u_r / p.R], [bb], [0.0], [u_r]])
    return ct.ss([[a]], [[bb]], C, D, inputs=["omega_ref"],
                 outputs=["i", "alpha", "omega", "u"], states=["omega"], name="pd_loop_reduced")


def pd_characteristic(p: MotorParams, gains: PDGains) -> np.ndarray:
    """Closed-loop characteristic polynomial ``[a2, a1, a0]`` (closed form).

    ``L J s^2 + (L b + R J + k_d k_M) s + R b + k_M (k_E + k_p)``.
    """
    return np.array([p.L * p.J, p.L * p.b + p.R * p.J + gains.k_d * p.k_M,
                     p.R * p.b + p.k_M * (p.k_E + gains.k_p)])


def kd_critical(p: MotorParams, k_p: float) -> float:
    """Smallest ``k_d`` [V·s²/rad] giving real closed-loop poles (no overshoot) for ``k_p``."""
    k_p = require("k_p", k_p, "nonnegative", "kd_critical")
    a0 = p.R * p.b + p.k_M * (p.k_E + k_p)
    kd = (2.0 * np.sqrt(p.L * p.J * a0) - p.L * p.b - p.R * p.J) / p.k_M
    return max(0.0, float(kd))


def kp_critical_p_only(p: MotorParams) -> float:
    """Largest P gain [V·s/rad] before the P-controlled loop gets complex poles (overshoot)."""
    a1 = p.L * p.b + p.R * p.J
    return float((a1 ** 2 / (4.0 * p.L * p.J) - p.R * p.b) / p.k_M - p.k_E)


def kd_resistance_equivalent(p: MotorParams) -> float:
    """``k_d = R J / k_M`` [V·s²/rad]: derivative damping equal to the winding resistance's."""
    return p.R * p.J / p.k_M


def kp_voltage_limit(U_max: float, omega_ref: float) -> float:
    """Largest ``k_p`` [V·s/rad] whose voltage at the step, ``k_p omega_ref``, stays <= U_max.

    At t = 0+ the speed and (with inductance) the acceleration are still zero, so the voltage
    is ``k_p omega_ref``; afterwards both feedback terms lower it while the speed rises.
    """
    return require("U_max", U_max) / require("omega_ref", omega_ref)


def pd_steady_state(p: MotorParams, gains: PDGains, omega_ref: float) -> float:
    """Closed-form steady speed [rad/s]: ``k_p k_M omega_ref / (R b + k_M (k_E + k_p))``."""
    return gains.k_p * p.k_M * omega_ref / pd_characteristic(p, gains)[2]


def settling_estimate(p: MotorParams, gains: PDGains) -> float:
    """A time scale [s] long enough to see the closed loop settle: 1/|slowest pole|."""
    roots = np.roots(pd_characteristic(p, gains))
    return float(1.0 / np.min(np.abs(roots.real)))


