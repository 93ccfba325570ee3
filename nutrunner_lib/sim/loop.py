"""Closed-loop runs: the PD step of task 3 and the PI speed loop of tasks 7-11 by either route.

:func:`simulate_speed_loop` is the one entry point of the PI loop: ``method="solver"`` integrates
its right-hand side with the workbook's solver and locates the torque stop as a solver event;
``method="exact"`` advances its linear modes by matrix exponentials
(:func:`nutrunner_lib.sim.exact.simulate_exact`). Both return the same :class:`LoopRun`.
"""
from __future__ import annotations

import numpy as np

from ..checks import ParameterError, require
from ..controllers.pd import PDGains, pd_block_diagram, pd_state_space, settling_estimate
from ..controllers.pi import SpeedLoop, nut_reversal, speed_loop_rhs, torque_event
from ..models.motor import MotorParams
from .exact import simulate_exact
from .results import LoopRun, SimResult
from .solver import simulate_lti, simulate_until, time_grid

__all__ = ["simulate_pd", "simulate_speed_loop", "METHODS"]


def simulate_pd(p: MotorParams, gains: PDGains, omega_ref: float, t=None,
                diagram: bool = False) -> SimResult:
    """Step response of the PD loop to ``omega_ref`` [rad/s].

    Parameters
    ----------
    diagram : bool
        If true, simulate the block-diagram model (``interconnect``); otherwise the closed-loop
        state space (the same physics, faster to build — used by the tuning sliders).
    """
    omega_ref = require("omega_ref", omega_ref, "finite", "simulate_pd")
    if t is None:
        t = time_grid(15.0 * settling_estimate(p, gains), 3001)
    sys = pd_block_diagram(p, gains).system() if diagram else pd_state_space(p, gains)
    res = simulate_lti(sys, t, omega_ref)
    return res.with_signals(omega_ref=np.full_like(res.time, omega_ref))


#: The two routes of :func:`simulate_speed_loop`.
METHODS = ("solver", "exact")


def simulate_speed_loop(L: SpeedLoop, t_max: float, n_out: int = 2001,
                        method: str = "solver") -> LoopRun:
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
    ``run.result.info['watch']``.
    """
    if method not in METHODS:
        raise ParameterError(f"simulate_speed_loop: method = {method!r}: expected one of "
                             f"{METHODS}")
    if method == "exact":
        return simulate_exact(L, t_max)
    names = L.loop_state_names
    event = torque_event if np.isfinite(L.T_target) else None
    x0 = np.zeros(len(names))
    res, stop = simulate_until(speed_loop_rhs, x0, t_max, L, names, event=event,
                               watch=(nut_reversal,), n_out=n_out)
    return LoopRun.from_states(L, res.time, res.states, stop, res.info)
