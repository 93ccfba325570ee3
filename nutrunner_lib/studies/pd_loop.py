"""Task 3: the PD speed loop's step response, measured and judged against the limits."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controllers import limits
from ..controllers.pd import PDGains, pd_steady_state
from ..models.motor import MotorParams
from ..sim.loop import simulate_pd
from ..sim.metrics import StepMetrics, step_metrics
from ..sim.results import SimResult

__all__ = ["PDReport", "evaluate_pd", "measure_pd"]


@dataclass(frozen=True)
class PDReport:
    """What a PD design achieves, with the limits it is judged against."""

    gains: PDGains
    speed: StepMetrics
    u_max: float             # largest |voltage| [V]
    i_max: float             # largest |current| [A]
    U_limit: float
    I_limit: float

    @property
    def violations(self) -> list[str]:
        """Plain-language list of the limits this design breaks (empty if none)."""
        out = []
        if limits.voltage_exceeded(self.u_max, self.U_limit):
            out.append(f"voltage {self.u_max:.3g} V exceeds the {self.U_limit:.3g} V limit")
        if limits.current_exceeded(self.i_max, self.I_limit):
            out.append(f"current {self.i_max:.3g} A exceeds the {self.I_limit:.3g} A limit")
        if limits.overshoots(self.speed.overshoot_pct):
            out.append(f"overshoot {self.speed.overshoot_pct:.3g} %")
        return out

    def rows(self) -> list[tuple[str, str]]:
        """The metrics as (name, formatted value) pairs, for tables and the tuning panel."""
        sp = self.speed
        return [("k_p", f"{self.gains.k_p:.4g} V·s/rad"),
                ("k_d", f"{self.gains.k_d:.4g} V·s²/rad"),
                ("overshoot",
                 f"{limits.as_zero(sp.overshoot_pct, limits.OVERSHOOT_TOL_PCT):.3g} %"),
                ("rise time 10–90 %", f"{sp.rise_time * 1e3:.3g} ms"),
                ("settling time (2 %)", f"{sp.settling_time * 1e3:.3g} ms"),
                ("final speed", f"{sp.final:.4g} rad/s"),
                ("steady-state error", f"{sp.ss_error:.3g} rad/s"),
                ("peak voltage", f"{self.u_max:.3g} V (limit {self.U_limit:.3g} V)"),
                ("peak current", f"{self.i_max:.3g} A (limit {self.I_limit:.3g} A)")]


def evaluate_pd(p: MotorParams, gains: PDGains, omega_ref: float, U_limit: float,
                I_limit: float, t=None, diagram: bool = False) -> PDReport:
    """Simulate the PD loop and measure it: overshoot, rise/settling time, peak u and i.

    Overshoot is measured against the loop's own final value (closed form), not against the
    reference: a PD loop has a steady-state error, reported separately.
    """
    res = simulate_pd(p, gains, omega_ref, t, diagram=diagram)
    return measure_pd(p, gains, omega_ref, U_limit, I_limit, res)


def measure_pd(p: MotorParams, gains: PDGains, omega_ref: float, U_limit: float,
               I_limit: float, res: SimResult) -> PDReport:
    """Measure a simulated PD step response ``res`` (the tuner measures the run it plots).

    The response must reach its final value within the simulated time for the rise and
    settling times to mean anything; :func:`~nutrunner_lib.controllers.pd.settling_estimate`
    gives a long enough horizon.
    """
    final = pd_steady_state(p, gains, omega_ref)
    speed = step_metrics(res.time, res["omega"], reference=omega_ref, final=final)
    return PDReport(gains, speed, float(np.max(np.abs(res["u"]))),
                    float(np.max(np.abs(res["i"]))), float(U_limit), float(I_limit))
