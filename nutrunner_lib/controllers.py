"""Speed controllers. Task 3: P and PD control of the motor speed.

The PD law of the assignment feeds back the measured speed and acceleration::

    u = k_p (omega_ref - omega) - k_d * domega/dt

Because ``domega/dt = (k_M i - b omega)/J``, the derivative term feeds back the current through
``k_d k_M / J`` [V/A]: in the damping (first-order) term of the closed loop's characteristic
polynomial it acts like an extra series resistance of that size, which is the hint's starting
point for ``k_d`` (:func:`kd_resistance_equivalent`). Unlike a real resistance it leaves the
static gain unchanged (its ``k_d b omega / J`` part cancels the extra ``R b``). The closed loop is
second order with no zero, so its step response overshoots if and only if its poles are complex
(:func:`kd_critical`).
"""
from __future__ import annotations

from dataclasses import dataclass

from ._lazy import ct
import numpy as np

from .blockdiagram import BlockDiagram, gain, summer
from .checks import ParameterError, check_dataclass, check_ranges, require
from .metrics import StepMetrics, step_metrics
from .motor import MotorParams, block_diagram, matrices
from .simulate import SimResult, simulate_lti, time_grid

__all__ = ["PDGains", "pd_block_diagram", "pd_state_space", "pd_characteristic",
           "kd_critical", "kp_critical_p_only", "kd_resistance_equivalent", "kp_voltage_limit",
           "pd_steady_state", "simulate_pd", "PDReport", "evaluate_pd", "pd_reduced_state_space",
           "PIGains", "SmoothRamp", "SpeedLoop", "make_speed_loop", "speed_loop_rhs",
           "sensed_torque", "simulate_speed_loop", "METHODS", "LoopRun", "pi_by_cancellation"]

#: Sane ranges of the PD gains; outside them a value is almost surely a unit mistake.
KP_RANGE = (0.0, 1e3)      # [V·s/rad]
KD_RANGE = (0.0, 1.0)      # [V·s²/rad]


@dataclass(frozen=True)
class PDGains:
    """Gains of the speed PD controller.

    Parameters
    ----------
    k_p : float
        Proportional gain [V·s/rad] (volts per rad/s of speed error).
    k_d : float
        Derivative gain on the measured acceleration [V·s²/rad]; 0 gives a P controller.
    """

    k_p: float
    k_d: float = 0.0

    def __post_init__(self):
        check_dataclass(self, {"k_p": "positive", "k_d": "nonnegative"})
        check_ranges(self, {"k_p": KP_RANGE, "k_d": KD_RANGE})


def pd_block_diagram(p: MotorParams, gains: PDGains) -> BlockDiagram:
    """The motor's block diagram with the PD speed controller wired around it.

    Input ``omega_ref`` [rad/s]; outputs ``omega``, ``u``, ``i``, ``alpha``.
    """
    plant = block_diagram(p)
    controller = (
        summer("sum_e", ["omega_ref", "-omega"], "e", pos=(-3.4, 0.0)),
        gain("k_p", "e", "u_p", gains.k_p, r"$k_p$", pos=(-2.3, 0.0)),
        gain("k_d", "alpha", "u_d", gains.k_d, r"$k_d$", pos=(0.0, 1.3), flip=True),
        summer("sum_pd", ["u_p", "-u_d"], "u", pos=(-1.0, 0.0)),
    )
    return plant.extend("DC motor with PD speed control", controller, ("omega_ref",),
                        ("omega", "u", "i", "alpha"), input_pos={"omega_ref": (-4.6, 0.0)},
                        lanes={("omega", "sum_e"): -3.4})


def pd_state_space(p: MotorParams, gains: PDGains) -> ct.StateSpace:
    """Closed loop in state space, derived by substituting the control law into the motor's
    matrices. Input ``omega_ref``; outputs ``i, alpha, omega, u``."""
    A, B, C, _ = matrices(p)
    K = gains.k_p * C[2] + gains.k_d * C[1]          # u = k_p r - K x
    A_cl = A - B @ K[None, :]
    B_cl = B * gains.k_p
    alpha_row = C[1]
    C_cl = np.vstack([[1.0, 0.0], alpha_row, [0.0, 1.0], -K])
    D_cl = np.array([[0.0], [0.0], [0.0], [gains.k_p]])
    return ct.ss(A_cl, B_cl, C_cl, D_cl, inputs=["omega_ref"],
                 outputs=["i", "alpha", "omega", "u"], states=["i", "omega"], name="pd_loop")


def pd_reduced_state_space(p: MotorParams, gains: PDGains) -> ct.StateSpace:
    """The PD loop around the *reduced* motor (L = 0), for judging the reduction in closed loop.

    With ``i = (u - k_E omega)/R`` the loop is first order:
    ``(J + k_M k_d/R) omega' = k_M k_p/R omega_ref - (k_M (k_p + k_E)/R + b) omega``.
    Outputs ``i, alpha, omega, u``.
    """
    Jeff = p.J + p.k_M * gains.k_d / p.R
    a = -(p.k_M * (gains.k_p + p.k_E) / p.R + p.b) / Jeff
    bb = p.k_M * gains.k_p / p.R / Jeff
    # u = k_p (r - omega) - k_d alpha, alpha = a omega + bb r, i = (u - k_E omega)/R
    u_x, u_r = -gains.k_p - gains.k_d * a, gains.k_p - gains.k_d * bb
    C = np.array([[(u_x - p.k_E) / p.R], [a], [1.0], [u_x]])
    D = np.array([[u_r / p.R], [bb], [0.0], [u_r]])
    return ct.ss([[a]], [[bb]], C, D, inputs=["omega_ref"],
                 outputs=["i", "alpha", "omega", "u"], states=["omega"], name="pd_loop_reduced")


def pd_characteristic(p: MotorParams, gains: PDGains) -> np.ndarray:
    """Closed-loop characteristic polynomial ``[a2, a1, a0]`` (closed form).

    ``L J s^2 + (L b + R J + k_d k_M) s + R b + k_M (k_E + k_p)``.
    """
    return np.array([p.L * p.J, p.L * p.b + p.R * p.J + gains.k_d * p.k_M,
                     p.R * p.b + p.k_M * (p.k_E + gains.k_p)])


def kd_critical(p: MotorParams, k_p: float) -> float:
    """Smallest ``k_d`` [V·s²/rad] giving real closed-loop poles (no overshoot) for ``k_p``."""
    k_p = require("k_p", k_p, "nonnegative", "kd_critical")
    a0 = p.R * p.b + p.k_M * (p.k_E + k_p)
    kd = (2.0 * np.sqrt(p.L * p.J * a0) - p.L * p.b - p.R * p.J) / p.k_M
    return max(0.0, float(kd))


def kp_critical_p_only(p: MotorParams) -> float:
    """Largest P gain [V·s/rad] before the P-controlled loop gets complex poles (overshoot)."""
    a1 = p.L * p.b + p.R * p.J
    return float((a1 ** 2 / (4.0 * p.L * p.J) - p.R * p.b) / p.k_M - p.k_E)


def kd_resistance_equivalent(p: MotorParams) -> float:
    """``k_d = R J / k_M`` [V·s²/rad]: derivative damping equal to the winding resistance's."""
    return p.R * p.J / p.k_M


def kp_voltage_limit(U_max: float, omega_ref: float) -> float:
    """Largest ``k_p`` [V·s/rad] whose voltage at the step, ``k_p omega_ref``, stays <= U_max.

    At t = 0+ the speed and (with inductance) the acceleration are still zero, so the voltage
    is ``k_p omega_ref``; afterwards both feedback terms lower it while the speed rises.
    """
    return require("U_max", U_max) / require("omega_ref", omega_ref)


def pd_steady_state(p: MotorParams, gains: PDGains, omega_ref: float) -> float:
    """Closed-form steady speed [rad/s]: ``k_p k_M omega_ref / (R b + k_M (k_E + k_p))``."""
    return gains.k_p * p.k_M * omega_ref / pd_characteristic(p, gains)[2]


def simulate_pd(p: MotorParams, gains: PDGains, omega_ref: float, t=None,
                diagram: bool = False) -> SimResult:
    """Step response of the PD loop to ``omega_ref`` [rad/s].

    Parameters
    ----------
    diagram : bool
        If true, simulate the block-diagram model (``interconnect``); otherwise the closed-loop
        state space (the same physics, faster to build — used by the tuning sliders).
    """
    omega_ref = require("omega_ref", omega_ref, "finite", "simulate_pd")
    if t is None:
        t = time_grid(15.0 * settling_estimate(p, gains), 3001)
    sys = pd_block_diagram(p, gains).system() if diagram else pd_state_space(p, gains)
    res = simulate_lti(sys, t, omega_ref)
    res.signals["omega_ref"] = np.full_like(res.time, omega_ref)
    return res


def settling_estimate(p: MotorParams, gains: PDGains) -> float:
    """A time scale [s] long enough to see the closed loop settle: 1/|slowest pole|."""
    roots = np.roots(pd_characteristic(p, gains))
    return float(1.0 / np.min(np.abs(roots.real)))


@dataclass(frozen=True)
class PDReport:
    """What a PD design achieves, with the limits it is judged against."""

    gains: PDGains
    speed: StepMetrics
    u_max: float             # largest |voltage| [V]
    i_max: float             # largest |current| [A]
    U_limit: float
    I_limit: float

    @property
    def violations(self) -> list[str]:
        """Plain-language list of the limits this design breaks (empty if none)."""
        out = []
        if self.u_max > self.U_limit * (1 + 1e-9):
            out.append(f"voltage {self.u_max:.3g} V exceeds the {self.U_limit:.3g} V limit")
        if self.i_max > self.I_limit * (1 + 1e-9):
            out.append(f"current {self.i_max:.3g} A exceeds the {self.I_limit:.3g} A limit")
        if self.speed.overshoot_pct > 1e-6:
            out.append(f"overshoot {self.speed.overshoot_pct:.3g} %")
        return out

    def rows(self) -> list[tuple[str, str]]:
        """The metrics as (name, formatted value) pairs, for tables and the tuning panel."""
        sp = self.speed
        return [("k_p", f"{self.gains.k_p:.4g} V·s/rad"),
                ("k_d", f"{self.gains.k_d:.4g} V·s²/rad"),
                ("overshoot", f"{sp.overshoot_pct:.3g} %"),
                ("rise time 10–90 %", f"{sp.rise_time * 1e3:.3g} ms"),
                ("settling time (2 %)", f"{sp.settling_time * 1e3:.3g} ms"),
                ("final speed", f"{sp.final:.4g} rad/s"),
                ("steady-state error", f"{sp.ss_error:.3g} rad/s"),
                ("peak voltage", f"{self.u_max:.3g} V (limit {self.U_limit:.3g} V)"),
                ("peak current", f"{self.i_max:.3g} A (limit {self.I_limit:.3g} A)")]


def evaluate_pd(p: MotorParams, gains: PDGains, omega_ref: float, U_limit: float,
                I_limit: float, t=None, diagram: bool = False) -> PDReport:
    """Simulate the PD loop and measure it: overshoot, rise/settling time, peak u and i.

    Overshoot is measured against the loop's own final value (closed form), not against the
    reference: a PD loop has a steady-state error, reported separately.
    """
    res = simulate_pd(p, gains, omega_ref, t, diagram=diagram)
    final = pd_steady_state(p, gains, omega_ref)
    speed = step_metrics(res.time, res["omega"], reference=omega_ref, final=final)
    return PDReport(gains, speed, float(np.max(np.abs(res["u"]))),
                    float(np.max(np.abs(res["i"]))), float(U_limit), float(I_limit))


# --- Tasks 7-10: PI speed control of the drive train, with saturation and a torque stop -------

KI_RANGE = (0.0, 1e5)      # [V/rad]


@dataclass(frozen=True)
class PIGains:
    """Gains of the PI speed controller on the motor speed.

    Parameters
    ----------
    k_p : float
        Proportional gain [V·s/rad].
    k_i : float
        Integral gain [V/rad]; 0 gives a P controller.
    """

    k_p: float
    k_i: float = 0.0

    def __post_init__(self):
        check_dataclass(self, {"k_p": "positive", "k_i": "nonnegative"})
        check_ranges(self, {"k_p": KP_RANGE, "k_i": KI_RANGE})


@dataclass(frozen=True)
class SmoothRamp:
    """A reference that accelerates smoothly from 0 to ``final`` in ``t_acc``, then holds.

    ``r(t) = final (tau - sin(2 pi tau)/(2 pi))`` with ``tau = t/t_acc``: the acceleration
    ``final/t_acc (1 - cos(2 pi tau))`` starts and ends at zero (no jerk step), peaking at
    ``2 final/t_acc`` halfway.

    Parameters
    ----------
    final : float
        Final value [rad/s].
    t_acc : float
        Duration of the acceleration [s].
    """

    final: float
    t_acc: float

    def __post_init__(self):
        check_dataclass(self, {"final": "finite", "t_acc": "positive"})

    def __call__(self, t):
        tau = np.clip(np.asarray(t, float) / self.t_acc, 0.0, 1.0)
        return self.final * (tau - np.sin(2 * np.pi * tau) / (2 * np.pi))

    def rate(self, t):
        """Time derivative of the reference [rad/s²]."""
        tau = np.clip(np.asarray(t, float) / self.t_acc, 0.0, 1.0)
        inside = (np.asarray(t, float) > 0) & (np.asarray(t, float) < self.t_acc)
        return np.where(inside, self.final / self.t_acc * (1 - np.cos(2 * np.pi * tau)), 0.0)


@dataclass(frozen=True)
class SpeedLoop:
    """A PI speed loop around the 4th-order drive train (plant matrices precomputed).

    The controller reads the motor speed ``omega_1`` and commands the voltage
    ``u_c = k_p e + k_i z`` with ``e = r - omega_1`` and ``z`` the integral state (a state of
    the simulation). The applied voltage is ``u = clip(u_c, -U_max, U_max)``.

    Anti-windup by back-calculation (Åström & Hägglund): ``z' = e + (u - u_c)/k_p``. While the
    output is within its limits ``u = u_c`` and this is plain integration; while it saturates,
    the difference pulls ``z`` back, with the integral time ``k_p/k_i`` as tracking time, so the
    integrator settles where the controller output sits at the limit instead of winding up. The
    right-hand side stays continuous (unlike freezing the integrator, which chatters at the
    switching boundary and stalls a stiff solver).
    """

    A: np.ndarray            # plant state matrix (n x n)
    B: np.ndarray            # plant input matrix (n x 1), per volt
    C: np.ndarray            # output rows, named by output_names
    D: np.ndarray
    gains: PIGains
    reference: SmoothRamp    # measured-speed reference [rad/s, motor shaft]
    U_max: float             # [V]
    T_target: float = np.inf  # sensed torque at which the tool switches off [N·m]
    anti_windup: bool = True
    state_names: tuple = ("phi_1", "phi_2", "omega_1", "omega_2")
    output_names: tuple = ("phi_1", "phi_2", "omega_1", "omega_2", "twist", "T_sensed", "i")
    speed_index: int = 2     # plant state the speed sensor measures
    nut_speed_index: int = 3  # plant state of the nut speed (reversal watch)
    energy: object = None    # energy.EnergyModel: integrate the ledger as extra states

    @property
    def n_plant(self) -> int:
        return self.A.shape[0]

    @property
    def torque_row(self) -> np.ndarray:
        return self.C[self.output_names.index("T_sensed")]

    @property
    def loop_state_names(self) -> tuple:
        extra = tuple(self.energy.names) if self.energy is not None else ()
        return tuple(self.state_names) + ("z",) + extra


def make_speed_loop(m, dt, gains: PIGains, reference: SmoothRamp, U_max: float,
                    k_nut: float = 0.0, T_target: float = np.inf, anti_windup=True,
                    energy: bool = False, k_fric: float = 0.0) -> SpeedLoop:
    """Assemble a :class:`SpeedLoop` for the rundown (``k_nut = 0``) or the clamping phase.

    ``k_nut`` is the whole stiffness on the nut angle; ``k_fric`` the part of it that is thread
    friction (dissipated, not stored) — it matters only for the energy ledger (``energy=True``).
    """
    from . import drivetrain as dtm
    from .energy import EnergyModel

    A, B = dtm.first_order_form(*dtm.mdk(m, dt, k_nut))
    C, D = dtm.output_matrices(m, dt)
    U_max = require("U_max", U_max, "positive", "make_speed_loop")
    if not (T_target > 0):
        raise ValueError(f"make_speed_loop: T_target = {T_target!r}: expected a torque > 0 "
                         f"[N·m] (or inf for no stop)")
    model = EnergyModel.from_parts(m, *dtm.energy_parts(m, dt, k_nut - k_fric, k_fric),
                                   motor_index=0) if energy else None
    return SpeedLoop(A, B, C, D, gains, reference, U_max, float(T_target), anti_windup,
                     energy=model)


def _control(t, x, L: SpeedLoop):
    e = L.reference(t) - x[L.speed_index]
    u_c = L.gains.k_p * e + L.gains.k_i * x[L.n_plant]
    u = np.clip(u_c, -L.U_max, L.U_max)
    return e, u_c, u


def speed_loop_rhs(t, x, L: SpeedLoop):
    """``dx/dt`` of the closed loop: plant states, the integral state ``z``, energy states."""
    n = L.n_plant
    e, u_c, u = _control(t, x, L)
    dq = L.A @ x[:n] + L.B[:, 0] * u
    dz = e + (u - u_c) / L.gains.k_p if L.anti_windup else e
    if L.energy is None:
        return np.append(dq, dz)
    return np.concatenate([dq, [dz], L.energy.powers(x[:n], u)])


def sensed_torque(t, x, L: SpeedLoop):
    """Torque in the transducer after the planetary gear [N·m]: ``k_t twist + d_t twist'``."""
    return float(L.torque_row @ x[:L.n_plant])


def torque_event(t, x, L: SpeedLoop):
    """Zero when the sensed torque reaches the switch-off target."""
    return sensed_torque(t, x, L) - L.T_target


def nut_reversal(t, x, L: SpeedLoop):
    """Zero when the nut speed changes sign (the one-directional friction model then fails)."""
    return x[L.nut_speed_index]


@dataclass(frozen=True)
class LoopRun:
    """A closed-loop run: named signals, how it stopped, and the loop it ran."""

    result: SimResult
    stop: object             # simulate.Stop
    loop: SpeedLoop

    def __getitem__(self, name):
        return self.result[name]


#: The two routes of :func:`simulate_speed_loop`.
METHODS = ("solver", "exact")


def simulate_speed_loop(L: SpeedLoop, t_max: float, n_out: int = 2001,
                        method: str = "solver") -> LoopRun:
    """Run the loop from rest until the torque target is reached or ``t_max`` [s] passes.

    ``method="solver"`` (default) integrates the right-hand side with the workbook's solver
    (:data:`~nutrunner_lib.simulate.SOLVER`) and ``n_out`` uniform samples; ``"exact"`` uses
    :func:`nutrunner_lib.exact.simulate_exact` — the loop's linear modes advanced by their
    matrix exponentials, the events located on the exact solution; about 20x faster (the
    sliders use it), no energy states. The two agree to about 1e-8 (a test).

    Signals: the loop states, ``u`` (applied) and ``u_c`` (commanded) [V], ``omega_ref`` [rad/s
    at the motor], every plant output (``twist`` [rad], ``T_sensed`` [N·m], ``i`` [A], ...) and
    ``omega_nut`` [rad/s]; with an energy model also the ledger's energies [J]. ``run.stop``
    gives the stop reason, time and state; reversals of the nut are in
    ``run.result.info['watch']``.
    """
    from .simulate import simulate_until

    if method not in METHODS:
        raise ParameterError(f"simulate_speed_loop: method = {method!r}: expected one of "
                             f"{METHODS}")
    if method == "exact":
        from .exact import simulate_exact

        return simulate_exact(L, t_max)
    n = L.n_plant
    names = L.loop_state_names
    event = torque_event if np.isfinite(L.T_target) else None
    x0 = np.zeros(len(names))
    res, stop = simulate_until(speed_loop_rhs, x0, t_max, L, names, event=event,
                               watch=(nut_reversal,), n_out=n_out)
    X = res.states
    r = L.reference(res.time)
    e = r - X[L.speed_index]
    u_c = L.gains.k_p * e + L.gains.k_i * X[n]
    u = np.clip(u_c, -L.U_max, L.U_max)
    Y = L.C @ X[:n] + L.D @ u[None, :]
    sig = dict(res.signals)
    sig.update({"omega_ref": r, "e": e, "u_c": u_c, "u": u, "omega_nut": X[L.nut_speed_index]})
    sig.update({name: Y[k] for k, name in enumerate(L.output_names) if name not in sig})
    return LoopRun(SimResult(res.time, sig, res.state_names, res.info), stop, L)


def pi_by_cancellation(K: float, tau: float, tau_cl: float) -> PIGains:
    """PI gains that cancel a first-order plant's pole and set the closed-loop time constant.

    For a plant ``K/(tau s + 1)`` [rad/s per V], ``k_i/k_p = 1/tau`` puts the controller's zero
    on the plant's pole; the loop is then ``1/(tau_cl s + 1)`` with ``tau_cl = tau/(K k_p)``.
    """
    K = require("K", K, "positive", "pi_by_cancellation")
    tau = require("tau", tau, "positive", "pi_by_cancellation")
    tau_cl = require("tau_cl", tau_cl, "positive", "pi_by_cancellation")
    k_p = tau / (K * tau_cl)
    return PIGains(k_p, k_p / tau)
