"""Gear-ratio design explorer (task 15): what the ratio trades, with the drive re-derived per ratio.

For each stage ratio ``n_s`` (two equal planetary stages, total ``n = n_s^2``, as in task 5) the
workbook's parameters are rebuilt — the gear's inertias at the motor and the nut (Roos' model),
the total ratio — and the PI gains are re-derived by the task 7 rule (pole-zero cancellation on
the rundown model's mechanical pole, the same closed-loop time constant), so every ratio is
judged with a controller designed for it, not with the gains of n = 81. Then:

* torque capacity at the nut (the motor's stall torque at 24 V, ``M_H``, times n — lossless, as
  in task 5) and the no-load speed at the nut;
* one clamping phase with the operator holding the tool (task 11's model, the reduced target,
  the design friction), on the exact route: its time, its electrical energy ``∫ u i dt``
  (exact per mode; task 12's ledger on the solver route gives the same to ~1e-9, a test) and
  the largest tool angle the operator feels (overrun and rebound included);
* the run-down, in steady state: at 80 % of the highest nut speed the drive reaches at 24 V *with
  its dampers* (motor friction, transmission and nut damping — the nut damping alone takes
  ``d_j omega`` at the nut), over the mean number of free turns: its time and its electrical
  energy ``u i t`` (the acceleration's share is neglected);
* tightenings per battery charge with both energies — computed, instead of the assignment's
  rule of thumb (run-down and alignment = the clamping energy again) that task 12 uses.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError, require
from ..controllers.limits import HORIZON_RAMPS
from ..controllers.pi import pi_by_cancellation
from ..models import drivetrain as dtm
from ..models import energy, gearbox, motor
from ..params import Parameters
from . import tightening

__all__ = ["gear_variant", "RatioPoint", "explore", "RUNDOWN_FRACTION", "Rundown",
           "rundown_energy"]

#: Run-down voltage as a fraction of 24 V: the speed 80 % of the damped maximum (a margin for
#: load and control).
RUNDOWN_FRACTION = 0.8


def gear_variant(P: Parameters, n_stage: float) -> Parameters:
    """``P`` with two planetary stages of ratio ``n_stage`` (inertias and ratio rebuilt)."""
    if not (np.isfinite(n_stage) and 1 < n_stage <= P.gear.n_stage_max):
        raise ParameterError(f"gear_variant: n_stage = {n_stage!r}: expected a stage ratio in "
                             f"(1, {P.gear.n_stage_max:g}] (gear.n_stage_max)")
    gear = dataclasses.replace(P.gear, n_stage=float(n_stage))
    J_1, J_2 = dtm.total_inertias(dtm.inertia_budget(P.motor.J, P.stage, gear.n_stage,
                                                     P.output))
    d = dataclasses.replace(P.drivetrain, J_1=J_1, J_2=J_2, n=gear.n_total)
    return dataclasses.replace(P, gear=gear, drivetrain=d)


@dataclass(frozen=True)
class RatioPoint:
    """One ratio's figures (SI)."""

    n_stage: float
    n_total: float
    k_p: float
    k_i: float
    T_capacity: float        # stall torque M_H x n, lossless [N·m]
    omega_free_nut: float    # no-load nut speed at 24 V (motor without load) [rad/s]
    omega_rundown: float     # run-down nut speed: 80 % of the damped maximum at 24 V [rad/s]
    t_clamp: float           # clamping phase to the switch-off [s]
    t_rundown: float         # run-down over the mean free turns [s]
    E_clamp: float           # electrical energy of the clamping phase [J]
    E_rundown: float         # electrical energy of the run-down [J]
    tightenings: float       # per battery charge (run-down + clamping, both computed)
    tightenings_rule: float  # per charge by task 12's rule (run-down = clamping energy)
    tool_angle_max: float    # largest |tool angle| felt by the operator [rad]
    u_max: float             # [V]
    i_max: float             # [A]
    reached: bool            # the target reached, and within the current limit's torque
    why_not: str = ""        # where not reached: "stalls", or "current limit"

    @property
    def t_total(self) -> float:
        """Time of a whole tightening [s]: the run-down plus the clamping phase."""
        return self.t_rundown + self.t_clamp


@dataclass(frozen=True)
class Rundown:
    """The run-down of one design in steady state (SI)."""

    u: float                 # motor voltage [V]: RUNDOWN_FRACTION of U_max, or a given speed's
    omega_nut: float         # nut speed [rad/s]
    current: float           # [A]
    turns: float             # free turns of the nut (revolutions): the estimates' mean
    t: float                 # time over the free turns [s]
    E: float                 # electrical energy u i t [J]


def rundown_energy(P: Parameters, omega_nut: float | None = None) -> Rundown:
    """The run-down of ``P``'s drive, in steady state.

    At the nut speed ``omega_nut`` [rad/s] (the tool's run-down reference, task 7's), or by
    default at :data:`RUNDOWN_FRACTION` of its supply (the explorer's run-down at every ratio),
    over the mean number of free turns of the estimates' range; the acceleration's share is
    neglected. Speeds are linear in the voltage.
    """
    turns = (P.design.task13.turns_low + P.design.task13.turns_high) / 2
    if omega_nut is None:
        u = RUNDOWN_FRACTION * P.U_max
    else:
        omega_nut = require("omega_nut", omega_nut, "positive", "rundown_energy")
        u = omega_nut / dtm.steady_speeds(P.motor, P.drivetrain, 1.0)[1]
        if u > P.U_max:
            raise ParameterError(f"rundown_energy: omega_nut = {omega_nut:g} rad/s needs "
                                 f"{u:.4g} V: expected a nut speed the supply U_max = "
                                 f"{P.U_max:g} V reaches")
    w1, w2 = dtm.steady_speeds(P.motor, P.drivetrain, u)
    i = (u - P.motor.k_E * w1) / P.motor.R
    t = turns / w2
    return Rundown(u, float(w2), float(i), turns / (2 * np.pi), float(t), float(u * i * t))


def explore(P: Parameters, n_stages) -> list[RatioPoint]:
    """The figures of each stage ratio in ``n_stages``.

    A ratio reaches the target where its run switches off and the current limit lets the
    drive hold the target: at most ``n k_M I_max`` at the nut (at rest, where the motor's
    friction takes nothing). The run itself is not current-limited, so below that torque its
    tightening draws more than ``I_max``; it is then counted as not reached ("current limit").
    """
    n_stages = np.atleast_1d(np.asarray(n_stages, float))
    if n_stages.size == 0:
        raise ParameterError("explore: n_stages is empty; expected at least one stage ratio")
    _, omega_free = motor.steady_state(P.motor, P.U_max)
    out = []
    # the clamping takes well under a second at its reference speed: 2 s, or a few times a
    # student's long acceleration of the reference
    horizon = max(2.0, HORIZON_RAMPS * P.design.task07.t_acc)
    for n_s in np.asarray(n_stages, float):
        Q = gear_variant(P, n_s)
        K = dtm.steady_speeds(Q.motor, Q.drivetrain, 1.0)[0]
        gains = pi_by_cancellation(K, tightening.rundown_time_constant(Q),
                                   P.design.task07.tau_cl)
        # the exact route: 20x quicker than the solver's ledger, the same energy to ~1e-9
        run = tightening.held_clamp_run(Q, gains, t_max=horizon, method="exact",
                                        electrical_energy=True)
        after = tightening.rebound(Q, run) if run.stop.reached else None
        E_el = float(run.result.info["E_el"])
        theta = np.max(np.abs(run["theta"]))
        if after is not None:
            theta = max(theta, float(np.max(np.abs(after["theta"]))))
        w_free_nut = float(gearbox.free_speed(Q.gear.n_total, omega_free))
        rd = rundown_energy(Q)
        T_current = gearbox.torque_capacity(Q.gear.n_total, Q.motor.k_M * P.I_max)
        why = "stalls" if not run.stop.reached else \
            "current limit" if T_current < P.design.task10.T_target_reduced else ""
        out.append(RatioPoint(
            n_s, Q.gear.n_total, gains.k_p, gains.k_i,
            float(gearbox.torque_capacity(Q.gear.n_total, Q.ratings.M_H)), w_free_nut,
            rd.omega_nut, run.stop.t, rd.t, E_el, rd.E,
            float(energy.tightenings_per_charge(Q.battery, E_el + rd.E, 0.0)),
            float(energy.tightenings_per_charge(Q.battery, E_el,
                                                Q.design.task12.other_phases_share)),
            float(theta), float(np.max(np.abs(run["u"]))), float(np.max(np.abs(run["i"]))),
            not why, why))
    return out
