"""Load ``data/``: facts and design choices, converted to SI once and validated.

``data/parameters.toml`` holds what the sources give (data sheets, the assignment, labelled
assumptions); ``data/design.toml`` holds what the workbook decides (chosen ratio, gains, limits).
Each entry keeps its value and unit as printed in the source; :func:`load` converts them with
pint, checks each against :data:`SCHEMA` (dimension, angle units) and against the condition of
the dataclass field it feeds (declared once, with :func:`~nutrunner_lib.checks.checked`), and
builds the frozen dataclasses the models take, plus the typed design specification of each task
(``P.design.task09.omega_ref``). Every problem raises :class:`ParameterError` naming the file,
the key, the value and what was expected.

The loader sits above the models and controllers in the package's layers: it builds their
parameter dataclasses, so it imports them; nothing below it imports the loader.
"""
from __future__ import annotations

import codecs
import dataclasses
import difflib
import functools
import math
import numbers
import os
import re
import shutil
import stat
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

import filelock
import pint
import platformdirs
import tomlkit

from .checks import (
    CONDITIONS,
    INTEGER_CONDITIONS,
    ParameterError,
    check_dataclass,
    checked,
    field_condition,
    require,
    shown,
    with_unit,
)
from .controllers.limits import tuning_range
from .controllers.pd import PDGains
from .controllers.pi import PIGains, SmoothRamp
from .models.bolt import BoltParams
from .models.drivetrain import DrivetrainParams, OutputGeometry, inertia_budget, total_inertias
from .models.energy import Battery
from .models.gearbox import GearDesign, StageGeometry, ToolSpec, torque_capacity
from .models.human import HoldParams, Operator, ToolBody, hold_params
from .models.motor import MotorParams, MotorRatings

__all__ = ["ParameterError", "Entry", "Parameters", "Design", "SCHEMA", "load", "load_entries",
           "DATA_DIR", "FACTS_FILE", "DESIGN_FILE", "facts_file", "design_file", "design_label",
           "write_design_values", "READ_BY", "tasks_reading", "Task02Spec",
           "Task03Spec", "Task07Spec", "Task09Spec", "Task10Spec", "Task12Spec", "Task13Spec",
           "Task16Spec", "FrictionRange", "variant", "RANGE_FIELDS", "SUBSTITUTE_LABEL"]

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
FACTS_FILE = DATA_DIR / "parameters.toml"
DESIGN_FILE = DATA_DIR / "design.toml"
#: Environment variables that point the workbook at other data files (a student's variant of
#: the design, a test's temporary copy): every notebook, command and tuner then uses them.
FACTS_ENV, DESIGN_ENV = "NUTRUNNER_FACTS", "NUTRUNNER_DESIGN"
#: Names another folder for the workbook's cache (see :func:`user_cache`).
CACHE_ENV = "NUTRUNNER_CACHE"


def facts_file() -> Path:
    """The facts file in use: ``$NUTRUNNER_FACTS`` if set, else ``data/parameters.toml``."""
    return Path(os.environ.get(FACTS_ENV) or FACTS_FILE)


def design_file() -> Path:
    """The design file in use: ``$NUTRUNNER_DESIGN`` if set, else ``data/design.toml``."""
    return Path(os.environ.get(DESIGN_ENV) or DESIGN_FILE)


def design_label(path: str | Path | None = None) -> str:
    """How a user's message names a design file.

    ``data/design.toml`` for this checkout's own, else the path as set (``$NUTRUNNER_DESIGN``,
    or ``path``): a student's own file is never called the workbook's.
    """
    path = Path(path or design_file())
    return "data/design.toml" if path.resolve() == DESIGN_FILE.resolve() else str(path)


def user_cache() -> Path:
    """The workbook's folder in the user's cache (pint's parsed units, the notebooks' timings).

    ``$NUTRUNNER_CACHE`` if set (the test session sets its own), else the platform's (a folder
    of the temporary directory where the platform names none: a cache is never worth a failure).
    """
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    try:
        return Path(platformdirs.user_cache_path("nutrunner"))
    except Exception:                       # noqa: BLE001 - no home, no platform folder
        return Path(tempfile.gettempdir()) / "nutrunner-cache"


def _unit_registry() -> pint.UnitRegistry:
    """The unit registry, from pint's disk cache of its parsed definitions where it can.

    Parsing pint's definitions costs ~0.2 s, paid again by every notebook kernel; pint's cache
    (kept in the workbook's own folder of the user's cache, keyed by the definitions' content)
    brings that to ~0.03 s. A cache that cannot be read (a file cut short) is removed and
    written again; where none can be written (a read-only home) the definitions are parsed. The
    units are the same either way (a test compares them).
    """
    folder = user_cache() / f"pint-{pint.__version__}"
    for attempt in range(2):
        try:
            reg = pint.UnitRegistry(cache_folder=folder)
            break
        except Exception:                   # noqa: BLE001 - any trouble with the cache
            if attempt == 0:
                shutil.rmtree(folder, ignore_errors=True)
    else:
        reg = pint.UnitRegistry()
    reg.define("Nm = newton * meter")       # data sheets print "mNm" and "Nm"
    return reg


_UREG = _unit_registry()

# --- typed design specifications: what each task asks and what the workbook chose -------------

@dataclass(frozen=True)
class Task02Spec:
    """Task 2: the voltage step that verifies the motor model."""

    u_step: float = checked("positive", sane=(0.0, 100.0))  # [V]

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class Task03Spec:
    """Task 3: the speed step and the chosen PD gains."""

    omega_ref: float = checked("positive")       # reference step [rad/s]
    gains: PDGains = None

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class Task07Spec:
    """Task 7: the rundown speed target, its acceleration time, the PI gains and the rule's τ_cl.

    ``tau_cl`` is the closed-loop time constant of the pole-zero cancellation rule that sets the
    gains (:func:`~nutrunner_lib.controllers.pi.pi_by_cancellation`).
    """

    omega_ref: float = checked("positive")       # nut speed target [rad/s]
    t_acc: float = checked("positive", sane=(1e-3, 10.0))  # smooth acceleration [s]
    gains: PIGains = None
    tau_cl: float = checked("positive", default=2e-3, sane=(1e-4, 1.0))  # the rule's [s]

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class Task09Spec:
    """Task 9: the torque target, the tightening speed at the nut, the P and PI gains."""

    T_target: float = checked("positive")        # [N·m]
    omega_ref: float = checked("positive")       # tightening speed at the nut [rad/s]
    p: PIGains = None                            # the P controller (k_i = 0)
    pi: PIGains = None

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class Task10Spec:
    """Task 10: the yield fraction, the reduced torque target and the PI gains with friction."""

    yield_fraction: float = checked("fraction")  # largest stress / R_p0.2 [-]
    T_target_reduced: float = checked("positive")  # [N·m]
    gains: PIGains = None

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class Task12Spec:
    """Task 12: the energy of run-down and alignment relative to the clamping phase."""

    other_phases_share: float = checked("nonnegative")  # [-]

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class Task13Spec:
    """Task 13 (beyond the exercise): the strategies' settings and the joints' scatter."""

    T_snug: float = checked("positive")           # [N·m]
    # yield-point stop: the gradient falls below this share of the elastic one [-]; at 1 the
    # stop would come at once
    gradient_fraction: float = checked("open_fraction")
    F_min: float = checked("positive")            # smallest preload the joint needs [N]
    # Monte Carlo sample size: at least 100 joints (a share of 1 % is one joint; a spread
    # needs more than one)
    samples: int = checked("count", sane=(100, 200_000))
    seed: int = checked("seed")                   # of numpy's default_rng
    plastic_ratio: float = checked("fraction")    # bolt stiffness beyond yield / elastic [-]
    # coefficients of variation of the axial stiffness and of the proof strength: the normal
    # draws are truncated at 3 sigma, which must stay well above zero
    stiffness_cov: float = checked("fraction", sane=(0.0, 0.3))
    yield_cov: float = checked("fraction", sane=(0.0, 0.3))
    turns_low: float = checked("positive")        # run-down angle, fewest turns [rad]
    turns_high: float = checked("positive")       # run-down angle, most turns [rad]

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class Task16Spec:
    """Task 16 (beyond the exercise): the Monte Carlo over the estimates and a stated bound."""

    # at least 2 000 designs: shares of a few per cent then carry about ±0.5 % (binomial)
    samples: int = checked("count", sane=(2000, 200_000))
    seed: int = checked("seed")                   # of numpy's default_rng
    tool_angle_bound: float = checked("positive", sane=(0.0, 1.0))  # [rad]

    def __post_init__(self):
        check_dataclass(self)


@dataclass(frozen=True)
class FrictionRange:
    """The typical range of the thread friction coefficient."""

    low: float = checked("fraction")
    high: float = checked("fraction")

    def __post_init__(self):
        check_dataclass(self)
        if not self.low < self.high:
            raise ParameterError(f"FrictionRange: low = {self.low} must be below high = "
                                 f"{self.high}")

    def cases(self, design: float) -> tuple:
        """The friction values a comparison shows: both ends and ``design``, each once, ascending.

        A design at an end of the range (a student's choice) gives two cases, not a repeated one.
        """
        return tuple(sorted({self.low, float(design), self.high}))


@dataclass(frozen=True)
class Design:
    """The typed design specification: per task, what it asks and what the workbook chose."""

    I_max: float = checked("positive")            # current limit respected in tuning [A]
    task02: Task02Spec = None
    task03: Task03Spec = None
    task07: Task07Spec = None
    task09: Task09Spec = None
    task10: Task10Spec = None
    task12: Task12Spec = None
    task13: Task13Spec = None
    task16: Task16Spec = None
    friction: FrictionRange = None

    def __post_init__(self):
        check_dataclass(self)



_F, _D = "facts", "design"

#: key -> (SI unit it is converted to, which file it belongs in, the dataclass field it feeds).
#: The condition a value must satisfy is the field's (declared once, with checks.checked).
SCHEMA: dict[str, tuple[str, str, tuple[type, str]]] = {
    # facts: motor data sheet
    "motor.U_N": ("V", _F, (MotorRatings, "U_N")),
    "motor.R": ("ohm", _F, (MotorParams, "R")),
    "motor.P2_max": ("W", _F, (MotorRatings, "P2_max")),
    "motor.eta_max": ("", _F, (MotorRatings, "eta_max")),
    "motor.n_0": ("rad/s", _F, (MotorRatings, "n_0")),
    "motor.I_0": ("A", _F, (MotorRatings, "I_0")),
    "motor.M_H": ("N*m", _F, (MotorRatings, "M_H")),
    "motor.C_0": ("N*m", _F, (MotorRatings, "C_0")),
    "motor.C_v": ("N*m*s/rad", _F, (MotorParams, "b")),
    "motor.k_n": ("rad/s/V", _F, (MotorRatings, "k_n")),
    "motor.k_E": ("V*s/rad", _F, (MotorParams, "k_E")),
    "motor.k_M": ("N*m/A", _F, (MotorParams, "k_M")),
    "motor.k_I": ("A/(N*m)", _F, (MotorRatings, "k_I")),
    "motor.slope": ("rad/s/(N*m)", _F, (MotorRatings, "slope")),
    "motor.L": ("H", _F, (MotorParams, "L")),
    "motor.tau_m": ("s", _F, (MotorRatings, "tau_m")),
    "motor.J": ("kg*m**2", _F, (MotorParams, "J")),
    "motor.alpha_max": ("rad/s**2", _F, (MotorRatings, "alpha_max")),
    "motor.M_cont": ("N*m", _F, (MotorRatings, "M_cont")),
    "motor.M_cont_cooled": ("N*m", _F, (MotorRatings, "M_cont_cooled")),
    "motor.I_cont": ("A", _F, (MotorRatings, "I_cont")),
    "motor.I_cont_cooled": ("A", _F, (MotorRatings, "I_cont_cooled")),
    "motor.tau_w1": ("s", _F, (MotorRatings, "tau_w1")),
    "motor.R_th1": ("K/W", _F, (MotorRatings, "R_th1")),
    # facts: tool, battery, gear, targets
    "tool.T_min": ("N*m", _F, (ToolSpec, "T_min")),
    "tool.T_max": ("N*m", _F, (ToolSpec, "T_max")),
    "tool.n_free": ("rad/s", _F, (ToolSpec, "n_free")),
    "battery.V": ("V", _F, (Battery, "V")),
    "battery.Q": ("A*s", _F, (Battery, "Q")),
    "gear.n_stage_max": ("", _F, (GearDesign, "n_stage_max")),
    "task03.omega_ref": ("rad/s", _F, (Task03Spec, "omega_ref")),
    "gear.rho": ("kg/m**3", _F, (StageGeometry, "rho")),
    "gear.r_g": ("m", _F, (StageGeometry, "r_g")),
    "gear.C_gr": ("", _F, (StageGeometry, "C_gr")),
    "gear.b": ("m", _F, (StageGeometry, "b")),
    "gear.b_c": ("m", _F, (StageGeometry, "b_c")),
    "drivetrain.k_t": ("N*m/rad", _F, (DrivetrainParams, "k_t")),
    "drivetrain.d_t": ("N*m*s/rad", _F, (DrivetrainParams, "d_t")),
    "drivetrain.d_j": ("N*m*s/rad", _F, (DrivetrainParams, "d_j")),
    "shaft.d": ("m", _F, (OutputGeometry, "shaft_d")),
    "shaft.L": ("m", _F, (OutputGeometry, "shaft_L")),
    "socket.d_out": ("m", _F, (OutputGeometry, "socket_d_out")),
    "socket.d_in": ("m", _F, (OutputGeometry, "socket_d_in")),
    "socket.L": ("m", _F, (OutputGeometry, "socket_L")),
    "bolt.d": ("m", _F, (BoltParams, "d")),
    "bolt.pitch": ("m", _F, (BoltParams, "pitch")),
    "bolt.L": ("m", _F, (BoltParams, "L")),
    "bolt.A_s": ("m**2", _F, (BoltParams, "A_s")),
    "bolt.E": ("Pa", _F, (BoltParams, "E")),
    "bolt.R_p02": ("Pa", _F, (BoltParams, "R_p02")),
    "bolt.R_m": ("Pa", _F, (BoltParams, "R_m")),
    "bolt.mu_low": ("", _F, (FrictionRange, "low")),
    "bolt.mu_high": ("", _F, (FrictionRange, "high")),
    "bolt.r_s": ("m", _F, (BoltParams, "r_s")),
    "task07.omega_nut_ref": ("rad/s", _F, (Task07Spec, "omega_ref")),
    "task09.T_target": ("N*m", _F, (Task09Spec, "T_target")),
    "task09.omega_nut_ref": ("rad/s", _F, (Task09Spec, "omega_ref")),
    "tool.mass": ("kg", _F, (ToolBody, "m_tool")),
    "tool.r_cm": ("m", _F, (ToolBody, "r_tool")),
    "battery.mass": ("kg", _F, (ToolBody, "m_battery")),
    "battery.r_cm": ("m", _F, (ToolBody, "r_battery")),
    "operator.r": ("m", _F, (Operator, "r")),
    "operator.m": ("kg", _F, (Operator, "m")),
    "operator.d": ("N*s/m", _F, (Operator, "d")),
    "operator.k": ("N/m", _F, (Operator, "k")),
    "task12.other_phases_share": ("", _F, (Task12Spec, "other_phases_share")),
    "bolt.plastic_ratio": ("", _F, (Task13Spec, "plastic_ratio")),
    "scatter.stiffness_cov": ("", _F, (Task13Spec, "stiffness_cov")),
    "scatter.yield_cov": ("", _F, (Task13Spec, "yield_cov")),
    "rundown.turns_low": ("rad", _F, (Task13Spec, "turns_low")),
    "rundown.turns_high": ("rad", _F, (Task13Spec, "turns_high")),
    # design choices
    "task02.u_step": ("V", _D, (Task02Spec, "u_step")),
    "motor.I_max": ("A", _D, (Design, "I_max")),
    "gear.n_stage": ("", _D, (GearDesign, "n_stage")),
    "task03.k_p": ("V*s/rad", _D, (PDGains, "k_p")),
    "task03.k_d": ("V*s**2/rad", _D, (PDGains, "k_d")),
    "bolt.mu": ("", _D, (BoltParams, "mu")),
    "task07.t_acc": ("s", _D, (Task07Spec, "t_acc")),
    "task07.k_p": ("V*s/rad", _D, (PIGains, "k_p")),
    "task07.k_i": ("V/rad", _D, (PIGains, "k_i")),
    "task07.tau_cl": ("s", _D, (Task07Spec, "tau_cl")),
    "task09.p.k_p": ("V*s/rad", _D, (PIGains, "k_p")),
    "task09.pi.k_p": ("V*s/rad", _D, (PIGains, "k_p")),
    "task09.pi.k_i": ("V/rad", _D, (PIGains, "k_i")),
    "task10.yield_fraction": ("", _D, (Task10Spec, "yield_fraction")),
    "task10.T_target_reduced": ("N*m", _D, (Task10Spec, "T_target_reduced")),
    "task10.k_p": ("V*s/rad", _D, (PIGains, "k_p")),
    "task10.k_i": ("V/rad", _D, (PIGains, "k_i")),
    "task13.T_snug": ("N*m", _D, (Task13Spec, "T_snug")),
    "task13.gradient_fraction": ("", _D, (Task13Spec, "gradient_fraction")),
    "task13.F_min": ("N", _D, (Task13Spec, "F_min")),
    "task13.samples": ("", _D, (Task13Spec, "samples")),
    "task13.seed": ("", _D, (Task13Spec, "seed")),
    "task16.samples": ("", _D, (Task16Spec, "samples")),
    "task16.seed": ("", _D, (Task16Spec, "seed")),
    "task16.tool_angle_bound": ("rad", _D, (Task16Spec, "tool_angle_bound")),
}

_DRIVE_TASKS = (5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16)
_PI_TASKS = (7, 9, 10, 11, 12, 13, 14, 15, 16)

#: The task notebooks whose outputs read each design choice (directly, or through the defaults
#: of the library functions they call): what must be re-run after a change of the key. Task 16's
#: study starts from the design: its stage ratio, friction, current limit, reference, the PI
#: gains of tasks 9 and 10 and the recommended target (every design key is here:
#: ``tests/test_params.py``).
READ_BY: dict[str, tuple[int, ...]] = {
    "task02.u_step": (2, 4),
    "motor.I_max": (3, 5, 7, 9, 11, 14, 15, 16),   # task 5: the torque within the limit
    "gear.n_stage": (2, *_DRIVE_TASKS),
    "task03.k_p": (3, 4, 14),
    "task03.k_d": (3, 4, 14),
    "bolt.mu": (10, 11, 12, 13, 14, 15, 16),
    "task07.t_acc": _PI_TASKS,
    "task07.k_p": (7, 9, 14),      # task 9 says whether its PI gains are task 7's
    "task07.k_i": (7, 9, 14),
    "task07.tau_cl": (7, 15),      # task 7's rule; task 15 tunes every ratio by it
    "task09.p.k_p": (9,),
    "task09.pi.k_p": (9, 10, 14, 16),
    "task09.pi.k_i": (9, 10, 14, 16),
    "task10.yield_fraction": (10, 11, 12),
    "task10.T_target_reduced": (10, 11, 12, 13, 14, 15, 16),
    "task10.k_p": (10, 11, 12, 13, 15, 16),   # task 15: whether its rule gains are these
    "task10.k_i": (10, 11, 12, 13, 15, 16),
    **{k: (13,) for k in ("task13.T_snug", "task13.gradient_fraction", "task13.F_min",
                          "task13.samples", "task13.seed")},
    **{k: (16,) for k in ("task16.samples", "task16.seed", "task16.tool_angle_bound")},
}


def tasks_reading(keys) -> tuple[int, ...]:
    """The task notebooks that read any of the design ``keys`` (sorted)."""
    unknown = sorted(set(keys) - set(READ_BY))
    if unknown:
        raise ParameterError(f"tasks_reading: {unknown} are not design choices; expected some "
                             f"of {sorted(READ_BY)}")
    return tuple(sorted({t for k in keys for t in READ_BY[k]}))


REQUIRED_FIELDS = {"facts": ("value", "unit", "symbol", "description", "source"),
                   "design": ("value", "unit", "symbol", "description", "reasoning")}
#: The plausible range of an estimate, in one of three forms: ``spread_rel`` (a fraction of the
#: value either side), ``spread_abs`` (either side, in the entry's unit) or ``low`` and ``high``
#: (in the entry's unit); always with ``range_reasoning``.
RANGE_FIELDS = ("spread_rel", "spread_abs", "low", "high", "range_reasoning")
OPTIONAL_FIELDS = {"facts": ("reasoning",) + RANGE_FIELDS,
                   "design": ("source", "previous", "history", "reasoning_for")}
#: The word that labels a published value standing in for one the assignment asks for (the
#: operator's hand-arm data): an estimate like an assumption, so it carries a plausible range.
SUBSTITUTE_LABEL = "SUBSTITUTE"


@dataclass(frozen=True)
class Entry:
    """One loaded value: as printed in its source, and in SI."""

    key: str
    value: float          # as printed in the source
    unit: str             # as printed in the source
    si_value: float
    si_unit: str
    symbol: str
    description: str
    source: str
    reasoning: str
    file: str
    kind: str             # 'facts' or 'design'
    low: float | None = None          # plausible range, as printed (estimates only)
    high: float | None = None
    si_low: float | None = None       # the same in SI
    si_high: float | None = None
    range_reasoning: str = ""
    line: int | None = None           # the line of its table header in the file
    #: The value (as printed) a design choice's reasoning explains: the file's
    #: ``reasoning_for``, which a design write records when it changes the value; for an entry
    #: changed before that was recorded, the oldest value of its ``history``. None for a value
    #: never changed by a design write.
    reasoning_for: float | None = None

    @property
    def where(self) -> str:
        """``file:line`` of the entry (``file`` where the line is not known)."""
        return self.file if self.line is None else f"{self.file}:{self.line}"

    @property
    def is_assumption(self) -> bool:
        """Whether the value is an estimate of the workbook (its source is "assumption")."""
        return self.source.strip().lower() == "assumption"

    @property
    def is_substitute(self) -> bool:
        """Whether the value is a published one standing in for an inaccessible one.

        Its source carries the label :data:`SUBSTITUTE_LABEL`.
        """
        return is_substitute_source(self.source)

    @property
    def is_estimate(self) -> bool:
        """Whether the value is an estimate: an assumption or a labelled substitute.

        Every estimate has a plausible range (``si_low``, ``si_high``).
        """
        return self.kind == "facts" and (self.is_assumption or self.is_substitute)

    @property
    def has_range(self) -> bool:
        """Whether the entry states a plausible range."""
        return self.si_low is not None

    @property
    def reasoning_is_stale(self) -> bool:
        """Whether the reasoning was written for another value than the one in use.

        A design write (a tuner's Keep) that changes a value records the value the reasoning
        explains as ``reasoning_for``; the student who writes the reasons for the new value
        sets it to that value.
        """
        return self.reasoning_for is not None and self.reasoning_for != self.value


@dataclass(frozen=True)
class Parameters:
    """Everything the workbook computes from, SI floats, built by :func:`load`."""

    motor: MotorParams
    ratings: MotorRatings
    tool: ToolSpec
    battery: Battery
    gear: GearDesign
    stage: StageGeometry      # planetary stage geometry (Roos)
    output: OutputGeometry    # load-side geometry
    drivetrain: DrivetrainParams
    bolt: BoltParams          # with the thread friction chosen in design.toml
    operator: Operator        # translational hand-arm model at the handle
    body: ToolBody            # the tool's mass centres
    hold: HoldParams          # tool + operator, rotational about the nut axis
    design: Design            # per task: what it asks and what the workbook chose
    entries: tuple[Entry, ...]

    def entry(self, key: str) -> Entry:
        """The loaded entry ``key`` (value as printed, SI value, source)."""
        for e in self.entries:
            if e.key == key:
                return e
        raise KeyError(_unknown_key_message(key, [e.key for e in self.entries]))

    def reasoning_rests_on(self, key: str) -> tuple[Entry, ...]:
        """The changed design choices whose keys the reasoning of ``key`` names.

        Changed: :attr:`Entry.reasoning_is_stale`. Written for their earlier values, that
        reasoning may need new reasons too (task 7's gains, reasoned from ``task07.tau_cl``,
        once that is changed alone).
        """
        text = self.entry(key).reasoning
        return tuple(d for d in self.entries
                     if d.key != key and d.kind == "design" and d.reasoning_is_stale
                     and re.search(rf"(?<![\w.]){re.escape(d.key)}(?![\w])", text))

    def si(self, key: str) -> float:
        """SI value of ``key`` as loaded (the library reads the typed fields instead)."""
        return self.entry(key).si_value

    @property
    def U_max(self) -> float:
        """Voltage limit respected in tuning [V]: the nominal voltage."""
        return self.ratings.U_N

    @property
    def I_max(self) -> float:
        """Current limit respected in tuning [A]."""
        return self.design.I_max

    @property
    def u_step(self) -> float:
        """Task 2 voltage step [V]."""
        return self.design.task02.u_step

    @property
    def omega_ref(self) -> float:
        """Task 3 reference step [rad/s]."""
        return self.design.task03.omega_ref

    @property
    def pd_gains(self) -> PDGains:
        """Task 3: the chosen PD gains."""
        return self.design.task03.gains

    @property
    def rundown_gains(self) -> PIGains:
        """Task 7: the rundown PI gains."""
        return self.design.task07.gains

    @property
    def clamp_p_gains(self) -> PIGains:
        """Task 9: the P controller (k_i = 0)."""
        return self.design.task09.p

    @property
    def clamp_pi_gains(self) -> PIGains:
        """Task 9: the PI controller."""
        return self.design.task09.pi

    @property
    def clamp_final_gains(self) -> PIGains:
        """Task 10 (and 11): the PI gains with thread friction and the reduced target."""
        return self.design.task10.gains

    @property
    def rundown_reference(self) -> SmoothRamp:
        """Task 7 reference at the motor [rad/s]: the nut speed target times the total ratio.

        It is reached smoothly in ``t_acc``.
        """
        return SmoothRamp(self.design.task07.omega_ref * self.drivetrain.n,
                          self.design.task07.t_acc)

    @property
    def clamp_reference(self) -> SmoothRamp:
        """Tasks 9-11 reference at the motor [rad/s]: the tightening speed times the total ratio.

        It accelerates smoothly like the rundown's (the task 7 ``t_acc``).
        """
        return SmoothRamp(self.design.task09.omega_ref * self.drivetrain.n,
                          self.design.task07.t_acc)


def _unknown_key_message(key, known):
    close = difflib.get_close_matches(key, known, n=3)
    hint = f"; did you mean {close}?" if close else ""
    return f"unknown key {key!r}{hint}"


_FIELD_NAMES = ("value", "unit", "symbol", "description", "source", "reasoning", "previous",
                "history", "reasoning_for") + RANGE_FIELDS


def is_substitute_source(source: str) -> bool:
    """Whether a source text labels its value a substitute (:data:`SUBSTITUTE_LABEL`)."""
    return re.search(rf"\b{SUBSTITUTE_LABEL}\b", source) is not None


def _flatten(table: dict, where_file: str, prefix: str = "", lines: dict | None = None):
    """The entries of a parsed data file: ``(key, item)`` for every table with a ``value``.

    A table that holds entry fields (``unit``, ``symbol``, ...) but no ``value`` is an entry
    with a misspelt or missing value, not a group of entries: that is an error naming it.
    """
    for name, item in table.items():
        key = f"{prefix}{name}"
        if isinstance(item, dict) and "value" in item:
            yield key, item
        elif isinstance(item, dict) and any(f in item for f in _FIELD_NAMES):
            close = difflib.get_close_matches("value", [str(k) for k in item], n=1)
            hint = f" ({close[0]!r} is not a field; did you mean 'value'?)" if close else ""
            at = f"{where_file}:{lines[key]}" if lines and key in lines else where_file
            raise ParameterError(f"{at}: {key}: missing field 'value'{hint}; expected "
                                 f"the fields {list(_FIELD_NAMES[:5])}")
        elif isinstance(item, dict):
            yield from _flatten(item, where_file, key + ".", lines)
        else:
            raise ParameterError(f"{where_file}: {key} = {item!r}: expected a table [{key}] "
                                 f"with value, unit, symbol, ...")


def _decode(raw: bytes, name: str) -> str:
    """The text of a data file: UTF-8, with or without a byte-order mark."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        col = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ParameterError(f"{name}: line {line}, column {col}: byte "
                             f"{raw[exc.start]:#04x} is not UTF-8 text; save the file as "
                             f"UTF-8") from None


def _header_lines(text: str) -> dict:
    """The line number of each table header ``[key]`` of a data file's text."""
    lines = {}
    for number, line in enumerate(text.splitlines(), 1):
        m = re.match(r"\s*\[\s*([A-Za-z0-9_.]+)\s*\]", line)
        if m:
            lines.setdefault(m.group(1), number)
    return lines


def _angle_power(quantity) -> float:
    """Exponent of radian in a quantity's base units (pint treats angles as dimensionless)."""
    return dict(quantity.to_base_units().unit_items()).get("radian", 0.0)


def _pint_unit(unit: str) -> str:
    """Data-sheet spelling to pint syntax: ``g·cm²`` -> ``g*cm**2``, ``%`` -> ``percent``."""
    text = unit.strip()
    for old, new in (("·", "*"), ("²", "**2"), ("³", "**3"), ("Ω", "ohm"), ("%", "percent"),
                     ("°", "degree")):
        text = text.replace(old, new)
    return text or "dimensionless"


#: Characters a unit may be written with: letters (µ, Ω, ...), digits, spaces and
#: ``*/.^()-%·²³°``.
_UNIT_CHARS = re.compile(r"^[\w\s*/.^()\-%·²³°]*$")


def convert(value, unit: str, si_unit: str, where: str) -> float:
    """Convert ``value`` in ``unit`` to ``si_unit``; raise ParameterError if impossible."""
    expected = f"expected a unit convertible to [{si_unit or '1'}]"
    if not isinstance(unit, str) or len(unit) > 40 or not _UNIT_CHARS.match(unit):
        raise ParameterError(f"{where}: unit {unit!r} is not a unit ({expected})")
    try:
        q = _UREG.Quantity(float(value), _pint_unit(unit))
        target = _UREG.Quantity(1.0, _pint_unit(si_unit))
        if q.dimensionality != target.dimensionality:
            raise ParameterError(f"{where}: unit {unit!r} has dimension {q.dimensionality}, "
                                 f"{expected} ({target.dimensionality})")
        if _angle_power(q) != _angle_power(target):
            raise ParameterError(f"{where}: unit {unit!r} does not carry the angle that "
                                 f"[{si_unit}] does (per rad, per rpm, ...); write the angle "
                                 f"explicitly so rad/s and Hz cannot be confused")
        si = float(q.to(_pint_unit(si_unit)).magnitude)
    except ParameterError:
        raise
    except Exception as exc:              # pint's parser: undefined units, syntax, 1/0, ...
        raise ParameterError(f"{where}: unit {unit!r} is not a known unit ({expected}): "
                             f"{type(exc).__name__}: {exc}") from None
    if not math.isfinite(si):
        raise ParameterError(f"{where}: value = {with_unit(value, unit)} is {si} in "
                             f"[{si_unit or '1'}]: expected a finite number")
    return si


def load_entries(path: Path, kind: str) -> list[Entry]:
    """Read one TOML file of ``kind`` ('facts' or 'design') and validate every entry.

    Every problem raises :class:`ParameterError` naming the file, the key and, where known,
    the line of the entry.
    """
    path = Path(path)
    where_file = path.name
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ParameterError(f"{path}: data file not found") from None
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read the data file ({exc.strerror or exc})") \
            from None
    text = _decode(raw, where_file)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{where_file}: not valid TOML: {exc}") from None
    lines = _header_lines(text)
    entries = []
    expected_keys = [k for k, spec in SCHEMA.items() if spec[1] == kind]
    for key, item in _flatten(data, where_file, lines=lines):
        where = (f"{where_file}:{lines[key]}: {key}" if key in lines else f"{where_file}: {key}")
        if key not in SCHEMA:
            raise ParameterError(f"{where}: {_unknown_key_message(key, list(SCHEMA))} "
                                 f"(expected one of the keys in nutrunner_lib.params.SCHEMA)")
        si_unit, belongs, _target = SCHEMA[key]
        if belongs != kind:
            other = "design.toml" if belongs == "design" else "parameters.toml"
            raise ParameterError(f"{where}: this key is a "
                                 f"{'design choice' if belongs == 'design' else 'fact'}; "
                                 f"expected it in {other}")
        missing = [f for f in REQUIRED_FIELDS[kind] if f not in item]
        if missing:
            raise ParameterError(f"{where}: missing field(s) {missing}; expected "
                                 f"{list(REQUIRED_FIELDS[kind])}")
        extra = sorted(set(item) - set(REQUIRED_FIELDS[kind]) - set(OPTIONAL_FIELDS[kind]))
        if extra:
            allowed = set(REQUIRED_FIELDS[kind]) | set(OPTIONAL_FIELDS[kind])
            close = {e: difflib.get_close_matches(e, sorted(allowed), n=1) for e in extra}
            other = "design" if kind == "facts" else "facts"
            elsewhere = set(OPTIONAL_FIELDS[other]) - allowed
            hints = "".join(f"; {e!r} is a field of "
                            f"{'design choices' if other == 'design' else 'facts'} only"
                            if e in elsewhere else f"; did you mean {c[0]!r} for {e!r}?"
                            for e, c in close.items() if c or e in elsewhere)
            raise ParameterError(f"{where}: unknown field(s) {extra}{hints}; expected "
                                 f"{list(REQUIRED_FIELDS[kind] + OPTIONAL_FIELDS[kind])}")
        value = item["value"]
        try:
            finite = not isinstance(value, bool) and isinstance(value, numbers.Real) and \
                math.isfinite(value)
        except OverflowError:             # an integer too large for a float
            finite = False
        if not finite:
            unit = "" if item["unit"] in ("", "1") else f" in the unit {item['unit']!r}"
            raise ParameterError(f"{where}: value = {shown(value)}: expected a finite "
                                 f"number{unit}")
        for field_name in ("symbol", "description", "source", "reasoning"):
            if field_name in item and not isinstance(item[field_name], str):
                raise ParameterError(f"{where}: {field_name} = {item[field_name]!r}: expected "
                                     f"text")
        source = " ".join(str(item.get("source", "design choice")).split())
        reasoning = str(item.get("reasoning", "")).strip()
        if kind == "facts" and source.strip().lower() == "assumption" and not reasoning:
            raise ParameterError(f"{where}: an assumption needs a 'reasoning' field saying why "
                                 f"the value is reasonable")
        si_value = convert(value, str(item["unit"]), si_unit, where)
        check_entry(key, value, item["unit"], si_value, where)
        estimate = kind == "facts" and (source.strip().lower() == "assumption"
                                        or is_substitute_source(source))
        span = _range_of(key, item, value, si_unit, estimate, where)
        reasoned = item.get("reasoning_for")
        if reasoned is not None and not _is_number(reasoned):
            raise ParameterError(f"{where}: reasoning_for = {shown(reasoned)}: expected the "
                                 f"finite number (in the unit {item['unit']!r}) the reasoning "
                                 f"was written for")
        if reasoned is None and kind == "design":
            # kept before reasoning_for was recorded: the reasoning predates the first change
            reasoned = _oldest_kept(item)
        entries.append(Entry(key, float(value), str(item["unit"]), si_value, si_unit or "1",
                             str(item["symbol"]), str(item["description"]), source,
                             " ".join(reasoning.split()), where_file, kind, *span,
                             line=lines.get(key),
                             reasoning_for=None if reasoned is None else float(reasoned)))
    seen = [e.key for e in entries]
    missing = [k for k in expected_keys if k not in seen]
    if missing:
        raise ParameterError(f"{where_file}: missing entries {missing}")
    return entries


def _oldest_kept(item: dict):
    """The value before a design entry's first recorded change, or None where none is.

    The oldest of its ``history``, or the legacy ``previous``.
    """
    history = item.get("history")
    if isinstance(history, list) and history:
        first = history[0]
    else:
        first = item.get("previous")
    return first if _is_number(first) else None


def _is_number(value) -> bool:
    try:
        return not isinstance(value, bool) and isinstance(value, numbers.Real) and \
            math.isfinite(value)
    except OverflowError:                 # an integer too large for a float
        return False


def _range_of(key: str, item: dict, value, si_unit: str, estimate: bool, where: str) -> tuple:
    """The plausible range of an entry: ``(low, high, si_low, si_high, reasoning)``.

    An estimate (an assumption or a labelled substitute) must state one, in exactly one of the
    forms of :data:`RANGE_FIELDS`, with its reasoning; any other entry must not. The range must
    contain the value, and its ends must satisfy the entry's condition like the value.
    """
    given = [f for f in RANGE_FIELDS if f in item]
    if not estimate:
        if given:
            raise ParameterError(f"{where}: {given}: a plausible range is stated only for an "
                                 f"estimate (source = \"assumption\", or a source labelled "
                                 f"{SUBSTITUTE_LABEL}); this value has a source")
        return None, None, None, None, ""
    unit = str(item["unit"])
    forms = [f for f in ("spread_rel", "spread_abs") if f in item] + \
        (["low/high"] if "low" in item or "high" in item else [])
    if len(forms) != 1:
        raise ParameterError(f"{where}: an estimate needs a plausible range in one form: "
                             f"spread_rel (a fraction of the value either side), spread_abs "
                             f"(either side, in {unit!r}) or low and high (in {unit!r}); got "
                             f"{forms or 'none'}")
    if "range_reasoning" not in item or not isinstance(item["range_reasoning"], str) or \
            not item["range_reasoning"].strip():
        raise ParameterError(f"{where}: the plausible range needs a 'range_reasoning' text "
                             f"saying why it is plausible")
    for f in ("spread_rel", "spread_abs", "low", "high"):
        if f in item and not _is_number(item[f]):
            raise ParameterError(f"{where}: {f} = {item[f]!r}: expected a finite number")
    if forms == ["low/high"]:
        if "low" not in item or "high" not in item:
            raise ParameterError(f"{where}: the plausible range needs both 'low' and 'high'")
        low, high = float(item["low"]), float(item["high"])
    elif forms == ["spread_rel"]:
        rel = float(item["spread_rel"])
        if not 0 < rel < 1:
            raise ParameterError(f"{where}: spread_rel = {rel!r}: expected a fraction in (0, 1)")
        low, high = value * (1 - rel), value * (1 + rel)
    else:
        spread = float(item["spread_abs"])
        if not spread > 0:
            raise ParameterError(f"{where}: spread_abs = {spread!r} {unit}: expected > 0")
        low, high = value - spread, value + spread
    if not low < high:
        raise ParameterError(f"{where}: plausible range [{low:g}, {high:g}] {unit}: expected "
                             f"low < high")
    if not low <= value <= high:
        raise ParameterError(f"{where}: plausible range [{low:g}, {high:g}] {unit} does not "
                             f"contain the value {value!r} {unit}")
    si = []
    for name, end in (("low", low), ("high", high)):
        end_si = convert(end, unit, si_unit, where)
        check_entry(key, end, unit, end_si, f"{where}: range end {name}")
        si.append(end_si)
    return low, high, si[0], si[1], " ".join(item["range_reasoning"].split())


def condition_of(key: str) -> tuple[str, tuple | None]:
    """The condition (and sane range) that the value of ``key`` must satisfy.

    It is that of the dataclass field the entry feeds.
    """
    return field_condition(*SCHEMA[key][2])


def check_entry(key: str, value, unit: str, si_value: float, where: str) -> None:
    """Check the SI value of ``key`` against its field's condition and sane range."""
    condition, sane = condition_of(key)
    expected, test = CONDITIONS[condition]
    si_unit = SCHEMA[key][0] or "1"
    in_si = "" if si_unit == "1" else f" (in {si_unit})"
    if not test(si_value):
        raise ParameterError(f"{where}: value = {with_unit(value, unit)}: expected "
                             f"{expected}{in_si}")
    if sane is not None and not sane[0] <= si_value <= sane[1]:
        raise ParameterError(f"{where}: value = {with_unit(value, unit)} is outside the sane "
                             f"range [{sane[0]:g}, {sane[1]:g}]"
                             f"{'' if si_unit == '1' else ' ' + si_unit}; check its unit")


def _build(v: dict, facts_name: str, design_name: str, entries,
           design_rules: bool = True) -> Parameters:
    """The typed parameters from the SI values ``v`` (key -> value).

    The values are already checked entry by entry; what is left to check here relates several
    entries. ``design_rules=False`` leaves out the checks of design choices against facts (the
    stage ratio against its practical limit, the friction against its typical range): a study
    that varies the facts judges those rules itself.
    """
    at = {e.key: e.where for e in entries}
    motor = MotorParams(R=v["motor.R"], L=v["motor.L"], k_M=v["motor.k_M"],
                        k_E=v["motor.k_E"], J=v["motor.J"], b=v["motor.C_v"])
    ratings = MotorRatings(**{f: v[f"motor.{f}"] for f in MotorRatings.__dataclass_fields__})
    tool = ToolSpec(T_min=v["tool.T_min"], T_max=v["tool.T_max"], n_free=v["tool.n_free"])
    if tool.T_min >= tool.T_max:
        raise ParameterError(f"{at.get('tool.T_min', facts_name)}: tool.T_min = "
                             f"{tool.T_min} N·m must be below "
                             f"tool.T_max = {tool.T_max} N·m")
    if design_rules and v["gear.n_stage"] > v["gear.n_stage_max"]:
        raise ParameterError(f"{at.get('gear.n_stage', design_name)}: gear.n_stage = "
                             f"{v['gear.n_stage']:g}: expected at most gear.n_stage_max = "
                             f"{v['gear.n_stage_max']:g} of "
                             f"{at.get('gear.n_stage_max', facts_name)} (the largest "
                             f"practical stage ratio)")
    gear = GearDesign(n_stage=v["gear.n_stage"], n_stage_max=v["gear.n_stage_max"])
    capacity = float(torque_capacity(gear.n_total, ratings.M_H))   # task 5's check, once
    if design_rules and capacity < tool.T_max:
        n_least = math.sqrt(tool.T_max / ratings.M_H)
        raise ParameterError(f"{at.get('gear.n_stage', design_name)}: gear.n_stage = "
                             f"{v['gear.n_stage']:g}: the stall torque at the nut, n_s² M_H = "
                             f"{capacity:.4g} N·m, is below the tool's largest torque tool.T_max "
                             f"= {tool.T_max:g} N·m of {at.get('tool.T_max', facts_name)}; "
                             f"expected a stage ratio of at least {n_least:.4g} (the tightening "
                             f"tasks 9-16 need the torques of the tool's range)")
    stage = StageGeometry(rho=v["gear.rho"], r_g=v["gear.r_g"], C_gr=v["gear.C_gr"],
                          b=v["gear.b"], b_c=v["gear.b_c"])
    output = OutputGeometry(rho=v["gear.rho"], shaft_d=v["shaft.d"], shaft_L=v["shaft.L"],
                            socket_d_out=v["socket.d_out"], socket_d_in=v["socket.d_in"],
                            socket_L=v["socket.L"])
    J_1, J_2 = total_inertias(inertia_budget(motor.J, stage, gear.n_stage, output))
    drivetrain = DrivetrainParams(J_1=J_1, J_2=J_2, k_t=v["drivetrain.k_t"],
                                  d_t=v["drivetrain.d_t"], d_j=v["drivetrain.d_j"],
                                  n=gear.n_total)
    bolt = BoltParams(d=v["bolt.d"], pitch=v["bolt.pitch"], L=v["bolt.L"], A_s=v["bolt.A_s"],
                      E=v["bolt.E"], R_p02=v["bolt.R_p02"], R_m=v["bolt.R_m"],
                      r_s=v["bolt.r_s"], mu=v["bolt.mu"])
    friction = FrictionRange(v["bolt.mu_low"], v["bolt.mu_high"])
    if design_rules and not friction.low <= bolt.mu <= friction.high:
        raise ParameterError(f"{at.get('bolt.mu', design_name)}: bolt.mu = {bolt.mu}: "
                             f"expected a value within the typical range [{friction.low}, "
                             f"{friction.high}] (bolt.mu_low and bolt.mu_high of "
                             f"{at.get('bolt.mu_low', facts_name)})")
    operator = Operator(m=v["operator.m"], d=v["operator.d"], k=v["operator.k"],
                        r=v["operator.r"])
    body = ToolBody(v["tool.mass"], v["tool.r_cm"], v["battery.mass"], v["battery.r_cm"])
    design = Design(
        I_max=v["motor.I_max"],
        task02=Task02Spec(v["task02.u_step"]),
        task03=Task03Spec(v["task03.omega_ref"], PDGains(v["task03.k_p"], v["task03.k_d"])),
        task07=Task07Spec(v["task07.omega_nut_ref"], v["task07.t_acc"],
                          PIGains(v["task07.k_p"], v["task07.k_i"]), v["task07.tau_cl"]),
        task09=Task09Spec(v["task09.T_target"], v["task09.omega_nut_ref"],
                          PIGains(v["task09.p.k_p"], 0.0),
                          PIGains(v["task09.pi.k_p"], v["task09.pi.k_i"])),
        task10=Task10Spec(v["task10.yield_fraction"], v["task10.T_target_reduced"],
                          PIGains(v["task10.k_p"], v["task10.k_i"])),
        task12=Task12Spec(v["task12.other_phases_share"]),
        task13=Task13Spec(v["task13.T_snug"], v["task13.gradient_fraction"], v["task13.F_min"],
                          v["task13.samples"], v["task13.seed"], v["bolt.plastic_ratio"],
                          v["scatter.stiffness_cov"], v["scatter.yield_cov"],
                          v["rundown.turns_low"], v["rundown.turns_high"]),
        task16=Task16Spec(v["task16.samples"], v["task16.seed"], v["task16.tool_angle_bound"]),
        friction=friction)
    if design_rules and v["task02.u_step"] > v["motor.U_N"]:
        raise ParameterError(f"{at.get('task02.u_step', design_name)}: task02.u_step = "
                             f"{v['task02.u_step']:g} V: expected at most the nominal voltage "
                             f"motor.U_N = {v['motor.U_N']:g} V of "
                             f"{at.get('motor.U_N', facts_name)} (the winding's rating, and the "
                             f"supply the drive gives the motor)")
    for key, loop in DESIGN_GAIN_LOOPS.items():
        gain = tuning_range(loop, key.rpartition(".")[2])
        if design_rules and not gain.lo <= v[key] <= gain.hi:
            raise ParameterError(f"{at.get(key, design_name)}: {key} = {v[key]:g} {gain.unit}: "
                                 f"expected a value in [{gain.lo:g}, {gain.hi:g}] {gain.unit}, "
                                 f"the range of the task {int(loop[4:])} tuner's slider")
    if design_rules and design.task10.T_target_reduced > tool.T_max:
        raise ParameterError(f"{at.get('task10.T_target_reduced', design_name)}: "
                             f"task10.T_target_reduced = {design.task10.T_target_reduced:g} N·m: "
                             f"expected at most the tool's largest torque tool.T_max = "
                             f"{tool.T_max:g} N·m of {at.get('tool.T_max', facts_name)} (the "
                             f"torque range the drive is sized for in task 5)")
    if not design.task13.T_snug < design.task10.T_target_reduced:
        raise ParameterError(f"{at.get('task13.T_snug', design_name)}: task13.T_snug = "
                             f"{design.task13.T_snug:g} N·m: expected below the reduced torque "
                             f"target task10.T_target_reduced = "
                             f"{design.task10.T_target_reduced:g} N·m of "
                             f"{at.get('task10.T_target_reduced', design_name)} (task 13's "
                             f"angle and gradient strategies start from the snug torque, "
                             f"before the switch-off)")
    plastic = next((e for e in entries if e.key == "bolt.plastic_ratio"), None)
    alpha_top = plastic.si_high if plastic is not None and plastic.has_range \
        else v["bolt.plastic_ratio"]
    if design_rules and not design.task13.gradient_fraction > alpha_top:
        raise ParameterError(f"{at.get('task13.gradient_fraction', design_name)}: "
                             f"task13.gradient_fraction = {design.task13.gradient_fraction:g}: "
                             f"expected above {alpha_top:g}, the top of the plausible range of "
                             f"bolt.plastic_ratio of {at.get('bolt.plastic_ratio', facts_name)} "
                             f"(past yield the torque gradient falls to that share of the "
                             f"elastic one: a fraction not above it may never see the bolt "
                             f"yield, and the yield-point strategy never switches off)")
    if not design.task13.turns_low <= design.task13.turns_high:
        raise ParameterError(f"{facts_name}: rundown.turns_low = {design.task13.turns_low} rad "
                             f"must not exceed rundown.turns_high = "
                             f"{design.task13.turns_high} rad")
    return Parameters(motor=motor, ratings=ratings, tool=tool,
                      battery=Battery(V=v["battery.V"], Q=v["battery.Q"]), gear=gear,
                      stage=stage, output=output, drivetrain=drivetrain, bolt=bolt,
                      operator=operator, body=body, hold=hold_params(operator, body),
                      design=design, entries=tuple(entries))


#: The loop whose tuner (``controllers.limits.tuning_range``) sets each design gain's range.
DESIGN_GAIN_LOOPS = {"task03.k_p": "task03", "task03.k_d": "task03", "task07.k_p": "task07",
                     "task07.k_i": "task07", "task09.p.k_p": "task09", "task09.pi.k_p": "task09",
                     "task09.pi.k_i": "task09", "task10.k_p": "task11", "task10.k_i": "task11"}


@functools.lru_cache(maxsize=8)
def _load_cached(facts: Path, design: Path, _stamp) -> Parameters:
    entries = load_entries(facts, "facts") + load_entries(design, "design")
    v = {e.key: e.si_value for e in entries}
    try:
        return _build(v, facts.name, design.name, entries)
    except ParameterError as exc:
        text = str(exc)
        if facts.name in text or design.name in text:
            raise
        raise ParameterError(f"{facts.name} / {design.name}: {text}") from None


def load(facts: str | Path | None = None, design: str | Path | None = None) -> Parameters:
    """Load and validate the workbook's parameters.

    Parameters
    ----------
    facts, design : path, optional
        The facts and design-choice files; default ``data/parameters.toml`` and
        ``data/design.toml`` of this checkout.

    Returns
    -------
    nutrunner_lib.params.Parameters
        Frozen dataclasses of SI floats, plus every entry as printed in its source.
    """
    facts = Path(facts or facts_file()).resolve()
    design = Path(design or design_file()).resolve()
    # The files' modification times are part of the cache key: an edited file is read again.
    stamp = tuple(p.stat().st_mtime_ns if p.exists() else None for p in (facts, design))
    return _load_cached(facts, design, stamp)


@functools.lru_cache(maxsize=256)
def _unit_factor(unit: str, si_unit: str, where: str) -> float:
    """SI value of one ``unit`` (the data's units are all proportional to SI: no offsets)."""
    factor = convert(1.0, unit, si_unit, where)
    if convert(0.0, unit, si_unit, where) != 0.0:
        raise ParameterError(f"{where}: unit {unit!r} has an offset from [{si_unit}]; expected "
                             f"a unit proportional to it")
    return factor


def variant(P: Parameters, changes: dict, *, design_rules: bool = True,
            within_range: bool = True) -> Parameters:
    """``P`` with some entries set to new SI values, and everything derived from them rebuilt.

    The loader's own construction is used (:func:`_build`): a changed gear geometry gives new
    inertias ``J_1``, ``J_2``, a changed operator or battery mass a new ``P.hold``, and so on.
    Each new value is checked like a value of ``data/`` (its field's condition and sane range).

    Parameters
    ----------
    P : Parameters
        The parameters to start from.
    changes : dict
        ``{key: SI value}`` for keys of :data:`SCHEMA` (facts or design choices).
    design_rules : bool
        Check the design choices against the facts (stage ratio within its practical limit,
        friction within its typical range), as :func:`load` does.
    within_range : bool
        Refuse a value of an estimate outside its stated plausible range.

    Returns
    -------
    nutrunner_lib.params.Parameters
        A new object; ``P`` is unchanged. Its entries hold the new values (as printed, in the
        entry's unit, and in SI).

    Raises
    ------
    ParameterError
        For an unknown key, a value its field does not allow, or an estimate outside its range.
    """
    by_key = {e.key: e for e in P.entries}
    v = {e.key: e.si_value for e in P.entries}
    entries = dict(by_key)
    for key, si_value in changes.items():
        if key not in by_key:
            raise ParameterError(f"variant: {_unknown_key_message(key, list(by_key))}")
        e = by_key[key]
        where = f"variant: {key}"
        si_value = require(key, si_value, "finite", "variant")
        if within_range and e.has_range and not \
                e.si_low * (1 - 1e-12) <= si_value <= e.si_high * (1 + 1e-12):
            raise ParameterError(f"{where} = {si_value:.6g} {e.si_unit} is outside its stated "
                                 f"plausible range [{e.si_low:.6g}, {e.si_high:.6g}] "
                                 f"{e.si_unit} ({e.file}); widen the range in the data, with "
                                 f"its reasoning, to study such a value")
        value = si_value / _unit_factor(e.unit, SCHEMA[key][0], where)
        check_entry(key, value, e.unit, si_value, where)
        v[key] = si_value
        # a design choice's reasoning explains the value it had, not the variant's
        reasoned = (e.value if e.reasoning_for is None else e.reasoning_for) \
            if e.kind == "design" else None
        entries[key] = dataclasses.replace(e, value=value, si_value=si_value,
                                           reasoning_for=reasoned)
    facts_name = next((e.file for e in P.entries if e.kind == "facts"), "facts")
    design_name = next((e.file for e in P.entries if e.kind == "design"), "design")
    return _build(v, facts_name, design_name, tuple(entries.values()), design_rules)


#: Temporary files of :func:`write_design_values` sit beside the design file under this prefix
#: (ignored by git); the lock file is ``.<name>.lock``.
TEMP_PREFIX = ".design-"
#: How long [s] a design write waits for another writer's lock before it gives up.
LOCK_TIMEOUT = 30.0


def _as_written(value: float, key: str, old) -> int | float:
    """A new value as it goes into the file: exactly as given.

    The shortest repr of the float, which reads back to the same float; a whole number where
    the key holds one.
    """
    condition, _ = condition_of(key)
    if condition in INTEGER_CONDITIONS or (isinstance(old, int) and float(value).is_integer()):
        return int(round(value))
    return float(value)


def _line_ending(text: str) -> str:
    return "\r\n" if "\r\n" in text and text.count("\r\n") == text.count("\n") else "\n"


def _updated_text(text: str, updates: dict, name: str) -> tuple[str, list[str]]:
    """The design file's text with ``updates`` (key -> SI value) written.

    With one line per change; every other byte as it was (comments, reasoning, line endings).
    """
    doc = tomlkit.parse(text)
    report = []
    for key, si_value in updates.items():
        if key not in SCHEMA or SCHEMA[key][1] != "design":
            raise ParameterError(f"{name}: {key!r} is not a design choice; expected one of "
                                 f"{[k for k, v in SCHEMA.items() if v[1] == 'design']}")
        table = doc
        for part in key.split("."):
            if part not in table:
                raise ParameterError(f"{name}: no entry [{key}] to update")
            table = table[part]
        old = table["value"].unwrap()
        where = f"{name}: {key}"
        si_value = require(key, si_value, "finite", where)
        value = _as_written(si_value / convert(1.0, str(table["unit"]), SCHEMA[key][0], where),
                            key, old)
        check_entry(key, value, str(table["unit"]), convert(value, str(table["unit"]),
                                                            SCHEMA[key][0], where), where)
        if value == old:
            continue
        item = tomlkit.item(value)
        item.trivia.comment, item.trivia.comment_ws = (table["value"].trivia.comment,
                                                       table["value"].trivia.comment_ws)
        table["value"] = item
        history = [table["previous"].unwrap()] if "previous" in table else []
        if "history" in table:
            history = table["history"].unwrap()
        elif "previous" in table:
            del table["previous"]
        history.append(old)
        table["history"] = history
        if "reasoning_for" not in table:
            # the reasoning beside the value explains the value before the first change (an
            # entry kept before this was recorded has a history already): say so, until its
            # author writes the reasons for the new value and sets this to it
            table["reasoning_for"] = history[0]
        earlier = ", ".join(with_unit(v, str(table["unit"])) for v in history[::-1])
        report.append(f"{key} = {with_unit(value, str(table['unit']))} (earlier, newest "
                      f"first: {earlier})")
    new = tomlkit.dumps(doc)
    eol = _line_ending(text)
    if eol == "\r\n":                    # tomlkit writes its new lines with \n
        new = new.replace("\r\n", "\n").replace("\n", "\r\n")
    return new, report


def write_design_values(updates: dict, path: str | Path | None = None) -> list[str]:
    """Write design choices (SI values) into ``design.toml``, safely, keeping their history.

    * Only keys that the schema marks as design choices are accepted; facts are never touched.
    * Each value is written exactly as given, converted to the unit its entry is written in (a
      whole number where the entry holds one); rounding is the caller's job. A value equal to
      the file's is not written; when none changes, the file is not touched.
    * The old value is appended to the entry's ``history`` (oldest first), so every earlier
      value stays reachable. A change of an entry without ``reasoning_for`` also records it:
      the value the entry's reasoning was written for (the oldest of its history). The tables
      then say the reasoning is not that of the new value, until its author rewrites the
      reasoning and sets ``reasoning_for`` to the value it now explains.
    * The rest of the file stays byte for byte as it was: comments (also on a ``value`` line),
      reasoning text, line endings, file mode (a style-preserving TOML library, tomlkit).
    * The new values are checked against the same conditions as :func:`load`, and the new file
      must load (with the facts file in use) before it replaces the old one.
    * A lock (filelock) around the read-modify-write: concurrent writers do not lose each
      other's updates. The replacement is atomic (``os.replace`` of a complete temporary file
      in the same folder): a crash leaves the old or the new file, never a partial one; stale
      temporary files of crashed writers are removed by the next write.

    Every error is a :class:`ParameterError` naming the design file. Returns one line per
    change.
    """
    path = Path(path or design_file())
    name = path.name
    lock = filelock.FileLock(str(path.parent / f".{name}.lock"), timeout=LOCK_TIMEOUT)
    try:
        with lock:
            for stale in path.parent.glob(f"{TEMP_PREFIX}*.toml"):
                stale.unlink(missing_ok=True)
            raw = path.read_bytes()
            text = _decode(raw, name)
            new_text, report = _updated_text(text, updates, name)
            if raw.startswith(codecs.BOM_UTF8):
                new_text = "\ufeff" + new_text
            if not report:
                return []
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=TEMP_PREFIX, suffix=".toml")
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(new_text.encode("utf-8"))
                    fh.flush()
                    os.fsync(fh.fileno())
                os.chmod(tmp, stat.S_IMODE(path.stat().st_mode))
                try:
                    load(facts_file(), tmp)      # the new file must load, cross-checks too
                except ParameterError as exc:
                    raise ParameterError(str(exc).replace(Path(tmp).name, name)) from None
                os.replace(tmp, path)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
    except filelock.Timeout:
        raise ParameterError(f"{path}: another program has been writing the design file for "
                             f"{LOCK_TIMEOUT:g} s; nothing was written") from None
    except OSError as exc:
        raise ParameterError(f"{path}: cannot write the design file ({exc.strerror or exc}); "
                             f"nothing was written") from None
    return report
