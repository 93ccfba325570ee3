"""Gear-ratio selection, step metrics against analytic responses, block-diagram wiring."""
import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

from nutrunner_lib import ParameterError
from nutrunner_lib.display.diagrams import draw
from nutrunner_lib.models import gearbox, motor
from nutrunner_lib.models.blockdiagram import BlockDiagram, gain, integrator, summer
from nutrunner_lib.sim.metrics import step_metrics


def test_gear_selection_criterion(P):
    _, w0 = motor.steady_state(P.motor, P.ratings.U_N)
    sel = gearbox.select_stage_ratio(P.tool, P.ratings.M_H, w0, P.gear.n_stage_max)
    assert sel.n_total_for_torque == pytest.approx(50 / 0.718)
    assert sel.n_total_for_speed == pytest.approx(w0 / (375 * 2 * math.pi / 60))
    assert not sel.both_met                       # the motor cannot meet both specifications
    assert sel.n_stage ** 2 * P.ratings.M_H >= P.tool.T_max
    assert (sel.n_stage - 1) ** 2 * P.ratings.M_H < P.tool.T_max
    assert P.gear.n_stage == sel.n_stage          # data/ holds what the criterion picks
    assert P.gear.n_total == sel.n_stage ** 2


def test_gear_selection_refuses_impractical_stage(P):
    with pytest.raises(ValueError, match="above the practical limit"):
        gearbox.select_stage_ratio(P.tool, 0.1, 500.0, 10)


def test_capacity_and_free_speed_vectorised():
    n = np.array([10.0, 20.0])
    np.testing.assert_allclose(gearbox.torque_capacity(n, 0.5), [5.0, 10.0])
    np.testing.assert_allclose(gearbox.free_speed(n, 500.0), [50.0, 25.0])
    with pytest.raises(ParameterError, match="motor_torque = -0.5"):
        gearbox.torque_capacity(n, -0.5)


def test_step_metrics_first_order():
    tau = 2e-3
    t = np.linspace(0, 20 * tau, 200001)
    m = step_metrics(t, 3.0 * (1 - np.exp(-t / tau)), reference=4.0)
    assert m.overshoot_pct == 0
    assert m.rise_time == pytest.approx(tau * math.log(9), rel=1e-4)
    assert m.settling_time == pytest.approx(-tau * math.log(0.02), rel=1e-3)
    assert m.ss_error == pytest.approx(1.0, rel=1e-6)


def test_step_metrics_second_order_overshoot():
    zeta, wn = 0.3, 100.0
    t = np.linspace(0, 1.0, 100001)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                      * np.sin(wd * t))
    m = step_metrics(t, y, final=1.0)
    assert m.overshoot_pct == pytest.approx(
        100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-4)


def test_step_metrics_bad_input():
    with pytest.raises(ParameterError, match="NaN"):
        step_metrics([0, 1], [0, float("nan")])


def test_diagram_wiring_errors():
    with pytest.raises(ParameterError, match=r"block 'g' reads \['x'\], which no block writes"):
        BlockDiagram("d", (gain("g", "x", "y", 1.0),), ("u",), ("y",))
    with pytest.raises(ParameterError, match="duplicate block names"):
        BlockDiagram("d", (gain("g", "u", "y", 1.0), gain("g", "u", "z", 1.0)), ("u",), ("y",))
    with pytest.raises(ParameterError, match="written by more than one block"):
        BlockDiagram("d", (gain("g", "u", "y", 1.0), gain("h", "u", "y", 1.0)), ("u",), ("y",))


def test_diagram_is_wired_by_name():
    # y' = -a y + u, built from a sum, a gain and an integrator: pole at -a
    d = BlockDiagram("first order", (summer("s", ["u", "-f"], "e"), integrator("int", "e", "y"),
                                     gain("a", "y", "f", 5.0)), ("u",), ("y",))
    np.testing.assert_allclose(np.linalg.eigvals(d.system().A), [-5.0])
    d2 = d.replace_blocks(a=7.0)
    np.testing.assert_allclose(np.linalg.eigvals(d2.system().A), [-7.0])


def test_picture_has_one_arrow_per_connection(P):
    d = motor.block_diagram(P.motor)
    ax = draw(d)
    arrows = [a for a in ax.texts if getattr(a, "arrow_patch", None) is not None]
    connections = sum(len(b.inputs) for b in d.blocks)
    outputs_drawn = 1     # omega leaves the diagram on the right; i and alpha are tapped inside
    assert len(arrows) == connections + outputs_drawn
    plt.close(ax.figure)
