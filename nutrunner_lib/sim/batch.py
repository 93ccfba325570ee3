"""Vectorised clamping runs: thousands of gain pairs or Monte Carlo joints at once, numpy only.

The same piecewise-exact idea as :mod:`nutrunner_lib.sim.exact` — the loop in its linear mode with
the reference as an exosystem, advanced by matrix exponentials — applied to a stack of ``N``
loops that differ in the controller gains ``k_p, k_i``, the nut stiffness ``k_nut`` (bolt and
thread friction) and, for a bolt loaded beyond yield, a constant torque ``T_0`` on the nut. The
loop matrices are affine in these four numbers, so a stack is built from five matrices (checked
at a sixth point), and each sample's step matrix comes from one stacked exponential.

Every sample runs through stages with its own clock:

``drive``
    The PI loop drives the nut until its stop condition (the strategy's) is met. Reaching a
    voltage limit ends the run as *saturated*: the batch route has no saturated mode; the runs
    it serves (constrained tuning, Monte Carlo of a design that stays within 24 V) must not
    saturate, and a saturated one is flagged, never silently continued.
``coast``
    After the switch-off the drive shorts the winding (``u = 0``) and the nut runs on until it
    stops (the self-locking thread then holds it) — the overrun.
``done``

Events are linear functions of the state, bracketed on the sample grid (a sign change, with
exact slopes for a cubic-Hermite refinement) and then located on the exact solution by Newton
steps with stacked matrix exponentials. A bolt with a yield point (bilinear: stiffness falls to
``alpha`` times the elastic one) switches the sample's matrices where the nut angle passes the
yield angle. Strategies (:class:`Strategy`):

* ``torque`` — stop at a sensed torque;
* ``angle`` — a snug torque, then a fixed further nut angle;
* ``gradient`` — after the snug torque, stop when the torque gradient ``dT/dphi`` (measured as
  ``(dT/dt)/omega_nut``) falls below a fraction of the elastic one: the yield-point method.

The reference's ramp runs in lockstep for all samples; the snug torque, the stop and the yield
angle may be passed within it (a long ``task07.t_acc``, a low target, a weak joint), and are
located there on the exact solution as after it. A sample that stops within the ramp coasts
from its stop after the ramp's lockstep.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError
from ..controllers import limits
from ..controllers.pi import PIGains, SpeedLoop, make_held_speed_loop, make_speed_loop
from ..params import Parameters
from .exact import HERMITE_SAFETY, REFINE, Settling, _hermite, augment, expm, hermite_peak

__all__ = ["Strategy", "Batch", "Family", "clamp_family", "stack_families", "tool_fixed_family",
           "held_family", "run_batch", "step_landing_on", "STEP", "COAST_STEP"]


#: Sample step [s] of the drive stage (the solution is exact; this is the event watch).
STEP = 1e-2
#: Sample step [s] of the coast stage (the overrun lasts ~8 ms; the torsional mode rings at
#: ~1.7 kHz, and 1e-4 s reproduces the solver route's overrun to 1e-11 rad).
COAST_STEP = 1e-4

#: The reference's ramp is run in lockstep in steps of at most this [s], at least this many.
RAMP_STEP, RAMP_MIN_STEPS = 1e-3, 10
#: Finished samples are dropped from the working arrays once they are half of them, above this
#: many.
COMPACT_MIN = 256
#: Bounds on the work of one call: samples, and drive steps per sample (t_max / step).
MAX_SAMPLES, MAX_STEPS = 1_000_000, 1_000_000
#: Every this many steps, the samples whose nut has come to rest (below this fraction of the
#: largest nut speed of their run) are checked for a certain stall.
STALL_CHECK_STEPS, REST_FRACTION = 50, 1e-3

_DRIVE, _COAST, _DONE = 0, 1, 2
_SLOTS = ("stop", "upper limit", "lower limit", "yield", "snug", "nut stops")


@dataclass(frozen=True)
class Strategy:
    """How the tool decides to switch off.

    Parameters
    ----------
    kind : {'torque', 'angle', 'gradient'}
    T_target : float
        ``torque``: the switch-off torque [N·m].
    T_snug : float
        ``angle`` and ``gradient``: the torque [N·m] from which the angle is counted or the
        gradient watched.
    angle : float
        ``angle``: nut angle [rad] after the snug torque.
    gradient_fraction : float
        ``gradient``: stop when ``dT/dphi`` falls below this fraction of the elastic gradient.
    """

    kind: str
    T_target: float = np.nan
    T_snug: float = np.nan
    angle: float = np.nan
    gradient_fraction: float = np.nan

    def __post_init__(self):
        need = {"torque": ("T_target",), "angle": ("T_snug", "angle"),
                "gradient": ("T_snug", "gradient_fraction")}
        if self.kind not in need:
            raise ParameterError(f"Strategy: kind = {self.kind!r}: expected one of "
                                 f"{sorted(need)}")
        for name in need[self.kind]:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"Strategy({self.kind!r}): {name} = {value!r}: expected a "
                                     f"finite value > 0")
        if self.kind == "gradient" and not self.gradient_fraction < 1:
            raise ParameterError(f"Strategy: gradient_fraction = {self.gradient_fraction!r}: "
                                 f"expected a fraction below 1")


@dataclass(frozen=True)
class Family:
    """Stacks of loop matrices affine in ``(k_p, k_i, k_nut, T_0)``.

    For both reference phases, plus the rows of the signals the events use.
    """

    drive: tuple        # per phase: (intercept, d/dk_p, d/dk_i, d/dk_nut, d/dT_0), each (d, d)
    coast: tuple        # after the ramp: (intercept, d/dk_nut, d/dT_0)
    u_c: tuple          # per phase: (intercept, d/dk_p, d/dk_i) rows
    T: np.ndarray       # sensed torque row
    i_row: tuple        # current: (row on x, per volt)
    y0: np.ndarray
    n: int
    phi_nut: int        # state index of the nut angle
    w_nut: int          # state index of the nut speed
    t_acc: float
    U_max: float
    track: tuple = ()   # per phase: row of the nut's tracking error r/ratio - omega_nut

    @property
    def samples(self) -> int | None:
        """How many samples a stacked family holds (:func:`stack_families`); None if one."""
        first = self.drive[0][0]
        return first.shape[0] if first.ndim == 3 else None

    def matrices(self, k_p, k_i, k_nut, phase: int) -> np.ndarray:
        """The loop matrices of the linear mode (elastic bolt) in reference phase ``phase``.

        Per sample, shape ``(N, d, d)`` (``d``: plant, ``z`` and the exosystem); ``k_p, k_i,
        k_nut`` broadcast to the samples. For a stacked family N is its number of samples.
        """
        c0, cp, ci, cn, _ = self.drive[phase]
        k_p, k_i, k_nut = (np.asarray(v, float)[..., None, None] for v in (k_p, k_i, k_nut))
        return c0 + k_p * cp + k_i * ci + k_nut * cn

    def coast_matrices(self, k_nut) -> np.ndarray:
        """The plant alone after the switch-off (``u = 0``, ``z`` frozen), elastic bolt.

        Reduced state ``(x, z, c)``, shape ``(N, n + 2, n + 2)``.
        """
        c0, cn, _ = self.coast
        d = self.n + 2
        return (c0 + np.asarray(k_nut, float)[..., None, None] * cn)[..., :d, :d]


def stack_families(families) -> Family:
    """One family whose loop matrices differ from sample to sample: sample j is ``families[j]``.

    For Monte Carlo runs over the plant itself (inertias, the operator), where
    :func:`clamp_family`'s affine directions (gains, nut stiffness) are not enough. Everything
    but the matrices — the event and signal rows, the initial state, the reference's timing and
    the voltage limit — must agree between the families (the same sensor, controller structure
    and reference); it is checked. :func:`run_batch` then takes one sample per family.
    """
    families = list(families)
    if not families:
        raise ParameterError("stack_families: no families given")
    first = families[0]
    if any(f.samples is not None for f in families):
        raise ParameterError("stack_families: a family is already a stack")
    shared = np.stack([_shared_parts(f) for f in families])
    same = np.all(np.abs(shared - shared[0]) <= 1e-12 * np.abs(shared[0]), axis=1)
    if not same.all():
        raise ParameterError(f"stack_families: family {int(np.argmin(same))} differs from "
                             f"family 0 in more than its loop matrices (sensor, controller "
                             f"rows, reference or limits); run such samples in separate "
                             f"batches")
    drive = tuple(tuple(np.stack([f.drive[phase][j] for f in families])
                        for j in range(len(first.drive[phase]))) for phase in (0, 1))
    coast = tuple(np.stack([f.coast[j] for f in families]) for j in range(len(first.coast)))
    return dataclasses.replace(first, drive=drive, coast=coast)


def _shared_parts(f: Family) -> np.ndarray:
    """Everything of a family but its matrices, as one vector (what a stack must share)."""
    parts = [f.T, f.y0, f.i_row[0], [f.i_row[1], f.n, f.phi_nut, f.w_nut, f.t_acc, f.U_max]]
    parts += list(f.track) + [row for rows in f.u_c for row in rows]
    return np.concatenate([np.ravel(np.asarray(p, float)) for p in parts])


#: The family's loops are affine only where the voltage is not limited: the linear mode.
LINEAR = ("linear",)


def clamp_family(make_loop: Callable[[float, float, float], SpeedLoop],
                 ratio: float = 1.0, check: bool = True) -> Family:
    """The affine family of ``make_loop(k_p, k_i, k_nut) -> SpeedLoop``.

    ``make_loop`` builds the clamping loop with those gains and nut stiffness, the rest fixed.
    ``ratio``: the total gear ratio, for the nut's tracking error (the reference is at the
    motor). ``check``: verify the affinity at a sixth point (a builder that is not affine
    fails); a caller building many families of one builder may check the first only.
    """
    base = (0.1, 1.0, 100.0)
    L0 = make_loop(*base)
    augs = [augment(L0, LINEAR)]
    for j in range(3):
        theta = list(base)
        theta[j] += 1.0
        augs.append(augment(make_loop(*theta), LINEAR))
    a0 = augs[0]
    n, d = a0.n, a0.y0.size
    w_nut = L0.nut_speed_index
    phi_nut = L0.nut_angle_index
    ic = n + 1
    drive, uc = [], []
    for phase in (0, 1):
        M = [a.A["linear", phase] for a in augs]
        dirs = [M[j + 1] - M[0] for j in range(3)]
        intercept = M[0] - sum(t * D for t, D in zip(base, dirs, strict=True))
        dT0 = np.zeros((d, d))
        dT0[w_nut, ic] = dirs[2][w_nut, phi_nut]       # -1/J_nut: a torque T_0 against the nut
        # affine check at another point (a misuse, e.g. a nonlinear builder, fails here)
        probe = (0.37, 11.0, 250.0)
        want = augment(make_loop(*probe), LINEAR).A["linear", phase] if check else None
        got = intercept + sum(t * D for t, D in zip(probe, dirs, strict=True)) if check \
            else None
        if check and not np.allclose(got, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want))):
            raise ParameterError("clamp_family: the loop matrices are not affine in "
                                 "(k_p, k_i, k_nut)")
        drive.append((intercept, *dirs, dT0))
        # coast: the plant alone (u = 0), the integral state frozen, the exosystem unchanged.
        # At k_p = k_i = 0 the control terms vanish, so the intercept's plant rows are the
        # plant at k_nut = 0; only the integral state's row (the speed error) must go.
        if phase == 1:                   # the overrun starts after the ramp
            C = intercept.copy()
            C[n] = 0.0
            coast = (C, dirs[2], dT0)
        rows = [a.u_c[phase] for a in augs]
        du = [rows[j + 1] - rows[0] for j in range(3)]
        uc.append((rows[0] - sum(t * D for t, D in zip(base, du, strict=True)), du[0], du[1]))
    k = L0.output_names.index("i")
    i_row = (np.concatenate([L0.C[k], np.zeros(d - n)]), float(L0.D[k, 0]))
    track = tuple(a0.r[phase] / ratio - np.eye(d)[w_nut] for phase in (0, 1))
    return Family(tuple(drive), coast, tuple(uc), a0.T.copy(), i_row, a0.y0.copy(), n,
                  phi_nut, w_nut, a0.t_acc, a0.U_max, track)


@dataclass(frozen=True)
class Batch:
    """Per-sample results of :func:`run_batch` (arrays of length N, SI units)."""

    outcome: np.ndarray      # 'stopped', 'saturated', 'stalled' (certain) or 'not reached'
    t_stop: np.ndarray       # switch-off time [s] (nan if none)
    x_stop: np.ndarray       # loop state (plant, z) at the switch-off, (N, n+1)
    T_stop: np.ndarray       # sensed torque at the switch-off [N·m]
    angle_stop: np.ndarray   # nut angle at the switch-off [rad]
    t_end: np.ndarray        # time the nut stops after the overrun [s] (nan without)
    angle_end: np.ndarray    # nut angle when it stops [rad]
    angle_snug: np.ndarray   # nut angle at the snug torque [rad] (nan if none)
    yielded: np.ndarray      # did the nut angle pass the yield angle?
    omega_nut_max: np.ndarray  # largest nut speed before the stop [rad/s]
    u_max: np.ndarray        # largest |commanded voltage| before the stop [V]
    i_max: np.ndarray        # largest |current| before the stop [A]
    track_max: np.ndarray    # largest |nut tracking error| before the stop [rad/s]
    #: the nut's tracking error (reference/ratio - nut speed) where the drive ran to t_max, at
    #: the first sample at or after it (nan for a sample that stopped or stalled) [rad/s]
    track_end: np.ndarray
    steps: int               # loop iterations (all samples advance together)

    def __len__(self):
        return self.outcome.size


def _hermite_root(g0, g1, s0, s1, hi=1.0):
    """The root in ``(0, hi]`` of the unit-interval cubic Hermite, ``g(0) < 0 <= g(hi)``.

    Slopes scaled to the unit interval; safeguarded Newton, vectorised.
    """
    hi = np.broadcast_to(np.asarray(hi, float), np.shape(g0)).copy()
    lo = np.zeros_like(hi)
    g_hi, _ = _hermite(g0, g1, s0, s1, hi)
    tau = hi * g0 / (g0 - g_hi)                     # the secant's root
    for _ in range(30):
        val, der = _hermite(g0, g1, s0, s1, tau)
        lo, hi = np.where(val < 0, tau, lo), np.where(val >= 0, tau, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = tau - val / der
        new = np.where((new > lo) & (new < hi), new, (lo + hi) / 2)
        if np.all(np.abs(new - tau) <= 1e-14):
            return new
        tau = new
    return tau


def _newton_on_exact(A, y, rows, tau, lo, hi):
    """Refine the event times ``tau`` where ``rows @ expm(A tau) y`` crosses zero upwards.

    One time per sample, in ``[lo, hi]`` with the row below zero at ``lo`` and not below at
    ``hi``: Newton steps on the exact solution, bisection when a step leaves the bracket, until the
    value is within rounding of its terms or the step below 1e-12 of the bracket. Returns the
    times, the states there, and whether each converged on a crossing.
    """
    lo, hi = lo.copy(), hi.copy()
    width = hi - lo
    Y = np.empty_like(y)
    ok = np.zeros(tau.size, bool)
    todo = np.arange(tau.size)
    for _ in range(60):
        Yt = np.einsum("nij,nj->ni", expm(A[todo] * tau[todo, None, None]), y[todo])
        Y[todo] = Yt
        r = rows[todo]
        val = np.einsum("ni,ni->n", r, Yt)
        der = np.einsum("ni,nij,nj->n", r, A[todo], Yt)
        lo[todo] = np.where(val < 0, tau[todo], lo[todo])
        hi[todo] = np.where(val >= 0, tau[todo], hi[todo])
        with np.errstate(divide="ignore", invalid="ignore"):
            new = tau[todo] - val / der
        new = np.where((new > lo[todo]) & (new < hi[todo]), new, (lo[todo] + hi[todo]) / 2)
        small = np.abs(val) <= 1e-13 * np.einsum("ni,ni->n", np.abs(r), np.abs(Yt))
        done = small | (np.abs(new - tau[todo]) <= 1e-12 * width[todo])
        ok[todo[done]] = small[done] | (val[done] >= 0)
        tau[todo[~done]] = new[~done]
        todo = todo[~done]
        if not todo.size:
            break
    return tau, Y, ok


@dataclass
class _Samples:
    """The working state of :func:`run_batch`: one row per sample still running.

    Finished samples are dropped by :meth:`compact`; ``ids`` maps rows to the caller's samples.
    """

    ids: np.ndarray          # caller's index of each row
    Y: np.ndarray            # reduced state (plant, z, c)
    t: np.ndarray            # own clock [s]
    stage: np.ndarray        # _DRIVE, _COAST or _DONE
    plastic: np.ndarray      # past the yield angle?
    snug: np.ndarray         # nut angle at the snug torque (nan before)
    A: np.ndarray            # current matrix
    h: np.ndarray            # current step [s]
    Phi: np.ndarray          # expm(A h)
    u_row: np.ndarray        # commanded-voltage row
    R: np.ndarray            # event rows, one per slot
    RA: np.ndarray           # R A: the rows' slopes
    RA4: np.ndarray          # R A^4: their fourth derivatives (the cubic's error bound)
    g0: np.ndarray           # the rows at the current state
    s0: np.ndarray           # their slopes there
    k_p: np.ndarray
    k_i: np.ndarray
    k_nut: np.ndarray
    phi_y: np.ndarray        # yield angle (inf: none)
    u_max: np.ndarray        # extremes of the drive stage
    i_max: np.ndarray
    w_max: np.ndarray
    e_max: np.ndarray

    def compact(self, keep: np.ndarray, out: dict) -> None:
        """Keep only the rows ``keep``, after flushing the extremes of every row to ``out``."""
        for name in ("snug", "plastic", "u_max", "i_max", "w_max", "e_max"):
            out[name][self.ids] = getattr(self, name)
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name)[keep])


class _BatchRun:
    """:func:`run_batch`, step by step: the ramp in lockstep, then per-sample clocks."""

    def __init__(self, fam: Family, k_p, k_i, k_nut, strategy: Strategy, phi_y, alpha: float,
                 step: float, coast_step: float, coast: bool):
        self.fam, self.strategy, self.alpha = fam, strategy, alpha
        self.step, self.coast_step, self.coast = step, coast_step, coast
        self.k_p, self.k_i, self.k_nut, self.phi_y = k_p, k_i, k_nut, phi_y
        self.N = k_p.size
        self.d = fam.n + 2                       # reduced state after the ramp: (x, z, c)
        e_c = np.zeros(self.d)
        e_c[fam.n + 1] = 1.0
        self.e_c, self.never = e_c, -e_c         # an inactive slot: g = -1 always
        self.never_ramp = np.zeros(fam.y0.size)  # the same on the ramp's state (exosystem too)
        self.never_ramp[fam.n + 1] = -1.0
        self.e_phi, self.e_w = np.eye(self.d)[fam.phi_nut], np.eye(self.d)[fam.w_nut]
        self.steps = 0
        self.outcome = np.full(self.N, "not reached", dtype=object)
        self.out = {name: np.full(self.N, np.nan) for name in
                    ("t_stop", "T_stop", "angle_stop", "t_end", "angle_end", "snug")}
        self.out["x_stop"] = np.full((self.N, fam.n + 1), np.nan)
        self.out["track_end"] = np.full(self.N, np.nan)
        self.out.update({name: np.zeros(self.N) for name in ("u_max", "i_max", "w_max",
                                                             "e_max")})
        self.out["plastic"] = np.zeros(self.N, bool)

    # --- the matrices of a stage, affine in the gains and the bolt ---------------------------
    def _nut_terms(self, S: _Samples, idx, plastic, cn, cT):
        """The bolt's part of the matrices: elastic, or bilinear past the yield angle.

        Past it: the stiffness alpha k_nut plus the constant torque (1 - alpha) k_nut phi_y.
        """
        k = S.k_nut[idx]
        phi_y = np.where(np.isfinite(S.phi_y[idx]), S.phi_y[idx], 0.0)
        kn = np.where(plastic, self.alpha * k, k)
        T0 = np.where(plastic, (1 - self.alpha) * k * phi_y, 0.0)
        return kn[:, None, None] * cn + T0[:, None, None] * cT

    def _per_sample(self, S: _Samples, idx, parts):
        """The family's matrices for the rows ``idx``: a stacked family's own, else shared."""
        if self.fam.samples is None:
            return parts
        ids = S.ids[idx]
        return tuple(c[ids] for c in parts)

    def _drive_A(self, S: _Samples, phase: int, idx, plastic):
        c0, cp, ci, cn, cT = self._per_sample(S, idx, self.fam.drive[phase])
        return (c0 + S.k_p[idx, None, None] * cp + S.k_i[idx, None, None] * ci
                + self._nut_terms(S, idx, plastic, cn, cT))

    def _coast_A(self, S: _Samples, idx, plastic):
        c0, cn, cT = self._per_sample(S, idx, self.fam.coast)
        return c0 + self._nut_terms(S, idx, plastic, cn, cT)

    def _uc_row(self, S: _Samples, phase: int, idx):
        r0, rp, ri = self.fam.u_c[phase]
        return r0 + S.k_p[idx, None] * rp + S.k_i[idx, None] * ri

    # --- the ramp ------------------------------------------------------------------------------
    def ramp(self) -> _Samples:
        """Run all samples in lockstep through the reference's ramp, in the linear mode.

        The snug torque of the angle and gradient strategies may be passed within it (a long
        ramp, or a snug torque below the free-running nut's damping torque), and so may the
        yield angle and the stop: each crossing is located on the exact solution, as after the
        ramp. Past its yield angle a sample's matrices turn plastic for the rest of the ramp;
        a stopped one keeps its stop state and coasts from it afterwards, its extremes taken
        up to the stop. Returns the working state for the stages after the ramp.
        """
        fam, N, st = self.fam, self.N, self.strategy
        idx = np.arange(N)
        S = _Samples(idx.copy(), None, np.full(N, fam.t_acc), np.full(N, _DRIVE),
                     np.zeros(N, bool), np.full(N, np.nan), None, np.full(N, self.step), None,
                     None, None, None, None, None, None, self.k_p, self.k_i, self.k_nut,
                     self.phi_y, np.zeros(N), np.zeros(N), np.zeros(N), np.zeros(N))
        m0 = max(RAMP_MIN_STEPS, int(np.ceil(fam.t_acc / RAMP_STEP)))
        h0 = fam.t_acc / m0
        A0 = self._drive_A(S, 0, idx, S.plastic)
        Phi0 = expm(A0 * h0)
        Y = np.broadcast_to(fam.y0, (N, fam.y0.size)).copy()
        u_row0 = self._uc_row(S, 0, idx)
        watch_snug = st.kind != "torque"
        snug_row = fam.T.copy()
        snug_row[fam.n + 1] -= st.T_snug if watch_snug else 0.0
        # a stop within the ramp (a long ramp, a low target): located like the snug torque,
        # its state kept, and the sample coasts from there after the ramp
        stopped = np.zeros(N, bool)
        t_stop, Y_stop = np.full(N, np.nan), np.full_like(Y, np.nan)
        yield_row = np.zeros((N, Y.shape[1]))
        yield_row[:, fam.phi_nut] = 1.0
        yield_row[:, fam.n + 1] = -np.where(np.isfinite(self.phi_y), self.phi_y, 0.0)
        yield_row[~np.isfinite(self.phi_y)] = self.never_ramp
        for k in range(m0):
            Y_prev, Y = Y, np.einsum("nij,nj->ni", Phi0, Y)
            running = ~stopped
            if watch_snug:
                up = np.flatnonzero(np.isnan(S.snug) & (Y_prev @ snug_row < 0)
                                    & (Y @ snug_row >= 0))
                if up.size:
                    self._snug_in_ramp(S, up, A0, Y_prev, Y, snug_row, h0)
            # where this step's stop search starts: its beginning, or a yield within it
            Y_from, t_from = Y_prev, np.zeros(N)
            yu = np.flatnonzero(running & ~S.plastic & (np.einsum("ni,ni->n", yield_row, Y_prev)
                                                         < 0)
                                & (np.einsum("ni,ni->n", yield_row, Y) >= 0))
            if yu.size:
                t_from, Y_from = self._yield_in_ramp(S, yu, A0, Phi0, Y_prev, Y, yield_row, h0)
            rows = self._ramp_stop_rows(S, A0)
            up = np.flatnonzero(running & (np.einsum("ni,ni->n", rows, Y_from) < 0)
                                & (np.einsum("ni,ni->n", rows, Y) >= 0))
            if up.size:
                g0 = np.einsum("ni,ni->n", rows[up], Y_from[up])
                g1 = np.einsum("ni,ni->n", rows[up], Y[up])
                zero, rest = np.zeros(up.size), h0 - t_from[up]
                tau, Ys, _ = _newton_on_exact(A0[up], Y_from[up], rows[up],
                                              rest * g0 / (g0 - g1), zero, rest)
                stopped[up], t_stop[up], Y_stop[up] = True, k * h0 + t_from[up] + tau, Ys
            # the extremes up to each sample's stop (its state there in the step it stops)
            self._ramp_extremes(S, running, u_row0, np.where(stopped[:, None], Y_stop, Y))
        saturated = limits.voltage_reached(S.u_max, fam.U_max)
        # a stop that holds at the ramp's end without its crossing found (a safeguard)
        early = ~saturated & ~stopped & \
            (np.einsum("ni,ni->n", self._ramp_stop_rows(S, A0), Y) >= 0)
        if np.any(early):
            what = {"torque": f"the torque target ({st.T_target:g} N·m)",
                    "angle": "the angle after the snug torque",
                    "gradient": "the torque gradient's stop"}[st.kind]
            raise ParameterError(f"run_batch: in {np.count_nonzero(early)} of {N} samples "
                                 f"{what} holds at the end of the reference ramp (the first "
                                 f"{fam.t_acc:g} s) without a crossing located within it")
        d = self.d
        S.Y = Y[:, :d].copy()
        S.A = self._drive_A(S, 1, idx, S.plastic)[:, :d, :d]
        S.Phi = expm(S.A * self.step)
        S.u_row = self._uc_row(S, 1, idx)[:, :d]
        S.R = np.broadcast_to(self.never, (N, len(_SLOTS), d)).copy()
        self._set_drive_rows(S, idx)
        self.outcome[saturated] = "saturated"
        self._finish(S, np.flatnonzero(saturated))
        self._update_slopes(S, idx)
        js = np.flatnonzero(stopped & ~saturated)
        if js.size:                              # stopped within the ramp: coast from there
            S.Y[js], S.t[js] = Y_stop[js, :d], t_stop[js]
            self._apply(S, js, np.zeros(js.size, int))
        return S

    def _yield_in_ramp(self, S: _Samples, yu, A0, Phi0, Y_prev, Y, yield_row, h0):
        """Locate the rows ``yu`` passing their yield angle within this ramp step; go plastic.

        Each is switched to the plastic bolt (``A0``, ``Phi0`` in place) and moved to the
        step's end on it. A row whose stop comes first in the step stays elastic (its stop is
        found as before).
        Returns, per sample, the time into the step and the state where the step's stop search
        starts.
        """
        g0 = np.einsum("ni,ni->n", yield_row[yu], Y_prev[yu])
        g1 = np.einsum("ni,ni->n", yield_row[yu], Y[yu])
        zero = np.zeros(yu.size)
        tau, Yy, _ = _newton_on_exact(A0[yu], Y_prev[yu], yield_row[yu], h0 * g0 / (g0 - g1),
                                      zero, zero + h0)
        first = np.einsum("ni,ni->n", self._ramp_stop_rows(S, A0)[yu], Yy) < 0
        yu, tau, Yy = yu[first], tau[first], Yy[first]
        t_from, Y_from = np.zeros(self.N), Y_prev.copy()
        if not yu.size:
            return t_from, Y_from
        S.plastic[yu] = True
        A0[yu] = self._drive_A(S, 0, yu, S.plastic[yu])
        Phi0[yu] = expm(A0[yu] * h0)
        Y[yu] = np.einsum("nij,nj->ni", expm(A0[yu] * (h0 - tau)[:, None, None]), Yy)
        t_from[yu], Y_from[yu] = tau, Yy
        return t_from, Y_from

    def _ramp_extremes(self, S: _Samples, mask, u_row0, Y) -> None:
        """The drive's extremes over the ramp's states ``Y`` of the rows in ``mask``."""
        fam = self.fam
        uc = np.einsum("ni,ni->n", u_row0, Y)
        ii = np.abs(Y[:, :fam.n] @ fam.i_row[0][:fam.n] + fam.i_row[1] * uc)
        np.maximum(S.u_max, np.where(mask, np.abs(uc), 0.0), out=S.u_max)
        np.maximum(S.i_max, np.where(mask, ii, 0.0), out=S.i_max)
        np.maximum(S.w_max, np.where(mask, Y[:, fam.w_nut], 0.0), out=S.w_max)
        np.maximum(S.e_max, np.where(mask, np.abs(Y @ fam.track[0]), 0.0), out=S.e_max)

    def _ramp_stop_rows(self, S: _Samples, A0) -> np.ndarray:
        """Per sample, the strategy's stop as a row on the ramp's state (>= 0: stop).

        Inactive (always below zero) before the snug torque of the angle and gradient
        strategies.
        """
        fam, st, N = self.fam, self.strategy, self.N
        D = fam.y0.size
        never = np.broadcast_to(self.never_ramp, (N, D))
        if st.kind == "torque":
            rows = np.broadcast_to(fam.T, (N, D)).copy()
            rows[:, fam.n + 1] -= st.T_target
            return rows
        snug = np.isfinite(S.snug)
        if st.kind == "angle":
            rows = np.zeros((N, D))
            rows[:, fam.phi_nut] = 1.0
            rows[:, fam.n + 1] = -np.where(snug, S.snug + st.angle, 0.0)
        else:                                 # dT/dt <= fraction k_nut omega_nut
            rows = -np.einsum("j,njk->nk", fam.T, A0)
            rows[:, fam.w_nut] += st.gradient_fraction * S.k_nut
        return np.where(snug[:, None], rows, never)

    def _snug_in_ramp(self, S: _Samples, up, A0, Y_prev, Y, row, h0) -> None:
        """Record the nut angle where the rows ``up`` pass the snug torque within a ramp step.

        The crossing, between ``Y_prev`` and ``Y`` (one step ``h0`` apart), is located on the
        exact solution of the ramp's matrices ``A0``.
        """
        fam = self.fam
        g0, g1 = Y_prev[up] @ row, Y[up] @ row
        tau = h0 * g0 / (g0 - g1)                     # the secant's root, then Newton
        zero = np.zeros(up.size)
        _, Ys, _ = _newton_on_exact(A0[up], Y_prev[up], np.broadcast_to(row, Y_prev[up].shape),
                                    tau, zero, zero + h0)
        S.snug[up] = Ys[:, fam.phi_nut]

    # --- event rows ----------------------------------------------------------------------------
    def _yield_row(self, S: _Samples, idx):
        off = (S.plastic[idx] | ~np.isfinite(S.phi_y[idx]))[:, None]
        phi_y = np.where(np.isfinite(S.phi_y[idx]), S.phi_y[idx], 0.0)
        return np.where(off, self.never, self.e_phi - phi_y[:, None] * self.e_c)

    def _set_drive_rows(self, S: _Samples, idx) -> None:
        st, T_row, never = self.strategy, self.fam.T[:self.d], self.never
        if st.kind == "torque":
            S.R[idx, 0] = T_row - st.T_target * self.e_c
        else:
            before = np.isnan(S.snug[idx])
            S.R[idx[before], 4] = T_row - st.T_snug * self.e_c
            S.R[idx[~before], 4] = never
            S.R[idx[before], 0] = never          # the stop is watched after the snug torque
            after = idx[~before]
            if st.kind == "angle":
                S.R[after, 0] = self.e_phi - (S.snug[after, None] + st.angle) * self.e_c
            else:
                # frac * k_el * omega_nut - dT/dt >= 0 (dT/dt = T_row A Y)
                TA = np.einsum("j,njk->nk", T_row, S.A[after])
                S.R[after, 0] = st.gradient_fraction * S.k_nut[after, None] * self.e_w - TA
        U = self.fam.U_max * self.e_c
        S.R[idx, 1] = S.u_row[idx] - U
        S.R[idx, 2] = -S.u_row[idx] - U
        S.R[idx, 3] = self._yield_row(S, idx)

    def _set_coast_rows(self, S: _Samples, idx) -> None:
        S.R[idx] = self.never
        S.R[idx, 5] = -self.e_w                  # the nut stops: -omega_nut >= 0
        S.R[idx, 3] = self._yield_row(S, idx)

    def _update_slopes(self, S: _Samples, idx) -> None:
        """The rows' values, slopes and fourth derivatives at the current state."""
        A = S.A[idx]
        A2 = A @ A
        S_RA = np.einsum("nej,njk->nek", S.R[idx], A)
        if S.RA is None:
            S.RA = np.empty_like(S.R)
            S.RA4 = np.empty_like(S.R)
            S.g0 = np.empty(S.R.shape[:2])
            S.s0 = np.empty(S.R.shape[:2])
        S.RA[idx] = S_RA
        S.RA4[idx] = np.einsum("nej,njk->nek", S_RA, A2 @ A)
        S.g0[idx] = np.einsum("nej,nj->ne", S.R[idx], S.Y[idx])
        S.s0[idx] = np.einsum("nej,nj->ne", S.RA[idx], S.Y[idx])

    def _finish(self, S: _Samples, idx) -> None:
        S.stage[idx] = _DONE
        S.R[idx] = self.never
        S.Phi[idx] = np.eye(self.d)

    def _record(self, S: _Samples, mask, X) -> None:
        """Extremes of the drive stage over the states ``X`` of the rows in ``mask``."""
        fam = self.fam
        uc = np.einsum("ni,ni->n", S.u_row, X)
        ii = np.abs(X @ fam.i_row[0][:self.d] + fam.i_row[1] * uc)
        np.maximum(S.u_max, np.where(mask, np.abs(uc), 0.0), out=S.u_max)
        np.maximum(S.i_max, np.where(mask, ii, 0.0), out=S.i_max)
        np.maximum(S.w_max, np.where(mask, X[:, fam.w_nut], 0.0), out=S.w_max)
        np.maximum(S.e_max, np.where(mask, np.abs(X @ fam.track[1][:self.d]), 0.0),
                   out=S.e_max)

    # --- one step --------------------------------------------------------------------------------
    def _grazes(self, S: _Samples, g1, s1, quiet):
        """The event rows that may touch zero between the samples of this step.

        Below zero at both ends, but the cubic through the ends' values and exact slopes, plus
        its error bound, reaches zero in between: ``(row index, slot)`` pairs to re-examine.
        """
        cand = quiet[:, None] & (S.g0 < 0) & (g1 < 0) & (S.s0 > 0) & (s1 < 0)
        if not cand.any():
            return np.zeros(0, int), np.zeros(0, int)
        r, e = np.nonzero(cand)
        h = S.h[r]
        _, peak = hermite_peak(S.g0[r, e], g1[r, e], S.s0[r, e] * h, s1[r, e] * h)
        d4_0 = np.abs(np.einsum("nj,nj->n", S.RA4[r, e], S.Y[r]))
        Yn = np.einsum("nij,nj->ni", S.Phi[r], S.Y[r])
        d4_1 = np.abs(np.einsum("nj,nj->n", S.RA4[r, e], Yn))
        bound = HERMITE_SAFETY * h ** 4 / 384 * np.maximum(d4_0, d4_1)
        near = peak + bound >= 0
        return r[near], e[near]

    def _refine(self, S: _Samples, r, e):
        """Re-examine the steps of rows ``r`` for a crossing of slot ``e`` on exact sub-steps.

        On ``REFINE`` sub-steps: the first sub-interval with a sign change or a peak above
        zero. Returns the rows with a crossing, and a bracket ``(lo, hi)`` of it [s].
        """
        h = S.h[r]
        # the sub-steps' states by one sub-step's matrix, applied REFINE times (not REFINE
        # exponentials: the 16 took half of a Monte Carlo's event work); only a bracket for
        # the Newton steps, which then start from the step's own state
        E = expm(S.A[r] * (h / REFINE)[:, None, None])
        Ys = np.empty((r.size, REFINE + 1, S.Y.shape[1]))
        Ys[:, 0] = S.Y[r]
        for k in range(REFINE):
            Ys[:, k + 1] = np.einsum("nij,nj->ni", E, Ys[:, k])
        g = np.einsum("nj,nkj->nk", S.R[r, e], Ys)
        s = np.einsum("nj,nkj->nk", S.RA[r, e], Ys) * (h[:, None] / REFINE)
        lo = np.full(r.size, np.nan)
        hi = np.full(r.size, np.nan)
        for k in range(REFINE):
            open_ = np.isnan(lo)
            up = open_ & (g[:, k] < 0) & (g[:, k + 1] >= 0)
            lo[up], hi[up] = k, k + 1
            bulge = open_ & ~up & (g[:, k] < 0) & (g[:, k + 1] < 0) & (s[:, k] > 0) & \
                (s[:, k + 1] < 0)
            if bulge.any():
                sp, pk = hermite_peak(g[bulge, k], g[bulge, k + 1], s[bulge, k],
                                      s[bulge, k + 1])
                over = np.flatnonzero(bulge)[pk >= 0]
                lo[over], hi[over] = k, k + sp[pk >= 0]
        found = ~np.isnan(lo)
        step = h[found] / REFINE
        return found, lo[found] * step, hi[found] * step

    def advance(self, S: _Samples, t_max: float) -> bool:
        """Advance every running sample by one step, or to its earliest event.

        Returns False once every sample is done.
        """
        # t_max as reached where the clock's sum of steps falls short of it by rounding only
        over = (S.stage == _DRIVE) & (S.t >= t_max - 1e-9 * S.h)
        if np.any(over):
            idx = np.flatnonzero(over)
            self.out["track_end"][S.ids[idx]] = S.Y[idx] @ self.fam.track[1][:self.d]
            self._finish(S, idx)
        if self.steps % STALL_CHECK_STEPS == 0:
            self._stalls(S)
        live = S.stage != _DONE
        if not np.any(live):
            return False
        if live.size > COMPACT_MIN and np.count_nonzero(live) < live.size // 2:
            S.compact(np.flatnonzero(live), self.out)
            live = live[np.flatnonzero(live)]
        self.steps += 1
        Yn = np.einsum("nij,nj->ni", S.Phi, S.Y)
        g1 = np.einsum("nej,nj->ne", S.R, Yn)
        s1 = np.einsum("nej,nj->ne", S.RA, Yn)
        hit = (S.g0 < 0) & (g1 >= 0)
        quiet = ~hit.any(axis=1)
        # events that touch zero between the samples: re-examined on exact sub-steps
        gr, ge = self._grazes(S, g1, s1, quiet)
        graze = np.zeros(0, int)
        if gr.size:
            found, lo, hi = self._refine(S, gr, ge)
            graze = gr[found]
            quiet[graze] = False
        self._record(S, quiet & (S.stage == _DRIVE), Yn)
        S.Y = np.where(quiet[:, None], Yn, S.Y)
        S.g0 = np.where(quiet[:, None], g1, S.g0)
        S.s0 = np.where(quiet[:, None], s1, S.s0)
        S.t += np.where(quiet & live, S.h, 0.0)
        j_hit = np.flatnonzero(hit.any(axis=1))
        if j_hit.size or graze.size:
            self._locate_and_apply(S, j_hit, hit, Yn, g1, s1, graze,
                                   ge[found] if gr.size else None,
                                   lo if gr.size else None, hi if gr.size else None)
        return True

    def _stalls(self, S: _Samples) -> None:
        """End the drive of the samples that certainly settle without another event.

        Samples whose nut has come to rest (below ``REST_FRACTION`` of the largest speed of
        their run) are judged by the certificate of :class:`~nutrunner_lib.sim.exact.Settling`
        on their current mode's matrix and active event rows; a certain stall is finished as
        ``'stalled'`` instead of running to ``t_max``.
        """
        rest = (S.stage == _DRIVE) & (np.abs(S.Y[:, self.fam.w_nut]) <
                                      REST_FRACTION * np.maximum(S.w_max, 1e-300))
        done = []
        for j in np.flatnonzero(rest):
            active = [e for e in range(len(_SLOTS)) if not np.array_equal(S.R[j, e], self.never)]
            rows = {_SLOTS[e]: S.R[j, e] for e in active}
            if "stop" not in rows:
                continue
            if Settling(S.A[j], rows).margin(S.Y[j]) < 0:
                done.append(j)
        if done:
            done = np.array(done)
            self.outcome[S.ids[done]] = "stalled"
            self._finish(S, done)

    def _locate_and_apply(self, S: _Samples, j, hit, Yn, g1, s1, graze, graze_slot, lo, hi):
        """Locate the earliest event of each hit row on the exact solution, then apply it.

        ``j``: the rows with a sign change in the step (``hit``: which slots); ``graze``: the
        rows whose sub-steps found a crossing between the samples, of slot ``graze_slot`` in
        ``[lo, hi]`` [s]. A graze that the exact solution does not confirm moves on like a
        quiet step.
        """
        hj = S.h[j]
        ok = hit[j]
        # sign changes: the earliest root of the cubics of the hit slots, in the step's time
        tau = np.full(ok.shape, np.inf)
        hb = np.broadcast_to(hj[:, None], ok.shape)
        tau[ok] = _hermite_root(S.g0[j][ok], g1[j][ok], S.s0[j][ok] * hb[ok],
                                s1[j][ok] * hb[ok]) * hb[ok]
        slot = np.argmin(tau, axis=1)
        tk = tau[np.arange(j.size), slot]
        lo_j, hi_j = np.zeros(j.size), hj.copy()
        n_sign = j.size
        if graze.size:
            j = np.concatenate([j, graze])
            slot = np.concatenate([slot, graze_slot])
            tk = np.concatenate([tk, (lo + hi) / 2])
            lo_j, hi_j = np.concatenate([lo_j, lo]), np.concatenate([hi_j, hi])
        tk, Ys, converged = _newton_on_exact(S.A[j], S.Y[j], S.R[j, slot], tk, lo_j, hi_j)
        real = converged | (np.arange(j.size) < n_sign)
        miss = j[~real]
        if miss.size:                       # the cubic promised a crossing that is not there
            quiet = np.zeros(S.stage.size, bool)
            quiet[miss] = True
            self._record(S, quiet & (S.stage == _DRIVE), Yn)
            S.Y[miss], S.g0[miss], S.s0[miss] = Yn[miss], g1[miss], s1[miss]
            S.t[miss] += S.h[miss]
            j, slot, tk, Ys = j[real], slot[real], tk[real], Ys[real]
        S.Y[j] = Ys
        S.t[j] += tk
        mask = np.zeros(S.stage.size, bool)
        mask[j[S.stage[j] == _DRIVE]] = True
        self._record(S, mask, S.Y)
        self._apply(S, j, slot)

    def _apply(self, S: _Samples, j, slot) -> None:
        """Apply each located event: stop (then coast or finish), saturation, nut stop, ...

        The events: the stop, the voltage limits (saturated), the nut stopping, yield, snug.
        """
        fam, out, changed = self.fam, self.out, []
        for s_idx, name in enumerate(_SLOTS):
            js = j[slot == s_idx]
            if not js.size:
                continue
            ids = S.ids[js]
            if name == "stop":
                out["t_stop"][ids] = S.t[js]
                out["x_stop"][ids] = S.Y[js, :fam.n + 1]
                out["T_stop"][ids] = S.Y[js] @ fam.T[:self.d]
                out["angle_stop"][ids] = S.Y[js, fam.phi_nut]
                self.outcome[ids] = "stopped"
                if self.coast:
                    S.stage[js] = _COAST
                    S.h[js] = self.coast_step
                    changed.append(js)
                else:
                    self._finish(S, js)
            elif name in ("upper limit", "lower limit"):
                self.outcome[ids] = "saturated"
                self._finish(S, js)
            elif name == "nut stops":
                out["t_end"][ids] = S.t[js]
                out["angle_end"][ids] = S.Y[js, fam.phi_nut]
                self._finish(S, js)
            elif name == "yield":
                S.plastic[js] = True
                changed.append(js)
            elif name == "snug":
                S.snug[js] = S.Y[js, fam.phi_nut]
                changed.append(js)
        if changed:
            js = np.unique(np.concatenate(changed))
            drv, cst = js[S.stage[js] == _DRIVE], js[S.stage[js] == _COAST]
            if drv.size:
                S.A[drv] = self._drive_A(S, 1, drv, S.plastic[drv])[:, :self.d, :self.d]
                self._set_drive_rows(S, drv)
            if cst.size:
                S.A[cst] = self._coast_A(S, cst, S.plastic[cst])[:, :self.d, :self.d]
                self._set_coast_rows(S, cst)
            S.Phi[js] = expm(S.A[js] * S.h[js, None, None])
        self._update_slopes(S, j)

    def result(self, S: _Samples) -> Batch:
        S.compact(np.zeros(0, int), self.out)
        o = self.out
        return Batch(self.outcome, o["t_stop"], o["x_stop"], o["T_stop"], o["angle_stop"],
                     o["t_end"], o["angle_end"], o["snug"], o["plastic"], o["w_max"],
                     o["u_max"], o["i_max"], o["e_max"], o["track_end"], self.steps)


def _check_inputs(fam: Family, k_p, k_i, k_nut, t_max, yield_angle, alpha, step, coast_step):
    """The inputs of :func:`run_batch` as 1-D arrays of one length, or a named error."""
    arrays = [np.asarray(v, float) for v in (k_p, k_i, k_nut)]
    if any(a.size == 0 for a in arrays):
        raise ParameterError("run_batch: k_p, k_i and k_nut must each hold at least one value")
    try:
        k_p, k_i, k_nut = (a.ravel() for a in np.broadcast_arrays(*arrays))
    except ValueError:
        raise ParameterError(f"run_batch: k_p, k_i and k_nut have shapes "
                             f"{[a.shape for a in arrays]}, which do not broadcast to one "
                             f"length") from None
    N = k_p.size
    if fam.samples is not None and N != fam.samples:
        if N != 1:
            raise ParameterError(f"run_batch: {N} samples for a stacked family of "
                                 f"{fam.samples}; expected one per family (or one for all)")
        k_p, k_i, k_nut = (np.full(fam.samples, v[0]) for v in (k_p, k_i, k_nut))
        N = fam.samples
    if N > MAX_SAMPLES:
        raise ParameterError(f"run_batch: {N:,} samples; expected at most {MAX_SAMPLES:,}")
    if not np.all(np.isfinite(k_p) & (k_p > 0)):
        raise ParameterError("run_batch: k_p must be finite and > 0 [V·s/rad] for every sample")
    for name, v in (("k_i", k_i), ("k_nut", k_nut)):
        if not np.all(np.isfinite(v) & (v >= 0)):
            raise ParameterError(f"run_batch: {name} must be finite and >= 0 for every sample "
                                 f"(k_nut = 0: the run-down)")
    if not (np.isfinite(t_max) and t_max > fam.t_acc):
        raise ParameterError(f"run_batch: t_max = {t_max!r}: expected a time [s] longer than "
                             f"the reference ramp ({fam.t_acc} s)")
    for name, h in (("step", step), ("coast_step", coast_step)):
        if not (isinstance(h, numbers.Real) and np.isfinite(h) and 0 < h <= t_max):
            raise ParameterError(f"run_batch: {name} = {h!r}: expected a time step > 0 [s], "
                                 f"at most t_max")
    if t_max / step > MAX_STEPS:
        raise ParameterError(f"run_batch: t_max / step = {t_max / step:.3g} steps; expected at "
                             f"most {MAX_STEPS:,} (a shorter t_max or a longer step)")
    phi_y = np.full(N, np.inf) if yield_angle is None else \
        np.broadcast_to(np.asarray(yield_angle, float), (N,)).copy()
    if np.any(~(phi_y > 0)):
        raise ParameterError("run_batch: yield_angle must be > 0 [rad] for every sample")
    if not 0 <= alpha < 1:
        raise ParameterError(f"run_batch: alpha = {alpha!r}: expected 0 <= alpha < 1")
    return k_p, k_i, k_nut, phi_y


def step_landing_on(fam: Family, t_max: float) -> float:
    """The longest drive step [s], at most :data:`STEP`, that lands on ``t_max`` from the ramp.

    Its multiples from the ramp's end reach ``t_max`` exactly, so a run's end state
    (``Batch.track_end``) is the state at ``t_max``, as a single run that ends there gives it.
    """
    after = t_max - fam.t_acc
    return after / math.ceil(after / STEP * (1 - 1e-12))


def run_batch(fam: Family, k_p, k_i, k_nut, strategy: Strategy, t_max: float = 20.0, *,
              yield_angle=None, alpha: float = 0.05, coast: bool = True,
              step: float = STEP, coast_step: float = COAST_STEP) -> Batch:
    """Run N clamping loops at once (arrays broadcast to a common length N).

    The reference's ramp runs in lockstep for all samples; after it each sample has its own
    clock and stage (drive, coast, done). A step moves every running sample on by its exact
    step matrix; a sample whose event rows cross zero in the step — a sign change, or a graze
    between the samples (the cubic through the ends' exact values and slopes, with its error
    bound, re-examined on exact sub-steps) — stops at the earliest crossing, located on the
    exact solution, and the event is applied.

    Parameters
    ----------
    fam : Family
        From :func:`clamp_family`.
    k_p, k_i : array_like
        PI gains [V·s/rad], [V/rad].
    k_nut : array_like
        Elastic nut stiffness (bolt + thread friction) [N·m/rad].
    strategy : Strategy
        The switch-off rule.
    t_max : float
        Longest drive stage [s].
    yield_angle : array_like, optional
        Nut angle [rad] at which the bolt yields (bilinear bolt); none: elastic throughout.
    alpha : float
        Plastic stiffness as a fraction of the elastic one (with ``yield_angle``).
    coast : bool
        Simulate the overrun after the switch-off.
    step, coast_step : float
        Sample steps [s] of the drive and coast stages (the event watch).

    Returns
    -------
    Batch
        Per-sample results.
    """
    k_p, k_i, k_nut, phi_y = _check_inputs(fam, k_p, k_i, k_nut, t_max, yield_angle, alpha,
                                           step, coast_step)
    run = _BatchRun(fam, k_p, k_i, k_nut, strategy, phi_y, alpha, step, coast_step, coast)
    samples = run.ramp()
    while run.advance(samples, t_max):
        pass
    return run.result(samples)


def _gains_on_one_plant(make_plant_loop):
    """``make_loop(k_p, k_i, k_nut)`` that builds the plant once per ``k_nut``.

    The gains enter only the controller: the loop of other gains is the same plant with them
    (``dataclasses.replace``), which halves the work of a family.
    """
    plants = {}

    def make_loop(k_p, k_i, k_nut):
        if k_nut not in plants:
            plants[k_nut] = make_plant_loop(k_nut)
        return dataclasses.replace(plants[k_nut], gains=PIGains(k_p, k_i))

    return make_loop


def tool_fixed_family(P: Parameters, check: bool = True) -> Family:
    """The clamping loop of tasks 9-10 (tool fixed, 4th order) as an affine family."""
    ref = P.clamp_reference
    return clamp_family(_gains_on_one_plant(lambda k_nut: make_speed_loop(
        P.motor, P.drivetrain, PIGains(1.0, 0.0), ref, P.U_max, k_nut=k_nut)), P.drivetrain.n,
        check)


def held_family(P: Parameters, check: bool = True) -> Family:
    """The clamping loop of task 11 (the operator holds the tool, 6th order)."""
    ref = P.clamp_reference
    return clamp_family(_gains_on_one_plant(lambda k_nut: make_held_speed_loop(
        P.motor, P.drivetrain, P.hold, PIGains(1.0, 0.0), ref, P.U_max, k_nut=k_nut)),
        P.drivetrain.n, check)
