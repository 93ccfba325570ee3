"""Benchmarks (a script, not timed tests): ``python -m nutrunner_lib bench [--json] [--quick]``.

One run measures, as medians of repeated trials:

* one closed-loop clamping run with the exact torque stop, the library's way (the exact route,
  :mod:`nutrunner_lib.sim.exact`), against the same model through python-control's
  ``input_output_response`` with its default solver and with LSODA, and the library's own
  solver route (LSODA with the stop as a solver event) — as times and ratios, with each
  route's error at the stop against the exact one;
* the latency of a slider move in each tuner (simulate, measure, redraw the PNG);
* sweep throughput: 10 000 closed-loop clamping runs at once (:mod:`nutrunner_lib.sim.batch`);
* the whole sensitivity study of task 16 (every estimate one at a time, then the Monte Carlo);
* the start-up import time of the package (a fresh interpreter);
* the whole workbook under nbval, serially and with two workers (pytest-xdist) — skipped with
  ``--quick``;
* the report command's wall time (all notebooks, pages and PDF, in a fresh process) against
  its floor measured in the same run: one fresh kernel per notebook that only imports what
  the notebook loads by its end, as many at once as the report runs — skipped with
  ``--quick``, alone with ``--report``.

The targets come from the issue that asked for these numbers; each row says whether it is met.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import matplotlib
import numpy as np

from .._lazy import ct
from ..controllers import pi
from ..display import widgets
from ..models import bolt as boltm
from ..params import load
from ..sim import batch
from ..studies import sensitivity
from ..studies import tightening as tg

__all__ = ["clamp_routes", "tuner_latency", "sweep_throughput", "sensitivity_time",
           "import_time", "workbook_time", "kernel_floor", "report_time", "machine", "run_all",
           "main", "browser_latency"]

#: Wall time [s] the task 16 study must stay within on the 2-core machine (issue 17).
SENSITIVITY_TARGET = 15.0

ROOT = Path(__file__).resolve().parents[2]


def _median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def clamp_routes(repeat: int = 15) -> dict:
    """One task 9 clamping run (PI, torque stop at 25 N·m) by four routes.

    python-control has no terminal events, so its runs go to the exact route's stop time and
    are judged by the sensed torque there (the target, 25 N·m, is the truth).
    """
    P = load()
    gains = P.clamp_pi_gains
    target = P.design.task09.T_target
    run = tg.clamp_run(P, gains, method="exact")
    L, t_stop = run.loop, run.stop.t
    t_exact = _median_time(lambda: tg.clamp_run(P, gains, method="exact"), repeat)
    t_solver = _median_time(lambda: tg.clamp_run(P, gains), max(3, repeat // 3))
    solver = tg.clamp_run(P, gains)

    sys_ = ct.nlsys(lambda t, x, u, p: pi.speed_loop_rhs(t, x, L), None,
                    states=list(L.loop_state_names), inputs=0, outputs=list(L.loop_state_names),
                    name="clamping")
    T_grid = np.linspace(0.0, t_stop, 2001)
    rows = [{"route": "library, exact (matrix exponentials, located stop)",
             "median_ms": t_exact * 1e3, "torque_error": abs(pi.sensed_torque(
                 t_stop, run.stop.x, L) - target)},
            {"route": "library, solver (LSODA rtol 1e-9, stop as solver event)",
             "median_ms": t_solver * 1e3,
             "torque_error": abs(pi.sensed_torque(solver.stop.t, solver.stop.x, L) - target)}]
    for label, kwargs in (("python-control input_output_response, default (RK45)", {}),
                          ("python-control input_output_response, LSODA",
                           {"solve_ivp_method": "LSODA"})):
        def go(kwargs=kwargs):
            return ct.input_output_response(sys_, T_grid, 0.0, np.zeros(L.n_plant + 1),
                                            **kwargs)
        t0 = time.perf_counter()
        resp = go()
        first = time.perf_counter() - t0
        # a route that takes seconds (RK45 on this stiff loop) is timed once
        dt = first if first > 2.0 else _median_time(go, max(3, repeat // 5))
        x_end = resp.states[:, -1]
        rows.append({"route": label, "median_ms": dt * 1e3,
                     "torque_error": abs(pi.sensed_torque(t_stop, x_end, L) - target)})
    best_pc = min(r["median_ms"] for r in rows[2:])
    for r in rows:
        r["ratio_to_exact"] = r["median_ms"] / rows[0]["median_ms"]
    return {"rows": rows, "exact_ms": rows[0]["median_ms"],
            "speedup_vs_python_control": best_pc / rows[0]["median_ms"]}


def tuner_latency(moves: int = 25) -> list[dict]:
    """Median and 95th percentile [ms] of a slider move in each tuner.

    A move is: simulate, measure, update the lines and render the PNG the image widget sends. The
    drag moves k_p from 0.7 to 1.4 times its design value in ``moves`` steps; ``redraws`` counts
    the moves that rescaled the axes and so redrew the whole figure.
    """
    matplotlib.use("Agg")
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


def sweep_throughput(n: int = 10_000, repeat: int = 3) -> list[dict]:
    """Closed-loop clamping runs per second, vectorised, for a gain grid and a Monte Carlo.

    The cases: a k_p x k_i grid of about ``n`` pairs (task 9 loop, stop at 25 N·m, saturating
    pairs flagged) and a Monte Carlo of ``n`` joints (task 10 design, thread friction and bolt
    stiffness scattered, stop at the reduced target, with the overrun); each timed as the median
    of ``repeat`` runs.
    """
    P = load()
    fam = batch.tool_fixed_family(P)
    side = int(round(np.sqrt(n)))
    kp, ki = np.meshgrid(np.geomspace(0.02, 2.0, side), np.linspace(0.0, 200.0, side))
    k0 = boltm.nut_stiffness(dataclasses.replace(P.bolt, mu=0.0))
    rng = np.random.default_rng(20261213)
    mu = rng.uniform(P.design.friction.low, P.design.friction.high, n)
    stiff = rng.normal(1.0, 0.05, n)
    b0 = P.bolt
    kn = (boltm.rotational_stiffness(b0) + mu * b0.r_s * boltm.axial_stiffness(b0)
          * boltm.lead(b0)) * stiff
    g = P.clamp_final_gains
    cases = [("gain grid, task 9 (k_p x k_i), no overrun",
              lambda: batch.run_batch(fam, kp.ravel(), ki.ravel(), k0,
                                      batch.Strategy("torque", T_target=P.design.task09.T_target),
                                      coast=False), kp.size),
             ("Monte Carlo joints, task 10 design, with overrun",
              lambda: batch.run_batch(fam, g.k_p, g.k_i, kn, batch.Strategy(
                  "torque", T_target=P.design.task10.T_target_reduced)), n)]
    rows = []
    for name, go, count in cases:
        res = go()
        dt = _median_time(go, repeat)
        outcomes = dict(zip(*np.unique(res.outcome.astype(str), return_counts=True),
                            strict=True))
        rows.append({"case": name, "runs": int(count), "seconds": dt,
                     "runs_per_s": count / dt, "outcomes": {k: int(v) for k, v in
                                                            outcomes.items()}})
    return rows


def sensitivity_time(repeat: int = 3) -> dict:
    """The whole task 16 study, as the notebook and ``results`` run it: the median wall time.

    Every estimate at both ends of its range and the Monte Carlo of ``data/`` (its sample
    size), evaluated in one vectorised pass; the first run is timed too (it includes the
    lazy imports and the first family builds).
    """
    P = load()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        s = sensitivity.study(P)
        times.append(time.perf_counter() - t0)
    return {"seconds": float(np.median(times)), "first_s": times[0],
            "estimates": len(s.oat.inputs), "one_at_a_time": 2 * len(s.oat.inputs) + 1,
            "samples": s.mc.samples}


#: Where the browser test writes the latencies it measured per tuner.
BROWSER_LATENCY = ROOT / "tests" / "artifacts" / "browser" / "latency.json"


def browser_latency() -> list[dict]:
    """Per tuner, the time from the input event to the new plot image in a real browser.

    Runs the browser test's latency case (JupyterLab driven by headless Chromium through
    Playwright: each tuner's notebook run, then a gain typed and submitted twelve times) and
    reads what it recorded. Empty where Chromium or Playwright is missing (the test skips).
    """
    BROWSER_LATENCY.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "pytest", "tests/test_browser.py", "-q", "-p",
           "no:cacheprovider", "-k", "latency"]
    # every tuner (in the suite the test times only those the other tests ran)
    env = dict(os.environ, NUTRUNNER_BROWSER_LATENCY_ALL="1")
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    if proc.returncode != 0 or not BROWSER_LATENCY.is_file():
        raise RuntimeError(f"bench: the browser latency test failed:\n{proc.stdout[-2000:]}")
    return [{"case": case, **{k: v for k, v in r.items() if k != "times_ms"}}
            for case, r in json.loads(BROWSER_LATENCY.read_text(encoding="utf-8")).items()]



def import_time(repeat: int = 5) -> float:
    """Median time [s] of ``import nutrunner_lib`` in a fresh interpreter."""
    code = ("import time; t = time.perf_counter(); import nutrunner_lib; "
            "print(time.perf_counter() - t)")
    out = [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout) for _ in range(repeat)]
    return float(np.median(out))


def workbook_time(workers: int = 1) -> float:
    """Wall time [s] of the whole workbook under nbval (``pytest notebooks``)."""
    cmd = [sys.executable, "-m", "pytest", "notebooks", "-q", "-p", "no:cacheprovider"]
    if workers > 1:
        # each notebook on one worker: its cells share one kernel
        cmd += ["-n", str(workers), "--dist", "loadfile"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"bench: the workbook failed under nbval:\n{proc.stdout[-2000:]}")
    return dt


def _import_cell(path: Path) -> str:
    """The import statements of a notebook's code cells (top-level lines), as one cell."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    lines = [line for cell in nb.cells if cell.cell_type == "code"
             for line in cell.source.splitlines()
             if line.startswith(("import ", "from ")) and not line.rstrip().endswith("(")]
    return "\n".join(lines)


#: The last cell of a probe run: the modules the notebook has imported by its end.
_LOADED_CELL = ("import json as _json, sys as _sys\n"
                "print('NUTRUNNER-MODULES ' + _json.dumps(sorted(_m for _m in _sys.modules "
                "if not _m.startswith('_') and '._' not in _m)))")


def loaded_modules(paths=None, jobs: int | None = None) -> dict:
    """Per notebook, the modules it has imported by its end (its name -> sorted names).

    Each notebook runs top to bottom in a fresh kernel with one cell added at its end that
    lists ``sys.modules`` (public names). The library imports the heavy packages where they are
    first used (scipy.integrate, python-control, ...), so a notebook's import lines alone miss
    them; this is what the notebook really loads.
    """
    import nbformat
    from nbformat.v4 import new_code_cell

    from .notebooks import execute_all, task_notebooks

    paths = list(paths or task_notebooks())
    with tempfile.TemporaryDirectory() as tmp:
        probes = []
        for path in paths:
            nb = nbformat.read(path, as_version=4)
            nb.cells.append(new_code_cell(_LOADED_CELL))
            probe = Path(tmp) / path.name
            nbformat.write(nb, probe)
            probes.append(probe)
        outcomes = execute_all(probes, jobs, forked=False)   # what a fresh kernel loads
    out = {}
    for path, outcome in zip(paths, outcomes, strict=True):
        if not outcome.ok:
            raise RuntimeError(f"bench: {path.name} failed: {outcome.error}")
        text = "".join(o.get("text", "") for o in outcome.notebook.cells[-1].outputs)
        out[path.name] = json.loads(text.split("NUTRUNNER-MODULES ", 1)[1])
    return out


def _floor_cell(path: Path, modules=()) -> str:
    """The floor's cell for one notebook: its import lines, then every module it loads."""
    cell = _import_cell(path)
    if modules:
        cell += ("\nimport importlib as _il\n"
                 f"for _m in {list(modules)!r}:\n"
                 "    try:\n        _il.import_module(_m)\n"
                 "    except Exception:\n        pass\n")
    return cell


def kernel_floor(jobs: int | None = None, paths=None, modules: dict | None = None) -> float:
    """Wall time [s] of the report's floor: a fresh kernel per notebook, only importing.

    For every task notebook a fresh kernel runs the notebook's import lines and, given
    ``modules`` (:func:`loaded_modules`), imports every module the notebook loads by its end,
    ``jobs`` at once (as the report runs them).
    """
    import nbformat
    from nbformat.v4 import new_code_cell, new_notebook

    from .notebooks import execute_all, task_notebooks

    paths = list(paths or task_notebooks())
    with tempfile.TemporaryDirectory() as tmp:
        stubs = []
        for path in paths:
            cell = _floor_cell(path, (modules or {}).get(path.name, ()))
            nb = new_notebook(cells=[new_code_cell(cell)])
            nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                         "language": "python"}
            stub = Path(tmp) / path.name
            nbformat.write(nb, stub)
            stubs.append(stub)
        t0 = time.perf_counter()
        outcomes = execute_all(stubs, jobs, forked=False)
        dt = time.perf_counter() - t0
    failed = [o.path.name for o in outcomes if not o.ok]
    if failed:
        raise RuntimeError(f"bench: the imports of {', '.join(failed)} failed")
    return dt


def report_time(jobs: int | None = None) -> dict:
    """Wall time [s] of ``python -m nutrunner_lib report`` in a fresh process.

    The PDF included; with the PDF's page count.
    """
    from .report import pdf_page_count

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report"
        cmd = [sys.executable, "-m", "nutrunner_lib", "report", "--out", str(out)]
        if jobs:
            cmd += ["--jobs", str(jobs)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"bench: the report failed:\n{proc.stderr[-2000:]}")
        pdf = out / "appendix.pdf"
        pages = pdf_page_count(pdf) if pdf.exists() else 0
    return {"seconds": dt, "pdf_pages": pages}


def report_vs_floor(jobs: int | None = None) -> dict:
    """The report's wall time and its floor, measured one after the other in this run.

    The floor imports what each notebook loads by its end (:func:`loaded_modules`, one probe
    run of the notebooks first): the library imports scipy.integrate, python-control and
    sympy where first used, so the import lines alone would leave them out of the floor and
    count them as the notebooks' work. It is measured twice, before and after the report; its
    smaller time counts. The import lines' floor is given as well.
    """
    from .notebooks import default_jobs

    jobs = jobs or default_jobs()
    modules = loaded_modules(jobs=jobs)
    floor_before = kernel_floor(jobs, modules=modules)
    rep = report_time(jobs)
    floor = min(floor_before, kernel_floor(jobs, modules=modules))
    lines = kernel_floor(jobs)        # what the floor was before the library imported lazily
    return {"jobs": jobs, "report_s": rep["seconds"], "pdf_pages": rep["pdf_pages"],
            "floor_s": floor, "ratio": rep["seconds"] / floor, "import_lines_floor_s": lines,
            "import_lines_ratio": rep["seconds"] / lines}


def machine() -> dict:
    """What the benchmarks ran on: CPU, cores, the versions of Python and the libraries, date.

    Returns
    -------
    dict
        ``cpu``, ``cores``, ``python``, ``numpy``, ``scipy``, ``control`` and ``date``
        (YYYY-MM-DD).
    """
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    import control
    import scipy
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__,
            "control": control.__version__, "date": time.strftime("%Y-%m-%d")}


def run_all(quick: bool = False, moves: int = 25, report_only: bool = False) -> dict:
    """Run every benchmark.

    Parameters
    ----------
    quick : bool
        Skip the workbook runs (under nbval and the report).
    moves : int
        Slider moves per tuner (:func:`tuner_latency`).
    report_only : bool
        Only the report against its floor.

    Returns
    -------
    dict
        ``machine``, ``clamping`` (:func:`clamp_routes`), ``tuner_latency``, ``sweep``
        (:func:`sweep_throughput`), ``sensitivity`` (:func:`sensitivity_time`), ``import_s``
        [s] and, unless ``quick``, ``workbook_s`` [s] serially and with two workers,
        ``browser_latency`` (:func:`browser_latency`) and ``report``.
    """
    if report_only:
        return {"machine": machine(), "report": report_vs_floor()}
    out = {"machine": machine(), "clamping": clamp_routes(), "tuner_latency":
           tuner_latency(moves), "sweep": sweep_throughput(), "sensitivity": sensitivity_time(),
           "import_s": import_time()}
    if not quick:
        out["workbook_s"] = {"serial": workbook_time(1), "two workers": workbook_time(2)}
        out["browser_latency"] = browser_latency()
        out["report"] = report_vs_floor()
    return out


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def table(res: dict) -> str:
    """The results as a markdown table (what the README shows), with the targets."""
    m = res["machine"]
    lines = [f"Machine: {m['cpu']}, {m['cores']} cores; Python {m['python']}, numpy "
             f"{m['numpy']}, scipy {m['scipy']}, python-control {m['control']}; {m['date']}.",
             "", "| measurement | value | target | |", "|---|---|---|---|"]
    if "clamping" not in res:
        return "\n".join(lines + _report_rows(res))
    cl = res["clamping"]
    for r in cl["rows"]:
        lines.append(f"| clamping run: {r['route']} | {r['median_ms']:.2f} ms "
                     f"(x{r['ratio_to_exact']:.0f}; torque error {r['torque_error']:.1e} N·m) "
                     f"| | |")
    lines.append(f"| clamping run, library's way | {cl['exact_ms']:.2f} ms | ≤ 2 ms | "
                 f"{_verdict(cl['exact_ms'] <= 2.0)} |")
    lines.append(f"| speed-up over python-control's best | "
                 f"{cl['speedup_vs_python_control']:.0f}x | ≥ 10x | "
                 f"{_verdict(cl['speedup_vs_python_control'] >= 10)} |")
    for r in res["tuner_latency"]:
        ok = r["p50_ms"] <= 80 and r["p95_ms"] <= 150
        lines.append(f"| slider move, {r['case']} | p50 {r['p50_ms']:.1f} ms, p95 "
                     f"{r['p95_ms']:.1f} ms ({r['redraws']} of {r['moves']} moves rescaled) | "
                     f"p50 ≤ 80 ms, p95 ≤ 150 ms | {_verdict(ok)} |")
    for r in res["sweep"]:
        lines.append(f"| sweep: {r['case']} | {r['runs']} runs in {r['seconds']:.2f} s = "
                     f"{r['runs_per_s']:.0f}/s | ≥ 5 000/s, 10 000 in ≤ 2 s | "
                     f"{_verdict(r['runs_per_s'] >= 5000 and r['seconds'] <= 2.0)} |")
    if "sensitivity" in res:
        st = res["sensitivity"]
        lines.append(f"| sensitivity study, task 16 ({st['estimates']} estimates one at a time, "
                     f"{st['samples']} Monte Carlo designs) | {st['seconds']:.1f} s (first run "
                     f"{st['first_s']:.1f} s) | ≤ {SENSITIVITY_TARGET:g} s | "
                     f"{_verdict(st['seconds'] <= SENSITIVITY_TARGET)} |")
    lines.append(f"| import nutrunner_lib (fresh interpreter) | {res['import_s']:.2f} s | ≤ 2 s |"
                 f" {_verdict(res['import_s'] <= 2.0)} |")
    for r in res.get("browser_latency", []):
        ok = r["median_ms"] <= 150 and r["max_ms"] <= 400
        lines.append(f"| browser: input event to the new plot image, {r['case']} tuner | median "
                     f"{r['median_ms']:.0f} ms, max {r['max_ms']:.0f} ms ({r['moves']} moves) "
                     f"| median ≤ 150 ms, max ≤ 400 ms | {_verdict(ok)} |")
    if "workbook_s" in res:
        w = res["workbook_s"]
        lines.append(f"| workbook under nbval, serial | {w['serial']:.0f} s | ≤ 60 s | "
                     f"{_verdict(w['serial'] <= 60)} |")
        lines.append(f"| workbook under nbval, two workers | {w['two workers']:.0f} s | | |")
    return "\n".join(lines + _report_rows(res))


def _report_rows(res: dict) -> list[str]:
    if "report" not in res:
        return []
    r = res["report"]
    return [f"| report floor: a fresh kernel per notebook importing every module it loads by "
            f"its end, {r['jobs']} at once | {r['floor_s']:.0f} s | | |",
            f"| (the notebooks' import lines alone: {r['import_lines_floor_s']:.0f} s, the "
            f"report {r['import_lines_ratio']:.2f} x that) | | | |",
            f"| report, PDF included ({r['pdf_pages']} pages), {r['jobs']} notebooks at once | "
            f"{r['report_s']:.0f} s = {r['ratio']:.2f} x the floor | ≤ 120 s, ≤ 1.5 x the floor | "
            f"{_verdict(r['report_s'] <= 120 and r['ratio'] <= 1.5)} |"]


def main(args) -> int:
    """The ``bench`` command: run the benchmarks and print them.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line: ``quick``, ``moves``, ``report`` and ``json`` (print JSON
        instead of the markdown table of :func:`table`).

    Returns
    -------
    int
        The exit status, 0.
    """
    res = run_all(quick=args.quick, moves=args.moves,
                  report_only=getattr(args, "report", False))
    print(json.dumps(res, indent=2) if args.json else table(res))
    return 0
