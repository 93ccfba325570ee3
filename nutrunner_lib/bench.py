"""Benchmarks (a script, not timed tests): ``python -m nutrunner_lib bench [--json]``.

So far: the latency of one slider move in each tuner — simulate, measure, update the figure's
artists in place and render the PNG the inline backend sends to the browser (Agg). The browser's
own decoding and display are not included.
"""
from __future__ import annotations

import contextlib
import io
import json
import time

import numpy as np

__all__ = ["tuner_latency", "main"]


def tuner_latency(moves: int = 25) -> list[dict]:
    """Median and 95th percentile [ms] of a slider move in each tuner: simulate, measure,
    update the lines and render the PNG the image widget sends (a drag of k_p from 0.7 to 1.4
    times its design value in ``moves`` steps; ``redraws`` counts the moves that rescaled the
    axes and so redrew the whole figure)."""
    import matplotlib

    matplotlib.use("Agg")
    from . import widgets
    from .params import load

    P = load()
    cases = [("task 3, PD, motor", widgets.pd_tuner),
             ("task 7, PI rundown, 4th order", widgets.rundown_tuner),
             ("task 9, PI clamping with torque stop, 4th order", widgets.clamp_tuner),
             ("task 11, PI clamping, operator, 6th order", widgets.held_tuner)]
    rows = []
    for name, make in cases:
        with contextlib.redirect_stdout(io.StringIO()):
            tuner = make(P)
            k0 = tuner.gains["k_p"]
            redraws0 = tuner.redraws
            times = []
            for value in np.linspace(0.7 * k0, 1.4 * k0, moves):
                t0 = time.perf_counter()
                tuner.set(k_p=float(value))
                times.append(time.perf_counter() - t0)
        rows.append({"case": name, "p50_ms": float(np.median(times) * 1e3),
                     "p95_ms": float(np.percentile(times, 95) * 1e3), "moves": moves,
                     "redraws": tuner.redraws - redraws0})
    return rows


def main(args) -> int:
    rows = tuner_latency(args.moves)
    if args.json:
        print(json.dumps({"tuner_latency": rows}, indent=2))
    else:
        print(f"{'slider move (simulate + metrics + redraw)':<52} {'p50 [ms]':>9} {'p95 [ms]':>9}")
        for r in rows:
            print(f"{r['case']:<52} {r['p50_ms']:>9.1f} {r['p95_ms']:>9.1f}")
    return 0
