"""Gear-ratio design explorer (task 15): what the ratio trades, with the drive re-derived per ratio.

For each stage ratio ``n_s`` (two equal planetary stages, total ``n = n_s^2``, as in task 5) the
workbook's parameters are rebuilt — the gear's inertias at the motor and the nut (Roos' model),
the total ratio — and the PI gains are re-derived by the task 7 rule (pole-zero cancellation on
the rundown model's mechanical pole, the same closed-loop time constant), so every ratio is
judged with a controller designed for it, not with the gains of n = 81. Then:

* torque capacity at the nut (rated motor torque x n) and free speed at the nut (24 V);
* one tightening with the operator holding the tool (task 11's model, the reduced target, the
  design friction): clamping time, energy per clamping phase (the ledger, task 12), tightenings
  per battery charge, and the largest tool angle the operator feels (overrun and rebound
  included);
* the whole tightening time: the run-down at 80 % of the nut's free speed over the mean number of
  free turns, plus the clamping phase.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import drivetrain as dtm
from . import energy, gearbox, motor, tightening
from .checks import ParameterError
from .controllers import pi_by_cancellation

__all__ = ["gear_variant", "RatioPoint", "explore", "TAU_CL", "RUNDOWN_FRACTION"]

#: Closed-loop time constant of the PI rule [s] (task 7's choice).
TAU_CL = 2e-3
#: Run-down speed as a fraction of the nut's free speed at 24 V (a margin for load and control).
RUNDOWN_FRACTION = 0.8


def gear_variant(P, n_stage: float):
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
    T_capacity: float        # rated motor torque x n [N·m]
    omega_free_nut: float    # no-load nut speed at 24 V [rad/s]
    t_clamp: float           # clamping phase to the switch-off [s]
    t_rundown: float         # run-down over the mean free turns [s]
    E_clamp: float           # electrical energy of the clamping phase [J]
    tightenings: float       # per battery charge
    tool_angle_max: float    # largest |tool angle| felt by the operator [rad]
    u_max: float             # [V]
    i_max: float             # [A]
    reached: bool

    @property
    def t_total(self) -> float:
        return self.t_rundown + self.t_clamp


def explore(P, n_stages) -> list[RatioPoint]:
    """The figures of each stage ratio in ``n_stages``."""
    _, omega_free = motor.steady_state(P.motor, P.U_max)
    turns = (P.si("rundown.turns_low") + P.si("rundown.turns_high")) / 2
    out = []
    for n_s in np.asarray(n_stages, float):
        Q = gear_variant(P, n_s)
        K = dtm.steady_speeds(Q.motor, Q.drivetrain, 1.0)[0]
        gains = pi_by_cancellation(K, tightening.rundown_time_constant(Q), TAU_CL)
        run = tightening.held_clamp_run(Q, gains, energy=True)
        after = tightening.rebound(Q, run) if run.stop.reached else None
        led = energy.ledger(run)
        theta = np.max(np.abs(run["theta"]))
        if after is not None:
            theta = max(theta, float(np.max(np.abs(after["theta"]))))
        w_free_nut = float(gearbox.free_speed(Q.gear.n_total, omega_free))
        out.append(RatioPoint(
            n_s, Q.gear.n_total, gains.k_p, gains.k_i,
            float(gearbox.torque_capacity(Q.gear.n_total, Q.ratings.M_H)), w_free_nut,
            run.stop.t, turns / (RUNDOWN_FRACTION * w_free_nut), led.E_el,
            float(energy.tightenings_per_charge(Q.battery, led.E_el,
                                                Q.si("task12.other_phases_share"))),
            float(theta), float(np.max(np.abs(run["u"]))), float(np.max(np.abs(run["i"]))),
            bool(run.stop.reached)))
    return out
