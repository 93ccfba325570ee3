"""The piecewise-exact route against the solver route, scipy's expm and the closed forms."""
import dataclasses

import numpy as np
import pytest
import scipy.linalg as sl

from nutrunner_lib.checks import ParameterError
from nutrunner_lib.controllers.pi import SmoothRamp
from nutrunner_lib.sim import exact
from nutrunner_lib.sim.loop import simulate_speed_loop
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
