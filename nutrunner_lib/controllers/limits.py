"""Every limit, tolerance and gain range of the workbook, written once.

The tuners' flags, the reports of the task runs, the automatic tuning and the notebooks judge a
design by these functions, so that a limit cannot mean one thing in one place and another
elsewhere. The limits themselves (24 V, the current limit, the torque target) are data in
``data/``; this module holds how a response is compared with them, the numerical tolerances of
that comparison and the ranges within which the gains are tuned.

The functions take plain numbers or numpy arrays (the automatic tuning judges 10 000 runs at
once) and return booleans of the same shape.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["REL_TOL", "OVERSHOOT_TOL_PCT", "SS_ERROR_TOL", "SWITCH_OFF_SPEED_FRACTION",
           "ZETA_MIN", "HORIZON_RAMPS", "SPEED_RESOLUTION", "RULE_REL_TOL", "as_zero",
           "overshoot_pct", "overshoots", "voltage_exceeded", "voltage_reached", "current_exceeded",
           "steady_error_left", "speed_low_at_switch_off", "damped_enough",
           "GainRange", "GAIN_SANITY", "TUNING_RANGES", "tuning_range"]

#: Relative tolerance at a limit: a peak within this fraction of a limit counts as at the limit
#: (a voltage that touches 24 V in closed form comes out of a simulation 1e-15 above or below).
REL_TOL = 1e-9

#: Overshoot [%] below which a response counts as not overshooting: the simulations' own noise
#: (an overshoot-free design measures 0 or a few 1e-11 %).
OVERSHOOT_TOL_PCT = 1e-6

#: Steady-state speed error [rad/s] a PI rundown may leave at the end of its run (the integral
#: action removes it; what is left is the part not yet settled).
SS_ERROR_TOL = 1e-3

#: The nut must still turn at no less than this fraction of the tightening speed when the tool
#: switches off (task 9): a clamping loop that slows down on the rising bolt torque is not
#: holding its speed, which is what the task's controller is for.
SWITCH_OFF_SPEED_FRACTION = 0.9

#: Smallest damping ratio of any closed-loop pole pair a PI design may have: the robustness
#: requirement of the automatic tuning (MATLAB's pidtune aims at a 60° phase margin, about
#: zeta = 0.6 for a dominant pair).
ZETA_MIN = 0.6

#: A study's clamping runs (task 14's tuning, task 15's explorer) simulate for their fixed
#: horizon, or this many times the reference's acceleration (``task07.t_acc``) if longer: a
#: student's long ramp is not cut off before the target.
HORIZON_RAMPS = 4.0


#: How close [relative] a design value must be to the value of a notebook's rule to count as
#: following it: the rounding the design values carry (two significant digits, or a round
#: number). A rounded-up value (task 3's k_d) may lie up to twice this above its rule.
RULE_REL_TOL = 0.05

#: Speed differences [rad/s] below this are the simulations' round-off, not a result: the
#: solver's relative tolerance 1e-9 of a motor speed of a few hundred rad/s is about 1e-7.
SPEED_RESOLUTION = 1e-6


def as_zero(value, tol):
    """``value``, or exactly 0 where its magnitude is below the computation's tolerance ``tol``.

    For display: an overshoot of 2e-13 % or a speed error of 5e-10 rad/s is the answer 0,
    shown as 0 rather than as noise.
    """
    value = float(value)
    return 0.0 if abs(value) < tol else value


def overshoot_pct(peak, final):
    """Overshoot [%] of a response whose largest value is ``peak`` and final value ``final``.

    It is ``max(0, (peak - final)/|final|) * 100``.
    """
    peak, final = np.asarray(peak, float), np.asarray(final, float)
    out = np.maximum(0.0, (peak - final) / np.abs(final)) * 100.0
    return float(out) if out.ndim == 0 else out


def overshoots(pct, bound_pct=0.0):
    """Whether an overshoot of ``pct`` [%] breaks the bound ``bound_pct`` [%] (default: none)."""
    return np.asarray(pct) > bound_pct + OVERSHOOT_TOL_PCT


def voltage_exceeded(u_peak, U_limit):
    """Whether the largest voltage ``u_peak`` [V] goes above the limit (touching it is allowed)."""
    return np.asarray(u_peak) > U_limit * (1 + REL_TOL)


def voltage_reached(u_peak, U_limit):
    """Whether the (commanded) voltage ``u_peak`` [V] reaches the limit: would the loop saturate.

    A PI loop must stay below its limit: at it, the loop changes mode and its integral winds up.
    """
    return np.asarray(u_peak) >= U_limit * (1 - REL_TOL)


def current_exceeded(i_peak, I_limit):
    """Whether the largest current ``i_peak`` [A] goes above the limit."""
    return np.asarray(i_peak) > I_limit * (1 + REL_TOL)


def steady_error_left(error):
    """Whether a steady-state speed error [rad/s] is larger than a PI loop may leave."""
    return np.abs(np.asarray(error)) > SS_ERROR_TOL


def speed_low_at_switch_off(omega_nut, omega_target):
    """Whether the nut speed [rad/s] at the switch-off is more than 10 % below its target."""
    return np.asarray(omega_nut) < SWITCH_OFF_SPEED_FRACTION * omega_target


def damped_enough(zeta, zeta_min=ZETA_MIN):
    """Whether the smallest damping ratio of the closed-loop poles is at least ``zeta_min``."""
    return np.asarray(zeta) >= zeta_min


@dataclass(frozen=True)
class GainRange:
    """Where a gain is tuned: the slider's range and the automatic tuning's search range.

    The search range lies within the slider's: the slider lets a student explore far off, up to
    designs that break every limit; the search covers where feasible designs can lie.

    Parameters
    ----------
    name : str
        Gain name (``k_p``, ``k_d``, ``k_i``).
    unit : str
        Its unit.
    lo, hi : float
        The slider's range. A range from 0 (P control: ``k_d = 0``, ``k_i = 0``) has a slider
        position for exactly 0 and a log scale from ``floor`` up.
    log : bool
        Whether the automatic tuning searches on a log scale (a gain that spans decades).
    search : (float, float)
        The automatic tuning's range.
    floor : float, optional
        For a range from 0: the smallest nonzero slider value (default ``hi / 1000``).
    """

    name: str
    unit: str
    lo: float
    hi: float
    log: bool = True
    search: tuple = ()
    floor: float | None = None

    def __post_init__(self):
        if not 0 <= self.lo < self.hi or (self.log and self.lo <= 0 and not self.search):
            raise ValueError(f"GainRange {self.name}: expected 0 <= lo < hi, got "
                             f"[{self.lo}, {self.hi}]")
        search = self.search or (self.lo, self.hi)
        if not self.lo <= search[0] < search[1] <= self.hi:
            raise ValueError(f"GainRange {self.name}: the search range {search} must lie within "
                             f"the slider's [{self.lo}, {self.hi}]")
        object.__setattr__(self, "search", tuple(search))
        if self.lo == 0 and self.floor is None:
            object.__setattr__(self, "floor", self.hi / 1000)

    @property
    def log_range(self) -> tuple[float, float]:
        """The slider's log-scaled part: ``(lo, hi)``, or ``(floor, hi)`` for a range from 0."""
        return (self.floor, self.hi) if self.lo == 0 else (self.lo, self.hi)


#: Sane ranges of the controller gains; outside them a value is almost surely a unit mistake.
GAIN_SANITY = {"k_p": (0.0, 1e3),      # [V·s/rad]
               "k_d": (0.0, 1.0),      # [V·s²/rad]
               "k_i": (0.0, 1e5)}      # [V/rad]

_KP, _KD, _KI = "V·s/rad", "V·s²/rad", "V/rad"

#: The gain ranges of each tuned loop: task 3 (PD), 7 (PI rundown), 9 (PI clamping, tool fixed;
#: k_i = 0 gives the P controller) and 11 (PI clamping, the operator holding the tool).
TUNING_RANGES = {
    "task03": (GainRange("k_p", _KP, 1e-2, 20.0, True, (0.05, 5.0)),
               # k_d reaches exactly 0 (P control); the tuning searches it on a linear grid
               GainRange("k_d", _KD, 0.0, 1e-3, False, (0.0, 1e-3), floor=1e-6)),
    "task07": (GainRange("k_p", _KP, 1e-3, 2.0),
               GainRange("k_i", _KI, 1e-2, 1e4)),
    "task09": (GainRange("k_p", _KP, 1e-3, 5.0),
               GainRange("k_i", _KI, 0.0, 200.0, False, floor=0.1)),
    "task11": (GainRange("k_p", _KP, 1e-3, 2.0),
               GainRange("k_i", _KI, 1e-2, 1e4)),
}


def tuning_range(task: str, gain: str) -> GainRange:
    """The :class:`GainRange` of ``gain`` in the loop of ``task`` (e.g. ``'task09', 'k_i'``)."""
    try:
        return next(g for g in TUNING_RANGES[task] if g.name == gain)
    except (KeyError, StopIteration):
        raise KeyError(f"no tuning range for {task}.{gain}; known: "
                       f"{[f'{t}.{g.name}' for t, gs in TUNING_RANGES.items() for g in gs]}") \
            from None
