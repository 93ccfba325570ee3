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
