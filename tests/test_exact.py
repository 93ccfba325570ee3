"""The piecewise-exact route against the solver route, scipy's expm and the closed forms."""
import dataclasses

import numpy as np
import pytest
import scipy.linalg as sl

from nutrunner_lib.checks import ParameterError
from nutrunner_lib.controllers.pi import SmoothRamp
from nutrunner_lib.models import drivetrain as dtm
from nutrunner_lib.models import motor
from nutrunner_lib.sim import exact
from nutrunner_lib.sim.loop import simulate_speed_loop
from nutrunner_lib.sim.solver import simulate_lti, time_grid
from nutrunner_lib.studies import tightening as tg


@pytest.mark.parametrize("scale", [1e-4, 1.0, 30.0])
def test_expm_matches_scipy(scale):
    rng = np.random.default_rng(7)
    A = rng.normal(size=(9, 9)) * scale
    ref = sl.expm(A)
    assert np.max(np.abs(exact.expm(A) - ref)) <= 1e-12 * np.max(np.abs(ref))
    stack = rng.normal(size=(4, 6, 6)) * scale
    refs = np.array([sl.expm(a) for a in stack])
    assert np.max(np.abs(exact.expm(stack) - refs)) <= 1e-12 * np.max(np.abs(refs))


def test_expm_rejects_nan():
    with pytest.raises(ParameterError, match="NaN"):
        exact.expm(np.array([[np.nan]]))


@pytest.mark.parametrize("model", ["motor, task 2", "rundown, task 6", "clamping, task 8"])
def test_linear_step_equals_forced_response(P, model):
    """The voltage steps from the matrices (no python-control) against python-control's
    forced_response of the same named system: the same signals, equal to 1e-10 of each peak."""
    if model.startswith("motor"):
        mats, sys = motor.matrices(P.motor), motor.state_space(P.motor)
        names, t, u = (motor.STATES, motor.OUTPUTS), time_grid(0.05, 4001), P.u_step
    else:
        k_nut = 0.0 if model.startswith("rundown") else tg.clamp_stiffness(P, 0.0)
        mats, sys = dtm.matrices(P.motor, P.drivetrain, k_nut), \
            dtm.state_space(P.motor, P.drivetrain, k_nut)
        names = (dtm.STATES, dtm.OUTPUTS)
        t, u = (time_grid(0.06, 6001), 1.0) if k_nut == 0 else (time_grid(40.0, 4001), P.U_max)
    fast = exact.linear_step(*mats, t, u, *names)
    ref = simulate_lti(sys, t, u)
    assert list(fast.signals) == list(ref.signals) and fast.state_names == ref.state_names
    for name in ref.signals:
        scale = max(np.max(np.abs(ref[name])), 1e-300)
        np.testing.assert_allclose(fast[name], ref[name], rtol=0, atol=1e-10 * scale,
                                   err_msg=name)


def test_linear_step_rejects_a_bad_grid_or_shape(P):
    A, B, C, D = motor.matrices(P.motor)
    with pytest.raises(ParameterError, match="uniform time grid"):
        exact.linear_step(A, B, C, D, np.array([0.0, 1e-4, 3e-4]), 1.0, motor.STATES,
                          motor.OUTPUTS)
    with pytest.raises(ParameterError, match="do not fit"):
        exact.linear_step(A, B, C, D, time_grid(1e-3, 11), 1.0, motor.STATES, ("i", "omega"))
    with pytest.raises(ParameterError, match="u = nan"):
        exact.linear_step(A, B, C, D, time_grid(1e-3, 11), np.nan, motor.STATES, motor.OUTPUTS)


def _both(run_fn, **kw):
    return run_fn(method="solver", **kw), run_fn(method="exact", **kw)


def _agree(a, b, rel):
    """Stops agree; signals agree where both are sampled (interpolated onto the solver's)."""
    assert a.stop.reason == b.stop.reason
    assert b.stop.t == pytest.approx(a.stop.t, rel=rel, abs=1e-12)
    scale = np.maximum(np.abs(a.stop.x), 1e-3 * np.max(np.abs(a.stop.x)))
    assert np.max(np.abs(b.stop.x - a.stop.x) / scale) < rel
    for name in ("omega_nut", "u", "i", "T_sensed"):
        ya, yb = a[name], np.interp(a.result.time, b.result.time, b[name])
        # plus the error of linear interpolation between the exact samples, h^2 |y''| / 8,
        # bounded by their second differences
        interp = np.max(np.abs(np.diff(b[name], 2))) / 8 * 4
        assert np.max(np.abs(yb - ya)) <= rel * np.max(np.abs(ya)) + interp, name


def test_clamping_pi_and_p_agree_with_the_solver(P):
    for gains in (P.clamp_pi_gains, P.clamp_p_gains):
        a, b = _both(lambda gains=gains, **kw: tg.clamp_run(P, gains, mu=0.0, **kw))
        _agree(a, b, 1e-6)
        assert b.stop.reached
        assert tg.clamp_report(P, b).T_sensed == pytest.approx(P.si("task09.T_target"),
                                                              rel=1e-10)


def test_rundown_and_held_tool_agree_with_the_solver(P):
    _agree(*_both(lambda **kw: tg.rundown_run(P, **kw)), 1e-6)
    a, b = _both(lambda **kw: tg.held_clamp_run(P, **kw))
    _agree(a, b, 1e-6)
    assert tg.held_report(P, b).tool_angle_max == pytest.approx(
        tg.held_report(P, a).tool_angle_max, rel=1e-5)


@pytest.mark.parametrize("anti_windup", [True, False])
def test_saturation_switches_agree_with_the_solver(P, anti_windup):
    """A near-step reference drives the voltage into its limit: the mode changes are located
    exactly, with and without back-calculation."""
    steep = SmoothRamp(tg.rundown_reference(P).final, 1e-4)
    a, b = _both(lambda **kw: tg.rundown_run(P, reference=steep, anti_windup=anti_windup,
                                             t_end=0.05, **kw))
    switches = b.result.info["switches"]
    assert switches and switches[0][1] == "upper limit"
    assert np.max(np.abs(b["u"])) == pytest.approx(P.U_max, rel=1e-12)
    _agree(a, b, 1e-5)


def test_stop_is_first_crossing_of_a_dense_rerun(P):
    run = tg.clamp_run(P, P.clamp_pi_gains, mu=0.0, method="exact")
    free = dataclasses.replace(run.loop, T_target=np.inf)
    dense = exact.simulate_exact(free, 1.01 * run.stop.t, step=1e-5)
    k = np.argmax(dense["T_sensed"] >= P.si("task09.T_target"))
    assert k > 0
    assert dense.result.time[k - 1] <= run.stop.t <= dense.result.time[k]


def test_bad_input(P):
    loop = tg.clamp_run(P, P.clamp_pi_gains, method="exact").loop
    with pytest.raises(ParameterError, match="t_max"):
        exact.simulate_exact(loop, np.nan)
    with pytest.raises(ParameterError, match="step"):
        exact.simulate_exact(loop, 1.0, step=0.0)
    with pytest.raises(TypeError, match="rtol"):
        exact.simulate_exact(loop, 1.0, rtol=1e-3)
    with pytest.raises(ParameterError, match="method"):
        simulate_speed_loop(loop, 1.0, method="fast")
    with pytest.raises(ParameterError, match="energy"):
        tg.clamp_run(P, P.clamp_pi_gains, energy=True, method="exact")


def test_hermite_peak_is_the_cubics_maximum_on_a_dense_grid():
    """The closed-form peak against the cubic evaluated on 20 001 points of the interval, for
    random rising-then-falling ends (and a nearly linear slope, a = 0); there the cubic's
    derivative vanishes."""
    rng = np.random.default_rng(7)
    n = 400
    g0, g1 = rng.normal(0, 1, n), rng.normal(0, 1, n)
    s0, s1 = rng.uniform(1e-3, 5, n), -rng.uniform(1e-3, 5, n)
    s1[0] = -(6 * g0[0] + 3 * s0[0] - 6 * g1[0]) / 3            # a = 0: a linear derivative
    s_peak, peak = exact.hermite_peak(g0, g1, s0, s1)
    grid = np.linspace(0, 1, 20_001)[:, None]
    dense = exact._hermite(g0, g1, s0, s1, grid)[0]
    assert np.all((s_peak > 0) & (s_peak < 1))
    np.testing.assert_allclose(peak, dense.max(axis=0), rtol=0, atol=1e-8)
    np.testing.assert_allclose(s_peak, grid[dense.argmax(axis=0), 0], rtol=0, atol=1e-4)
    slope = exact._hermite(g0, g1, s0, s1, s_peak)[1]
    np.testing.assert_allclose(slope, 0, atol=1e-12 * np.maximum(np.abs(s0), np.abs(s1)).max())
    assert np.all(peak >= dense.max(axis=0) - 1e-12)      # the true maximum, never below


#: A student's design whose clamping PI (k_p small, k_i large) saturates on its short ramp:
#: the held run switches the voltage limit on and off before it reaches the target.
SATURATING = {"task10.k_p": 0.00314, "task10.k_i": 2966.0, "task07.t_acc": 0.0031}


@pytest.mark.parametrize("design", [{}, SATURATING], ids=["committed", "saturating"])
def test_the_exact_routes_electrical_energy_is_the_solver_ledgers(P, design):
    """``simulate_exact(..., electrical_energy=True)``: ``∫ u i dt`` per mode (Van Loan's
    integral, doubled up from a short step) equals the solver route's energy state to the
    solver's tolerance, for the held tool and the fixed tool, with the voltage limit switched
    on and off (the saturating design) or never (the committed one)."""
    from nutrunner_lib.params import variant

    Q = variant(P, design)
    runs = [(tg.held_clamp_run(Q, energy=True),
             tg.held_clamp_run(Q, method="exact", electrical_energy=True)),
            (tg.clamp_run(Q, Q.clamp_final_gains, mu=Q.bolt.mu, energy=True,
                          T_target=Q.design.task10.T_target_reduced),
             simulate_speed_loop(tg.clamp_run(Q, Q.clamp_final_gains, mu=Q.bolt.mu,
                                              T_target=Q.design.task10.T_target_reduced,
                                              method="exact").loop, 20.0, method="exact",
                                 electrical_energy=True))]
    for solver, exact_run in runs:
        assert solver.stop.reached and exact_run.stop.reached
        assert exact_run.result.info["E_el"] == pytest.approx(solver.ledger().E_el, rel=1e-7)
    switches = len(runs[0][1].result.info["switches"])
    assert (switches > 0) == bool(design)          # the saturating case does switch
    with pytest.raises(ParameterError, match="electrical_energy is the exact route's"):
        simulate_speed_loop(runs[0][1].loop, 1.0, electrical_energy=True)
