"""The key-results table: every headline number, computed from ``data/`` by the library.

``python -m nutrunner_lib results [--json]`` prints it; the keys follow
``shared/results-contract.md``. A task that is not implemented yet has no keys here.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from ..checks import ParameterError
from ..controllers import limits
from ..models import bolt as boltm
from ..models import drivetrain, energy, gearbox, motor
from ..params import Parameters, load
from ..sim.exact import linear_step
from ..sim.metrics import time_to_fraction
from ..sim.solver import time_grid
from . import explorer, pd_loop, sensitivity, strategies, tightening
from .share import SHARE_ENV, fingerprint, shared
from .share import once as _part

__all__ = ["task02_step", "compute", "as_json", "as_table", "unreached", "top_drivers", "unit_of",
           "UNITS", "TASK", "TINY", "TOLERANCE", "STUDIES", "ELASTICITY", "HELD_PCT", "KeyInfo",
           "KEY_INFO", "DISPLAY_UNITS", "key_info", "task_of", "SHARE_ENV", "fingerprint", "shared"]

#: The studies beyond the exercise whose keys cost seconds: computed only when asked for.
STUDIES = ("task13", "task16")
#: Prefixes of the task 16 keys: ``<ELASTICITY><result>.<input>``, ``<HELD_PCT><conclusion>``.
ELASTICITY, HELD_PCT = "task16.elasticity.", "task16.conclusions_held_pct."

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
    "task12.E_rundown_modelled": "J", "task12.n_tightenings_modelled": "-",
    "task13.F_mean_torque": "N", "task13.F_mean_angle": "N", "task13.F_mean_gradient": "N",
    "task13.F_cov_torque_pct": "%", "task13.F_cov_angle_pct": "%",
    "task13.F_cov_gradient_pct": "%", "task13.below_F_min_torque_pct": "%",
    "task13.below_F_min_angle_pct": "%", "task13.below_F_min_gradient_pct": "%",
    "task13.not_stopped_torque_pct": "%", "task13.not_stopped_angle_pct": "%",
    "task13.not_stopped_gradient_pct": "%",
    "task09.p.reached": "-", "task09.pi.reached": "-", "task10.friction.reached": "-",
    "task10.reduced.reached": "-", "task11.reached": "-",
    "task16.samples": "-", "task16.elasticities_not_computed": "-",
}


def unit_of(key: str) -> str:
    """The unit of a key (:data:`UNITS`; task 16's elasticities are ratios, its shares %)."""
    if key.startswith(ELASTICITY):
        return "-"
    if key.startswith(HELD_PCT):
        return "%"
    return UNITS.get(key, "")
TASK = {"motor": "-", "gear": "5", "battery": "-", "drivetrain": "6", "bolt": "8",
        "operator": "11", "tool": "11"}


def task02_step(P: Parameters, t=None):
    """The task 2 voltage step on the full motor model, exact (matrix exponential).

    ``t``: a uniform time grid [s] from 0; by default eight mechanical time constants.
    """
    if t is None:
        t = time_grid(8.0 * motor.mechanical_time_constant(P.motor), 4001)
    return linear_step(*motor.matrices(P.motor), t, P.u_step, motor.STATES, motor.OUTPUTS)


def compute(P: Parameters | None = None, studies=True, drivetrain: bool = True,
            notes: dict | None = None) -> dict:
    """All key results: ``{"parameters": {...}, "results": {...}}``, SI floats.

    ``studies`` chooses the studies beyond the exercise whose keys cost seconds (task 13's
    Monte Carlo, task 16's sensitivity study): True for all of :data:`STUDIES`, False for none,
    or a collection of their names (``("task16",)``). ``drivetrain=False`` also leaves out
    those of tasks 6-13 (simulations), for the tables of tasks 2-5. ``notes`` receives why a
    headline run did not reach its target.

    Each part (tasks 2-5, tasks 6-12, each study) is computed once per design in a process,
    and once per run where :data:`~.share.SHARE_ENV` names a folder (:func:`.share.once`).
    """
    chosen = set(STUDIES) if studies is True else set() if studies is False else set(studies)
    unknown = chosen - set(STUDIES)
    if unknown:
        raise ValueError(f"compute: studies {sorted(unknown)}: expected some of {STUDIES}")
    P = P or load()
    base = _part("tasks02-05", P, lambda: _base_results(P))
    params, res = base["parameters"], base["results"]
    if not drivetrain:
        return {"parameters": params, "results": res}
    more = _part("tasks06-12", P, lambda: _drivetrain_part(P))
    params.update(more["parameters"])
    res.update(more["results"])
    if notes is not None:
        notes.update(more["notes"])
    if "task13" in chosen:
        res.update(_part("task13", P, lambda: _study_part(_strategy_results, P)))
    if "task16" in chosen:
        res.update(_part("task16", P, lambda: _study_part(_sensitivity_results, P)))
    return {"parameters": params, "results": res}


def _base_results(P: Parameters) -> dict:
    """Parameters and key results of tasks 2-5 (the motor alone, the gear ratio)."""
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
    # task 5: the gear ratio, for the motor's free speed at its nominal voltage (the tool's
    # supply), whatever voltage task 2 verifies the model with
    _, omega_free = motor.steady_state(m, P.ratings.U_N)
    sel = gearbox.select_stage_ratio(P.tool, P.ratings.M_H, omega_free, P.gear.n_stage_max)
    res["task05.n_total_for_torque"] = sel.n_total_for_torque
    res["task05.n_total_for_speed"] = sel.n_total_for_speed
    res["task05.T_capacity"] = float(gearbox.torque_capacity(P.gear.n_total, P.ratings.M_H))
    res["task05.n_free_nut"] = float(gearbox.free_speed(P.gear.n_total, omega_free))
    return {"parameters": params, "results": res}


def _drivetrain_part(P: Parameters) -> dict:
    """Parameters, key results and notes of tasks 6-12."""
    params, res, notes = {}, {}, {}
    _drivetrain_results(P, params, res, notes)
    return {"parameters": params, "results": res, "notes": notes}


def _study_part(fill, P: Parameters) -> dict:
    """The keys one study's ``fill(P, res)`` writes."""
    res = {}
    fill(P, res)
    return res


def _sensitivity_results(P: Parameters, res: dict) -> None:
    """Keys of task 16 (beyond the exercise): elasticities and the conclusions' shares.

    An elasticity that cannot be computed (a run at an end of the range does not reach its
    target) is left out; ``task16.elasticities_not_computed`` counts them.
    """
    s = sensitivity.study_of(P)
    missing = 0
    for r in sensitivity.RESULTS:
        for inp in s.oat.inputs:
            e = s.oat.elasticity(r.name, inp.key)
            if np.isnan(e):
                missing += 1
            else:
                res[f"{ELASTICITY}{r.name}.{inp.key}"] = e
    for c in sensitivity.CONCLUSIONS:
        res[f"{HELD_PCT}{c.name}"] = s.mc.held_pct(c.name)
    res["task16.samples"] = float(s.mc.samples)
    res["task16.elasticities_not_computed"] = float(missing)


def top_drivers(results: dict) -> dict:
    """Per task 16 result, its largest elasticity: ``{result: (input, elasticity)}``.

    From the ``task16.elasticity.*`` keys of ``results`` (a compute()['results'] dict);
    ``(None, largest |elasticity|)`` where no input moves the result beyond
    :data:`~nutrunner_lib.studies.sensitivity.NEGLIGIBLE`.
    """
    out = {}
    for r in sensitivity.RESULTS:
        prefix = f"{ELASTICITY}{r.name}."
        pairs = [(k[len(prefix):], v) for k, v in results.items() if k.startswith(prefix)]
        if not pairs:
            continue
        key, e = max(pairs, key=lambda p: abs(p[1]))
        out[r.name] = (key, e) if abs(e) > sensitivity.NEGLIGIBLE else (None, abs(e))
    return out


def _strategy_results(P: Parameters, res: dict) -> None:
    """Keys of task 13 (beyond the exercise): the Monte Carlo of the tightening strategies."""
    for name, out in strategies.monte_carlo(P).items():
        stats = strategies.summary(P, out)
        # over the joints switched off; none switched off: no key (as for a run not reached)
        for key, value in ((f"task13.F_mean_{name}", stats["F_mean"]),
                           (f"task13.F_cov_{name}_pct", stats["F_cov"] * 100),
                           (f"task13.below_F_min_{name}_pct", stats["below_F_min"] * 100)):
            if math.isfinite(value):
                res[key] = value
        res[f"task13.not_stopped_{name}_pct"] = stats["not_stopped"] * 100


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
    A, _, _, _ = drivetrain.matrices(P.motor, dt)
    modes = drivetrain.modes(A)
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
    # the run-down modelled instead of the task's rule: at task 7's reference speed (the
    # tool's own), through the estimates' mean number of free turns; a design whose supply
    # cannot reach that speed has no such run-down, and the keys are left out
    try:
        rd = explorer.rundown_energy(P, P.design.task07.omega_ref)
    except ParameterError:
        return
    res["task12.E_rundown_modelled"] = rd.E
    res["task12.n_tightenings_modelled"] = float(np.floor(energy.tightenings_per_charge(
        P.battery, led.E_el + rd.E, 0.0)))


def as_json(data: dict) -> str:
    """The key results as JSON (plain numbers, lists for list-valued keys)."""
    return json.dumps(data, indent=2, sort_keys=False)


def _fmt(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
    return f"{value:.6g}"


def as_table(data: dict) -> str:
    """The key results as a readable table: name, value, unit, task.

    Task 16's elasticities (one per result and estimate, all in the JSON) are shown by their
    largest: one line per headline result naming its top driver.
    """
    rows = []
    for section in ("parameters", "results"):
        for key, value in data[section].items():
            if key.startswith(ELASTICITY):
                continue
            head = key.split(".")[0]
            task = head[4:].lstrip("0") if head.startswith("task") else TASK.get(head, "-")
            rows.append((key, _fmt(value), unit_of(key), task, ""))
    shown = sum(k.startswith(ELASTICITY) for k in data["results"])
    for result, (key, e) in top_drivers(data["results"]).items():
        if key is None:
            rows.append((f"{ELASTICITY}{result}", "-", "-", "16",
                         f"no estimate moves it (largest |elasticity| {e:.1g})"))
        else:
            rows.append((f"{ELASTICITY}{result}.{key}", _fmt(e), "-", "16",
                         f"top driver of {result}"))
    width = max([28] + [len(r[0]) for r in rows])
    lines = [f"{'name':<{width}} {'value':>28}  {'unit':<10} task", "-" * (width + 46)]
    lines += [f"{k:<{width}} {v:>28}  {u:<10} {t}" + (f"   {note}" if note else "")
              for k, v, u, t, note in rows]
    if shown:
        lines.append(f"({shown} task 16 elasticities in all, one per result and estimate: "
                     f"results --json)")
    return "\n".join(lines)


#: Below this magnitude a result is shown as a bound in notebook tables.
TINY = 1e-6

#: The computation's tolerance of the results that are zero in fact: below it a value is
#: round-off, shown as 0 (an overshoot of 2e-13 %, a steady-state error of 5e-10 rad/s).
TOLERANCE = {"task03.overshoot_pct": limits.OVERSHOOT_TOL_PCT,
             "task07.overshoot_pct": limits.OVERSHOOT_TOL_PCT,
             "task07.ss_error": limits.SPEED_RESOLUTION}


# ---------------------------------------------------------------------------------------------
# What each key means, for readers: the report's front tables show every key with a
# description, its symbol and its value in the units an engineer reads. The JSON stays SI.

#: Display units: the factor that turns the SI value into the unit.
DISPLAY_UNITS = {
    "mm": 1e-3, "mm²": 1e-6, "µH": 1e-6, "mH": 1e-3, "ms": 1e-3, "°": np.pi / 180,
    "rpm": 2 * np.pi / 60, "kN": 1e3, "MPa": 1e6, "kN/mm": 1e6, "g·cm²": 1e-7,
    "kg·cm²": 1e-4, "mN·m": 1e-3, "mN·m/A": 1e-3, "mV/rpm": 1e-3 * 60 / (2 * np.pi),
    "mN·m·s/rad": 1e-3, "V·ms/rad": 1e-3, "V·s²/rad": 1.0, "rad/s": 1.0, "rad/s²": 1.0,
    "N·m": 1.0, "N·m/rad": 1.0, "N·m·s/rad": 1.0, "N": 1.0, "N/m": 1.0, "N·s/m": 1.0,
    "V": 1.0, "A": 1.0, "Ω": 1.0, "J": 1.0, "Ah": 1.0, "Hz": 1.0, "1/s": 1.0, "s": 1.0,
    "kg": 1.0, "kg·m²": 1.0, "V·s/rad": 1.0, "V/rad": 1.0, "%": 1.0, "-": 1.0, "m": 1.0,
}


@dataclasses.dataclass(frozen=True)
class KeyInfo:
    """How a key reads in a report: what it is, its symbol, the unit it is shown in.

    ``also`` is a second unit shown beside the first (rpm beside rad/s); ``empty`` is the
    reason an empty list is empty.
    """

    description: str
    symbol: str = ""
    unit: str = "-"
    also: str | None = None
    empty: str | None = None

    def factor(self, unit: str | None = None) -> float:
        """The factor by which the SI value is divided to read in ``unit``.

        ``unit`` defaults to the display unit; one that is not in :data:`DISPLAY_UNITS` is an
        SI unit (factor 1).
        """
        return DISPLAY_UNITS.get(unit or self.unit, 1.0)

    def none(self) -> str:
        """How an empty list of this key reads: "none", with why where the key says."""
        return f"none ({self.empty})" if self.empty else "none"


_I = KeyInfo
_W = dict(unit="rad/s", also="rpm")
#: Description, symbol and display unit of every key of :func:`compute`.
KEY_INFO = {
    # parameters as used
    "motor.U_N": _I("nominal voltage", "U_N", "V"),
    "motor.R": _I("terminal resistance, phase-phase", "R", "Ω"),
    "motor.L": _I("terminal inductance, phase-phase", "L", "µH"),
    "motor.k_M": _I("torque constant", "k_M", "mN·m/A"),
    "motor.k_E": _I("back-EMF constant", "k_E", "mV/rpm"),
    "motor.J": _I("rotor inertia", "J", "g·cm²"),
    "motor.b": _I("viscous friction of the linear model", "b", "mN·m·s/rad"),
    "motor.I_max": _I("current limit in controller tuning", "I_max", "A"),
    "gear.n_stage": _I("ratio of each planetary stage", "n_s"),
    "gear.n_total": _I("total ratio, motor to nut", "n"),
    "battery.V": _I("battery voltage", "U_bat", "V"),
    "battery.Q": _I("battery capacity", "Q_bat", "Ah"),
    "drivetrain.J_1": _I("inertia on the motor side (rotor, gear stages), at the motor",
                         "J_1", "g·cm²"),
    "drivetrain.J_2": _I("inertia on the load side (shafts, socket, nut)", "J_2", "g·cm²"),
    "drivetrain.k_t": _I("transmission stiffness, load side", "k_t", "N·m/rad"),
    "drivetrain.d_t": _I("transmission damping, load side", "d_t", "N·m·s/rad"),
    "drivetrain.d_j": _I("nut damping", "d_j", "N·m·s/rad"),
    "bolt.k_axial": _I("axial stiffness of the bolt", "k_ax", "kN/mm"),
    "bolt.pitch": _I("thread pitch", "P", "mm"),
    "bolt.mu": _I("thread friction coefficient", "μ"),
    "bolt.r_s": _I("thread radius of the friction torque", "r_s", "mm"),
    "bolt.A_s": _I("tensile stress area", "A_s", "mm²"),
    "bolt.R_p02": _I("yield strength", "R_p0.2", "MPa"),
    "operator.m": _I("operator hand-arm mass", "m_o", "kg"),
    "operator.k": _I("operator hand-arm stiffness", "k_o", "N/m"),
    "operator.d": _I("operator hand-arm damping", "c_o", "N·s/m"),
    "operator.r": _I("lever arm of the operator's force", "r_o", "mm"),
    "tool.J_T": _I("tool and battery inertia about the nut axis", "J_T", "kg·m²"),
    # task 2
    "task02.i_stall": _I("stall current at task 2's step u_0", "i_stall", "A"),
    "task02.T_stall": _I("stall torque at task 2's step u_0", "T_stall", "mN·m"),
    "task02.omega_no_load": _I("steady motor speed after task 2's step u_0", "ω_0", **_W),
    "task02.tau_m": _I("mechanical time constant (63 % of the step)", "τ_m", "ms"),
    "task02.alpha_max": _I("largest angular acceleration in the step", "α_max", "rad/s²"),
    # task 3
    "task03.k_p": _I("chosen proportional gain", "k_p", "V·s/rad"),
    "task03.k_d": _I("chosen derivative gain", "k_d", "V·s²/rad"),
    "task03.overshoot_pct": _I("overshoot of the 12 rad/s step", "M_p", "%"),
    "task03.u_max": _I("largest voltage", "u_max", "V"),
    "task03.i_max": _I("largest current", "i_max", "A"),
    "task03.rise_time": _I("rise time", "t_r", "ms"),
    "task03.settling_time": _I("settling time", "t_s", "ms"),
    "task03.ss_error": _I("steady-state speed error", "e_ss", "rad/s"),
    # task 4
    "task04.poles": _I("poles of the uncontrolled motor (real parts)", "p_1, p_2", "1/s"),
    "task04.reduced_pole": _I("pole of the reduced model (L = 0)", "p_red", "1/s"),
    # task 5
    "task05.n_total_for_torque": _I("smallest total ratio for the torque range", "n_T"),
    "task05.n_total_for_speed": _I("largest total ratio for the free speed", "n_ω"),
    "task05.T_capacity": _I("stall torque at the nut with the chosen ratio", "T_cap", "N·m"),
    "task05.n_free_nut": _I("free speed at the nut with the chosen ratio", "ω_free", **_W),
    # task 6
    "task06.omega_motor_1V": _I("steady motor speed after a 1 V step", "ω_1", **_W),
    "task06.omega_nut_1V": _I("steady nut speed after a 1 V step", "ω_2", **_W),
    "task06.tau_mech": _I("mechanical time constant, motor side", "τ_mech", "ms"),
    "task06.tau_mech_nut": _I("63 % time of the nut speed after the 1 V step", "τ_nut", "ms"),
    "task06.tau_twist": _I("relaxation time of the twist, (d_t + d_j)/k_t", "τ_tw", "ms"),
    "task06.f_osc": _I("visibly oscillating modes", "f_osc", "Hz",
                       empty="no mode is damped less than ζ = 0.7071, one over √2"),
    "task06.f_damped_pairs": _I("damped frequencies of all complex pole pairs", "f_d", "Hz",
                                empty="all poles are real"),
    "task06.f_torsion_undamped": _I("undamped torsion frequency of the transmission", "f_t",
                                    "Hz"),
    # task 7
    "task07.k_p": _I("chosen rundown proportional gain", "k_p", "V·s/rad"),
    "task07.k_i": _I("chosen rundown integral gain", "k_i", "V/rad"),
    "task07.overshoot_pct": _I("nut-speed overshoot", "M_p", "%"),
    "task07.ss_error": _I("steady-state nut-speed error", "e_ss", "rad/s"),
    "task07.u_max": _I("largest voltage", "u_max", "V"),
    # task 8
    "task08.k_rot": _I("bolt stiffness as rotational stiffness at the nut", "k_rot", "N·m/rad"),
    "task08.T_nut_24V": _I("steady nut torque with 24 V in the clamping phase", "T_24V", "N·m"),
    "task08.angle_nut_24V": _I("steady nut angle with 24 V in the clamping phase", "φ_24V",
                               "°"),
    # task 9
    "task09.T_target": _I("torque at which the tool switches off", "T_target", "N·m"),
    "task09.omega_ref": _I("target nut speed", "ω_ref", **_W),
    "task09.p.k_p": _I("P controller: gain", "k_p", "V·s/rad"),
    "task09.p.t_stop": _I("P controller: time at switch-off", "t_stop", "ms"),
    "task09.p.angle_stop": _I("P controller: nut angle at switch-off", "φ_stop", "°"),
    "task09.p.reached": _I("P controller: target torque reached (1) or not (0)", "", "-"),
    "task09.pi.k_p": _I("PI controller: proportional gain", "k_p", "V·s/rad"),
    "task09.pi.k_i": _I("PI controller: integral gain", "k_i", "V/rad"),
    "task09.pi.t_stop": _I("PI controller: time at switch-off", "t_stop", "ms"),
    "task09.pi.angle_stop": _I("PI controller: nut angle at switch-off", "φ_stop", "°"),
    "task09.pi.reached": _I("PI controller: target torque reached (1) or not (0)", "", "-"),
    # task 10
    "task10.F_no_friction": _I("bolt force at 25 N·m without thread friction", "F", "kN"),
    "task10.stress_no_friction": _I("bolt stress at 25 N·m without thread friction", "σ",
                                    "MPa"),
    "task10.F_friction": _I("bolt force at 25 N·m with thread friction", "F_μ", "kN"),
    "task10.stress_friction": _I("bolt stress at 25 N·m with thread friction", "σ_μ", "MPa"),
    "task10.T_target_reduced": _I("reduced torque target", "T_red", "N·m"),
    "task10.angle_reduced": _I("nut angle at the reduced target", "φ_red", "°"),
    "task10.stress_reduced": _I("tensile stress at the reduced target", "σ_red", "MPa"),
    "task10.equivalent_stress_reduced": _I("equivalent (tension + torsion) stress at the "
                                           "reduced target", "σ_eq", "MPa"),
    "task10.overrun_angle": _I("nut overrun after switch-off, winding open (no braking: the "
                               "larger)", "Δφ", "°"),
    "task10.twist_load": _I("transmission twist at switch-off, load side", "Δφ_2", "°"),
    "task10.twist_motor": _I("transmission twist at switch-off, motor side", "Δφ_1", "°"),
    "task10.friction.reached": _I("25 N·m reached with thread friction (1) or not (0)", "", "-"),
    "task10.reduced.reached": _I("reduced target reached (1) or not (0)", "", "-"),
    "task10.T_target_as_asked": _I("target that brings the stress close to yield", "T_y", "N·m"),
    "task10.angle_as_asked": _I("nut angle at that target", "φ_y", "°"),
    "task10.stress_as_asked": _I("tensile stress at that target", "σ_y", "MPa"),
    # task 11
    "task11.k_p": _I("proportional gain with the operator model", "k_p", "V·s/rad"),
    "task11.k_i": _I("integral gain with the operator model", "k_i", "V/rad"),
    "task11.T_target": _I("torque target with the operator model", "T_target", "N·m"),
    "task11.reached": _I("target reached with the operator holding the tool (1) or not (0)",
                         "", "-"),
    "task11.tool_angle_max": _I("largest tool rotation (with the rebound)", "θ_max", "°"),
    "task11.tool_angle_switch_off": _I("tool rotation at switch-off", "θ_stop", "°"),
    "task11.twist_load": _I("largest load-side transmission twist, tool held", "Δφ_2", "°"),
    "task11.twist_load_tool_fixed": _I("largest load-side transmission twist, tool fixed",
                                       "Δφ_2,fix", "°"),
    "task11.t_stop": _I("time at switch-off, tool held", "t_stop", "ms"),
    # task 12
    "task12.E_tightening": _I("electrical energy of one clamping phase", "E_cl", "J"),
    "task12.E_cycle": _I("energy of run-down, alignment and clamping", "E_cyc", "J"),
    "task12.n_tightenings": _I("tightenings per battery charge, by the task's rule (an upper "
                               "bound)", "N_bat"),
    "task12.ledger_residual_rel": _I("energy ledger residual, relative", "ε_E"),
    "task12.E_rundown_modelled": _I("electrical energy of the run-down, modelled at task 7's "
                                    "speed (instead of the task's rule)", "E_rd", "J"),
    "task12.n_tightenings_modelled": _I("tightenings per battery charge with the run-down "
                                        "modelled", "N_bat,rd"),
    # task 13
    "task13.F_mean_torque": _I("mean preload, torque control", "F̄_T", "kN"),
    "task13.F_mean_angle": _I("mean preload, torque-angle control", "F̄_φ", "kN"),
    "task13.F_mean_gradient": _I("mean preload, yield-point control", "F̄_g", "kN"),
    "task13.F_cov_torque_pct": _I("preload scatter (CoV), torque control", "CoV_T", "%"),
    "task13.F_cov_angle_pct": _I("preload scatter (CoV), torque-angle control", "CoV_φ", "%"),
    "task13.F_cov_gradient_pct": _I("preload scatter (CoV), yield-point control", "CoV_g", "%"),
    "task13.below_F_min_torque_pct": _I("joints below F_min, torque control", "", "%"),
    "task13.below_F_min_angle_pct": _I("joints below F_min, torque-angle control", "", "%"),
    "task13.below_F_min_gradient_pct": _I("joints below F_min, yield-point control", "", "%"),
    "task13.not_stopped_torque_pct": _I("joints not switched off (failed), torque control", "",
                                        "%"),
    "task13.not_stopped_angle_pct": _I("joints not switched off (failed), torque-angle control",
                                       "", "%"),
    "task13.not_stopped_gradient_pct": _I("joints not switched off (failed), yield-point "
                                          "control", "", "%"),
    # task 16
    "task16.samples": _I("Monte Carlo draws over the estimates", "N_MC"),
    "task16.elasticities_not_computed": _I("elasticities not computed (a run at an end of a "
                                           "range does not reach its target)"),
}
del _I, _W

#: Units of the contract that name a display unit of their own.
_SI_DISPLAY = {"Pa": "MPa", "m": "mm", "rad": "°", "m²": "mm²", "H": "µH"}


def key_info(key: str) -> KeyInfo:
    """The :class:`KeyInfo` of a key.

    A key without an entry gets one made from its name and its SI unit, so that a new key
    still shows (in SI, or its engineering twin).
    """
    if key in KEY_INFO:
        return KEY_INFO[key]
    if key.startswith(ELASTICITY):
        name, _, estimate = key[len(ELASTICITY):].partition(".")
        label = next((r.label for r in sensitivity.RESULTS if r.name == name), name)
        return KeyInfo(f"elasticity of the {label} to {estimate}", "ε")
    if key.startswith(HELD_PCT):
        name = key[len(HELD_PCT):]
        label = next((c.label for c in sensitivity.CONCLUSIONS if c.name == name), name)
        return KeyInfo(f"Monte Carlo draws in which it holds: {label}", "", "%")
    unit = UNITS.get(key, "-")
    if key.endswith("_pct"):
        unit = "%"
    unit = _SI_DISPLAY.get(unit, unit)
    return KeyInfo(key.split(".", 1)[-1].replace("_", " "), "", unit,
                   also="rpm" if unit == "rad/s" else None)


def task_of(key: str) -> int | None:
    """The task a key belongs to (``task09.p.t_stop`` -> 9), or None for a parameter."""
    head = key.split(".")[0]
    return int(head[4:]) if head.startswith("task") and head[4:].isdigit() else None

