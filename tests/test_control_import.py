"""python-control stays unimported where the workbook needs only a model's matrices.

``import control`` costs seconds (it pulls in scipy.signal and scipy.stats), paid again by
every notebook kernel that touches it. Tasks 1-4 and task 6's solver comparison show
python-control itself; the key results, the voltage steps of tasks 2, 6 and 8, the explorer of
task 15 and the PD loop's eigenvalues of task 14 work from the matrices
(:func:`~nutrunner_lib.sim.exact.linear_step`). The paths run in a fresh interpreter without
the test session's share of key results, from which compute() would read its parts instead of
computing them.
"""
import os
import subprocess
import sys

from nutrunner_lib.studies.share import SHARE_ENV

#: The paths that must not import python-control, in the order they run.
PATHS = {
    "key results of tasks 2-12 (results.compute)":
        "from nutrunner_lib.studies import results\n"
        "results.compute(P, studies=False)",
    "rundown step and its time constants (tasks 6, 7, 11)":
        "from nutrunner_lib.studies import tightening\n"
        "step = tightening.rundown_step(P, 1.0, t_end=0.06, n=6001)\n"
        "tightening.rundown_time_constant(P, step), tightening.rundown_time_constant_nut(P, step)",
    "clamping model's modes and step (task 8)":
        "from nutrunner_lib.models import drivetrain as dtm\n"
        "from nutrunner_lib.sim.exact import linear_step\n"
        "from nutrunner_lib.sim.solver import time_grid\n"
        "clamp = dtm.matrices(P.motor, P.drivetrain, 3.0)\n"
        "dtm.modes(clamp[0])\n"
        "linear_step(*clamp, time_grid(0.1, 2001), P.U_max, dtm.STATES, dtm.OUTPUTS)",
    "PD loop's eigenvalues (task 14)":
        "import numpy as np\n"
        "from nutrunner_lib.controllers.pd import pd_matrices\n"
        "np.linalg.eigvals(pd_matrices(P.motor, P.pd_gains)[0])",
    "gear-ratio explorer (task 15)":
        "from nutrunner_lib.studies import explorer\n"
        "explorer.explore(P, [P.gear.n_stage])",
}
#: Run last: a path that does build a python-control system (the check can see an import).
DETECTED = ("motor state space (task 1)",
            "from nutrunner_lib.models import motor\nmotor.state_space(P.motor)")


def _first_imports(paths: dict) -> list[str]:
    """Run ``paths`` in order in one fresh interpreter; per path, whether control was loaded
    after it (``'<name>: yes'``/``'<name>: no'``)."""
    lines = ["import sys", "import nutrunner_lib as nl", "P = nl.load()"]
    for name, code in paths.items():
        lines += [code, f"print({name!r} + (': yes' if 'control' in sys.modules else ': no'))"]
    env = {k: v for k, v in os.environ.items() if k != SHARE_ENV}
    proc = subprocess.run([sys.executable, "-c", "\n".join(lines)], capture_output=True,
                          text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.splitlines()


def test_the_matrix_paths_do_not_import_python_control():
    out = _first_imports(PATHS | dict([DETECTED]))
    assert out[:-1] == [f"{name}: no" for name in PATHS], \
        "python-control imported by the first path marked yes:\n" + "\n".join(out)
    # the check sees an import where there is one
    assert out[-1] == f"{DETECTED[0]}: yes"


#: Imported on first use only: each costs a notebook kernel 0.3-2 s at start-up.
ON_FIRST_USE = ("control", "scipy.integrate", "scipy.signal", "scipy.stats", "scipy.optimize")


def test_importing_the_library_loads_no_solver_or_python_control():
    """A notebook's first cell imports the library; the solvers it may not use wait for use.

    Every module of the library (the workbook's tooling aside) imported in a fresh interpreter
    loads none of :data:`ON_FIRST_USE`; a solver run then loads ``scipy.integrate`` (the check
    sees an import where there is one).
    """
    code = ("import importlib, pkgutil, sys\n"
            "import nutrunner_lib as nl\n"
            "for m in pkgutil.walk_packages(nl.__path__, 'nutrunner_lib.'):\n"
            "    if '.workbook' not in m.name and m.name != 'nutrunner_lib.__main__':\n"
            "        importlib.import_module(m.name)\n"
            f"print(sorted(m for m in {ON_FIRST_USE!r} if m in sys.modules))\n"
            "from nutrunner_lib.sim.solver import simulate_ode\n"
            "simulate_ode(lambda t, x, u, p: -x, [1.0], [0.0, 1.0], 0.0, None, ['x'])\n"
            "print('scipy.integrate' in sys.modules)\n")
    env = {k: v for k, v in os.environ.items() if k != SHARE_ENV}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["[]", "True"]
