"""Load ``data/``: facts and design choices, converted to SI once and validated.

``data/parameters.toml`` holds what the sources give (data sheets, the assignment, labelled
assumptions); ``data/design.toml`` holds what the workbook decides (chosen ratio, gains, limits).
Each entry keeps its value and unit as printed in the source; :func:`load` converts them with
pint, checks each against :data:`SCHEMA` (dimension, angle units, physical range) and builds
the frozen dataclasses the models take. Every problem raises :class:`ParameterError` naming the
file, the key, the value and what was expected.
"""
from __future__ import annotations

import difflib
import functools
import math
import numbers
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pint

from .checks import CONDITIONS, ParameterError
from .bolt import BoltParams
from .controllers import PDGains, PIGains
from .drivetrain import DrivetrainParams, OutputGeometry, inertia_budget, total_inertias
from .energy import Battery
from .gearbox import GearDesign, StageGeometry, ToolSpec
from .human import HoldParams, Operator, hold_params
from .motor import MotorParams, MotorRatings

__all__ = ["ParameterError", "Entry", "Parameters", "SCHEMA", "load", "load_entries",
           "DATA_DIR", "FACTS_FILE", "DESIGN_FILE", "write_design_values"]

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
FACTS_FILE = DATA_DIR / "parameters.toml"
DESIGN_FILE = DATA_DIR / "design.toml"

_UREG = pint.UnitRegistry()
_UREG.define("Nm = newton * meter")        # data sheets print "mNm" and "Nm"

#: key -> (SI unit it is converted to, condition, which file it belongs in)
SCHEMA: dict[str, tuple[str, str, str]] = {
    # facts: motor data sheet
    "motor.U_N": ("V", "positive", "facts"),
    "motor.R": ("ohm", "positive", "facts"),
    "motor.P2_max": ("W", "positive", "facts"),
    "motor.eta_max": ("", "fraction", "facts"),
    "motor.n_0": ("rad/s", "positive", "facts"),
    "motor.I_0": ("A", "positive", "facts"),
    "motor.M_H": ("N*m", "positive", "facts"),
    "motor.C_0": ("N*m", "nonnegative", "facts"),
    "motor.C_v": ("N*m*s/rad", "nonnegative", "facts"),
    "motor.k_n": ("rad/s/V", "positive", "facts"),
    "motor.k_E": ("V*s/rad", "positive", "facts"),
    "motor.k_M": ("N*m/A", "positive", "facts"),
    "motor.k_I": ("A/(N*m)", "positive", "facts"),
    "motor.slope": ("rad/s/(N*m)", "positive", "facts"),
    "motor.L": ("H", "positive", "facts"),
    "motor.tau_m": ("s", "positive", "facts"),
    "motor.J": ("kg*m**2", "positive", "facts"),
    "motor.alpha_max": ("rad/s**2", "positive", "facts"),
    "motor.M_cont": ("N*m", "positive", "facts"),
    "motor.M_cont_cooled": ("N*m", "positive", "facts"),
    "motor.I_cont": ("A", "positive", "facts"),
    "motor.I_cont_cooled": ("A", "positive", "facts"),
    "motor.tau_w1": ("s", "positive", "facts"),
    "motor.R_th1": ("K/W", "positive", "facts"),
    # facts: tool, battery, gear, targets
    "tool.T_min": ("N*m", "positive", "facts"),
    "tool.T_max": ("N*m", "positive", "facts"),
    "tool.n_free": ("rad/s", "positive", "facts"),
    "battery.V": ("V", "positive", "facts"),
    "battery.Q": ("A*s", "positive", "facts"),
    "gear.n_stage_max": ("", "above_one", "facts"),
    "task03.omega_ref": ("rad/s", "positive", "facts"),
    "gear.rho": ("kg/m**3", "positive", "facts"),
    "gear.r_g": ("m", "positive", "facts"),
    "gear.C_gr": ("", "above_one", "facts"),
    "gear.b": ("m", "positive", "facts"),
    "gear.b_c": ("m", "positive", "facts"),
    "drivetrain.k_t": ("N*m/rad", "positive", "facts"),
    "drivetrain.d_t": ("N*m*s/rad", "nonnegative", "facts"),
    "drivetrain.d_j": ("N*m*s/rad", "nonnegative", "facts"),
    "shaft.d": ("m", "positive", "facts"),
    "shaft.L": ("m", "positive", "facts"),
    "socket.d_out": ("m", "positive", "facts"),
    "socket.d_in": ("m", "positive", "facts"),
    "socket.L": ("m", "positive", "facts"),
    "bolt.d": ("m", "positive", "facts"),
    "bolt.pitch": ("m", "positive", "facts"),
    "bolt.L": ("m", "positive", "facts"),
    "bolt.A_s": ("m**2", "positive", "facts"),
    "bolt.E": ("Pa", "positive", "facts"),
    "bolt.R_p02": ("Pa", "positive", "facts"),
    "bolt.R_m": ("Pa", "positive", "facts"),
    "bolt.mu_low": ("", "fraction", "facts"),
    "bolt.mu_high": ("", "fraction", "facts"),
    "bolt.r_s": ("m", "positive", "facts"),
    "task07.omega_nut_ref": ("rad/s", "positive", "facts"),
    "task09.T_target": ("N*m", "positive", "facts"),
    "task09.omega_nut_ref": ("rad/s", "positive", "facts"),
    "tool.mass": ("kg", "positive", "facts"),
    "tool.r_cm": ("m", "positive", "facts"),
    "battery.mass": ("kg", "positive", "facts"),
    "battery.r_cm": ("m", "positive", "facts"),
    "operator.r": ("m", "positive", "facts"),
    "operator.m": ("kg", "positive", "facts"),
    "operator.d": ("N*s/m", "nonnegative", "facts"),
    "operator.k": ("N/m", "positive", "facts"),
    "task12.other_phases_share": ("", "nonnegative", "facts"),
    "bolt.plastic_ratio": ("", "fraction", "facts"),
    "scatter.stiffness_cov": ("", "fraction", "facts"),
    "scatter.yield_cov": ("", "fraction", "facts"),
    "rundown.turns_low": ("rad", "positive", "facts"),
    "rundown.turns_high": ("rad", "positive", "facts"),
    # design choices
    "task02.u_step": ("V", "positive", "design"),
    "motor.I_max": ("A", "positive", "design"),
    "gear.n_stage": ("", "above_one", "design"),
    "task03.k_p": ("V*s/rad", "positive", "design"),
    "task03.k_d": ("V*s**2/rad", "nonnegative", "design"),
    "bolt.mu": ("", "fraction", "design"),
    "task07.t_acc": ("s", "positive", "design"),
    "task07.k_p": ("V*s/rad", "positive", "design"),
    "task07.k_i": ("V/rad", "nonnegative", "design"),
    "task09.p.k_p": ("V*s/rad", "positive", "design"),
    "task09.pi.k_p": ("V*s/rad", "positive", "design"),
    "task09.pi.k_i": ("V/rad", "nonnegative", "design"),
    "task10.yield_fraction": ("", "fraction", "design"),
    "task10.T_target_reduced": ("N*m", "positive", "design"),
    "task10.k_p": ("V*s/rad", "positive", "design"),
    "task10.k_i": ("V/rad", "nonnegative", "design"),
    "task13.T_snug": ("N*m", "positive", "design"),
    "task13.gradient_fraction": ("", "fraction", "design"),
    "task13.F_min": ("N", "positive", "design"),
    "task13.samples": ("", "positive", "design"),
    "task13.seed": ("", "nonnegative", "design"),
}

REQUIRED_FIELDS = {"facts": ("value", "unit", "symbol", "description", "source"),
                   "design": ("value", "unit", "symbol", "description", "reasoning")}
OPTIONAL_FIELDS = {"facts": ("reasoning",), "design": ("source", "previous")}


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

    @property
    def is_assumption(self) -> bool:
        return self.source.strip().lower() == "assumption"


@dataclass(frozen=True)
class Parameters:
    """Everything the workbook computes from, SI floats, built by :func:`load`."""

    motor: MotorParams
    ratings: MotorRatings
    tool: ToolSpec
    battery: Battery
    gear: GearDesign
    I_max: float              # current limit respected in tuning [A]
    u_step: float             # task 2 voltage step [V]
    omega_ref: float          # task 3 reference step [rad/s]
    pd_gains: PDGains         # task 3 chosen gains
    stage: StageGeometry      # planetary stage geometry (Roos)
    output: OutputGeometry    # load-side geometry
    drivetrain: DrivetrainParams
    bolt: BoltParams          # with the thread friction chosen in design.toml
    rundown_gains: PIGains    # task 7
    clamp_p_gains: PIGains    # task 9, P controller (k_i = 0)
    clamp_pi_gains: PIGains   # task 9, PI controller
    clamp_final_gains: PIGains  # task 10, with thread friction and the reduced target
    operator: Operator        # translational hand-arm model at the handle
    hold: HoldParams          # tool + operator, rotational about the nut axis
    entries: tuple[Entry, ...]

    def entry(self, key: str) -> Entry:
        """The loaded entry ``key`` (value as printed, SI value, source)."""
        for e in self.entries:
            if e.key == key:
                return e
        raise KeyError(_unknown_key_message(key, [e.key for e in self.entries]))

    def si(self, key: str) -> float:
        """SI value of ``key``."""
        return self.entry(key).si_value

    @property
    def U_max(self) -> float:
        """Voltage limit respected in tuning [V]: the nominal voltage."""
        return self.ratings.U_N


def _unknown_key_message(key, known):
    close = difflib.get_close_matches(key, known, n=3)
    hint = f"; did you mean {close}?" if close else ""
    return f"unknown key {key!r}{hint}"


def _flatten(table: dict, prefix: str = ""):
    for name, item in table.items():
        key = f"{prefix}{name}"
        if isinstance(item, dict) and "value" in item:
            yield key, item
        elif isinstance(item, dict):
            yield from _flatten(item, key + ".")
        else:
            raise ParameterError(f"{key}: expected a table with value, unit, symbol, ..., got "
                                 f"{item!r}")


def _angle_power(quantity) -> float:
    """Exponent of radian in a quantity's base units (pint treats angles as dimensionless)."""
    return dict(quantity.to_base_units().unit_items()).get("radian", 0.0)


def _pint_unit(unit: str) -> str:
    """Data-sheet spelling to pint syntax: ``g·cm²`` -> ``g*cm**2``, ``%`` -> ``percent``."""
    text = unit.strip()
    for old, new in (("·", "*"), ("²", "**2"), ("³", "**3"), ("Ω", "ohm"), ("%", "percent")):
        text = text.replace(old, new)
    return text or "dimensionless"


def convert(value, unit: str, si_unit: str, where: str) -> float:
    """Convert ``value`` in ``unit`` to ``si_unit``; raise ParameterError if impossible."""
    try:
        q = _UREG.Quantity(float(value), _pint_unit(unit))
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError,
            AttributeError, TypeError, ValueError, SyntaxError) as exc:
        raise ParameterError(f"{where}: unit {unit!r} is not a known unit "
                             f"(expected a unit convertible to [{si_unit or '1'}]): {exc}") \
            from None
    target = _UREG.Quantity(1.0, _pint_unit(si_unit))
    if q.dimensionality != target.dimensionality:
        raise ParameterError(f"{where}: unit {unit!r} has dimension {q.dimensionality}, "
                             f"expected a unit convertible to [{si_unit or '1'}] "
                             f"({target.dimensionality})")
    if _angle_power(q) != _angle_power(target):
        raise ParameterError(f"{where}: unit {unit!r} does not carry the angle that "
                             f"[{si_unit}] does (per rad, per rpm, ...); write the angle "
                             f"explicitly so rad/s and Hz cannot be confused")
    return float(q.to(_pint_unit(si_unit)).magnitude)


def load_entries(path: Path, kind: str) -> list[Entry]:
    """Read one TOML file of ``kind`` ('facts' or 'design') and validate every entry."""
    path = Path(path)
    where_file = path.name
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{path}: data file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{where_file}: not valid TOML: {exc}") from None
    entries = []
    expected_keys = [k for k, spec in SCHEMA.items() if spec[2] == kind]
    for key, item in _flatten(raw):
        where = f"{where_file}: {key}"
        if key not in SCHEMA:
            raise ParameterError(f"{where_file}: {_unknown_key_message(key, list(SCHEMA))} "
                                 f"(expected one of the keys in nutrunner_lib.params.SCHEMA)")
        si_unit, condition, belongs = SCHEMA[key]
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
            raise ParameterError(f"{where}: unknown field(s) {extra}; expected "
                                 f"{list(REQUIRED_FIELDS[kind] + OPTIONAL_FIELDS[kind])}")
        value = item["value"]
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
                not math.isfinite(value):
            raise ParameterError(f"{where}: value = {value!r}: expected a finite number in "
                                 f"the unit {item['unit']!r}")
        source = " ".join(str(item.get("source", "design choice")).split())
        reasoning = str(item.get("reasoning", "")).strip()
        if kind == "facts" and source.strip().lower() == "assumption" and not reasoning:
            raise ParameterError(f"{where}: an assumption needs a 'reasoning' field saying why "
                                 f"the value is reasonable")
        si_value = convert(value, str(item["unit"]), si_unit, where)
        expected, test = CONDITIONS[condition]
        if not test(si_value):
            raise ParameterError(f"{where}: value = {value!r} {item['unit']}: expected "
                                 f"{expected} (in {si_unit or '1'})")
        entries.append(Entry(key, float(value), str(item["unit"]), si_value, si_unit or "1",
                             str(item["symbol"]), str(item["description"]), source,
                             " ".join(reasoning.split()), where_file, kind))
    seen = [e.key for e in entries]
    missing = [k for k in expected_keys if k not in seen]
    if missing:
        raise ParameterError(f"{where_file}: missing entries {missing}")
    return entries


@functools.lru_cache(maxsize=8)
def _load_cached(facts: Path, design: Path, _stamp) -> Parameters:
    entries = load_entries(facts, "facts") + load_entries(design, "design")
    v = {e.key: e.si_value for e in entries}
    motor = MotorParams(R=v["motor.R"], L=v["motor.L"], k_M=v["motor.k_M"],
                        k_E=v["motor.k_E"], J=v["motor.J"], b=v["motor.C_v"])
    ratings = MotorRatings(**{f: v[f"motor.{f}"] for f in MotorRatings.__dataclass_fields__})
    tool = ToolSpec(T_min=v["tool.T_min"], T_max=v["tool.T_max"], n_free=v["tool.n_free"])
    if tool.T_min >= tool.T_max:
        raise ParameterError(f"{facts.name}: tool.T_min = {tool.T_min} N·m must be below "
                             f"tool.T_max = {tool.T_max} N·m")
    gear = GearDesign(n_stage=v["gear.n_stage"], n_stage_max=v["gear.n_stage_max"])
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
    if not v["bolt.mu_low"] <= v["bolt.mu"] <= v["bolt.mu_high"]:
        raise ParameterError(f"{design.name}: bolt.mu = {v['bolt.mu']}: expected a value within "
                             f"the typical range [{v['bolt.mu_low']}, {v['bolt.mu_high']}] of "
                             f"{facts.name}")
    operator = Operator(m=v["operator.m"], d=v["operator.d"], k=v["operator.k"],
                        r=v["operator.r"])
    return Parameters(
        motor=motor, ratings=ratings, tool=tool,
        battery=Battery(V=v["battery.V"], Q=v["battery.Q"]), gear=gear,
        I_max=v["motor.I_max"], u_step=v["task02.u_step"], omega_ref=v["task03.omega_ref"],
        pd_gains=PDGains(k_p=v["task03.k_p"], k_d=v["task03.k_d"]), stage=stage,
        output=output, drivetrain=drivetrain, bolt=bolt,
        rundown_gains=PIGains(v["task07.k_p"], v["task07.k_i"]),
        clamp_p_gains=PIGains(v["task09.p.k_p"], 0.0),
        clamp_pi_gains=PIGains(v["task09.pi.k_p"], v["task09.pi.k_i"]),
        clamp_final_gains=PIGains(v["task10.k_p"], v["task10.k_i"]), operator=operator,
        hold=hold_params(operator, v["tool.mass"], v["tool.r_cm"], v["battery.mass"],
                         v["battery.r_cm"]), entries=tuple(entries))


def load(facts: str | Path | None = None, design: str | Path | None = None) -> Parameters:
    """Load and validate the workbook's parameters.

    Parameters
    ----------
    facts, design : path, optional
        The facts and design-choice files; default ``data/parameters.toml`` and
        ``data/design.toml`` of this checkout.

    Returns
    -------
    Parameters
        Frozen dataclasses of SI floats, plus every entry as printed in its source.
    """
    facts = Path(facts or FACTS_FILE).resolve()
    design = Path(design or DESIGN_FILE).resolve()
    # The files' modification times are part of the cache key: an edited file is read again.
    stamp = tuple(p.stat().st_mtime_ns if p.exists() else None for p in (facts, design))
    return _load_cached(facts, design, stamp)


def _table_block(lines, key):
    """Index range ``[start, end)`` of the TOML table ``[key]`` in ``lines``."""
    header = f"[{key}]"
    try:
        start = next(k for k, line in enumerate(lines) if line.strip() == header)
    except StopIteration:
        raise ParameterError(f"design file: no entry [{key}] to update") from None
    end = next((k for k in range(start + 1, len(lines)) if lines[k].lstrip().startswith("[")),
               len(lines))
    return start, end


def write_design_values(updates: dict, path: str | Path | None = None) -> list[str]:
    """Write design choices (SI values) into ``design.toml``, atomically, keeping the old value.

    Only keys that the schema marks as design choices are accepted; facts are never touched. Each
    value is converted to the unit its entry is written in, the old value goes to ``previous``
    (so a change can be undone), the new file is validated by loading it, and only then does it
    replace the old one (``os.replace`` of a complete temporary file in the same folder: a crash
    leaves either the old or the new file, never a partial one). Returns one line per change.
    """
    import os
    import tempfile

    path = Path(path or DESIGN_FILE)
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    raw = tomllib.loads(text)
    entries = dict(_flatten(raw))
    report = []
    for key, si_value in updates.items():
        if key not in SCHEMA or SCHEMA[key][2] != "design":
            raise ParameterError(f"write_design_values: {key!r} is not a design choice; "
                                 f"expected one of {[k for k, v in SCHEMA.items() if v[2] == 'design']}")
        item = entries[key]
        si_unit, condition, _ = SCHEMA[key]
        per_unit = convert(1.0, str(item["unit"]), si_unit, f"{path.name}: {key}")
        value = float(si_value) / per_unit
        expected, test = CONDITIONS[condition]
        if not (math.isfinite(value) and test(float(si_value))):
            raise ParameterError(f"write_design_values: {key} = {si_value!r}: expected {expected}")
        start, end = _table_block(lines, key)
        block = [ln for ln in lines[start:end] if not ln.lstrip().startswith("previous")]
        old = item["value"]
        new_block = []
        for ln in block:
            if ln.lstrip().startswith("value"):
                new_block.append(f"value = {value:.6g}\n")
                new_block.append(f"previous = {old!r}\n")
            else:
                new_block.append(ln)
        lines[start:end] = new_block
        report.append(f"{key} = {value:.6g} {item['unit']} (previous {old!r})")
    new_text = "".join(lines)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".design-", suffix=".toml")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(new_text)
            fh.flush()
            os.fsync(fh.fileno())
        load_entries(Path(tmp), "design")          # the new file must load
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return report
