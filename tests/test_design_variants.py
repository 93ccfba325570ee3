"""A student's own valid design never stops a notebook: every notebook runs for design variants.

Each variant is a temporary copy of ``data/design.toml`` with some keys changed the way a
student would change them (the tuners' "Keep", or an edit). One is a student's whole design:
a non-integer stage ratio, task 2's step at half the voltage, a longer acceleration, a low
snug torque and a smaller Monte Carlo sample, the friction coefficient at the top of the
assignment's range (each friction case that tasks 10, 12 and 13 compare is then shown once,
not twice), and kept gains from each tuner's slider range that respect the limits (together
rather than as two variants: the notebooks that read either change run once, not twice). The
other is a current limit no gains can meet, with gains at the bottom of their sliders. Only
the notebooks that read a changed key (``params.READ_BY``) are executed, in fresh kernels
pointed at the copy (``NUTRUNNER_DESIGN``), with the checks not strict
(``NUTRUNNER_STRICT=0``): no cell may raise, and the checks a variant breaks (a rule it
departs from, a limit it cannot meet) show as failed lines.
"""
import io
import os
import shutil
from pathlib import Path

import nbformat
import pytest

from nutrunner_lib import load
from nutrunner_lib.controllers import limits
from nutrunner_lib.controllers.pd import PDGains
from nutrunner_lib.controllers.pi import PIGains
from nutrunner_lib.display import answers
from nutrunner_lib.display.checks import STRICT_ENV
from nutrunner_lib.params import (
    DESIGN_ENV,
    DESIGN_FILE,
    DESIGN_GAIN_LOOPS,
    tasks_reading,
    write_design_values,
)
from nutrunner_lib.studies import pd_loop, results, tightening
from nutrunner_lib.workbook.notebooks import NOTEBOOK_DIR, execute_all
from nutrunner_lib.workbook.report import PART_ID, _destinations, _stale, build_report

#: The variants: name -> design keys changed (SI values).
VARIANTS = {
    "a student's design": {
        "gear.n_stage": 8.7,
        "task02.u_step": 12.0,          # the model verified at half the nominal voltage
        # a longer acceleration (ten times the committed one), and a snug torque below the
        # free nut's damping torque: task 13's vectorised runs pass the snug torque, and some
        # joints their stop, within the clamping reference's ramp
        "task07.t_acc": 0.5, "task13.T_snug": 4.0,
        # a quicker Monte Carlo of task 13 (a student's choice as well)
        "task13.samples": 2000,
        "bolt.mu": 0.2,                 # the top of the typical range, bolt.mu_high
        # gains kept from each tuner, within its slider range and the limits at this ratio
        "task03.k_p": 1.6, "task03.k_d": 1.4e-4,
        "task07.k_p": 0.2, "task07.k_i": 50.0,
        "task09.p.k_p": 1.5, "task09.pi.k_p": 0.15, "task09.pi.k_i": 40.0,
        "task10.k_p": 0.12, "task10.k_i": 33.0,
        "task07.tau_cl": 3e-3,          # another rule (task 7's, and task 15's for every ratio)
    },
    # a current limit the clamping cannot meet with any gains (25 N·m needs about 7.1 A): the
    # limits' checks fail, the auto-tuning has nothing to suggest, and still no cell may raise.
    # With it (the notebooks that read either are much the same), gains at the bottom of their
    # sliders: a P gain whose critical k_d is 0 (task 3's k_d = 0 is then at its rule), and a
    # clamping PI without integral action, which never reaches the target: tasks 10 and 16 say
    # so instead of computing with a stop that is not there; task 10's PI with hardly any gain
    # and task 13's snug torque just below its target: the yield-point strategy leaves a third
    # of the joints running to the time-out, which task 13 shows as failed tightenings
    "limits no gains meet, gains at their sliders' bottom": {
        "motor.I_max": 5.0, "task03.k_p": 0.01, "task03.k_d": 0.0,
        "task09.pi.k_p": 0.001, "task09.pi.k_i": 0.0, "task10.k_p": 0.001, "task10.k_i": 0.01,
        "task13.T_snug": 14.5, "task13.gradient_fraction": 0.2, "task13.samples": 2000},
}
#: Variants that respect every limit of the design (the other breaks some, on purpose).
WITHIN_LIMITS = ("a student's design",)

#: Where a variant departs from a notebook's rule, that notebook must show a failed check line:
#: tasks 5 and 13 for the non-integer ratio, task 7 for its other rule.
SHOWS_A_FAILED_CHECK = {"a student's design": (5, 7, 13),
                        "limits no gains meet, gains at their sliders' bottom": (3, 5, 9, 13,
                                                                                  14)}


#: The notebooks each variant ran (variant -> [(path, executed notebook)]), for the next test.
RAN: dict = {}


def _notebook(task: int) -> Path:
    (path,) = NOTEBOOK_DIR.glob(f"task{task:02d}_*.ipynb")
    return path


def _table_rows(nb, title: str) -> list[list[str]]:
    """Header and rows of the text table titled ``title`` in ``nb``, split into cells."""
    rows = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            text = o.get("data", {}).get("text/plain", "")
            lines = text.splitlines()
            if lines and lines[0].startswith(title):      # the title, the header, a rule
                rows += [[c.strip() for c in line.split("  ") if c.strip()]
                         for line in lines[1:] if not line.startswith("--")]
    return rows


def _text(nb) -> str:
    out = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            out.append(o.get("text", "") or o.get("data", {}).get("text/plain", ""))
    return "\n".join(out)


@pytest.fixture(scope="module", params=list(VARIANTS), ids=lambda v: v.replace(" ", "-"))
def variant(request, tmp_path_factory):
    """The variant's design file, written by the library's own writer (as Keep writes)."""
    name = request.param
    path = tmp_path_factory.mktemp("design") / "design.toml"
    shutil.copy(DESIGN_FILE, path)
    assert write_design_values(VARIANTS[name], path)
    return name, path


def test_the_variant_is_a_valid_design(variant):
    """Each changed value is within its range and the design respects every limit."""
    name, path = variant
    P = load(design=path)
    if name not in WITHIN_LIMITS:
        pytest.skip("this variant breaks a limit on purpose")
    for key, value in VARIANTS[name].items():
        if key in DESIGN_GAIN_LOOPS:
            rng = limits.tuning_range(DESIGN_GAIN_LOOPS[key], key.rpartition(".")[2])
            assert rng.lo <= value <= rng.hi, key
    assert P.design.friction.low <= P.bolt.mu <= P.design.friction.high
    assert pd_loop.evaluate_pd(P.motor, P.pd_gains, P.omega_ref, P.U_max,
                               P.I_max).violations == []
    assert tightening.rundown_report(P, tightening.rundown_run(P)).violations == []
    for gains, mu, target in ((P.clamp_p_gains, 0.0, None), (P.clamp_pi_gains, 0.0, None),
                              (P.clamp_final_gains, P.bolt.mu,
                               P.design.task10.T_target_reduced)):
        c = tightening.clamp_report(P, tightening.clamp_run(P, gains, mu=mu, T_target=target),
                                    mu=mu)
        assert not tightening.stop_violations(c.reached, c.u_max, c.i_max, P.U_max, P.I_max)
    assert isinstance(P.pd_gains, PDGains) and isinstance(P.rundown_gains, PIGains)


def test_every_notebook_that_reads_the_change_runs(variant, monkeypatch):
    name, path = variant
    monkeypatch.setenv(DESIGN_ENV, str(path))
    monkeypatch.setenv(STRICT_ENV, "0")
    assert os.environ[DESIGN_ENV] == str(path)
    tasks = tasks_reading(VARIANTS[name])
    failed = []
    # fresh kernels, as many at once as there are cores (they inherit the environment above)
    for task, outcome in zip(tasks, execute_all([_notebook(t) for t in tasks]), strict=True):
        if not outcome.ok:
            failed.append(f"{outcome.path.name}: {outcome.error}")
            continue
        nb, nb_path = outcome.notebook, outcome.path
        RAN.setdefault(name, []).append((nb_path, nb))
        text = _text(nb)
        if task in SHOWS_A_FAILED_CHECK[name]:
            assert "[FAILED]" in text, f"{nb_path.name}: the departure is not shown"
        if name == "a student's design" and task == 13:
            # the design joint at an end of the friction range: not explained by the mean
            assert "for the design joint (its μ = 0.2, the joints' uniform over" in text
        if name == "a student's design" and task == 3:
            # the kept gain's reasoning in design.toml is the committed value's: said so
            assert ("task03.k_p: changed to 1.6 V·s/rad from 2 V·s/rad, the value its "
                    "reasoning in design.toml explains") in text, \
                "task 3 passes off the old reasoning"
        if name == "a student's design" and task == 3:
            # the discussion's quickest pair is the rules': the design's gains set against it
            assert ("this design (k_p = 1.6, k_d = 0.00014) against the rules' quickest "
                    "overshoot-free pair") in text
        if name == "a student's design" and task == 4:
            assert "open loop, 12 V step" in text, "task 4 does not say which step it shows"
        if name == "a student's design":
            # what the committed design's words would get wrong for this one (a grader's read
            # of this variant's appendix): the sheet is compared at U_N, not at the 12 V step;
            # a ratio below the rule's that still reaches T_max; a stress below ν·R_p0.2 at
            # 25 N·m; a nut damping above the snug torque; task 9's PI pair not task 7's; the
            # zero of task 7's kept PI said where it is
            said = {2: ("k_M·u/R at the 12 V step; at U_N the model's",
                        "after the 12 V step; at U_N the model's"),
                    5: ("and still reaching T_max (the capacity check below)",),
                    # k_i/k_p = 50/0.2: where the zero is, against the plant's pole
                    7: ("the zero k_i/k_p = 250 1/s is ", "% off the plant's pole 1/τ"),
                    9: ("task 7's rundown pair is 0.2 V·s/rad, 50 V/rad",),
                    # within yield in tension, beyond it once the thread's torsion counts
                    10: ("within yield in tension, but with the thread's torsion σ_eq = ",
                         "beyond yield with the thread's torsion",
                         "needs no reduction in tension alone (with the thread's torsion it "
                         "does: Q6)",
                         "above 25 N·m, so at this μ the 25 N·m needs no reduction"),
                    13: ("N·m above the snug torque 4 N·m",)}
            for words in said.get(task, ()):
                assert words in text, f"{nb_path.name}: {words!r} not said"
        if name == "a student's design" and task in (10, 12):
            # the design's friction is an end of the range: compared once, not twice
            tables = {10: (("25 N·m with thread friction", True), ("Reduced target", True)),
                      12: (("Energy per clamping", False),)}[task]
            for title, in_rows in tables:              # μ in the first column, or the header
                rows = _table_rows(nb, title)
                assert rows, f"{nb_path.name}: no table {title!r}"
                cases = [r[0] for r in rows[1:]] if in_rows else rows[0][1:]
                assert cases and len(set(cases)) == len(cases), (nb_path.name, title, cases)
        if name == "limits no gains meet, gains at their sliders' bottom":
            said = {3: "at this k_p the poles are real for every k_d ≥ 0",
                    10: "no switch-off at 25 N·m and μ = 0.15",
                    14: "hand k_p gives real poles with any k_d",
                    16: "none: neither reached",
                    # 5 A: the current limit caps the motor torque below T_max's
                    5: "[FAILED] torque within the current limit, n·k_M·I_max: ",
                    13: "[FAILED] every joint switched off by every strategy: gradient: "}
            if task in said:
                assert said[task] in text, f"{nb_path.name}: {said[task]!r} not said"
            if task == 3:
                assert "[passed] k_d against the critical value for this k_p" in text
                # a limit below what the voltage-limited P loop draws on the step: it binds
                assert "k_p = U_max/ω_ref without k_d, draws " in text
                assert "A on this step, above it: it can bind" in text
            if task == 13:          # a snug torque near the target: the angle adds little
                assert ("[FAILED] design joint: share of its switch-off angle turned after the "
                        "snug torque") in text
        if task == 11:          # the locked-nut model's slowest poles, real or with a pair
            assert any(words in text for words in (
                "the locked-nut model's two slowest poles are real",
                "1/s: the slowest is real, and the pair (damping ratio",
                "1/s: a pair of damping ratio")), f"{nb_path.name}: the return's poles"
        if name == "a student's design" and task == 7:
            got = {a["key"]: a["value_si"] for a in answers.collect(nb)["answers"]}
            assert got["task07.k_p"] == VARIANTS[name]["task07.k_p"]   # the kept gain is used
    assert not failed, "notebooks that failed for a valid design:\n" + "\n".join(failed)


def test_each_answer_quoting_a_key_result_is_the_variants_key_result(variant, monkeypatch):
    """The notebooks' answers and the key results (front page, results.json) agree for a
    variant as for the committed design: each answer that quotes a key shows its value.

    It reads the notebooks the test above ran (the same module's variant, in this process);
    the studies' parts come from the session's share, where those kernels left them.
    """
    name, path = variant
    ran = RAN.get(name)
    if not ran:
        pytest.skip("the notebooks of this variant did not run")
    studies = [s for s in results.STUDIES if any(p.name.startswith(s) for p, _ in ran)]
    data = results.compute(load(design=path), studies=studies)
    quoted = {**data["parameters"], **data["results"]}
    found = [(nb_path, answers.collect(nb)) for nb_path, nb in ran]
    assert sum(1 for _, f in found for a in f["answers"] if a["key"]) >= len(ran)
    differ = [f"{nb_path.name}: {stale}" for nb_path, f in found if (stale := _stale(f, quoted))]
    assert not differ, "\n".join(differ)


#: Tasks 1-12 and the front matter of the appendix, at most (as for the committed design).
FRONT_AND_EXERCISE_PAGES = 70


def test_the_students_appendix_names_its_changes_and_keeps_its_bound(variant, tmp_path,
                                                                     monkeypatch):
    """What a student hands in: the appendix of their own design, ``report --as-saved`` over
    the notebooks the test above ran for it and, as committed, those that read none of its
    changes. Nothing is stale or failed, every changed design choice is marked on the front
    page as one whose reasoning is the earlier value's, and tasks 1-12 with the front matter
    stay within their pages."""
    name, path = variant
    if name not in WITHIN_LIMITS:
        pytest.skip("a design a student hands in respects the limits")
    ran = RAN.get(name)
    if not ran:
        pytest.skip("the notebooks of this variant did not run")
    folder = tmp_path / "notebooks"
    folder.mkdir()
    executed = {nb_path.name: nb for nb_path, nb in ran}
    for nb_path in sorted(NOTEBOOK_DIR.glob("task*.ipynb")):
        if nb_path.name in executed:
            nbformat.write(executed[nb_path.name], folder / nb_path.name)
        else:
            shutil.copy(nb_path, folder / nb_path.name)
    monkeypatch.setenv(DESIGN_ENV, str(path))
    out = tmp_path / "report"
    res = build_report(out, as_saved=True, notebooks=sorted(folder.glob("task*.ipynb")),
                       stream=io.StringIO())
    assert res.failures == []
    front = (out / "index.html").read_text(encoding="utf-8")
    seeds = ("task13.seed", "task16.seed")          # listed beside the table, not in it
    for key in VARIANTS[name]:
        if key not in seeds:
            assert f"<tr class='changed' data-key='{key}'>" in front, key
    assert "<code>design.toml</code>" in front       # the variant's file, named
    # the cover says which tasks have failed checks (the departures the variant shows)
    tally = front[front.index("<dd id='checks-tally'>"):]
    tally = tally[:tally.index("</dd>")]
    assert "FAILED: " in tally
    for task in SHOWS_A_FAILED_CHECK[name]:
        assert f"task {task} (" in tally, (task, tally)
    if res.pdf is None:
        pytest.skip(res.pdf_note or "no PDF")
    part = _destinations(res.pdf)[PART_ID]
    assert part - 1 <= FRONT_AND_EXERCISE_PAGES, f"tasks 1-12 end on p. {part - 1}"


def _one_notebook(tmp_path, monkeypatch, changes: dict, task: int) -> str:
    """The text outputs of one task notebook run for the committed design with ``changes``.

    In a fresh kernel pointed at a copy of the design written by the library's writer, the
    checks not strict (as a student runs it); the notebook must run to its end.
    """
    path = tmp_path / "design.toml"
    shutil.copy(DESIGN_FILE, path)
    assert write_design_values(changes, path)
    monkeypatch.setenv(DESIGN_ENV, str(path))
    monkeypatch.setenv(STRICT_ENV, "0")
    (outcome,) = execute_all([_notebook(task)])
    assert outcome.ok, outcome.error
    return _text(outcome.notebook)


@pytest.mark.parametrize("case", ["above what the drive holds", "below the rule"])
def test_task_10_says_what_a_reduced_target_off_its_rule_means(case, tmp_path, monkeypatch):
    """Task 10 with a target within the tool's range but above the torque the drive holds at
    the slowest switch-off speed allowed (task 9's closed form at U_max): the speed check and
    Q7 say that no retuning helps, the voltage limit does, and never 'retune'. With a target
    more than 1 N·m below the criterion's torque (the rule's), Q6 recommends it and says it
    gives up preload the rule keeps."""
    P = load()
    v_min = limits.SWITCH_OFF_SPEED_FRACTION * P.design.task09.omega_ref
    T_held = tightening.torque_at_speed(P, v_min)
    T_exact = tightening.reduced_target(P)
    target = float(round(T_held) + 5) if case == "above what the drive holds" else \
        float(int(T_exact) - 2)
    assert (T_held < target <= P.tool.T_max) if case == "above what the drive holds" else \
        (P.design.task13.T_snug < target < T_exact - 1)
    text = _one_notebook(tmp_path, monkeypatch, {"task10.T_target_reduced": target}, 10)
    if case == "above what the drive holds":
        assert (f"at U_max the drive holds only {answers.number(T_held)} N·m at "
                f"{answers.number(v_min)} rad/s, below the target: no retuning helps") in text
        assert ("switch-off over the friction range, too slow for any gains" in text
                and "no retuning helps, lower the target" in text)
        assert "tightening speed: retune" not in text and "bound; retune" not in text
        # the largest whole N·m below it that meets the criterion after the overrun: the rule's
        assert (f"recommended target: {int(T_exact)} N·m — neither the as-asked target nor the "
                f"design's {target:g} N·m meets the criterion after the overrun") in text
    else:
        assert (f"recommended target: {answers.number(target)} N·m" in text
                and f"more than 1 N·m below the criterion's {T_exact:.4g} N·m, it gives up "
                    "preload the rule keeps" in text)


def test_task_15_holds_when_the_current_limit_leaves_no_ratio_a_tightening(tmp_path, monkeypatch):
    """At a current limit so low that no ratio of task 15's grid holds the target within it
    (n k_M I_max below it at n = 100), task 15 runs and says there is nothing to compare, and
    its trend checks fail as having too few ratios, instead of raising on an empty list."""
    P = load()
    I_max = 3.0
    assert 100 * P.motor.k_M * I_max < P.design.task10.T_target_reduced
    text = _one_notebook(tmp_path, monkeypatch, {"motor.I_max": I_max}, 15)
    assert "no ratio of the grid reaches the target: no tightening time" in text
    assert f"n = {answers.number(P.gear.n_total)}: no tightening (current limit)" in text
    assert text.count("ratios that reach the target: too few for a trend") == 2


def test_task_13_does_not_pass_a_comparison_of_two_empty_shares(tmp_path, monkeypatch):
    """With F_min below every joint's preload under torque control, the shares below it are
    both zero: task 13 says they do not tell the strategies apart, instead of passing the check
    '0 < 1e-09'."""
    text = _one_notebook(tmp_path, monkeypatch,
                         {"task13.F_min": 10000.0, "task13.samples": 2000}, 13)
    assert ("no joint ends below F_min = 10 kN under torque control: the shares below it do not "
            "tell the strategies apart here") in text
    assert "share below F_min, torque-angle against torque" not in text


def test_task_3_says_a_pd_pair_that_overshoots_is_not_free_of_overshoot(tmp_path, monkeypatch):
    """With k_d below its critical value (complex poles), task 3's Q6, which asks whether the
    step is free of overshoot, says it is not before giving the rise time."""
    P = load()
    from nutrunner_lib.controllers import pd as ctl
    k_d = 0.8 * ctl.kd_critical(P.motor, P.pd_gains.k_p)
    text = _one_notebook(tmp_path, monkeypatch, {"task03.k_d": float(f"{k_d:.2g}")}, 3)
    assert "% — not free of overshoot (complex closed-loop poles); rise time" in text
