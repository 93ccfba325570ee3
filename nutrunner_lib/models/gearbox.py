"""The two-stage planetary gear: ratio selection (task 5) and stage inertia (Roos, task 6)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..checks import check_dataclass, checked, require

__all__ = ["ToolSpec", "GearDesign", "GearSelection", "torque_capacity", "free_speed",
           "select_stage_ratio", "StageGeometry", "planetary_stage_inertia",
           "gear_inertia_at_motor"]


@dataclass(frozen=True)
class ToolSpec:
    """What the tool must deliver at the nut.

    Parameters
    ----------
    T_min, T_max : float
        Torque range [N·m].
    n_free : float
        Maximum (free) output speed [rad/s].
    """

    T_min: float = checked("positive")
    T_max: float = checked("positive")
    n_free: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class GearDesign:
    """The chosen gear: two equal planetary stages.

    Parameters
    ----------
    n_stage : float
        Ratio of each planetary stage [-].
    n_stage_max : float
        Largest practical ratio of one stage [-] (an assumption in ``data/``).

    A ratio above the practical limit is a broken design rule, not an impossible gear: the
    loader refuses it for the workbook's design (``params.load``), and a study that varies the
    limit judges it (:attr:`practical`).
    """

    n_stage: float = checked("above_one")
    n_stage_max: float = checked("above_one")

    def __post_init__(self):
        check_dataclass(self)

    @property
    def practical(self) -> bool:
        """Whether the stage ratio is within the largest practical one."""
        return self.n_stage <= self.n_stage_max

    @property
    def n_total(self) -> float:
        """Total ratio motor to nut [-]: two equal stages, angle gear 1:1."""
        return self.n_stage ** 2


def torque_capacity(n_total, motor_torque):
    """Torque at the nut [N·m] for a motor torque [N·m] through a lossless ratio ``n_total``."""
    return np.asarray(n_total, float) * require("motor_torque", motor_torque)


def free_speed(n_total, motor_free_speed):
    """Free speed at the nut [rad/s] for a motor free speed [rad/s] through ``n_total``."""
    return require("motor_free_speed", motor_free_speed) / np.asarray(n_total, float)


@dataclass(frozen=True)
class GearSelection:
    """The ratio bounds the specification sets, and the stage ratio the criterion picks."""

    n_total_for_torque: float   # smallest total ratio reaching T_max from the stall torque
    n_total_for_speed: float    # largest total ratio still reaching n_free
    n_stage: int                # smallest integer stage ratio reaching T_max
    both_met: bool              # can one ratio meet both specifications?

    @property
    def n_total(self) -> int:
        """Total ratio [-] of the two equal stages: ``n_stage**2``."""
        return self.n_stage ** 2


def select_stage_ratio(spec: ToolSpec, stall_torque: float, motor_free_speed: float,
                       n_stage_max: float) -> GearSelection:
    """Pick the stage ratio of two equal planetary stages.

    Criterion: torque first. The smallest integer stage ratio whose total ratio brings the motor's
    stall torque to the top of the tool's torque range (the assignment allows designing for the
    stall torque, since tightening is intermittent). The smallest such ratio also keeps the free
    speed as high as the torque requirement allows.

    Parameters
    ----------
    spec : ToolSpec
        Tool torque range and free speed.
    stall_torque : float
        Motor stall torque [N·m].
    motor_free_speed : float
        Motor no-load speed [rad/s].
    n_stage_max : float
        Largest practical stage ratio [-]; exceeding it raises ValueError.
    """
    stall_torque = require("stall_torque", stall_torque)
    motor_free_speed = require("motor_free_speed", motor_free_speed)
    n_torque = spec.T_max / stall_torque
    n_speed = motor_free_speed / spec.n_free
    n_stage = math.ceil(math.sqrt(n_torque) - 1e-12)
    if n_stage > n_stage_max:
        raise ValueError(f"select_stage_ratio: the torque needs a stage ratio of {n_stage}, "
                         f"above the practical limit n_stage_max = {n_stage_max}")
    return GearSelection(n_torque, n_speed, n_stage, n_torque <= n_speed)


@dataclass(frozen=True)
class StageGeometry:
    """Geometry of one planetary stage for Roos' inertia estimate (all SI).

    Parameters
    ----------
    rho : float
        Material density [kg/m³].
    r_g : float
        Outer radius of the stage [m].
    C_gr : float
        ``r_g / r_gr``, outer radius over ring-gear radius [-].
    b : float
        Face width of the gears [m].
    b_c : float
        Width of the carrier disc [m].
    """

    rho: float = checked("positive")
    r_g: float = checked("positive")
    C_gr: float = checked("above_one")
    b: float = checked("positive")
    b_c: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)


def planetary_stage_inertia(g: StageGeometry, n_s: float) -> float:
    """Inertia of one planetary stage referred to its input (sun) shaft [kg·m²] (Roos 2007).

    ``J = rho pi r_g^4 / (32 C_gr^4) * (9 b n^2 + b_c n^2 - 36 b n + 52 b) / (n - 1)^4``
    """
    n = require("n_s", n_s, "above_one", "planetary_stage_inertia")
    return (g.rho * np.pi * g.r_g ** 4 / (32.0 * g.C_gr ** 4)
            * (9 * g.b * n ** 2 + g.b_c * n ** 2 - 36 * g.b * n + 52 * g.b) / (n - 1) ** 4)


def gear_inertia_at_motor(g: StageGeometry, n_s: float) -> tuple[float, float]:
    """Inertias of stage 1 and stage 2 referred to the motor shaft [kg·m²].

    Stage 1's input is the motor shaft; stage 2's input turns ``n_s`` times slower, so its
    inertia is divided by ``n_s^2``.
    """
    J = planetary_stage_inertia(g, n_s)
    return J, J / n_s ** 2
