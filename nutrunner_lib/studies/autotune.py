"""Constrained automatic tuning (task 14): the fastest gains within the limits.

The tuning is a vectorised sweep — this problem's counterpart of MATLAB's ``pidtune``. For each
loop, a grid of gain pairs is simulated at once and every pair is judged against the same
limits as the sliders: no overshoot (or a stated bound), never more than 24 V (for the PI
loops: the voltage never reaches its limit, so the controller never saturates), never more than
the current limit, plus what the task asks (task 9: the torque target reached, the nut speed at
switch-off within 10 % of the target). Among the feasible pairs the fastest wins; a second,
finer grid around it refines the answer. "Fastest" per task:

* task 3 (PD, step reference): the 10–90 % rise time of the speed;
* task 7 (PI rundown, smooth ramp): the largest tracking error of the nut speed — the loop that
  follows the ramp most closely;
* task 9 (PI clamping with the torque stop): the time to the switch-off.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError
from ..controllers import limits
from ..controllers.limits import HORIZON_RAMPS, ZETA_MIN
from ..models import bolt as boltm
from ..params import Parameters
from ..sim import batch
from ..sim.exact import expm

__all__ = ["Tuned", "pd_sweep", "tune_pd", "tune_rundown", "tune_clamp", "refine",
           "min_damping", "damping_ratio", "ZETA_MIN", "search_bounds"]

# ZETA_MIN (controllers.limits): without a damping requirement "fastest" drifts to extreme
# gains where the objective is flat.


def search_bounds(task: str) -> tuple:
    """The search ranges and scales of the two gains of ``task`` (controllers.limits)."""
    gains = [g for g in limits.TUNING_RANGES[task]]
    return tuple(g.search for g in gains), tuple(g.log for g in gains)


def min_damping(fam, k_p, k_i, k_nut):
    """Smallest damping ratio ``-Re(s)/|s|`` of the linear closed loop's poles, per gain pair.

    Poles at the origin — the rundown's free nut angle, the exosystem — are left out.
    """
    c0, cp, ci, cn, _ = fam.drive[1]
    d = fam.n + 1
    A = (c0 + k_p[:, None, None] * cp + k_i[:, None, None] * ci
         + np.asarray(k_nut, float).reshape(-1, 1, 1) * cn)[:, :d, :d]
    return damping_ratio(np.linalg.eigvals(A))


def damping_ratio(poles):
    """Smallest damping ratio ``-Re(s)/|s|`` of poles (last axis), except those at the origin.

    A pole counts as at the origin if its magnitude is below 1e-6 of the largest.
    """
    lam = np.asarray(poles)
    big = np.abs(lam) > 1e-6 * np.max(np.abs(lam), axis=-1, keepdims=True)
    zeta = np.where(big, -lam.real / np.maximum(np.abs(lam), 1e-300), np.inf)
    return zeta.min(axis=-1)


@dataclass(frozen=True)
class Tuned:
    """The result of a constrained sweep."""

    task: str
    names: tuple             # gain names, e.g. ('k_p', 'k_d')
    best: dict | None        # the fastest feasible gains; None: no pair meets every limit
    objective: float         # its objective value (unit in ``objective_name``; nan: none)
    objective_name: str
    grid: dict               # name -> the last grid's values (2-D arrays)
    values: np.ndarray       # objective on the last grid (nan where infeasible)
    feasible: np.ndarray     # bool, last grid
    evaluated: int           # gain pairs simulated in all stages
    coarse: tuple            # (grid dict, values, feasible) of the first stage

    @property
    def found(self) -> bool:
        """Whether some gain pair in the tuning ranges meets every limit."""
        return self.best is not None


def _axis(lo, hi, n, log):
    return np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)


def _pick(A, B, vals, tie, prefer=None):
    """Index of the choice: the best objective, or with ``tie > 0`` the best-damped near it.

    With ``tie > 0`` — where the objective is flat — the choice is the point with the largest
    ``prefer`` (the best-damped) among the feasible points within ``tie`` (relative) of the best.
    """
    best = np.nanmin(vals)
    if tie == 0 or prefer is None:
        return np.unravel_index(np.nanargmin(vals), vals.shape)
    near = np.isfinite(vals) & (vals <= best * (1 + tie) + 1e-300)
    return np.unravel_index(np.argmax(np.where(near, prefer, -np.inf)), vals.shape)


def refine(evaluate, names, bounds, logs, n=(100, 100), zoom=(40, 40), tie=0.0):
    """Two-stage grid search of ``evaluate(a, b) -> (objective, feasible, prefer)`` on arrays.

    A coarse grid over ``bounds``, then a finer one two coarse steps either side of the choice.
    The choice is the fastest, or with ``tie > 0`` the one with the largest ``prefer`` within
    ``tie`` of the fastest. Where no point of the coarse grid is feasible (a design whose limits
    no gains in the ranges can meet, e.g. a current limit below what the target needs), the
    choice is ``(None, nan)`` and the coarse grid stands for both stages.
    """
    a = _axis(*bounds[0], n[0], logs[0])
    b = _axis(*bounds[1], n[1], logs[1])
    A, B = np.meshgrid(a, b, indexing="ij")
    obj, ok, pref = evaluate(A.ravel(), B.ravel())
    obj, ok, pref = obj.reshape(A.shape), ok.reshape(A.shape), pref.reshape(A.shape)
    vals = np.where(ok, obj, np.nan)
    coarse = ({names[0]: A, names[1]: B}, vals, ok)
    if not ok.any():
        return (None, np.nan), coarse, A.size, coarse
    i, j = _pick(A, B, vals, tie, pref)
    new_bounds = []
    for c, (lo, hi), log, axis in zip((A[i, j], B[i, j]), bounds, logs, (a, b), strict=True):
        step = np.max(np.diff(np.log(axis) if log else axis))
        if log:
            new_bounds.append((max(lo, c * np.exp(-2 * step)), min(hi, c * np.exp(2 * step))))
        else:
            new_bounds.append((max(lo, c - 2 * step), min(hi, c + 2 * step)))
    a2 = _axis(*new_bounds[0], zoom[0], logs[0])
    b2 = _axis(*new_bounds[1], zoom[1], logs[1])
    A2, B2 = np.meshgrid(a2, b2, indexing="ij")
    obj2, ok2, pref2 = evaluate(A2.ravel(), B2.ravel())
    obj2, ok2, pref2 = obj2.reshape(A2.shape), ok2.reshape(A2.shape), pref2.reshape(A2.shape)
    vals2 = np.where(ok2, obj2, np.nan)
    # the fine grid's choice, within the tie of the best objective over both grids
    best_all = min(np.nanmin(vals), np.nanmin(vals2)) if ok2.any() else np.nanmin(vals)
    vals2 = np.where(vals2 <= best_all * (1 + tie), vals2, np.nan)
    if np.isfinite(vals2).any():
        i2, j2 = _pick(A2, B2, vals2, tie, pref2)
        best = {names[0]: float(A2[i2, j2]), names[1]: float(B2[i2, j2])}, float(vals2[i2, j2])
    else:
        best = {names[0]: float(A[i, j]), names[1]: float(B[i, j])}, float(vals[i, j])
    return best, ({names[0]: A2, names[1]: B2}, vals2, ok2), A.size + A2.size, coarse


# --- task 3: PD on the full motor, vectorised exact step responses --------------------------

def pd_sweep(P: Parameters, k_p, k_d, t_end=6e-3, steps=1200):
    """Step responses of the PD loop for arrays of gains, exact (stacked matrix exponentials).

    Returns a dict of arrays: ``rise`` 10–90 % [s] (nan if not reached by ``t_end``),
    ``overshoot`` [%] against the loop's own final value, ``u_max`` [V], ``i_max`` [A],
    ``final`` [rad/s], ``complex`` (complex poles: overshoot in theory).
    """
    m, r = P.motor, P.omega_ref
    k_p, k_d = np.broadcast_arrays(np.asarray(k_p, float), np.asarray(k_d, float))
    k_p, k_d = k_p.ravel(), k_d.ravel()
    if np.any(~(k_p > 0)) or np.any(~(k_d >= 0)):
        raise ParameterError("pd_sweep: expected k_p > 0 and k_d >= 0 for every pair")
    N = k_p.size
    # states (i, omega, r): L i' = u - R i - k_E w, J w' = k_M i - b w,
    # u = k_p (r - w) - k_d w' = k_p (r - w) - k_d (k_M i - b w)/J
    ui = -k_d * m.k_M / m.J
    uw = -k_p + k_d * m.b / m.J
    A = np.zeros((N, 3, 3))
    A[:, 0, 0] = (ui - m.R) / m.L
    A[:, 0, 1] = (uw - m.k_E) / m.L
    A[:, 0, 2] = k_p / m.L
    A[:, 1, 0] = m.k_M / m.J
    A[:, 1, 1] = -m.b / m.J
    h = t_end / steps
    Phi = expm(A * h)
    x = np.zeros((N, 3))
    x[:, 2] = r
    a0 = m.R * m.b + m.k_M * (m.k_E + k_p)
    final = k_p * m.k_M * r / a0
    a2, a1 = m.L * m.J, m.L * m.b + m.R * m.J + k_d * m.k_M
    cplx = a1 ** 2 < 4 * a2 * a0
    w_max = np.zeros(N)
    u_max = np.abs(k_p * r)                     # at t = 0+ (i = w = 0)
    i_max = np.zeros(N)
    t10, t90 = np.full(N, np.nan), np.full(N, np.nan)
    w_prev = np.zeros(N)
    for k in range(1, steps + 1):
        x = np.einsum("nij,nj->ni", Phi, x)
        w = x[:, 1]
        u = ui * x[:, 0] + uw * w + k_p * r
        np.maximum(u_max, np.abs(u), out=u_max)
        np.maximum(i_max, np.abs(x[:, 0]), out=i_max)
        np.maximum(w_max, w, out=w_max)
        for level, store in ((0.1, t10), (0.9, t90)):
            cross = np.isnan(store) & (w >= level * final)
            if np.any(cross):
                frac = (level * final[cross] - w_prev[cross]) / (w[cross] - w_prev[cross])
                store[cross] = (k - 1 + frac) * h
        w_prev = w
    return {"rise": t90 - t10, "overshoot": np.maximum(w_max / final - 1, 0) * 100,
            "u_max": u_max, "i_max": i_max, "final": final, "complex": cplx}


def tune_pd(P: Parameters, overshoot_pct=0.0, n=(100, 100)) -> Tuned:
    """Task 3: the fastest PD gains (rise time) within the limits.

    The limits: overshoot <= the bound ``overshoot_pct`` [%], u <= U_max and i <= I_max.
    """
    def evaluate(kp, kd):
        s = pd_sweep(P, kp, kd)
        # no overshoot means real poles (a second-order loop without zero overshoots, however
        # little, exactly when its poles are complex); a bound is checked on the samples
        shape = ~s["complex"] if overshoot_pct == 0 else \
            ~limits.overshoots(s["overshoot"], overshoot_pct)
        ok = shape & ~limits.voltage_exceeded(s["u_max"], P.U_max) & \
            ~limits.current_exceeded(s["i_max"], P.I_max) & np.isfinite(s["rise"])
        return s["rise"], ok, np.zeros_like(s["rise"])
    bounds, logs = search_bounds("task03")
    best, (grid, vals, ok), count, coarse = refine(evaluate, ("k_p", "k_d"), bounds, logs, n)
    return Tuned("task 3", ("k_p", "k_d"), best[0], best[1], "rise time 10-90 % [s]", grid,
                 vals, ok, count, coarse)


# --- tasks 7 and 9: the PI loops through the vectorised route ---------------------------------

def tune_rundown(P: Parameters, overshoot_pct=0.0, n=(100, 100), tie=0.01,
                 zeta_min=ZETA_MIN) -> Tuned:
    """Task 7: the PI gains whose nut speed follows the ramp most closely, within the limits.

    "Most closely" is by the largest tracking error; the limits: no overshoot, no voltage
    saturation, i <= I_max, every closed-loop pole damped by at least ``zeta_min`` and no
    steady-state error left at the end of the run (three ramp times, as task 7's single run:
    the sweep's samples land on that end). The error levels off at high gains, so the choice is
    the best-damped pair within ``tie`` (1 %) of the smallest error.
    """
    fam = batch.tool_fixed_family(P)
    target = P.design.task07.omega_ref
    never = batch.Strategy("torque", T_target=1e9)
    t_end = 3 * P.design.task07.t_acc                # tightening.rundown_run's end
    step = batch.step_landing_on(fam, t_end)

    def evaluate(kp, ki):
        b = batch.run_batch(fam, kp, ki, 0.0, never, t_max=t_end, coast=False, step=step)
        zeta = min_damping(fam, kp, ki, 0.0)
        ok = (b.outcome == "not reached") & ~limits.voltage_reached(b.u_max, P.U_max) & \
            ~limits.current_exceeded(b.i_max, P.I_max) & \
            ~limits.overshoots(limits.overshoot_pct(b.omega_nut_max, target), overshoot_pct) & \
            limits.damped_enough(zeta, zeta_min) & ~limits.steady_error_left(b.track_end)
        return b.track_max, ok, zeta
    bounds, logs = search_bounds("task07")
    best, (grid, vals, ok), count, coarse = refine(evaluate, ("k_p", "k_i"), bounds, logs, n,
                                                   tie=tie)
    return Tuned("task 7", ("k_p", "k_i"), best[0], best[1],
                 "largest nut tracking error [rad/s]", grid, vals, ok, count, coarse)


def tune_clamp(P: Parameters, overshoot_pct=0.0, n=(100, 100), tie=1e-3,
               zeta_min=ZETA_MIN) -> Tuned:
    """Task 9: the PI gains that reach the torque target soonest, within the limits.

    The limits: no overshoot of the nut speed, no voltage saturation, i <= I_max and the nut
    speed at switch-off within 10 % of its target (the slider's limits), every closed-loop pole
    damped by at least ``zeta_min``. The time hardly depends on the gains once the speed holds,
    so the choice is the best-damped pair within ``tie`` (0.1 %) of the soonest.
    """
    fam = batch.tool_fixed_family(P)
    target = P.design.task09.omega_ref
    k_nut = boltm.nut_stiffness(dataclasses.replace(P.bolt, mu=0.0))
    stop = batch.Strategy("torque", T_target=P.design.task09.T_target)

    def evaluate(kp, ki):
        b = batch.run_batch(fam, kp, ki, k_nut, stop, t_max=max(10.0, HORIZON_RAMPS * fam.t_acc),
                            coast=False)
        w_stop = np.where(b.outcome == "stopped", b.x_stop[:, fam.w_nut], 0.0)
        zeta = min_damping(fam, kp, ki, k_nut)
        ok = (b.outcome == "stopped") & ~limits.voltage_reached(b.u_max, P.U_max) & \
            ~limits.current_exceeded(b.i_max, P.I_max) & \
            ~limits.overshoots(limits.overshoot_pct(b.omega_nut_max, target), overshoot_pct) & \
            ~limits.speed_low_at_switch_off(w_stop, target) & limits.damped_enough(zeta, zeta_min)
        return b.t_stop, ok, zeta
    bounds, logs = search_bounds("task09")
    best, (grid, vals, ok), count, coarse = refine(evaluate, ("k_p", "k_i"), bounds, logs, n,
                                                   tie=tie)
    return Tuned("task 9", ("k_p", "k_i"), best[0], best[1], "time to switch-off [s]", grid,
                 vals, ok, count, coarse)
