"""The two-stage planetary gear: ratio selection against the tool's specification (task 5)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import check_dataclass, require

__all__ = ["ToolSpec", "GearDesign", "GearSelection", "torque_capacity", "free_speed",
           "select_stage_ratio"]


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

    T_min: float
    T_max: float
    n_free: float

    def __post_init__(self):
        check_dataclass(self, {"T_min": "positive", "T_max": "positive", "n_free": "positive"})


@dataclass(frozen=True)
class GearDesign:
    """The chosen gear: two equal planetary stages.

    Parameters
    ----------
    n_stage : float
        Ratio of each planetary stage [-].
    n_stage_max : float
        Largest practical ratio of one stage [-] (an assumption in ``data/``).
    """

    n_stage: float
    n_stage_max: float

    def __post_init__(self):
        check_dataclass(self, {"n_stage": "above_one", "n_stage_max": "above_one"})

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
