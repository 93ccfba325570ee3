"""Drive train and bolt: independent derivations, closed forms, structure checks."""
import dataclasses
import math

import numpy as np
import pytest

from nutrunner_lib import ParameterError
from nutrunner_lib.models import bolt as boltm
from nutrunner_lib.models import drivetrain as dt
from nutrunner_lib.models import symbolic
from nutrunner_lib.models.gearbox import StageGeometry, planetary_stage_inertia
from nutrunner_lib.sim.solver import SOLVER, simulate_lti, simulate_ode, time_grid


@pytest.mark.parametrize("n", [3.0, 4.0, 6.5, 9.0])
def test_roos_formula_equals_kinetic_energy_of_solid_discs(n):
    """Ring fixed, sun in, carrier out, three planets, solid discs, carrier disc out to the
    planet centres: the kinetic energy referred to the sun gives Roos' formula exactly."""
    g = StageGeometry(rho=7850, r_g=0.016, C_gr=1.25, b=0.006, b_c=0.004)
    R = g.r_g / g.C_gr
    r_sun = R / (n - 1)                 # n = 1 + R/r_sun
    r_p = (R - r_sun) / 2
    r_c = r_sun + r_p
    disc = lambda r, width: g.rho * math.pi * width * r ** 4 / 2     # noqa: E731
    m_p = g.rho * math.pi * g.b * r_p ** 2
    w_c = 1 / n                          # carrier speed per unit sun speed
    w_p = w_c * r_c / r_p                # planet spin, rolling on the fixed ring
    J = disc(r_sun, g.b) + 3 * (m_p * (w_c * r_c) ** 2 + disc(r_p, g.b) * w_p ** 2) \
        + disc(r_c, g.b_c) * w_c ** 2
    assert planetary_stage_inertia(g, n) == pytest.approx(J, rel=1e-12)


def test_inertia_budget(P):
    parts = dt.inertia_budget(P.motor.J, P.stage, P.gear.n_stage, P.output)
    J1, J2 = dt.total_inertias(parts)
    assert (J1, J2) == (P.drivetrain.J_1, P.drivetrain.J_2)
    stage = [p for p in parts if p.name.startswith("planetary")]
    assert stage[1].referred == pytest.approx(stage[0].referred / P.gear.n_stage ** 2)
    shaft = next(p for p in parts if p.name == "output shafts")
    m = 7850 * math.pi * 0.014 ** 2 / 4 * 0.18            # solid cylinder: m r^2 / 2
    assert shaft.own == pytest.approx(m * 0.007 ** 2 / 2, rel=1e-12)
    assert J1 > P.motor.J


def test_mdk_structure_and_lagrange(P):
    for k_nut in (0.0, 3.0, 12.0):
        M, D, K, B = dt.mdk(P.motor, P.drivetrain, k_nut)
        checks = dt.check_mdk(M, D, K)
        assert all(checks.values()), checks
        Ms, Ds, Ks, Bs, _ = symbolic.drivetrain_lagrange()
        for sym, num in zip((Ms, Ds, Ks, Bs), (M, D, K, B), strict=True):
            np.testing.assert_allclose(symbolic.drivetrain_numeric(sym, P.motor, P.drivetrain,
                                                                   k_nut), num, rtol=1e-12)
    # rundown: K is singular (free rigid-body rotation), clamping: definite
    assert abs(np.linalg.det(dt.mdk(P.motor, P.drivetrain, 0.0)[2])) < 1e-9
    assert np.linalg.eigvalsh(dt.mdk(P.motor, P.drivetrain, 3.0)[2]).min() > 0


def test_check_mdk_detects_a_wrong_sign(P):
    M, D, K, B = dt.mdk(P.motor, P.drivetrain)
    K_bad = K.copy()
    K_bad[0, 1] = -K_bad[0, 1]
    checks = dt.check_mdk(M, D, K_bad)
    assert not checks["K symmetric"] and not checks["K off-diagonal <= 0"]


def test_steady_speeds_closed_form_and_simulation(P):
    w1, w2 = dt.steady_speeds(P.motor, P.drivetrain, 1.0)
    res = simulate_lti(dt.state_space(P.motor, P.drivetrain), time_grid(0.1, 2001), 1.0)
    assert res["omega_1"][-1] == pytest.approx(w1, rel=1e-9)
    assert res["omega_2"][-1] == pytest.approx(w2, rel=1e-9)
    assert w1 == pytest.approx(P.drivetrain.n * w2)


def test_published_rundown_speeds_are_reproduced(P):
    """The published student report (same motor, b = 0, n = 81) gives 19.56 and 0.2415 rad/s."""
    m0 = dataclasses.replace(P.motor, b=0.0)
    w1, w2 = dt.steady_speeds(m0, P.drivetrain, 1.0)
    assert w1 == pytest.approx(19.56, abs=0.01) and w2 == pytest.approx(0.2415, abs=0.0005)


def test_state_space_equals_ode(P):
    m, d = P.motor, P.drivetrain
    A, B = dt.first_order_form(*dt.mdk(m, d))
    t = time_grid(0.02, 401)
    ode = simulate_ode(lambda tt, x, u, p: A @ x + B[:, 0] * u, np.zeros(4), t, 1.0, None,
                       dt.STATES, settings=dataclasses.replace(
                           SOLVER,
                           method="Radau"))
    ss = simulate_lti(dt.state_space(m, d), t, 1.0)
    np.testing.assert_allclose(ode["omega_1"], ss["omega_1"], atol=1e-6 * ss["omega_1"].max())


def test_static_twist_is_torque_over_stiffness(P):
    assert dt.static_twist(P.drivetrain, 25.0) == pytest.approx(25.0 / 739.0)
    # in the clamped steady state the sensed torque equals k_t times the twist
    sys = dt.state_space(P.motor, P.drivetrain, k_nut=3.0)
    y = np.ravel(sys.dcgain()) * 2.0
    names = list(sys.output_labels)
    assert y[names.index("T_sensed")] == pytest.approx(739.0 * y[names.index("twist")])
    assert y[names.index("T_sensed")] == pytest.approx(3.0 * y[names.index("phi_2")])


def test_modes_and_torsion_frequency(P):
    md = dt.modes(dt.state_space(P.motor, P.drivetrain).A)
    assert abs(md.eigenvalues[0]) < 1e-6                     # free rotation: one zero eigenvalue
    assert np.all(md.eigenvalues.real <= 1e-9)
    # without damping the torsional mode oscillates at the closed-form frequency
    light = dataclasses.replace(P.drivetrain, d_t=0.0, d_j=0.0)
    m0 = dataclasses.replace(P.motor, R=1e9)                 # open winding: no electrical damping
    md0 = dt.modes(dt.state_space(m0, light).A)
    assert md0.frequencies_hz[-1] == pytest.approx(dt.undamped_torsion_frequency(light), rel=1e-6)


def test_bolt_closed_forms(P):
    b = P.bolt
    k_ax = 210e9 * 36.6e-6 / 0.1
    assert boltm.axial_stiffness(b) == pytest.approx(k_ax)
    assert boltm.rotational_stiffness(b) == pytest.approx(k_ax * (1.25e-3 / (2 * math.pi)) ** 2)
    assert boltm.rotational_stiffness(b) == pytest.approx(3.04, abs=0.01)   # published figure
    T = 20.0
    F = boltm.force_from_torque(b, T)
    assert F == pytest.approx(T / (1.25e-3 / (2 * math.pi) + b.mu * 4e-3))
    assert boltm.torque_from_force(b, F) == pytest.approx(T)
    assert boltm.force_from_angle(b, boltm.angle_from_force(b, F)) == pytest.approx(F)
    # work done by the torque on the angle = elastic energy + friction work (energy balance)
    phi = boltm.angle_from_force(b, F)
    work = boltm.nut_stiffness(b) * phi ** 2 / 2
    elastic = F ** 2 / (2 * k_ax)
    friction = b.mu * b.r_s * boltm.axial_stiffness(b) * boltm.lead(b) * phi ** 2 / 2
    assert work == pytest.approx(elastic + friction, rel=1e-12)


def test_bolt_bad_input(P):
    with pytest.raises(ValueError, match="mu = 1.5"):
        dataclasses.replace(P.bolt, mu=1.5)
    with pytest.raises(ParameterError, match="BoltParams: pitch = -0.001"):
        dataclasses.replace(P.bolt, pitch=-1e-3)
    with pytest.raises(ParameterError, match="k_nut = -1.0"):
        dt.mdk(P.motor, P.drivetrain, -1.0)


def test_equivalent_stress_closed_form(P):
    b = P.bolt
    F = 10e3
    d_s = math.sqrt(4 * b.A_s / math.pi)
    M = F * (b.pitch / (2 * math.pi) + b.mu * b.r_s)
    sigma, tau = F / b.A_s, 16 * M / (math.pi * d_s ** 3)
    assert boltm.equivalent_stress(b, F) == pytest.approx(math.sqrt(sigma ** 2 + 3 * tau ** 2))
    F_eq = boltm.force_for_equivalent_stress(b, 500e6)
    assert boltm.equivalent_stress(b, F_eq) == pytest.approx(500e6)
    assert d_s == pytest.approx((7.188e-3 + 6.466e-3) / 2, rel=0.001)  # (d2 + d3)/2


def test_symbolic_state_space_matches(P):
    A, B, C = symbolic.drivetrain_state_space()
    ss = dt.state_space(P.motor, P.drivetrain, 3.0)
    np.testing.assert_allclose(symbolic.drivetrain_numeric(A, P.motor, P.drivetrain, 3.0), ss.A,
                               rtol=1e-12)
    np.testing.assert_allclose(symbolic.drivetrain_numeric(B, P.motor, P.drivetrain, 3.0), ss.B,
                               rtol=1e-12)
    np.testing.assert_allclose(symbolic.drivetrain_numeric(C, P.motor, P.drivetrain),
                               dt.output_matrices(P.motor, P.drivetrain)[0][4:6], rtol=1e-12)


def test_oscillation_list_uses_the_resonance_bound(P):
    md = dt.modes(dt.state_space(P.motor, P.drivetrain).A)
    assert md.frequencies_hz and md.oscillation_hz == []      # one pair, but damped beyond 0.707
    light = dataclasses.replace(P.drivetrain, d_t=0.01, d_j=0.01)
    assert len(dt.modes(dt.state_space(P.motor, light).A).oscillation_hz) == 1
