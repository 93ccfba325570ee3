"""The vectorised route against the exact single runs, the solver and closed forms."""
import dataclasses

import numpy as np
import pytest

from nutrunner_lib.checks import ParameterError
from nutrunner_lib.controllers.pi import PIGains, SmoothRamp, make_speed_loop, speed_loop_rhs
from nutrunner_lib.models import bolt as boltm
from nutrunner_lib.sim import batch, exact
from nutrunner_lib.sim.solver import simulate_until
from nutrunner_lib.studies import tightening as tg


@pytest.fixture(scope="module")
def fam(P):
    return batch.tool_fixed_family(P)


@pytest.fixture(scope="module")
def k15(P):
    return boltm.nut_stiffness(dataclasses.replace(P.bolt, mu=0.15))


def _loop(P, k_p, k_i, k_nut, T_target=np.inf):
    ref = SmoothRamp(P.si("task09.omega_nut_ref") * P.drivetrain.n, P.si("task07.t_acc"))
    return make_speed_loop(P.motor, P.drivetrain, PIGains(k_p, k_i), ref, P.U_max,
                             k_nut=k_nut, T_target=T_target)


def test_torque_stops_match_exact_single_runs(P, fam, k15):
    rng = np.random.default_rng(3)
    kp = 0.1 * np.exp(rng.normal(0, 0.3, 4))
    ki = 27.0 * np.exp(rng.normal(0, 0.3, 4))
    kn = k15 * rng.uniform(0.6, 1.4, 4)
    b = batch.run_batch(fam, kp, ki, kn, batch.Strategy("torque", T_target=15.0), coast=False)
    assert list(b.outcome) == ["stopped"] * 4
    for s in range(4):
        r = exact.simulate_exact(_loop(P, kp[s], ki[s], kn[s], 15.0), 20.0)
        assert b.t_stop[s] == pytest.approx(r.stop.t, rel=1e-10)
        np.testing.assert_allclose(b.x_stop[s], r.stop.x, rtol=1e-8,
                                   atol=1e-9 * np.max(np.abs(r.stop.x)))
        assert b.T_stop[s] == pytest.approx(15.0, rel=1e-10)
        assert b.u_max[s] == pytest.approx(np.max(np.abs(r["u"])), rel=1e-6)
        assert b.i_max[s] == pytest.approx(np.max(np.abs(r["i"])), rel=1e-4)
        assert b.omega_nut_max[s] == pytest.approx(np.max(r["omega_nut"]), rel=1e-6)


def test_overrun_matches_the_solver_route(P, fam, k15):
    g = P.clamp_final_gains
    b = batch.run_batch(fam, g.k_p, g.k_i, k15, batch.Strategy("torque", T_target=15.0))
    ov = tg.after_switch_off(P, tg.clamp_run(P, g, mu=0.15, T_target=15.0), 0.15)
    assert b.angle_end[0] == pytest.approx(ov.angle_final, rel=1e-9)
    assert b.t_end[0] - b.t_stop[0] == pytest.approx(ov.t_after, rel=1e-6)


def test_held_tool_family_matches_exact(P):
    famh = batch.held_family(P)
    g = P.clamp_final_gains
    kn = boltm.nut_stiffness(P.bolt)
    T = P.si("task10.T_target_reduced")
    b = batch.run_batch(famh, g.k_p, g.k_i, kn, batch.Strategy("torque", T_target=T),
                        coast=False)
    r = tg.held_clamp_run(P, method="exact")
    assert b.t_stop[0] == pytest.approx(r.stop.t, rel=1e-10)


def test_saturating_runs_are_flagged_not_continued(P, fam, k15):
    """50 N·m at the tightening speed needs more than 24 V: the run saturates on the way."""
    b = batch.run_batch(fam, 0.1, 27.0, k15, batch.Strategy("torque", T_target=50.0))
    assert b.outcome[0] == "saturated" and np.isnan(b.t_stop[0])
    r = exact.simulate_exact(_loop(P, 0.1, 27.0, k15, 50.0), 20.0)
    assert r.result.info["switches"][0][1] == "upper limit"
    assert b.u_max[0] == pytest.approx(P.U_max, rel=1e-9)


def test_angle_strategy_counts_from_the_snug_torque(fam, k15):
    st = batch.Strategy("angle", T_snug=7.0, angle=0.5)
    b = batch.run_batch(fam, 0.1, 27.0, [k15, 1.3 * k15], st, coast=False)
    assert list(b.outcome) == ["stopped"] * 2
    np.testing.assert_allclose(b.angle_stop - b.angle_snug, 0.5, rtol=1e-10)
    # a stiffer joint reaches the snug torque at a smaller angle
    assert b.angle_snug[1] < b.angle_snug[0]


def _bilinear_solver_state(P, k_nut, phi_y, alpha, t_end):
    """An independent run: the solver, with the bolt's kink in the right-hand side; the loop
    state at ``t_end``."""
    L = _loop(P, 0.1, 27.0, k_nut)
    J2 = P.drivetrain.J_2

    def rhs(t, x, L):
        dx = speed_loop_rhs(t, x, L)
        dx[3] += (1 - alpha) * k_nut * max(x[1] - phi_y, 0.0) / J2
        return dx
    res = simulate_until(rhs, np.zeros(5), t_end, L, L.loop_state_names, n_out=50)[0]
    return res.states[:, -1], L


def test_gradient_strategy_stops_after_yield_where_the_gradient_falls(P, fam, k15):
    phi_y, alpha, frac = 0.6, 0.05, 0.5
    st = batch.Strategy("gradient", T_snug=7.0, gradient_fraction=frac)
    b = batch.run_batch(fam, 0.1, 27.0, k15, st, yield_angle=phi_y, alpha=alpha, coast=False)
    assert b.outcome[0] == "stopped" and b.yielded[0]
    assert b.angle_stop[0] > phi_y
    # the solver's state at the batch's stop time: the same state, and there the measured
    # gradient (dT/dt)/omega_nut has just fallen to the fraction of the elastic one
    x, L = _bilinear_solver_state(P, k15, phi_y, alpha, b.t_stop[0])
    np.testing.assert_allclose(b.x_stop[0], x, rtol=1e-6, atol=1e-9 * np.max(np.abs(x)))
    dx = speed_loop_rhs(b.t_stop[0], x, L)
    dx[3] += (1 - alpha) * k15 * (x[1] - phi_y) / P.drivetrain.J_2
    gradient = (L.torque_row @ dx[:4]) / x[3]
    assert gradient == pytest.approx(frac * k15, rel=1e-3)


def test_bad_input(fam):
    st = batch.Strategy("torque", T_target=15.0)
    with pytest.raises(ParameterError, match="kind"):
        batch.Strategy("yield")
    with pytest.raises(ParameterError, match="angle"):
        batch.Strategy("angle", T_snug=4.0)
    with pytest.raises(ParameterError, match="k_p"):
        batch.run_batch(fam, -0.1, 27.0, 1000.0, st)
    with pytest.raises(ParameterError, match="yield_angle"):
        batch.run_batch(fam, 0.1, 27.0, 1000.0, st, yield_angle=0.0)


def test_stacked_families_run_each_plant_as_its_own_batch(P):
    """A stack of families (one plant per sample: other inertias, another operator) gives, per
    sample, what that plant's own batch gives (to rounding: a stack shares the exponential's
    scaling); families that differ in more than their matrices (here the gear ratio, which moves
    the sensor rows) are refused."""
    from nutrunner_lib.params import variant
    Q = variant(P, {"gear.r_g": 0.019, "battery.mass": 0.7, "operator.k": 2900.0})
    g, kn = P.clamp_final_gains, boltm.nut_stiffness(P.bolt)
    st = batch.Strategy("torque", T_target=15.0)
    for make in (batch.tool_fixed_family, batch.held_family):
        alone = [batch.run_batch(make(R), g.k_p, g.k_i, kn, st) for R in (P, Q)]
        stacked = batch.run_batch(batch.stack_families([make(P), make(Q), make(P)]),
                                  g.k_p, g.k_i, kn, st)
        for s, one in zip((0, 1, 0), (alone[0], alone[1], alone[0]), strict=True):
            assert stacked.t_stop[s] == pytest.approx(one.t_stop[0], rel=1e-12)
            np.testing.assert_allclose(stacked.x_stop[s], one.x_stop[0], rtol=1e-11,
                                       atol=1e-12 * np.max(np.abs(one.x_stop[0])))
            assert stacked.angle_end[s] == pytest.approx(one.angle_end[0], rel=1e-12)
        assert alone[0].t_stop[0] != alone[1].t_stop[0]      # the plants do differ
    other = variant(P, {"gear.n_stage": 8.5})
    with pytest.raises(ParameterError, match="differs from family 0 in more than its loop"):
        batch.stack_families([batch.tool_fixed_family(P), batch.tool_fixed_family(other)])
    with pytest.raises(ParameterError, match="expected one per family"):
        batch.run_batch(batch.stack_families([batch.held_family(P)] * 2), [0.1] * 3, 27.0, kn,
                        st)


@pytest.mark.parametrize("T_snug", [3.0, 5.0])
def test_a_snug_torque_passed_within_the_ramp_is_located_there(P, fam, k15, T_snug):
    """A snug torque the loop passes during the reference's acceleration (below the free nut's
    damping torque, or with a long ramp) is located within the ramp, on the exact solution: the
    nut angle there is the exact route's at a torque stop at T_snug, and the angle strategy
    counts from it."""
    g = P.clamp_final_gains
    b = batch.run_batch(fam, g.k_p, g.k_i, k15,
                        batch.Strategy("angle", T_snug=T_snug, angle=1.0), coast=False)
    r = exact.simulate_exact(_loop(P, g.k_p, g.k_i, k15, T_snug), 20.0)
    assert r.stop.reached and r.stop.t < fam.t_acc          # the case: within the ramp
    phi = r.stop.state["phi_2"]                               # the nut angle
    assert b.angle_snug[0] == pytest.approx(phi, rel=1e-9, abs=1e-12)
    assert b.outcome[0] == "stopped"
    assert b.angle_stop[0] == pytest.approx(b.angle_snug[0] + 1.0, rel=1e-10)


@pytest.mark.parametrize("T_target", [1.0, 3.0])
def test_a_stop_within_the_ramp_is_located_there_and_coasts_from_it(P, fam, k15, T_target):
    """A torque target the loop reaches while the reference still accelerates (a low target,
    or a student's long task07.t_acc) stops there, located on the exact solution: the exact
    route's stop time and state, and the overrun from that state (the solver route's)."""
    g = P.clamp_final_gains
    b = batch.run_batch(fam, [g.k_p, g.k_p], g.k_i, [k15, 40.0 * k15],
                        batch.Strategy("torque", T_target=T_target))
    for s, kn in enumerate((k15, 40.0 * k15)):
        r = exact.simulate_exact(_loop(P, g.k_p, g.k_i, kn, T_target), 20.0)
        assert r.stop.reached and r.stop.t < fam.t_acc           # the case: within the ramp
        assert b.outcome[s] == "stopped"
        assert b.t_stop[s] == pytest.approx(r.stop.t, rel=1e-9)
        np.testing.assert_allclose(b.x_stop[s], r.stop.x, rtol=1e-8,
                                   atol=1e-9 * np.max(np.abs(r.stop.x)))
        assert b.T_stop[s] == pytest.approx(T_target, rel=1e-9)
        # the drive's extremes up to the stop only: the exact route's
        assert b.u_max[s] == pytest.approx(np.max(np.abs(r["u"])), rel=1e-6)
        assert b.omega_nut_max[s] == pytest.approx(np.max(r["omega_nut"]), rel=1e-6)
    # the overrun from the stop within the ramp: the solver route's, shorted winding
    mu = 0.15
    run = tg.clamp_run(P, g, mu=mu, T_target=T_target)
    ov = tg.after_switch_off(P, run, mu)
    assert b.angle_end[0] == pytest.approx(ov.angle_final, rel=1e-8)
    assert b.t_end[0] - b.t_stop[0] == pytest.approx(ov.t_after, rel=1e-6)


@pytest.mark.parametrize("T_target", [2.0, 6.0])
def test_a_yield_within_the_ramp_switches_the_bolt_there(P, fam, k15, T_target):
    """A bolt that yields while the reference still accelerates (a long ramp, a weak joint)
    turns plastic at the located yield angle, within the ramp; the stop then follows, within
    the ramp (2 N·m) or after it (6 N·m). Against an independent run: the solver with the kink
    in its right-hand side, whose state at the batch's stop time is the batch's stop state."""
    phi_y, alpha = 0.005, 0.05
    b = batch.run_batch(fam, 0.1, 27.0, k15, batch.Strategy("torque", T_target=T_target),
                        yield_angle=phi_y, alpha=alpha, coast=False)
    assert b.outcome[0] == "stopped" and b.yielded[0]
    assert (b.t_stop[0] < fam.t_acc) == (T_target == 2.0)
    x, L = _bilinear_solver_state(P, k15, phi_y, alpha, b.t_stop[0])
    assert x[1] > phi_y                                      # the solver's bolt yielded too
    np.testing.assert_allclose(b.x_stop[0], x, rtol=1e-6, atol=1e-9 * np.max(np.abs(x)))


def test_the_tracking_error_where_the_drive_ends_is_the_single_runs_steady_state_error(P):
    """``Batch.track_end``: the nut's tracking error where the drive ran to ``t_max``, here task
    7's run end (three ramp times) on a step that lands on it; the exact single run's
    ``ss_error`` at that end agrees. A sample that stops has none."""
    from nutrunner_lib.params import variant
    P = variant(P, {"task07.t_acc": 0.0123})           # an end that STEP does not land on
    fam = batch.tool_fixed_family(P)
    t_end = 3 * P.design.task07.t_acc
    step = batch.step_landing_on(fam, t_end)
    assert step <= batch.STEP and (t_end - fam.t_acc) / step == pytest.approx(
        round((t_end - fam.t_acc) / step), abs=1e-9)
    kp, ki = np.array([0.05, 0.1, 0.3]), np.array([10.0, 27.0, 80.0])
    b = batch.run_batch(fam, kp, ki, 0.0, batch.Strategy("torque", T_target=1e9), t_max=t_end,
                        coast=False, step=step)
    for k in range(kp.size):
        rep = tg.rundown_report(P, tg.rundown_run(P, PIGains(kp[k], ki[k]), method="exact"))
        assert b.track_end[k] == pytest.approx(rep.ss_error, abs=1e-9)
        assert abs(rep.ss_error) > 1e-4                # an error still left: a real comparison
    stopped = batch.run_batch(fam, 0.1, 27.0, boltm.nut_stiffness(P.bolt),
                              batch.Strategy("torque", T_target=5.0), t_max=2.0, coast=False)
    assert stopped.outcome[0] == "stopped" and np.isnan(stopped.track_end[0])
