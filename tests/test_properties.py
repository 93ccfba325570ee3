"""Property-based checks (hypothesis) over random, physically valid parameters.

Each property is an invariant of the physics that must hold for any valid data, not only for the
data sheet's: the model forms agree, the mass/damping/stiffness matrices have their structure,
passive models are stable, the energy ledger closes, the 6th-order model contains the 4th, and
the three simulation routes of a clamping loop (solver, exact, vectorised) agree — reached,
saturated on the way, or not reached.
"""
import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nutrunner_lib.controllers.pi import PIGains, SmoothRamp, make_speed_loop
from nutrunner_lib.models import drivetrain as dt
from nutrunner_lib.models import human, motor
from nutrunner_lib.models.drivetrain import DrivetrainParams
from nutrunner_lib.models.human import HoldParams
from nutrunner_lib.models.motor import MotorParams
from nutrunner_lib.sim.loop import simulate_speed_loop
from nutrunner_lib.sim.solver import (
    simulate_lti,
    simulate_ode,
    step_by_partial_fractions,
    time_grid,
)


def log_uniform(lo, hi):
    return st.floats(np.log10(lo), np.log10(hi)).map(lambda e: 10.0 ** e)


motors = st.builds(MotorParams, R=log_uniform(0.1, 10), L=log_uniform(1e-5, 1e-3),
                   k_M=log_uniform(0.01, 0.2), k_E=log_uniform(0.01, 0.2),
                   J=log_uniform(1e-6, 1e-4), b=log_uniform(1e-7, 1e-4))
trains = st.builds(DrivetrainParams, J_1=log_uniform(1e-6, 1e-4), J_2=log_uniform(1e-6, 1e-4),
                   k_t=log_uniform(100, 3000), d_t=log_uniform(0.01, 5), d_j=log_uniform(0.01, 5),
                   n=st.floats(10, 120))
holds = st.builds(lambda J, k, d: HoldParams(J_T=0.5 * J, J=J, k=k, d=d),
                  J=log_uniform(0.05, 1.0), k=log_uniform(20, 2000), d=log_uniform(0.5, 50))
FAST = settings(max_examples=25, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(motors)
def test_motor_forms_agree(m):
    tau = max(motor.mechanical_time_constant(m), m.L / m.R)
    t = time_grid(6 * tau, 601)
    ss = simulate_lti(motor.state_space(m), t, 1.0)["omega"]
    ode = simulate_ode(motor.rhs, [0.0, 0.0], t, 1.0, m, motor.STATES)["omega"]
    scale = np.max(np.abs(ss))
    np.testing.assert_allclose(ode, ss, atol=1e-6 * scale)
    poles = motor.poles(m)
    if abs(poles[0] - poles[1]) > 1e-6 * abs(poles[0]):          # distinct poles
        tf = step_by_partial_fractions(motor.transfer_function(m), t, 1.0)
        np.testing.assert_allclose(tf, ss, atol=1e-6 * scale)
    assert np.all(poles.real < 0)
    # a passive motor settles on its closed-form steady state
    long = simulate_lti(motor.state_space(m), time_grid(40 * tau, 401), 1.0)["omega"]
    assert abs(long[-1] - motor.steady_state(m, 1.0)[1]) <= 1e-6 * abs(long[-1])


@FAST
@given(motors, trains, st.floats(0, 50))
def test_mdk_structure_and_passivity(m, d, k_nut):
    M, D, K, B = dt.mdk(m, d, k_nut)
    checks = dt.check_mdk(M, D, K)
    assert all(checks.values()), checks
    ev = np.linalg.eigvals(dt.state_space(m, d, k_nut).A)
    assert np.all(ev.real <= 1e-9 * np.max(np.abs(ev)))


@FAST
@given(motors, trains, holds, st.floats(0, 50))
def test_six_contains_four_and_is_passive(m, d, h, k_nut):
    six = human.mdk(m, d, h, k_nut)
    for a, b in zip(human.tool_fixed_reduction(*six), dt.mdk(m, d, k_nut), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=0)
    checks = dt.check_mdk(*six[:3], coupling_signs=human.coupling_signs(d))
    assert all(checks.values()), checks
    ev = np.linalg.eigvals(human.state_space(m, d, h, k_nut).A)
    assert np.all(ev.real <= 1e-9 * np.max(np.abs(ev)))


@settings(max_examples=10, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(motors, trains, st.floats(1, 20), st.floats(0, 10))
def test_energy_ledger_closes(m, d, k_store, k_fric):
    m = dataclasses.replace(m, k_E=m.k_M * 1.001)   # a slightly inconsistent sheet, on purpose
    w_free = m.k_M * 24 / m.R / (m.b + m.k_M * m.k_E / m.R + d.d_j / d.n ** 2)
    ref = SmoothRamp(0.3 * w_free, 0.02)
    loop = make_speed_loop(m, d, PIGains(0.1, 10.0), ref, 24.0, k_nut=k_store + k_fric,
                           energy=True, k_fric=k_fric)
    run = simulate_speed_loop(loop, 0.05, n_out=50)
    led = run.ledger()
    assert led.relative_residual < 1e-6
    rows = dict(led.rows)
    assert rows["copper"] >= 0 and rows["thread friction"] >= -1e-12


@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(motors, trains, log_uniform(1, 50), log_uniform(0.02, 1.0), log_uniform(1, 300),
       st.floats(0.2, 0.8))
def test_exact_and_batch_routes_agree_with_the_solver(m, d, k_nut, k_p, k_i, share):
    """Three simulation routes of one clamping loop, for any valid data: the solver (LSODA with
    the stop as an event), the piecewise-exact route and the vectorised route stop at the same
    time and state. The target is a share of what 24 V can hold, so the run reaches it unless
    the voltage saturates; both routes must then agree on that too."""
    from nutrunner_lib.sim import batch, exact

    w_free = m.k_M * 24 / m.R / (m.b + m.k_M * m.k_E / m.R + d.d_j / d.n ** 2)
    ref = SmoothRamp(0.3 * w_free, 0.02)
    T_hold = d.n * m.k_M * 24 / m.R            # the steady clamping torque at 24 V
    T_target = max(share * T_hold, 1.5 * d.d_j * ref.final / d.n + 1e-3)
    loop = make_speed_loop(m, d, PIGains(k_p, k_i), ref, 24.0, k_nut=k_nut, T_target=T_target)
    solver = simulate_speed_loop(loop, 5.0, n_out=50)
    fast = exact.simulate_exact(loop, 5.0)
    assert fast.stop.reason == solver.stop.reason
    assert fast.stop.t == pytest.approx(solver.stop.t, rel=1e-6, abs=1e-9)
    scale = np.max(np.abs(solver.stop.x))
    assert np.max(np.abs(fast.stop.x - solver.stop.x)) <= 1e-5 * scale
    if fast.stop.reached and not fast.result.info["switches"] and solver.stop.t > 0.03:
        fam = batch.clamp_family(lambda kp, ki, kn: make_speed_loop(
            m, d, PIGains(kp, ki), ref, 24.0, k_nut=kn), d.n)
        b = batch.run_batch(fam, k_p, k_i, k_nut, batch.Strategy("torque", T_target=T_target),
                            t_max=5.0, coast=False)
        assert b.outcome[0] == "stopped"
        assert b.t_stop[0] == pytest.approx(fast.stop.t, rel=1e-8)
