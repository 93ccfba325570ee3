"""The key-results interface: keys of the contract, values from the library, the CLI."""
import json
import subprocess
import sys

import numpy as np
import pytest

from nutrunner_lib.models import motor
from nutrunner_lib.studies import pd_loop, results

CONTRACT_PARAMETERS = ["motor.U_N", "motor.R", "motor.L", "motor.k_M", "motor.k_E", "motor.J",
                       "motor.b", "motor.I_max", "gear.n_stage", "gear.n_total", "battery.V",
                       "battery.Q", "drivetrain.J_1", "drivetrain.J_2", "drivetrain.k_t",
                       "drivetrain.d_t", "drivetrain.d_j", "bolt.k_axial", "bolt.pitch",
                       "bolt.mu", "bolt.r_s", "bolt.A_s", "bolt.R_p02", "operator.m",
                       "operator.k", "operator.d", "operator.r", "tool.J_T"]
CONTRACT_RESULTS = ["task02.i_stall", "task02.T_stall", "task02.omega_no_load", "task02.tau_m",
                    "task03.k_p", "task03.k_d", "task03.overshoot_pct", "task03.u_max",
                    "task03.i_max", "task04.poles", "task04.reduced_pole",
                    "task06.omega_motor_1V", "task06.omega_nut_1V", "task06.tau_mech",
                    "task06.f_osc", "task07.k_p", "task07.k_i", "task07.overshoot_pct",
                    "task07.ss_error", "task07.u_max", "task08.k_rot", "task08.T_nut_24V",
                    "task08.angle_nut_24V", "task09.T_target", "task09.omega_ref",
                    "task09.p.k_p", "task09.p.t_stop", "task09.p.angle_stop", "task09.pi.k_p",
                    "task09.pi.k_i", "task09.pi.t_stop", "task09.pi.angle_stop",
                    "task10.F_no_friction", "task10.stress_no_friction", "task10.F_friction",
                    "task10.stress_friction", "task10.T_target_reduced", "task10.angle_reduced",
                    "task10.twist_load", "task10.twist_motor", "task11.k_p", "task11.k_i",
                    "task11.T_target", "task11.tool_angle_max", "task11.twist_load",
                    "task12.E_tightening", "task12.n_tightenings"]


@pytest.fixture(scope="module")
def cli():
    """``results --json`` and ``results``, started at once (they run while ``data`` computes)."""
    procs = [subprocess.Popen([sys.executable, "-m", "nutrunner_lib", "results", *extra],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for extra in (["--json"], [])]
    yield procs
    for proc in procs:
        proc.kill()
        proc.communicate()


@pytest.fixture(scope="module")
def data(cli):
    return results.compute()


def test_contract_keys_present_and_plain_numbers(data):
    assert set(CONTRACT_PARAMETERS) <= set(data["parameters"])
    assert set(CONTRACT_RESULTS) <= set(data["results"])
    for section in data.values():
        for key, value in section.items():
            values = value if isinstance(value, list) else [value]
            assert all(isinstance(v, float | int) and np.isfinite(v) for v in values), key


def test_values_follow_the_models(data, P):
    r = data["results"]
    assert r["task02.T_stall"] == pytest.approx(P.motor.k_M * r["task02.i_stall"])
    assert r["task02.omega_no_load"] == pytest.approx(motor.steady_state(P.motor, 24.0)[1])
    # the simulated time constant: within the fast electrical pole's delay of the closed form
    tau = motor.mechanical_time_constant(P.motor)
    assert tau < r["task02.tau_m"] < tau + 2 * P.motor.L / P.motor.R
    assert r["task02.tau_m"] == pytest.approx(P.ratings.tau_m, rel=0.02)
    assert r["task02.alpha_max"] == pytest.approx(P.ratings.alpha_max, rel=0.07)
    assert r["task02.alpha_max"] < P.ratings.M_H / P.motor.J     # the current needs time to rise
    assert r["task04.reduced_pole"] == pytest.approx(-1 / tau)
    assert sorted(r["task04.poles"]) == pytest.approx(sorted(motor.poles(P.motor).real))
    assert data["parameters"]["battery.Q"] == pytest.approx(2.6)
    assert data["parameters"]["gear.n_total"] == data["parameters"]["gear.n_stage"] ** 2
    rep = pd_loop.evaluate_pd(P.motor, P.pd_gains, 12.0, 24.0, P.I_max)
    assert r["task03.i_max"] == pytest.approx(rep.i_max)


def test_cli_json_and_table(cli, data):
    (out, err_json), (table, err_table) = (p.communicate(timeout=600) for p in cli)
    assert [p.returncode for p in cli] == [0, 0], err_json + err_table
    parsed = json.loads(out)
    assert parsed == json.loads(results.as_json(data))        # the library's numbers, exactly
    assert parsed["results"]["task03.overshoot_pct"] == 0
    assert "task02.omega_no_load" in table and "rad/s" in table


def test_cli_rejects_unknown_command():
    proc = subprocess.run([sys.executable, "-m", "nutrunner_lib", "frobnicate"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "invalid choice" in proc.stderr


def test_part2_values_follow_closed_forms(data, P):
    r, p = data["results"], data["parameters"]
    assert r["task06.omega_motor_1V"] == pytest.approx(P.drivetrain.n * r["task06.omega_nut_1V"])
    assert r["task08.T_nut_24V"] == pytest.approx(81 * P.motor.k_M * 24 / P.motor.R)
    assert r["task08.angle_nut_24V"] == pytest.approx(r["task08.T_nut_24V"] / r["task08.k_rot"])
    assert r["task10.twist_motor"] == pytest.approx(81 * r["task10.twist_load"])
    assert r["task10.stress_friction"] == pytest.approx(r["task10.F_friction"] / p["bolt.A_s"])
    assert r["task10.stress_no_friction"] > p["bolt.R_p02"] > r["task10.stress_reduced"]
    assert r["task09.pi.t_stop"] < r["task09.p.t_stop"]
    assert r["task06.f_osc"] == [] and len(r["task06.f_damped_pairs"]) == 1


def test_study_keys_follow_the_strategy_runs(data, P):
    """Task 13's keys are the strategies' Monte Carlo, the classic ordering included; the tables
    of tasks 2-12 leave them out (they cost seconds)."""
    r = data["results"]
    assert r["task13.F_cov_angle_pct"] < r["task13.F_cov_torque_pct"] / 2
    assert r["task13.below_F_min_gradient_pct"] <= r["task13.below_F_min_torque_pct"]
    assert r["task13.F_mean_gradient"] > r["task13.F_mean_torque"]
    assert all(not k.startswith("task13") for k in results.compute(P, studies=False)["results"])


def test_the_gear_ratio_keys_use_the_supply_not_task_2s_step(P):
    # task 2's step verifies the model; a student may verify it at 12 V. Task 5 (its notebook
    # and its keys) sizes the ratio for the motor's free speed at the nominal voltage.
    from nutrunner_lib.params import variant

    half = variant(P, {"task02.u_step": P.ratings.U_N / 2})
    at_24 = results.compute(P, studies=False, drivetrain=False)["results"]
    at_12 = results.compute(half, studies=False, drivetrain=False)["results"]
    for key in ("task05.n_total_for_torque", "task05.n_total_for_speed", "task05.T_capacity",
                "task05.n_free_nut"):
        assert at_12[key] == at_24[key], key
    w_free = motor.steady_state(P.motor, P.ratings.U_N)[1]      # what the notebook computes
    assert at_12["task05.n_total_for_speed"] == pytest.approx(w_free / P.tool.n_free, rel=1e-12)
    assert at_12["task05.n_free_nut"] == pytest.approx(w_free / P.gear.n_total, rel=1e-12)
    # the step's own results do follow the step (a linear model: half the voltage, half)
    assert at_12["task02.omega_no_load"] == pytest.approx(at_24["task02.omega_no_load"] / 2,
                                                           rel=1e-12)
