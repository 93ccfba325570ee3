"""Piecewise-exact simulation of the PI speed loop (the fast route, for sliders and sweeps).

The closed loop of :class:`~nutrunner_lib.controllers.pi.SpeedLoop` is linear in each of three
*modes* — the controller output inside its limits, saturated at ``+U_max``, saturated at
``-U_max`` — and the reference (:class:`~nutrunner_lib.controllers.pi.SmoothRamp`) is the output of
a small linear *exosystem*: ``r = F (t/t_acc - sin(w t)/(2 pi))`` while it accelerates, ``r = F``
after, with the states ``c = 1``, ``p = t``, ``s = sin w t``, ``co = cos w t`` (the assignment's
ramp-then-constant :class:`~nutrunner_lib.controllers.pi.LinearRamp` is the same without the
sine term). Stacking plant,
integral state ``z`` and exosystem gives an autonomous linear system ``Y' = A_m Y`` per mode and
reference phase, which is advanced *exactly* by its matrix exponential: there is no truncation
error at any step size. The step only sets how finely the event functions are watched between
exact samples.

The events are linear functions of ``Y``: the sensed torque reaching its target (the stop), the
commanded voltage reaching or leaving a limit (a mode change), the nut speed changing sign (a
watch, recorded). Each is bracketed on the sample grid — a sign change, or a cubic-Hermite
interpolant through the samples and their exact slopes that dips across zero between them — and
then located by a safeguarded Newton iteration on the exact solution ``expm(A tau) Y_k``. The
sensed torque at the stop therefore equals the target to rounding error, as with the solver
events of :func:`~nutrunner_lib.sim.solver.simulate_until`; the two routes are checked against
each other in the tests.

A run costs a handful of matrix exponentials and a few matrix products per reference phase
(the samples of a phase come from repeated squaring, ``Y_{2m} = Phi^m Y_m``), not thousands of
right-hand-side calls: about a millisecond for a clamping run (``python -m nutrunner_lib bench``).

Repeated squaring also gives the response of a linear model from its matrices to a constant
input (:func:`linear_step`, the voltage steps of tasks 2, 6 and 8), without python-control,
whose import costs seconds.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError, check_kwargs, require
from ..controllers.pi import SpeedLoop
from .results import LoopRun, SimResult, Stop

__all__ = ["Augmented", "augment", "simulate_exact", "settled_below", "Settling", "event_rows",
           "propagate", "linear_step", "expm", "balancing",
           "STEP", "MAX_SWITCHES", "MAX_SAMPLES"]

#: Sample step [s] at which the event functions are watched (the solution itself is exact).
STEP = 2e-3
#: Mode changes after which a run is declared chattering (a guard against hangs).
MAX_SWITCHES = 200
#: The reference's acceleration is watched this many times finer than ``STEP``, and at least
#: this many samples long.
RAMP_REFINE, RAMP_SAMPLES = 4, 100
#: The first window [s] propagated after the ramp; each next one is twice as long.
WINDOW = 0.5
#: Largest number of samples a run may store (t_max / step): a bound on memory.
MAX_SAMPLES = 2_000_000

_EXO = ("c", "p", "s", "co")
_MODES = ("linear", "upper limit", "lower limit")


@dataclass(frozen=True)
class Augmented:
    """The loop as autonomous linear systems ``Y' = A[mode, phase] Y``, ``Y = (x, z, exo)``.

    ``rows`` hold linear functions of ``Y`` (each a row vector): ``u_c`` (commanded voltage),
    ``r`` (reference) per phase and ``T`` (sensed torque).
    """

    A: dict                  # (mode, phase) -> (d x d)
    u_c: tuple               # per phase: row of the commanded voltage
    r: tuple                 # per phase: row of the reference
    T: np.ndarray            # sensed torque row (the plant's D has no voltage term for it)
    y0: np.ndarray           # initial state: plant and z at rest, exosystem started
    n: int                   # plant order
    t_acc: float
    U_max: float


def augment(L: SpeedLoop, modes: tuple = _MODES) -> Augmented:
    """Build the mode/phase matrices of a :class:`~nutrunner_lib.controllers.pi.SpeedLoop`.

    ``modes``: those of ``("linear", "upper limit", "lower limit")`` to build (an affine
    family of loops needs only the linear one).
    """
    n = L.n_plant
    d = n + 1 + len(_EXO)
    iz, ic, ip, is_, ico = n, n + 1, n + 2, n + 3, n + 4
    F, t_acc = float(L.reference.final), float(L.reference.t_acc)
    w = 2 * np.pi / t_acc
    k_p, k_i = L.gains.k_p, L.gains.k_i
    B = L.B[:, 0]
    s_row = np.zeros(d)
    s_row[L.speed_index] = 1.0
    r_rows = []
    for phase in (0, 1):
        r = np.zeros(d)
        if phase == 0:
            # the smooth ramp's sine term; the assignment's linear ramp has none
            r[ip], r[is_] = F / t_acc, -F / (2 * np.pi) * L.reference.sine_weight
        else:
            r[ic] = F
        r_rows.append(r)
    u_rows = []
    for r in r_rows:
        u = k_p * (r - s_row)
        u[iz] += k_i
        u_rows.append(u)
    exo = np.zeros((d, d))
    exo[ip, ic] = 1.0
    exo[is_, ico], exo[ico, is_] = w, -w
    A = {}
    for phase, (r, u) in enumerate(zip(r_rows, u_rows, strict=True)):
        for mode in modes:
            M = exo.copy()
            M[:n, :n] = L.A
            e_row = r - s_row
            if mode == "linear":
                M[:n] += np.outer(B, u)
                M[iz] = e_row
            else:
                sigma = 1.0 if mode == "upper limit" else -1.0
                M[:n, ic] += B * sigma * L.U_max
                if L.anti_windup:
                    # z' = e + (u - u_c)/k_p = sigma U/k_p - (k_i/k_p) z
                    M[iz, ic] = sigma * L.U_max / k_p
                    M[iz, iz] = -k_i / k_p
                else:
                    M[iz] = e_row
            A[mode, phase] = M
    T = np.zeros(d)
    T[:n] = L.torque_row
    y0 = np.zeros(d)
    y0[ic], y0[ico] = 1.0, 1.0
    return Augmented(A, tuple(u_rows), tuple(r_rows), T, y0, n, t_acc, float(L.U_max))


# Padé(13) coefficients of Higham (2005), "The scaling and squaring method for the matrix
# exponential revisited", SIAM J. Matrix Anal. Appl. 26(4), 1179-1193, with theta_13.
_PADE13 = (64764752532480000., 32382376266240000., 7771770303897600., 1187353796428800.,
           129060195264000., 10559470521600., 670442572800., 33522128640., 1323241920.,
           40840800., 960960., 16380., 182., 1.)
_THETA13 = 5.371920351148152


def balancing(A) -> np.ndarray:
    """The diagonal balancing scale of ``A`` (or of a stack's entrywise largest magnitudes)."""
    import scipy.linalg as sl

    A = np.asarray(A, float)
    pattern = A if A.ndim == 2 else np.max(np.abs(A.reshape(-1, *A.shape[-2:])), axis=0)
    return sl.matrix_balance(pattern, permute=False, separate=True)[1][0]


def expm(A, scale=None):
    """Matrix exponential by scaling and squaring with a Padé(13) approximant (Higham 2005).

    After a diagonal balancing similarity (LAPACK ``gebal``).

    Works on one matrix or a stack (``(..., d, d)``; a stack shares one balancing, taken from
    the entrywise largest magnitudes, and one scaling). Written here rather than calling
    ``scipy.linalg.expm`` because the latter's compiled kernel calls a multi-threaded BLAS even
    for a 9 x 9 matrix: measured on this 2-core machine with the other core busy (a browser, a
    notebook server), it takes a median 6 ms instead of 25 µs — the difference between a live
    slider and a sluggish one. numpy's ``matmul`` and ``solve`` used here do not have that
    problem. The loop matrices are badly scaled (entries from 1 to 1e8 per second): balancing
    cuts their norm ~250-fold and with it the squarings, which keeps the exponential accurate to
    ~1e-14 relative, as scipy's is. Agreement with scipy is a unit test. ``scale``: a
    balancing from :func:`balancing`, for repeated exponentials of multiples of one matrix.
    """
    A = np.asarray(A, float)
    if not np.all(np.isfinite(A)):
        raise ParameterError("expm: the matrix has a NaN or infinite entry")
    scale = balancing(A) if scale is None else scale
    A = A * (1.0 / scale)[:, None] * scale[None, :]
    norm = np.max(np.sum(np.abs(A), axis=-2)) if A.size else 0.0
    s = max(0, int(np.ceil(np.log2(norm / _THETA13)))) if norm > _THETA13 else 0
    A = A / 2.0 ** s
    b = _PADE13
    eye = np.broadcast_to(np.eye(A.shape[-1]), A.shape)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2
             + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 \
        + b[0] * eye
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return E * scale[:, None] * (1.0 / scale)[None, :]


def _rows_times(Y, M, chunk=2048):
    """``Y @ M.T`` for a tall ``Y``, in blocks of at most ``chunk`` rows.

    OpenBLAS runs a product on one thread while ``rows x cols x inner`` stays below ~262 000,
    and on two above; with the other core busy (a browser, a notebook server) the second thread
    can wait a scheduling slice. Blocks of 2048 rows of a 9-state loop stay on one thread.
    """
    if Y.shape[0] <= chunk:
        return Y @ M.T
    return np.concatenate([Y[k:k + chunk] @ M.T for k in range(0, Y.shape[0], chunk)])


def propagate(A, y, h, m):
    """``Y_k = expm(A h)^k y`` for k = 0..m, by repeated squaring (shape (m+1, d))."""
    return _powers(expm(A * h), y, m)


def _powers(P, y, m):
    """``Y_k = P^k y`` for k = 0..m, by repeated squaring (shape (m+1, d))."""
    out = np.empty((m + 1, y.size))
    out[0] = y
    filled = 1
    while filled < m + 1:
        take = min(filled, m + 1 - filled)
        out[filled:filled + take] = _rows_times(out[:take], P)
        filled += take
        if filled < m + 1:
            P = P @ P
    return out


def linear_step(A, B, C, D, t, u, states, outputs, input_name: str = "u") -> SimResult:
    """Response of ``x' = A x + B u``, ``y = C x + D u`` from rest to a constant input.

    The input is held as a state, ``(x, u)' = [[A, B], [0, 0]] (x, u)``, and the samples are
    advanced by the matrix exponential of that system, by repeated squaring: exact on any step.
    python-control's ``forced_response`` of the same model agrees to rounding (a test). The
    exponential is scipy's, not the sliders' faster :func:`expm`: over thousands of steps a slow
    mode compounds the step matrix's error, and task 8's 40 s clamping step stays within 2e-11
    of the exact solution with scipy's, 4e-10 with :func:`expm`.

    Parameters
    ----------
    A, B, C, D : array_like
        The model's matrices, one input (``B`` and ``D`` have one column).
    t : array_like
        Uniform time grid [s] from 0.
    u : float
        The input from t = 0, in the model's unit (e.g. [V]).
    states, outputs : sequence of str
        Names of the states and of the outputs (the rows of ``C``); the signals carry them.
    input_name : str
        Name of the input's signal.
    """
    import scipy.linalg as sl

    u = require("u", u, "finite", "linear_step")
    A, B, C, D = (np.atleast_2d(np.asarray(X, float)) for X in (A, B, C, D))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape != (n, 1) or C.shape != (len(outputs), n) \
            or D.shape != (len(outputs), 1) or len(states) != n:
        raise ParameterError(f"linear_step: A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape} "
                             f"do not fit {len(states)} states, one input and {len(outputs)} "
                             f"outputs")
    t = np.asarray(t, float)
    h = np.diff(t)
    if t.ndim != 1 or t.size < 2 or t[0] != 0 or not np.allclose(h, h[0], rtol=1e-9):
        raise ParameterError("linear_step: needs a uniform time grid from 0")
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B[:, 0]
    y0 = np.zeros(n + 1)
    y0[n] = u
    Y = _powers(sl.expm(M * float(h[0])), y0, t.size - 1)
    X = Y[:, :n].T
    out = C @ X + D @ Y[None, :, n]
    signals = {name: X[k] for k, name in enumerate(states)}
    signals.update({name: out[k] for k, name in enumerate(outputs)})
    signals[input_name] = np.full_like(t, u)
    return SimResult(t, signals, tuple(states), {"method": "exact (matrix exponential)"})


def _hermite(g0, g1, s0, s1, s):
    """The unit-interval cubic Hermite interpolant at ``s``, and its derivative.

    Through ``(0, g0)`` and ``(1, g1)`` with slopes ``s0``, ``s1`` (scaled to the unit
    interval).
    """
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    val = h00 * g0 + h10 * s0 + h01 * g1 + h11 * s1
    der = ((6 * s**2 - 6 * s) * g0 + (3 * s**2 - 4 * s + 1) * s0
           + (-6 * s**2 + 6 * s) * g1 + (3 * s**2 - 2 * s) * s1)
    return val, der


def hermite_peak(g0, g1, s0, s1):
    """Where and how high the unit-interval cubic Hermite peaks inside the interval.

    For intervals whose slopes say it rises then falls (``s0 > 0 > s1``: exactly one maximum),
    vectorised. The cubic's derivative is the quadratic ``a s^2 + b s + c`` with ``c = s0 > 0``
    at ``s = 0`` and ``a + b + c = s1 < 0`` at ``s = 1``, so it has exactly one root in the
    interval: taken in the cancellation-free form (the root ``c / q`` or ``q / a`` that lies in
    ``[0, 1]``, ``q = -(b + sign(b) sqrt(b^2 - 4ac)) / 2``). Returns ``(s_peak, value)``.
    """
    g0, g1, s0, s1 = (np.asarray(v, float) for v in (g0, g1, s0, s1))
    a = 6 * g0 + 3 * s0 - 6 * g1 + 3 * s1
    b = -6 * g0 - 4 * s0 + 6 * g1 - 2 * s1
    c = s0
    disc = np.sqrt(np.maximum(b * b - 4 * a * c, 0.0))   # > 0 when c > 0 > a + b + c
    q = -0.5 * (b + np.where(b >= 0, disc, -disc))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1, r2 = c / q, q / a
    inside = np.isfinite(r1) & (r1 >= 0) & (r1 <= 1)
    s = np.clip(np.where(inside, r1, np.where(np.isfinite(r2), r2, 0.5)), 0.0, 1.0)
    return s, _hermite(g0, g1, s0, s1, s)[0]


#: Safety factor on the cubic's error bound ``h^4 max|g^(4)| / 384``: the fourth derivative
#: is known exactly at the two ends of a step only.
HERMITE_SAFETY = 4.0
#: A step in which an event may graze zero between its samples is re-examined on this many
#: exact sub-steps.
REFINE = 16


def _grazing(g, dg, d4, h):
    """Intervals where ``g`` is below zero at both samples but may touch zero between them.

    The cubic through the ends' exact values and slopes peaks above minus its error bound
    ``HERMITE_SAFETY h^4 max|g^(4)| / 384``.
    """
    cand = np.flatnonzero((g[:-1] < 0) & (g[1:] < 0) & (dg[:-1] > 0) & (dg[1:] < 0))
    if not cand.size:
        return cand
    _, peak = hermite_peak(g[cand], g[cand + 1], h * dg[cand], h * dg[cand + 1])
    bound = HERMITE_SAFETY * h ** 4 / 384 * np.maximum(np.abs(d4[cand]), np.abs(d4[cand + 1]))
    return cand[peak + bound >= 0]


def _fine_bracket(A, y, row, h):
    """The first crossing of ``row @ Y`` within one step, on ``REFINE`` exact sub-steps.

    A sign change, or a sub-interval whose cubic peaks at or above zero. Returns ``(lo, hi)``
    [s] from the step's start, or None.
    """
    hs = h / REFINE
    Ys = propagate(A, y, hs, REFINE)
    g, dg = Ys @ row, Ys @ (A.T @ row)
    for k in range(REFINE):
        if g[k] < 0 <= g[k + 1]:
            return k * hs, (k + 1) * hs
        if g[k] < 0 and g[k + 1] < 0 and dg[k] > 0 > dg[k + 1]:
            sp, pk = hermite_peak(g[k], g[k + 1], hs * dg[k], hs * dg[k + 1])
            if pk >= 0:
                return k * hs, (k + float(sp)) * hs
    return None


def _bracket(A, Y, row, g, dg, d4, h):
    """The first sample interval where ``g = Y @ row`` crosses zero upwards.

    A sign change, or a graze between the samples confirmed on exact sub-steps. Returns
    ``(k, lo, hi)`` with the crossing in ``[lo, hi]`` [s] from sample ``k``, or None.
    """
    up = np.flatnonzero((g[:-1] < 0) & (g[1:] >= 0))
    first = up[0] if up.size else None
    for k in _grazing(g, dg, d4, h):
        if first is not None and k >= first:
            break
        found = _fine_bracket(A, Y[k], row, h)
        if found is not None:
            return k, *found
    return None if first is None else (first, 0.0, h)


def _locate(A, y, row, lo, hi, ends=None):
    """The time ``tau`` in ``[lo, hi]`` where ``row @ expm(A tau) y`` crosses zero upwards.

    The row is below zero at ``lo`` and not at ``hi``; safeguarded Newton, bisection whenever
    a step leaves the bracket, from the secant of the row's values at the ends (``ends``, when
    the samples already hold them). Converged when the value is within rounding of its terms
    (``1e-14 |row| @ |Y|``) or the step below 1e-13 of the bracket. Returns ``(tau, Y(tau),
    converged on a crossing)``.
    """
    width = hi - lo
    scale = balancing(A)
    g_lo, g_hi = ends if ends is not None else (row @ (expm(A * t, scale) @ y) for t in (lo, hi))
    tau = lo + width * g_lo / (g_lo - g_hi) if g_hi != g_lo else (lo + hi) / 2
    if not lo <= tau <= hi:
        # no sign change between the ends (a row that starts a window on its boundary, a
        # rounding above zero): the secant points outside the bracket, where the exponential
        # of a stiff loop at a negative time overflows; start inside it instead
        tau = (lo + hi) / 2
    absrow = np.abs(row)
    val = np.nan
    for _ in range(60):
        Y = expm(A * tau, scale) @ y
        val, slope = row @ Y, row @ (A @ Y)
        if val >= 0:
            hi = tau
        else:
            lo = tau
        if abs(val) <= 1e-14 * (absrow @ np.abs(Y)):
            return tau, Y, True
        new = tau - val / slope if slope != 0 else np.nan
        if not lo <= new <= hi:
            new = (lo + hi) / 2
        if abs(new - tau) <= 1e-13 * width:
            return tau, Y, bool(val >= 0)
        tau = new
    return tau, Y, bool(val >= 0)


def _crossings(g):
    """Sample intervals where ``g`` changes sign (either way)."""
    return np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)


def event_rows(aug: Augmented, mode: str, phase: int, dims: int, T_target: float) -> dict:
    """The event functions of ``mode`` as rows on ``Y[:dims]``, each crossing zero upwards.

    The torque stop (``T - T_target``) and the voltage limits the mode can switch at.
    """
    ic = aug.n + 1                       # the exosystem's constant c = 1
    rows = {}
    if np.isfinite(T_target):
        rows["stop"] = aug.T[:dims].copy()
        rows["stop"][ic] -= T_target
    uc = aug.u_c[phase][:dims]
    U = np.zeros_like(uc)
    U[ic] = aug.U_max
    if mode == "linear":
        rows["upper limit"], rows["lower limit"] = uc - U, -uc - U
    elif mode == "upper limit":
        rows["linear"] = U - uc
    else:
        rows["linear"] = U + uc
    return rows


def _first_event(A, Y, rows: dict, h: float, t: float):
    """The earliest event within the propagated samples ``Y`` (from time ``t``, step ``h``).

    Returns ``(time, sample index, state there, name)``, or None.
    """
    names = list(rows)
    R = np.vstack(list(rows.values()))
    A4 = np.linalg.matrix_power(A, 4)
    # every event function, its slope and its fourth derivative, at once
    G = _rows_times(Y, np.vstack([R, R @ A, R @ A4]))
    m = len(names)
    found = []
    for e, name in enumerate(names):
        g = G[:, e].copy()
        if name != "stop":
            g[0] = min(g[0], -1e-300)    # a mode just entered starts on its boundary
        where = _bracket(A, Y, R[e], g, G[:, m + e], G[:, 2 * m + e], h)
        if where is not None:
            found.append((*where, name))
    # locate the events of the earliest bracketed interval (later ones cannot win)
    best = None
    for k, lo, hi, name in sorted(found, key=lambda f: (f[0], f[1])):
        if best is not None and k > best[1]:
            break
        e = names.index(name)
        ends = (G[k, e], G[k + 1, e]) if (lo, hi) == (0.0, h) else None   # a whole sample step
        tau, Ystar, ok = _locate(A, Y[k], rows[name], lo, hi, ends)
        tk = t + k * h + tau
        if ok and (best is None or tk < best[0]):
            best = (tk, k, Ystar, name)
    return best


class Settling:
    """Whether a loop, in one linear mode after the reference's ramp, can still fire an event.

    A certificate, not a guess. The states that the event rows depend on, directly or through
    the dynamics, form an autonomous subsystem ``Y' = A Y``; written in its eigenvectors, each
    row is a constant (the modes at zero: the reference's ``c = 1``) plus decaying modes, and a
    decaying mode's contribution never exceeds its magnitude now. If every row's constant plus
    that bound stays below zero, no row ever crosses: the loop settles in this mode without
    reaching its target or switching (a stall). Unstable or defective subsystems are not judged.

    Parameters
    ----------
    A : ndarray
        The mode's matrix (reduced state, ``Y = (x, z, c)``).
    rows : dict
        The mode's event rows (:func:`event_rows`).
    """

    def __init__(self, A, rows: dict, rel_tol: float = 1e-9):
        self.names = list(rows)
        R = np.vstack(list(rows.values()))
        keep = np.abs(R).max(axis=0) > 0
        while True:                      # the states the rows depend on, closed under A
            more = keep | (np.abs(A[keep]).max(axis=0) > 0)
            if (more == keep).all():
                break
            keep = more
        self.idx = np.flatnonzero(keep)
        lam, V = np.linalg.eig(A[np.ix_(self.idx, self.idx)])
        scale = np.max(np.abs(lam))
        self.judged = not (np.any(lam.real > rel_tol * scale) or np.linalg.cond(V) > 1e10)
        if self.judged:
            self.Vinv = np.linalg.inv(V)
            self.RV = R[:, self.idx] @ V
            self.zero = np.abs(lam) <= rel_tol * scale
            self.absR = np.abs(R[:, self.idx])

    def margin(self, y) -> float:
        """The largest value any row can still reach from ``y``, plus a rounding margin.

        Below zero: no event can happen any more; +inf when the mode is not judged.
        """
        if not self.judged:
            return np.inf
        yy = np.asarray(y, float)[self.idx]
        modal = self.RV * (self.Vinv @ yy)
        top = modal[:, self.zero].sum(axis=1).real + np.abs(modal[:, ~self.zero]).sum(axis=1)
        return float(np.max(top + 1e-9 * (self.absR @ np.abs(yy))))

    def settles_at(self, y) -> float:
        """The value the stop row (``T - T_target``) settles at from ``y``."""
        yy = np.asarray(y, float)[self.idx]
        k = self.names.index("stop")
        return float((self.RV[k, self.zero] * (self.Vinv @ yy)[self.zero]).sum().real)


def settled_below(A, y, rows: dict, cert: Settling | None = None) -> float | None:
    """The value ``T - T_target`` the loop settles at from ``y``, if it certainly stalls.

    That is, if no event of ``rows`` can ever happen under ``Y' = A Y``; else None. See
    :class:`Settling`; ``cert``, one already built for ``A`` and ``rows``, is reused.
    """
    cert = Settling(A, rows) if cert is None else cert
    if "stop" not in rows or not cert.margin(y) < 0:
        return None
    return cert.settles_at(y)


def _window(aug: Augmented, t: float, t_max: float, step: float, window: float):
    """The next stretch to propagate: ``(phase, t_end, h, m)``.

    The reference's acceleration (phase 0) is sampled finely, in one go; after it, windows
    double from ``window`` so that a run that stops early does not pay for ``t_max``.
    """
    phase = 0 if t < aug.t_acc * (1 - 1e-12) else 1
    if phase == 0:
        t_end, h = min(aug.t_acc, t_max), min(step / RAMP_REFINE, aug.t_acc / RAMP_SAMPLES)
    else:
        t_end, h = min(t_max, t + window), step
    m = max(1, int(np.ceil((t_end - t) / h - 1e-9)))
    return phase, t_end, (t_end - t) / m, m


def _energy_form(L: SpeedLoop, aug: Augmented, mode: str, phase: int, dims: int) -> np.ndarray:
    """``Q`` with ``u i = Y' Q Y`` in a mode: applied voltage times current, on ``Y[:dims]``."""
    n, ic = aug.n, aug.n + 1
    if mode == "linear":
        u = np.asarray(aug.u_c[phase][:dims], float)
    else:
        u = np.zeros(dims)
        u[ic] = (1.0 if mode == "upper limit" else -1.0) * aug.U_max
    k = L.output_names.index("i")
    i = np.zeros(dims)
    i[:n] = L.C[k]
    i = i + float(L.D[k, 0]) * u
    return 0.5 * (np.outer(u, i) + np.outer(i, u))


def _energy_gramian(A, Q, h):
    """``G = ∫_0^h e^{A' s} Q e^{A s} ds``, so that a step from ``y`` takes ``y' G y`` [J].

    Van Loan's block exponential (C. F. Van Loan, "Computing integrals involving the matrix
    exponential", IEEE Trans. Autom. Control 23(3), 1978) over ``h / 2^s``, short enough that
    its block ``e^{-A' h/2^s}`` stays small for the loop's fast stable poles, then doubled
    ``s`` times: ``G(2t) = G(t) + F(t)' G(t) F(t)`` with ``F(t) = e^{A t}``. Exact for the
    linear mode, to rounding.
    """
    d = A.shape[0]
    norm = float(np.max(np.sum(np.abs(A), axis=0))) * h
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    C = np.zeros((2 * d, 2 * d))
    C[:d, :d], C[:d, d:], C[d:, d:] = -A.T, Q, A
    E = expm(C * (h / 2.0 ** s))
    F = E[d:, d:]
    G = F.T @ E[:d, d:]
    for _ in range(s):
        G = G + F.T @ G @ F
        F = F @ F
    return 0.5 * (G + G.T)


def simulate_exact(L: SpeedLoop, t_max: float, step: float = STEP,
                   electrical_energy: bool = False, **kwargs) -> LoopRun:
    """Run a :class:`~nutrunner_lib.controllers.pi.SpeedLoop` from rest, piecewise exactly.

    The counterpart of :func:`~nutrunner_lib.sim.loop.simulate_speed_loop` (same result
    type), for the sliders, benchmarks and sweeps: the torque stop, the voltage limits and the
    nut's reversals are located as events on the exact solution. A run that settles below its
    target (a stall: the drive cannot or the controller will not produce the torque) ends as
    soon as that is certain (:func:`settled_below`), not at ``t_max``.

    Parameters
    ----------
    L : SpeedLoop
        The loop (no energy states: use the solver route for the ledger).
    t_max : float
        Longest simulated time [s].
    step : float
        Sample step [s] of the event watch and of the returned signals (the acceleration
        phase of the reference is sampled 4 times finer, at most its duration / 100).
    electrical_energy : bool
        Also integrate the electrical energy ``∫ u i dt`` [J] to the run's end (the stop, a
        certain stall or ``t_max``), exactly per mode (:func:`_energy_gramian`): in
        ``result.info['E_el']``. The solver route's energy ledger gives the same (a test).
    **kwargs
        ``n_out`` is accepted for compatibility with the solver route and ignored (the samples
        are the exact ones, plus each event); anything else raises TypeError.

    Returns
    -------
    LoopRun
        ``result.info`` holds ``method``, ``switches`` (mode changes: time and new mode) and
        ``watch`` (the nut's reversal times); with ``electrical_energy``, ``E_el``.
    """
    check_kwargs("simulate_exact", kwargs, ("n_out",))
    t_max = float(t_max)
    if not (np.isfinite(t_max) and t_max > 0):
        raise ParameterError(f"simulate_exact: t_max = {t_max!r}: expected a finite time > 0 [s]")
    if not (np.isfinite(step) and 0 < step <= t_max):
        raise ParameterError(f"simulate_exact: step = {step!r}: expected 0 < step <= t_max [s]")
    if t_max / step > MAX_SAMPLES:
        raise ParameterError(f"simulate_exact: t_max / step = {t_max / step:.3g} samples; "
                             f"expected at most {MAX_SAMPLES:,} (a shorter t_max or a longer "
                             f"step)")
    if L.energy is not None:
        raise ParameterError("simulate_exact: the loop has energy states; use the solver "
                             "route (method='solver') for the energy ledger")
    aug = augment(L)
    keep = aug.n + 1                     # stored: plant states and z
    t, y, mode = 0.0, aug.y0.copy(), "linear"
    times, states, switches, reversals = [np.zeros(1)], [y[None, :keep]], [], []
    ending, window = "t_max", WINDOW
    certs = {}                           # the stall certificate of each mode, once built
    E_el, grams = 0.0, {}                # the energy so far; each mode's step Gramian
    while t < t_max * (1 - 1e-15):
        phase, t_end, h, m = _window(aug, t, t_max, step, window)
        if phase == 1:
            window *= 2
        # once the reference holds, only the exosystem's constant c = 1 still matters: drop
        # p, s, co (their rows feed only each other), which more than halves the work
        dims = y.size if phase == 0 else aug.n + 2
        A, y = aug.A[mode, phase][:dims, :dims], y[:dims]
        rows = event_rows(aug, mode, phase, dims, L.T_target)
        if phase == 1 and "stop" in rows:
            if mode not in certs:        # one eigen-decomposition per mode, not per window
                certs[mode] = Settling(A, rows)
            settle = settled_below(A, y, rows, certs[mode])
            if settle is not None:
                ending = f"stalled: settles at {settle + L.T_target:.4g} N·m"
                break
        Y = propagate(A, y, h, m)
        best = _first_event(A, Y, rows, h, t)
        stop_at = m if best is None else best[1]
        if electrical_energy:
            Q = _energy_form(L, aug, mode, phase, dims)
            key = (mode, phase, h)
            if key not in grams:
                grams[key] = _energy_gramian(A, Q, h)
            E_el += float(np.einsum("ki,ij,kj->", Y[:stop_at], grams[key], Y[:stop_at]))
            if best is not None and best[0] > t + h * stop_at:     # the step up to the event
                E_el += float(Y[stop_at] @ _energy_gramian(A, Q, best[0] - t - h * stop_at)
                              @ Y[stop_at])
        times.append(t + h * np.arange(1, stop_at + 1))
        states.append(Y[1:stop_at + 1, :keep])
        w = Y[:stop_at + 1, L.nut_speed_index]
        reversals += [float(t + h * (k + w[k] / (w[k] - w[k + 1]))) for k in _crossings(w)]
        if best is None:
            t, y = t_end, Y[m]
            continue
        t, y = best[0], best[2]
        times.append(np.array([t]))
        states.append(y[None, :keep])
        if best[3] == "stop":
            ending = "reached"
            break
        mode = best[3]
        switches.append((t, mode))
        if len(switches) > MAX_SWITCHES:
            raise RuntimeError(f"simulate_exact: more than {MAX_SWITCHES} switches of the "
                               f"voltage limit by t = {t:.6g} s (a chattering loop?)")
    tt = np.concatenate(times)
    YY = np.concatenate(states)
    new = np.concatenate([[True], np.diff(tt) > 0])
    return _run(L, aug, tt[new], YY[new], ending, t, y, switches, reversals,
                {"E_el": E_el} if electrical_energy else {})


def _run(L, aug, t, Y, ending, t_stop, y_stop, switches, reversals, extra=None) -> LoopRun:
    n = aug.n
    reached = ending == "reached"
    if not np.isfinite(L.T_target):
        reason = "t_max"
    elif reached:
        reason = "target reached"
    elif ending == "t_max":
        reason = "not reached within t_max"
    else:
        reason = f"not reached ({ending})"
    stop = Stop(reason, float(t_stop), np.asarray(y_stop[:n + 1], float), reached,
                L.loop_state_names)
    info = {"method": "piecewise exact (matrix exponential)", "switches": switches,
            "watch": [reversals], **(extra or {})}
    return LoopRun.from_states(L, t, Y[:, :n + 1].T, stop, info)
