"""A target that is not reached is never reported as a stop: every route says so, early, with
the torque the loop settles at, and the key results carry no switch-off for it."""
import dataclasses
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from nutrunner_lib.controllers.pi import PIGains
from nutrunner_lib.sim import batch, exact
from nutrunner_lib.studies import tightening as tg

ROUTES = ("solver", "exact")


def _stall_torque(P):
    """The torque at the nut with the motor stalled at 24 V: n k_M U/R (closed form)."""
    return tg.steady_clamp_24V(P)[0]


@pytest.mark.parametrize("method", ROUTES)
@pytest.mark.parametrize("case", ["tool fixed", "tool fixed, friction", "held tool"])
def test_a_target_above_stall_ends_as_a_stall_within_a_second(P, method, case):
    T_stall = _stall_torque(P)
    target = 1.2 * T_stall

    def run_to(T_target):
        if case == "held tool":
            return tg.held_clamp_run(P, T_target=T_target, t_max=1e3, method=method)
        mu = 0.0 if case == "tool fixed" else P.bolt.mu
        return tg.clamp_run(P, P.clamp_final_gains, mu=mu, T_target=T_target, t_max=1e3,
                            method=method)

    # the route's first call in a process pays its one-time set-up (~0.6 s): not the stall's
    assert run_to(0.5 * T_stall).stop.reached
    t0 = time.perf_counter()
    run = run_to(target)
    elapsed = time.perf_counter() - t0
    assert elapsed < 1.0
    assert not run.stop.reached
    assert run.stop.reason.startswith("not reached (stalled: settles at")
    # the torque it settles at is the closed-form stall torque, as printed (4 digits)
    settles = float(run.stop.reason.split("settles at ")[1].split(" N·m")[0])
    assert settles == pytest.approx(T_stall, rel=5e-4)
    assert run.stop.t < 1e3                        # it did not run to t_max
    rep = tg.clamp_report(P, run) if case != "held tool" else tg.held_report(P, run)
    assert rep.t_stop is None
    assert "not reached" in rep.outcome


@pytest.mark.parametrize("method", ROUTES)
def test_a_weak_p_controller_stalls_below_the_target(P, method):
    """k_p = 0.01 cannot produce the voltage the bolt needs: the loop settles where the P law's
    voltage balances the motor's, far below 25 N·m; that settled torque is the closed form
    n k_M u/R with u = k_p (r - omega) at omega = 0: the equilibrium of the stalled P loop."""
    k_p = 0.01
    run = tg.clamp_run(P, PIGains(k_p, 0.0), mu=0.0, method=method)
    rep = tg.clamp_report(P, run)
    assert not rep.reached and rep.t_stop is None and rep.angle_stop is None and rep.F is None
    u = k_p * P.clamp_reference.final            # at rest the whole reference is the error
    T_eq = P.drivetrain.n * P.motor.k_M * u / P.motor.R
    settles = float(run.stop.reason.split("settles at ")[1].split(" N·m")[0])
    assert settles == pytest.approx(T_eq, rel=5e-4)


def test_a_reachable_target_is_never_called_a_stall(P):
    """The certificate is rigorous: at the default design the target is reached by both routes,
    and the certificate never fires on the way (checked at every sample of the exact run)."""
    runs = {m: tg.clamp_run(P, P.clamp_pi_gains, method=m) for m in ROUTES}
    assert all(r.stop.reached for r in runs.values())
    run = runs["exact"]
    aug = exact.augment(run.loop)
    n = aug.n
    d = n + 2
    rows = exact.event_rows(aug, "linear", 1, d, run.loop.T_target)
    cert = exact.Settling(aug.A["linear", 1][:d, :d], rows)
    after = run.result.time > run.loop.reference.t_acc
    X = run.result.states[:n + 1, after].T
    Y = np.hstack([X, np.ones((len(X), 1))])
    assert all(cert.margin(y) >= 0 for y in Y[:-1])


def test_results_exits_nonzero_and_has_no_stop_keys_for_an_unreached_run(tmp_path, data_copy):
    facts, design, edit = data_copy
    edit("design", '[task09.p.k_p]\nvalue = 1.0', '[task09.p.k_p]\nvalue = 0.01')
    env = {**os.environ, "NUTRUNNER_FACTS": str(facts), "NUTRUNNER_DESIGN": str(design)}
    proc = subprocess.run([sys.executable, "-m", "nutrunner_lib", "results", "--json",
                           "--no-studies"], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode != 0
    res = json.loads(proc.stdout)["results"]
    assert not any(k.startswith(("task13.", "task16.")) for k in res)     # --no-studies
    assert res["task09.p.reached"] == 0 and res["task09.pi.reached"] == 1
    assert "task09.p.t_stop" not in res and "task09.p.angle_stop" not in res
    assert "task09.pi.t_stop" in res
    assert "not reached: task09.p" in proc.stderr and "stalled" in proc.stderr


def test_the_vectorised_route_says_not_reached_for_a_stall(P):
    fam = batch.tool_fixed_family(P)
    k0 = tg.clamp_stiffness(P, mu=0.0)
    T_stall = _stall_torque(P)
    b = batch.run_batch(fam, [0.1, 0.1], [27.0, 27.0], k0,
                        batch.Strategy("torque", T_target=1.2 * T_stall), t_max=5.0,
                        coast=False)
    assert list(b.outcome) == ["saturated", "saturated"]      # 24 V reached: flagged, not run on
    assert np.all(np.isnan(b.t_stop))
    weak = batch.run_batch(fam, 0.01, 0.0, k0, batch.Strategy("torque", T_target=25.0),
                           t_max=5.0, coast=False)
    assert weak.outcome[0] == "not reached" and np.isnan(weak.t_stop[0])
    # given time, the nut comes to rest and the stall is certain: the run ends there, early,
    # however long it was allowed (counted in steps, not in this machine's seconds)
    runs = {t_max: batch.run_batch(fam, [0.01, 0.1], [0.0, 27.0], k0,
                                   batch.Strategy("torque", T_target=25.0), t_max=t_max,
                                   coast=False) for t_max in (50.0, 1e3)}
    weak = runs[1e3]
    assert list(weak.outcome) == ["stalled", "stopped"] and np.isnan(weak.t_stop[0])
    assert weak.steps == runs[50.0].steps < 0.05 * 1e3 / batch.STEP


def test_the_unreached_report_keeps_what_did_happen(P):
    run = tg.clamp_run(P, PIGains(0.01, 0.0), mu=0.0, method="exact")
    rep = tg.clamp_report(P, run)
    assert rep.u_max > 0 and rep.i_max > 0
    assert rep.T_reached == pytest.approx(float(np.max(run["T_sensed"])))
    assert dataclasses.asdict(rep)["t_stop"] is None
