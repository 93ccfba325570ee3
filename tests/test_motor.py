"""The motor model against the data sheet's own figures, closed forms and its other forms."""
import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from nutrunner_lib.models import motor, symbolic
from nutrunner_lib.sim.solver import simulate_lti, simulate_ode, time_grid

RPM = 2 * math.pi / 60


# --- the data sheet's own figures ---------------------------------------------------------------

def test_stall_torque_and_current_match_sheet(P):
    i, T = motor.locked_rotor(P.motor, P.ratings.U_N)
    assert i == pytest.approx(P.ratings.U_N / 1.45)
    assert T == pytest.approx(P.ratings.M_H, rel=0.005)          # 720 vs 718 mNm


def test_time_constant_matches_sheet(P):
    m0 = dataclasses.replace(P.motor, b=0.0)                      # the sheet's R J / (kE kM)
    assert motor.mechanical_time_constant(m0) == pytest.approx(P.ratings.tau_m, rel=0.005)
    # With the viscous friction the model is a little faster, never slower.
    assert motor.mechanical_time_constant(P.motor) < motor.mechanical_time_constant(m0)


def test_acceleration_slope_and_constants_match_sheet(P):
    m = P.motor
    assert P.ratings.M_H / m.J == pytest.approx(P.ratings.alpha_max, rel=0.005)
    assert m.R / (m.k_M * m.k_E) == pytest.approx(P.ratings.slope, rel=0.01)
    assert 1 / m.k_E == pytest.approx(P.ratings.k_n, rel=0.01)
    assert 1 / m.k_M == pytest.approx(P.ratings.k_I, rel=0.005)
    assert m.k_E == pytest.approx(m.k_M, rel=0.001)                # the same constant in SI


def test_no_load_speed_discrepancy_is_explained(P):
    m, U = P.motor, P.ratings.U_N
    ideal = U / m.k_E
    assert ideal / RPM == pytest.approx(5269, abs=1)               # not the printed 5 500 rpm
    assert P.ratings.n_0 / ideal == pytest.approx(1.044, abs=0.001)
    # The sheet's own speed-torque line (slope x stall torque) and k_n agree with U_N/k_E, so
    # the printed n_0 is the outlier, not k_E.
    assert P.ratings.slope * P.ratings.M_H == pytest.approx(ideal, rel=0.01)
    assert P.ratings.k_n * U == pytest.approx(ideal, rel=0.01)
    # The model's own no-load speed is below the ideal one by the viscous friction only.
    _, omega = motor.steady_state(m, U)
    assert omega < ideal and omega == pytest.approx(ideal, rel=0.01)


def test_no_load_current_consistent_with_friction(P):
    friction = P.ratings.C_0 + P.motor.b * P.ratings.n_0
    assert P.motor.k_M * P.ratings.I_0 == pytest.approx(friction, rel=0.1)


# --- closed forms -------------------------------------------------------------------------------

def test_steady_state_satisfies_equations_and_simulation(P):
    m = P.motor
    i, omega = motor.steady_state(m, 24.0, T_load=0.1)
    np.testing.assert_allclose(motor.rhs(0, [i, omega], 24.0, m, T_load=0.1), 0, atol=1e-9)
    res = simulate_lti(motor.state_space(m), time_grid(0.1, 2001), 24.0)
    assert res["omega"][-1] == pytest.approx(motor.steady_state(m, 24.0)[1], rel=1e-6)
    assert res["i"][-1] == pytest.approx(motor.steady_state(m, 24.0)[0], rel=1e-5)


def test_poles_vieta(P):
    m = P.motor
    p1, p2 = motor.poles(m)
    assert p1.real + p2.real == pytest.approx(-(m.R / m.L + m.b / m.J), rel=1e-12)
    assert p1.real * p2.real == pytest.approx((m.R * m.b + m.k_E * m.k_M) / (m.L * m.J),
                                              rel=1e-12)
    assert abs(p1.imag) == 0 and abs(p2.imag) == 0
    assert p1.real < 50 * p2.real                                  # well separated: > 50x


# --- the four forms give one response -----------------------------------------------------------

def _tf_step_by_residues(tf, t, amplitude):
    """Step response from partial fractions (distinct poles).

    y(t) = sum r_k/p_k (e^{p_k t} - 1).
    """
    num, den = np.asarray(tf.num[0][0]), np.asarray(tf.den[0][0])
    r, p, _ = signal.residue(num, den)
    y = sum(rk / pk * (np.exp(pk * t) - 1) for rk, pk in zip(r, p, strict=True))
    return amplitude * np.real(y)


def test_ode_block_diagram_state_space_and_tf_agree(P):
    m, U = P.motor, P.u_step
    t = time_grid(0.03, 3001)
    ode = simulate_ode(motor.rhs, [0.0, 0.0], t, U, m, motor.STATES)
    ss = simulate_lti(motor.state_space(m), t, U)
    bd = simulate_lti(motor.block_diagram(m).system(), t, U)
    tf_omega = _tf_step_by_residues(motor.transfer_function(m, "omega"), t, U)
    tf_i = _tf_step_by_residues(motor.transfer_function(m, "i"), t, U)
    scale_w, scale_i = np.max(ss["omega"]), np.max(ss["i"])
    tol = 1e-6
    for other in (ode["omega"], bd["omega"], tf_omega):
        np.testing.assert_allclose(other, ss["omega"], rtol=0, atol=tol * scale_w)
    for other in (ode["i"], bd["i"], tf_i):
        np.testing.assert_allclose(other, ss["i"], rtol=0, atol=tol * scale_i)
    np.testing.assert_allclose(bd["alpha"], ss["alpha"], atol=tol * np.max(ss["alpha"]))


def test_block_diagram_equals_state_space_matrices(P):
    bd = motor.block_diagram(P.motor).system()
    ss = motor.state_space(P.motor)
    for w in (0.0, 100.0, 1e3, 1e4, 1e5):
        np.testing.assert_allclose(bd(1j * w), ss(1j * w), rtol=1e-10)


# --- symbolic derivation against the hand-written numeric model -----------------------------------

def test_symbolic_state_space_matches_numeric(P):
    A, B, C, D = symbolic.motor_state_space()
    for sym, num in zip((A, B, C, D), motor.matrices(P.motor), strict=True):
        np.testing.assert_allclose(symbolic.numeric(sym, P.motor), num, rtol=1e-12)


def test_symbolic_transfer_functions_agree(P):
    A, B, C, D = symbolic.motor_state_space()
    G_ss = symbolic.transfer_function_from_state_space(A, B, C, D)[2]
    G_laplace = symbolic.motor_transfer_function()
    assert symbolic.sp.simplify(G_ss - G_laplace) == 0
    G_num = symbolic.to_control_tf(G_laplace, P.motor)
    G_lib = motor.transfer_function(P.motor)
    for w in (1.0, 300.0, 1e4):
        assert complex(G_num(1j * w)) == pytest.approx(complex(G_lib(1j * w)), rel=1e-12)


def test_symbolic_poles_match_numeric(P):
    num = sorted(complex(symbolic.numeric(p, P.motor)).real for p in symbolic.motor_poles())
    np.testing.assert_allclose(num, sorted(motor.poles(P.motor).real), rtol=1e-9)


# --- the reduced model --------------------------------------------------------------------------

def test_reduced_model_forms_agree(P):
    m = P.motor
    t = time_grid(0.03, 3001)
    ss = simulate_lti(motor.reduced_state_space(m), t, 24.0)
    ode = simulate_ode(motor.reduced_rhs, [0.0], t, 24.0, m, ("omega",))
    bd = simulate_lti(motor.reduced_block_diagram(m).system(), t, 24.0)
    tf = simulate_lti(motor.reduced_transfer_function(m), t, 24.0)
    for other in (ode["omega"], bd["omega"], tf["omega"]):
        np.testing.assert_allclose(other, ss["omega"], atol=1e-7 * ss["omega"].max())
    np.testing.assert_allclose(bd["i"], ss["i"], atol=1e-7 * ss["i"].max())
    # first order: omega = omega_ss (1 - exp(-t/tau_m)) exactly
    tau = motor.mechanical_time_constant(m)
    _, w_ss = motor.steady_state(m, 24.0)
    np.testing.assert_allclose(ss["omega"], w_ss * (1 - np.exp(-t / tau)), atol=1e-9 * w_ss)


def test_reduced_is_full_with_zero_inductance(P):
    m = P.motor
    assert motor.reduced_pole(m) == pytest.approx(-1 / motor.mechanical_time_constant(m))
    G_red = symbolic.reduced_motor_transfer_function()
    assert symbolic.sp.simplify(G_red - symbolic.motor_transfer_function().subs(
        symbolic.SYMBOLS.L, 0)) == 0
    G_num = symbolic.to_control_tf(G_red, m)
    assert complex(G_num(100j)) == pytest.approx(complex(motor.reduced_transfer_function(m)(100j)))
    # the slow pole of the full model tends to the reduced pole as L -> 0
    tiny = dataclasses.replace(m, L=m.L * 1e-4)
    assert motor.poles(tiny)[1].real == pytest.approx(motor.reduced_pole(m), rel=1e-5)


def test_reduced_speed_error_is_small(P):
    m = P.motor
    t = time_grid(0.03, 3001)
    full = simulate_lti(motor.state_space(m), t, 24.0)["omega"]
    red = simulate_lti(motor.reduced_state_space(m), t, 24.0)["omega"]
    err = np.max(np.abs(full - red)) / full[-1]
    assert 0 < err < 0.02


def test_bad_output_name(P):
    with pytest.raises(ValueError, match="output = 'theta'"):
        motor.transfer_function(P.motor, "theta")


def test_winding_heating_of_a_constant_current(P):
    t = np.linspace(0, 0.5, 501)
    rise = motor.winding_heating(P.motor, P.ratings, t, np.full_like(t, 10.0))
    C_th = P.ratings.tau_w1 / P.ratings.R_th1
    assert rise == pytest.approx(P.motor.R * 100 * 0.5 / C_th, rel=1e-12)
