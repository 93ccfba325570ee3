"""The gear-ratio explorer: the design ratio reproduces the workbook, the physics trends hold."""
import numpy as np
import pytest

from nutrunner_lib.checks import ParameterError
from nutrunner_lib.models import gearbox
from nutrunner_lib.studies import explorer


def test_design_ratio_reproduces_the_workbooks_drive_train(P):
    Q = explorer.gear_variant(P, P.gear.n_stage)
    assert Q.drivetrain == P.drivetrain and Q.gear.n_total == P.gear.n_total
    with pytest.raises(ParameterError, match="n_stage = 12"):
        explorer.gear_variant(P, 12.0)


def test_each_ratio_gets_its_own_rule_gains_and_the_trends_hold(P):
    pts = explorer.explore(P, [6.0, 9.0])
    lo, design = pts
    # the task 7 rule at the design ratio gives the design gains before rounding
    assert design.k_p == pytest.approx(P.rundown_gains.k_p, rel=0.05)
    assert design.k_i == pytest.approx(P.rundown_gains.k_i, rel=0.05)
    assert design.T_capacity == pytest.approx(gearbox.torque_capacity(81.0, P.ratings.M_H))
    assert lo.reached and design.reached
    # a lower ratio: faster free speed, more current, more copper loss, fewer tightenings
    assert lo.omega_free_nut == pytest.approx(design.omega_free_nut * 81 / 36)
    assert lo.i_max > design.i_max and lo.E_clamp > design.E_clamp
    assert lo.tightenings < design.tightenings
    assert lo.t_rundown < design.t_rundown
    # the tool angle is set by the reaction torque, not the ratio
    assert lo.tool_angle_max == pytest.approx(design.tool_angle_max, rel=0.05)
    assert np.isfinite(design.t_total)


def test_clamping_energy_is_the_ledgers(P):
    """The explorer's clamping (exact route, ``∫ u i dt`` per mode) against the energy
    ledger of the solver route (task 12's) for the same ratio and rule gains: the energy, the
    stop and the largest voltage and current agree to 1e-8."""
    from nutrunner_lib.controllers.limits import HORIZON_RAMPS
    from nutrunner_lib.controllers.pi import pi_by_cancellation
    from nutrunner_lib.models import drivetrain as dtm
    from nutrunner_lib.studies import tightening

    (point,) = explorer.explore(P, [7.5])
    Q = explorer.gear_variant(P, 7.5)
    gains = pi_by_cancellation(dtm.steady_speeds(Q.motor, Q.drivetrain, 1.0)[0],
                               tightening.rundown_time_constant(Q), P.design.task07.tau_cl)
    assert (point.k_p, point.k_i) == (gains.k_p, gains.k_i)
    run = tightening.held_clamp_run(Q, gains, energy=True,
                                    t_max=max(2.0, HORIZON_RAMPS * P.design.task07.t_acc))
    assert run.stop.reached and point.reached
    assert point.E_clamp == pytest.approx(run.ledger().E_el, rel=1e-8)
    assert point.t_clamp == pytest.approx(run.stop.t, rel=1e-8)
    assert point.u_max == pytest.approx(np.max(np.abs(run["u"])), rel=1e-8)
    assert point.i_max == pytest.approx(np.max(np.abs(run["i"])), rel=1e-8)


def test_rundown_energy_balances_the_dampers(P):
    """Steady run-down: the electrical power u i equals the copper loss plus every damper's."""
    from nutrunner_lib.models import drivetrain as dtm
    p = explorer.explore(P, [P.gear.n_stage])[0]
    m, d = P.motor, P.drivetrain
    u = explorer.RUNDOWN_FRACTION * P.U_max
    w1, w2 = dtm.steady_speeds(m, d, u)
    i = (u - m.k_E * w1) / m.R
    losses = m.R * i ** 2 + m.b * w1 ** 2 + d.d_j * w2 ** 2 + (m.k_E - m.k_M) * i * w1
    assert p.E_rundown / p.t_rundown == pytest.approx(losses, rel=1e-9)
    assert p.omega_rundown == pytest.approx(w2)
    rd = explorer.rundown_energy(P)             # what task 12 compares with its rule
    assert (rd.E, rd.t, rd.omega_nut) == (p.E_rundown, p.t_rundown, p.omega_rundown)
    assert rd.turns == pytest.approx((P.design.task13.turns_low + P.design.task13.turns_high)
                                     / (4 * np.pi))


def test_rundown_at_a_given_nut_speed(P):
    """At task 7's run-down reference (what task 12 compares with its rule): that nut speed,
    the same power balance, and the energy's nut-damping part d_j ω t per turned angle; a
    speed beyond the supply is refused, naming it."""
    from nutrunner_lib.models import drivetrain as dtm
    w_ref = P.design.task07.omega_ref          # at the nut (task07.omega_nut_ref)
    rd = explorer.rundown_energy(P, w_ref)
    m, d = P.motor, P.drivetrain
    w1, w2 = dtm.steady_speeds(m, d, rd.u)
    assert w2 == pytest.approx(w_ref, rel=1e-12) and rd.omega_nut == pytest.approx(w_ref)
    losses = m.R * rd.current ** 2 + m.b * w1 ** 2 + d.d_j * w2 ** 2 + \
        (m.k_E - m.k_M) * rd.current * w1
    assert rd.E / rd.t == pytest.approx(losses, rel=1e-9)
    assert rd.t == pytest.approx(2 * np.pi * rd.turns / w_ref, rel=1e-12)
    fast = explorer.rundown_energy(P)
    assert rd.u < fast.u and rd.t > fast.t
    with pytest.raises(ParameterError, match=r"omega_nut = 50 rad/s needs .* U_max = 24 V"):
        explorer.rundown_energy(P, 50.0)


def test_the_key_results_count_tightenings_with_the_run_down_modelled_too(P):
    """task12.n_tightenings_modelled: the battery's V·Q over the clamping phase plus the
    run-down at task 7's speed, whole tightenings; the power balance above holds for that
    run-down, and the task's rule counts more (its run-down costs less than the model's)."""
    from nutrunner_lib.studies import results
    res = results.compute(P, studies=False)["results"]
    rd = explorer.rundown_energy(P, P.design.task07.omega_ref)
    assert res["task12.E_rundown_modelled"] == pytest.approx(rd.E, rel=1e-12)
    whole = P.battery.V * P.battery.Q / (res["task12.E_tightening"] + rd.E)
    assert res["task12.n_tightenings_modelled"] == np.floor(whole)
    assert res["task12.n_tightenings_modelled"] < res["task12.n_tightenings"]


def test_a_supply_short_of_task7s_speed_leaves_the_modelled_count_out(P, monkeypatch):
    """A design whose supply cannot reach task 7's run-down speed has no modelled run-down:
    the two keys are left out, never faked, and the rest of task 12's keys stay."""
    from collections import OrderedDict

    from nutrunner_lib.studies import results, share
    real = explorer.rundown_energy

    def refuse(Q, omega_nut=None):
        if omega_nut is not None:
            raise ParameterError(f"rundown_energy: omega_nut = {omega_nut:g} rad/s: too fast")
        return real(Q, omega_nut)

    monkeypatch.setattr(explorer, "rundown_energy", refuse)
    monkeypatch.delenv(share.SHARE_ENV, raising=False)       # computed here, not read back
    monkeypatch.setattr(share, "_MEMO", OrderedDict())
    res = results.compute(P, studies=False)["results"]
    assert "task12.n_tightenings_modelled" not in res and "task12.E_rundown_modelled" not in res
    assert "task12.n_tightenings" in res


def test_a_long_acceleration_is_simulated_to_its_target(P):
    # a student's task07.t_acc of 8 s: the clamping reference still ramps up at 2 s, the
    # explorer's fixed horizon; it simulates HORIZON_RAMPS ramps instead, and the target is
    # reached (task 15 found no ratio that reached it, and stopped on an empty list)
    from nutrunner_lib.controllers.limits import HORIZON_RAMPS
    from nutrunner_lib.params import variant

    slow = variant(P, {"task07.t_acc": 8.0})
    (point,) = explorer.explore(slow, [P.gear.n_stage])
    assert point.reached and 2.0 < point.t_clamp < HORIZON_RAMPS * 8.0


def test_a_ratio_whose_tightening_needs_more_than_the_current_limit_does_not_reach(P):
    """The explorer's runs are not current-limited: at a ratio whose run switches off but whose
    drive could hold at most n k_M I_max, below the target, within the current limit, the
    target counts as not reached ("current limit"), not as a tightening; a ratio that holds it
    within the limit is reached, and one that stalls says so."""
    from nutrunner_lib.params import variant
    Q = variant(P, {"motor.I_max": 14.0, "task10.T_target_reduced": 14.0})
    low, mid, design = explorer.explore(Q, [4.5, 5.0, P.gear.n_stage])
    T = Q.design.task10.T_target_reduced
    assert 20.25 * Q.motor.k_M * Q.I_max < T <= low.T_capacity   # stall torque enough, I_max not
    assert (low.reached, low.why_not) == (False, "current limit") and low.i_max > Q.I_max
    assert 25.0 * Q.motor.k_M * Q.I_max >= T and (mid.reached, mid.why_not) == (True, "")
    assert design.reached and design.why_not == ""
    (stalls,) = explorer.explore(P, [4.5])            # 14.5 N·m of capacity for 15 N·m
    assert (stalls.reached, stalls.why_not) == (False, "stalls")
