"""Design writes are safe: exact values, the rest of the file byte for byte, a history, a lock
against concurrent writers, atomic replacement, refusals that name design.toml."""
import multiprocessing
import os
import signal
import stat
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from nutrunner_lib import ParameterError, load
from nutrunner_lib.params import write_design_values

ROOT = Path(__file__).resolve().parent.parent


def _entry(path, key):
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    for part in key.split("."):
        data = data[part]
    return data


def test_values_are_written_exactly_as_given(data_copy):
    facts, design, _ = data_copy
    write_design_values({"task13.seed": 20261214, "task07.k_p": 0.294414123456789}, design)
    assert _entry(design, "task13.seed")["value"] == 20261214
    assert "value = 20261214\n" in design.read_text(encoding="utf-8")
    assert _entry(design, "task07.k_p")["value"] == 0.294414123456789
    assert load(facts, design).rundown_gains.k_p == 0.294414123456789


def test_the_rest_of_the_file_is_kept_byte_for_byte(data_copy):
    facts, design, edit = data_copy
    edit("design", "[task03.k_p]\nvalue = 2.0", "[task03.k_p]  # a header comment\n"
                                              "value = 2.0  # an inline comment")
    edit("design", 'reasoning = """The largest gain', 'reasoning = """value = 7 is not a value\n'
                                                     'previous = 3 neither\nThe largest gain')
    before = design.read_text(encoding="utf-8")
    write_design_values({"task03.k_p": 1.5}, design)
    after = design.read_text(encoding="utf-8")
    assert "value = 1.5  # an inline comment" in after
    assert "[task03.k_p]  # a header comment" in after
    assert "value = 7 is not a value\nprevious = 3 neither" in after
    # only the value line changed; the history and the value the reasoning is for were added
    removed = set(before.splitlines()) - set(after.splitlines())
    added = set(after.splitlines()) - set(before.splitlines())
    assert removed == {"value = 2.0  # an inline comment"}
    assert added == {"value = 1.5  # an inline comment", "history = [2.0]",
                     "reasoning_for = 2.0"}


def test_a_changed_value_says_its_reasoning_is_another_values(data_copy):
    """The first write records the value the reasoning explains; later writes keep it; the
    value written back makes the reasoning current again; a student who rewrote the reasoning
    sets reasoning_for to their value, and the next write keeps that."""
    facts, design, edit = data_copy
    assert load(facts, design).entry("task03.k_p").reasoning_for is None
    write_design_values({"task03.k_p": 1.5}, design)
    write_design_values({"task03.k_p": 1.2}, design)
    e = load(facts, design).entry("task03.k_p")
    assert (e.value, e.reasoning_for, e.reasoning_is_stale) == (1.2, 2.0, True)
    assert _entry(design, "task03.k_p")["reasoning_for"] == 2.0
    assert not load(facts, design).entry("task03.k_d").reasoning_is_stale   # not written
    write_design_values({"task03.k_p": 2.0}, design)
    assert not load(facts, design).entry("task03.k_p").reasoning_is_stale
    write_design_values({"task03.k_p": 1.2}, design)
    edit("design", 'reasoning = """The largest gain', 'reasoning = """My own reasons. The')
    edit("design", "reasoning_for = 2.0\n", "reasoning_for = 1.2\n")
    assert not load(facts, design).entry("task03.k_p").reasoning_is_stale
    write_design_values({"task03.k_p": 1.4}, design)
    assert load(facts, design).entry("task03.k_p").reasoning_for == 1.2


@pytest.mark.parametrize("kept", ["history = [2.0, 1.5]", "previous = 2.0"])
def test_a_value_kept_before_reasoning_for_was_recorded_is_labelled_too(data_copy, kept):
    """An entry a design write changed before reasoning_for existed (a history, or the older
    writer's previous): its reasoning is the oldest value's, and the next write records so."""
    facts, design, edit = data_copy
    edit("design", "[task03.k_p]\nvalue = 2.0", f"[task03.k_p]\nvalue = 1.7\n{kept}")
    e = load(facts, design).entry("task03.k_p")
    assert (e.reasoning_for, e.reasoning_is_stale) == (2.0, True)
    write_design_values({"task03.k_p": 1.6}, design)
    assert _entry(design, "task03.k_p")["reasoning_for"] == 2.0
    assert _entry(design, "task03.k_p")["history"][0] == 2.0


def test_a_variant_of_a_design_choice_is_not_what_its_reasoning_explains(P):
    from nutrunner_lib.params import variant
    e = variant(P, {"task03.k_p": 1.2}).entry("task03.k_p")
    assert (e.value, e.reasoning_for, e.reasoning_is_stale) == (1.2, 2.0, True)
    assert not variant(P, {"task03.k_p": 2.0}).entry("task03.k_p").reasoning_is_stale
    assert variant(P, {"motor.R": 1.5}).entry("motor.R").reasoning_for is None   # a fact


def test_a_choice_whose_reasoning_names_a_changed_one_is_marked(P):
    """Task 7's k_p is reasoned from task07.tau_cl: with the time constant changed alone, the
    gain's reasoning may be stale too, and the notebook's table and the front page say so;
    with the committed design, or the gain changed as well, nothing is marked."""
    from nutrunner_lib.display.tables import parameter_table
    from nutrunner_lib.params import variant
    from nutrunner_lib.workbook import report
    assert "task07.tau_cl" in P.entry("task07.k_p").reasoning     # what the rule reads
    assert P.reasoning_rests_on("task07.k_p") == ()
    Q = variant(P, {"task07.tau_cl": 4e-3})
    assert [d.key for d in Q.reasoning_rests_on("task07.k_p")] == ["task07.tau_cl"]
    assert Q.reasoning_rests_on("task07.k_i") == ()            # it names the ratio, not tau_cl
    table = repr(parameter_table(Q, keys=["task07.tau_cl", "task07.k_p"]))
    assert "design choice [2], reasoned on a changed one" in table
    assert "(Written when task07.tau_cl was 2 ms; this design changed it" in table
    front = report._parameter_html(Q)
    assert "Marked (R)" in front and "<b>task07.k_p</b> names task07.tau_cl" in front
    assert "Marked (R)" not in report._parameter_html(P)
    # task 10's gains are kept from task 9's: a new task 9 pair leaves their reasons stale
    R = variant(P, {"task09.pi.k_p": 0.2, "task09.pi.k_i": 50.0})
    assert [d.key for d in R.reasoning_rests_on("task10.k_p")] == ["task09.pi.k_p",
                                                                   "task09.pi.k_i"]
    assert [d.key for d in R.reasoning_rests_on("task10.k_i")] == ["task09.pi.k_i"]
    # task 7's pair is reasoned on the plant at the design's ratio, and task 9's on task 7's
    # pair: a new ratio marks task 7's kept gains, a new task 7 pair task 9's kept ones
    S = variant(P, {"gear.n_stage": 10.0})
    assert [d.key for d in S.reasoning_rests_on("task07.k_p")] == ["gear.n_stage"]
    assert [d.key for d in S.reasoning_rests_on("task07.k_i")] == ["gear.n_stage"]
    T = variant(P, {"task07.k_p": 0.2, "task07.k_i": 50.0})
    assert [d.key for d in T.reasoning_rests_on("task09.pi.k_p")] == ["task07.k_p",
                                                                      "task07.k_i"]
    assert [d.key for d in T.reasoning_rests_on("task09.pi.k_i")] == ["task07.k_i"]
    assert [d.key for d in variant(P, {"task03.k_p": 1.5}).reasoning_rests_on(
        "task03.k_d")] == ["task03.k_p"]
    for key in ("task07.k_p", "task07.k_i", "task09.pi.k_p", "task09.pi.k_i", "task03.k_d",
                "task10.T_target_reduced", "task13.F_min"):
        assert P.reasoning_rests_on(key) == ()                 # the committed design: unmarked
    both = variant(P, {"task07.tau_cl": 4e-3, "task07.k_p": 0.05})  # stale itself: changed
    assert "reasoned on a changed one" not in repr(parameter_table(both, keys=["task07.k_p"]))


@pytest.mark.parametrize("bad", ['"2.0"', "nan", "true"])
def test_a_reasoning_for_that_is_not_a_number_is_refused_by_name(data_copy, bad):
    facts, design, edit = data_copy
    edit("design", "[task03.k_p]\nvalue = 2.0", f"[task03.k_p]\nreasoning_for = {bad}\n"
                                                "value = 2.0")
    with pytest.raises(ParameterError, match=r"design\.toml:\d+: task03\.k_p: reasoning_for "
                                             r"= .*expected the finite number"):
        load(facts, design)


def test_crlf_bom_and_file_mode_are_kept(data_copy):
    facts, design, _ = data_copy
    raw = design.read_bytes().replace(b"\n", b"\r\n")
    design.write_bytes(b"\xef\xbb\xbf" + raw)
    os.chmod(design, 0o640)
    write_design_values({"task03.k_d": 1.7e-4}, design)
    out = design.read_bytes()
    assert out.startswith(b"\xef\xbb\xbf")
    assert out.count(b"\n") == out.count(b"\r\n")           # every line ends in CRLF
    assert stat.S_IMODE(design.stat().st_mode) == 0o640
    assert load(facts, design).pd_gains.k_d == 1.7e-4


def test_every_earlier_value_stays_reachable(data_copy):
    facts, design, _ = data_copy
    for k_p in (1.5, 1.2, 1.8):
        said = write_design_values({"task03.k_p": k_p}, design)
    entry = _entry(design, "task03.k_p")
    assert entry["value"] == 1.8 and entry["history"] == [2.0, 1.5, 1.2]
    # what the write says (the tuner's message panel shows it): the value and the way back
    assert said == ["task03.k_p = 1.8 V·s/rad (earlier, newest first: 1.2 V·s/rad, "
                    "1.5 V·s/rad, 2.0 V·s/rad)"]
    said = write_design_values({"task10.yield_fraction": 0.85}, design)
    assert said == ["task10.yield_fraction = 0.85 (earlier, newest first: 0.9)"]


def test_nothing_is_written_when_the_values_equal_the_file(data_copy, P):
    facts, design, _ = data_copy
    before, mtime = design.read_bytes(), design.stat().st_mtime_ns
    assert write_design_values({"task03.k_p": P.pd_gains.k_p,
                                "task03.k_d": P.pd_gains.k_d}, design) == []
    assert design.read_bytes() == before and design.stat().st_mtime_ns == mtime


@pytest.mark.parametrize("updates, pattern", [
    ({"task03.k_p": 1e4}, r"design.toml: task03.k_p: .*sane range"),
    ({"bolt.mu": 0.9}, r"design.toml:\d+: bolt.mu = 0.9: expected a value within "
                       r"the typical range"),
    ({"motor.R": 2.0}, r"'motor.R' is not a design choice"),
    ({"task03.k_p": float("nan")}, r"task03.k_p = nan: expected a finite number"),
    ({"task13.samples": 0.5}, r"task13.samples"),
])
def test_a_value_that_would_not_load_is_refused_and_nothing_written(data_copy, updates, pattern):
    facts, design, _ = data_copy
    before = design.read_bytes()
    with pytest.raises(ParameterError, match=pattern):
        write_design_values(updates, design)
    assert design.read_bytes() == before
    assert not list(design.parent.glob(".design-*.toml"))


def test_a_read_only_folder_names_the_design_file(data_copy, monkeypatch):
    """The error names design.toml, not the temporary file it could not create (root can
    write into a read-only folder, so the refusal is simulated where the OS would raise)."""
    import tempfile

    facts, design, _ = data_copy

    def refuse(dir=None, prefix="", suffix=""):
        raise PermissionError(13, "Permission denied", str(Path(dir) / f"{prefix}x{suffix}"))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(ParameterError, match=r"design.toml: cannot write the design file "
                                             r"\(Permission denied\); nothing was written"):
        write_design_values({"task03.k_p": 1.5}, design)


def _writer(design, facts, key, values):
    os.environ["NUTRUNNER_FACTS"] = str(facts)
    for v in values:
        write_design_values({key: v}, design)


def test_two_processes_writing_different_keys_lose_no_update(data_copy):
    facts, design, _ = data_copy
    kp = [1.0 + k / 100 for k in range(50)]
    kd = [1.6e-4 + (k + 1) * 1e-7 for k in range(50)]
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(design, facts, "task03.k_p", kp)),
             ctx.Process(target=_writer, args=(design, facts, "task03.k_d", kd))]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    k_p, k_d = _entry(design, "task03.k_p"), _entry(design, "task03.k_d")
    assert k_p["value"] == kp[-1] and k_d["value"] == kd[-1]
    assert k_p["history"] == [2.0] + kp[:-1]              # every write, in order
    assert k_d["history"] == [1.6e-4] + kd[:-1]


def test_a_kill_during_writes_leaves_a_loadable_file(data_copy):
    facts, design, _ = data_copy
    code = ("import itertools, sys; from nutrunner_lib.params import write_design_values\n"
            "for k in itertools.count():\n"
            f"    write_design_values({{'task03.k_p': 1.0 + (k % 97) / 100}}, {str(design)!r})\n")
    env = {**os.environ, "NUTRUNNER_FACTS": str(facts)}
    for delay in (0.4, 0.55, 0.7, 0.85, 1.0):
        proc = subprocess.Popen([sys.executable, "-c", code], env=env, cwd=ROOT)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
        load(facts, design)                          # never partial, always loads
    write_design_values({"task03.k_p": 1.23}, design)  # the next write clears what was left
    assert not list(design.parent.glob(".design-*.toml"))
    assert load(facts, design).pd_gains.k_p == 1.23


def test_temporary_and_lock_files_are_ignored_by_git():
    names = ["data/.design-abc123.toml", "data/.design.toml.lock"]
    proc = subprocess.run(["git", "check-ignore", *names], cwd=ROOT, capture_output=True,
                          text=True)
    if proc.returncode == 128:
        pytest.skip("not a git checkout")
    assert proc.stdout.split() == names
