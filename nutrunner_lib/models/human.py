"""The operator holding the tool: the 6th-order model of task 11.

Generalised coordinates ``q = (theta, phi_m, phi_n)`` (the assignment's phi_1, phi_2, phi_3):
the tool's rotation about the vertical nut axis, the motor angle *relative to the tool* (about
the tool's own r-axis), and the nut angle (absolute). The load-side transmission twist is
``theta + phi_m/n - phi_n``: the nut can be turned by the motor or by turning the tool.

The operator is a mass-spring-damper ``(m, k, d)`` acting at the lever arm ``r``; referred to the
rotation about the nut axis it adds ``m r^2`` to the tool's inertia and ``k r^2``, ``d r^2`` as a
rotational spring and damper to the fixed frame (the body). The motor acts between the tool and
the rotor about an axis orthogonal to theta, so its torque enters only the phi_m equation (its
reaction is taken by the tool's bearing, the holonomic constraint of the hints), and the speed
sensor measures ``phi_m'``, a *relative* speed: the controller feeds back the motor speed with
respect to the tool, not the absolute speed of the nut.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._lazy import ct
from ..checks import check_dataclass, checked, require
from .drivetrain import DrivetrainParams, first_order_form
from .motor import MotorParams

__all__ = ["Operator", "ToolBody", "HoldParams", "hold_params", "STATES", "OUTPUTS", "mdk",
           "energy_parts", "output_matrices", "state_space", "tool_fixed_reduction",
           "coupling_signs", "SPEED_STATE", "NUT_ANGLE_STATE", "NUT_SPEED_STATE"]

STATES = ("theta", "phi_m", "phi_n", "omega_theta", "omega_m", "omega_n")
OUTPUTS = ("theta", "phi_m", "phi_n", "omega_theta", "omega_m", "omega_n", "twist", "T_sensed",
           "i")
#: The state the speed sensor measures (the motor speed relative to the tool), the nut angle and
#: the nut speed.
SPEED_STATE, NUT_ANGLE_STATE, NUT_SPEED_STATE = "omega_m", "phi_n", "omega_n"


@dataclass(frozen=True)
class Operator:
    """Translational hand-arm model at the handle, SI units.

    Parameters
    ----------
    m : float
        Mass [kg].
    d : float
        Damping [N·s/m].
    k : float
        Stiffness [N/m].
    r : float
        Lever arm from the nut axis to where the operator acts [m].
    """

    m: float = checked("positive")
    d: float = checked("nonnegative")
    k: float = checked("positive")
    r: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class HoldParams:
    """Tool and operator as a rotation about the nut axis, SI units.

    Parameters
    ----------
    J_T : float
        Tool and battery inertia about the nut axis, without the operator [kg·m²].
    J : float
        ``J_T + m r^2``: with the operator's mass [kg·m²].
    k : float
        Operator stiffness ``k r^2`` [N·m/rad].
    d : float
        Operator damping ``d r^2`` [N·m·s/rad].
    """

    J_T: float = checked("positive")
    J: float = checked("positive")
    k: float = checked("positive")
    d: float = checked("nonnegative")

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class ToolBody:
    """The tool's two mass centres on its r-axis, SI units.

    Parameters
    ----------
    m_tool, r_tool : float
        Mass of the tool without the battery [kg] and its distance from the nut axis [m].
    m_battery, r_battery : float
        Mass of the battery [kg] and its distance from the nut axis [m].
    """

    m_tool: float = checked("positive")
    r_tool: float = checked("positive")
    m_battery: float = checked("positive")
    r_battery: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)

    @property
    def J_T(self) -> float:
        """Inertia about the nut axis [kg·m²], the two masses as points on the r-axis.

        It is ``m_tool r_tool^2 + m_battery r_battery^2``.
        """
        return self.m_tool * self.r_tool ** 2 + self.m_battery * self.r_battery ** 2


def hold_params(op: Operator, body: ToolBody) -> HoldParams:
    """Tool inertia from its two mass centres plus the operator.

    The operator's translational mass, spring and damper at the lever arm ``r`` become
    ``m r^2``, ``k r^2``, ``d r^2`` (a displacement ``x = r theta`` at the handle).
    """
    r2 = op.r ** 2
    return HoldParams(J_T=body.J_T, J=body.J_T + op.m * r2, k=op.k * r2, d=op.d * r2)


def _twist(n):
    return np.array([1.0, 1.0 / n, -1.0])


def coupling_signs(p: DrivetrainParams) -> np.ndarray:
    """Signs the couplings of D and K must have: those of the twist's outer product.

    Tool and motor both wind the transmission up (+), each against the nut (-).
    """
    return np.sign(np.outer(_twist(p.n), _twist(p.n)))


def mdk(m: MotorParams, p: DrivetrainParams, h: HoldParams, k_nut: float = 0.0):
    """``M, D, K, B_u`` of the 6th-order model, ``q = (theta, phi_m, phi_n)``."""
    k_nut = require("k_nut", k_nut, "nonnegative", "human.mdk")
    e = np.eye(3)
    tw = _twist(p.n)
    M = np.diag([h.J, p.J_1, p.J_2])
    D = (h.d * np.outer(e[0], e[0]) + (m.b + m.k_M * m.k_E / m.R) * np.outer(e[1], e[1])
         + p.d_t * np.outer(tw, tw) + p.d_j * np.outer(e[2], e[2]))
    K = h.k * np.outer(e[0], e[0]) + p.k_t * np.outer(tw, tw) + k_nut * np.outer(e[2], e[2])
    B = np.array([[0.0], [m.k_M / m.R], [0.0]])
    return M, D, K, B


def energy_parts(m: MotorParams, p: DrivetrainParams, h: HoldParams, k_store=0.0, k_fric=0.0):
    """``M`` and the element matrices of the 6th-order energy ledger.

    As :func:`nutrunner_lib.models.drivetrain.energy_parts`, with the operator's damper and
    spring.
    """
    e = np.eye(3)
    tw = _twist(p.n)
    M = np.diag([h.J, p.J_1, p.J_2])
    D_parts = {"operator_damping": h.d * np.outer(e[0], e[0]),
               "motor_friction": m.b * np.outer(e[1], e[1]),
               "transmission_damping": p.d_t * np.outer(tw, tw),
               "nut_damping": p.d_j * np.outer(e[2], e[2])}
    K_parts = {"operator": h.k * np.outer(e[0], e[0]), "transmission": p.k_t * np.outer(tw, tw),
               "bolt": k_store * np.outer(e[2], e[2])}
    return M, D_parts, K_parts, k_fric * np.outer(e[2], e[2])


def output_matrices(m: MotorParams, p: DrivetrainParams):
    """``C, D`` for :data:`OUTPUTS`: the states, the load-side twist, sensed torque and current.

    The twist is ``theta + phi_m/n - phi_n``, the sensed torque ``k_t twist + d_t twist'`` and
    the current ``(u - k_E phi_m')/R`` — the back-EMF follows the speed relative to the tool.
    """
    tw = _twist(p.n)
    C = np.vstack([np.eye(6), np.concatenate([tw, np.zeros(3)]),
                   np.concatenate([p.k_t * tw, p.d_t * tw]),
                   [0, 0, 0, 0, -m.k_E / m.R, 0]])
    D = np.zeros((9, 1))
    D[8, 0] = 1.0 / m.R
    return C, D


def state_space(m: MotorParams, p: DrivetrainParams, h: HoldParams, k_nut: float = 0.0):
    """The 6th-order model as a named state-space system (input ``u`` [V])."""
    A, B = first_order_form(*mdk(m, p, h, k_nut))
    C, D = output_matrices(m, p)
    return ct.ss(A, B, C, D, inputs=["u"], outputs=list(OUTPUTS), states=list(STATES),
                 name="held_tool")


def tool_fixed_reduction(M, D, K, B):
    """Hold the tool fixed (theta = 0): drop the first coordinate's row and column."""
    keep = [1, 2]
    return M[np.ix_(keep, keep)], D[np.ix_(keep, keep)], K[np.ix_(keep, keep)], B[keep]
