"""Task 11-12: the held tool (6th order) and the energy ledger."""
import dataclasses

import numpy as np
import pytest

from nutrunner_lib.models import bolt as boltm
from nutrunner_lib.models import drivetrain as dt
from nutrunner_lib.models import energy, human, symbolic
from nutrunner_lib.sim.solver import simulate_lti, time_grid
from nutrunner_lib.studies import tightening


@pytest.fixture(scope="module")
def held(P):
    return tightening.held_clamp_run(P, energy=True, n_out=20001)


def test_tool_inertia_from_mass_centres(P):
    J_T = 1.74 * 0.230 ** 2 + P.si("battery.mass") * 0.498 ** 2
    assert P.hold.J_T == pytest.approx(J_T)
    assert P.hold.J == pytest.approx(J_T + 2.31 * 0.3 ** 2)
    assert P.hold.k == pytest.approx(2314.84 * 0.09) and P.hold.d == pytest.approx(103.45 * 0.09)


def test_six_reduces_exactly_to_four_with_the_tool_fixed(P):
    for k_nut in (0.0, 12.2):
        six = human.tool_fixed_reduction(*human.mdk(P.motor, P.drivetrain, P.hold, k_nut))
        four = dt.mdk(P.motor, P.drivetrain, k_nut)
        for a, b in zip(six, four, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-14)


def test_a_very_stiff_operator_approaches_the_fixed_tool(P):
    stiff = dataclasses.replace(P.hold, k=P.hold.k * 1e6)
    t = time_grid(0.05, 501)
    six = simulate_lti(human.state_space(P.motor, P.drivetrain, stiff, 12.0), t, 1.0)
    four = simulate_lti(dt.state_space(P.motor, P.drivetrain, 12.0), t, 1.0)
    np.testing.assert_allclose(six["omega_n"], four["omega_2"], atol=1e-4 * four["omega_2"].max())
    assert np.max(np.abs(six["theta"])) < 1e-6


def test_lagrange_and_structure(P):
    num = human.mdk(P.motor, P.drivetrain, P.hold, 12.0)
    for sym, n in zip(symbolic.hold_lagrange(), num, strict=True):
        np.testing.assert_allclose(symbolic.hold_numeric(sym, P.motor, P.drivetrain, P.hold,
                                                         12.0), n, rtol=1e-12)
    checks = dt.check_mdk(*num[:3], coupling_signs=human.coupling_signs(P.drivetrain))
    assert all(checks.values()), checks
    # the plain chain rule (all couplings <= 0) must fail: tool and motor wind the same way
    assert not dt.check_mdk(*num[:3])["K off-diagonal <= 0"]


def test_motor_acts_and_sensor_measures_relative(P, held):
    M, D, K, B = human.mdk(P.motor, P.drivetrain, P.hold)
    assert B[0, 0] == 0 and B[2, 0] == 0 and B[1, 0] > 0         # torque on phi_m only
    C, _ = human.output_matrices(P.motor, P.drivetrain)
    assert held.loop.speed_index == human.STATES.index("omega_m")
    # the nut turns at omega_m/n plus the tool's rotation, minus the twist rate
    twist_rate = np.gradient(held["twist"], held.result.time)
    recon = held["omega_m"] / P.drivetrain.n + held["omega_theta"] - twist_rate
    np.testing.assert_allclose(recon[5:-5], held["omega_n"][5:-5], atol=2e-3)
    # the reaction turns the tool against the nut
    assert held.stop.x[0] < 0


def test_ledger_closes(P, held):
    led = held.ledger()
    assert led.relative_residual < 1e-6
    fixed = tightening.final_clamp_run(P, energy=True).ledger()
    assert fixed.relative_residual < 1e-6
    # each row reads as words: the k_E/k_M rounding row is named, not its state "kE kM mismatch"
    names = [name for name, _ in led.rows]
    assert "k_E ≠ k_M (the sheet's rounding)" in names and not any("kE" in n for n in names)


def test_the_balance_holds_along_the_run_not_only_at_its_end(P, held):
    """The ledger's rows at every sample: at the stop they are the ledger's; their sum meets
    the input at each sample (the solver keeps the balance all along); the bolt's stored energy
    follows its force at each sample."""
    E_in, rows = held.energy_over_time()
    led = held.ledger()
    assert list(rows) == [name for name, _ in led.rows]
    assert held.result.time[-1] == pytest.approx(held.stop.t)
    for name, value in led.rows:
        assert rows[name][-1] == pytest.approx(value, rel=1e-9, abs=1e-12)
    gap = E_in - sum(rows.values())
    assert np.max(np.abs(gap)) / E_in[-1] < 1e-6
    assert E_in[0] == 0.0 and np.all(np.diff(E_in) > -1e-12 * E_in[-1])
    b = P.bolt
    for k in (len(E_in) // 3, 2 * len(E_in) // 3):
        F = boltm.force_from_angle(b, held["phi_n"][k])
        assert rows["elastic, bolt"][k] == pytest.approx(F ** 2 / (2 * boltm.axial_stiffness(b)),
                                                         rel=1e-9, abs=1e-12)
    with pytest.raises(ValueError, match="energy_over_time: the run was made without"):
        tightening.final_clamp_run(P).energy_over_time()


def test_energy_against_independent_figures(P, held):
    led = held.ledger()
    rows = dict(led.rows)
    b = P.bolt
    F = boltm.force_from_angle(b, held.stop.x[2])
    assert rows["elastic, bolt"] == pytest.approx(F ** 2 / (2 * boltm.axial_stiffness(b)))
    assert led.E_el > rows["elastic, bolt"]
    # electrical energy by integrating the output signals u*i afterwards (dense sampling)
    p = held["u"] * held["i"]
    E_trapz = float(np.sum((p[1:] + p[:-1]) / 2 * np.diff(held.result.time)))
    assert E_trapz == pytest.approx(led.E_el, rel=1e-4)


def test_tightenings_per_charge_closed_form(P, held):
    E = held.ledger().E_el
    n = energy.tightenings_per_charge(P.battery, E, 1.0)
    assert n == pytest.approx(30 * 2.6 * 3600 / (2 * E))
    with pytest.raises(Exception, match="E_clamp = -1.0"):
        energy.tightenings_per_charge(P.battery, -1.0)


def test_ledger_needs_an_energy_model(P):
    with pytest.raises(ValueError, match="without an energy model"):
        tightening.final_clamp_run(P).ledger()


def test_rebound_returns_the_tool(P, held):
    rb = tightening.rebound(P, held, t_end=2.0)
    assert rb["theta"][0] == pytest.approx(held.stop.x[0])
    assert abs(rb["theta"][-1]) < 0.05 * abs(rb["theta"][0])
