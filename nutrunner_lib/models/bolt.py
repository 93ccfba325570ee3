"""The bolted joint: M8 bolt stiffness, thread kinematics and friction (tasks 8 and 10).

Turning the nut by ``phi`` stretches the bolt by ``x = P/(2 pi) phi`` (the lead per radian), so
the bolt force is ``F = k_ax x``. The torque the nut must overcome is the thread's reaction
``F P/(2 pi)`` plus the thread friction ``mu F r_s``, which opposes the motion (the nut only turns
forward during tightening, so the model stays linear). Hence

    T = F (P/(2 pi) + mu r_s)

and, seen at the nut, the bolt is a rotational spring of stiffness
``k_rot = k_ax (P/(2 pi))^2`` plus the friction term ``mu r_s k_ax P/(2 pi)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..checks import check_dataclass, checked, require

__all__ = ["BoltParams", "axial_stiffness", "lead", "rotational_stiffness",
           "friction_stiffness", "nut_stiffness", "force_from_torque", "torque_from_force",
           "stress", "force_from_angle", "angle_from_force", "cross_sections", "stress_diameter",
           "thread_torque", "torsional_stress", "equivalent_stress", "force_for_equivalent_stress"]


@dataclass(frozen=True)
class BoltParams:
    """The bolt, SI units.

    Parameters
    ----------
    d : float
        Nominal diameter [m].
    pitch : float
        Thread pitch [m].
    L : float
        Free (clamped) length [m].
    A_s : float
        Tensile stress area [m²].
    E : float
        Young's modulus [Pa].
    R_p02 : float
        Yield strength [Pa].
    R_m : float
        Tensile strength [Pa].
    r_s : float
        Thread radius in the friction torque ``mu F r_s`` [m].
    mu : float
        Thread friction coefficient [-] (0 for a frictionless thread).
    """

    d: float = checked("positive")
    pitch: float = checked("positive")
    L: float = checked("positive")
    A_s: float = checked("positive")
    E: float = checked("positive")
    R_p02: float = checked("positive")
    R_m: float = checked("positive")
    r_s: float = checked("positive")
    mu: float = checked("friction", default=0.0)

    def __post_init__(self):
        check_dataclass(self)


def cross_sections(b: BoltParams) -> dict:
    """Candidate cross-sections [m²]: nominal (shank), stress area, minor-diameter area."""
    d3 = b.d - 1.2269 * b.pitch
    return {"nominal A_N": math.pi * b.d ** 2 / 4, "stress A_s": b.A_s,
            "minor A_d3": math.pi * d3 ** 2 / 4}


def axial_stiffness(b: BoltParams, area: float | None = None) -> float:
    """Axial stiffness ``E A / L`` [N/m], with the stress area unless ``area`` [m²] is given."""
    A = b.A_s if area is None else require("area", area, "positive", "axial_stiffness")
    return b.E * A / b.L


def lead(b: BoltParams) -> float:
    """Axial travel of the nut per radian, ``P / (2 pi)`` [m/rad]."""
    return b.pitch / (2 * math.pi)


def rotational_stiffness(b: BoltParams) -> float:
    """Bolt stiffness seen at the nut, without friction, ``k_ax (P/2 pi)^2`` [N·m/rad]."""
    return axial_stiffness(b) * lead(b) ** 2


def friction_stiffness(b: BoltParams) -> float:
    """Thread friction torque per nut angle, ``mu r_s k_ax P/(2 pi)`` [N·m/rad]."""
    return b.mu * b.r_s * axial_stiffness(b) * lead(b)


def nut_stiffness(b: BoltParams) -> float:
    """Total torque per nut angle while the nut turns forward [N·m/rad]."""
    return rotational_stiffness(b) + friction_stiffness(b)


def force_from_torque(b: BoltParams, T: float) -> float:
    """Bolt force [N] for a quasi-static nut torque ``T`` [N·m]: ``T / (P/2 pi + mu r_s)``."""
    return require("T", T, "finite", "force_from_torque") / (lead(b) + b.mu * b.r_s)


def torque_from_force(b: BoltParams, F: float) -> float:
    """Quasi-static nut torque [N·m] for a bolt force ``F`` [N]."""
    return require("F", F, "finite", "torque_from_force") * (lead(b) + b.mu * b.r_s)


def stress(b: BoltParams, F: float) -> float:
    """Tensile stress in the stress area [Pa]."""
    return F / b.A_s


def stress_diameter(b: BoltParams) -> float:
    """Diameter of the stress area, ``d_s = sqrt(4 A_s / pi)`` [m]."""
    return math.sqrt(4 * b.A_s / math.pi)


def thread_torque(b: BoltParams, F: float) -> float:
    """Torque the thread transmits into the bolt [N·m]: ``F (P/2 pi + mu r_s)``.

    In this model all friction is thread friction, so this is the whole quasi-static nut torque
    (no friction under the nut face), and it twists the bolt.
    """
    return F * (lead(b) + b.mu * b.r_s)


def torsional_stress(b: BoltParams, F: float) -> float:
    """Torsional stress from the thread torque on the stress diameter [Pa].

    It is ``16 M / (pi d_s^3)``, with ``M`` the thread torque.
    """
    return 16.0 * thread_torque(b, F) / (math.pi * stress_diameter(b) ** 3)


def equivalent_stress(b: BoltParams, F: float) -> float:
    """Von Mises stress of tension plus torsion [Pa]: ``sqrt(sigma^2 + 3 tau^2)`` (VDI 2230)."""
    return math.hypot(stress(b, F), math.sqrt(3.0) * torsional_stress(b, F))


def force_for_equivalent_stress(b: BoltParams, sigma_eq: float) -> float:
    """Bolt force [N] at which the von Mises stress of tension and thread torsion is ``sigma_eq``.

    ``sigma_eq`` is in [Pa]; both stresses grow in proportion to the force.
    """
    return require("sigma_eq", sigma_eq, "positive", "force_for_equivalent_stress") / \
        equivalent_stress(b, 1.0)


def force_from_angle(b: BoltParams, phi: float) -> float:
    """Bolt force [N] after the nut turned ``phi`` [rad] from snug."""
    return axial_stiffness(b) * lead(b) * phi


def angle_from_force(b: BoltParams, F: float) -> float:
    """Nut angle [rad] from snug that gives the bolt force ``F`` [N]."""
    return F / (axial_stiffness(b) * lead(b))
