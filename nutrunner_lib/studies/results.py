"""The key-results table: every headline number, computed from ``data/`` by the library.

``python -m nutrunner_lib results [--json]`` prints it; the keys follow
``shared/results-contract.md``. A task that is not implemented yet has no keys here.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from ..controllers import limits
from ..models import bolt as boltm
from ..models import drivetrain, energy, gearbox, motor
from ..params import Parameters, load
from ..sim.metrics import time_to_fraction
from ..sim.solver import simulate_lti, time_grid
from . import pd_loop, strategies, tightening

__all__ = ["task02_step", "compute", "as_json", "as_table", "unreached", "UNITS", "TASK",
           "TINY", "TOLERANCE"]

#: Unit of every key (SI, as the contract lists).
UNITS = {
    "motor.U_N": "V", "motor.R": "Ω", "motor.L": "H", "motor.k_M": "N·m/A",
    "motor.k_E": "V·s/rad", "motor.J": "kg·m²", "motor.b": "N·m·s/rad", "motor.I_max": "A",
    "gear.n_stage": "-", "gear.n_total": "-", "battery.V": "V", "battery.Q": "Ah",
    "task02.i_stall": "A", "task02.T_stall": "N·m", "task02.omega_no_load": "rad/s",
    "task02.tau_m": "s", "task02.alpha_max": "rad/s²",
    "task03.k_p": "V·s/rad", "task03.k_d": "V·s²/rad", "task03.overshoot_pct": "%",
    "task03.u_max": "V", "task03.i_max": "A", "task03.rise_time": "s",
    "task03.settling_time": "s", "task03.ss_error": "rad/s",
    "task04.poles": "1/s", "task04.reduced_pole": "1/s",
    "task05.n_total_for_torque": "-", "task05.n_total_for_speed": "-",
    "task05.T_capacity": "N·m", "task05.n_free_nut": "rad/s",
    "drivetrain.J_1": "kg·m²", "drivetrain.J_2": "kg·m²", "drivetrain.k_t": "N·m/rad",
    "drivetrain.d_t": "N·m·s/rad", "drivetrain.d_j": "N·m·s/rad", "bolt.k_axial": "N/m",
    "bolt.pitch": "m", "bolt.mu": "-", "bolt.r_s": "m", "bolt.A_s": "m²", "bolt.R_p02": "Pa",
    "task06.omega_motor_1V": "rad/s", "task06.omega_nut_1V": "rad/s", "task06.tau_mech": "s",
    "task06.tau_mech_nut": "s", "task06.tau_twist": "s",
    "task06.f_osc": "Hz", "task06.f_torsion_undamped": "Hz",
    "task07.k_p": "V·s/rad", "task07.k_i": "V/rad", "task07.overshoot_pct": "%",
    "task07.ss_error": "rad/s", "task07.u_max": "V",
    "task08.k_rot": "N·m/rad", "task08.T_nut_24V": "N·m", "task08.angle_nut_24V": "rad",
    "task09.T_target": "N·m", "task09.omega_ref": "rad/s", "task09.p.k_p": "V·s/rad",
    "task09.p.t_stop": "s", "task09.p.angle_stop": "rad", "task09.pi.k_p": "V·s/rad",
    "task09.pi.k_i": "V/rad", "task09.pi.t_stop": "s", "task09.pi.angle_stop": "rad",
    "task10.F_no_friction": "N", "task10.stress_no_friction": "Pa", "task10.F_friction": "N",
    "task10.stress_friction": "Pa", "task10.T_target_reduced": "N·m",
    "task10.angle_reduced": "rad", "task10.twist_load": "rad", "task10.twist_motor": "rad",
    "task10.stress_reduced": "Pa", "task10.equivalent_stress_reduced": "Pa",
    "task10.overrun_angle": "rad", "task06.f_damped_pairs": "Hz",
    "task10.T_target_as_asked": "N·m", "task10.angle_as_asked": "rad",
    "task10.stress_as_asked": "Pa",
    "operator.m": "kg", "operator.k": "N/m", "operator.d": "N·s/m", "operator.r": "m",
    "tool.J_T": "kg·m²", "task11.k_p": "V·s/rad", "task11.k_i": "V/rad", "task11.T_target": "N·m",
    "task11.tool_angle_max": "rad", "task11.twist_load": "rad",
    "task11.tool_angle_switch_off": "rad",
    "task11.twist_load_tool_fixed": "rad", "task11.t_stop": "s", "task12.E_tightening": "J",
    "task12.n_tightenings": "-", "task12.ledger_residual_rel": "-", "task12.E_cycle": "J",
    "task13.F_mean_torque": "N", "task13.F_mean_angle": "N", "task13.F_mean_gradient": "N",
    "task13.F_cov_torque_pct": "%", "task13.F_cov_angle_pct": "%",
    "task13.F_cov_gradient_pct": "%", "task13.below_F_min_torque_pct": "%",
    "task13.below_F_min_angle_pct": "%", "task13.below_F_min_gradient_pct": "%",
    "task09.p.reached": "-", "task09.pi.reached": "-", "task10.friction.reached": "-",
    "task10.reduced.reached": "-", "task11.reached": "-",
}
TASK = {"motor": "-", "gear": "5", "battery": "-", "drivetrain": "6", "bolt": "8",
        "operator": "11", "tool": "11"}


def task02_step(P: Parameters, t=None):
    """The task 2 voltage step on the full motor model (exact LTI simulation)."""
    if t is None:
        t = time_grid(8.0 * motor.mechanical_time_constant(P.motor), 4001)
    return simulate_lti(motor.state_space(P.motor), t, P.u_step)


def compute(P: Parameters | None = None, studies: bool = True, drivetrain: bool = True,
            notes: dict | None = None) -> dict:
    """All key results: ``{"parameters": {...}, "results": {...}}``, SI floats.

    ``studies=False`` leaves out the keys of the studies beyond the exercise (task 13's Monte
    Carlo takes a few seconds); ``drivetrain=False`` also those of tasks 6-13 (simulations), for
    the tables of tasks 2-5.
    """
    P = P or load()
    m = P.motor
    params = {
        "motor.U_N": P.ratings.U_N, "motor.R": m.R, "motor.L": m.L, "motor.k_M": m.k_M,
        "motor.k_E": m.k_E, "motor.J": m.J, "motor.b": m.b, "motor.I_max": P.I_max,
        "gear.n_stage": P.gear.n_stage, "gear.n_total": P.gear.n_total,
        "battery.V": P.battery.V, "battery.Q": P.battery.Q / 3600.0,
    }
    res = {}
    # task 2: locked rotor and the step response
    res["task02.i_stall"], res["task02.T_stall"] = motor.locked_rotor(m, P.u_step)
    step = task02_step(P)
    _, omega_ss = motor.steady_state(m, P.u_step)
    res["task02.omega_no_load"] = omega_ss
    res["task02.tau_m"] = time_to_fraction(step.time, step["omega"], 1 - np.exp(-1), omega_ss)
    res["task02.alpha_max"] = float(np.max(step["alpha"]))
    # task 3: the chosen PD design
    rep = pd_loop.evaluate_pd(m, P.pd_gains, P.omega_ref, P.U_max, P.I_max)
    res.update({"task03.k_p": P.pd_gains.k_p, "task03.k_d": P.pd_gains.k_d,
                "task03.overshoot_pct": rep.speed.overshoot_pct, "task03.u_max": rep.u_max,
                "task03.i_max": rep.i_max, "task03.rise_time": rep.speed.rise_time,
                "task03.settling_time": rep.speed.settling_time,
                "task03.ss_error": rep.speed.ss_error})
    # task 4: poles
    res["task04.poles"] = [float(z.real) for z in motor.poles(m)]
    res["task04.reduced_pole"] = motor.reduced_pole(m)
    # task 5: the gear ratio
    sel = gearbox.select_stage_ratio(P.tool, P.ratings.M_H, omega_ss, P.gear.n_stage_max)
    res["task05.n_total_for_torque"] = sel.n_total_for_torque
    res["task05.n_total_for_speed"] = sel.n_total_for_speed
    res["task05.T_capacity"] = float(gearbox.torque_capacity(P.gear.n_total, P.ratings.M_H))
    res["task05.n_free_nut"] = float(gearbox.free_speed(P.gear.n_total, omega_ss))
    if not drivetrain:
        return {"parameters": params, "results": res}
    _drivetrain_results(P, params, res, {} if notes is None else notes)
    if studies:
        _strategy_results(P, res)
    return {"parameters": params, "results": res}


def _strategy_results(P: Parameters, res: dict) -> None:
    """Keys of task 13 (beyond the exercise): the Monte Carlo of the tightening strategies."""
    joints = strategies.sample_joints(P)
    for name, plan in strategies.strategies(P).items():
        stats = strategies.summary(P, strategies.tighten(P, joints, plan))
        res[f"task13.F_mean_{name}"] = stats["F_mean"]
        res[f"task13.F_cov_{name}_pct"] = stats["F_cov"] * 100
        res[f"task13.below_F_min_{name}_pct"] = stats["below_F_min"] * 100


def _drivetrain_results(P: Parameters, params: dict, res: dict, notes: dict) -> None:
    """Keys of tasks 6-10."""
    dt, b = P.drivetrain, P.bolt
    params.update({"drivetrain.J_1": dt.J_1, "drivetrain.J_2": dt.J_2, "drivetrain.k_t": dt.k_t,
                   "drivetrain.d_t": dt.d_t, "drivetrain.d_j": dt.d_j,
                   "bolt.k_axial": boltm.axial_stiffness(b), "bolt.pitch": b.pitch,
                   "bolt.mu": b.mu, "bolt.r_s": b.r_s, "bolt.A_s": b.A_s, "bolt.R_p02": b.R_p02})
    # task 6
    w1, w2 = drivetrain.steady_speeds(P.motor, dt, 1.0)
    res["task06.omega_motor_1V"], res["task06.omega_nut_1V"] = w1, w2
    step = tightening.rundown_step(P)
    res["task06.tau_mech"] = tightening.rundown_time_constant(P, step)
    res["task06.tau_mech_nut"] = tightening.rundown_time_constant_nut(P, step)
    res["task06.tau_twist"] = tightening.twist_relaxation_time(P)
    modes = drivetrain.modes(drivetrain.state_space(P.motor, dt).A)
    res["task06.f_osc"] = modes.oscillation_hz
    res["task06.f_damped_pairs"] = modes.frequencies_hz
    res["task06.f_torsion_undamped"] = drivetrain.undamped_torsion_frequency(dt)
    # task 7
    rep = tightening.rundown_report(P, tightening.rundown_run(P))
    res.update({"task07.k_p": P.rundown_gains.k_p, "task07.k_i": P.rundown_gains.k_i,
                "task07.overshoot_pct": rep.overshoot_pct, "task07.ss_error": rep.ss_error,
                "task07.u_max": rep.u_max})
    # task 8
    T24, angle24, _ = tightening.steady_clamp_24V(P)
    res["task08.k_rot"] = boltm.rotational_stiffness(dataclasses.replace(b, mu=0.0))
    res["task08.T_nut_24V"], res["task08.angle_nut_24V"] = T24, angle24
    # task 9: no thread friction
    res["task09.T_target"] = P.design.task09.T_target
    res["task09.omega_ref"] = P.design.task09.omega_ref
    for tag, gains in (("p", P.clamp_p_gains), ("pi", P.clamp_pi_gains)):
        c = tightening.clamp_report(P, tightening.clamp_run(P, gains, mu=0.0), mu=0.0)
        res[f"task09.{tag}.k_p"] = gains.k_p
        if tag == "pi":
            res["task09.pi.k_i"] = gains.k_i
        if _reached(res, f"task09.{tag}", c, notes):
            res[f"task09.{tag}.t_stop"] = c.t_stop
            res[f"task09.{tag}.angle_stop"] = c.angle_stop
            if tag == "pi":
                res["task10.F_no_friction"], res["task10.stress_no_friction"] = c.F, c.stress
    # task 10: thread friction, then the reduced target
    c = tightening.clamp_report(P, tightening.clamp_run(P, P.clamp_pi_gains, mu=b.mu), mu=b.mu)
    if _reached(res, "task10.friction", c, notes):
        res["task10.F_friction"], res["task10.stress_friction"] = c.F, c.stress
    try:       # the question as asked: the tension close to yield at the model's friction
        asked = tightening.target_as_asked(P)
    except ValueError as exc:         # a design whose loop cannot reach that torque
        notes["task10.as_asked"] = str(exc)
    else:
        res["task10.T_target_as_asked"] = asked.T_target
        res["task10.angle_as_asked"] = asked.angle
        res["task10.stress_as_asked"] = asked.stress
    T_red = P.design.task10.T_target_reduced
    run = tightening.clamp_run(P, P.clamp_final_gains, mu=b.mu, T_target=T_red)
    c = tightening.clamp_report(P, run, mu=b.mu)
    res["task10.T_target_reduced"] = T_red
    if _reached(res, "task10.reduced", c, notes):
        res["task10.angle_reduced"] = c.angle_stop
        res["task10.stress_reduced"] = c.stress
        res["task10.equivalent_stress_reduced"] = boltm.equivalent_stress(b, c.F)
        over = tightening.after_switch_off(P, run, b.mu, "open")
        res["task10.overrun_angle"] = over.overrun
        res["task10.twist_load"], res["task10.twist_motor"] = c.twist_load, c.twist_motor
    _held_results(P, params, res, notes)


def _reached(res: dict, run: str, report, notes: dict) -> bool:
    """Record whether the torque-stopped run ``run`` reached its target.

    ``<run>.reached`` is 1 or 0 and ``notes[run]`` says why not; the keys of its switch-off
    exist only where it did.
    """
    res[f"{run}.reached"] = 1.0 if report.reached else 0.0
    if not report.reached:
        notes[run] = report.outcome
    return report.reached


def unreached(data: dict) -> list[str]:
    """The headline runs of ``compute``'s data that did not reach their target."""
    return [k[:-len(".reached")] for k, v in data["results"].items()
            if k.endswith(".reached") and not v]


def _held_results(P: Parameters, params: dict, res: dict, notes: dict) -> None:
    """Keys of tasks 11-12."""
    op, h = P.operator, P.hold
    params.update({"operator.m": op.m, "operator.k": op.k, "operator.d": op.d,
                   "operator.r": op.r, "tool.J_T": h.J_T})
    run = tightening.held_clamp_run(P, energy=True)
    fixed = tightening.final_clamp_run(P)
    g = P.clamp_final_gains
    res.update({"task11.k_p": g.k_p, "task11.k_i": g.k_i,
                "task11.T_target": P.design.task10.T_target_reduced})
    if not _reached(res, "task11", tightening.held_report(P, run), notes):
        return
    after = tightening.rebound(P, run)
    res.update({"task11.tool_angle_max": float(max(np.max(np.abs(run["theta"])),
                                                   np.max(np.abs(after["theta"])))),
                "task11.tool_angle_switch_off": abs(run.stop.state["theta"]),
                "task11.twist_load": float(max(np.max(np.abs(run["twist"])),
                                               np.max(np.abs(after["twist"]))))})
    if fixed.stop.reached:
        res["task11.twist_load_tool_fixed"] = float(np.max(np.abs(fixed["twist"])))
    res["task11.t_stop"] = run.stop.t
    led = run.ledger()
    res["task12.E_tightening"] = led.E_el
    res["task12.E_cycle"] = energy.cycle_energy(led.E_el, P.design.task12.other_phases_share)
    res["task12.n_tightenings"] = float(np.floor(energy.tightenings_per_charge(
        P.battery, led.E_el, P.design.task12.other_phases_share)))
    res["task12.ledger_residual_rel"] = led.relative_residual


def as_json(data: dict) -> str:
    """The key results as JSON (plain numbers, lists for list-valued keys)."""
    return json.dumps(data, indent=2, sort_keys=False)


def _fmt(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
    return f"{value:.6g}"


def as_table(data: dict) -> str:
    """The key results as a readable table: name, value, unit, task."""
    lines = [f"{'name':<28} {'value':>28}  {'unit':<10} task", "-" * 74]
    for section in ("parameters", "results"):
        for key, value in data[section].items():
            head = key.split(".")[0]
            task = head[4:].lstrip("0") if head.startswith("task") else TASK.get(head, "-")
            lines.append(f"{key:<28} {_fmt(value):>28}  {UNITS.get(key, ''):<10} {task}")
    return "\n".join(lines)


#: Below this magnitude a result is shown as a bound in notebook tables.
TINY = 1e-6

#: The computation's tolerance of the results that are zero in fact: below it a value is
#: round-off, shown as 0 (an overshoot of 2e-13 %, a steady-state error of 5e-10 rad/s).
TOLERANCE = {"task03.overshoot_pct": limits.OVERSHOOT_TOL_PCT,
             "task07.overshoot_pct": limits.OVERSHOOT_TOL_PCT,
             "task07.ss_error": limits.SPEED_RESOLUTION}
