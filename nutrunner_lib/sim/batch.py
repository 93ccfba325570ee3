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

The reference ramp must be over before any event (the batch route checks it); the clamping
runs here take seconds, the ramp 50 ms.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError
from ..controllers.pi import PIGains, SpeedLoop, make_held_speed_loop, make_speed_loop
from ..params import Parameters
from .exact import augment, expm

__all__ = ["Strategy", "Batch", "Family", "clamp_family", "tool_fixed_family", "held_family",
           "run_batch", "STEP", "COAST_STEP"]

#: Sample step [s] of the drive stage (the solution is exact; this is the event watch).
STEP = 1e-2
#: Sample step [s] of the coast stage (the overrun lasts ~8 ms; the torsional mode rings at
#: ~1.7 kHz, and 1e-4 s reproduces the solver route's overrun to 1e-11 rad).
COAST_STEP = 1e-4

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
    """Stacks of loop matrices affine in ``(k_p, k_i, k_nut, T_0)``, for both reference
    phases, plus the rows of the signals the events use.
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


def clamp_family(make_loop: Callable[[float, float, float], SpeedLoop],
                 ratio: float = 1.0) -> Family:
    """Build the affine family from ``make_loop(k_p, k_i, k_nut) -> SpeedLoop`` (the clamping
    loop with those gains and nut stiffness; the rest fixed). ``ratio``: the total gear ratio,
    for the nut's tracking error (the reference is at the motor).
    """
    base = (0.1, 1.0, 100.0)
    augs = [augment(make_loop(*base))]
    for j in range(3):
        theta = list(base)
        theta[j] += 1.0
        augs.append(augment(make_loop(*theta)))
    a0 = augs[0]
    n, d = a0.n, a0.y0.size
    L0 = make_loop(*base)
    w_nut = L0.nut_speed_index
    phi_nut = L0.nut_angle_index
    ic = n + 1
    drive, uc = [], []
    for phase in (0, 1):
        M = [a.A["linear", phase] for a in augs]
        dirs = [M[j + 1] - M[0] for j in range(3)]
        intercept = M[0] - sum(t * D for t, D in zip(base, dirs))
        dT0 = np.zeros((d, d))
        dT0[w_nut, ic] = dirs[2][w_nut, phi_nut]       # -1/J_nut: a torque T_0 against the nut
        # affine check at another point (a misuse, e.g. a nonlinear builder, fails here)
        probe = (0.37, 11.0, 250.0)
        want = augment(make_loop(*probe)).A["linear", phase]
        got = intercept + sum(t * D for t, D in zip(probe, dirs))
        if not np.allclose(got, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want))):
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
        uc.append((rows[0] - sum(t * D for t, D in zip(base, du)), du[0], du[1]))
    k = L0.output_names.index("i")
    i_row = (np.concatenate([L0.C[k], np.zeros(d - n)]), float(L0.D[k, 0]))
    track = tuple(a0.r[phase] / ratio - np.eye(d)[w_nut] for phase in (0, 1))
    return Family(tuple(drive), coast, tuple(uc), a0.T.copy(), i_row, a0.y0.copy(), n,
                  phi_nut, w_nut, a0.t_acc, a0.U_max, track)


@dataclass(frozen=True)
class Batch:
    """Per-sample results of :func:`run_batch` (arrays of length N, SI units)."""

    outcome: np.ndarray      # 'stopped', 'saturated' or 'not reached'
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
    steps: int               # loop iterations (all samples advance together)

    def __len__(self):
        return self.outcome.size


def _hermite_root(g0, g1, s0, s1, h):
    """Root in (0, h] of the cubic Hermite through (0, g0, s0), (h, g1, s1), g0 < 0 <= g1:
    safeguarded Newton, vectorised.
    """
    lo, hi = np.zeros_like(g0), np.full_like(g0, h)
    tau = h * g0 / (g0 - g1)                      # the secant's root
    for _ in range(30):
        s = tau / h
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        val = h00 * g0 + h10 * h * s0 + h01 * g1 + h11 * h * s1
        der = ((6 * s**2 - 6 * s) * g0 + (3 * s**2 - 4 * s + 1) * h * s0
               + (-6 * s**2 + 6 * s) * g1 + (3 * s**2 - 2 * s) * h * s1) / h
        lo, hi = np.where(val < 0, tau, lo), np.where(val >= 0, tau, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = tau - val / der
        bad = ~((new > lo) & (new < hi))
        new = np.where(bad, (lo + hi) / 2, new)
        if np.all(np.abs(new - tau) <= 1e-14 * h):
            return new
        tau = new
    return tau


def _newton_on_exact(A, y, rows, tau, h):
    """Refine the event times ``tau`` (one per sample, in ``[0, h]``) where ``rows @
    expm(A tau) y`` crosses zero upwards: Newton steps on the exact solution, bisection when a
    step leaves the bracket, until the value is within rounding of its terms or the step below
    1e-12 h; returns the times and the states there.
    """
    lo, hi = np.zeros_like(tau), h.copy()
    Y = np.empty_like(y)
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
        done = (np.abs(val) <= 1e-13 * np.einsum("ni,ni->n", np.abs(r), np.abs(Yt))) | \
            (np.abs(new - tau[todo]) <= 1e-12 * h[todo])
        tau[todo[~done]] = new[~done]
        todo = todo[~done]
        if not todo.size:
            break
    return tau, Y


def run_batch(fam: Family, k_p, k_i, k_nut, strategy: Strategy, t_max: float = 20.0, *,
              yield_angle=None, alpha: float = 0.05, coast: bool = True,
              step: float = STEP, coast_step: float = COAST_STEP) -> Batch:
    """Run N clamping loops at once (arrays broadcast to a common length N).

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
    """
    k_p, k_i, k_nut = np.broadcast_arrays(*(np.asarray(v, float) for v in (k_p, k_i, k_nut)))
    N = k_p.size
    k_p, k_i, k_nut = k_p.ravel(), k_i.ravel(), k_nut.ravel()
    if not np.all(np.isfinite(k_p) & (k_p > 0)):
        raise ParameterError("run_batch: k_p must be finite and > 0 [V·s/rad] for every sample")
    for name, v in (("k_i", k_i), ("k_nut", k_nut)):
        if not np.all(np.isfinite(v) & (v >= 0)):
            raise ParameterError(f"run_batch: {name} must be finite and >= 0 for every sample "
                                 f"(k_nut = 0: the run-down)")
    if not (np.isfinite(t_max) and t_max > fam.t_acc):
        raise ParameterError(f"run_batch: t_max = {t_max!r}: expected a time [s] longer than "
                             f"the reference ramp ({fam.t_acc} s)")
    phi_y = np.full(N, np.inf) if yield_angle is None else \
        np.broadcast_to(np.asarray(yield_angle, float), (N,)).copy()
    if np.any(~(phi_y > 0)):
        raise ParameterError("run_batch: yield_angle must be > 0 [rad] for every sample")
    if not 0 <= alpha < 1:
        raise ParameterError(f"run_batch: alpha = {alpha!r}: expected 0 <= alpha < 1")
    has_yield = np.isfinite(phi_y)
    phi_y_row = np.where(has_yield, phi_y, 0.0)          # finite stand-in where no yield
    n, ic = fam.n, fam.n + 1

    def nut_terms(idx, plastic, cn, cT):
        """The bolt's part of the matrices: elastic, or bilinear past the yield angle
        (stiffness alpha k_nut plus the constant torque (1 - alpha) k_nut phi_y).
        """
        kn = np.where(plastic, alpha * k_nut[idx], k_nut[idx])
        T0 = np.where(plastic, (1 - alpha) * k_nut[idx] * phi_y_row[idx], 0.0)
        return kn[:, None, None] * cn + T0[:, None, None] * cT

    def drive_A(phase, idx, plastic):
        c0, cp, ci, cn, cT = fam.drive[phase]
        return (c0 + k_p[idx, None, None] * cp + k_i[idx, None, None] * ci
                + nut_terms(idx, plastic, cn, cT))

    def coast_A(idx, plastic):
        c0, cn, cT = fam.coast
        return c0 + nut_terms(idx, plastic, cn, cT)

    def uc_row(phase, idx):
        r0, rp, ri = fam.u_c[phase]
        return r0 + k_p[idx, None] * rp + k_i[idx, None] * ri

    # --- the ramp: all samples in lockstep, linear mode, no event allowed -----------------
    all_idx = np.arange(N)
    elastic = np.zeros(N, bool)
    m0 = max(10, int(np.ceil(fam.t_acc / 1e-3)))
    h0 = fam.t_acc / m0
    A0 = drive_A(0, all_idx, elastic)
    Phi0 = expm(A0 * h0)
    Y = np.broadcast_to(fam.y0, (N, fam.y0.size)).copy()
    u_row0 = uc_row(0, all_idx)
    u_max = np.zeros(N)
    i_max = np.zeros(N)
    w_max = np.zeros(N)
    e_max = np.zeros(N)
    for _ in range(m0):
        Y = np.einsum("nij,nj->ni", Phi0, Y)
        uc = np.einsum("ni,ni->n", u_row0, Y)
        u_max = np.maximum(u_max, np.abs(uc))
        i_max = np.maximum(i_max, np.abs(Y[:, :n] @ fam.i_row[0][:n] + fam.i_row[1] * uc))
        w_max = np.maximum(w_max, Y[:, fam.w_nut])
        e_max = np.maximum(e_max, np.abs(Y @ fam.track[0]))
    T_now = Y @ fam.T
    first = {"torque": strategy.T_target, "angle": strategy.T_snug,
             "gradient": strategy.T_snug}[strategy.kind]
    saturated_early = u_max >= fam.U_max
    early = ~saturated_early & ((T_now >= first) | (Y[:, fam.phi_nut] >= phi_y))
    if np.any(early):
        raise ParameterError(f"run_batch: in {np.count_nonzero(early)} of {N} samples the "
                             f"first torque threshold ({first:g} N·m) or the yield angle is "
                             f"passed within the reference ramp (the first {fam.t_acc:g} s); "
                             f"raise the threshold, or use exact.simulate_exact for such a run")
    # --- after the ramp: per-sample clocks, stages and event rows (reduced state) ---------
    # Every array stays full length: a finished sample gets the identity step and no active
    # event, which is cheaper than gathering the live ones on every step.
    d = n + 2
    Y = Y[:, :d].copy()
    t = np.full(N, fam.t_acc)
    stage = np.full(N, _DRIVE)
    plastic = np.zeros(N, bool)
    A_cur = drive_A(1, all_idx, plastic)[:, :d, :d]
    h_cur = np.full(N, step)
    Phi = expm(A_cur * step)
    u_row = uc_row(1, all_idx)[:, :d]
    i_row = fam.i_row[0][:d]
    track_row = fam.track[1][:d]
    T_row = fam.T[:d]
    e_c = np.zeros(d)
    e_c[ic] = 1.0
    never = -e_c                                   # an inactive slot: g = -1 always
    R = np.broadcast_to(never, (N, len(_SLOTS), d)).copy()
    e_phi, e_w = np.eye(d)[fam.phi_nut], np.eye(d)[fam.w_nut]
    U = fam.U_max * e_c
    snug = np.full(N, np.nan)

    def yield_row(idx):
        off = (plastic[idx] | ~has_yield[idx])[:, None]
        return np.where(off, never, e_phi - phi_y_row[idx, None] * e_c)

    def set_gradient_row(idx):
        # frac * k_el * omega_nut - dT/dt >= 0 (dT/dt = T_row A Y), watched after the snug
        TA = np.einsum("j,njk->nk", T_row, A_cur[idx])
        R[idx, 0] = strategy.gradient_fraction * k_nut[idx, None] * e_w - TA

    def set_drive_rows(idx):
        if strategy.kind == "torque":
            R[idx, 0] = T_row - strategy.T_target * e_c
        else:
            before = np.isnan(snug[idx])
            R[idx[before], 4] = T_row - strategy.T_snug * e_c
            R[idx[~before], 4] = never
            R[idx[before], 0] = never              # the stop is watched after the snug torque
            after = idx[~before]
            if strategy.kind == "angle":
                R[after, 0] = e_phi - (snug[after, None] + strategy.angle) * e_c
            else:
                set_gradient_row(after)
        R[idx, 1] = u_row[idx] - U
        R[idx, 2] = -u_row[idx] - U
        R[idx, 3] = yield_row(idx)

    def finish(idx):
        stage[idx] = _DONE
        R[idx] = never
        Phi[idx] = np.eye(d)

    set_drive_rows(all_idx)
    outcome = np.full(N, "not reached", dtype=object)
    outcome[saturated_early] = "saturated"
    finish(np.flatnonzero(saturated_early))
    RA = np.einsum("nej,njk->nek", R, A_cur)
    g0 = np.einsum("nej,nj->ne", R, Y)
    out = {"t_stop": np.full(N, np.nan), "x_stop": np.full((N, n + 1), np.nan),
           "T_stop": np.full(N, np.nan), "angle_stop": np.full(N, np.nan),
           "t_end": np.full(N, np.nan), "angle_end": np.full(N, np.nan)}
    steps = 0
    ids = np.arange(N)                    # the samples the working arrays hold
    full = {"snug": snug, "plastic": plastic, "u_max": u_max, "i_max": i_max, "w_max": w_max,
            "e_max": e_max}

    def record(mask, X):
        """Extremes of the drive stage over the states ``X`` of the samples in ``mask``."""
        uc = np.einsum("ni,ni->n", u_row, X)
        ii = np.abs(X @ i_row + fam.i_row[1] * uc)
        np.maximum(u_max, np.where(mask, np.abs(uc), 0.0), out=u_max)
        np.maximum(i_max, np.where(mask, ii, 0.0), out=i_max)
        np.maximum(w_max, np.where(mask, X[:, fam.w_nut], 0.0), out=w_max)
        np.maximum(e_max, np.where(mask, np.abs(X @ track_row), 0.0), out=e_max)

    while True:
        over = (stage == _DRIVE) & (t >= t_max)
        if np.any(over):
            finish(np.flatnonzero(over))
        live = stage != _DONE
        if not np.any(live):
            break
        if live.size > 256 and np.count_nonzero(live) < live.size // 2:
            # compact: drop the finished samples from the working arrays (their results are
            # already written through ids; the per-sample logic arrays are flushed first)
            for name, arr in (("snug", snug), ("plastic", plastic), ("u_max", u_max),
                              ("i_max", i_max), ("w_max", w_max), ("e_max", e_max)):
                full[name][ids] = arr
            keep = np.flatnonzero(live)
            ids, Y, t, stage, plastic, snug = ids[keep], Y[keep], t[keep], stage[keep], \
                plastic[keep], snug[keep]
            A_cur, h_cur, Phi, u_row, R, RA, g0 = A_cur[keep], h_cur[keep], Phi[keep], \
                u_row[keep], R[keep], RA[keep], g0[keep]
            k_p, k_i, k_nut, phi_y, phi_y_row, has_yield = k_p[keep], k_i[keep], \
                k_nut[keep], phi_y[keep], phi_y_row[keep], has_yield[keep]
            u_max, i_max, w_max, e_max = u_max[keep], i_max[keep], w_max[keep], e_max[keep]
            live = live[keep]
        steps += 1
        Yn = np.einsum("nij,nj->ni", Phi, Y)
        g1 = np.einsum("nej,nj->ne", R, Yn)
        hit = (g0 < 0) & (g1 >= 0)
        any_hit = hit.any(axis=1)
        quiet = ~any_hit
        record(quiet & (stage == _DRIVE), Yn)
        Yo = Y
        Y = np.where(quiet[:, None], Yn, Y)
        g0 = np.where(quiet[:, None], g1, g0)
        t += np.where(quiet & live, h_cur, 0.0)
        if not np.any(any_hit):
            continue
        # --- locate the earliest event of each hit sample --------------------------------
        j = np.flatnonzero(any_hit)
        s0 = np.einsum("nej,nj->ne", RA[j], Yo[j])
        s1 = np.einsum("nej,nj->ne", RA[j], Yn[j])
        hj = h_cur[j]
        ok = hit[j]
        tau = np.full(ok.shape, np.inf)
        hb = np.broadcast_to(hj[:, None], ok.shape)
        # the cubic in the step's own time s = tau/h: slopes times h
        tau[ok] = _hermite_root(g0[j][ok], g1[j][ok], s0[ok] * hb[ok], s1[ok] * hb[ok], 1.0) \
            * hb[ok]
        slot = np.argmin(tau, axis=1)
        tk = tau[np.arange(j.size), slot]
        rows = R[j, slot]
        Aj = A_cur[j]
        tk, Ys = _newton_on_exact(Aj, Yo[j], rows, tk, hj)
        Y[j] = Ys
        t[j] += tk
        mask = np.zeros(stage.size, bool)
        mask[j[stage[j] == _DRIVE]] = True
        record(mask, Y)
        changed = []
        for s_idx, name in enumerate(_SLOTS):
            js = j[slot == s_idx]
            if not js.size:
                continue
            if name == "stop":
                out["t_stop"][ids[js]] = t[js]
                out["x_stop"][ids[js]] = Y[js, :n + 1]
                out["T_stop"][ids[js]] = Y[js] @ T_row
                out["angle_stop"][ids[js]] = Y[js, fam.phi_nut]
                outcome[ids[js]] = "stopped"
                if coast:
                    stage[js] = _COAST
                    h_cur[js] = coast_step
                    changed.append(js)
                else:
                    finish(js)
            elif name in ("upper limit", "lower limit"):
                outcome[ids[js]] = "saturated"
                finish(js)
            elif name == "nut stops":
                out["t_end"][ids[js]] = t[js]
                out["angle_end"][ids[js]] = Y[js, fam.phi_nut]
                finish(js)
            elif name == "yield":
                plastic[js] = True
                changed.append(js)
            elif name == "snug":
                snug[js] = Y[js, fam.phi_nut]
                changed.append(js)
        if changed:
            js = np.unique(np.concatenate(changed))
            drv_j, cst_j = js[stage[js] == _DRIVE], js[stage[js] == _COAST]
            if drv_j.size:
                A_cur[drv_j] = drive_A(1, drv_j, plastic[drv_j])[:, :d, :d]
                set_drive_rows(drv_j)
            if cst_j.size:
                A_cur[cst_j] = coast_A(cst_j, plastic[cst_j])[:, :d, :d]
                R[cst_j] = never
                R[cst_j, 5] = -e_w                 # the nut stops: -omega_nut >= 0
                R[cst_j, 3] = yield_row(cst_j)
            Phi[js] = expm(A_cur[js] * h_cur[js, None, None])
            RA[js] = np.einsum("nej,njk->nek", R[js], A_cur[js])
        g0[j] = np.einsum("nej,nj->ne", R[j], Y[j])
    for name, arr in (("snug", snug), ("plastic", plastic), ("u_max", u_max),
                      ("i_max", i_max), ("w_max", w_max), ("e_max", e_max)):
        full[name][ids] = arr
    return Batch(outcome, out["t_stop"], out["x_stop"], out["T_stop"], out["angle_stop"],
                 out["t_end"], out["angle_end"], full["snug"], full["plastic"], full["w_max"],
                 full["u_max"], full["i_max"], full["e_max"], steps)


def tool_fixed_family(P: Parameters) -> Family:
    """The clamping loop of tasks 9-10 (tool fixed, 4th order) as an affine family."""
    ref = P.clamp_reference
    return clamp_family(lambda k_p, k_i, k_nut: make_speed_loop(
        P.motor, P.drivetrain, PIGains(k_p, k_i), ref, P.U_max, k_nut=k_nut), P.drivetrain.n)


def held_family(P: Parameters) -> Family:
    """The clamping loop of task 11 (the operator holds the tool, 6th order)."""
    ref = P.clamp_reference
    return clamp_family(lambda k_p, k_i, k_nut: make_held_speed_loop(
        P.motor, P.drivetrain, P.hold, PIGains(k_p, k_i), ref, P.U_max, k_nut=k_nut),
        P.drivetrain.n)
