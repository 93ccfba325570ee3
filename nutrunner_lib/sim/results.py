"""Simulation results: named signals, how an event-driven run stopped, and closed-loop runs.

Results are immutable in fact: the signals are a read-only mapping of read-only arrays, and a
variant with more signals is a new object (:meth:`SimResult.with_signals`). States are read by
name, ``stop.state["phi_2"]``, never by position.
"""
from __future__ import annotations

import dataclasses
import types
from dataclasses import dataclass, field

import numpy as np

from ..controllers.pi import SpeedLoop, control_law
from ..models.energy import Ledger

__all__ = ["SimResult", "Stop", "LoopRun"]


def _frozen_array(value) -> np.ndarray:
    arr = np.array(value, copy=True)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class SimResult:
    """A simulation result: time and named signals (states, outputs and inputs).

    Index it by signal name: ``res["omega"]``. The signals and the time are read-only; use
    :meth:`with_signals` for a copy with signals added or replaced.
    """

    time: np.ndarray
    signals: types.MappingProxyType
    state_names: tuple
    info: types.MappingProxyType = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "time", _frozen_array(self.time))
        object.__setattr__(self, "signals", types.MappingProxyType(
            {name: _frozen_array(v) for name, v in dict(self.signals).items()}))
        object.__setattr__(self, "state_names", tuple(self.state_names))
        object.__setattr__(self, "info", types.MappingProxyType(dict(self.info)))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; signals: {list(self.signals)}") from None

    def with_signals(self, **signals) -> SimResult:
        """A copy with the given signals (arrays on :attr:`time`) added or replaced."""
        for name, value in signals.items():
            if np.shape(value) != self.time.shape:
                raise ValueError(f"with_signals: {name} has shape {np.shape(value)}, expected "
                                 f"{self.time.shape} (one value per time)")
        return SimResult(self.time, {**self.signals, **signals}, self.state_names, self.info)

    @property
    def states(self) -> np.ndarray:
        """States as an array of shape (n_states, n_times)."""
        return np.array([self.signals[n] for n in self.state_names])

    @property
    def names(self) -> list:
        """Names of all signals (states, outputs and inputs), in the order they were given."""
        return list(self.signals)


@dataclass(frozen=True)
class Stop:
    """How an event-driven simulation ended.

    ``state`` gives the state at the stop by name (``stop.state["phi_2"]``); ``x`` is the same
    as an array in the order of ``names``.
    """

    reason: str          # 'target reached' or 'not reached within t_max'
    t: float             # stop time [s]
    x: np.ndarray        # state at the stop, in the order of ``names``
    reached: bool
    names: tuple = ()    # state names

    def __post_init__(self):
        object.__setattr__(self, "x", _frozen_array(self.x))
        object.__setattr__(self, "names", tuple(self.names))
        if self.names and len(self.names) != self.x.size:
            raise ValueError(f"Stop: {len(self.names)} names for {self.x.size} states")

    @property
    def state(self) -> types.MappingProxyType:
        """The state at the stop by name."""
        # strict=False: a Stop made without names has no named state (an empty mapping); with
        # names, __post_init__ has checked that there is one per state
        return types.MappingProxyType({n: float(v)
                                       for n, v in zip(self.names, self.x, strict=False)})

    def __str__(self):
        return f"{self.reason} at t = {self.t:.6g} s"


@dataclass(frozen=True)
class LoopRun:
    """A closed-loop run of a :class:`~nutrunner_lib.controllers.pi.SpeedLoop`.

    It holds the named signals (``result``), how the run stopped (``stop``) and the loop it ran.
    """

    result: SimResult
    stop: Stop
    loop: SpeedLoop

    def __getitem__(self, name):
        return self.result[name]

    @classmethod
    def from_states(cls, loop: SpeedLoop, time, X, stop: Stop, info: dict) -> LoopRun:
        """A run from its sampled loop states ``X``, with every signal derived from them.

        ``X`` has one row per state of ``loop.loop_state_names`` and one column per time. The
        signals are the loop states, ``u`` (applied) and ``u_c`` (commanded) [V], ``e`` and
        ``omega_ref`` [rad/s at the motor], ``omega_nut`` [rad/s] and every plant output
        (``twist`` [rad], ``T_sensed`` [N·m], ``i`` [A], ...).
        """
        X = np.asarray(X, float)
        time = np.asarray(time, float)
        n = loop.n_plant
        e, u_c, u = control_law(time, X, loop)
        Y = loop.C @ X[:n] + loop.D @ np.atleast_1d(u)[None, :]
        sig = {name: X[k] for k, name in enumerate(loop.loop_state_names)}
        sig.update({"omega_ref": loop.reference(time), "e": e, "u_c": u_c, "u": u,
                    "omega_nut": X[loop.nut_speed_index]})
        sig.update({name: Y[k] for k, name in enumerate(loop.output_names) if name not in sig})
        return cls(SimResult(time, sig, loop.loop_state_names, info), stop, loop)

    def with_signals(self, **signals) -> LoopRun:
        """A copy whose result has the given signals added or replaced."""
        return dataclasses.replace(self, result=self.result.with_signals(**signals))

    def ledger(self) -> Ledger:
        """The energy ledger at the stop (the run must have been made with ``energy=True``)."""
        em = self.loop.energy
        if em is None:
            raise ValueError("ledger: the run was made without an energy model (energy=True)")
        state = self.stop.state
        return em.ledger(state, [state[n] for n in self.loop.state_names])

    def energy_over_time(self) -> tuple:
        """The ledger's rows at every sample: ``(input, {row name: energy [J]})``, over time.

        What :meth:`ledger` says at the stop, along the whole run (made with ``energy=True``):
        the dissipated energies are states of the run, the stored ones follow from its plant
        states. The rows' sum matches the input at each sample.
        """
        em = self.loop.energy
        if em is None:
            raise ValueError("energy_over_time: the run was made without an energy model "
                             "(energy=True)")
        return em.rows_over_time({n: self.result[n] for n in em.names},
                                 [self.result[n] for n in self.loop.state_names])
