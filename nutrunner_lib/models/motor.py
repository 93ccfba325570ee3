"""The voltage-driven DC motor: full (R, L) model and the reduced model without inductance.

Equations (Kirchhoff's voltage law for the winding, Newton for the rotor)::

    L di/dt = u - R i - k_E omega
    J domega/dt = k_M i - b omega - T_load

States ``x = (i, omega)`` [A, rad/s]; input ``u`` [V]; outputs ``(i, alpha, omega)`` with
``alpha = domega/dt`` [rad/s^2]. The same physics is given here in four forms (ODE right-hand
side, block diagram, state space, transfer function); tests and the task 2 notebook check that
they agree, and :mod:`nutrunner_lib.symbolic` derives them independently with sympy.

Dropping the inductance (task 4) leaves ``i = (u - k_E omega)/R`` and one state ``omega``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._lazy import ct
from ..checks import check_dataclass, checked, require
from .blockdiagram import BlockDiagram, gain, integrator, summer

__all__ = ["MotorParams", "MotorRatings", "STATES", "OUTPUTS", "rhs", "state_space",
           "transfer_function", "block_diagram", "poles", "steady_state", "reduced_rhs",
           "reduced_state_space", "reduced_transfer_function", "reduced_block_diagram",
           "reduced_pole", "mechanical_time_constant", "locked_rotor", "matrices",
           "reduced_matrices", "b_current", "winding_heating"]

STATES = ("i", "omega")
OUTPUTS = ("i", "alpha", "omega")
REDUCED_STATES = ("omega",)


@dataclass(frozen=True)
class MotorParams:
    """Parameters of the linear motor model, SI units.

    Parameters
    ----------
    R : float
        Terminal resistance, phase-phase [Ω].
    L : float
        Terminal inductance, phase-phase [H].
    k_M : float
        Torque constant [N·m/A].
    k_E : float
        Back-EMF constant [V·s/rad].
    J : float
        Rotor inertia [kg·m²].
    b : float
        Viscous friction [N·m·s/rad]; the data sheet's dynamic friction C_v.
    """

    # the sane ranges span many decades around a small motor: they catch unit mistakes and
    # values that overflow the numerics, not unusual designs (limit studies shrink L 1e5-fold)
    R: float = checked("positive", sane=(1e-6, 1e12))   # 1e9 R: an open winding
    L: float = checked("positive", sane=(1e-12, 10.0))
    k_M: float = checked("positive", sane=(1e-6, 1e3))
    k_E: float = checked("positive", sane=(1e-6, 1e3))
    J: float = checked("positive", sane=(1e-12, 10.0))
    b: float = checked("nonnegative", default=0.0, sane=(0.0, 1e3))

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class MotorRatings:
    """Data-sheet figures used to verify the model and set limits, SI units."""

    U_N: float = checked("positive")  # nominal voltage [V]
    n_0: float = checked("positive")  # no-load speed [rad/s]
    I_0: float = checked("positive")  # no-load current [A]
    M_H: float = checked("positive")  # stall torque [N·m]
    C_0: float = checked("nonnegative")  # static friction torque [N·m]
    k_n: float = checked("positive")  # speed constant [rad/s/V]
    slope: float = checked("positive")  # slope of the speed-torque curve [rad/s/(N·m)]
    tau_m: float = checked("positive")  # mechanical time constant [s]
    alpha_max: float = checked("positive")  # maximum angular acceleration [rad/s²]
    M_cont: float = checked("positive")  # continuous torque, Rth2 as is [N·m]
    M_cont_cooled: float = checked("positive")  # continuous torque, Rth2 reduced 55 % [N·m]
    I_cont: float = checked("positive")  # continuous current, Rth2 as is [A]
    I_cont_cooled: float = checked("positive")  # continuous current, Rth2 reduced 55 % [A]
    P2_max: float = checked("positive")  # maximum output power [W]
    eta_max: float = checked("fraction")  # maximum efficiency [-]
    k_I: float = checked("positive")  # current constant [A/(N·m)]
    tau_w1: float = checked("positive")  # winding thermal time constant [s]
    R_th1: float = checked("positive")  # thermal resistance winding-housing [K/W]

    def __post_init__(self):
        check_dataclass(self)


def rhs(t, x, u, p: MotorParams, T_load=0.0):
    """Right-hand side of the full motor model, ``dx/dt`` for ``x = (i, omega)``.

    Parameters
    ----------
    t : float
        Time [s] (unused; the model is time invariant).
    x : array_like, shape (2,)
        Current [A] and angular velocity [rad/s].
    u : float
        Terminal voltage [V].
    p : MotorParams
        Motor parameters.
    T_load : float
        Load torque on the shaft [N·m].
    """
    i, omega = x
    return np.array([(u - p.R * i - p.k_E * omega) / p.L,
                     (p.k_M * i - p.b * omega - T_load) / p.J])


def matrices(p: MotorParams):
    """``A, B, C, D`` of the full model, outputs ``(i, alpha, omega)``."""
    A = np.array([[-p.R / p.L, -p.k_E / p.L],
                  [p.k_M / p.J, -p.b / p.J]])
    B = np.array([[1.0 / p.L], [0.0]])
    C = np.array([[1.0, 0.0], A[1], [0.0, 1.0]])
    D = np.zeros((3, 1))
    return A, B, C, D


def state_space(p: MotorParams) -> ct.StateSpace:
    """The full model as a named state-space system (input ``u``, outputs i, alpha, omega)."""
    return ct.ss(*matrices(p), inputs=["u"], outputs=list(OUTPUTS), states=list(STATES),
                 name="motor_ss")


def transfer_function(p: MotorParams, output: str = "omega") -> ct.TransferFunction:
    """Transfer function from voltage to ``output`` ('omega' [rad/s/V], 'i' [A/V] or 'alpha').

    ``omega/u = k_M / ((L s + R)(J s + b) + k_E k_M)``.
    """
    den = np.polymul([p.L, p.R], [p.J, p.b]) + np.array([0.0, 0.0, p.k_E * p.k_M])
    nums = {"omega": [p.k_M], "alpha": [p.k_M, 0.0], "i": [p.J, p.b]}
    if output not in nums:
        raise ValueError(f"transfer_function: output = {output!r}: expected one of {list(nums)}")
    return ct.tf(nums[output], den, inputs="u", outputs=output, name=f"motor_tf_{output}")


def block_diagram(p: MotorParams) -> BlockDiagram:
    """The motor as a Simulink-style diagram of gains, integrators and summing junctions."""
    blocks = (
        summer("sum_u", ["u", "-v_R", "-e_b"], "v_L", pos=(1.0, 0.0)),
        gain("inv_L", "v_L", "di_dt", 1.0 / p.L, r"$1/L$", pos=(2.2, 0.0)),
        integrator("int_i", "di_dt", "i", pos=(3.5, 0.0)),
        gain("R", "i", "v_R", p.R, r"$R$", pos=(2.8, -1.2), flip=True),
        gain("k_M", "i", "T_m", p.k_M, r"$k_M$", pos=(4.9, 0.0)),
        summer("sum_T", ["T_m", "-T_b"], "T_J", pos=(6.2, 0.0)),
        gain("inv_J", "T_J", "alpha", 1.0 / p.J, r"$1/J$", pos=(7.4, 0.0)),
        integrator("int_w", "alpha", "omega", pos=(8.9, 0.0)),
        gain("b", "omega", "T_b", p.b, r"$b$", pos=(7.4, -1.2), flip=True),
        gain("k_E", "omega", "e_b", p.k_E, r"$k_E$", pos=(5.0, -2.4), flip=True),
    )
    return BlockDiagram("DC motor (voltage driven)", blocks, ("u",), OUTPUTS,
                        input_pos={"u": (-0.2, 0.0)})


def poles(p: MotorParams) -> np.ndarray:
    """Poles of the uncontrolled full model [1/s], sorted fastest first (both real here)."""
    A = matrices(p)[0]
    ev = np.linalg.eigvals(A)
    return ev[np.argsort(ev.real)]


def steady_state(p: MotorParams, u: float, T_load: float = 0.0):
    """Closed-form steady state ``(i, omega)`` for a constant voltage ``u`` [V] and load [N·m].

    From ``0 = u - R i - k_E omega`` and ``0 = k_M i - b omega - T_load``.
    """
    u = require("u", u, "finite", "steady_state")
    den = p.R * p.b + p.k_E * p.k_M
    omega = (p.k_M * u - p.R * T_load) / den
    i = (p.b * u + p.k_E * T_load) / den
    return i, omega


def locked_rotor(p: MotorParams, u: float):
    """Stall (locked-rotor, omega = 0) steady state: current ``u/R`` [A] and torque [N·m]."""
    u = require("u", u, "finite", "locked_rotor")
    i = u / p.R
    return i, p.k_M * i


def mechanical_time_constant(p: MotorParams) -> float:
    """Mechanical time constant of the reduced model, ``R J / (k_E k_M + R b)`` [s]."""
    return p.R * p.J / (p.k_E * p.k_M + p.R * p.b)


# --- reduced model (inductance dropped, task 4) ------------------------------------------------

def reduced_rhs(t, x, u, p: MotorParams, T_load=0.0):
    """Right-hand side of the reduced model, ``x = (omega,)``; ``i = (u - k_E omega)/R``."""
    omega = x[0]
    i = (u - p.k_E * omega) / p.R
    return np.array([(p.k_M * i - p.b * omega - T_load) / p.J])


def reduced_matrices(p: MotorParams):
    """``A, B, C, D`` of the reduced model, outputs ``(i, alpha, omega)``."""
    a = -(p.k_E * p.k_M / p.R + p.b) / p.J
    bb = p.k_M / (p.R * p.J)
    A = np.array([[a]])
    B = np.array([[bb]])
    C = np.array([[-p.k_E / p.R], [a], [1.0]])
    D = np.array([[1.0 / p.R], [bb], [0.0]])
    return A, B, C, D


def reduced_state_space(p: MotorParams) -> ct.StateSpace:
    """The reduced model as a named state-space system (outputs i, alpha, omega)."""
    return ct.ss(*reduced_matrices(p), inputs=["u"], outputs=list(OUTPUTS),
                 states=list(REDUCED_STATES), name="motor_reduced_ss")


def reduced_transfer_function(p: MotorParams) -> ct.TransferFunction:
    """``omega/u = (k_M/R) / (J s + b + k_E k_M/R)`` [rad/s/V]."""
    return ct.tf([p.k_M / p.R], [p.J, p.b + p.k_E * p.k_M / p.R], inputs="u",
                 outputs="omega", name="motor_reduced_tf")


def reduced_pole(p: MotorParams) -> float:
    """The single pole of the reduced model [1/s], ``-1/tau_m``."""
    return -1.0 / mechanical_time_constant(p)


def reduced_block_diagram(p: MotorParams) -> BlockDiagram:
    """The reduced motor as a diagram: the winding is a static gain 1/R."""
    blocks = (
        summer("sum_u", ["u", "-e_b"], "v_R", pos=(1.0, 0.0)),
        gain("inv_R", "v_R", "i", 1.0 / p.R, r"$1/R$", pos=(2.2, 0.0)),
        gain("k_M", "i", "T_m", p.k_M, r"$k_M$", pos=(3.5, 0.0)),
        summer("sum_T", ["T_m", "-T_b"], "T_J", pos=(4.8, 0.0)),
        gain("inv_J", "T_J", "alpha", 1.0 / p.J, r"$1/J$", pos=(6.0, 0.0)),
        integrator("int_w", "alpha", "omega", pos=(7.3, 0.0)),
        gain("b", "omega", "T_b", p.b, r"$b$", pos=(6.0, -1.2), flip=True),
        gain("k_E", "omega", "e_b", p.k_E, r"$k_E$", pos=(4.2, -2.4), flip=True),
    )
    return BlockDiagram("DC motor, reduced (L = 0)", blocks, ("u",), OUTPUTS,
                        input_pos={"u": (-0.2, 0.0)})


def b_current(p: MotorParams, omega: float) -> float:
    """Current [A] that balances the viscous friction at speed ``omega`` [rad/s]."""
    return p.b * omega / p.k_M


def winding_heating(p: MotorParams, r: MotorRatings, time, current) -> float:
    """Adiabatic temperature rise of the winding [K] for a current history.

    The winding's heat capacity is ``tau_w1 / R_th1`` [J/K] (thermal time constant over thermal
    resistance winding-housing); over a transient much shorter than ``tau_w1`` no heat leaves,
    so the rise is the copper loss ``∫ R i² dt`` over that capacity.
    """
    time, current = np.asarray(time, float), np.asarray(current, float)
    dt = np.diff(time)
    loss = p.R * (current[:-1] ** 2 + current[1:] ** 2) / 2
    return float(np.sum(loss * dt) / (r.tau_w1 / r.R_th1))
