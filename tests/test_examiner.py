"""The keys and helpers added with the examiner's pass (issue 16), against closed forms."""
import dataclasses
import json
import re

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import brentq

from nutrunner_lib.controllers import limits
from nutrunner_lib.controllers.pi import LinearRamp, SmoothRamp
from nutrunner_lib.display import answers
from nutrunner_lib.display.maths import Equations, equation, numeric_matrix, transfer_function
from nutrunner_lib.models import bolt as boltm
from nutrunner_lib.models import drivetrain as dtm
from nutrunner_lib.models import energy, symbolic
from nutrunner_lib.studies import results
from nutrunner_lib.studies import tightening as tg


@pytest.fixture(scope="module")
def data():
    return results.compute(studies=False)["results"]


def _speeds_modal(P, u=1.0):
    """The 1 V step of the rundown model by its modes, on the speeds' own 3-state system.

    States (twist, omega_1, omega_2): the angles enter the forces only through the twist, so
    this system has no zero eigenvalue and the step is ``y_ss + V e^(Λt) c``.
    """
    m, d = P.motor, P.drivetrain
    d_m = m.b + m.k_M * m.k_E / m.R
    A = np.array([[0.0, 1 / d.n, -1.0],
                  [-d.k_t / (d.n * d.J_1), -(d_m + d.d_t / d.n ** 2) / d.J_1,
                   d.d_t / (d.n * d.J_1)],
                  [d.k_t / d.J_2, d.d_t / (d.n * d.J_2), -(d.d_t + d.d_j) / d.J_2]])
    B = np.array([0.0, m.k_M / m.R / d.J_1, 0.0]) * u
    y_ss = -np.linalg.solve(A, B)
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, -y_ss)

    def y(t):
        return y_ss + (V @ (c * np.exp(lam * t))).real

    return y, y_ss


def test_nut_time_constant_against_the_modal_solution(P, data):
    y, y_ss = _speeds_modal(P)
    level = 1 - np.exp(-1)
    t_nut = brentq(lambda t: y(t)[2] - level * y_ss[2], 1e-5, 0.05, xtol=1e-12)
    t_motor = brentq(lambda t: y(t)[1] - level * y_ss[1], 1e-5, 0.05, xtol=1e-12)
    assert data["task06.tau_mech_nut"] == pytest.approx(t_nut, rel=1e-4)
    assert data["task06.tau_mech"] == pytest.approx(t_motor, rel=1e-4)
    # the nut is slower than the motor side: it starts at d_t/(d_t + d_j) of omega_1/n
    assert data["task06.tau_mech_nut"] > data["task06.tau_mech"]
    d = P.drivetrain
    # between the fast decay J_2/(d_t + d_j) and the twist's relaxation (d_t + d_j)/k_t
    y_early = y(np.sqrt(d.J_2 / d.k_t))
    assert y_early[2] / (y_early[1] / d.n) == pytest.approx(d.d_t / (d.d_t + d.d_j), rel=0.03)
    assert data["task06.tau_twist"] == pytest.approx((d.d_t + d.d_j) / d.k_t)


def test_a_stiff_transmission_brings_both_time_constants_to_the_rigid_one(P):
    stiff = dataclasses.replace(P, drivetrain=dataclasses.replace(P.drivetrain,
                                                                  k_t=1e4 * P.drivetrain.k_t))
    m, d = P.motor, P.drivetrain
    rigid = (d.J_1 + d.J_2 / d.n ** 2) / (m.b + m.k_M * m.k_E / m.R + d.d_j / d.n ** 2)
    assert tg.rundown_time_constant(stiff) == pytest.approx(rigid, rel=1e-2)
    assert tg.rundown_time_constant_nut(stiff) == pytest.approx(rigid, rel=1e-2)


def test_target_as_asked_against_the_friction_formula(P, data):
    asked = tg.target_as_asked(P)
    b = P.bolt
    F = P.design.task10.yield_fraction * b.R_p02 * b.A_s
    assert asked.stress == pytest.approx(P.design.task10.yield_fraction * b.R_p02, rel=1e-8)
    assert asked.angle == pytest.approx(boltm.angle_from_force(b, F), rel=1e-8)
    # the sensed torque at switch-off: thread friction and bolt, nut damping, nut inertia
    x = asked.run.stop.state
    xv = np.array([x[name] for name in dtm.STATES])
    A, _ = dtm.first_order_form(*dtm.mdk(P.motor, P.drivetrain, boltm.nut_stiffness(b)))
    alpha_nut = (A @ xv)[dtm.STATES.index(dtm.NUT_SPEED_STATE)]
    T = F * (boltm.lead(b) + b.mu * b.r_s) + P.drivetrain.d_j * x["omega_2"] \
        + P.drivetrain.J_2 * alpha_nut
    assert asked.T_target == pytest.approx(T, rel=1e-6)
    assert data["task10.T_target_as_asked"] == pytest.approx(asked.T_target, rel=1e-9)
    assert data["task10.angle_as_asked"] == pytest.approx(asked.angle, rel=1e-9)
    # found on the exact route; the solver route stops at that target at the same angle
    solver = tg.clamp_run(P, P.clamp_final_gains, mu=b.mu, T_target=asked.T_target)
    assert solver.stop.state[dtm.NUT_ANGLE_STATE] == pytest.approx(asked.angle, rel=1e-8)


def test_one_meaning_per_quantity(P, data):
    assert data["task12.E_cycle"] == pytest.approx(
        (1 + P.design.task12.other_phases_share) * data["task12.E_tightening"])
    assert data["task12.n_tightenings"] == np.floor(P.battery.energy / data["task12.E_cycle"])
    assert energy.cycle_energy(2.0, 1.0) == 4.0
    # the rebound after switch-off adds to the tool angle at switch-off
    assert data["task11.tool_angle_max"] > data["task11.tool_angle_switch_off"] > 0


def test_the_contract_lists_the_new_keys(data):
    for key in ("task06.tau_mech_nut", "task10.T_target_as_asked", "task10.angle_as_asked",
                "task11.tool_angle_switch_off", "task12.E_cycle"):
        assert key in data and key in results.UNITS


def test_linear_ramp_and_its_exact_route(P):
    ref = P.rundown_reference
    lin = LinearRamp(ref.final, ref.t_acc)
    t = np.array([-1.0, 0.0, ref.t_acc / 4, ref.t_acc, 2 * ref.t_acc])
    np.testing.assert_allclose(lin(t), [0, 0, ref.final / 4, ref.final, ref.final])
    np.testing.assert_allclose(lin.rate(t), [0, 0, ref.final / ref.t_acc, 0, 0])
    assert SmoothRamp(ref.final, ref.t_acc)(ref.t_acc) == pytest.approx(lin(ref.t_acc))
    a = tg.rundown_report(P, tg.rundown_run(P, reference=lin))
    b = tg.rundown_report(P, tg.rundown_run(P, reference=lin, method="exact"))
    assert a.max_tracking_error == pytest.approx(b.max_tracking_error, rel=1e-5)
    assert a.u_max == pytest.approx(b.u_max, rel=2e-3)     # the peak sits at the ramp's kink
    assert abs(a.ss_error) < limits.SPEED_RESOLUTION
    # the exosystem's matrix exponential reproduces the ramp itself
    aug = __import__("nutrunner_lib.sim.exact", fromlist=["augment"]).augment(
        tg.make_speed_loop(P.motor, P.drivetrain, P.rundown_gains, lin, P.U_max))
    y = sl.expm(aug.A["linear", 0] * ref.t_acc / 3) @ aug.y0
    assert aug.r[0] @ y == pytest.approx(lin(ref.t_acc / 3), rel=1e-12)


def test_newton_equals_lagrange():
    *_, lagrange = symbolic.drivetrain_lagrange()
    newton, _ = symbolic.drivetrain_newton()
    assert symbolic.newton_minus_lagrange(newton, lagrange) == [0, 0]
    newton6, _ = symbolic.hold_newton()
    assert symbolic.newton_minus_lagrange(newton6, symbolic.hold_lagrange_equations()) == \
        [0, 0, 0]
    _, k_rot = symbolic.bolt_torque_on_nut()
    k_ax, pitch = symbolic.BOLT
    assert symbolic.sp.simplify(k_rot - k_ax * (pitch / (2 * symbolic.sp.pi)) ** 2) == 0


def test_as_zero_and_the_key_table_zero():
    assert limits.as_zero(2e-13, limits.OVERSHOOT_TOL_PCT) == 0.0
    assert limits.as_zero(1.5, limits.OVERSHOOT_TOL_PCT) == 1.5


def test_answer_lines_and_records():
    assert answers.number(10367.0) == "10367"
    assert answers.number(0.0037511) == "0.003751"
    assert answers.number(113660.4) == "113700"
    assert answers.number(2.8183e9) == "2.818e+09"
    a = answers.Answers(6)
    a.add("Q1", "time constant", 0.0037511, "ms", "because", key="task06.tau_mech")
    a.add("Q2", "overshoot", 2e-13, "%", "none", zero_below=limits.OVERSHOOT_TOL_PCT)
    a.add("Q3", "switch-off", None, "s", "the drive stalls", missing="not reached")
    a.add("Q4", "frequencies", [10.865, 1659.1], "Hz")
    a.add("Q5", "angle", np.radians(5.0), "°")                    # SI in, degrees out
    lines = repr(a).splitlines()
    assert lines[5] == "Q5. angle: 5°"                             # but none before °
    assert lines[1] == "Q1. time constant: 3.751 ms — because [task06.tau_mech]"
    assert lines[2].startswith("Q2. overshoot: 0 % —")         # a space before %, as SI has it
    assert "not reached" in lines[3] and lines[4] == "Q4. frequencies: 10.87, 1659 Hz"
    bundle = a._repr_mimebundle_()
    nb = {"cells": [{"cell_type": "code", "outputs": [{"data": bundle}]}]}
    got = answers.collect(json.loads(json.dumps(nb)))
    assert got["task"] == 6 and [r["label"] for r in got["answers"]] == ["Q1", "Q2", "Q3", "Q4",
                                                                         "Q5"]
    assert got["answers"][0]["value_si"] == 0.0037511 and got["answers"][0]["scale"] == 1e3


def test_equations_render_as_latex():
    x = symbolic.sp.Symbol("x")
    eqs = Equations(equation("A", x ** 2), x + 1)
    assert eqs._repr_latex_().startswith("$") and "&=" in eqs._repr_latex_()
    assert "A" in repr(eqs)


def test_numeric_matrices_and_transfer_functions_print_as_mathematics(P):
    """A printed matrix or transfer function reads as mathematics at 4 significant digits
    (1.318·10⁴, not numpy's 1.31818e+04 or python-control's ``<TransferFunction …>``): its
    entries and its frequency response are the numeric model's to that precision."""
    from nutrunner_lib.models import motor

    A = motor.matrices(P.motor)[0]
    shown = numeric_matrix("A", A)
    entries = np.array(shown.rhs.tolist(), dtype=float)
    np.testing.assert_allclose(entries, A, rtol=5e-4)
    assert entries[1, 0] == float(f"{A[1, 0]:.4g}")
    latex = Equations(shown)._repr_latex_()
    assert "\\cdot 10^{4}" in latex and "e+" not in latex and "7250.0" not in latex
    assert numeric_matrix("B", [0.0, 2.5]).rhs.shape == (2, 1)       # a vector: a column
    with pytest.raises(ValueError, match="B = .*finite"):
        numeric_matrix("B", [0.0, np.nan])

    G = motor.transfer_function(P.motor)
    eq = transfer_function("G_omega", G)
    s = symbolic.sp.Symbol("s")
    for w in (1.0, 1e3, 1e5):
        value = complex(eq.rhs.subs(s, 1j * w))
        assert abs(value - complex(G(1j * w))) <= 2e-3 * abs(G(1j * w)), w
    assert "TransferFunction" not in repr(Equations(eq)) and "G_ω(s)" in repr(Equations(eq))


def test_the_answers_pages_write_an_expression_as_a_reader_does():
    """In the task pages (HTML) as on the front page: s**2 as s², * as ·, k_M with a subscript;
    the text form keeps sympy's, for nbval and plain readers."""
    a = answers.Answers(1)
    a.add("Q4", "transfer function", "Ω(s)/U(s) = k_M/(J*L*s**2 + R*b)", key="task01.x")
    page = a._repr_html_()
    assert "k<sub>M</sub>/(J·L·s² + R·b)" in page and "**" not in page
    assert "<code>task01.x</code>" in page                          # the key is left as it is
    assert "k_M/(J*L*s**2 + R*b)" in repr(a)


def test_the_front_tables_write_subscripts_in_descriptions_and_questions(P):
    """The front page's descriptions and questions read as the symbols beside them do:
    "stall current at task 2's step u_0" with 0 as a subscript, a question's k_p too."""
    from nutrunner_lib.workbook import report

    keys = report._key_results_html(results.compute(P, drivetrain=False), {}, extras=False)
    row = re.search(r"<tr data-key='task02.i_stall'><td>(.*?)</td>", keys).group(1)
    assert row == "stall current at task 2's step u<sub>0</sub>"
    params = report._parameter_html(P)
    row = re.search(r"<tr[^>]*data-key='gear.C_gr'><td>(.*?)</td>", params).group(1)
    assert "r<sub>g</sub>/r<sub>gr</sub>" in row and "_" not in row
    found = [{"task": 9, "title": "Task 9", "answers": [
        {"label": "Q4", "question": "PI gains: k_p", "shown": "0.1 V·s/rad"}]}]
    assert "PI gains: k<sub>p</sub>" in report._answers_html(found, {})


@pytest.mark.parametrize("k_p, k_i", [(2.0, 1e4), (0.02, 5.0), (0.001, 1e4)],
                         ids=["slider tops", "slow PI", "integral only, nearly"])
def test_target_as_asked_on_the_exact_route_is_the_solvers_at_the_sliders_ends(P, k_p, k_i):
    """The secant steps run on the exact route; at gains from the ends of task 11's sliders
    the solver route's run to the target found stops at the same nut angle (1e-8)."""
    from nutrunner_lib.controllers.pi import PIGains

    gains = PIGains(k_p, k_i)
    asked = tg.target_as_asked(P, gains=gains)
    solver = tg.clamp_run(P, gains, mu=P.bolt.mu, T_target=asked.T_target)
    assert solver.stop.reached
    assert solver.stop.state[dtm.NUT_ANGLE_STATE] == pytest.approx(asked.angle, rel=1e-8)
