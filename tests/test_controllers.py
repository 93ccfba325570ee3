"""PD speed control: closed forms, the two closed-loop forms, the chosen design, the limits."""
import dataclasses

import numpy as np
import pytest

from nutrunner_lib import ParameterError
from nutrunner_lib.controllers.pd import (
    PDGains,
    kd_critical,
    kd_resistance_equivalent,
    kp_critical_p_only,
    kp_voltage_limit,
    pd_characteristic,
    pd_reduced_state_space,
    pd_state_space,
    pd_steady_state,
)
from nutrunner_lib.models import motor
from nutrunner_lib.sim.loop import simulate_pd
from nutrunner_lib.sim.solver import simulate_lti, time_grid
from nutrunner_lib.studies.pd_loop import evaluate_pd


def test_block_diagram_loop_equals_substituted_state_space(P):
    g = P.pd_gains
    t = time_grid(2e-3, 2001)
    bd = simulate_pd(P.motor, g, 12.0, t, diagram=True)
    ss = simulate_pd(P.motor, g, 12.0, t)
    for name, scale in (("omega", 12.0), ("u", 24.0), ("i", 10.0), ("alpha", 1e5)):
        np.testing.assert_allclose(bd[name], ss[name], atol=1e-9 * scale)


def test_characteristic_polynomial_matches_eigenvalues(P):
    for g in (PDGains(0.3, 0.0), PDGains(2.0, 1.6e-4), PDGains(5.0, 1e-3)):
        eig = np.sort_complex(np.linalg.eigvals(pd_state_space(P.motor, g).A))
        roots = np.sort_complex(np.roots(pd_characteristic(P.motor, g)))
        np.testing.assert_allclose(eig, roots, rtol=1e-9)


def test_steady_state_closed_form(P):
    g = P.pd_gains
    res = simulate_pd(P.motor, g, 12.0)
    assert res["omega"][-1] == pytest.approx(pd_steady_state(P.motor, g, 12.0), rel=1e-6)


def _overshoot(P, g):
    return evaluate_pd(P.motor, g, 12.0, 24.0, 16.5).speed.overshoot_pct


def test_p_only_overshoot_appears_at_the_critical_gain(P):
    kp = kp_critical_p_only(P.motor)
    assert _overshoot(P, PDGains(0.9 * kp)) == 0
    assert _overshoot(P, PDGains(1.3 * kp)) > 0.01


def test_kd_critical_separates_overshoot_from_none(P):
    kd = kd_critical(P.motor, 2.0)
    assert _overshoot(P, PDGains(2.0, 1.01 * kd)) == 0
    assert _overshoot(P, PDGains(2.0, 0.7 * kd)) > 0.01
    assert kd_critical(P.motor, 0.1) == 0.0       # a weak P loop needs no damping


def test_kd_resistance_equivalent_acts_like_doubling_R(P):
    m = dataclasses.replace(P.motor, b=0.0)   # the equivalence is exact without friction
    kd = kd_resistance_equivalent(m)
    pd = np.sort_complex(np.roots(pd_characteristic(m, PDGains(1.0, kd))))
    doubled = dataclasses.replace(m, R=2 * m.R)
    p_only = np.sort_complex(np.roots(pd_characteristic(doubled, PDGains(1.0, 0.0))))
    np.testing.assert_allclose(pd, p_only, rtol=1e-9)


def test_chosen_design_respects_every_limit(P):
    rep = evaluate_pd(P.motor, P.pd_gains, P.omega_ref, P.U_max, P.I_max)
    assert rep.violations == []
    assert rep.speed.overshoot_pct == 0
    assert rep.u_max <= P.U_max and rep.i_max <= P.I_max
    # quickest: k_p sits at the voltage limit, k_d at most 10 % above the critical value
    assert P.pd_gains.k_p == pytest.approx(kp_voltage_limit(P.U_max, P.omega_ref))
    kd_crit = kd_critical(P.motor, P.pd_gains.k_p)
    assert kd_crit <= P.pd_gains.k_d <= 1.1 * kd_crit
    assert rep.u_max == pytest.approx(P.pd_gains.k_p * P.omega_ref)   # the voltage peak is at t=0+


def test_current_limit_from_the_sheet(P):
    assert P.I_max <= P.ratings.U_N / P.motor.R


def test_violations_are_flagged(P):
    rep = evaluate_pd(P.motor, PDGains(5.0, 1e-5), 12.0, P.U_max, P.I_max)
    text = " ".join(rep.violations)
    assert "voltage 60 V exceeds the 24 V limit" in text and "overshoot" in text
    assert "current" in text


@pytest.mark.parametrize("kw, err, pattern", [
    (dict(k_p=-1.0), ParameterError, r"PDGains: k_p = -1.0: expected a finite number > 0"),
    (dict(k_p=float("nan")), ParameterError, r"k_p = nan"),
    (dict(k_p=1.0, k_d=-1e-4), ParameterError, r"k_d = -0.0001: expected a finite number >= 0"),
    (dict(k_p=1e6), ValueError, r"k_p = 1000000.0 is outside the sane range"),
])
def test_bad_gains(kw, err, pattern):
    with pytest.raises(err, match=pattern):
        PDGains(**kw)


def test_simulate_lti_names_match_state_space(P):
    res = simulate_lti(motor.state_space(P.motor), time_grid(1e-3, 11), 1.0)
    assert res.state_names == ("i", "omega")
    with pytest.raises(KeyError, match="no signal 'theta'"):
        res["theta"]


def test_reduced_pd_loop_is_the_zero_inductance_limit(P):
    g = P.pd_gains
    red = pd_reduced_state_space(P.motor, g)
    # same static gain as the full loop (closed form), and the full loop's slow pole tends to
    # the reduced loop's pole as L -> 0
    assert np.ravel(red.dcgain())[2] * 12.0 == pytest.approx(pd_steady_state(P.motor, g, 12.0))
    tiny = dataclasses.replace(P.motor, L=P.motor.L * 1e-5)
    slow = max(np.roots(pd_characteristic(tiny, g)).real)
    assert slow == pytest.approx(red.A[0, 0], rel=1e-4)
    # u and i outputs are consistent with the control law and the winding equation
    res = simulate_lti(red, time_grid(2e-3, 201), 12.0)
    u = g.k_p * (12.0 - res["omega"]) - g.k_d * res["alpha"]
    np.testing.assert_allclose(res["u"], u, atol=1e-9)
    np.testing.assert_allclose(res["i"], (u - P.motor.k_E * res["omega"]) / P.motor.R, atol=1e-9)


def test_reduced_p_loop_cannot_overshoot(P):
    res = simulate_lti(pd_reduced_state_space(P.motor, PDGains(5.0)), time_grid(2e-3, 401), 12)
    assert np.all(np.diff(res["omega"]) >= -1e-12)


def test_the_pd_loop_by_matrix_exponential_equals_forced_response_and_the_diagram(P):
    """The tuner's fast route, python-control's forced_response and the block diagram's
    interconnect give the same step response (three independent computations)."""
    t = time_grid(4e-3, 801)
    fast = simulate_pd(P.motor, P.pd_gains, 12.0, t, method="exact")
    lti = simulate_pd(P.motor, P.pd_gains, 12.0, t, method="lti")
    diagram = simulate_pd(P.motor, P.pd_gains, 12.0, t, diagram=True)
    for name in ("i", "omega", "alpha", "u"):
        scale = np.max(np.abs(lti[name]))
        np.testing.assert_allclose(fast[name], lti[name], rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(fast[name], diagram[name], rtol=0, atol=1e-9 * scale)
    with pytest.raises(ParameterError, match="uniform time grid"):
        simulate_pd(P.motor, P.pd_gains, 12.0, np.array([0.0, 1e-4, 3e-4]), method="exact")


def test_a_solver_time_gives_what_an_array_of_times_gives(P):
    """The ramps' and the PI law's fast path for one float time equals their array path."""
    from nutrunner_lib.controllers.pi import LinearRamp, SmoothRamp, control_law
    from nutrunner_lib.studies.tightening import clamp_run

    L = clamp_run(P, P.clamp_pi_gains).loop
    t = np.concatenate([np.linspace(-0.01, 0.2, 2001), [np.nan]])
    for ramp in (SmoothRamp(3.0, 0.05), LinearRamp(3.0, 0.05), L.reference):
        by_array = ramp(t)
        by_float = np.array([ramp(float(tk)) for tk in t])
        assert np.array_equal(by_float, by_array, equal_nan=True)
    rng = np.random.default_rng(5)
    X = rng.normal(size=(L.n_plant + 1, t.size)) * 1e3     # beyond the limits both ways
    by_array = control_law(t, X, L)
    for k in range(t.size):
        by_float = control_law(float(t[k]), X[:, k], L)
        assert np.array_equal([float(v) for v in by_float], [c[k] for c in by_array],
                              equal_nan=True)
    assert np.any(np.abs(by_array[1]) > P.U_max) and np.any(np.abs(by_array[1]) < P.U_max)
