"""Closed-loop runs: the PD step of task 3 and the PI speed loop of tasks 7-11 by either route.

:func:`simulate_speed_loop` is the one entry point of the PI loop: ``method="solver"`` integrates
its right-hand side with the workbook's solver and locates the torque stop as a solver event;
``method="exact"`` advances its linear modes by matrix exponentials
(:func:`nutrunner_lib.sim.exact.simulate_exact`). Both return the same :class:`LoopRun`.
"""
from __future__ import annotations

import numpy as np

from ..checks import ParameterError, require
from ..controllers.pd import (
    PD_OUTPUTS,
    PD_STATES,
    PDGains,
    pd_block_diagram,
    pd_matrices,
    pd_state_space,
    settling_estimate,
)
from ..controllers.pi import SpeedLoop, nut_reversal, speed_loop_rhs, torque_event
from ..models.motor import MotorParams
from .exact import Settling, augment, event_rows, simulate_exact
from .exact import propagate as exact_propagate
from .results import LoopRun, SimResult, Stop
from .solver import simulate_lti, simulate_until, time_grid

__all__ = ["simulate_pd", "simulate_speed_loop", "METHODS", "REST_FRACTION", "SOLVER_WINDOW"]

#: The solver route watches for the drive coming to rest after the reference's ramp: the
#: measured speed below this fraction of its reference. There it checks whether the loop can
#: still reach its target (:func:`nutrunner_lib.sim.exact.settled_below`); a stalled run ends
#: there instead of integrating a loop at rest (which chatters) until ``t_max``.
REST_FRACTION = 1e-3
#: After the drive has come to rest without a certain stall, the solver route goes on in
#: windows of this length [s], checking at each window's end.
SOLVER_WINDOW = 0.5


def simulate_pd(p: MotorParams, gains: PDGains, omega_ref: float, t=None,
                diagram: bool = False, method: str | None = None) -> SimResult:
    """Step response of the PD loop to ``omega_ref`` [rad/s].

    Parameters
    ----------
    p : MotorParams
        The motor.
    gains : PDGains
        The controller.
    omega_ref : float
        The reference step [rad/s].
    t : array_like, optional
        A uniform time grid [s]; default: long enough for the slowest pole to settle.
    diagram : bool
        If true, simulate the block-diagram model (``interconnect``); otherwise the closed-loop
        state space (the same physics, faster to build).
    method : {'exact', 'lti'}, optional
        ``'exact'`` (the default for the state space): the loop's matrix exponential by
        repeated squaring, without python-control, about 20 times faster; ``'lti'`` (the
        default for the block diagram): python-control's ``forced_response``. The two agree to
        rounding (a test).
    """
    omega_ref = require("omega_ref", omega_ref, "finite", "simulate_pd")
    if method is None:
        method = "lti" if diagram else "exact"
    if method not in ("lti", "exact") or (method == "exact" and diagram):
        raise ParameterError(f"simulate_pd: method = {method!r} (diagram = {diagram}): expected "
                             f"'lti', or 'exact' with the state space")
    if t is None:
        t = time_grid(15.0 * settling_estimate(p, gains), 3001)
    if method == "exact":
        return _pd_exact(p, gains, omega_ref, np.asarray(t, float))
    sys = pd_block_diagram(p, gains).system() if diagram else pd_state_space(p, gains)
    res = simulate_lti(sys, t, omega_ref)
    return res.with_signals(omega_ref=np.full_like(res.time, omega_ref))


def _pd_exact(p: MotorParams, gains: PDGains, omega_ref: float, t) -> SimResult:
    """The PD step response on a uniform grid ``t`` by the loop's matrix exponential.

    The constant reference is a state of the propagated system.
    """
    h = np.diff(t)
    if t.ndim != 1 or t.size < 2 or t[0] != 0 or not np.allclose(h, h[0], rtol=1e-9):
        raise ParameterError("simulate_pd: method 'exact' needs a uniform time grid from 0")
    A, B, C, D = pd_matrices(p, gains)
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A, B[:, 0]
    y0 = np.array([0.0, 0.0, omega_ref])
    Y = exact_propagate(M, y0, float(h[0]), t.size - 1)
    X = Y[:, :2].T
    out = C @ X + D @ Y[None, :, 2]
    signals = {n: X[k] for k, n in enumerate(PD_STATES)}
    signals.update({n: out[k] for k, n in enumerate(PD_OUTPUTS)})
    signals["omega_ref"] = np.full_like(t, omega_ref)
    return SimResult(t, signals, PD_STATES, {"method": "exact (matrix exponential)"})


#: The two routes of :func:`simulate_speed_loop`.
METHODS = ("solver", "exact")


def simulate_speed_loop(L: SpeedLoop, t_max: float, n_out: int = 2001,
                        method: str = "solver", electrical_energy: bool = False) -> LoopRun:
    """Run the loop from rest until the torque target is reached or ``t_max`` [s] passes.

    ``method="solver"`` (default) integrates the right-hand side with the workbook's solver
    (:data:`~nutrunner_lib.sim.solver.SOLVER`) and ``n_out`` uniform samples; ``"exact"`` uses
    :func:`nutrunner_lib.sim.exact.simulate_exact` — the loop's linear modes advanced by their
    matrix exponentials, the events located on the exact solution; about 20x faster (the
    sliders use it), no energy states. The two agree to about 1e-8 (a test).

    Signals: the loop states, ``u`` (applied) and ``u_c`` (commanded) [V], ``omega_ref`` [rad/s
    at the motor], every plant output (``twist`` [rad], ``T_sensed`` [N·m], ``i`` [A], ...) and
    ``omega_nut`` [rad/s]; with an energy model also the ledger's energies [J]. ``run.stop``
    gives the stop reason, time and state; reversals of the nut are in
    ``run.result.info['watch']``. ``electrical_energy`` (the exact route only) also gives the
    electrical energy ``∫ u i dt`` [J] in ``run.result.info['E_el']``, without the ledger's
    energy states (:func:`~nutrunner_lib.sim.exact.simulate_exact`).
    """
    if method not in METHODS:
        raise ParameterError(f"simulate_speed_loop: method = {method!r}: expected one of "
                             f"{METHODS}")
    if method == "exact":
        return simulate_exact(L, t_max, electrical_energy=electrical_energy)
    if electrical_energy:
        raise ParameterError("simulate_speed_loop: electrical_energy is the exact route's; the "
                             "solver route gives the energy ledger of a loop with energy states")
    if not np.isfinite(L.T_target):
        res, stop = simulate_until(speed_loop_rhs, np.zeros(len(L.loop_state_names)), t_max, L,
                                   L.loop_state_names, watch=(nut_reversal,), n_out=n_out)
        return LoopRun.from_states(L, res.time, res.states, stop, res.info)
    return _solver_run_with_stop(L, float(t_max), n_out)


def _drive_at_rest(t, x, L: SpeedLoop):
    """Cross zero upwards where the measured speed falls below ``REST_FRACTION`` of its target.

    Only after the reference's ramp (before it, the drive starts from rest).
    """
    if t <= L.reference.t_acc:
        return -1.0
    return REST_FRACTION * abs(L.reference.final) - abs(x[L.speed_index])


class _StallWatch:
    """The stall certificate (:class:`~nutrunner_lib.sim.exact.Settling`) on solver states.

    Per mode, whether the loop can no longer reach its target, and the
    torque it settles at.
    """

    def __init__(self, L: SpeedLoop):
        self.L, self.aug = L, augment(L)
        d = self.aug.n + 2
        self.certs = {mode: Settling(self.aug.A[mode, 1][:d, :d],
                                     event_rows(self.aug, mode, 1, d, L.T_target))
                      for mode in ("linear", "upper limit", "lower limit")}

    def settles_at(self, t, x) -> float | None:
        """The torque [N·m] the loop settles at from ``x`` at ``t``, if it certainly stalls.

        None if the loop may still reach its target.
        """
        if t < self.L.reference.t_acc:
            return None
        n = self.aug.n
        y = np.zeros(n + 2)
        y[:n + 1] = x[:n + 1]
        y[n + 1] = 1.0                                  # the reference's constant
        u_c = self.aug.u_c[1][:n + 2] @ y
        U = self.aug.U_max
        mode = "linear" if abs(u_c) < U else ("upper limit" if u_c > 0 else "lower limit")
        cert = self.certs[mode]
        if not cert.margin(y) < 0:
            return None
        return cert.settles_at(y) + self.L.T_target


def _solver_run_with_stop(L: SpeedLoop, t_max: float, n_out: int) -> LoopRun:
    """The solver route of a run with a torque stop: to the target, ``t_max`` or a stall.

    Where the drive comes to rest (a terminal solver event), the stall
    certificate is checked; if it is not yet certain, the run goes on in windows, checked at
    each window's end — without the reversal watch, as a nut at rest changes sign on rounding
    noise and would make the solver chatter.
    """
    names = L.loop_state_names
    watch = _StallWatch(L)
    res, stop = simulate_until(speed_loop_rhs, np.zeros(len(names)), t_max, L, names,
                               event=torque_event, watch=(nut_reversal,), n_out=n_out,
                               halt=(("the drive came to rest", _drive_at_rest),))
    pieces, info = [res], dict(res.info)
    while not stop.reached:
        settle = watch.settles_at(stop.t, stop.x)
        if settle is not None:
            stop = Stop(f"not reached (stalled: settles at {settle:.4g} N·m)", stop.t, stop.x,
                        False, stop.names)
            break
        if stop.t >= t_max * (1 - 1e-12):
            break
        res, stop = simulate_until(speed_loop_rhs, stop.x, min(t_max, stop.t + SOLVER_WINDOW),
                                   L, names, event=torque_event, t0=stop.t,
                                   n_out=max(2, n_out // 10))
        pieces.append(res)
        info["nfev"] += res.info["nfev"]
    time = np.concatenate([pieces[0].time] + [p.time[1:] for p in pieces[1:]])
    X = np.concatenate([pieces[0].states] + [p.states[:, 1:] for p in pieces[1:]], axis=1)
    return LoopRun.from_states(L, time, X, stop, info)
