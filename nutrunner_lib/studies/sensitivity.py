"""Which estimates matter (task 16): every headline result's sensitivity to every estimate.

The workbook labels its estimates in ``data/parameters.toml`` — the assumptions (``source =
"assumption"``: the gear geometry, shafts and socket, the battery mass, the scatter of task 13,
...) and the operator's hand-arm data (a labelled SUBSTITUTE for the values the assignment asks
for) — and each states a plausible range with its reasoning. The design's thread friction
``bolt.mu`` has the typical range of the data. These are the study's *inputs*
(:func:`inputs`). The study

* perturbs each input to the ends of its range, one at a time (:func:`one_at_a_time`), and
  recomputes the headline results (:data:`RESULTS`): their values at both ends and the
  elasticity, the relative change of the result over the relative change of the input across
  the range in logarithms, ``ln(y_high / y_low) / ln(x_high / x_low)`` (a power law
  ``y ~ x^a`` gives ``a`` over any range, and reciprocal results opposite elasticities); and
  which conclusions of the workbook flip within the range;
* draws all inputs together (:func:`monte_carlo`: uniform within each range, a seed from
  ``data/``): the spread of each result and the share of draws in which each conclusion
  (:data:`CONCLUSIONS`) holds.

A design is a whole rebuild of the parameters (:func:`nutrunner_lib.params.variant`): a new gear
geometry gives new inertias, a new battery or operator mass a new hold, as when loading
``data/``. The design choices (gains, ratio, targets) stay as ``data/design.toml`` has them: the
question is whether the tool *as designed* still does what the workbook concludes when an
estimate is off. A perturbation outside a stated range is refused (:func:`perturb`).

The results come from the functions the task notebooks use: the closed forms of tasks 6 and 8,
the rundown step of task 6 (exact on the notebook's grid, vectorised), the clamping runs of
tasks 9, 10 and 11 by the vectorised route (:mod:`nutrunner_lib.sim.batch`, one stacked family
of plants), the held tool's overrun and rebound (the batch's coast, then
:func:`~nutrunner_lib.studies.tightening.locked_nut_matrix`), and the electrical energy
``∫ u i dt`` of the clamping phase, integrated exactly step by step (Van Loan's formula for the
quadratic form). :func:`headline` computes the same results for one design through the
notebooks' scalar routes (solver with the energy ledger, :func:`~.tightening.rebound`); the
tests hold the two against each other. A run that does not reach its target gives no number: its
results are NaN, flagged as not reached, and every elasticity or spread that would need them
says so.
"""
from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError, require
from ..controllers import limits
from ..models import bolt as boltm
from ..models import drivetrain as dtm
from ..models import energy, human
from ..params import Parameters, variant
from ..sim import batch
from ..sim.exact import expm, hermite_peak
from ..sim.metrics import time_to_fraction
from ..sim.solver import time_grid
from . import tightening
from .share import once_object

__all__ = ["Result", "RESULTS", "RUNS", "Conclusion", "CONCLUSIONS", "Input", "inputs",
           "plausible_range", "perturb", "Evaluation", "evaluate", "headline", "OneAtATime",
           "one_at_a_time", "MonteCarlo", "monte_carlo", "Study", "study", "study_of",
           "FRICTION_KEY",
           "REBOUND_WINDOW", "STEPS", "NEGLIGIBLE", "overall_ranking", "findings"]


@dataclass(frozen=True)
class Result:
    """A headline result of the workbook that the study follows."""

    name: str        # short name, used in the key results: task16.elasticity.<name>.<input>
    label: str
    unit: str        # SI
    task: str
    key: str         # the key-results entry it reproduces ("" if the table has none)
    run: str | None  # the torque-stopped run it needs (None: a closed form or the rundown)
    whole: bool = False  # the key rounds it down to a whole number; the study keeps it exact
    remark: str = ""     # how the study's route differs from the key's, where it does


#: The headline results, in the order of the tasks.
RESULTS = (
    Result("T_stall_nut", "stall torque at the nut (24 V)", "N·m", "8", "task08.T_nut_24V",
           None),
    Result("omega_motor_1V", "motor speed after a 1 V step", "rad/s", "6",
           "task06.omega_motor_1V", None),
    Result("omega_nut_1V", "nut speed after a 1 V step", "rad/s", "6", "task06.omega_nut_1V",
           None),
    Result("tau_rundown", "rundown time constant", "s", "6", "task06.tau_mech", None),
    Result("t_stop", "switch-off time (25 N·m, PI, no friction)", "s", "9",
           "task09.pi.t_stop", "task09"),
    Result("angle_stop", "nut angle at switch-off (25 N·m)", "rad", "9",
           "task09.pi.angle_stop", "task09"),
    Result("F_target", "bolt force at the reduced target", "N", "10", "", "task10"),
    Result("stress_target", "bolt stress at the reduced target", "Pa", "10",
           "task10.stress_reduced", "task10"),
    Result("tool_angle_max", "largest tool angle with the operator", "rad", "11",
           "task11.tool_angle_max", "task11",
           remark="the study locates the largest angle between its exact samples; the key "
                  "takes the largest sample of the solver's output grid"),
    Result("E_tightening", "electrical energy of one clamping phase", "J", "12",
           "task12.E_tightening", "task11"),
    Result("n_tightenings", "tightenings per battery charge", "-", "12",
           "task12.n_tightenings", "task11", whole=True),
)
_RESULT = {r.name: r for r in RESULTS}

#: The torque-stopped runs behind the results.
RUNS = {"task09": "task 9: PI at the 25 N·m target, no thread friction, tool fixed",
        "task10": "task 10: the reduced target with the design friction, tool fixed",
        "task11": "task 11: the reduced target, the operator holding the tool"}


@dataclass(frozen=True)
class Conclusion:
    """A conclusion of the workbook that the study checks in every design."""

    name: str
    label: str


#: The conclusions of the workbook, judged per design.
CONCLUSIONS = (
    Conclusion("reaches_target", "every torque-stopped run reaches its target (tasks 9, 10, 11)"),
    Conclusion("below_yield", "with the reduced target and the operator holding the tool, "
                              "the bolt ends below yield (equivalent stress after the overrun "
                              "below R_p0.2)"),
    Conclusion("within_utilisation", "with the reduced target and the operator holding the "
                                     "tool, the bolt's equivalent stress after the overrun stays "
                                     "within task 10's utilisation of the yield strength, "
                                     "ν·R_p0.2 (design.toml task10.yield_fraction)"),
    Conclusion("within_limits", "every run stays below the voltage limit (no saturation) and "
                                "within the current limit"),
    Conclusion("tool_angle_bound", "the largest tool angle stays under the stated bound "
                                   "(design.toml task16.tool_angle_bound)"),
    Conclusion("stage_ratio_practical", "the chosen stage ratio is within the practical limit "
                                        "(gear.n_stage <= gear.n_stage_max)"),
)
_CONCLUSION = {c.name: c for c in CONCLUSIONS}

#: The design's thread friction: a design value whose plausible range is the typical range of
#: the data (bolt.mu_low to bolt.mu_high).
FRICTION_KEY = "bolt.mu"
#: The rebound is followed this long after the switch-off [s], as
#: :func:`~nutrunner_lib.studies.tightening.rebound` does by default.
REBOUND_WINDOW = 1.0
#: Exact steps per stage of the held run's second pass (the ramp, the drive to the switch-off,
#: the overrun, the rebound): the solution is exact at any step; the step only bounds how
#: finely the tool angle's extrema are bracketed (each is then located on a cubic through the
#: exact angle and speed at both ends of its step).
STEPS = {"ramp": 200, "drive": 2000, "coast": 200, "rebound": 4000}
#: Clamping runs end after this long without reaching their target [s] (clamp_run's default).
T_MAX = 20.0
#: Elasticities below this magnitude are at the level of the routes' rounding (the runs'
#: events are located to ~1e-12): the input does not move the result.
NEGLIGIBLE = 1e-6


# --- the inputs ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Input:
    """An estimate the study varies: its value and plausible range in SI."""

    key: str
    kind: str           # 'assumption', 'substitute' or 'design value'
    symbol: str
    description: str
    unit: str           # SI
    value: float
    low: float
    high: float
    reasoning: str      # why the range is plausible

    @property
    def relative_span(self) -> float:
        """``(high - low) / value``: the relative change of the input across its range."""
        return (self.high - self.low) / self.value

    @property
    def log_span(self) -> float:
        """``ln(high / low)``: the change of the input across its range, in logarithms."""
        return float(np.log(self.high / self.low))


def inputs(P: Parameters) -> tuple[Input, ...]:
    """Every estimate with a plausible range, in the order of ``data/``, then the friction.

    The estimates are the entries of ``data/parameters.toml`` that are assumptions or labelled
    substitutes (each states its range, the loader checks it); the design's thread friction
    ``bolt.mu`` varies over the typical range of the data.
    """
    out = [Input(e.key, "assumption" if e.is_assumption else "substitute", e.symbol,
                 e.description, e.si_unit, e.si_value, e.si_low, e.si_high, e.range_reasoning)
           for e in P.entries if e.has_range]
    e, f = P.entry(FRICTION_KEY), P.design.friction
    out.append(Input(FRICTION_KEY, "design value", e.symbol, e.description, e.si_unit,
                     e.si_value, f.low, f.high, "the typical range of the data (bolt.mu_low to "
                                                "bolt.mu_high)"))
    return tuple(out)


def plausible_range(P: Parameters, key: str) -> tuple[float, float] | None:
    """The stated plausible range ``(low, high)`` [SI] of ``key``; None if it states none."""
    if key == FRICTION_KEY:
        return P.design.friction.low, P.design.friction.high
    try:
        e = P.entry(key)
    except KeyError as exc:
        raise ParameterError(f"plausible_range: {exc.args[0]}") from None
    return (e.si_low, e.si_high) if e.has_range else None


def perturb(P: Parameters, changes: dict) -> Parameters:
    """``P`` with entries set to new SI values (``{key: value}``), everything derived rebuilt.

    A value outside the stated plausible range of its entry is refused (a ParameterError naming
    the key, the value and the range). Entries without a stated range (a data-sheet value, a
    design choice) may be set to any value their field allows: a what-if, not part of the
    study. The design rules (stage ratio within its limit, friction within its range) are not
    enforced here: the study judges them as conclusions.
    """
    for key, value in changes.items():
        value = require(key, value, "finite", "perturb")
        span = plausible_range(P, key)
        if span is not None and not span[0] * (1 - 1e-12) <= value <= span[1] * (1 + 1e-12):
            unit = P.entry(key).si_unit
            raise ParameterError(f"perturb: {key} = {value:.6g} {unit} is outside its stated "
                                 f"plausible range [{span[0]:.6g}, {span[1]:.6g}] {unit}; "
                                 f"widen the range in data/ (with its reasoning) to study it")
    return variant(P, changes, design_rules=False)


# --- evaluating many designs at once --------------------------------------------------------------

@dataclass(frozen=True)
class Evaluation:
    """The headline results of N designs (arrays of length N, SI units).

    ``values[result]`` is NaN where the run the result needs did not reach its target
    (``reached[run]`` False, ``outcome[run]`` says why).
    """

    values: dict         # result name -> (N,) float
    reached: dict        # run -> (N,) bool
    outcome: dict        # run -> (N,) str
    u_max: dict          # run -> (N,) largest |commanded voltage| [V]
    i_max: dict          # run -> (N,) largest |current| [A]
    stress_final: np.ndarray   # equivalent stress after the held run's overrun [Pa]
    conclusions: dict    # conclusion name -> (N,) bool
    route: np.ndarray    # per design: 'vectorised', or 'scalar' where the batch saturated

    def __len__(self):
        return self.route.size

    def row(self, j: int) -> dict:
        """The results of design ``j``: ``{result: value}``, None where not reached."""
        return {name: (None if np.isnan(v[j]) else float(v[j])) for name, v in
                self.values.items()}

    def take(self, idx) -> Evaluation:
        """The designs ``idx`` (an index array or slice) as an Evaluation of their own."""
        def cut(d):
            return {k: v[idx] for k, v in d.items()}
        return Evaluation(cut(self.values), cut(self.reached), cut(self.outcome),
                          cut(self.u_max), cut(self.i_max), self.stress_final[idx],
                          cut(self.conclusions), self.route[idx])


def _run_specs(Q: Parameters) -> dict:
    """Per run: the plant family, gains, nut stiffness, target and whether the overrun is run."""
    T_red = Q.design.task10.T_target_reduced
    return {"task09": ("fixed", Q.clamp_pi_gains, tightening.clamp_stiffness(Q, 0.0),
                       Q.design.task09.T_target, False),
            "task10": ("fixed", Q.clamp_final_gains, tightening.clamp_stiffness(Q, Q.bolt.mu),
                       T_red, False),
            "task11": ("held", Q.clamp_final_gains, tightening.clamp_stiffness(Q, Q.bolt.mu),
                       T_red, True)}


def _signature(fam: batch.Family, target: float) -> bytes:
    """What designs must share to run in one stacked batch: rows, timing, limit, target."""
    parts = [fam.T, fam.y0, np.asarray(fam.i_row[0]), np.atleast_1d(fam.i_row[1])]
    parts += [np.asarray(r) for r in fam.track] + [np.asarray(r) for rows in fam.u_c
                                                    for r in rows]
    parts.append(np.array([fam.n, fam.phi_nut, fam.w_nut, fam.t_acc, fam.U_max, target], float))
    return b"".join(np.ascontiguousarray(p, float).tobytes() for p in parts)


class _Families:
    """The clamping families of the designs, built once per distinct plant."""

    def __init__(self):
        self.cache = {}
        self.checked = False

    def get(self, Q: Parameters, plant: str) -> batch.Family:
        key = (plant, Q.motor, Q.drivetrain, Q.clamp_reference, Q.U_max) + \
            ((Q.hold,) if plant == "held" else ())
        if key not in self.cache:
            make = batch.tool_fixed_family if plant == "fixed" else batch.held_family
            # the affinity probe once: the builder is the same for every design
            self.cache[key] = make(Q, check=not self.checked)
            self.checked = True
        return self.cache[key]


def _rundown_time_constants(designs) -> np.ndarray:
    """Task 6's time constant of each design: the rundown step, exact on the notebook's grid.

    The same grid as :func:`~nutrunner_lib.studies.tightening.rundown_step` (1 V, 0.05 s, 5 001
    points), the motor speed propagated by the exact step matrix of each design (vectorised),
    and the 63.2 % time found by the same rule (:func:`~nutrunner_lib.sim.metrics.
    time_to_fraction`).
    """
    N = len(designs)
    t = time_grid(0.05, 5001)
    h = t[1] - t[0]
    w1 = dtm.STATES.index("omega_1")
    A = np.zeros((N, 5, 5))
    level = np.empty(N)
    for j, Q in enumerate(designs):
        Ap, Bp = dtm.first_order_form(*dtm.mdk(Q.motor, Q.drivetrain))
        A[j, :4, :4], A[j, :4, 4] = Ap, Bp[:, 0]
        level[j] = dtm.steady_speeds(Q.motor, Q.drivetrain, 1.0)[0]
    Phi = expm(A * h)
    Y = np.zeros((N, 5))
    Y[:, 4] = 1.0                                   # the 1 V step as a constant state
    tau = np.full(N, np.nan)
    todo = np.arange(N)
    block, k0 = 256, 0
    while todo.size and k0 < t.size - 1:
        m = min(block, t.size - 1 - k0)
        Ys = _propagate_stack(Phi[todo], Y[todo], m)          # samples k0 .. k0 + m
        y = Ys[:, :, w1]
        crossed = np.any(y >= (1 - np.exp(-1)) * level[todo, None], axis=1)
        for r in np.flatnonzero(crossed):
            tau[todo[r]] = time_to_fraction(t[k0:k0 + m + 1], y[r], 1 - np.exp(-1),
                                            level[todo[r]])
        Y[todo] = Ys[:, -1]
        todo = todo[~crossed]
        k0 += m
    return tau


def _propagate_stack(Phi, Y, m):
    """``Y_k = Phi^k Y`` for k = 0..m, per system, by repeated squaring: shape (N, m+1, d)."""
    out = np.empty((Y.shape[0], m + 1, Y.shape[1]))
    out[:, 0] = Y
    filled, P = 1, Phi
    while filled < m + 1:
        take = min(filled, m + 1 - filled)
        out[:, filled:filled + take] = out[:, :take] @ np.swapaxes(P, 1, 2)
        filled += take
        if filled < m + 1:
            P = P @ P
    return out


def _step_gramian(A, Q, h):
    """``W = ∫_0^h expm(A s)^T Q expm(A s) ds`` per system: ``Y^T W Y`` integrates the form.

    Van Loan's block exponential ``expm([[-A^T, Q], [0, A]] h0)`` on a step ``h0 = h / 2^k``
    short against the fastest mode (its ``expm(-A^T h0)`` block would overflow for a stiff
    ``A`` over the whole step), then doubled ``k`` times: ``W(2s) = W(s) + Phi(s)^T W(s)
    Phi(s)``, with ``Phi(2s) = Phi(s)^2`` — a stable recursion for a stable ``A``.
    """
    N, d, _ = A.shape
    norm = float(np.max(np.abs(A).sum(axis=-1) * np.max(h)))
    k = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    h0 = h / 2.0 ** k
    C = np.zeros((N, 2 * d, 2 * d))
    C[:, :d, :d] = -np.swapaxes(A, 1, 2)
    C[:, :d, d:] = Q
    C[:, d:, d:] = A
    F = expm(C * h0[:, None, None])
    Phi = F[:, d:, d:]
    W = np.swapaxes(Phi, 1, 2) @ F[:, :d, d:]
    for _ in range(k):
        W = W + np.swapaxes(Phi, 1, 2) @ W @ Phi
        Phi = Phi @ Phi
    return 0.5 * (W + np.swapaxes(W, 1, 2))


def _sweep(A, Y, T, m, watch=None, Q=None, chunk=256):
    """Advance ``Y' = A Y`` (stacked) over ``[0, T]`` (per system) in ``m`` exact steps.

    ``watch = (i, j)``: follow the extremes of state ``i`` whose derivative is state ``j``,
    between the samples too (a cubic through the exact values and slopes at both ends of each
    step where the slope changes sign). ``Q``: integrate ``Y^T Q Y`` exactly. The samples are
    made ``chunk`` at a time by repeated squaring. Returns the end state, the largest and
    smallest value of the watched state, and the integral.
    """
    N = Y.shape[0]
    h = np.asarray(T, float) / m
    Phi = expm(A * h[:, None, None])
    W = _step_gramian(A, Q, h) if Q is not None else None
    hi = Y[:, watch[0]].copy() if watch else None
    lo = hi.copy() if watch else None
    integral = np.zeros(N)
    done = 0
    while done < m:
        k = min(chunk, m - done)
        Ys = _propagate_stack(Phi, Y, k)                  # samples done .. done + k
        if W is not None:
            left = Ys[:, :-1]
            integral += np.sum((left @ W) * left, axis=(1, 2))
        if watch:
            g, sl = Ys[:, :, watch[0]], Ys[:, :, watch[1]] * h[:, None]
            np.maximum(hi, g.max(axis=1), out=hi)
            np.minimum(lo, g.min(axis=1), out=lo)
            for sign, ext, at in ((1.0, hi, np.maximum.at), (-1.0, lo, np.minimum.at)):
                r, c = np.nonzero((sign * sl[:, :-1] > 0) & (sign * sl[:, 1:] < 0))
                if r.size:
                    _, peak = hermite_peak(sign * g[r, c], sign * g[r, c + 1],
                                           sign * sl[r, c], sign * sl[r, c + 1])
                    at(ext, r, sign * peak)
        Y = Ys[:, -1]
        done += k
    return Y, hi, lo, integral


def _held_second_pass(fam: batch.Family, res: batch.Batch, k_p, k_i, k_nut, designs):
    """Tool angle (run, overrun, rebound) and electrical energy of held runs that stopped.

    From the batch's switch-off and the nut's stop, each stage is propagated exactly again: the
    ramp and the drive with their electrical power ``u i``, the overrun (winding shorted) and
    the rebound with the nut locked, for :data:`REBOUND_WINDOW` after the switch-off.
    """
    N = len(designs)
    n = fam.n
    d1 = n + 2
    i_th, i_w = human.STATES.index("theta"), human.STATES.index("omega_theta")
    theta_hi, theta_lo, E = np.zeros(N), np.zeros(N), np.zeros(N)
    x_stop = np.empty((N, n + 1))
    # the ramp (phase 0, the exosystem's sine states included), then the drive to the stop; a
    # stop within the ramp (a long task07.t_acc) ends the ramp there, and the drive is empty
    Y = np.broadcast_to(fam.y0, (N, fam.y0.size)).copy()
    in_ramp = res.t_stop < fam.t_acc
    for phase, (T, m) in enumerate(((np.where(in_ramp, res.t_stop, fam.t_acc), STEPS["ramp"]),
                                    (np.where(in_ramp, 1e-12, res.t_stop - fam.t_acc),
                                     STEPS["drive"]))):
        A = fam.matrices(k_p, k_i, k_nut, phase)
        r0, rp, ri = fam.u_c[phase]
        u_row = r0 + k_p[:, None] * rp + k_i[:, None] * ri
        if phase == 1:
            A, Y, u_row = A[:, :d1, :d1], Y[:, :d1], u_row[:, :d1]
        i_row = fam.i_row[0][:A.shape[1]] + fam.i_row[1] * u_row
        Q = 0.5 * (u_row[:, :, None] * i_row[:, None, :] + i_row[:, :, None] * u_row[:, None, :])
        Y, hi, lo, e = _sweep(A, Y, T, m, (i_th, i_w), Q)
        theta_hi = hi if phase == 0 else np.maximum(theta_hi, hi)
        theta_lo = lo if phase == 0 else np.minimum(theta_lo, lo)
        E += e
    x_stop[:] = Y[:, :n + 1]
    # the overrun: the plant alone (u = 0), until the nut stops
    Y, hi, lo, _ = _sweep(fam.coast_matrices(k_nut), Y, res.t_end - res.t_stop, STEPS["coast"],
                          (i_th, i_w))
    theta_hi, theta_lo = np.maximum(theta_hi, hi), np.minimum(theta_lo, lo)
    # the rebound: the self-locking nut holds; the transmission and the arm swing the tool back
    y2 = np.stack([tightening.locked_nut_state(Q, Y[j, :n]) for j, Q in enumerate(designs)])
    A2 = np.stack([tightening.locked_nut_matrix(Q) for Q in designs])
    left = np.maximum(REBOUND_WINDOW - (res.t_end - res.t_stop), 0.0)
    locked = tightening.LOCKED_NUT_STATES
    _, hi, lo, _ = _sweep(A2, y2, np.where(left > 0, left, 1e-12), STEPS["rebound"],
                          (locked.index("theta"), locked.index("omega_theta")))
    theta_hi, theta_lo = np.maximum(theta_hi, hi), np.minimum(theta_lo, lo)
    return np.maximum(np.abs(theta_hi), np.abs(theta_lo)), E, x_stop


def evaluate(designs) -> Evaluation:
    """The headline results of every design in ``designs`` (a sequence of Parameters).

    Vectorised over the designs: closed forms per design; the rundown step, the clamping runs,
    the overrun, the rebound and the energy stacked. A design whose batch run saturates (the
    batch route has no saturated mode) is evaluated by the scalar routes (:func:`headline`).
    """
    designs = list(designs)
    N = len(designs)
    if N == 0:
        raise ParameterError("evaluate: no designs given")
    vals = {r.name: np.full(N, np.nan) for r in RESULTS}
    for j, Q in enumerate(designs):
        vals["T_stall_nut"][j] = tightening.steady_clamp_24V(Q)[0]
        vals["omega_motor_1V"][j], vals["omega_nut_1V"][j] = dtm.steady_speeds(
            Q.motor, Q.drivetrain, 1.0)
    vals["tau_rundown"][:] = _rundown_time_constants(designs)
    reached = {run: np.zeros(N, bool) for run in RUNS}
    outcome = {run: np.full(N, "", dtype=object) for run in RUNS}
    u_max = {run: np.full(N, np.nan) for run in RUNS}
    i_max = {run: np.full(N, np.nan) for run in RUNS}
    stress_final = np.full(N, np.nan)
    scalar = np.zeros(N, bool)
    families = _Families()
    specs = [_run_specs(Q) for Q in designs]
    for run in RUNS:
        groups = {}
        for j, Q in enumerate(designs):
            plant, _, _, target, _ = specs[j][run]
            fam = families.get(Q, plant)
            groups.setdefault(_signature(fam, target), []).append(j)
        for idx in groups.values():
            idx = np.asarray(idx)
            sub = [designs[j] for j in idx]
            plant, _, _, target, coast = specs[idx[0]][run]
            fam = batch.stack_families([families.get(Q, plant) for Q in sub]) if len(sub) > 1 \
                else families.get(sub[0], plant)
            k_p = np.array([specs[j][run][1].k_p for j in idx])
            k_i = np.array([specs[j][run][1].k_i for j in idx])
            k_nut = np.array([specs[j][run][2] for j in idx])
            res = batch.run_batch(fam, k_p, k_i, k_nut, batch.Strategy("torque",
                                                                       T_target=target),
                                  T_MAX, coast=coast)
            stopped = res.outcome == "stopped"
            scalar[idx[res.outcome == "saturated"]] = True
            reached[run][idx] = stopped
            outcome[run][idx] = np.where(stopped, "target reached", res.outcome)
            u_max[run][idx], i_max[run][idx] = res.u_max, res.i_max
            if run == "task09":
                vals["t_stop"][idx] = np.where(stopped, res.t_stop, np.nan)
                vals["angle_stop"][idx] = np.where(stopped, res.angle_stop, np.nan)
            elif run == "task10":
                for r, j in zip(np.flatnonzero(stopped), idx[stopped], strict=True):
                    b = designs[j].bolt
                    F = boltm.force_from_angle(b, res.angle_stop[r])
                    vals["F_target"][j], vals["stress_target"][j] = F, boltm.stress(b, F)
            else:
                _held_results(fam, res, stopped, idx, designs, k_p, k_i, k_nut, vals,
                              stress_final)
    route = np.where(scalar, "scalar", "vectorised").astype(object)
    ev = Evaluation(vals, reached, outcome, u_max, i_max, stress_final, {}, route)
    for j in np.flatnonzero(scalar):
        _overwrite(ev, j, headline(designs[j], method="exact"))
    return dataclasses.replace(ev, conclusions=_conclusions(ev, designs))


def _held_results(fam, res, stopped, idx, designs, k_p, k_i, k_nut, vals, stress_final):
    """The held run's results for the designs ``idx`` whose run stopped."""
    rows = np.flatnonzero(stopped)
    if not rows.size:
        return
    if fam.samples is not None:
        fam = dataclasses.replace(fam, drive=tuple(tuple(c[rows] for c in ph) for ph in
                                                   fam.drive),
                                  coast=tuple(c[rows] for c in fam.coast))
    sub = [designs[j] for j in idx[rows]]
    picked = batch.Batch(*(getattr(res, f.name)[rows] if f.name != "steps" else res.steps
                           for f in dataclasses.fields(batch.Batch)))
    theta, E, x_stop = _held_second_pass(fam, picked, k_p[rows], k_i[rows], k_nut[rows], sub)
    # the second pass propagates the same matrices again: it must land on the batch's stop
    scale = np.max(np.abs(picked.x_stop), axis=1, keepdims=True)
    if not np.all(np.abs(x_stop - picked.x_stop) <= 1e-6 * scale):
        raise RuntimeError("sensitivity: the held run's second pass does not reproduce the "
                           "batch's switch-off state")
    for r, j, Q, th, e in zip(rows, idx[rows], sub, theta, E, strict=True):
        vals["tool_angle_max"][j] = th
        vals["E_tightening"][j] = e
        vals["n_tightenings"][j] = energy.tightenings_per_charge(
            Q.battery, e, Q.design.task12.other_phases_share)
        b = Q.bolt
        stress_final[j] = boltm.equivalent_stress(b, boltm.force_from_angle(b,
                                                                            res.angle_end[r]))


def _overwrite(ev: Evaluation, j: int, h: dict) -> None:
    """Put the scalar routes' results ``h`` (:func:`headline`) into row ``j`` of ``ev``."""
    for name in ev.values:
        ev.values[name][j] = np.nan if h["values"][name] is None else h["values"][name]
    for run in RUNS:
        ev.reached[run][j] = h["reached"][run]
        ev.outcome[run][j] = h["outcome"][run]
        ev.u_max[run][j], ev.i_max[run][j] = h["u_max"][run], h["i_max"][run]
    ev.stress_final[j] = np.nan if h["stress_final"] is None else h["stress_final"]


def _conclusions(ev: Evaluation, designs) -> dict:
    """Every conclusion of :data:`CONCLUSIONS` per design (bool arrays)."""
    all_reached = np.all([ev.reached[run] for run in RUNS], axis=0)
    held = ev.reached["task11"]
    R_p02 = np.array([Q.bolt.R_p02 for Q in designs])
    U = np.array([Q.U_max for Q in designs])
    I_lim = np.array([Q.I_max for Q in designs])
    within = np.ones(len(designs), bool)
    for run in RUNS:
        within &= ~np.asarray(limits.voltage_reached(ev.u_max[run], U), bool)
        within &= ~np.asarray(limits.current_exceeded(ev.i_max[run], I_lim), bool)
        within &= np.array([o != "saturated" for o in ev.outcome[run]])
    bound = np.array([Q.design.task16.tool_angle_bound for Q in designs])
    nu = np.array([Q.design.task10.yield_fraction for Q in designs])
    with np.errstate(invalid="ignore"):
        below = held & (ev.stress_final < R_p02)
        utilised = held & (ev.stress_final <= nu * R_p02)
        angle_ok = held & (ev.values["tool_angle_max"] <= bound)
    ratio_ok = np.array([Q.gear.practical for Q in designs])
    return {"reaches_target": all_reached, "below_yield": below,
            "within_utilisation": utilised, "within_limits": within,
            "tool_angle_bound": angle_ok, "stage_ratio_practical": ratio_ok}


# --- one design through the notebooks' scalar routes ---------------------------------------------

def headline(P: Parameters, method: str = "solver") -> dict:
    """The headline results of one design through the task notebooks' own routes.

    Closed forms, :func:`~.tightening.rundown_time_constant`, :func:`~.tightening.clamp_run`
    with :func:`~.tightening.clamp_report` (``method`` as there), the held run with its energy
    (the solver route's ledger, as the key-results table computes it; with ``method="exact"``
    the exact route's integral of ``u i``) and :func:`~.tightening.rebound`. Returns
    ``{"values": {result: value or None}, "reached": {run: bool}, "outcome": {run: str},
    "u_max": {run: V}, "i_max": {run: A}, "stress_final": Pa or None}``.
    """
    vals = dict.fromkeys(_RESULT)
    vals["T_stall_nut"] = tightening.steady_clamp_24V(P)[0]
    vals["omega_motor_1V"], vals["omega_nut_1V"] = dtm.steady_speeds(P.motor, P.drivetrain, 1.0)
    vals["tau_rundown"] = tightening.rundown_time_constant(P)
    out = {"reached": {}, "outcome": {}, "u_max": {}, "i_max": {}, "stress_final": None}
    b = P.bolt
    T_red = P.design.task10.T_target_reduced
    c9 = tightening.clamp_report(P, tightening.clamp_run(P, P.clamp_pi_gains, mu=0.0,
                                                         method=method), mu=0.0)
    c10 = tightening.clamp_report(P, tightening.clamp_run(P, P.clamp_final_gains, mu=b.mu,
                                                          T_target=T_red, method=method),
                                  mu=b.mu)
    for run, c in (("task09", c9), ("task10", c10)):
        out["reached"][run], out["outcome"][run] = c.reached, c.outcome
        out["u_max"][run], out["i_max"][run] = c.u_max, c.i_max
    if c9.reached:
        vals["t_stop"], vals["angle_stop"] = c9.t_stop, c9.angle_stop
    if c10.reached:
        vals["F_target"], vals["stress_target"] = c10.F, c10.stress
    # the exact route integrates the electrical energy per mode (to ~1e-8 of the solver's
    # ledger, a test) in milliseconds: the scalar route of a saturating Monte Carlo draw
    held = tightening.held_clamp_run(P, energy=method != "exact", method=method,
                                     electrical_energy=method == "exact")
    rep = tightening.held_report(P, held)
    out["reached"]["task11"], out["outcome"]["task11"] = rep.reached, rep.outcome
    out["u_max"]["task11"], out["i_max"]["task11"] = rep.u_max, rep.i_max
    if rep.reached:
        after = tightening.rebound(P, held)
        vals["tool_angle_max"] = float(max(np.max(np.abs(held["theta"])),
                                           np.max(np.abs(after["theta"]))))
        vals["E_tightening"] = held.result.info["E_el"] if method == "exact" else \
            held.ledger().E_el
        vals["n_tightenings"] = energy.tightenings_per_charge(
            P.battery, vals["E_tightening"], P.design.task12.other_phases_share)
        out["stress_final"] = boltm.equivalent_stress(b, boltm.force_from_angle(
            b, after.info["phi_n_final"]))
    out["values"] = {k: (None if v is None else float(v)) for k, v in vals.items()}
    return out


# --- one at a time --------------------------------------------------------------------------------

@dataclass(frozen=True)
class OneAtATime:
    """Each input at the ends of its range, the others at their values."""

    inputs: tuple          # Input, with the ends used
    nominal: Evaluation    # one design
    low: Evaluation        # one design per input, in the order of ``inputs``
    high: Evaluation

    def index(self, key: str) -> int:
        """Position of the input ``key``."""
        for k, inp in enumerate(self.inputs):
            if inp.key == key:
                return k
        raise KeyError(f"no input {key!r}; the inputs are {[i.key for i in self.inputs]}")

    def ends(self, result: str, key: str) -> tuple:
        """``(low, nominal, high)`` values of ``result`` with ``key`` at its ends (NaN: none)."""
        k = self.index(key)
        return (float(self.low.values[result][k]), float(self.nominal.values[result][0]),
                float(self.high.values[result][k]))

    def status(self, result: str, key: str) -> str:
        """'ok', or which end's run did not reach its target."""
        lo, y0, hi = self.ends(result, key)
        where = [name for name, v in (("nominal", y0), ("low end", lo), ("high end", hi))
                 if np.isnan(v)]
        if not where:
            return "ok"
        run = _RESULT[result].run
        return f"not reached ({RUNS[run].split(':')[0]}) at the " + " and ".join(where)

    def elasticity(self, result: str, key: str) -> float:
        """``ln(y_high / y_low) / ln(x_high / x_low)``; NaN if a run did not reach.

        The log-log slope between the ends of the range: ``a`` for ``y ~ x^a`` whatever the
        range, so that the elasticities of a result and of its reciprocal (the energy of a
        tightening, the tightenings per charge) are opposite. Exactly 0 where the result does
        not depend on the input at all. Where the result is zero or changes sign within the
        range (no logarithm), the secant ``((y_high - y_low) / y_0) / ((x_high - x_low) / x_0)``
        instead.
        """
        lo, y0, hi = self.ends(result, key)
        inp = self.inputs[self.index(key)]
        if np.isnan(lo) or np.isnan(hi) or np.isnan(y0) or y0 == 0:
            return float("nan")
        if hi == lo:
            return 0.0
        if lo * hi > 0 and inp.low > 0:
            return float(np.log(hi / lo) / inp.log_span)
        return float((hi - lo) / y0 / inp.relative_span)

    def movers(self, result: str) -> list:
        """``[(key, elasticity)]`` of the inputs that move ``result``, largest first.

        Those whose elasticity is :data:`NEGLIGIBLE` (or not computed) are left out: the list is
        empty for a result no estimate moves.
        """
        return [(k, e) for k, e in self.ranking(result)
                if not np.isnan(e) and abs(e) > NEGLIGIBLE]

    def ranking(self, result: str) -> list:
        """``[(key, elasticity)]`` by decreasing magnitude; inputs without a value last."""
        pairs = [(inp.key, self.elasticity(result, inp.key)) for inp in self.inputs]
        return sorted(pairs, key=lambda p: (np.isnan(p[1]), -abs(p[1]) if not np.isnan(p[1])
                                            else 0.0, p[0]))

    def flips(self, key: str) -> list:
        """The conclusions that hold at the nominal design but not at an end of ``key``'s range.

        Also those that fail at the nominal design but hold at an end. As
        ``[(conclusion, 'low' or 'high', holds there)]``.
        """
        k = self.index(key)
        out = []
        for c in CONCLUSIONS:
            y0 = bool(self.nominal.conclusions[c.name][0])
            for end, ev in (("low", self.low), ("high", self.high)):
                if bool(ev.conclusions[c.name][k]) != y0:
                    out.append((c.name, end, not y0))
        return out


def _oat_designs(P: Parameters, keys=None, rel=None) -> tuple:
    """The inputs of a one-at-a-time study and its designs: ``(inputs, lows, highs)``."""
    known = {i.key: i for i in inputs(P)}
    chosen = []
    for key in (known if keys is None else keys):
        if key in known and rel is None:
            chosen.append(known[key])
            continue
        if rel is None:
            raise ParameterError(f"one_at_a_time: {key!r} states no plausible range; give a "
                                 f"relative step rel= for a what-if")
        rel = require("rel", rel, "positive", "one_at_a_time")
        e = P.entry(key)
        x = e.si_value
        chosen.append(Input(key, "assumption" if e.is_assumption else (
            "design value" if e.kind == "design" else "fact"), e.symbol, e.description,
            e.si_unit, x, x * (1 - rel), x * (1 + rel), f"what-if: ±{rel:g} of the value"))
    lows = [perturb(P, {i.key: i.low}) for i in chosen]
    highs = [perturb(P, {i.key: i.high}) for i in chosen]
    return tuple(chosen), lows, highs


def one_at_a_time(P: Parameters, keys=None, rel: float | None = None) -> OneAtATime:
    """Each input at both ends of its plausible range, one at a time.

    Parameters
    ----------
    P : Parameters
        The nominal design.
    keys : sequence of str, optional
        The inputs (default: all of :func:`inputs`).
    rel : float, optional
        Instead of the range, the relative step ``±rel`` of the value: a what-if for any entry
        (a data-sheet value, a design choice); still refused beyond a stated range.

    Returns
    -------
    OneAtATime
        Values at both ends, elasticities, flipped conclusions.
    """
    chosen, lows, highs = _oat_designs(P, keys, rel)
    n = len(chosen)
    ev = evaluate([P] + lows + highs)
    return OneAtATime(chosen, ev.take(slice(0, 1)), ev.take(slice(1, 1 + n)),
                      ev.take(slice(1 + n, 1 + 2 * n)))


# --- all together ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class MonteCarlo:
    """All inputs drawn together, uniformly within their ranges."""

    inputs: tuple
    draws: np.ndarray      # (samples, inputs) [SI]
    seed: int
    evaluation: Evaluation

    @property
    def samples(self) -> int:
        """Number of draws."""
        return self.draws.shape[0]

    def spread(self, result: str) -> dict:
        """Statistics of ``result`` over the draws whose run reached its target.

        ``mean``, ``std``, ``cov`` (std/|mean|), percentiles ``p05``, ``p50``, ``p95``, ``min``,
        ``max`` and ``reached_pct`` (the share of draws with a value).
        """
        v = self.evaluation.values[result]
        ok = v[~np.isnan(v)]
        out = {"reached_pct": 100.0 * ok.size / v.size}
        if not ok.size:
            return out | dict.fromkeys(("mean", "std", "cov", "p05", "p50", "p95", "min",
                                        "max"), float("nan"))
        mean, std = float(np.mean(ok)), float(np.std(ok, ddof=1)) if ok.size > 1 else 0.0
        p05, p50, p95 = (float(x) for x in np.percentile(ok, [5, 50, 95]))
        return out | {"mean": mean, "std": std, "cov": std / abs(mean) if mean else np.nan,
                      "p05": p05, "p50": p50, "p95": p95, "min": float(ok.min()),
                      "max": float(ok.max())}

    def held_pct(self, conclusion: str) -> float:
        """Share of the draws in which ``conclusion`` holds [%]."""
        return 100.0 * float(np.mean(self.evaluation.conclusions[conclusion]))


def _draws(P: Parameters, samples: int, seed: int) -> tuple:
    """The inputs and ``samples`` designs drawn uniformly within their ranges."""
    chosen = inputs(P)
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(i.low, i.high, samples) for i in chosen])
    designs = [perturb(P, {i.key: float(x[k]) for k, i in enumerate(chosen)}) for x in X]
    return chosen, X, designs


def monte_carlo(P: Parameters, samples: int | None = None,
                seed: int | None = None) -> MonteCarlo:
    """All inputs drawn together, ``samples`` designs (default and seed: ``data/``, task 16)."""
    samples = P.design.task16.samples if samples is None else \
        require("samples", samples, "count", "monte_carlo")
    seed = P.design.task16.seed if seed is None else require("seed", seed, "seed",
                                                             "monte_carlo")
    chosen, X, designs = _draws(P, samples, seed)
    return MonteCarlo(chosen, X, seed, evaluate(designs))


# --- the whole study ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Study:
    """The one-at-a-time study and the Monte Carlo, from one vectorised evaluation."""

    oat: OneAtATime
    mc: MonteCarlo
    seconds: float         # wall time of the whole study [s]

    def top(self, result: str, count: int = 3) -> list:
        """The ``count`` inputs that move ``result`` most: ``[(key, elasticity)]``.

        Inputs whose elasticity is :data:`NEGLIGIBLE` are left out, so the list may be shorter
        (empty for a result no estimate moves).
        """
        return self.oat.movers(result)[:count]


@functools.lru_cache(maxsize=2)
def study_of(P: Parameters) -> Study:
    """:func:`study` of ``P`` with the data's sample size and seed, once per process.

    The study is deterministic and takes seconds: the notebook and the key-results table
    share it, and the processes of one run too (:func:`.share.once_object`).
    """
    return once_object("task16-study", P, lambda: study(P))


def study(P: Parameters, samples: int | None = None, seed: int | None = None) -> Study:
    """Both views at once: each input at its range's ends, then all inputs drawn together.

    ``samples`` and ``seed`` default to ``data/`` (task 16). One call of :func:`evaluate` over
    the nominal design, the 2 x inputs one-at-a-time designs and the draws.
    """
    t0 = time.perf_counter()
    samples = P.design.task16.samples if samples is None else \
        require("samples", samples, "count", "study")
    seed = P.design.task16.seed if seed is None else require("seed", seed, "seed", "study")
    chosen, lows, highs = _oat_designs(P)
    _, X, drawn = _draws(P, samples, seed)
    n = len(chosen)
    ev = evaluate([P] + lows + highs + drawn)
    oat = OneAtATime(chosen, ev.take(slice(0, 1)), ev.take(slice(1, 1 + n)),
                     ev.take(slice(1 + n, 1 + 2 * n)))
    mc = MonteCarlo(chosen, X, seed, ev.take(slice(1 + 2 * n, None)))
    return Study(oat, mc, time.perf_counter() - t0)


# --- what the study says, in words ---------------------------------------------------------------

def overall_ranking(oat: OneAtATime) -> list:
    """The inputs by how much they move any headline result.

    ``[(key, largest |elasticity|, the result it moves most)]``, largest first; inputs that move
    nothing beyond :data:`NEGLIGIBLE` are left out.
    """
    out = []
    for inp in oat.inputs:
        best = max(((abs(oat.elasticity(r.name, inp.key)), r.name) for r in RESULTS
                    if not np.isnan(oat.elasticity(r.name, inp.key))), default=(0.0, ""))
        if best[0] > NEGLIGIBLE:
            out.append((inp.key, best[0], best[1]))
    return sorted(out, key=lambda t: (-t[1], t[0]))


def _g(x: float) -> str:
    return f"{x:.3g}"


def findings(s: Study, count: int = 3) -> list:
    """The study's findings as sentences, generated from its values (for the notebook's prose).

    First the estimates that matter most over all results, then per headline result its top
    drivers, then per conclusion its share in the Monte Carlo and the ranges in which it flips.
    """
    lines = []
    top = overall_ranking(s.oat)[:count]
    names = ", ".join(f"{k} (|elasticity| up to {_g(e)}, on {r})" for k, e, r in top)
    quiet = [i.key for i in s.oat.inputs if i.key not in {k for k, _, _ in
                                                           overall_ranking(s.oat)}]
    lines.append(f"The estimates that matter most: {names}." if top else
                 "No estimate moves any headline result.")
    if quiet:
        # a rule's input moves no number but may still decide a conclusion (the stage ratio's
        # practical limit): named, so that "moves nothing" does not read as "does not matter"
        deciding = [k for k in quiet if s.oat.flips(k)]
        lines.append(f"{len(quiet)} of the {len(s.oat.inputs)} estimates move no headline "
                     f"result beyond |elasticity| {NEGLIGIBLE:g}: {', '.join(quiet)}"
                     + (f"; yet {', '.join(deciding)} "
                        f"{'flips' if len(deciding) == 1 else 'flip'} a conclusion within "
                        f"{'its range' if len(deciding) == 1 else 'their ranges'} (below)"
                        if deciding else "") + ".")
    for r in RESULTS:
        drivers = s.top(r.name, count)
        status = [s.oat.status(r.name, i.key) for i in s.oat.inputs]
        unreached = sorted({st for st in status if st != "ok"})
        if drivers:
            text = ", then ".join(f"{k} ({_g(e)})" for k, e in drivers)
            lines.append(f"{r.label} [{r.name}]: most sensitive to {text}.")
        else:
            largest = max((abs(s.oat.elasticity(r.name, i.key)) for i in s.oat.inputs
                           if not np.isnan(s.oat.elasticity(r.name, i.key))), default=0.0)
            # far below the threshold it is round-off, whose digits differ between machines
            floor = NEGLIGIBLE * 1e-2
            shown = f"below {floor:g}" if largest < floor else f"{largest:.1g}"
            lines.append(f"{r.label} [{r.name}]: no estimate moves it (largest |elasticity| "
                         f"{shown}); it follows from sourced values and design choices alone.")
        if unreached:
            lines.append(f"  ({r.name}: {'; '.join(unreached)} for some estimates)")
    for c in CONCLUSIONS:
        flips = [(i.key, end) for i in s.oat.inputs for name, end, _ in s.oat.flips(i.key)
                 if name == c.name]
        where = "; within its range it flips at " + ", ".join(
            f"the {end} end of {k}" for k, end in flips) if flips else \
            "; no single estimate flips it within its range"
        lines.append(f"{c.name}: holds in {s.mc.held_pct(c.name):.4g} % of the "
                     f"{s.mc.samples} draws{where}.")
    return lines
