"""Constrained auto-tuning: the sweeps' verdicts against single runs and closed forms."""
import numpy as np
import pytest

from nutrunner_lib.controllers.pd import PDGains, kd_critical, kp_voltage_limit, pd_steady_state
from nutrunner_lib.controllers.pi import PIGains, make_speed_loop
from nutrunner_lib.sim import batch
from nutrunner_lib.studies import autotune as at
from nutrunner_lib.studies import tightening as tg
from nutrunner_lib.studies.pd_loop import evaluate_pd


def test_pd_sweep_matches_single_runs_and_closed_forms(P):
    kp, kd = np.array([0.5, 2.0, 2.0]), np.array([1e-4, 1.6e-4, 1e-5])
    s = at.pd_sweep(P, kp, kd)
    for k in range(3):
        rep = evaluate_pd(P.motor, PDGains(kp[k], kd[k]), P.omega_ref, P.U_max, P.I_max)
        assert s["u_max"][k] == pytest.approx(rep.u_max, rel=1e-6)
        assert s["i_max"][k] == pytest.approx(rep.i_max, rel=1e-3)
        assert s["rise"][k] == pytest.approx(rep.speed.rise_time, rel=1e-2)
        assert s["final"][k] == pytest.approx(pd_steady_state(P.motor, PDGains(kp[k], kd[k]),
                                                                P.omega_ref))
        # complex poles (theory) <=> kd below the critical value
        assert s["complex"][k] == (kd[k] < kd_critical(P.motor, kp[k]))
    assert s["overshoot"][2] > 1.0          # far below critical damping: it overshoots


def test_tuned_pd_is_the_closed_form_design(P):
    """The fastest PD loop within 24 V and without overshoot is the task 3 closed form: k_p at
    the voltage limit, k_d just critical."""
    t = at.tune_pd(P)
    kp_limit = kp_voltage_limit(P.U_max, P.omega_ref)
    assert t.best["k_p"] == pytest.approx(kp_limit, rel=0.01) and t.best["k_p"] <= kp_limit
    assert t.best["k_d"] >= kd_critical(P.motor, t.best["k_p"])
    assert t.best["k_d"] == pytest.approx(kd_critical(P.motor, t.best["k_p"]), rel=0.02)


def test_tuned_pi_loops_respect_every_limit_in_single_runs(P):
    r = at.tune_rundown(P, n=(40, 40))
    rep = tg.rundown_report(P, tg.rundown_run(P, PIGains(**r.best), method="exact"))
    assert rep.violations == [] and rep.max_tracking_error == pytest.approx(r.objective, rel=1e-3)
    hand = tg.rundown_report(P, tg.rundown_run(P, P.rundown_gains, method="exact"))
    assert rep.max_tracking_error < hand.max_tracking_error
    k = at.tune_clamp(P, n=(40, 40))
    run = tg.clamp_run(P, PIGains(**k.best), mu=0.0, t_max=10.0, method="exact")
    rep = tg.clamp_report(P, run)
    assert rep.reached and rep.u_max < P.U_max and rep.i_max <= P.I_max
    assert rep.t_stop == pytest.approx(k.objective, rel=1e-9)
    assert rep.omega_nut >= 0.9 * P.si("task09.omega_nut_ref")


def test_damping_of_the_hand_tuned_rundown(P):
    fam = batch.tool_fixed_family(P)
    g = P.rundown_gains
    zeta = at.min_damping(fam, np.array([g.k_p]), np.array([g.k_i]), 0.0)[0]
    loop = make_speed_loop(P.motor, P.drivetrain, g, tg.rundown_reference(P), P.U_max)
    A = np.block([[loop.A - np.outer(loop.B[:, 0], g.k_p * np.eye(4)[2]),
                   (loop.B[:, 0] * g.k_i)[:, None]], [-np.eye(4)[2][None, :], np.zeros((1, 1))]])
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) > 1e-6 * np.abs(lam).max()]
    assert zeta == pytest.approx(np.min(-lam.real / np.abs(lam)), rel=1e-9)


def test_damping_ratio_of_a_known_pair_and_an_integrator():
    z, w = 0.3, 50.0
    pair = np.roots([1.0, 2 * z * w, w ** 2])
    assert at.damping_ratio(np.append(pair, [0.0, -1e3])) == pytest.approx(z)
    assert at.damping_ratio(np.array([[-1.0, -2.0], [-1 + 1j, -1 - 1j]])) == \
        pytest.approx([1.0, np.sqrt(0.5)])


def test_a_current_limit_no_gains_can_meet_gives_no_suggestion(P):
    """Clamping to the task 9 target needs the current T/(n k_M) at the stop; with a current
    limit below it no gain pair is feasible: the tuning says so (no choice, an all-infeasible
    grid) instead of failing, and the tuner's Suggest is off with the reason."""
    from nutrunner_lib.display import widgets
    from nutrunner_lib.params import variant
    I_need = P.design.task09.T_target / (P.drivetrain.n * P.motor.k_M)
    Q = variant(P, {"motor.I_max": 0.7 * I_need})
    t = at.tune_clamp(Q, n=(12, 12))
    assert not t.found and t.best is None and np.isnan(t.objective)
    assert not t.feasible.any() and t.evaluated == 144
    tuner = widgets.clamp_tuner(Q, suggestion=t.best or {})
    assert tuner.suggest_button.disabled
    assert tuner.suggest_button.tooltip == widgets.NO_FEASIBLE
    # computed on press: the same answer in the message panel, the gains left as they were
    pressed = widgets.clamp_tuner(Q)
    before = pressed.gains
    assert pressed.suggest() == {} and pressed.gains == before
    assert widgets.NO_FEASIBLE in pressed.message.value and pressed.suggest_button.disabled


def test_the_rundown_sweep_judges_the_end_of_the_run_as_task_7s_single_run(P):
    """The sweep's feasible pairs are those task 7's single run finds within every limit,
    the steady-state error at the run's end included: for a short ramp (whose run of three
    ramp times leaves many pairs an error) the coarse grid's verdict of sampled pairs is the
    single runs' verdict, and the choice breaks no limit."""
    from nutrunner_lib.params import variant
    P = variant(P, {"task07.t_acc": 0.0123})
    r = at.tune_rundown(P, n=(12, 12))
    assert r.found
    rep = tg.rundown_report(P, tg.rundown_run(P, PIGains(**r.best), method="exact"))
    assert rep.violations == []
    fam = batch.tool_fixed_family(P)
    grid, _, ok = r.coarse
    kinds = set()
    for j in range(0, ok.size, 7):
        kp, ki = grid["k_p"].flat[j], grid["k_i"].flat[j]
        single = tg.rundown_report(P, tg.rundown_run(P, PIGains(kp, ki), method="exact"))
        damped = at.min_damping(fam, np.array([kp]), np.array([ki]), 0.0)[0] >= at.ZETA_MIN
        assert ok.flat[j] == (single.violations == [] and damped), (kp, ki, single.violations)
        kinds.update(v.split(" ")[0] for v in single.violations)
    assert "steady-state" in kinds                   # the end of the run decides some pairs
