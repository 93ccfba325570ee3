"""Tightening strategies under scatter: reproducibility, the design joint, the classic result."""
import dataclasses

import numpy as np
import pytest

from nutrunner_lib.checks import ParameterError
from nutrunner_lib.studies import strategies as S
from nutrunner_lib.studies import tightening as tg


@pytest.fixture(scope="module")
def plan(P):
    return S.strategies(P)


def test_joints_are_reproducible_from_the_seed(P):
    a, b, c = S.sample_joints(P, 50, seed=1), S.sample_joints(P, 50, seed=1), \
        S.sample_joints(P, 50, seed=2)
    assert np.array_equal(a.mu, b.mu) and np.array_equal(a.k_ax, b.k_ax)
    assert not np.array_equal(a.mu, c.mu)
    assert P.si("bolt.mu_low") <= a.mu.min() and a.mu.max() <= P.si("bolt.mu_high")
    with pytest.raises(ParameterError, match="n = 0"):
        S.sample_joints(P, 0)


def test_design_joint_matches_the_single_run_route(P, plan):
    nominal = S.nominal_joint(P)
    out = S.tighten(P, nominal, plan["torque"])
    run = tg.clamp_run(P, P.clamp_final_gains, mu=P.bolt.mu,
                       T_target=P.si("task10.T_target_reduced"))
    assert out.F[0] == pytest.approx(tg.after_switch_off(P, run, P.bolt.mu).F_final, rel=1e-8)
    angle = S.tighten(P, nominal, plan["angle"])
    assert angle.run.angle_stop[0] == pytest.approx(out.run.angle_stop[0], rel=1e-10)


def test_yield_point_strategy_stops_just_past_yield(P, plan):
    joints = S.sample_joints(P, 200, seed=5)
    out = S.tighten(P, joints, plan["gradient"])
    assert np.all(out.plastic_angle > 0)
    assert np.all(out.F >= out.F_y) and np.all(out.F < 1.02 * out.F_y)


def test_torque_control_scatters_preload_most(P, plan):
    joints = S.sample_joints(P, 2000, seed=7)
    cov = {k: S.summary(P, S.tighten(P, joints, s))["F_cov"] for k, s in plan.items()}
    assert cov["angle"] < cov["torque"] / 2
    assert cov["gradient"] < cov["torque"] / 2
    # and under torque control the preload falls with the friction
    out = S.tighten(P, joints, plan["torque"])
    assert np.corrcoef(joints.mu, out.F)[0, 1] < -0.9


def test_a_stiffer_joint_gets_more_preload_from_the_same_angle(P, plan):
    nominal = S.nominal_joint(P)
    stiff = dataclasses.replace(nominal, k_ax=1.1 * nominal.k_ax)
    a, b = S.tighten(P, nominal, plan["angle"]), S.tighten(P, stiff, plan["angle"])
    assert b.F[0] > a.F[0]


def test_a_students_long_ramp_runs_task_13(P):
    # task07.t_acc = 1 s is valid by its own rule (long against the drive's time constant,
    # short against a run-down of seconds); the clamping's reference then still ramps up when
    # the joints reach their stop, which the batch route locates within the ramp
    from nutrunner_lib.params import variant

    slow = variant(P, {"task07.t_acc": 1.0})
    plan = S.strategies(slow)
    joints = S.sample_joints(slow, n=40)
    out = S.tighten(slow, joints, plan["torque"])
    assert np.all(out.run.outcome == "stopped") and np.all(out.run.t_stop < 1.0)
    np.testing.assert_allclose(out.run.T_stop, slow.design.task10.T_target_reduced, rtol=1e-9)
    assert S.tighten(slow, joints, plan["gradient"]).run.yielded.all()


def test_a_target_beyond_yield_gives_the_angle_strategy_the_same_switch_off(P):
    """The angle strategy's setting is the design joint's torque-control angle on the bilinear
    bolt that the joints are tightened on: with a target beyond yield (30 N·m), both strategies
    switch the design joint off at one angle, and its bolt has yielded. (On the elastic bolt
    the setting was 17 rad short.)"""
    from nutrunner_lib.params import variant

    hard = variant(P, {"task10.T_target_reduced": 30.0})
    plan = S.strategies(hard)
    nominal = S.nominal_joint(hard)
    torque = S.tighten(hard, nominal, plan["torque"])
    angle = S.tighten(hard, nominal, plan["angle"])
    assert torque.plastic_angle[0] > 1.0                       # well past yield
    assert angle.run.angle_stop[0] == pytest.approx(torque.run.angle_stop[0], rel=1e-9)
    assert angle.F[0] == pytest.approx(torque.F[0], rel=1e-8)


def test_joints_a_strategy_does_not_switch_off_are_failed_tightenings(P):
    """A design whose yield-point strategy leaves some joints running to the time-out (a
    clamping PI with hardly any gain, and a snug torque just below the target: the gradient is
    watched only from there): tighten reports them as failed instead of raising, their preload
    is unknown (nan), and the statistics are over the joints switched off."""
    from nutrunner_lib.params import variant

    slow = variant(P, {"task13.gradient_fraction": 0.2, "task10.k_p": 0.001,
                       "task10.k_i": 0.01, "task13.T_snug": 14.5})
    joints = S.sample_joints(slow, n=300)
    out = S.tighten(slow, joints, S.strategies(slow)["gradient"])
    ok = out.stopped
    assert 0 < ok.sum() < ok.size                          # some failed, some not
    assert out.failures() == {"not reached": int((~ok).sum())}
    assert out.failures_text().startswith(f"{(~ok).sum()} of 300 joints not switched off")
    assert np.isnan(out.F[~ok]).all() and np.isfinite(out.F[ok]).all()
    stats = S.summary(slow, out)
    assert stats["not_stopped"] == pytest.approx(np.mean(~ok))
    assert stats["F_mean"] == pytest.approx(out.F[ok].mean(), rel=1e-12)
    assert stats["below_F_min"] == pytest.approx(np.mean(out.F[ok] < slow.design.task13.F_min))


def test_a_strategy_that_switches_no_joint_off_has_no_preload_keys(P):
    """Where a strategy switches none of the joints off (task 10's target at 30 N·m, which the
    yield point is never seen below with these gains: the drive saturates first), its preload
    statistics are nan and its keys are left out, as for a run not reached; the share of
    failed tightenings is a key of its own."""
    from nutrunner_lib.params import variant
    from nutrunner_lib.studies import results

    hard = variant(P, {"task10.T_target_reduced": 30.0, "task13.T_snug": 29.0,
                       "task10.k_p": 2.0, "task10.k_i": 10000.0, "task13.samples": 100})
    out = S.tighten(hard, S.sample_joints(hard, n=20), S.strategies(hard)["gradient"])
    assert not out.stopped.any() and set(out.failures()) == {"saturated"}
    stats = S.summary(hard, out)
    assert stats["not_stopped"] == 1.0 and all(np.isnan(stats[k]) for k in S.SUMMARY_KEYS)
    keys = results.compute(hard, studies=["task13"])["results"]
    assert keys["task13.not_stopped_gradient_pct"] == 100.0
    assert "task13.F_mean_gradient" not in keys and "task13.F_cov_gradient_pct" not in keys
    assert keys["task13.not_stopped_torque_pct"] == 0.0 and "task13.F_mean_torque" in keys


def test_the_angle_setting_where_torque_control_never_switches_the_design_joint_off(P):
    """A drive that saturates below the target on the design joint (task 10's PI as a strong P
    controller on a 2 ms ramp): the angle strategy's setting is the bilinear bolt's static
    angle from snug to target, net of the nut's damping torque. For the committed design,
    where the run does switch off, that static angle is the run's to 1e-3: the damping torque
    is all the dynamics adds at the tightening speed."""
    from nutrunner_lib.params import variant

    k, _, _, phi_y, _ = S._joint_physics(P, S.nominal_joint(P))
    T_d = P.drivetrain.d_j * P.design.task09.omega_ref
    T, T_snug = P.design.task10.T_target_reduced, P.design.task13.T_snug
    assert T - T_d < k[0] * phi_y[0]                            # elastic at the committed target
    static = (T - T_snug) / k[0]
    assert S.strategies(P)["angle"].angle == pytest.approx(static, rel=1e-3)
    weak = variant(P, {"task10.k_p": 2.0, "task10.k_i": 0.01, "task07.t_acc": 0.002})
    nominal = S.tighten(weak, S.nominal_joint(weak), S.strategies(weak)["torque"])
    assert nominal.failures() == {"saturated": 1}
    assert S.strategies(weak)["angle"].angle == pytest.approx(static, rel=1e-12)
