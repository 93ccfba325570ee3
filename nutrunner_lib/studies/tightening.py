"""The rundown and clamping runs of tasks 6-10, assembled from the loaded parameters.

Each function takes the :class:`~nutrunner_lib.params.Parameters` and returns simulations or
plain numbers, so notebooks, the key-results table and tests compute them the same way.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..checks import require
from ..controllers import limits
from ..controllers.pi import (
    PIGains,
    SmoothRamp,
    make_held_speed_loop,
    make_speed_loop,
    sensed_torque,
)
from ..models import bolt as boltm
from ..models import drivetrain as dtm
from ..models import human
from ..params import Parameters
from ..sim.exact import linear_step, propagate
from ..sim.loop import simulate_speed_loop
from ..sim.metrics import time_to_fraction
from ..sim.results import LoopRun, SimResult
from ..sim.solver import simulate_until, time_grid

__all__ = ["rundown_step", "rundown_time_constant", "rundown_time_constant_nut",
           "twist_relaxation_time", "rundown_reference", "rundown_run",
           "RundownReport", "rundown_report", "clamp_stiffness", "clamp_run", "ClampReport",
           "clamp_report", "steady_clamp_24V", "nut_damping_torque", "torque_at_speed",
           "reduced_target", "Overrun",
           "after_switch_off", "overruns", "fixed_final_equivalent_stress",
           "held_clamp_run", "final_clamp_run", "rebound", "HeldReport", "held_report",
           "held_final_equivalent_stress", "held_target_for_criterion", "stop_violations",
           "LOCKED_NUT_STATES", "locked_nut_matrix", "locked_nut_state", "AsAsked",
           "target_as_asked"]


def rundown_step(P: Parameters, u=1.0, t_end=0.05, n=5001) -> SimResult:
    """Voltage step ``u`` [V] on the 4th-order rundown model (no bolt), exact.

    ``n`` samples up to ``t_end`` [s]; by the matrix exponential (:func:`~.exact.linear_step`).
    """
    return linear_step(*dtm.matrices(P.motor, P.drivetrain), time_grid(t_end, n), u,
                       dtm.STATES, dtm.OUTPUTS)


def rundown_time_constant(P: Parameters, step=None) -> float:
    """Mechanical time constant of the rundown model [s]: 63.2 % time of the motor speed."""
    step = step or rundown_step(P)
    w_ss = dtm.steady_speeds(P.motor, P.drivetrain, 1.0)[0] * step["u"][0]
    return time_to_fraction(step.time, step["omega_1"], 1 - np.exp(-1), w_ss)


def rundown_time_constant_nut(P: Parameters, step=None) -> float:
    """Time constant of the rundown model seen at the nut [s]: 63.2 % time of the nut speed.

    Slower than the motor side's (:func:`rundown_time_constant`): within microseconds the nut
    takes only the share ``d_t/(d_t + d_j)`` of the motor speed over ``n`` through the
    transmission damper, and the rest follows as the twist relaxes through the dampers
    (:func:`twist_relaxation_time`).
    """
    step = step or rundown_step(P)
    w_ss = dtm.steady_speeds(P.motor, P.drivetrain, 1.0)[1] * step["u"][0]
    return time_to_fraction(step.time, step["omega_2"], 1 - np.exp(-1), w_ss)


def twist_relaxation_time(P: Parameters) -> float:
    """Time constant [s] with which the transmission twist relaxes through the dampers.

    ``(d_t + d_j)/k_t``: the transmission spring against the transmission and nut dampers in
    parallel (the load inertia is negligible on this time scale).
    """
    d = P.drivetrain
    return (d.d_t + d.d_j) / d.k_t


def rundown_reference(P: Parameters) -> SmoothRamp:
    """Task 7 reference at the motor: the nut speed target times the total ratio."""
    return P.rundown_reference


def rundown_run(P: Parameters, gains: PIGains | None = None, t_end=None, anti_windup=True,
                reference: SmoothRamp | None = None, method: str = "solver") -> LoopRun:
    """Closed-loop rundown with the PI controller (default: the task 7 design).

    ``method`` is as in :func:`~nutrunner_lib.sim.loop.simulate_speed_loop`.
    """
    ref = reference or rundown_reference(P)
    loop = make_speed_loop(P.motor, P.drivetrain, gains or P.rundown_gains, ref, P.U_max,
                           anti_windup=anti_windup)
    return simulate_speed_loop(loop, t_end or 3.0 * ref.t_acc, method=method)


@dataclass(frozen=True)
class RundownReport:
    """Metrics of a rundown run (nut speed)."""

    gains: PIGains
    overshoot_pct: float      # nut speed above its final reference [%]
    ss_error: float           # reference - nut speed at the end [rad/s]
    max_tracking_error: float  # largest |reference - nut speed| during the run [rad/s]
    u_max: float              # largest |applied voltage| [V]
    i_max: float              # largest |current| [A]
    saturated: bool           # did the commanded voltage exceed the limit?
    U_limit: float
    I_limit: float

    @property
    def violations(self) -> list[str]:
        """The limits the run breaks, one message each (empty if it respects them all).

        Any overshoot of the nut speed, a saturated voltage, a current above the limit and a
        steady-state error larger than the PI loop may leave.
        """
        out = []
        if limits.overshoots(self.overshoot_pct):
            out.append(f"overshoot {self.overshoot_pct:.3g} %")
        if self.saturated:
            out.append(f"voltage saturated at {self.U_limit:.3g} V")
        if limits.current_exceeded(self.i_max, self.I_limit):
            out.append(f"current {self.i_max:.3g} A exceeds {self.I_limit:.3g} A")
        if limits.steady_error_left(self.ss_error):
            out.append(f"steady-state error {self.ss_error:.3g} rad/s")
        return out

    def rows(self):
        """The metrics as ``(name, value with its unit)`` pairs, for tables and the tuner.

        Returns
        -------
        list of (str, str)
            The gains, the nut speed's overshoot, steady-state and largest tracking errors, and
            the peak voltage and current with their limits.
        """
        return [("k_p", f"{self.gains.k_p:.4g} V·s/rad"), ("k_i", f"{self.gains.k_i:.4g} V/rad"),
                ("overshoot (nut speed)",
                 f"{limits.as_zero(self.overshoot_pct, limits.OVERSHOOT_TOL_PCT):.3g} %"),
                ("steady-state error (nut)",
                 f"{limits.as_zero(self.ss_error, limits.SPEED_RESOLUTION):.3g} rad/s"),
                ("largest tracking error (nut)", f"{self.max_tracking_error:.3g} rad/s"),
                ("peak voltage", f"{self.u_max:.3g} V (limit {self.U_limit:.3g} V)"),
                ("peak current", f"{self.i_max:.3g} A (limit {self.I_limit:.3g} A)")]


def rundown_report(P: Parameters, run: LoopRun) -> RundownReport:
    """Measure a rundown run against the limits in ``P``."""
    n = P.drivetrain.n
    target = run.loop.reference.final / n
    w = run["omega_nut"]
    track = run["omega_ref"] / n - w
    return RundownReport(run.loop.gains, limits.overshoot_pct(w.max(), target),
                         float(target - w[-1]), float(np.max(np.abs(track))),
                         float(np.max(np.abs(run["u"]))), float(np.max(np.abs(run["i"]))),
                         bool(limits.voltage_reached(np.max(np.abs(run["u_c"])), P.U_max)),
                         P.U_max, P.I_max)


def clamp_stiffness(P: Parameters, mu: float | None = None) -> float:
    """Stiffness on the nut angle in the clamping phase [N·m/rad]: bolt plus thread friction."""
    b = P.bolt if mu is None else dataclasses.replace(P.bolt, mu=mu)
    return boltm.nut_stiffness(b)


def clamp_run(P: Parameters, gains: PIGains, mu: float = 0.0, T_target: float | None = None,
              t_max: float = 20.0, n_out: int = 2001, energy: bool = False,
              method: str = "solver") -> LoopRun:
    """Clamping from rest with the tool fixed, until the sensed torque reaches the target.

    ``mu`` is the thread friction (0: task 9; the design value: task 10). The reference is the
    same smooth ramp to the tightening speed as in the rundown. ``energy=True`` integrates the
    energy ledger as extra states (:meth:`~nutrunner_lib.sim.results.LoopRun.ledger`);
    ``method`` as in :func:`~nutrunner_lib.sim.loop.simulate_speed_loop`.
    """
    T_target = P.design.task09.T_target if T_target is None else T_target
    b = dataclasses.replace(P.bolt, mu=mu)
    loop = make_speed_loop(P.motor, P.drivetrain, gains, P.clamp_reference, P.U_max,
                           k_nut=boltm.nut_stiffness(b), T_target=T_target, energy=energy,
                           k_fric=boltm.friction_stiffness(b))
    return simulate_speed_loop(loop, t_max, n_out, method)


@dataclass(frozen=True)
class ClampReport:
    """The state of the joint and the drive train at switch-off.

    A run that did not reach its target has no switch-off: its stop quantities (time, nut
    angle, torque, speed, force, stress, twists) are None, never the state where the simulation
    happened to end; ``reason`` says why (stalled, and at which torque, or ``t_max``) and
    ``T_reached`` gives the largest torque it reached.
    """

    reason: str
    reached: bool
    t_stop: float | None         # [s]
    angle_stop: float | None     # nut angle from snug [rad]
    T_sensed: float | None       # [N·m]
    omega_nut: float | None      # nut speed at the stop [rad/s]
    F: float | None              # bolt force from the nut angle [N]
    stress: float | None         # tensile stress in the stress area [Pa]
    F_quasi_static: float | None  # T_sensed / (P/2pi + mu r_s), the textbook estimate [N]
    twist_load: float | None     # phi_1/n - phi_2 [rad]
    twist_motor: float | None    # phi_1 - n phi_2 [rad]
    u_max: float                 # largest applied voltage of the run [V]
    i_max: float                 # largest current of the run [A]
    nut_reversed: bool           # did the nut ever turn backwards (friction model invalid)?
    T_reached: float = np.nan    # largest sensed torque of the run [N·m]

    @property
    def outcome(self) -> str:
        """One line: the switch-off time, or why there is none."""
        if self.reached:
            return f"switched off at {self.t_stop:.4g} s"
        return f"{self.reason}; largest torque {self.T_reached:.4g} N·m"


#: Nut reversals earlier than this [s] are the start from rest (the nut speed leaves zero), not a
#: reversal.
REVERSAL_START = 1e-9


def clamp_report(P: Parameters, run: LoopRun, mu: float = 0.0) -> ClampReport:
    """Evaluate a clamping run at its stop (exact event state, not the last sample)."""
    b = dataclasses.replace(P.bolt, mu=mu)
    reversals = [t for t in run.result.info["watch"][0] if t > REVERSAL_START] \
        if run.result.info["watch"] else []
    peaks = (float(np.max(np.abs(run["u"]))), float(np.max(np.abs(run["i"]))),
             bool(reversals), float(np.max(run["T_sensed"])))
    if not run.stop.reached:
        return ClampReport(run.stop.reason, False, *([None] * 9), *peaks)
    x = run.stop.state
    n = P.drivetrain.n
    F = boltm.force_from_angle(b, x["phi_2"])
    T = sensed_torque(run.stop.t, run.stop.x, run.loop)
    return ClampReport(run.stop.reason, True, run.stop.t, x["phi_2"], T, x["omega_2"], F,
                       boltm.stress(b, F), boltm.force_from_torque(b, T),
                       x["phi_1"] / n - x["phi_2"], x["phi_1"] - n * x["phi_2"], *peaks)


def steady_clamp_24V(P: Parameters, u: float | None = None):
    """Task 8: steady state of the clamping model (no friction) with a constant voltage.

    In steady state the motor is stalled against the bolt: its torque ``k_M u/R`` reaches the
    nut multiplied by ``n`` (carried by the transmission twist), and the nut angle is that
    torque over the bolt's rotational stiffness. Returns ``(T_nut [N·m], angle [rad],
    twist [rad])``.
    """
    u = P.U_max if u is None else u
    T = P.drivetrain.n * P.motor.k_M * u / P.motor.R
    return T, T / boltm.rotational_stiffness(dataclasses.replace(P.bolt, mu=0.0)), \
        dtm.static_twist(P.drivetrain, T)


def nut_damping_torque(P: Parameters) -> float:
    """The nut damper's torque ``d_j ω`` [N·m] at task 9's tightening speed.

    The sensed torque carries it on top of the thread torque while the nut turns.
    """
    return P.drivetrain.d_j * P.design.task09.omega_ref


def torque_at_speed(P: Parameters, omega_nut: float, u: float | None = None) -> float:
    """The sensed torque [N·m] the drive holds at a constant nut speed with the voltage ``u``.

    Default ``u``: the supply's ``U_max``, where the speed control ends. In steady state the
    motor at ``n·omega_nut`` draws ``(u - k_E n omega_nut)/R`` and its friction takes
    ``b n omega_nut``; the rest, times ``n``, is what the transmission passes to the nut side.
    At ``omega_nut = 0`` it is the stall torque of :func:`steady_clamp_24V`.
    """
    omega_nut = require("omega_nut", omega_nut, "nonnegative", "torque_at_speed")
    u = P.U_max if u is None else u
    m, n = P.motor, P.drivetrain.n
    w_m = n * omega_nut
    return float(n * (m.k_M * (u - m.k_E * w_m) / m.R - m.b * w_m))


def reduced_target(P: Parameters, fraction: float | None = None, mu: float | None = None) -> float:
    """Torque target [N·m] at which the bolt's equivalent stress is ``fraction`` of yield.

    Criterion (VDI 2230's utilisation of the yield point): the von Mises stress of the tension
    and of the torsion the thread torque puts into the bolt reaches ``fraction * R_p0.2`` at the
    friction ``mu`` (default: the lowest of the typical range, where a torque gives the largest
    force). The sensed torque at switch-off carries that thread torque plus the nut damping
    ``d_j omega_nut`` at the tightening speed (the nut is still turning); inertia torque is
    negligible at constant speed.
    """
    fraction = P.design.task10.yield_fraction if fraction is None else \
        require("fraction", fraction, "fraction", "reduced_target")
    mu = P.design.friction.low if mu is None else require("mu", mu, "friction", "reduced_target")
    b = dataclasses.replace(P.bolt, mu=mu)
    F = boltm.force_for_equivalent_stress(b, fraction * b.R_p02)
    return boltm.thread_torque(b, F) + nut_damping_torque(P)


@dataclass(frozen=True)
class Overrun:
    """What happens after the switch-off, until the self-locking nut stops."""

    mode: str                 # 'short' (winding shorted by the drive) or 'open'
    t_after: float            # time from switch-off to the nut's stop [s]
    angle_final: float        # nut angle when it stops [rad]
    overrun: float            # extra nut angle after the switch-off [rad]
    F_final: float            # bolt force then [N]
    stress_final: float       # tensile stress then [Pa]
    equivalent_final: float   # von Mises stress then (with the thread torque) [Pa]
    result: SimResult         # the coast-down


def after_switch_off(P: Parameters, run: LoopRun, mu: float, mode: str = "short",
                     t_max: float = 0.2) -> Overrun:
    """Coast-down after the torque switch-off, from the exact state at the stop.

    The drive stops supplying voltage. ``mode='short'``: it shorts the winding (u = 0), so the
    back-EMF brakes the motor; ``mode='open'``: it opens the winding (no current, no braking).
    The nut keeps turning on the energy in the rotating parts and the wound-up transmission
    until it stops; the thread is self-locking, so it stays there. The run ends when the nut
    speed reaches zero (a solver event).
    """
    if mode not in ("short", "open"):
        raise ValueError(f"after_switch_off: mode = {mode!r}: expected 'short' or 'open'")
    b = dataclasses.replace(P.bolt, mu=mu)
    m = P.motor if mode == "short" else dataclasses.replace(P.motor, R=P.motor.R * 1e9)
    A, _ = dtm.first_order_form(*dtm.mdk(m, P.drivetrain, boltm.nut_stiffness(b)))

    def rhs(t, x, _p):
        return A @ x

    w_nut = dtm.STATES.index(dtm.NUT_SPEED_STATE)

    def nut_stops(t, x, _p):
        return -x[w_nut]

    at_stop = run.stop.state
    x0 = np.array([at_stop[name] for name in dtm.STATES])
    if at_stop[dtm.NUT_SPEED_STATE] <= 0:
        raise ValueError("after_switch_off: the nut is not turning at the switch-off")
    res, stop = simulate_until(rhs, x0, t_max, None, dtm.STATES, event=nut_stops, n_out=801)
    if not stop.reached:
        raise RuntimeError(f"after_switch_off: the nut still turns after {t_max} s")
    angle = stop.state[dtm.NUT_ANGLE_STATE]
    F = boltm.force_from_angle(b, angle)
    return Overrun(mode, stop.t, angle, angle - at_stop[dtm.NUT_ANGLE_STATE], F,
                   boltm.stress(b, F), boltm.equivalent_stress(b, F), res)


def overruns(P: Parameters, run: LoopRun, mu: float) -> dict[str, Overrun]:
    """The coast-down after the switch-off with the winding shorted and open (task 10)."""
    return {mode: after_switch_off(P, run, mu, mode) for mode in ("short", "open")}


def fixed_final_equivalent_stress(P: Parameters, T_target: float, mu: float,
                                  gains: PIGains | None = None) -> float | None:
    """Von Mises stress [Pa] of the bolt after the overrun, the tool fixed (task 10).

    The worse of the winding shorted and open, after a clamping run with ``gains`` (default:
    the final task 10 design) to ``T_target`` at the friction ``mu``; None where the run does
    not reach the target. :func:`held_final_equivalent_stress` is the held tool's.
    """
    run = clamp_run(P, gains or P.clamp_final_gains, mu=mu, T_target=T_target)
    if not run.stop.reached:
        return None
    return max(o.equivalent_final for o in overruns(P, run, mu).values())


# --- Task 11: the tool held by the operator; task 12: energy -------------------------------------

def held_clamp_run(P: Parameters, gains: PIGains | None = None, mu: float | None = None,
                   T_target: float | None = None, t_max: float = 20.0, n_out: int = 2001,
                   energy: bool = False, method: str = "solver",
                   electrical_energy: bool = False) -> LoopRun:
    """Clamping with the 6th-order model: the operator holds the tool (task 11).

    Defaults: the final task 10 design — its gains, the design friction and the reduced target.
    ``method`` and ``electrical_energy`` (the exact route's ``∫ u i dt``, without the ledger)
    as in :func:`~nutrunner_lib.sim.loop.simulate_speed_loop`.
    """
    gains = gains or P.clamp_final_gains
    mu = P.bolt.mu if mu is None else mu
    T_target = P.design.task10.T_target_reduced if T_target is None else T_target
    b = dataclasses.replace(P.bolt, mu=mu)
    loop = make_held_speed_loop(P.motor, P.drivetrain, P.hold, gains, P.clamp_reference,
                                P.U_max, k_nut=boltm.nut_stiffness(b), T_target=T_target,
                                energy=energy, k_fric=boltm.friction_stiffness(b))
    return simulate_speed_loop(loop, t_max, n_out, method, electrical_energy)


def final_clamp_run(P: Parameters, energy: bool = False) -> LoopRun:
    """The task 10 design with the tool fixed (4th order), for comparison with task 11."""
    return clamp_run(P, P.clamp_final_gains, mu=P.bolt.mu,
                     T_target=P.design.task10.T_target_reduced, energy=energy)


#: The coordinates of the held tool once the self-locking nut holds still (after the overrun):
#: the tool angle and the motor angle relative to where the locked nut holds it.
LOCKED_NUT_STATES = ("theta", "psi", "omega_theta", "omega_m")


def locked_nut_matrix(P: Parameters) -> np.ndarray:
    """State matrix of the held tool with the nut locked, state :data:`LOCKED_NUT_STATES`.

    The winding is shorted (``u = 0``: the back-EMF brakes the motor); the transmission (twist
    ``theta + psi/n``) and the operator's spring swing the tool back.
    """
    m, d, h = P.motor, P.drivetrain, P.hold
    tw2 = np.array([1.0, 1.0 / d.n])
    M = np.diag([h.J, d.J_1])
    D = np.diag([h.d, m.b + m.k_M * m.k_E / m.R]) + d.d_t * np.outer(tw2, tw2)
    K = np.diag([h.k, 0.0]) + d.k_t * np.outer(tw2, tw2)
    return dtm.first_order_form(M, D, K, np.zeros((2, 1)))[0]


def locked_nut_state(P: Parameters, x) -> np.ndarray:
    """The locked-nut state from 6th-order states ``x`` (last axis in ``human.STATES`` order)."""
    x = np.asarray(x, float)
    k = {name: human.STATES.index(name) for name in human.STATES}
    return np.stack([x[..., k["theta"]], x[..., k["phi_m"]] - P.drivetrain.n * x[..., k["phi_n"]],
                     x[..., k["omega_theta"]], x[..., k["omega_m"]]], axis=-1)


def rebound(P: Parameters, run: LoopRun, t_end: float = 1.0, n: int = 2001,
            mu: float | None = None):
    """The held tool after the switch-off: overrun of the nut, then the tool's return.

    At the switch-off the drive shorts the winding (u = 0). Phase 1: the full 6th-order model
    (thread friction included) while the nut still turns forward, until its speed reaches zero
    (a solver event). Phase 2: the self-locking thread holds the nut there (it cannot turn back);
    the transmission and the operator's spring swing the tool back (coordinates ``theta`` and
    ``psi = phi_m - n phi_n,stop``, twist ``theta + psi/n``). Returns a SimResult from the
    switch-off on, with ``theta``, ``omega_theta``, ``twist``, ``T_spring`` (``k_t twist``) and
    ``phi_n``, plus ``info['t_nut_stop']``. ``mu`` is the thread friction of the run (default:
    the design value).
    """
    d = P.drivetrain
    b = dataclasses.replace(P.bolt, mu=P.bolt.mu if mu is None else mu)
    A6, _ = dtm.first_order_form(*human.mdk(P.motor, d, P.hold, boltm.nut_stiffness(b)))
    x0 = np.array([run.stop.state[name] for name in human.STATES])
    w_nut = human.STATES.index(human.NUT_SPEED_STATE)

    def nut_stops(t, x, _p):
        return -x[w_nut]

    res1, stop1 = simulate_until(lambda t, x, _p: A6 @ x, x0, t_end, None, human.STATES,
                                 event=nut_stops, n_out=max(n // 4, 50))
    x1 = stop1.state
    A2 = locked_nut_matrix(P)
    y0 = locked_nut_state(P, np.array([x1[name] for name in human.STATES]))
    t2 = np.linspace(0.0, max(t_end - stop1.t, 0.0), n)
    # the uniform samples by repeated squaring of one step's matrix exponential (exact)
    Y = propagate(A2, y0, t2[1] - t2[0], n - 1).T if t2[-1] > 0 else np.tile(y0, (n, 1)).T
    th = np.concatenate([res1["theta"], Y[0][1:]])
    wth = np.concatenate([res1["omega_theta"], Y[2][1:]])
    twist1 = res1["theta"] + res1["phi_m"] / d.n - res1["phi_n"]
    twist = np.concatenate([twist1, (Y[0] + Y[1] / d.n)[1:]])
    phi_n = np.concatenate([res1["phi_n"], np.full(n - 1, x1["phi_n"])])
    t = np.concatenate([res1.time, stop1.t + t2[1:]])
    return SimResult(t, {"theta": th, "omega_theta": wth, "twist": twist,
                         "T_spring": d.k_t * twist, "phi_n": phi_n},
                     ("theta", "omega_theta"), {"t_nut_stop": stop1.t,
                                                "phi_n_final": x1["phi_n"]})


def stop_violations(reached: bool, u_max: float, i_max: float, U_limit: float,
                    I_limit: float) -> list[str]:
    """The limits a torque-stopped run breaks, in plain language (for tables and tuners' flags).

    They are: the target not reached, the voltage at its limit, the current above its limit.
    """
    out = []
    if not reached:
        out.append("torque target not reached")
    if limits.voltage_reached(u_max, U_limit):
        out.append(f"voltage at the {U_limit:.3g} V limit")
    if limits.current_exceeded(i_max, I_limit):
        out.append(f"current {i_max:.3g} A exceeds {I_limit:.3g} A")
    return out


@dataclass(frozen=True)
class HeldReport:
    """Metrics of a clamping run with the operator holding the tool."""

    gains: PIGains
    reached: bool
    t_stop: float | None          # [s]; None if the target was not reached
    tool_angle_max: float         # largest |theta| [rad]
    twist_max: float              # largest |load-side twist| [rad]
    omega_nut_stop: float | None  # [rad/s]; None if the target was not reached
    u_max: float                  # [V]
    i_max: float                  # [A]
    U_limit: float
    I_limit: float
    r_operator: float             # lever arm of the operator's hand [m]
    reason: str = "target reached"

    @property
    def outcome(self) -> str:
        """One line: the switch-off time, or why there is none."""
        return f"switched off at {self.t_stop:.4g} s" if self.reached else self.reason

    @property
    def violations(self) -> list[str]:
        """The limits the run breaks, one message each: those of :func:`stop_violations`."""
        return stop_violations(self.reached, self.u_max, self.i_max, self.U_limit, self.I_limit)

    def rows(self):
        """The metrics as ``(name, value with its unit)`` pairs, for tables and the tuner.

        Returns
        -------
        list of (str, str)
            The gains, the largest tool angle (also as the travel at the operator's hand), the
            switch-off time and nut speed, the largest twist, and the peak voltage and current.
        """
        return [("k_p", f"{self.gains.k_p:.4g} V·s/rad"), ("k_i", f"{self.gains.k_i:.4g} V/rad"),
                ("tool angle, largest until switch-off",
                 f"{np.degrees(self.tool_angle_max):.3g}° "
                                        f"({self.tool_angle_max * self.r_operator * 1e3:.3g} mm "
                                        f"at the hand)"),
                ("switch-off time", f"{self.t_stop:.3g} s" if self.reached else self.reason),
                ("nut speed at switch-off", f"{self.omega_nut_stop:.3g} rad/s"
                 if self.reached else "-"),
                ("load-side twist, largest", f"{self.twist_max:.3g} rad"),
                ("peak voltage", f"{self.u_max:.3g} V"), ("peak current", f"{self.i_max:.3g} A")]


def held_report(P: Parameters, run: LoopRun) -> HeldReport:
    """Measure a held-tool clamping run."""
    reached = run.stop.reached
    return HeldReport(run.loop.gains, reached, run.stop.t if reached else None,
                      float(np.max(np.abs(run["theta"]))), float(np.max(np.abs(run["twist"]))),
                      run.stop.state[human.NUT_SPEED_STATE] if reached else None,
                      float(np.max(np.abs(run["u"]))), float(np.max(np.abs(run["i"]))),
                      P.U_max, P.I_max, P.operator.r, run.stop.reason)


def held_final_equivalent_stress(P: Parameters, T_target: float, mu: float) -> float:
    """Von Mises stress [Pa] of the bolt after the overrun, with the operator holding the tool."""
    b = dataclasses.replace(P.bolt, mu=mu)
    # the exact route: the same stop state to ~1e-8, 30x faster inside the bisection below
    run = held_clamp_run(P, mu=mu, T_target=T_target, method="exact")
    if not run.stop.reached:
        raise ValueError(f"held_final_equivalent_stress: target {T_target} N·m not reached")
    after = rebound(P, run, mu=mu)
    return boltm.equivalent_stress(b, boltm.force_from_angle(b, after.info["phi_n_final"]))


def held_target_for_criterion(P: Parameters, mu: float | None = None,
                              tol: float = 1e-3) -> float:
    """Torque target [N·m] at which the held tool, overrun included, just meets the criterion.

    The task 10 criterion is the yield fraction of the equivalent stress, here at the friction
    ``mu`` (default: the lowest of the range). Bisection on simulations, to ``tol`` [N·m].
    """
    mu = P.design.friction.low if mu is None else \
        require("mu", mu, "friction", "held_target_for_criterion")
    tol = require("tol", tol, "positive", "held_target_for_criterion")
    limit = P.design.task10.yield_fraction * P.bolt.R_p02
    T_red = P.design.task10.T_target_reduced
    lo, hi = 0.5 * T_red, 1.5 * T_red
    while hi - lo > tol:
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if held_final_equivalent_stress(P, mid, mu) <= limit else (lo, mid)
    return lo


@dataclass(frozen=True)
class AsAsked:
    """Task 10 as the assignment asks it: the torque target that brings the tension to yield.

    At the model's friction: the sensed torque at switch-off ``T_target`` [N·m] at which the
    bolt's tensile stress ``stress`` [Pa] is ``fraction`` of ``R_p0.2``, the nut angle
    ``angle`` [rad] there, and the run that switches off at it.
    """

    T_target: float
    angle: float
    stress: float
    fraction: float
    mu: float
    run: LoopRun


def target_as_asked(P: Parameters, fraction: float | None = None, mu: float | None = None,
                    gains: PIGains | None = None, tol: float = 1e-9) -> AsAsked:
    """The torque target at which the tensile stress at switch-off is ``fraction`` of yield.

    The assignment's criterion: the bolt's tensile stress close to its yield strength —
    ``fraction`` (default: the design's yield fraction) times ``R_p0.2`` in tension, at the
    friction ``mu`` (default: the model's, ``bolt.mu``), with the controller ``gains`` (default:
    the final task 10 design). The nut angle for that force is fixed by the bolt; the target is
    the sensed torque when the nut gets there, found by secant steps on simulated runs (the
    sensed torque includes the nut damping at the speed of the switch-off). ``tol`` is the
    relative tolerance on the angle.
    """
    fraction = P.design.task10.yield_fraction if fraction is None else \
        require("fraction", fraction, "fraction", "target_as_asked")
    mu = P.bolt.mu if mu is None else require("mu", mu, "friction", "target_as_asked")
    gains = gains or P.clamp_final_gains
    b = dataclasses.replace(P.bolt, mu=mu)
    F = fraction * b.R_p02 * b.A_s
    angle = boltm.angle_from_force(b, F)

    def angle_at(T):
        # the exact route: its stop is exact to rounding, so the secant steps see no solver
        # tolerance (the solver route's stop agrees to ~1e-10, a test), at a twentieth of the time
        run = clamp_run(P, gains, mu=mu, T_target=T, method="exact")
        if not run.stop.reached:
            raise ValueError(f"target_as_asked: a target of {T:.4g} N·m is not reached "
                             f"({run.stop.reason})")
        return run.stop.state[dtm.NUT_ANGLE_STATE] - angle, run

    T0 = boltm.thread_torque(b, F) + nut_damping_torque(P)
    T1 = 1.02 * T0
    g0, run = angle_at(T0)
    g1, run = angle_at(T1)
    for _ in range(20):
        if abs(g1) <= tol * angle or g1 == g0:
            break
        T0, T1, g0 = T1, T1 - g1 * (T1 - T0) / (g1 - g0), g1
        g1, run = angle_at(T1)
    else:
        raise RuntimeError("target_as_asked: the secant steps did not converge")
    phi = run.stop.state[dtm.NUT_ANGLE_STATE]
    return AsAsked(T1, phi, boltm.stress(b, boltm.force_from_angle(b, phi)), fraction, mu, run)
