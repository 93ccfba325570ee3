"""Tightening strategies under joint scatter (task 13): Monte Carlo on the task 10 model.

Joints scatter in thread friction ``mu`` (uniform over the typical range), axial stiffness and
the bolts' proof strength (normal, truncated at ±3σ) and in how many free turns the run-down
takes. Each joint is tightened by one strategy on the 4th-order model with the task 10 PI
design, through :func:`nutrunner_lib.sim.batch.run_batch`, overrun included:

* ``torque`` — switch off at the reduced torque target of task 10;
* ``angle`` — the snug torque, then a fixed angle, chosen so that the nominal joint switches
  off at the same nut angle as with torque control (same nominal preload: a fair comparison);
* ``gradient`` — the yield-point method: switch off when ``dT/dphi`` falls below a fraction of
  the elastic gradient.

The bolt is bilinear: elastic up to the force at which the equivalent (von Mises) stress of
tension and thread torsion reaches ``R_p0.2`` — with more friction, more torsion, so a lower
axial force — then ``bolt.plastic_ratio`` times as stiff. The final preload follows from the nut
angle where the nut stops.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..checks import require
from ..models import bolt as boltm
from ..params import Parameters
from ..sim import batch
from . import tightening
from .share import once_object

__all__ = ["Joints", "sample_joints", "nominal_joint", "strategies", "Outcome", "tighten",
           "monte_carlo", "summary", "SUMMARY_KEYS", "STRATEGIES"]

STRATEGIES = ("torque", "angle", "gradient")


@dataclass(frozen=True)
class Joints:
    """N joints (arrays of length N, SI)."""

    mu: np.ndarray           # thread friction
    k_ax: np.ndarray         # bolt/joint axial stiffness [N/m]
    R_p02: np.ndarray        # proof strength [Pa]
    turns: np.ndarray        # run-down angle [rad]

    def __len__(self):
        return self.mu.size


def _truncnormal(rng, n, cov):
    z = rng.standard_normal(n)
    while np.any(bad := np.abs(z) > 3):
        z[bad] = rng.standard_normal(np.count_nonzero(bad))
    return 1.0 + cov * z


def sample_joints(P: Parameters, n: int | None = None, seed: int | None = None) -> Joints:
    """Draw ``n`` joints with ``numpy.random.default_rng(seed)``: the same seed, the same joints.

    The defaults are ``task13.samples`` and ``task13.seed`` of the design.
    """
    spec = P.design.task13
    n = spec.samples if n is None else require("n", n, "count", "sample_joints")
    seed = spec.seed if seed is None else require("seed", seed, "seed", "sample_joints")
    rng = np.random.default_rng(seed)
    mu = rng.uniform(P.design.friction.low, P.design.friction.high, n)
    k_ax = boltm.axial_stiffness(P.bolt) * _truncnormal(rng, n, spec.stiffness_cov)
    R_p = P.bolt.R_p02 * _truncnormal(rng, n, spec.yield_cov)
    turns = rng.uniform(spec.turns_low, spec.turns_high, n)
    return Joints(mu, k_ax, R_p, turns)


def nominal_joint(P: Parameters) -> Joints:
    """The design joint: design friction, nominal stiffness and strength, mean run-down."""
    return Joints(np.array([P.bolt.mu]), np.array([boltm.axial_stiffness(P.bolt)]),
                  np.array([P.bolt.R_p02]),
                  np.array([(P.design.task13.turns_low + P.design.task13.turns_high) / 2]))


def _joint_physics(P: Parameters, j: Joints):
    """Per joint: nut stiffness, force per nut angle, yield force and angle."""
    b = P.bolt
    lead = boltm.lead(b)
    k_nut = j.k_ax * lead * (lead + j.mu * b.r_s)
    force_per_rad = j.k_ax * lead
    d_s = boltm.stress_diameter(b)
    # von Mises stress per newton of axial force, with the thread torque F (lead + mu r_s)
    per_newton = np.hypot(1.0 / b.A_s, math.sqrt(3.0) * 16.0 * (lead + j.mu * b.r_s)
                          / (math.pi * d_s ** 3))
    F_y = j.R_p02 / per_newton
    return k_nut, force_per_rad, F_y, F_y / force_per_rad, per_newton


def strategies(P: Parameters) -> dict:
    """The three strategies with their settings from ``data/design.toml``.

    The angle strategy's angle is chosen as the nominal joint's torque-control switch-off angle
    (beyond snug), on the bilinear bolt that :func:`tighten` runs: a target beyond yield is
    reached at a larger angle than the elastic bolt would need. Where torque control does not
    switch the design joint off (a drive that saturates or stalls below the target), the angle
    is that of the bolt's static torque-angle relation from the snug torque to the target, each
    net of the nut's damping torque at the tightening speed (as the sensed torque carries it).
    """
    T_target = P.design.task10.T_target_reduced
    T_snug = P.design.task13.T_snug
    g = P.clamp_final_gains
    fam = batch.tool_fixed_family(P)
    k_nut, _, _, phi_y, _ = _joint_physics(P, nominal_joint(P))
    bolt = dict(yield_angle=phi_y, alpha=P.design.task13.plastic_ratio, coast=False)
    a = batch.run_batch(fam, g.k_p, g.k_i, k_nut, batch.Strategy("torque", T_target=T_target),
                        **bolt)
    s = batch.run_batch(fam, g.k_p, g.k_i, k_nut, batch.Strategy("angle", T_snug=T_snug,
                                                                 angle=1.0), **bolt)
    angle = float(a.angle_stop[0] - s.angle_snug[0])
    if not (a.outcome[0] == "stopped" and np.isfinite(angle) and angle > 0):
        alpha = P.design.task13.plastic_ratio
        k, p_y = float(np.ravel(k_nut)[0]), float(np.ravel(phi_y)[0])
        T_y = k * p_y                                  # the design joint's torque at yield
        T_d = tightening.nut_damping_torque(P)

        def static(T):                                 # nut angle of a sensed torque
            T = max(T - T_d, 0.0)                      # the bolt's and thread's share
            return T / k if T <= T_y else p_y + (T - T_y) / (alpha * k)
        angle = float(static(T_target) - static(T_snug))
    return {"torque": batch.Strategy("torque", T_target=T_target),
            "angle": batch.Strategy("angle", T_snug=T_snug, angle=angle),
            "gradient": batch.Strategy("gradient", T_snug=T_snug,
                                       gradient_fraction=P.design.task13.gradient_fraction)}


@dataclass(frozen=True)
class Outcome:
    """What one strategy gives on the joints (arrays of length N, SI).

    A joint the strategy does not switch off (its drive saturates or stalls, or it runs to the
    20 s time-out: ``run.outcome``) is a failed tightening, as a tool reports it: its preload,
    stresses, plastic angle and times are nan.
    """

    strategy: batch.Strategy
    joints: Joints
    run: batch.Batch
    F: np.ndarray            # final preload [N]
    stress: np.ndarray       # tensile stress F / A_s [Pa]
    equivalent: np.ndarray   # von Mises stress with the thread torque at F [Pa]
    F_y: np.ndarray          # the joint's yield force [N]
    plastic_angle: np.ndarray  # nut angle beyond the yield angle [rad]
    time: np.ndarray         # run-down + clamping + overrun [s]

    @property
    def stopped(self) -> np.ndarray:
        """Per joint, whether the strategy switched it off."""
        return self.run.outcome == "stopped"

    def failures(self) -> dict:
        """The joints not switched off, by outcome (``{'not reached': 3, ...}``; empty: none)."""
        bad = self.run.outcome[~self.stopped].astype(str)
        return {str(k): int(v) for k, v in zip(*np.unique(bad, return_counts=True), strict=True)}

    def failures_text(self) -> str:
        """The failures in words: '3 of 10000 joints not switched off (3 not reached)'."""
        fails = self.failures()
        if not fails:
            return f"every one of {len(self.F)} joints switched off"
        return (f"{sum(fails.values())} of {len(self.F)} joints not switched off ("
                + ", ".join(f"{n} {k}" for k, n in fails.items()) + ")")


def tighten(P: Parameters, joints: Joints, strategy: batch.Strategy, family=None) -> Outcome:
    """Tighten every joint with ``strategy`` (the task 10 PI design, tool fixed)."""
    g = P.clamp_final_gains
    fam = family or batch.tool_fixed_family(P)
    k_nut, per_rad, F_y, phi_y, per_newton = _joint_physics(P, joints)
    run = batch.run_batch(fam, g.k_p, g.k_i, k_nut, strategy, t_max=20.0, yield_angle=phi_y,
                          alpha=P.design.task13.plastic_ratio)
    phi = np.where(run.outcome == "stopped", run.angle_end, np.nan)   # not stopped: failed
    alpha = P.design.task13.plastic_ratio
    F = np.where(phi <= phi_y, per_rad * phi, F_y + alpha * per_rad * (phi - phi_y))
    t_rundown = joints.turns / P.design.task09.omega_ref
    return Outcome(strategy, joints, run, F, F / P.bolt.A_s, F * per_newton, F_y,
                   np.maximum(phi - phi_y, 0.0), t_rundown + run.t_end)


@functools.lru_cache(maxsize=2)
def monte_carlo(P: Parameters) -> dict:
    """Every strategy tightening the data's sample of joints: ``{name: Outcome}``.

    :func:`sample_joints` with the data's size and seed, so deterministic; computed once per
    process (it takes seconds): the notebook of task 13 and the key-results table share it,
    and the processes of one run too (:func:`.share.once_object`).
    """
    def make():
        joints = sample_joints(P)
        return {name: tighten(P, joints, plan) for name, plan in strategies(P).items()}

    return once_object("task13-monte-carlo", P, make)


def summary(P: Parameters, out: Outcome) -> dict:
    """The numbers a tightening engineer compares (SI; shares as fractions).

    ``not_stopped`` is the share of the joints the strategy does not switch off (failed
    tightenings); the others are taken over the joints it does switch off, nan where none.
    """
    ok = out.stopped
    F_min = P.design.task13.F_min
    stats = {"not_stopped": float(np.mean(~ok))}
    if not ok.any():
        return {**{k: float("nan") for k in SUMMARY_KEYS}, **stats}
    F, plastic = out.F[ok], out.plastic_angle[ok]
    return {"F_mean": float(F.mean()), "F_min": float(F.min()), "F_max": float(F.max()),
            "F_cov": float(F.std() / F.mean()),
            "F_spread": float((F.max() - F.min()) / F.mean()),
            "below_F_min": float(np.mean(F < F_min)),
            "yielded": float(np.mean(plastic > 0)),
            "plastic_angle_max": float(plastic.max()),
            "equivalent_max": float(out.equivalent[ok].max()),
            "clamp_time_mean": float(out.run.t_end[ok].mean()),
            "time_mean": float(out.time[ok].mean()), "time_max": float(out.time[ok].max()),
            **stats}


#: The statistics of :func:`summary` taken over the joints switched off.
SUMMARY_KEYS = ("F_mean", "F_min", "F_max", "F_cov", "F_spread", "below_F_min", "yielded",
                "plastic_angle_max", "equivalent_max", "clamp_time_mean", "time_mean",
                "time_max")
