"""PI speed control of the drive train (tasks 7-11): gains, reference, the loop and its rules.

The loop of :class:`SpeedLoop` reads the motor speed, commands a voltage through a PI law with
back-calculation anti-windup and a saturation at the supply voltage, and switches off at a
sensed torque. It is assembled here around either plant — the 4th-order drive train with the
tool fixed (:func:`make_speed_loop`) or the 6th-order model with the operator holding the tool
(:func:`make_held_speed_loop`) — and simulated by
:func:`nutrunner_lib.sim.loop.simulate_speed_loop`.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from ..checks import ParameterError, check_dataclass, checked, require
from ..models import drivetrain as dtm
from ..models import human
from ..models.drivetrain import DrivetrainParams
from ..models.energy import EnergyModel
from ..models.human import HoldParams
from ..models.motor import MotorParams
from .limits import GAIN_SANITY, SPEED_RESOLUTION

__all__ = ["PIGains", "SmoothRamp", "LinearRamp", "SpeedLoop", "make_speed_loop",
           "make_held_speed_loop",
           "control_law", "speed_loop_rhs", "sensed_torque", "torque_event", "nut_reversal",
           "pi_by_cancellation"]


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

    k_p: float = checked("positive", sane=GAIN_SANITY["k_p"])
    k_i: float = checked("nonnegative", default=0.0, sane=GAIN_SANITY["k_i"])

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class _Ramp:
    """A reference that rises from 0 to ``final`` in ``t_acc``, then holds (the shared part).

    A subclass gives the rise's shape ``_shape(tau)`` (0 at ``tau = 0``, 1 at ``tau = 1``) and
    its slope ``_slope(tau)`` over ``tau = t/t_acc``.

    Parameters
    ----------
    final : float
        Final value [rad/s].
    t_acc : float
        Duration of the acceleration [s].
    """

    final: float = checked("finite")
    t_acc: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)

    def __call__(self, t):
        """The reference at time ``t``.

        Parameters
        ----------
        t : float or array_like
            Time [s]; before 0 the reference is 0, after ``t_acc`` it is ``final``.

        Returns
        -------
        float or numpy.ndarray
            The reference [rad/s], of the shape of ``t``.
        """
        if isinstance(t, float):            # a solver's time (float or numpy's float64)
            tau = t / self.t_acc              # clipped as np.clip does, without its overhead
            return self.final * self._shape(0.0 if tau < 0.0 else 1.0 if tau > 1.0 else tau)
        return self.final * self._shape(np.clip(np.asarray(t, float) / self.t_acc, 0.0, 1.0))

    def rate(self, t):
        """Time derivative of the reference [rad/s²]; 0 before and after the rise."""
        t = np.asarray(t, float)
        tau = np.clip(t / self.t_acc, 0.0, 1.0)
        return np.where((t > 0) & (t < self.t_acc), self.final / self.t_acc * self._slope(tau),
                        0.0)


@dataclass(frozen=True)
class SmoothRamp(_Ramp):
    """A reference that accelerates smoothly from 0 to ``final`` in ``t_acc``, then holds.

    ``r(t) = final (tau - sin(2 pi tau)/(2 pi))`` with ``tau = t/t_acc``: the acceleration
    ``final/t_acc (1 - cos(2 pi tau))`` starts and ends at zero (no jerk step), peaking at
    ``2 final/t_acc`` halfway.

    ``final`` [rad/s] and ``t_acc`` [s] as for every ramp (``_Ramp``).
    """

    #: Weight of the sine term of the exact route's exosystem (:mod:`nutrunner_lib.sim.exact`).
    sine_weight = 1.0

    @staticmethod
    def _shape(tau):
        return tau - np.sin(2 * np.pi * tau) / (2 * np.pi)

    @staticmethod
    def _slope(tau):
        return 1 - np.cos(2 * np.pi * tau)


@dataclass(frozen=True)
class LinearRamp(_Ramp):
    """The assignment's reference: a constant acceleration to ``final`` in ``t_acc``, then hold.

    ``r(t) = final t/t_acc`` up to ``t_acc``, then ``final`` (the ramp-then-constant block of
    the exercise's *Components.mdl*). Its acceleration jumps at both ends of the ramp, unlike
    :class:`SmoothRamp`'s; both reach the same speed in the same time.

    ``final`` [rad/s] and ``t_acc`` [s] as for every ramp (``_Ramp``).
    """

    #: Weight of the sine term of the exact route's exosystem (:mod:`nutrunner_lib.sim.exact`):
    #: 0, the ramp is the exosystem's linear part alone.
    sine_weight = 0.0

    @staticmethod
    def _shape(tau):
        return tau

    @staticmethod
    def _slope(tau):
        return np.ones_like(tau)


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
    reference: SmoothRamp | LinearRamp   # measured-speed reference [rad/s, motor shaft]
    U_max: float             # [V]
    T_target: float = np.inf  # sensed torque at which the tool switches off [N·m]
    anti_windup: bool = True
    state_names: tuple = dtm.STATES
    output_names: tuple = dtm.OUTPUTS
    speed_state: str = dtm.SPEED_STATE          # the plant state the speed sensor measures
    nut_angle_state: str = dtm.NUT_ANGLE_STATE  # the nut angle (the bolt's stretch)
    nut_speed_state: str = dtm.NUT_SPEED_STATE  # the nut speed (reversal watch)
    energy: EnergyModel | None = None           # integrate the ledger as extra states

    def __post_init__(self):
        for name in (self.speed_state, self.nut_angle_state, self.nut_speed_state):
            if name not in self.state_names:
                raise ParameterError(f"SpeedLoop: state {name!r} is not one of the plant's "
                                     f"states {list(self.state_names)}")
        if len(self.state_names) != self.A.shape[0]:
            raise ParameterError(f"SpeedLoop: {len(self.state_names)} state names for a plant "
                                 f"of order {self.A.shape[0]}")

    @property
    def n_plant(self) -> int:
        """Order of the plant: the number of plant states, before ``z`` in the loop state."""
        return self.A.shape[0]

    @property
    def speed_index(self) -> int:
        """Index of the measured speed in the loop state."""
        return self.state_names.index(self.speed_state)

    @property
    def nut_angle_index(self) -> int:
        """Index of the nut angle (the bolt's stretch) in the loop state."""
        return self.state_names.index(self.nut_angle_state)

    @property
    def nut_speed_index(self) -> int:
        """Index of the nut speed (watched for a reversal) in the loop state."""
        return self.state_names.index(self.nut_speed_state)

    @property
    def integral_index(self) -> int:
        """Index of the controller's integral state ``z`` in the loop state."""
        return self.n_plant

    @property
    def torque_row(self) -> np.ndarray:
        """Output row of the sensed torque: ``T_sensed = torque_row @ q`` [N·m]."""
        return self.C[self.output_names.index("T_sensed")]

    @property
    def loop_state_names(self) -> tuple:
        """Names of the loop state: the plant states, ``z``, then any energy-ledger states."""
        extra = tuple(self.energy.names) if self.energy is not None else ()
        return tuple(self.state_names) + ("z",) + extra


def make_speed_loop(m: MotorParams, dt: DrivetrainParams, gains: PIGains, reference: SmoothRamp,
                    U_max: float, k_nut: float = 0.0, T_target: float = np.inf, anti_windup=True,
                    energy: bool = False, k_fric: float = 0.0) -> SpeedLoop:
    """Assemble a :class:`SpeedLoop` for the rundown (``k_nut = 0``) or the clamping phase.

    ``k_nut`` is the whole stiffness on the nut angle; ``k_fric`` the part of it that is thread
    friction (dissipated, not stored) — it matters only for the energy ledger (``energy=True``).
    """
    A, B = dtm.first_order_form(*dtm.mdk(m, dt, k_nut))
    C, D = dtm.output_matrices(m, dt)
    U_max = require("U_max", U_max, "positive", "make_speed_loop")
    _check_target(T_target, "make_speed_loop")
    model = EnergyModel.from_parts(m, *dtm.energy_parts(m, dt, k_nut - k_fric, k_fric),
                                   motor_index=0) if energy else None
    return SpeedLoop(A, B, C, D, gains, reference, U_max, float(T_target), anti_windup,
                     energy=model)


def _check_target(T_target, where):
    if isinstance(T_target, bool) or not isinstance(T_target, numbers.Real) or \
            not T_target > 0:
        raise ParameterError(f"{where}: T_target = {T_target!r}: expected a torque > 0 [N·m] "
                             f"(or inf for no stop)")


def control_law(t, x, L: SpeedLoop):
    """Speed error ``e``, commanded voltage ``u_c`` and applied (clipped) voltage ``u``.

    They are those for the loop state ``x`` at time ``t`` (plant states then ``z``; arrays of
    states in columns work too).
    """
    e = L.reference(t) - x[L.speed_index]
    u_c = L.gains.k_p * e + L.gains.k_i * x[L.integral_index]
    if isinstance(u_c, float):                # one state: the solver's many calls
        return e, u_c, -L.U_max if u_c < -L.U_max else L.U_max if u_c > L.U_max else u_c
    return e, u_c, np.clip(u_c, -L.U_max, L.U_max)


def speed_loop_rhs(t, x, L: SpeedLoop):
    """``dx/dt`` of the closed loop: plant states, the integral state ``z``, energy states."""
    n = L.n_plant
    e, u_c, u = control_law(t, x, L)
    dz = e + (u - u_c) / L.gains.k_p if L.anti_windup else e
    if L.energy is None:
        # the solver's many calls: the state's rate written into one new array (np.append
        # ravels and concatenates); of the state's type (a complex step differentiates too)
        out = np.empty(n + 1, np.result_type(L.A, x))
        np.matmul(L.A, x[:n], out=out[:n])
        out[:n] += L.B[:, 0] * u
        out[n] = dz
        return out
    dq = L.A @ x[:n] + L.B[:, 0] * u
    return np.concatenate([dq, [dz], L.energy.powers(x[:n], u)])


def sensed_torque(t, x, L: SpeedLoop):
    """Torque in the transducer after the planetary gear [N·m]: ``k_t twist + d_t twist'``."""
    return float(L.torque_row @ x[:L.n_plant])


def torque_event(t, x, L: SpeedLoop):
    """Zero when the sensed torque reaches the switch-off target."""
    return sensed_torque(t, x, L) - L.T_target


def nut_reversal(t, x, L: SpeedLoop):
    """Zero when the nut turns backwards (the one-directional friction model then fails).

    Backwards beyond the simulations' round-off (:data:`~.limits.SPEED_RESOLUTION`): a nut
    starting from rest sits at a speed of 1e-11 rad/s for a while under a slow reference
    ramp, where the solver's error changes its sign without any reversal.
    """
    return x[L.nut_speed_index] + SPEED_RESOLUTION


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


def make_held_speed_loop(m: MotorParams, p: DrivetrainParams, h: HoldParams, gains: PIGains,
                         reference: SmoothRamp, U_max: float, k_nut: float = 0.0,
                         T_target: float = np.inf, energy: bool = False, k_fric: float = 0.0,
                         anti_windup: bool = True) -> SpeedLoop:
    """The PI speed loop of tasks 7-10 around the 6th-order model.

    The sensor measures the relative motor speed ``phi_m'`` (``omega_m``); the torque transducer
    sits in the tool, between the planetary gear and the angle gear.
    """
    A, B = dtm.first_order_form(*human.mdk(m, p, h, k_nut))
    C, D = human.output_matrices(m, p)
    U_max = require("U_max", U_max, "positive", "make_held_speed_loop")
    _check_target(T_target, "make_held_speed_loop")
    model = EnergyModel.from_parts(m, *human.energy_parts(m, p, h, k_nut - k_fric, k_fric),
                                   motor_index=1) if energy else None
    return SpeedLoop(A, B, C, D, gains, reference, U_max, float(T_target), anti_windup,
                     human.STATES, human.OUTPUTS, human.SPEED_STATE, human.NUT_ANGLE_STATE,
                     human.NUT_SPEED_STATE, energy=model)
