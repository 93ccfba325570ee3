"""Rundown and clamping runs: exact torque stop, anti-windup, closed forms at the stop."""
import dataclasses

import numpy as np
import pytest

from nutrunner_lib.checks import ParameterError
from nutrunner_lib.controllers.pi import PIGains, SmoothRamp, make_speed_loop, pi_by_cancellation
from nutrunner_lib.models import bolt as boltm
from nutrunner_lib.sim.loop import simulate_speed_loop
from nutrunner_lib.studies import tightening as tg


@pytest.fixture(scope="module")
def clamp_pi(P):
    return tg.clamp_run(P, P.clamp_pi_gains, mu=0.0)


def test_torque_stop_is_exact(P, clamp_pi):
    rep = tg.clamp_report(P, clamp_pi)
    assert rep.reached and rep.reason == "target reached"
    assert rep.T_sensed == pytest.approx(25.0, rel=1e-9)
    # the stop is the last sample, and the sensed-torque signal ends exactly on the target
    assert clamp_pi.result.time[-1] == rep.t_stop
    assert clamp_pi["T_sensed"][-1] == pytest.approx(25.0, rel=1e-9)
    assert np.all(clamp_pi["T_sensed"][:-1] < 25.0)


def test_torque_stop_not_missed_by_a_dense_rerun(P, clamp_pi):
    """A dense re-simulation without the event crosses the target at the same time."""
    loop = dataclasses.replace(clamp_pi.loop, T_target=np.inf)
    dense = simulate_speed_loop(loop, 1.01 * clamp_pi.stop.t, n_out=200001)
    k = np.argmax(dense["T_sensed"] >= 25.0)
    assert dense.result.time[k - 1] <= clamp_pi.stop.t <= dense.result.time[k]


def test_state_at_stop_matches_closed_forms(P, clamp_pi):
    rep = tg.clamp_report(P, clamp_pi)
    x = clamp_pi.stop.x
    b0 = dataclasses.replace(P.bolt, mu=0.0)
    # twist on the load side carries the torque: T ~ k_t twist (+ d_t twist', small)
    assert rep.twist_load == pytest.approx(dataclasses.replace(P.drivetrain).k_t ** -1 * 25.0,
                                           rel=0.01)
    assert rep.twist_motor == pytest.approx(P.drivetrain.n * rep.twist_load)
    # nut torque balance: sensed torque = bolt + nut damping + inertia (tiny)
    T_bolt = boltm.rotational_stiffness(b0) * x[1]
    assert 25.0 - T_bolt == pytest.approx(P.drivetrain.d_j * x[3], rel=0.01)
    assert rep.F == pytest.approx(boltm.force_from_angle(b0, x[1]))


def test_p_controller_droops_pi_does_not(P, clamp_pi):
    p_run = tg.clamp_report(P, tg.clamp_run(P, P.clamp_p_gains, mu=0.0))
    pi = tg.clamp_report(P, clamp_pi)
    target = P.si("task09.omega_nut_ref")
    assert p_run.omega_nut < 0.95 * target
    assert pi.omega_nut == pytest.approx(target, rel=0.01)
    assert p_run.t_stop > pi.t_stop
    assert p_run.omega_nut >= 0.9 * target        # the design criterion for the P gain


def test_rundown_design(P):
    run = tg.rundown_run(P)
    rep = tg.rundown_report(P, run)
    assert rep.violations == []
    assert rep.overshoot_pct < 1e-6 and abs(rep.ss_error) < 1e-6
    assert not run.stop.reached and run.stop.reason == "t_max"


def test_rundown_steady_voltage_closed_form(P):
    run = tg.rundown_run(P)
    w1 = run["omega_1"][-1]
    m, d = P.motor, P.drivetrain
    u_needed = w1 * (m.b + m.k_M * m.k_E / m.R + d.d_j / d.n ** 2) * m.R / m.k_M
    assert run["u"][-1] == pytest.approx(u_needed, rel=1e-6)


def test_anti_windup_prevents_overshoot(P):
    """A step-like reference saturates the voltage; without anti-windup the integrator winds up
    and the speed overshoots, with back-calculation it does not."""
    steep = SmoothRamp(P.si("task07.omega_nut_ref") * P.drivetrain.n, 1e-4)
    gains = PIGains(0.1, 270.0)
    with_aw = tg.rundown_report(P, tg.rundown_run(P, gains, 0.2, True, steep))
    without = tg.rundown_report(P, tg.rundown_run(P, gains, 0.2, False, steep))
    assert with_aw.saturated and without.saturated
    assert with_aw.overshoot_pct < 0.1 and without.overshoot_pct > 5.0


def test_friction_and_reduced_target(P):
    """With thread friction a torque gives less force; the reduced target meets its criterion."""
    no_f = tg.clamp_report(P, tg.clamp_run(P, P.clamp_pi_gains, mu=0.0), mu=0.0)
    with_f = tg.clamp_report(P, tg.clamp_run(P, P.clamp_pi_gains, mu=P.bolt.mu), mu=P.bolt.mu)
    assert with_f.F < no_f.F / 3
    assert with_f.stress > P.bolt.R_p02            # still beyond yield at 25 N·m
    T_exact = tg.reduced_target(P)
    T_red = P.si("task10.T_target_reduced")
    assert T_red <= T_exact < T_red + 1.0           # rounded down to a whole N·m
    mu_low = P.si("bolt.mu_low")
    b_low = dataclasses.replace(P.bolt, mu=mu_low)
    nu = P.si("task10.yield_fraction")
    exact = tg.clamp_report(P, tg.clamp_run(P, P.clamp_final_gains, mu=mu_low, T_target=T_exact),
                            mu=mu_low)
    assert boltm.equivalent_stress(b_low, exact.F) / P.bolt.R_p02 == pytest.approx(nu, rel=0.02)
    # the chosen target keeps the criterion after the overrun, whichever way the drive stops
    run = tg.clamp_run(P, P.clamp_final_gains, mu=mu_low, T_target=T_red)
    assert not tg.clamp_report(P, run, mu=mu_low).nut_reversed
    for mode in ("short", "open"):
        over = tg.after_switch_off(P, run, mu_low, mode)
        assert over.overrun > 0 and over.equivalent_final <= nu * P.bolt.R_p02


def test_speed_loop_rejects_bad_input(P):
    with pytest.raises(ValueError, match="T_target = -5"):
        make_speed_loop(P.motor, P.drivetrain, P.clamp_pi_gains, tg.rundown_reference(P),
                          24.0, T_target=-5)
    with pytest.raises(ValueError, match="k_i = 1000000.0 is outside"):
        PIGains(0.1, 1e6)


def test_pi_by_cancellation_closed_loop():
    g = pi_by_cancellation(K=20.0, tau=4e-3, tau_cl=2e-3)
    assert g.k_p == pytest.approx(0.1) and g.k_i == pytest.approx(25.0)


def test_overrun_ends_with_the_nut_at_rest(P, clamp_pi):
    over = tg.after_switch_off(P, clamp_pi, 0.0, "short")
    assert over.result["omega_2"][-1] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(over.result["phi_2"]) >= -1e-12)     # the nut never turns back
    opened = tg.after_switch_off(P, clamp_pi, 0.0, "open")
    assert opened.overrun > over.overrun        # no back-EMF braking: the nut runs on further
    with pytest.raises(ValueError, match="mode = 'brake'"):
        tg.after_switch_off(P, clamp_pi, 0.0, "brake")


def test_a_reversal_is_the_nut_turning_backwards_beyond_round_off(P):
    # the solver's error at a nut speed of 1e-11 rad/s (a start from rest under a student's
    # 0.5 s ramp) is no reversal; a backward speed beyond SPEED_RESOLUTION is
    from nutrunner_lib.controllers.limits import SPEED_RESOLUTION
    from nutrunner_lib.controllers.pi import nut_reversal
    from nutrunner_lib.params import variant

    L = tg.clamp_run(P, P.clamp_pi_gains, mu=0.1).loop
    x = np.zeros(len(L.loop_state_names))
    for speed, backwards in ((0.0, False), (-1e-11, False), (-2 * SPEED_RESOLUTION, True)):
        x[L.nut_speed_index] = speed
        assert (nut_reversal(0.0, x, L) < 0) == backwards, speed
    slow = variant(P, {"gear.n_stage": 8.7, "task07.t_acc": 0.5})      # the student's
    for mu in (P.design.friction.low, P.design.friction.high):
        run = tg.clamp_run(slow, slow.clamp_pi_gains, mu=mu)
        assert not tg.clamp_report(slow, run, mu=mu).nut_reversed, mu
        assert min(run.result["omega_2"]) >= 0.0


def test_torque_at_speed_balances_the_motor_and_is_the_stall_torque_at_rest(P):
    """The sensed torque the supply holds at a nut speed: at rest task 8's stall torque; at
    speed the electrical power u·i is the copper loss, the motor's friction and the power the
    transmission passes on, T·ω; and the clamping run towards an unreachable target reaches
    the voltage limit at that torque (task 9 prints both)."""
    from nutrunner_lib.models import drivetrain as dtm
    assert tg.torque_at_speed(P, 0.0) == pytest.approx(tg.steady_clamp_24V(P)[0], rel=1e-12)
    m, n, w = P.motor, P.drivetrain.n, P.design.task09.omega_ref
    T = tg.torque_at_speed(P, w)
    i = (P.U_max - m.k_E * n * w) / m.R
    assert P.U_max * i == pytest.approx(m.R * i ** 2 + m.b * (n * w) ** 2 + T * w
                                        + (m.k_E - m.k_M) * i * n * w, rel=1e-12)
    run = tg.clamp_run(P, P.clamp_pi_gains, mu=0.0,
                       T_target=1.1 * tg.steady_clamp_24V(P)[0], t_max=10.0)
    sat = np.flatnonzero(run["u"] >= P.U_max * (1 - 1e-9))
    assert sat.size and run["T_sensed"][sat[0]] == pytest.approx(T, rel=0.02)
    assert dtm.steady_speeds(m, P.drivetrain, P.U_max)[1] > w       # the speed is reachable
    with pytest.raises(ParameterError, match="omega_nut = -1"):
        tg.torque_at_speed(P, -1.0)


def test_the_fixed_tools_stress_after_the_overrun_is_the_worse_coast_down(P):
    """Task 10's criterion for one target: the clamping run, then the shorted and the open
    winding's coast-down (overruns), the larger von Mises stress; above the stall torque the
    run does not switch off and there is none."""
    mu = P.design.friction.low
    T = P.design.task10.T_target_reduced
    run = tg.clamp_run(P, P.clamp_final_gains, mu=mu, T_target=T)
    over = tg.overruns(P, run, mu)
    assert set(over) == {"short", "open"} and over["open"].overrun > over["short"].overrun
    b = dataclasses.replace(P.bolt, mu=mu)
    worst = max(boltm.equivalent_stress(b, o.F_final) for o in over.values())
    assert tg.fixed_final_equivalent_stress(P, T, mu) == pytest.approx(worst, rel=1e-12)
    assert worst > boltm.equivalent_stress(b, tg.clamp_report(P, run, mu=mu).F)  # it adds
    assert tg.fixed_final_equivalent_stress(P, 1.1 * tg.steady_clamp_24V(P)[0], mu) is None
