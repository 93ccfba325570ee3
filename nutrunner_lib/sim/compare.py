"""Comparisons: one physics in several model forms, solvers, and the motor against its data sheet.

The same physics through several model forms, scipy's solvers against each other and the
trapezoidal rule, and the motor model against its data sheet (tasks 2 and 6).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._lazy import ct
from ..models import motor
from ..models.motor import MotorParams, MotorRatings
from .metrics import time_to_fraction
from .results import SimResult
from .solver import simulate_lti, simulate_ode, step_by_partial_fractions, trapezoidal_lti

__all__ = ["simulate_forms", "SheetCheck", "datasheet_checks", "max_deviation",
           "compare_solvers"]


def simulate_forms(p: MotorParams, u: float, t) -> dict:
    """The same voltage step through all four model forms (task 2).

    Returns ``{form: SimResult}`` for 'ODE' (solve_ivp on
    :func:`~nutrunner_lib.models.motor.rhs`), 'block diagram' (``interconnect`` of the motor's
    block diagram), 'state space' and 'transfer function' (partial fractions, speed and current
    only).
    """
    t = np.asarray(t, float)
    ode = simulate_ode(motor.rhs, [0.0, 0.0], t, u, p, motor.STATES,
                       outputs=lambda tt, x, uu, pp: {"alpha": (pp.k_M * x[0] - pp.b * x[1])
                                                      / pp.J})
    tf_signals = {name: step_by_partial_fractions(motor.transfer_function(p, name), t, u)
                  for name in ("i", "omega", "alpha")}
    tf_signals["u"] = np.full_like(t, u)
    return {"ODE": ode,
            "block diagram": simulate_lti(motor.block_diagram(p).system(), t, u),
            "state space": simulate_lti(motor.state_space(p), t, u),
            "transfer function": SimResult(t, tf_signals, ("i", "omega"),
                                           {"method": "partial fractions"})}


@dataclass(frozen=True)
class SheetCheck:
    """One model figure against the data sheet's."""

    quantity: str
    model: float
    sheet: float
    unit: str
    how: str

    @property
    def deviation_pct(self) -> float:
        """Deviation [%] of the model's figure from the sheet's, relative to the sheet's."""
        return (self.model - self.sheet) / self.sheet * 100.0


def datasheet_checks(p: MotorParams, r: MotorRatings, step) -> list[SheetCheck]:
    """The model's figures next to the data sheet's, from a step at the nominal voltage.

    ``step`` is a :class:`~nutrunner_lib.sim.results.SimResult` of the full model for a step of
    ``r.U_N`` (signals i, alpha, omega). Speeds are compared in rpm, torques in mN·m, as the
    sheet prints them.
    """
    rpm = 2 * np.pi / 60
    U = r.U_N
    i_stall, T_stall = motor.locked_rotor(p, U)
    _, omega_nl = motor.steady_state(p, U)
    tau_sim = time_to_fraction(step.time, step["omega"], 1 - np.exp(-1), omega_nl)
    return [
        SheetCheck("stall torque", T_stall * 1e3, r.M_H * 1e3, "mN·m",
                   "k_M·U_N/R (locked rotor, closed form)"),
        SheetCheck("peak (inrush) current vs stall current", float(np.max(step["i"])), i_stall,
                   "A", "simulated peak; stall current U_N/R derived from the sheet"),
        SheetCheck("no-load speed", omega_nl / rpm, r.n_0 / rpm, "rpm",
                   "closed-form steady state (the simulation ends on it)"),
        SheetCheck("no-load current", motor.b_current(p, omega_nl), r.I_0, "A",
                   "b·ω_0/k_M (viscous friction only)"),
        SheetCheck("mechanical time constant", tau_sim * 1e3, r.tau_m * 1e3, "ms",
                   "63.2 % time of the simulated speed"),
        SheetCheck("max. angular acceleration", float(np.max(step["alpha"])), r.alpha_max,
                   "rad/s²", "simulated peak (the sheet's is the locked-rotor M_H/J)"),
        SheetCheck("speed-torque slope", p.R / (p.k_M * p.k_E) / rpm * 1e-3, r.slope / rpm * 1e-3,
                   "rpm/mN·m", "R/(k_M·k_E)"),
        SheetCheck("speed constant", 1 / p.k_E / rpm, r.k_n / rpm, "rpm/V", "1/k_E"),
    ]


def max_deviation(results: dict, reference: str, signal: str) -> dict:
    """Largest absolute deviation of ``signal`` in each result from the ``reference`` result."""
    ref = np.asarray(results[reference][signal])
    return {name: float(np.max(np.abs(np.asarray(res[signal]) - ref)))
            for name, res in results.items() if name != reference}



def compare_solvers(A, B, u, t_end, methods=("RK45", "RK23", "Radau", "BDF", "LSODA"),
                    rtol=1e-6, atol=1e-9, trapezoidal_steps=(200, 2000)):
    """Run a linear step response through scipy's solvers and the trapezoidal rule.

    Returns a list of dicts (method, nfev, njev, nlu, seconds, max_error relative to the exact
    matrix-exponential solution, and for the trapezoidal rule its fixed steps — one
    matrix-vector product each after a single factorisation; its error includes the linear
    interpolation onto the comparison grid) — the same step, the same tolerances.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    n = A.shape[0]
    t_out = np.linspace(0.0, t_end, 401)
    sys = ct.ss(A, B, np.eye(n), np.zeros((n, 1)))
    exact = ct.forced_response(sys, t_out, np.full_like(t_out, u), return_x=True).states
    scale = np.max(np.abs(exact), axis=1)
    scale[scale == 0] = 1.0
    from scipy.integrate import solve_ivp

    rows = []
    for method in methods:
        t0 = time.perf_counter()
        sol = solve_ivp(lambda tt, x: A @ x + B[:, 0] * u, (0.0, t_end), np.zeros(n),
                        method=method, rtol=rtol, atol=atol, t_eval=t_out)
        dt = time.perf_counter() - t0
        err = float(np.max(np.abs(sol.y - exact) / scale[:, None]))
        rows.append({"method": method, "nfev": int(sol.nfev), "njev": int(sol.njev),
                     "nlu": int(sol.nlu), "seconds": dt, "max_error": err})
    for steps in trapezoidal_steps:
        t_grid = np.linspace(0.0, t_end, steps + 1)
        t0 = time.perf_counter()
        X = trapezoidal_lti(A, B, t_grid, u)
        dt = time.perf_counter() - t0
        Xo = np.array([np.interp(t_out, t_grid, X[k]) for k in range(n)])
        rows.append({"method": f"trapezoidal, {steps} fixed steps", "nfev": 0, "njev": 0,
                     "nlu": 1, "steps": steps, "seconds": dt,
                     "max_error": float(np.max(np.abs(Xo - exact) / scale[:, None]))})
    return rows
