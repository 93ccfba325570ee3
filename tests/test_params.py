"""The data loader: SI conversion against hand arithmetic, and one error per kind of bad input."""
import math
from pathlib import Path

import pytest

from nutrunner_lib import ParameterError, load
from nutrunner_lib.models.motor import MotorParams

RPM = 2 * math.pi / 60      # rad/s per rpm, written out independently of pint


def test_conversions_match_hand_arithmetic(P):
    assert P.motor.k_E == pytest.approx(4.555e-3 / RPM, rel=1e-12)
    assert P.motor.k_M == pytest.approx(43.5e-3, rel=1e-12)
    assert P.motor.J == pytest.approx(60e-3 * 1e-4, rel=1e-12)      # g·cm² -> kg·m²
    assert P.motor.L == pytest.approx(110e-6, rel=1e-12)
    assert P.motor.b == pytest.approx(1.3e-3 * 1e-3 / RPM, rel=1e-12)  # mNm/rpm -> N·m·s/rad
    assert P.ratings.n_0 == pytest.approx(5500 * RPM, rel=1e-12)
    assert P.ratings.eta_max == pytest.approx(0.795)
    assert P.battery.Q == pytest.approx(2.6 * 3600)
    assert P.tool.n_free == pytest.approx(375 * RPM)
    assert P.design.task16.tool_angle_bound == pytest.approx(5 * math.pi / 180, rel=1e-12)  # °



def test_the_cached_unit_registry_converts_as_parsed_definitions_do(P, tmp_path, monkeypatch):
    """pint's disk cache gives the units a fresh parse gives, and a cache cut short heals."""
    import pint

    from nutrunner_lib import params

    monkeypatch.setenv(params.CACHE_ENV, str(tmp_path / "nutrunner"))
    params._unit_registry()                                   # writes the cache
    pickles = sorted(tmp_path.rglob("*.pickle"))
    assert pickles, "no cache written"
    cached = params._unit_registry()                          # reads it
    parsed = pint.UnitRegistry()
    parsed.define("Nm = newton * meter")

    def si(reg, e):
        q = reg.Quantity(e.value, params._pint_unit(e.unit))
        return q.to(params._pint_unit(e.si_unit)).magnitude

    for e in P.entries:
        assert si(cached, e) == si(parsed, e) == e.si_value, e.key
    sizes = [p.stat().st_size for p in pickles]
    for p in pickles:                                         # another kernel's write, cut short
        p.write_bytes(p.read_bytes()[:100])
    healed = params._unit_registry()
    assert [p.stat().st_size for p in pickles] == sizes       # written again, whole
    assert all(si(healed, e) == e.si_value for e in P.entries)


def test_the_cache_folder_never_fails(tmp_path, monkeypatch):
    """``$NUTRUNNER_CACHE`` first; where the platform names no cache folder, a temporary one."""
    import tempfile

    import platformdirs

    from nutrunner_lib import params

    monkeypatch.setenv(params.CACHE_ENV, str(tmp_path / "mine"))
    assert params.user_cache() == tmp_path / "mine"
    monkeypatch.delenv(params.CACHE_ENV)

    def no_home(*_args, **_kwargs):
        raise KeyError("HOME")

    monkeypatch.setattr(platformdirs, "user_cache_path", no_home)
    assert params.user_cache() == Path(tempfile.gettempdir()) / "nutrunner-cache"

def test_entries_keep_source_units_and_sources(P):
    e = P.entry("motor.k_E")
    assert (e.value, e.unit, e.si_unit) == (4.555, "mV/rpm", "V*s/rad")
    assert "row 11" in e.source
    assumption = P.entry("gear.n_stage_max")
    assert assumption.is_assumption and assumption.reasoning
    assert P.entry("gear.n_stage").kind == "design"
    with pytest.raises(KeyError, match="did you mean"):
        P.entry("motor.k_e")


def test_facts_and_design_are_apart(P):
    kinds = {e.key: e.kind for e in P.entries}
    assert kinds["task03.k_p"] == "design" and kinds["motor.R"] == "facts"


def _load(facts, design):
    return load(facts, design)


@pytest.mark.parametrize("which, old, new, pattern", [
    ("facts", '[motor.L]\nvalue = 110\nunit = "µH"', '[motor.L]\nvalue = 110\nunit = "rpm"',
     r"parameters.toml:\d+: motor.L: unit 'rpm' has dimension"),
    ("facts", 'value = 718\nunit = "mNm"', 'value = 718\nunit = "rpm"',
     r"motor.M_H: unit 'rpm' has dimension 1 / \[time\], expected a unit convertible to \[N\*m\]"),
    ("facts", 'value = 1.45\nunit = "Ω"', 'value = -1.45\nunit = "Ω"',
     r"motor.R: value = -1.45 Ω: expected a finite number > 0"),
    ("facts", 'value = 60\nunit = "g·cm²"', 'value = 0\nunit = "g·cm²"',
     r"motor.J: value = 0 g·cm²: expected a finite number > 0"),
    ("facts", 'value = 1.45\n', 'value = "1.45"\n',
     r"motor.R: value = '1.45': expected a finite number"),
    ("facts", 'value = 1.45\n', 'value = nan\n', r"motor.R: value = nan: expected a finite"),
    ("facts", 'value = 1.45\n', 'value = true\n', r"motor.R: value = True: expected a finite"),
    ("facts", 'unit = "µH"', 'unit = "blorbs"',
     r"motor.L: unit 'blorbs' is not a known unit"),
    ("facts", 'value = 12\nunit = "rad/s"', 'value = 12\nunit = "Hz"',
     r"task03.omega_ref: unit 'Hz' does not carry the angle"),
    ("facts", "[motor.R]", "[motor.Rr]", r"unknown key 'motor.Rr'; did you mean \['motor.R'"),
    ("facts", "[motor.tau_m]", "[motor.tau_mm]", r"unknown key 'motor.tau_mm'"),
    ("facts", 'symbol = "R"\n', '', r"motor.R: missing field\(s\) \['symbol'\]"),
    ("facts", 'symbol = "R"\n', 'symbol = "R"\ncolour = "red"\n',
     r"motor.R: unknown field\(s\) \['colour'\]"),
    ("facts", 'source = "assumption"\nreasoning', 'source = "assumption"\nnotes',
     r"gear.n_stage_max: unknown field"),
    # a design write's field in the facts file: where it belongs, not a hint at itself
    ("facts", 'symbol = "R"\n', 'symbol = "R"\nreasoning_for = 1.5\n',
     r"motor.R: unknown field\(s\) \['reasoning_for'\]; 'reasoning_for' is a field of design "
     r"choices only; expected"),
    ("design", "[gear.n_stage]", "[motor.R]", r"design.toml:\d+: motor.R: this key is a fact"),
    ("design", 'value = 9\n', 'value = 1\n', r"gear.n_stage: value = 1: expected a finite "
                                             r"number > 1"),
    ("design", 'unit = "V·s/rad"', 'unit = "V·s"', r"task03.k_p: unit 'V·s' does not carry"),
])
def test_bad_input_names_file_key_value_and_expectation(data_copy, which, old, new, pattern):
    facts, design, edit = data_copy
    edit(which, old, new)
    with pytest.raises(ParameterError, match=pattern):
        _load(facts, design)


def test_missing_entry_is_named(data_copy):
    facts, design, edit = data_copy
    text = facts.read_text(encoding="utf-8")
    start = text.index("[motor.R_th1]")
    end = text.index("# --- Atlas")
    facts.write_text(text[:start] + text[end:], encoding="utf-8")
    with pytest.raises(ParameterError, match=r"parameters.toml: missing entries \[.motor.R_th1.\]"):
        _load(facts, design)


def test_assumption_needs_reasoning(data_copy):
    facts, design, edit = data_copy
    text = facts.read_text(encoding="utf-8")
    start = text.index('reasoning = """A simple')
    facts.write_text(text[:start], encoding="utf-8")
    with pytest.raises(ParameterError, match="gear.n_stage_max: an assumption needs a 'reasoning'"):
        _load(facts, design)


def test_missing_file_and_bad_toml(data_copy, tmp_path):
    facts, design, edit = data_copy
    with pytest.raises(ParameterError, match="data file not found"):
        _load(tmp_path / "nope.toml", design)
    facts.write_text("[motor.R\nvalue = 1", encoding="utf-8")
    with pytest.raises(ParameterError, match="not valid TOML"):
        _load(facts, design)


def test_edited_file_is_read_again(data_copy):
    facts, design, edit = data_copy
    assert _load(facts, design).gear.n_stage == 9
    edit("design", "value = 9\n", "value = 10\n")
    assert _load(facts, design).gear.n_stage == 10


@pytest.mark.parametrize("field, value, pattern", [
    ("R", -1.0, r"MotorParams: R = -1.0: expected a finite number > 0"),
    ("J", 0.0, r"MotorParams: J = 0.0: expected a finite number > 0"),
    ("L", float("inf"), r"MotorParams: L = inf"),
    ("b", float("nan"), r"MotorParams: b = nan: expected a finite number >= 0"),
    ("k_M", "0.04", r"MotorParams: k_M = '0.04': expected a finite number > 0, got a str"),
])
def test_model_dataclasses_reject_bad_values(P, field, value, pattern):
    import dataclasses
    with pytest.raises(ParameterError, match=pattern):
        dataclasses.replace(P.motor, **{field: value})


def test_model_dataclass_fields_are_floats():
    m = MotorParams(R=1, L=1, k_M=1, k_E=1, J=1)
    assert isinstance(m.R, float) and m.b == 0.0


def test_every_design_key_names_the_notebooks_that_read_it(P):
    """The Keep message and the design-variant tests re-run the notebooks of ``READ_BY``: a
    design key missing from it would be re-run nowhere."""
    from nutrunner_lib.params import READ_BY

    design = {e.key for e in P.entries if e.kind == "design"}
    assert design == set(READ_BY), (sorted(design - set(READ_BY)), sorted(set(READ_BY) - design))


def test_task16_is_re_run_for_every_design_key_its_study_reads(P):
    """Task 16's study starts from the design: a design key that moves the nominal design's
    headline results, or what its conclusions compare them with (the current limit, the
    stage-ratio rule, task 16's own bound), must name task 16 in ``READ_BY``."""
    from nutrunner_lib.params import READ_BY, variant
    from nutrunner_lib.studies import sensitivity

    def seen(Q):
        return (sensitivity.headline(Q, method="exact"), Q.I_max, Q.U_max, Q.gear.practical,
                Q.design.task16)

    nominal = seen(P)
    missing = []
    for key in READ_BY:
        if key.startswith(("task13.", "task16.")):      # the other study's, and its own
            continue
        Q = variant(P, {key: P.entry(key).si_value * 1.05}, design_rules=False)
        if seen(Q) != nominal and 16 not in READ_BY[key]:
            missing.append(key)
    assert not missing, f"task 16 reads {missing} but READ_BY does not say so"
    assert all(READ_BY[k] == (16,) for k in READ_BY if k.startswith("task16."))


def test_friction_cases_are_the_ends_and_the_design_each_once(P):
    r = P.design.friction
    assert r.cases(P.bolt.mu) == (r.low, P.bolt.mu, r.high)        # the committed design
    assert r.cases(r.high) == (r.low, r.high)                       # a design at an end
    assert r.cases(r.low) == (r.low, r.high)
    assert r.cases((r.low + r.high) / 2) == tuple(sorted(r.cases((r.low + r.high) / 2)))


def test_no_symbol_names_two_quantities_of_the_plant(P):
    """Across the entries of data/ and the parameters computed from them (the report's front
    tables), one symbol is one quantity of the plant: the gears' face width is b_w, not the
    linear motor model's viscous friction b. The design choices repeat theirs per task (each
    task's k_p), under the task's heading."""
    from nutrunner_lib.studies import results

    ents = P.entries() if callable(P.entries) else P.entries
    seen = {}
    named = [(e.key, e.symbol) for e in (ents.values() if isinstance(ents, dict) else ents)]
    named += [(k, results.key_info(k).symbol) for k in results.compute(P, studies=False)[
        "parameters"] if k not in dict(named)]
    for key, symbol in named:
        if not key.startswith("task") and symbol:
            assert symbol not in seen, (symbol, seen.get(symbol), key)
            seen[symbol] = key
    assert seen["b"] == "motor.b" and seen["b_w"] == "gear.b"
