"""Every data error in one line: each attack on data/ ends as a ParameterError naming the file
(and the key and line where there is one) — from the loader, and as one line from the CLI."""
import os
import re
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nutrunner_lib import ParameterError, load


def _load(facts, design):
    return load(facts, design)


# (file, old text, new text, what the message must say)
ATTACKS = [
    ("facts", "value = 1.45\n", "value = 1e300\n", r"parameters.toml:\d+: motor.R: .*sane range"),
    ("facts", "[motor.L]\nvalue = 110\n", "[motor.L]\nvalue = 1e-300\n",
     r"parameters.toml:\d+: motor.L: .*sane range"),
    ("facts", "[scatter.stiffness_cov]\nvalue = 0.05", "[scatter.stiffness_cov]\nvalue = 0.9",
     r"parameters.toml:\d+: scatter.stiffness_cov: value = 0.9 is outside the sane range "
     r"\[0, 0.3\]; check its unit"),
    ("design", "[gear.n_stage]\nvalue = 9", "[gear.n_stage]\nvalue = 1e6",
     r"design.toml:\d+: gear.n_stage = 1e\+06: expected at most gear.n_stage_max = 10 of "
     r"parameters.toml:\d+ "),
    ("design", "[task07.t_acc]\nvalue = 0.05", "[task07.t_acc]\nvalue = 1e-9",
     r"design.toml:\d+: task07.t_acc: .*sane range"),
    ("design", "[task13.samples]\nvalue = 10000", "[task13.samples]\nvalue = 0.5",
     r"design.toml:\d+: task13.samples: value = 0.5: expected a whole number in "
     r"\[1, 200,000\]$"),                      # a dimensionless value without a unit "1"
    ("design", "[task13.samples]\nvalue = 10000", "[task13.samples]\nvalue = 1e12",
     r"design.toml:\d+: task13.samples: .*whole number in \[1, 200,000\]"),
    ("design", "[task13.samples]\nvalue = 10000", "[task13.samples]\nvalue = 1",
     r"design.toml:\d+: task13.samples: value = 1 is outside the sane range \[100, 200000\]"),
    ("design", "[task13.gradient_fraction]\nvalue = 0.5", "[task13.gradient_fraction]\nvalue = 1",
     r"design.toml:\d+: task13.gradient_fraction: value = 1: expected a finite number in "
     r"\(0, 1\)$"),
    ("design", "[task13.seed]\nvalue = 20261213", "[task13.seed]\nvalue = 1.5",
     r"design.toml:\d+: task13.seed: .*whole number"),
    ("design", "[task03.k_p]\nvalue = 2.0", "[task03.k_p]\nvalue = 1e4",
     r"design.toml:\d+: task03.k_p: .*sane range"),
    ("facts", "value = 1.45\n", "value = " + "9" * 400 + "\n",
     r"parameters.toml:\d+: motor.R: value = 9\.999e\+399 \(a whole number of 400 digits\): "
     r"expected a finite number in the unit 'Ω'$"),        # not the 400 digits
    ("facts", 'unit = "Ω"', 'unit = "1/0"', r"parameters.toml:\d+: motor.R: unit '1/0' is not a"),
    ("facts", 'unit = "Ω"', 'unit = "__import__(\'os\').system(\'true\')"',
     r"parameters.toml:\d+: motor.R: unit .* is not a unit"),
    ("facts", 'unit = "Ω"', 'unit = "ohm**ohm"', r"parameters.toml:\d+: motor.R: unit"),
    ("facts", "[motor.R]\nvalue = 1.45", "[motor.R]\nvaleu = 1.45",
     r"parameters.toml:\d+: motor.R: missing field 'value' \('valeu' is not a field; did you "
     r"mean"),
    ("design", 'reasoning = "The rundown design of task 7 (task07.k_i; see task09.pi.k_p)."',
     'reasoning = "x"\nsymbl = "k"', r"design.toml:\d+: task09.pi.k_i: unknown field\(s\) "
     r"\['symbl'\]; did you mean 'symbol'"),
    ("design", "[bolt.mu]\nvalue = 0.15", "[bolt.mu]\nvalue = 0.9",
     r"design.toml:\d+: bolt.mu = 0.9: expected a value within the typical range "
     r"\[0.1, 0.2\] \(bolt.mu_low and bolt.mu_high of parameters.toml:\d+\)$"),
    ("design", "[gear.n_stage]\nvalue = 9", "[gear.n_stage]\nvalue = 5",
     r"design.toml:\d+: gear.n_stage = 5: the stall torque at the nut, n_s² M_H = 17.95 N·m, is "
     r"below the tool's largest torque tool.T_max = 50 N·m of parameters.toml:\d+; expected a "
     r"stage ratio of at least 8.345"),
    ("design", "[task13.T_snug]\nvalue = 6", "[task13.T_snug]\nvalue = 16",
     r"design.toml:\d+: task13.T_snug = 16 N·m: expected below the reduced torque target "
     r"task10.T_target_reduced = 15 N·m of design.toml:\d+ \(task 13's angle and gradient "
     r"strategies start from the snug torque, before the switch-off\)$"),
    # at or below the plastic ratio's plausible top the yield-point strategy may never stop
    ("design", "[task13.gradient_fraction]\nvalue = 0.5",
     "[task13.gradient_fraction]\nvalue = 0.05",
     r"design.toml:\d+: task13.gradient_fraction = 0.05: expected above 0.1, the top of the "
     r"plausible range of bolt.plastic_ratio of parameters.toml:\d+ \(past yield the torque "
     r"gradient falls to that share of the elastic one: a fraction not above it may never see "
     r"the bolt yield, and the yield-point strategy never switches off\)$"),
    # a target beyond the tool's torque range: no ratio on task 15's grid is sized for it
    ("design", "[task10.T_target_reduced]\nvalue = 15", "[task10.T_target_reduced]\nvalue = 150",
     r"design.toml:\d+: task10.T_target_reduced = 150 N·m: expected at most the tool's largest "
     r"torque tool.T_max = 50 N·m of parameters.toml:\d+ \(the torque range the drive is sized "
     r"for in task 5\)$"),
    ("design", "[task02.u_step]\nvalue = 24", "[task02.u_step]\nvalue = 100",
     r"design.toml:\d+: task02.u_step = 100 V: expected at most the nominal voltage motor.U_N "
     r"= 24 V of parameters.toml:\d+ \(the winding's rating, and the supply the drive gives "
     r"the motor\)$"),
    # a gain the loader's sane range allows but its tuner's slider cannot show
    ("design", "[task03.k_p]\nvalue = 2.0", "[task03.k_p]\nvalue = 1000",
     r"design.toml:\d+: task03.k_p = 1000 V·s/rad: expected a value in \[0.01, 20\] V·s/rad, "
     r"the range of the task 3 tuner's slider$"),
    ("design", "[task07.k_i]\nvalue = 27", "[task07.k_i]\nvalue = 0",
     r"design.toml:\d+: task07.k_i = 0 V/rad: expected a value in \[0.01, 10000\] V/rad, the "
     r"range of the task 7 tuner's slider$"),
    ("facts", "[tool.T_min]\nvalue = 15", "[tool.T_min]\nvalue = 80",
     r"parameters.toml:\d+: tool.T_min = 80.0 N·m must be below tool.T_max = 50.0 N·m$"),
]


@pytest.mark.parametrize("which, old, new, pattern", ATTACKS)
def test_each_attack_is_one_clear_error(data_copy, which, old, new, pattern):
    facts, design, edit = data_copy
    edit(which, old, new)
    with pytest.raises(ParameterError, match=pattern) as info:
        _load(facts, design)
    message = str(info.value)
    assert "\n" not in message
    # every file:line the message names is the table header of an entry it names
    for name, line in re.findall(r"(parameters|design)\.toml:(\d+)", message):
        text = (facts if name == "parameters" else design).read_text(encoding="utf-8")
        header = text.splitlines()[int(line) - 1].strip()
        assert header.startswith("[") and header[1:-1] in message, (message, header)


def test_a_file_that_is_not_utf8_names_its_line(data_copy):
    facts, design, _ = data_copy
    raw = design.read_bytes().replace(b"N\xc2\xb7m", b"N\xb7m", 1)     # latin-1 middle dot
    design.write_bytes(raw)
    with pytest.raises(ParameterError, match=r"design.toml: line \d+, column \d+: byte 0xb7 is "
                                             r"not UTF-8 text"):
        _load(facts, design)


def test_a_byte_order_mark_is_accepted(data_copy, P):
    facts, design, _ = data_copy
    design.write_bytes(b"\xef\xbb\xbf" + design.read_bytes())
    assert _load(facts, design).pd_gains == P.pd_gains


def test_the_cli_prints_one_line_and_the_traceback_only_with_debug(data_copy):
    facts, design, edit = data_copy
    edit("design", "[task03.k_p]\nvalue = 2.0", "[task03.k_p]\nvalue = 1e300")
    env = {**os.environ, "NUTRUNNER_FACTS": str(facts), "NUTRUNNER_DESIGN": str(design)}
    run = [sys.executable, "-m", "nutrunner_lib"]
    proc = subprocess.run(run + ["results"], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: design.toml:")
    assert "task03.k_p" in lines[0]
    debug = subprocess.run(run + ["--debug", "results"], capture_output=True, text=True,
                           env=env, timeout=120)
    assert debug.returncode != 0 and "Traceback" in debug.stderr


# --- fuzzing: mutations of the data files raise ParameterError, naming the file, or load -----

_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30),
                    st.text(max_size=8), st.booleans(), st.lists(st.integers(), max_size=2))
_UNITS = st.one_of(st.sampled_from(["mNm", "rpm", "1/0", "m**m", "µH", "", "V*s", "%", "kg^2",
                                    "Hz", "degC", "1e400 m", "((", "N·m·"]),
                   st.text(max_size=12))


def _toml(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(value), repr(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(str(v) for v in value) + "]"
    return str(value)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(which=st.sampled_from(["facts", "design"]), line=st.integers(0, 10**6),
       kind=st.sampled_from(["value", "unit", "key", "field", "bytes", "drop"]),
       value=_VALUES, unit=_UNITS, junk=st.binary(min_size=1, max_size=6))
def test_fuzzed_data_files_raise_only_parameter_errors_naming_the_file(
        data_copy, which, line, kind, value, unit, junk):
    facts, design, _ = data_copy
    path = facts if which == "facts" else design
    original = path.read_bytes()
    lines = original.split(b"\n")
    targets = {"value": b"value =", "unit": b"unit =", "key": b"[", "field": b"symbol ="}
    if kind in targets:
        hits = [k for k, ln in enumerate(lines) if ln.startswith(targets[kind])]
        k = hits[line % len(hits)]
        if kind == "value":
            lines[k] = b"value = " + _toml(value).encode()
        elif kind == "unit":
            lines[k] = b"unit = " + _toml(unit).encode("utf-8", "surrogatepass")
        elif kind == "key":
            lines[k] = b"[" + lines[k][1:-1][::-1] + b"]"
        else:
            lines[k] = b"symbl = " + lines[k][len(b"symbol = "):]
    elif kind == "bytes":
        k = line % len(lines)
        lines[k] = lines[k][:3] + junk + lines[k][3:]
    else:
        del lines[line % len(lines)]
    path.write_bytes(b"\n".join(lines))
    try:
        _load(facts, design)
    except ParameterError as exc:
        assert path.name in str(exc) or "parameters.toml / design.toml" in str(exc), str(exc)
        assert "\n" not in str(exc).strip() or "not valid TOML" in str(exc)
    finally:
        path.write_bytes(original)
