"""Energy accounting: the battery, and the energy ledger of a tightening (task 12)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import check_dataclass, checked, require
from .motor import MotorParams

__all__ = ["Battery", "EnergyModel", "Ledger", "cycle_energy", "tightenings_per_charge"]


@dataclass(frozen=True)
class Battery:
    """The tool's battery.

    Parameters
    ----------
    V : float
        Battery voltage [V].
    Q : float
        Capacity [A·s] (the data gives Ah; the loader converts).
    """

    V: float = checked("positive")
    Q: float = checked("positive")

    def __post_init__(self):
        check_dataclass(self)

    @property
    def energy(self) -> float:
        """Stored energy ``V Q`` [J]."""
        return self.V * self.Q


#: A ledger row's name where the energy state's own does not read as words.
LEDGER_ROWS = {"E_kE_kM_mismatch": "k_E ≠ k_M (the sheet's rounding)"}


@dataclass(frozen=True)
class EnergyModel:
    """The energy ledger of a multi-mass model driven by the reduced motor.

    Power balance (exact for the model): the electrical input ``u i`` splits into the copper loss
    ``R i^2``, the data sheet's small ``k_E != k_M`` mismatch ``(k_E - k_M) i omega_m`` and the
    mechanical power ``k_M i omega_m``; that goes into the dampers ``q'^T D_k q'``, the thread
    friction ``q'^T K_f q`` and the change of the kinetic ``q'^T M q'/2`` and elastic
    ``q^T K_k q/2`` energies. Each dissipated energy is integrated as a state of the simulation.
    """

    names: tuple          # energy states, in order
    M: np.ndarray
    D_parts: dict         # name -> matrix, the dissipating dampers (not the electrical term)
    K_parts: dict         # name -> matrix, the springs that store energy
    K_fric: np.ndarray    # the thread-friction "stiffness": dissipative
    motor: MotorParams
    motor_index: int      # index of the motor coordinate in q

    @classmethod
    def from_parts(cls, motor, M, D_parts, K_parts, K_fric, motor_index=0):
        """The ledger of a model given by its mass matrix and element matrices.

        Parameters
        ----------
        motor : MotorParams
            The (reduced) motor driving the model.
        M : array_like
            Mass matrix [kg·m²] of the coordinates ``q``.
        D_parts : dict
            ``{name: matrix}`` of the dissipating dampers [N·m·s/rad], without the electrical
            damping; each becomes an energy state ``E_<name>``.
        K_parts : dict
            ``{name: matrix}`` of the springs that store energy [N·m/rad].
        K_fric : array_like
            The thread-friction "stiffness" [N·m/rad] (dissipative).
        motor_index : int
            Index of the motor coordinate in ``q``.

        Returns
        -------
        EnergyModel
            With the energy states ``E_el, E_copper, E_kE_kM_mismatch``, one per damper, then
            ``E_thread_friction``.

        See Also
        --------
        nutrunner_lib.models.drivetrain.energy_parts, nutrunner_lib.models.human.energy_parts
        """
        names = ("E_el", "E_copper", "E_kE_kM_mismatch") + \
            tuple(f"E_{k}" for k in D_parts) + ("E_thread_friction",)
        return cls(names, np.asarray(M, float), {k: np.asarray(v, float) for k, v in
                                                  D_parts.items()},
                   {k: np.asarray(v, float) for k, v in K_parts.items()},
                   np.asarray(K_fric, float), motor, motor_index)

    @property
    def n_q(self) -> int:
        """Number of coordinates ``q`` (the plant state is ``q`` then ``q'``)."""
        return self.M.shape[0]

    def current(self, x, u):
        """Motor current of the reduced motor [A]."""
        m = self.motor
        return (u - m.k_E * x[self.n_q + self.motor_index]) / m.R

    def powers(self, x, u):
        """The integrands of the energy states [W], in the order of :attr:`names`."""
        m, n = self.motor, self.n_q
        q, v = x[:n], x[n:2 * n]
        i = self.current(x, u)
        w_m = v[self.motor_index]
        out = [u * i, m.R * i * i, (m.k_E - m.k_M) * i * w_m]
        out += [v @ Dk @ v for Dk in self.D_parts.values()]
        out.append(v @ self.K_fric @ q)
        return np.array(out)

    def ledger(self, energies: dict, x_plant) -> Ledger:
        """Where the electrical energy went, from the energy states and plant state at a run's end.

        ``energies`` maps the names of :attr:`names` to their values [J]; ``x_plant`` is the
        plant state there, for the kinetic and elastic energies still stored.
        """
        E_el, rows = self.rows_over_time({name: float(energies[name]) for name in self.names},
                                         x_plant)
        rows = tuple((name, float(v)) for name, v in rows.items())
        total = sum(v for _, v in rows)
        return Ledger(rows, float(E_el), float(E_el) - total)

    def stored(self, x) -> dict:
        """Kinetic and elastic energies [J] of the plant state ``x``.

        ``x`` is one state (floats) or states by column (``(states, times)``: arrays over time).
        """
        x = np.asarray(x, float)
        n = self.n_q
        q, v = x[:n], x[n:2 * n]
        if x.ndim == 1:
            out = {"kinetic": 0.5 * v @ self.M @ v}
            out.update({f"elastic, {k}": 0.5 * q @ Kk @ q for k, Kk in self.K_parts.items()})
            return out
        half_quadratic = "i...,ij,j...->..."
        out = {"kinetic": 0.5 * np.einsum(half_quadratic, v, self.M, v)}
        out.update({f"elastic, {k}": 0.5 * np.einsum(half_quadratic, q, Kk, q)
                    for k, Kk in self.K_parts.items()})
        return out

    def rows_over_time(self, energies: dict, X) -> tuple:
        """The ledger's rows along a run: ``(input, {row name: energy [J]})`` over time.

        ``energies`` maps the names of :attr:`names` to their states over time [J], ``X`` holds
        the plant states by column (or one state, with the energies at that instant: what
        :meth:`ledger` reads). Their sum equals the input at every sample, where the solver kept
        the balance.
        """
        rows = {LEDGER_ROWS.get(name, name[2:].replace("_", " ")): np.asarray(energies[name],
                                                                               float)
                for name in self.names if name != "E_el"}
        rows.update(self.stored(np.asarray(X, float)))
        return np.asarray(energies["E_el"], float), rows


@dataclass(frozen=True)
class Ledger:
    """Where the electrical energy of a run went."""

    rows: tuple          # (name, energy [J])
    E_el: float          # electrical input [J]
    residual: float      # input minus everything accounted for [J]

    @property
    def relative_residual(self) -> float:
        """The residual as a fraction of the electrical input [-]: ``|residual| / |E_el|``."""
        return abs(self.residual) / abs(self.E_el)


def cycle_energy(E_clamp: float, other_share: float = 1.0) -> float:
    """Electrical energy of a whole tightening cycle [J]: ``E_clamp (1 + other_share)``.

    The clamping phase ``E_clamp`` [J] plus run-down and alignment, taken as ``other_share``
    times the clamping phase (the assignment's rule: the same amount, 1).
    """
    E_clamp = require("E_clamp", E_clamp, "positive", "cycle_energy")
    other_share = require("other_share", other_share, "nonnegative", "cycle_energy")
    return E_clamp * (1.0 + other_share)


def tightenings_per_charge(battery: Battery, E_clamp: float, other_share: float = 1.0) -> float:
    """Tightenings per battery charge [-]: ``V Q / (E_clamp (1 + other_share))``.

    ``other_share`` is the energy of run-down and alignment relative to the clamping phase (the
    assignment: the same amount, 1): the divisor is :func:`cycle_energy`. Converter and battery
    losses are not included.
    """
    return battery.energy / cycle_energy(E_clamp, other_share)
