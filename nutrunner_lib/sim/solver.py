"""The solvers: one place for their settings, and the linear route through python-control.

Two routes, kept apart on purpose so that they can check each other:

* :func:`simulate_ode` integrates a right-hand side ``rhs(t, x, u, p)`` with ``solve_ivp``;
* :func:`simulate_lti` runs a python-control linear system exactly (matrix exponential of the
  sampled system, exact for piecewise-linear inputs).
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .._lazy import ct
from ..checks import ParameterError, check_kwargs
from .results import SimResult, Stop

__all__ = ["SolverSettings", "SOLVER", "simulate_ode", "simulate_lti",
           "step_by_partial_fractions", "time_grid", "simulate_until", "trapezoidal_lti",
           "MAX_NFEV"]


@dataclass(frozen=True)
class SolverSettings:
    """Settings of ``solve_ivp`` used throughout the workbook."""

    method: str = "LSODA"     # switches between stiff and non-stiff methods by itself
    rtol: float = 1e-9
    atol: float = 1e-12


#: The workbook's solver settings (the single place they are set).
SOLVER = SolverSettings()


def time_grid(t_end: float, n: int = 2001) -> np.ndarray:
    """A uniform time grid from 0 to ``t_end`` [s] with ``n`` points."""
    if not (np.isfinite(t_end) and t_end > 0):
        raise ParameterError(f"time_grid: t_end = {t_end!r}: expected a finite time > 0 [s]")
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not 2 <= n <= MAX_POINTS:
        raise ParameterError(f"time_grid: n = {n!r}: expected a whole number of points in "
                             f"[2, {MAX_POINTS:,}]")
    return np.linspace(0.0, float(t_end), int(n))


def simulate_ode(rhs, x0, t, u, p, state_names, outputs=None, settings: SolverSettings = SOLVER,
                 **kwargs) -> SimResult:
    """Integrate ``dx/dt = rhs(t, x, u(t), p)`` and sample it on ``t``.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, x, u, p) -> dx``.
    x0 : array_like
        Initial state.
    t : array_like
        Output times [s], increasing, starting at the initial time.
    u : callable or float
        Input ``u(t)``, or a constant.
    p : object
        Parameters passed to ``rhs``.
    state_names : sequence of str
        Names of the states.
    outputs : callable, optional
        ``outputs(t, x, u, p) -> dict`` of extra named signals, evaluated on the samples.
    settings : SolverSettings
        Solver method and tolerances.
    **kwargs
        ``max_step`` [s] is passed on; anything else raises TypeError.
    """
    check_kwargs("simulate_ode", kwargs, ("max_step",))
    t = np.asarray(t, float)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ParameterError("simulate_ode: t must be a 1-D increasing array of >= 2 times [s]")
    x0 = np.asarray(x0, float)
    if x0.shape != (len(state_names),):
        raise ParameterError(f"simulate_ode: x0 has shape {x0.shape}, expected "
                             f"({len(state_names)},) for states {list(state_names)}")
    u_fun = u if callable(u) else (lambda _t, _u=float(u): _u)
    from scipy.integrate import solve_ivp  # on first use: its import costs ~0.3 s a kernel

    sol = solve_ivp(lambda tt, x: rhs(tt, x, u_fun(tt), p), (t[0], t[-1]), x0,
                    method=settings.method, t_eval=t, rtol=settings.rtol, atol=settings.atol,
                    **kwargs)
    if not sol.success:
        raise RuntimeError(f"simulate_ode: the solver failed: {sol.message}")
    signals = {n: sol.y[k] for k, n in enumerate(state_names)}
    u_values = np.array([u_fun(tt) for tt in t], float)
    signals["u"] = u_values
    if outputs is not None:
        signals.update(outputs(t, sol.y, u_values, p))
    return SimResult(t, signals, tuple(state_names),
                     {"method": settings.method, "nfev": sol.nfev, "njev": sol.njev})


def simulate_lti(sys, t, u, x0=0.0) -> SimResult:
    """Exact response of a linear python-control system; signals named by its labels.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        The system (outputs and states are named after its labels).
    t : array_like
        Uniform time grid [s].
    u : float or array_like
        Input: a constant (a step from t = 0), or samples on ``t`` (one row per input).
    x0 : float or array_like
        Initial state.
    """
    t = np.asarray(t, float)
    u_arr = np.broadcast_to(np.asarray(u, float), (sys.ninputs, t.size)) if np.ndim(u) < 2 \
        else np.asarray(u, float)
    if sys.ninputs == 1 and np.ndim(u) == 1:
        u_arr = np.asarray(u, float)[None, :]
    ss = sys if isinstance(sys, ct.StateSpace) else ct.ss(sys)
    resp = ct.forced_response(ss, t, u_arr, X0=x0, return_x=True, squeeze=False)
    signals = {n: resp.states[k] for k, n in enumerate(ss.state_labels)}
    signals.update({n: resp.outputs[k] for k, n in enumerate(sys.output_labels)})
    for k, n in enumerate(sys.input_labels):
        signals[n] = u_arr[k]
    return SimResult(t, signals, tuple(ss.state_labels), {"method": "exact (forced_response)"})


def step_by_partial_fractions(tf, t, amplitude=1.0):
    """Step response of a SISO transfer function by inverse Laplace of its partial fractions.

    ``Y(s) = amplitude G(s)/s`` with ``G = sum r_k/(s - p_k)`` (distinct poles, strictly proper)
    gives ``y(t) = amplitude sum r_k/p_k (exp(p_k t) - 1)``. No state-space realisation is
    involved, which makes it an independent check of the other model forms.
    """
    from scipy import signal

    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    if len(num) >= len(den):
        raise ParameterError("step_by_partial_fractions: the transfer function must be strictly "
                             "proper")
    r, poles, _ = signal.residue(num, den)
    if np.any(np.abs(poles) < 1e-12) or len(np.unique(np.round(poles, 6))) < len(poles):
        raise ParameterError("step_by_partial_fractions: needs distinct, nonzero poles")
    t = np.asarray(t, float)
    y = sum(rk / pk * (np.exp(pk * t) - 1.0) for rk, pk in zip(r, poles, strict=True))
    return amplitude * np.real(y)


#: Largest time grid :func:`time_grid` builds (a bound on memory).
MAX_POINTS = 10_000_000

#: Right-hand-side evaluations after which a run is declared stalled (a guard against hangs).
MAX_NFEV = 1_000_000


def simulate_until(rhs, x0, t_max, p, state_names, event=None, watch=(), n_out=2001,
                   settings: SolverSettings = SOLVER, *, t0: float = 0.0, halt=(), **kwargs):
    """Integrate ``dx/dt = rhs(t, x, p)`` until a terminal event or ``t_max``.

    The event is located by the solver itself (root finding on the dense output), so the stop
    time and state are exact to the solver tolerance — not a scan of sampled output.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, x, p) -> dx`` (any input already closed into the loop).
    x0 : array_like
        Initial state, at ``t0``.
    t_max : float
        The time [s] at which the run ends if no terminal event comes first.
    p : object
        Passed to ``rhs`` and to the event functions.
    state_names : sequence of str
        State names.
    event : callable, optional
        Terminal event ``g(t, x, p)``: the target; the run stops where it crosses zero upwards
        and counts as *reached*.
    watch : sequence of callables
        Non-terminal events ``g(t, x, p)`` whose zero crossings (either direction) are
        recorded in ``info['watch']`` (e.g. the nut turning backwards).
    n_out : int
        Number of output samples, at least 2 (uniform up to the stop; the stop itself is the
        last sample).
    settings : SolverSettings
        Solver method and tolerances.
    t0 : float
        Initial time [s] (a run continued from an earlier one).
    halt : sequence of (name, callable)
        Further terminal events ``g(t, x, p)`` that end the run where they cross zero upwards
        *without* reaching the target (e.g. the drive coming to rest); the stop's reason names
        the one that fired.
    **kwargs
        ``max_step`` [s] is passed on; anything else raises TypeError.

    Returns
    -------
    (SimResult, Stop)
    """
    check_kwargs("simulate_until", kwargs, ("max_step",))
    t0, t_max = float(t0), float(t_max)
    if not (np.isfinite(t_max) and t_max > t0):
        raise ParameterError(f"simulate_until: t_max = {t_max!r}: expected a finite time > "
                             f"t0 = {t0:g} [s]")
    if isinstance(n_out, bool) or not isinstance(n_out, numbers.Integral) or n_out < 2:
        raise ParameterError(f"simulate_until: n_out = {n_out!r}: expected a whole number of "
                             f"output samples >= 2")
    x0 = np.asarray(x0, float)
    terminals = ([("target", event)] if event is not None else []) + list(halt)
    events = []
    for _name, g in terminals:
        def terminal(t, x, g=g):
            return g(t, x, p)
        terminal.terminal, terminal.direction = True, 1.0
        events.append(terminal)
    for g in watch:
        def watcher(t, x, g=g):
            return g(t, x, p)
        watcher.terminal, watcher.direction = False, 0.0
        events.append(watcher)
    if event is not None and event(t0, x0, p) >= 0:
        raise ParameterError(f"simulate_until: the stop condition already holds at t = {t0:g}")
    count = [0]

    def guarded(t, x):
        count[0] += 1
        if count[0] > MAX_NFEV:
            raise RuntimeError(f"simulate_until: the solver stalled at t = {t:.6g} s after "
                               f"{MAX_NFEV} evaluations (a discontinuous or chattering model?)")
        return rhs(t, x, p)

    from scipy.integrate import solve_ivp

    sol = solve_ivp(guarded, (t0, t_max), x0, method=settings.method, rtol=settings.rtol,
                    atol=settings.atol, dense_output=True, events=events or None, **kwargs)
    if not sol.success and sol.status != 1:
        raise RuntimeError(f"simulate_until: the solver failed: {sol.message}")
    fired = [k for k in range(len(terminals)) if sol.status == 1 and len(sol.t_events[k])]
    if fired:
        k = fired[0]
        t_stop, x_stop = float(sol.t_events[k][0]), np.asarray(sol.y_events[k][0])
        name = terminals[k][0]
        reason = "target reached" if name == "target" else f"halted: {name}"
    else:
        t_stop, x_stop = float(sol.t[-1]), sol.y[:, -1]
        reason = "not reached within t_max" if event is not None else "t_max"
    reached = bool(fired) and terminals[fired[0]][0] == "target"
    t = np.linspace(t0, t_stop, int(n_out))
    y = sol.sol(t)
    y[:, -1] = x_stop
    signals = {n: y[k] for k, n in enumerate(state_names)}
    watch_hits = [list(te) for te in sol.t_events[len(terminals):]] \
        if sol.t_events is not None else []
    info = {"method": settings.method, "nfev": sol.nfev, "njev": sol.njev, "watch": watch_hits}
    return SimResult(t, signals, tuple(state_names), info), \
        Stop(reason, t_stop, x_stop, reached, tuple(state_names))


def trapezoidal_lti(A, B, t, u) -> np.ndarray:
    """Fixed-step trapezoidal rule for ``x' = A x + B u`` from rest (the bilinear/Tustin map).

    ``x_{k+1} = (I - hA/2)^{-1} [(I + hA/2) x_k + h B (u_k + u_{k+1})/2]``: A-stable, second
    order, and for a linear model exactly what Simulink's ode23t does at a fixed step. Returns
    the states, shape (n_states, len(t)).
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    t = np.asarray(t, float)
    h = np.diff(t)
    if np.any(h <= 0) or not np.allclose(h, h[0]):
        raise ParameterError("trapezoidal_lti: t must be a uniform increasing grid")
    h = h[0]
    u = np.broadcast_to(np.asarray(u, float), t.shape)
    n = A.shape[0]
    eye = np.eye(n)
    lhs = np.linalg.inv(eye - h * A / 2)
    Phi, Gam = lhs @ (eye + h * A / 2), lhs @ B[:, 0] * h / 2
    X = np.zeros((n, t.size))
    for k in range(t.size - 1):
        X[:, k + 1] = Phi @ X[:, k] + Gam * (u[k] + u[k + 1])
    return X
