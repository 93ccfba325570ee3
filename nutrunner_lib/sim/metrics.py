"""Step-response metrics: overshoot, rise and settling time, steady-state error, time constant."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError

__all__ = ["StepMetrics", "step_metrics", "time_to_fraction"]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of a step response (units of the signal, times in [s])."""

    final: float            # final value used for the metrics
    peak: float             # largest value
    overshoot_pct: float    # (peak - final)/|final| * 100, 0 if it never exceeds the final value
    rise_time: float        # 10 % -> 90 % of the final value [s]; nan if not reached
    settling_time: float    # last time outside a ±2 % band around the final value [s]
    ss_error: float         # reference - final (nan without a reference)


def time_to_fraction(t, y, fraction, final):
    """First time ``y`` reaches ``fraction * final`` (linear interpolation) [s]; nan if never."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    level = fraction * final
    above = (y - level) * np.sign(final) >= 0
    if not above.any():
        return float("nan")
    k = int(np.argmax(above))
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    return float(t[k - 1] + (level - y0) * (t[k] - t[k - 1]) / (y1 - y0))


def step_metrics(t, y, reference=None, final=None, band=0.02) -> StepMetrics:
    """Metrics of a step response ``y(t)`` that starts at 0.

    Parameters
    ----------
    t, y : array_like
        Time [s] and response.
    reference : float, optional
        The commanded value; gives the steady-state error ``reference - final``.
    final : float, optional
        The final value (e.g. from a closed-form steady state); default the last sample.
    band : float
        Relative settling band (default 2 %).
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 2:
        raise ParameterError(f"step_metrics: t and y must be 1-D arrays of the same length, got "
                             f"{t.shape} and {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ParameterError("step_metrics: y contains NaN or infinity")
    final = float(y[-1] if final is None else final)
    if final == 0:
        raise ParameterError("step_metrics: the final value is 0; a step response is expected")
    peak = float(y.max() if final > 0 else y.min())
    overshoot = max(0.0, (peak - final) / final) * 100.0
    rise = time_to_fraction(t, y, 0.9, final) - time_to_fraction(t, y, 0.1, final)
    outside = np.abs(y - final) > band * abs(final)
    settling = float(t[np.nonzero(outside)[0][-1] + 1]) if outside.any() and \
        np.nonzero(outside)[0][-1] + 1 < t.size else (float(t[0]) if not outside.any()
                                                     else float("nan"))
    ss_error = float("nan") if reference is None else float(reference) - final
    return StepMetrics(final, peak, overshoot, float(rise), settling, ss_error)
