"""The report's parts on small notebooks of their own: failures, signals, dead kernels, atomic
writes, --in-place, sanitising (checked in Chromium), browser discovery, number formatting.
"""
import html
import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import time
import uuid
from pathlib import Path

import nbformat
import pint
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

from nutrunner_lib.display import answers
from nutrunner_lib.studies import results as keyres
from nutrunner_lib.workbook import notebooks, pages, report
from nutrunner_lib.workbook.browser import ENV_VAR, BrowserNotFound, find_browser
from nutrunner_lib.workbook.cli import main as cli_main
from nutrunner_lib.workbook.report import build_report, eng

ROOT = Path(__file__).resolve().parent.parent


def _browser():
    try:
        return find_browser()
    except BrowserNotFound:
        return None


BROWSER = _browser()


def make_notebook(path, *cells, title=None):
    nb = new_notebook(cells=[new_markdown_cell(f"# {title or path.stem}")]
                      + [new_code_cell(c) if not c.startswith("md:") else
                         new_markdown_cell(c[3:]) for c in cells])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nbformat.write(nb, path)
    return path


def _our_processes(marker):
    """Kernel processes that carry ``marker`` in their environment (ours, not a colleague's).

    ``{pid: (its parent's pid, its command line)}``: kernels started the usual way, and the
    kernel parent, its forked kernels and their stand-ins (:mod:`nutrunner_lib.workbook.kernels`;
    a forked kernel has its parent's environment and command line).
    """
    found = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            env = (proc / "environ").read_bytes()
            cmd = (proc / "cmdline").read_bytes()
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if marker.encode() in env and any(word in cmd for word in (
                b"ipykernel", b"workbook.kernels", b"_forked_kernel")):
            found[int(proc.name)] = (ppid, cmd)
    return found


def _our_kernels(marker):
    """The kernels among :func:`_our_processes`: started the usual way, or forked."""
    procs = _our_processes(marker)
    return [pid for pid, (ppid, cmd) in procs.items()
            if b"ipykernel" in cmd or (ppid in procs and b"workbook.kernels" in cmd)]


# --- failures and reproducibility ------------------------------------------------------------

def test_failing_notebook_is_named_and_the_rest_written(tmp_path):
    good = make_notebook(tmp_path / "task01_good.ipynb", "print('fine')")
    bad = make_notebook(tmp_path / "task02_bad.ipynb", "raise ValueError('broken on purpose')")
    res = build_report(tmp_path / "out", pdf=False, notebooks=[good, bad])
    assert [p[0] for p in res.pages] == ["task01_good"]
    assert res.failures and res.failures[0][0] == "task02_bad.ipynb"
    assert "broken on purpose" in res.failures[0][1] and "cell 1" in res.failures[0][1]
    index = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "task02_bad.ipynb" in index and "broken on purpose" in index
    # the key results of the exercise, not those of studies whose notebooks are not in it
    keys = json.loads((tmp_path / "out" / "results.json").read_text())["results"]
    assert "task02.T_stall" in keys and not any(k.startswith(("task13.", "task16.")) for k in keys)


def test_a_finished_notebook_is_rendered_while_the_others_still_run(tmp_path, monkeypatch):
    """Each notebook's page and printed body are made as it finishes, not after the last one;
    a rendering that fails in the background is made again, raising, by the report itself."""
    import threading

    from nutrunner_lib.params import CACHE_ENV

    # this test's own cache: its notebooks' times must not order another test's namesakes
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    quick = make_notebook(tmp_path / "task01_early.ipynb", "print('early')")
    slow = make_notebook(tmp_path / "task02_late.ipynb", "import time; time.sleep(3)",
                         "print('late')")
    rendered, done = {}, {}
    real, real_done = report._rendered, report._Progress.__call__

    def rendering(o, code, extras):
        rendered[o.path.stem] = (time.perf_counter(), threading.current_thread().name)
        return real(o, code, extras)

    def finished(self, outcome):
        done[outcome.path.stem] = time.perf_counter()
        return real_done(self, outcome)

    monkeypatch.setattr(report, "_rendered", rendering)
    monkeypatch.setattr(report._Progress, "__call__", finished)
    res = build_report(tmp_path / "out", pdf=False, notebooks=[quick, slow], jobs=2)
    assert not res.failures and [p[0] for p in res.pages] == ["task01_early", "task02_late"]
    assert rendered["task01_early"][0] < done["task02_late"], (rendered, done)
    assert all(name.startswith("report-render") for _, name in rendered.values()), rendered
    # the background's error is not lost: the report renders that notebook again and raises
    # (the notebook as saved stands for its run: no kernel is needed for this)
    calls = []

    def broken(o, code, extras):
        calls.append(threading.current_thread().name)
        raise RuntimeError("rendering broke")

    def run(paths, jobs, on_done, **_):
        outcomes = [notebooks.Outcome(p, nbformat.read(p, as_version=4), None, 0.0)
                    for p in paths]
        for o in outcomes:
            on_done(o)
        return outcomes

    monkeypatch.setattr(report, "_rendered", broken)
    monkeypatch.setattr(report, "execute_all", run)
    with pytest.raises(RuntimeError, match="rendering broke"):
        build_report(tmp_path / "out2", pdf=False, notebooks=[quick])
    assert len(calls) == 2 and calls[0].startswith("report-render"), calls
    assert not (tmp_path / "out2").exists()


def _saved_answer(path, value_si, key="task03.k_p"):
    """A notebook as JupyterLab saves it: one run cell whose output is an answer quoting
    ``key`` (by default task03.k_p, the PD gain of the design)."""
    a = answers.Answers(3)
    a.add("Q1", "proportional gain", value_si, "V·s/rad", "kept", key=key, missing="not reached")
    nb = nbformat.read(make_notebook(path, "a"), as_version=4)
    nb.cells[1].execution_count = 1
    nb.cells[1].outputs = [nbformat.v4.new_output("execute_result",
                                                  data=a._repr_mimebundle_(), execution_count=1)]
    nbformat.write(nb, path)
    return path


def test_as_saved_names_notebooks_not_run_failed_or_stale(tmp_path, monkeypatch):
    k_p = keyres.compute(studies=False, drivetrain=False)["results"]["task03.k_p"]
    fresh = _saved_answer(tmp_path / "task03_fresh.ipynb", k_p)
    stale = _saved_answer(tmp_path / "task03_stale.ipynb", 1.5 * k_p)
    never = make_notebook(tmp_path / "task04_never.ipynb", "print('not run')")
    broken = nbformat.read(make_notebook(tmp_path / "task05_broken.ipynb", "1 / 0"), as_version=4)
    broken.cells[1].execution_count = 1
    broken.cells[1].outputs = [nbformat.v4.new_output("error", ename="ZeroDivisionError",
                                                      evalue="division by zero", traceback=[])]
    nbformat.write(broken, tmp_path / "task05_broken.ipynb")
    # a value where the design now has none, and none where it now has one
    gone = _saved_answer(tmp_path / "task03_gone.ipynb", 0.2, key="task03.no_such_result")
    back = _saved_answer(tmp_path / "task03_back.ipynb", None)
    paths = [fresh, stale, never, tmp_path / "task05_broken.ipynb", gone, back]
    before = {p: p.read_bytes() for p in paths}
    def no_kernel(*args, **kw):
        raise AssertionError("--as-saved ran the notebooks")

    monkeypatch.setattr(report, "execute_all", no_kernel)
    res = build_report(tmp_path / "out", pdf=False, notebooks=paths, as_saved=True)
    failed = dict(res.failures)
    assert set(failed) == {"task03_stale.ipynb", "task04_never.ipynb", "task05_broken.ipynb",
                           "task03_gone.ipynb", "task03_back.ipynb"}
    assert "task03.no_such_result is 0.2 V·s/rad as saved, none now" in failed["task03_gone.ipynb"]
    assert f"task03.k_p is not reached as saved, {answers.number(k_p)} V·s/rad now" in \
        failed["task03_back.ipynb"]
    assert "stale" in failed["task03_stale.ipynb"] and "task03.k_p" in failed["task03_stale.ipynb"]
    assert f"{answers.number(1.5 * k_p)} V·s/rad as saved, {answers.number(k_p)} V·s/rad now" \
        in failed["task03_stale.ipynb"]
    assert "code cell 1 was not run" in failed["task04_never.ipynb"]
    assert "ZeroDivisionError" in failed["task05_broken.ipynb"]
    # the stale notebook is still shown (named as stale); the ones that did not run are not
    assert [p[0] for p in res.pages] == ["task03_fresh", "task03_stale", "task03_gone",
                                         "task03_back"]
    assert {p: p.read_bytes() for p in paths} == before
    index = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "as saved: this report ran none of them" in index and "stale" in index


@pytest.fixture
def no_drivetrain_results(monkeypatch):
    """The key results of tasks 6-12 raise (a design the notebooks ran with, the library not)."""
    real = keyres.compute

    def compute(P=None, studies=True, drivetrain=True, notes=None):
        if drivetrain:
            raise RuntimeError("no clamping for this design")
        return real(P, studies=studies, drivetrain=drivetrain, notes=notes)
    monkeypatch.setattr(keyres, "compute", compute)


def test_as_saved_does_not_call_notebooks_stale_when_the_key_results_fail(
        tmp_path, no_drivetrain_results):
    saved = _saved_answer(tmp_path / "task06_saved.ipynb", 0.0037, key="task06.tau_mech")
    res = build_report(tmp_path / "out", pdf=False, notebooks=[saved], as_saved=True)
    assert [name for name, _ in res.failures] == ["key results"]    # not "stale" as well
    index = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "could not be compared with the current design" in index


def test_as_saved_and_in_place_exclude_each_other(tmp_path):
    with pytest.raises(SystemExit, match="--as-saved runs no notebook"):
        build_report(tmp_path / "out", as_saved=True, in_place=True)


def test_key_results_that_cannot_be_computed_are_named_not_a_traceback(
        tmp_path, no_drivetrain_results):
    """A design the notebooks ran with but whose key results raise: the report is written with
    the key results of tasks 1-5 and names what failed (the CLI exits 1)."""
    nbp = make_notebook(tmp_path / "task01_fine.ipynb", "print('fine')")
    res = build_report(tmp_path / "out", pdf=False, notebooks=[nbp])
    assert res.failures == [("key results", "RuntimeError: no clamping for this design")]
    keys = json.loads((tmp_path / "out" / "results.json").read_text())["results"]
    assert "task05.T_capacity" in keys and "task09.pi.t_stop" not in keys
    index = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "no clamping for this design" in index


def test_same_inputs_give_identical_pages(tmp_path):
    nbp = make_notebook(tmp_path / "task01_tiny.ipynb", "import numpy as np\n"
                        "print(np.arange(3) / 7)", title="Tiny, with $\\omega_1$")
    out = []
    for k in range(2):
        build_report(tmp_path / f"out{k}", pdf=False, notebooks=[nbp])
        out.append(((tmp_path / f"out{k}" / "task01_tiny.html").read_bytes(),
                    (tmp_path / f"out{k}" / "index.html").read_bytes()))
    assert out[0] == out[1]
    assert b"<math" in out[0][0]


def test_extras_left_out_and_code_on_request(tmp_path):
    a = make_notebook(tmp_path / "task01_a.ipynb", "# NBVAL_IGNORE_OUTPUT\n# (reason: test)\n"
                      "x = 40 + 2\nprint(x)")
    # an extra without a study (the key results of tasks 13 and 16 cost seconds)
    b = make_notebook(tmp_path / "task15_b.ipynb", "print('extra')")
    res = build_report(tmp_path / "out", pdf=False, notebooks=[a, b], extras=False)
    assert [p[0] for p in res.pages] == ["task01_a"]
    page = (tmp_path / "out" / "task01_a.html").read_text(encoding="utf-8")
    text = re.sub(r"<[^>]+>", "", page)
    assert "x = 40 + 2" in text and "NBVAL" not in page and "(reason:" not in page
    if BROWSER is not None:
        # one print for both options (the default build, A4 without code, is test_report's)
        res = build_report(tmp_path / "out2", notebooks=[a, b], code=True, paper="letter")
        combined = (tmp_path / "out2" / "appendix.html").read_text(encoding="utf-8")
        assert "<pre class='code'>" in combined and "Beyond the exercise" in combined
        # no study in the part: no (empty) table of its key results, in the PDF or the index
        assert "extras-key-results" not in combined
        assert "extras-key-results" not in (tmp_path / "out2" / "index.html").read_text(
            encoding="utf-8")
        from pypdf import PdfReader
        box = PdfReader(str(res.pdf)).pages[0].mediabox
        assert (round(float(box.width)), round(float(box.height))) == (612, 792)


def test_bad_arguments_give_one_line_errors(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli_main(["report", "--jobs", "0"])
    assert "--jobs/-j: expected a whole number >= 1, got '0'" in capsys.readouterr().err
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    with pytest.raises(SystemExit, match="holds files that are not a report"):
        build_report(tmp_path / "mine", pdf=False, notebooks=[])
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "precious"
    with pytest.raises(SystemExit, match="no such notebook"):
        build_report(tmp_path / "out", pdf=False, notebooks=[tmp_path / "missing.ipynb"])
    with pytest.raises(ValueError, match="jobs: expected a whole number"):
        notebooks.execute_all([], jobs=0)


# --- signals and dead kernels ----------------------------------------------------------------

@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_report_kills_kernels_and_keeps_the_old_report(tmp_path, sig, code):
    fast = make_notebook(tmp_path / "task01_fast.ipynb", "print('quick')")
    slow = make_notebook(tmp_path / "task02_slow.ipynb", "import time\ntime.sleep(120)")
    out = tmp_path / "report"
    build_report(out, pdf=False, notebooks=[fast])
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    marker = f"NUTRUNNER_TEST_{uuid.uuid4().hex}"
    from nutrunner_lib.params import CACHE_ENV

    # a cache of its own: the run must take the fast notebook first (longest first, by times
    # kept from earlier builds, which know this slow one's namesake from no other test)
    env = dict(os.environ, **{marker: "1", CACHE_ENV: str(tmp_path / "cache")})
    proc = subprocess.Popen([sys.executable, "-m", "nutrunner_lib", "report", "--out",
                             str(out), "--no-pdf", "--jobs", "1", str(fast), str(slow)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=ROOT)
    lines = []
    deadline = time.monotonic() + 120
    for line in proc.stderr:                     # wait until the first notebook is done
        lines.append(line)
        if "task01_fast" in line or time.monotonic() > deadline:
            break
    time.sleep(1.0)                              # the slow notebook's kernel is running
    assert _our_kernels(marker), "the slow notebook's kernel should be running"
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("report did not stop within 10 s of the signal")
    assert time.monotonic() - t0 < 10
    assert proc.returncode == code, stderr
    assert "interrupted" in stderr
    time.sleep(0.5)
    assert _our_processes(marker) == {}
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".report.")] == []


def test_refresh_goes_on_past_a_dead_kernel_and_names_it(tmp_path):
    good = make_notebook(tmp_path / "a_good.ipynb", "print(6 * 7)")
    dying = make_notebook(tmp_path / "b_dying.ipynb",
                          "import os, signal\nos.kill(os.getpid(), signal.SIGKILL)")
    later = make_notebook(tmp_path / "c_later.ipynb", "print('after')")
    dying_bytes = dying.read_bytes()
    marker = f"NUTRUNNER_TEST_{uuid.uuid4().hex}"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "nutrunner_lib", "refresh", "--jobs", "1",
                           str(good), str(dying), str(later)], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, env=dict(os.environ, **{marker: "1"}))
    assert time.monotonic() - t0 < 60
    assert proc.returncode == 1
    # nothing outlives the command: its kept kernel parent ends with it (kernels.kept_parent)
    deadline = time.monotonic() + 3
    while _our_processes(marker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _our_processes(marker) == {}
    last = proc.stderr.strip().splitlines()[-1]
    assert "b_dying.ipynb" in last and "the kernel died" in last, proc.stderr
    assert dying.read_bytes() == dying_bytes
    for path, text in ((good, "42"), (later, "after")):
        outputs = nbformat.read(path, as_version=4).cells[1].outputs
        assert outputs and text in outputs[0]["text"]
    assert not list(tmp_path.glob(".*.tmp"))


def test_nbval_fails_a_dead_kernel_quickly_and_says_so(tmp_path):
    nbp = make_notebook(tmp_path / "dying.ipynb", "print('alive')",
                        "import os, signal\nos.kill(os.getpid(), signal.SIGKILL)", "print(1)")
    nb = nbformat.read(nbp, as_version=4)
    nb.cells[1].outputs = [nbformat.v4.new_output("stream", name="stdout", text="alive\n")]
    nb.cells[1].execution_count = 1
    nbformat.write(nb, nbp)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-c", str(ROOT / "pyproject.toml"),
                           "--rootdir", str(tmp_path), str(nbp), "-q"],
                          capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert time.monotonic() - t0 < 60
    assert proc.returncode == 1
    assert "the kernel died" in proc.stdout, proc.stdout[-2000:]


def _with_output(nbp, cell, text):
    nb = nbformat.read(nbp, as_version=4)
    nb.cells[cell].outputs = [nbformat.v4.new_output("stream", name="stdout", text=text)]
    nb.cells[cell].execution_count = 1
    nbformat.write(nb, nbp)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="kernels fork on Linux only")
def test_nbval_forks_a_fresh_kernel_per_notebook_and_leaves_none(tmp_path):
    # forked from the kept parent: python-control is imported before the first cell runs (a
    # kernel started the usual way has not), and yet the second notebook's kernel has run no
    # cell of the first's; the kernels and the parent end with the session
    marker = f"NUTRUNNER_TEST_{uuid.uuid4().hex}"
    first = make_notebook(tmp_path / "a_first.ipynb",
                          "import sys\nleft_by_a = 1\nprint('control' in sys.modules)")
    second = make_notebook(tmp_path / "b_second.ipynb", "print('left_by_a' in globals())")
    _with_output(first, 1, "True\n")
    _with_output(second, 1, "False\n")
    run = [sys.executable, "-m", "pytest", "-c", str(ROOT / "pyproject.toml"), "--rootdir",
           str(tmp_path), str(first), str(second), "-q", "-rA"]
    env = dict(os.environ, **{marker: "1"})
    proc = subprocess.run(run, capture_output=True, text=True, timeout=240, cwd=ROOT, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert _our_processes(marker) == {}
    # the usual kernels, asked for: the same notebook fails, as its kernel imported nothing
    proc = subprocess.run(run, capture_output=True, text=True, timeout=240, cwd=ROOT,
                          env={**env, "NUTRUNNER_FORKED_KERNELS": "0"})
    assert re.search(r"FAILED \S*a_first.ipynb::Cell 0", proc.stdout), proc.stdout[-3000:]
    assert re.search(r"PASSED \S*b_second.ipynb::Cell 0", proc.stdout), proc.stdout[-3000:]


def test_nbval_compares_an_answers_text_but_not_its_raw_digits(tmp_path):
    # the committed record's raw value differs in the 9th digit (another machine's rounding):
    # nbval passes; where the printed text differs it fails
    code = ("from nutrunner_lib.display.answers import Answers\n"
            "a = Answers(1)\na.add('Q1', 'gain', {value!r}, 'V·s/rad', 'why')\na")
    nbp = make_notebook(tmp_path / "records.ipynb", code.format(value=0.1234567891),
                        code.format(value=0.1234567891))
    nb = nbformat.read(nbp, as_version=4)
    from nutrunner_lib.display.answers import Answers
    for cell, value, shown in ((nb.cells[1], 0.1234567812, 0.1234567891),
                               (nb.cells[2], 0.1239, 0.1239)):
        committed = Answers(1)
        committed.add("Q1", "gain", shown, "V·s/rad", "why")
        bundle = committed._repr_mimebundle_()
        bundle[answers.MIME]["answers"][0]["value_si"] = value
        cell.outputs = [nbformat.v4.new_output("execute_result", data=bundle, execution_count=1)]
        cell.execution_count = 1
    nbformat.write(nb, nbp)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-c", str(ROOT / "pyproject.toml"),
                           "--rootdir", str(tmp_path), str(nbp), "-q", "-rA"],
                          capture_output=True, text=True, timeout=240, cwd=ROOT)
    # nbval numbers the code cells from 0
    assert re.search(r"PASSED \S*records.ipynb::Cell 0", proc.stdout), proc.stdout[-3000:]
    assert re.search(r"FAILED \S*records.ipynb::Cell 1", proc.stdout), proc.stdout[-3000:]
    assert "0.1235 V·s/rad" in proc.stdout and answers.MIME not in proc.stdout


def test_pyproject_gives_nbval_a_cell_timeout_of_minutes():
    import tomllib
    opts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"][
        "ini_options"]["addopts"]
    timeout = int(re.search(r"--nbval-cell-timeout[= ](\d+)", opts).group(1))
    assert 60 <= timeout <= 600
    assert "nutrunner_lib.workbook.nbval_guard" in opts


# --- atomic writes and --in-place ------------------------------------------------------------

def test_write_atomic_keeps_mode_and_survives_a_crash(tmp_path, monkeypatch):
    path = tmp_path / "task.ipynb"
    path.write_text("old")
    path.chmod(0o640)
    notebooks.write_atomic(path, "new")
    assert path.read_text() == "new" and stat.S_IMODE(path.stat().st_mode) == 0o640

    def crash(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        notebooks.write_atomic(path, "newer")
    assert path.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["task.ipynb"]


def _git(cwd, *args):
    subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                   env=dict(os.environ, GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t",
                            GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t"))


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_in_place_refuses_edits_and_unprotected_notebooks(tmp_path):
    plain = tmp_path / "plain"
    plain.mkdir()
    nbp = make_notebook(plain / "task01_x.ipynb", "print(1)")
    with pytest.raises(SystemExit, match="not in a git repository.*--force"):
        build_report(tmp_path / "o1", pdf=False, notebooks=[nbp], in_place=True)
    build_report(tmp_path / "o2", pdf=False, notebooks=[nbp], in_place=True, force=True)
    assert nbformat.read(nbp, as_version=4).cells[1].outputs      # written back

    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    nbq = make_notebook(repo / "task01_y.ipynb", "print(2)")
    with pytest.raises(SystemExit, match="differs from its committed version"):   # untracked
        build_report(tmp_path / "o3", pdf=False, notebooks=[nbq], in_place=True)
    _git(repo, "add", ".")
    _git(repo, "commit", "-qm", "x")
    build_report(tmp_path / "o4", pdf=False, notebooks=[nbq], in_place=True)
    nb = nbformat.read(nbq, as_version=4)
    assert nb.cells[1].outputs
    nb.cells[1].source = "print(3)   # a student's edit"
    nbformat.write(nb, nbq)
    edited = nbq.read_bytes()
    with pytest.raises(SystemExit, match="differs from its committed version"):
        build_report(tmp_path / "o5", pdf=False, notebooks=[nbq], in_place=True)
    assert nbq.read_bytes() == edited


# --- inert pages -----------------------------------------------------------------------------

ATTACK = ("md:Text <script>document.title = 'PWNED-script';</script>\n\n"
          "<img src='x' onerror=\"document.title = 'PWNED-onerror'\">\n\n"
          "<a href='javascript:alert(1)'>link</a>")


def test_column_heads_break_at_an_identifiers_parts_not_inside_a_word():
    """In print a narrow column broke its head anywhere ("deviatio|n", "sym|bol"); now only
    after the parts of an identifier, never inside a unit in brackets nor at a part of one
    letter ("n_| s", "t_| stop" read badly), and the print CSS no longer allows any other
    break."""
    table = ("<table><thead><tr><th>deviation [%]</th><th>task16.elasticity &amp; k_p "
             "[V·s/rad]</th><th><b title='a.b'>T_stall_nut</b></th><th>n_s</th><th>t_stop</th>"
             "</tr></thead><tbody><tr><td>task13.F_min 1.5</td></tr></tbody></table>")
    out = pages.breakable_heads(table)
    assert "<th>deviation [%]</th>" in out                       # a word stays whole
    assert "task16.<wbr>elasticity &amp; k_p [V·s/rad]" in out    # a unit stays whole
    assert "<b title='a.b'>T_stall_<wbr>nut</b>" in out           # tags and entities kept
    assert "<th>n_s</th><th>t_stop</th>" in out                  # short parts stay whole
    assert "<td>task13.F_min 1.5</td>" in out                     # cells: numbers never break
    assert re.sub("<wbr>", "", out) == table
    printed = pages.CSS[pages.CSS.index("@media print"):]
    assert "th { overflow-wrap: break-word; }" in printed and "th { overflow-wrap: anywhere" \
        not in printed
    assert report._printed(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "x", outputs=[nbformat.v4.new_output("display_data", data={
            "text/html": table, "text/plain": "t"})])]), "hidden").count("<wbr>") == 2


def test_wide_tables_print_as_parts_repeating_their_first_column():
    from nutrunner_lib.display.tables import Table
    from nutrunner_lib.workbook import pages

    wide = Table(["design"] + [f"c{k}" for k in range(15)],
                 [[f"d{j}"] + [str(10 * j + k) for k in range(15)] for j in range(3)],
                 title="Sixteen columns", notes=["a note"])
    out = pages.split_wide_tables(pages.sanitise(wide._repr_html_()))
    parts = re.findall(r"<table.*?</table>", out, re.S)
    assert len(parts) == 3 and out.count("a note") == 1
    widths = [len(re.findall(r"<th\b", re.search(r"<thead>.*?</thead>", p, re.S).group(0)))
              for p in parts]
    assert max(widths) <= pages.MAX_PRINT_COLUMNS and sum(w - 1 for w in widths) == 15
    for p in parts:                                     # every part has every row and label
        assert all(f"<td>d{j}</td>" in p for j in range(3)) and "Sixteen columns" in p
    assert "<td>24</td>" in out and "(columns 12–16 of 16)" in out
    narrow = pages.sanitise(Table(["a", "b"], [["1", "2"]])._repr_html_())
    assert pages.split_wide_tables(narrow) == narrow
    spanned = "<table><thead><tr>" + "<th>h</th>" * 12 + "</tr></thead><tbody><tr>" \
        "<td colspan='12'>x</td></tr></tbody></table>"
    assert pages.split_wide_tables(spanned) == spanned


def test_a_tables_number_keeps_its_unit_on_its_line():
    """In a printed table cell "6.82 A" never wraps as "6.82 / A"; words and compound units
    that are not a number's (N·m/rad, "10 checks") and text outside cells are left alone."""
    cell = "<td>16.8 V, 4.33 A; 0.18 s to stop; 7 N·m, 3 mm, 90 %, 5°; 9 N·m/rad; 10 checks</td>"
    out = pages.units_with_numbers(f"<p>6.82 A</p><table><tr>{cell}</tr></table>")
    assert out == ("<p>6.82 A</p><table><tr><td>16.8\u00a0V, 4.33\u00a0A; 0.18\u00a0s to "
                   "stop; 7\u00a0N·m, 3\u00a0mm, 90\u00a0%, 5°; 9 N·m/rad; 10 checks</td>"
                   "</tr></table>")


def test_tuners_in_a_row_print_as_one_note_saying_how_many():
    widget = {"application/vnd.jupyter.widget-view+json": {"model_id": "x"},
              "text/plain": "Tuner"}
    nb = new_notebook(cells=[new_markdown_cell("# Task 14: tuners")] + [
        nbformat.v4.new_code_cell("tuner()", outputs=[nbformat.v4.new_output(
            "display_data", data=widget)]) for _ in range(3)] + [
        new_markdown_cell("Between."),
        nbformat.v4.new_code_cell("tuner()", outputs=[nbformat.v4.new_output(
            "display_data", data=widget)])])
    printed = report._printed(nb, "hidden")
    assert printed.count(html.escape(pages.WIDGETS_NOTE.format(count=3))) == 1
    assert printed.count(html.escape(pages.WIDGET_NOTE)) == 1      # the one after the text
    shown = report._printed(nb, "shown")                             # code between: each its own
    assert shown.count(html.escape(pages.WIDGET_NOTE)) == 4


def test_a_tasks_si_key_table_prints_as_a_line_pointing_to_the_front_matter():
    """Tasks 1-12 end with their key results in SI (the notebook's key_table), which the front
    matter lists described and in engineering units: printed, each is one line saying so; the
    HTML page keeps the table; tasks beyond the exercise keep theirs in print as well."""
    from nutrunner_lib.display.tables import Table

    def nb(task):
        table = Table(["key", "value", "unit"], [[f"task{task:02d}.x", "1.5", "N"]],
                      title=f"Key results: task{task:02d} (SI)")
        return new_notebook(cells=[new_markdown_cell(f"# Task {task}"), nbformat.v4.new_code_cell(
            "key_table()", outputs=[nbformat.v4.new_output(
                "execute_result", data={"text/html": table._repr_html_(),
                                        "text/plain": repr(table)}, execution_count=1)])])
    printed = report._printed(nb(10), "hidden")
    assert "Key results: task10 (SI)" not in printed and "task10.x" not in printed
    assert html.escape(pages.KEYS_NOTE.format(task=10)) in printed
    assert "Key results: task10 (SI)" in pages.render_notebook(nb(10), "collapsed")
    beyond = report._printed(nb(13), "hidden")
    assert "Key results: task13 (SI)" in beyond and "in the front matter" not in beyond


def test_figures_are_numbered_within_their_task():
    """Figures take their task's numbers in order, its part beyond the task continuing them;
    one as wide as the text gets its number above it (no room beside it)."""
    img = "<img src='data:image/png;base64,AAAA' alt='figure' style='--print-width: {}mm'>"
    body = ("<section class='task' id='task07_x'>" + img.format(110) + img.format(180)
            + "</section><section class='task' id='task12_y'>" + img.format(100)
            + "</section><section class='task' id='beyond-the-exercise'>"
            "<div class='beyond' id='task07_x-beyond'>" + img.format(120) + "</div></section>")
    out = pages.number_figures(body)
    assert re.findall(r"<span class='(fig[^']*)' data-n='([0-9.]+)'><img", out) == [
        ("fig", "7.1"), ("fig wide", "7.2"), ("fig", "12.1"), ("fig", "7.3")]
    assert re.sub(r"</?span[^>]*>", "", out) == body          # nothing else changes
    assert pages.number_figures("<p>no task</p>" + img.format(90)) == \
        "<p>no task</p>" + img.format(90)
    # the room the print style leaves beside a figure is the one the numbering judges by
    assert f"padding-right: {pages.LABEL_MM:g}mm;" in pages.CSS


def test_answers_read_as_mathematics_not_python():
    from nutrunner_lib.display.answers import readable

    assert readable("Ω(s)/U(s) = k_M/(J*L*s**2 + R*b)") == \
        "Ω(s)/U(s) = k<sub>M</sub>/(J·L·s² + R·b)"
    assert readable("[-12960, -223.3] 1/s") == "-12960, -223.3 1/s"
    assert readable("A = [[-R/L], [0]]") == "A = [[-R/L], [0]]"          # a matrix keeps them
    assert readable("13.54 J [task12.E_tightening] <b>") == \
        "13.54 J [task12.E_tightening] &lt;b&gt;"                       # keys as they are
    # a dotted letter's subscript, a subscript ending in a decimal (questions read the same)
    assert readable("speed ratio φ̇_1/φ̇_2") == "speed ratio φ̇<sub>1</sub>/φ̇<sub>2</sub>"
    assert readable("σ = 0.9·R_p0.2 at k_d") == "σ = 0.9·R<sub>p0.2</sub> at k<sub>d</sub>"
    # a reason reads like its value (G(s) = k_M/(J*R*s ...) once printed with "*"), keeping a
    # leading bracket and its keys
    assert readable("[1/L; 0] for k_M*u/R", value=False) == "[1/L; 0] for k<sub>M</sub>·u/R"
    from nutrunner_lib.display.answers import Answers

    a = Answers(4)
    a.add("Q5", "pole", -219.6, "1/s", "G(s) = k_M/(J*R*s + R*b); [task12.E_tightening]")
    assert ("— G(s) = k<sub>M</sub>/(J·R·s + R·b); [task12.E_tightening]"
            in a._repr_html_())
    assert "k_M/(J*R*s + R*b)" in repr(a)                # the text keeps what nbval compares


def test_formulas_inside_an_html_output_are_mathml():
    """python-control's transfer function shows its formula as $$...$$ inside its HTML (for
    MathJax): the pages give it as MathML, with the text around it kept and sanitised."""
    import control as ct

    from nutrunner_lib.workbook.pages import _data_html
    from nutrunner_lib.workbook.pages import mathml as pages_mathml

    G = ct.tf([0.0435], [6.6e-10, 8.7e-6, 1.9e-3], name="motor_tf_omega")
    out = _data_html({"text/html": G._repr_html_(), "text/plain": repr(G)})
    assert "$$" not in out and "dfrac" not in out and "<math" in out and "<mfrac>" in out
    assert "TransferFunction motor_tf_omega" in out
    evil = _data_html({"text/html": "<b onclick='x()'>a</b> $$x^2$$ <script>y()</script>"})
    assert "onclick" not in evil and "<script" not in evil and "<msup>" in evil
    # sympy's \phi is the text's curly φ (U+03C6), not the straight ϕ (U+03D5)
    phi = pages_mathml(r"\phi_1 + \dot{\phi}_{2}", False)
    assert "&#x003C6;" in phi and "&#x003D5;" not in phi


def test_sanitiser_drops_scripts_handlers_and_javascript_links():
    out = pages.markdown_html(ATTACK[3:] + "\n\nwith $x^2$ kept")
    assert "<script" not in out and "onerror" not in out and "javascript:" not in out
    assert "PWNED" not in out                      # the script's text is gone too
    assert "<math" in out and "<img" in out


@pytest.mark.skipif(BROWSER is None, reason="no Chromium-based browser found")
def test_markdown_script_and_onerror_do_not_run_in_chromium(tmp_path):
    from playwright.sync_api import sync_playwright

    nbp = make_notebook(tmp_path / "task01_attack.ipynb", "print('x')", ATTACK)
    build_report(tmp_path / "out", pdf=False, notebooks=[nbp])
    built = tmp_path / "out" / "task01_attack.html"
    # the control: the same markdown, unsanitised and without the policy, does run
    control = tmp_path / "control.html"
    control.write_text("<!DOCTYPE html><html><head><title>control</title></head><body>"
                       + pages._markdown()(ATTACK[3:]) + "</body></html>")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(BROWSER))
        try:
            page = browser.new_page()
            page.goto(control.as_uri())
            page.wait_for_timeout(500)
            assert page.title().startswith("PWNED")
            page.goto(built.as_uri())
            page.wait_for_timeout(500)
            assert page.title() == "task01_attack"
            assert page.evaluate("document.querySelectorAll('script, [onerror]').length") == 0
        finally:
            browser.close()


# --- browser discovery -----------------------------------------------------------------------

def _fake(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\n")
    path.chmod(0o755)
    return path


def _nothing_on_path(name):
    return None


@pytest.mark.parametrize("system, rel", [
    ("linux", "usr/bin/chromium"),
    ("linux", "opt/google/chrome/google-chrome"),
    ("linux", "snap/bin/chromium"),
    ("darwin", "Applications/Google Chrome.app/Contents/MacOS/Google Chrome"),
    ("darwin", "Applications/Microsoft Edge.app/Contents/MacOS/Microsoft Edge"),
])
def test_browser_found_in_the_usual_places(tmp_path, system, rel):
    exe = _fake(tmp_path / "root" / rel)
    found = find_browser(system=system, environ={"HOME": str(tmp_path / "home")},
                         root=tmp_path / "root", which=_nothing_on_path)
    assert found == exe


@pytest.mark.parametrize("var, rel", [
    ("PROGRAMFILES", "Google/Chrome/Application/chrome.exe"),
    ("PROGRAMFILES(X86)", "Microsoft/Edge/Application/msedge.exe"),
    ("LOCALAPPDATA", "Chromium/Application/chrome.exe"),
])
def test_browser_found_on_windows(tmp_path, var, rel):
    exe = _fake(tmp_path / var / rel)
    environ = {"USERPROFILE": str(tmp_path / "user"), var: str(tmp_path / var)}
    assert find_browser(system="win32", environ=environ, root=tmp_path / "nowhere",
                        which=_nothing_on_path) == exe


@pytest.mark.parametrize("system, cache, rel", [
    ("linux", ".cache/ms-playwright", "chromium-1187/chrome-linux/chrome"),
    ("darwin", "Library/Caches/ms-playwright",
     "chromium-1187/chrome-mac/Chromium.app/Contents/MacOS/Chromium"),
])
def test_playwright_chromium_found(tmp_path, system, cache, rel):
    home = tmp_path / "home"
    _fake(home / cache / "chromium-1100" / Path(rel).relative_to("chromium-1187"))
    newest = _fake(home / cache / rel)
    assert find_browser(system=system, environ={"HOME": str(home)}, root=tmp_path / "root",
                        which=_nothing_on_path) == newest


def test_browser_override_and_clear_message(tmp_path):
    usual = _fake(tmp_path / "root" / "usr/bin/chromium")
    mine = _fake(tmp_path / "my" / "chrome")
    env = {"HOME": str(tmp_path)}
    kw = dict(system="linux", root=tmp_path / "root", which=_nothing_on_path)
    assert find_browser(**kw, environ=env) == usual
    assert find_browser(str(mine), **kw, environ=env) == mine
    assert find_browser(**kw, environ={**env, ENV_VAR: str(mine)}) == mine
    with pytest.raises(BrowserNotFound, match="--browser: .* is not a program"):
        find_browser(str(tmp_path / "missing"), **kw, environ=env)
    with pytest.raises(BrowserNotFound, match=f"{ENV_VAR}: .* is not a program"):
        find_browser(**kw, environ={**env, ENV_VAR: str(tmp_path / "missing")})
    usual.unlink()
    with pytest.raises(BrowserNotFound) as err:
        find_browser(**kw, environ=env)
    assert "--browser PATH" in str(err.value) and ENV_VAR in str(err.value)
    assert "\n" not in str(err.value)


def test_no_browser_still_writes_the_html(tmp_path, monkeypatch):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "no-such-browser"))
    nbp = make_notebook(tmp_path / "task01_x.ipynb", "print(1)")
    res = build_report(tmp_path / "out", notebooks=[nbp])
    assert res.pdf is None and "PDF skipped" in res.pdf_note and ENV_VAR in res.pdf_note
    assert (tmp_path / "out" / "task01_x.html").exists()
    printable = (tmp_path / "out" / "appendix.html").read_text(encoding="utf-8")
    assert "class='contents'" in printable and "<pre" in printable   # the whole, printable



def test_the_browser_starts_while_the_kernel_parent_imports_and_prints_after_the_notebooks(
        tmp_path, monkeypatch):
    """Chromium's start (~1.5 s) overlaps the kernel parent's imports, not the end of the run."""
    from nutrunner_lib.workbook import kernels

    events = []

    class Printer:
        def __init__(self, executable, paper, footer):
            self.footer = footer

        def __enter__(self):
            # the run's kept parent is already started (importing) when the browser starts
            events.append(("browser", kernels._Kept.users, kernels._Kept.parent is not None
                           and kernels._Kept.parent.alive()))
            return self

        def __exit__(self, *exc):
            events.append(("browser closed",))

        def print(self, html_path, pdf_path, draft=False):
            events.append(("print",))
            Path(pdf_path).write_bytes(b"%PDF-1.4\n")

    def run(*args, **kw):
        events.append(("notebooks",))
        return notebooks.execute_all(*args, **kw)

    monkeypatch.setattr(report, "find_browser", lambda browser: Path("/fake/chromium"))
    monkeypatch.setattr(report, "Printer", Printer)
    monkeypatch.setattr(report, "execute_all", run)
    monkeypatch.setattr(report, "_pdf_facts", lambda pdf: ({}, 1))
    res = build_report(tmp_path / "out", notebooks=[make_notebook(tmp_path / "task01_x.ipynb",
                                                                  "print(1)")])
    assert not res.failures and res.pdf_pages == 1
    kinds = [e[0] for e in events]
    assert kinds[:2] == ["browser", "notebooks"] and kinds[-1] == "browser closed", events
    assert set(kinds[2:-1]) == {"print"}, events
    assert events[0][1] >= 1 and events[0][2], events      # the parent held, alive

# --- numbers ---------------------------------------------------------------------------------

@pytest.mark.parametrize("value, text", [
    (0.00010999999999999999, "1.1·10⁻⁴"), (0.043500000000000004, "0.0435"),
    (2818.300604452664, "2818"), (10367.0, "1.037·10⁴"), (546.5619694538241, "546.6"),
    (-12960.585232982832, "−1.296·10⁴"), (120000.0, "120000"), (10000, "10000"),
    (2818300604.452664, "2.818·10⁹"), (9999.0, "9999"), (0.0, "0"), (1.0, "1"),
    (0.99996, "1"), (9999.6, "1·10⁴"), (0.001, "0.001"),
])
def test_eng_four_significant_digits(value, text):
    assert eng(value) == text


def test_display_units_agree_with_pint():
    ureg = pint.UnitRegistry()

    def parse(unit):
        unit = (unit.replace("·", "*").replace("²", "**2").replace("³", "**3")
                .replace("°", "degree").replace("Ω", "ohm").replace("µ", "u"))
        return ureg(unit)

    for key, info in keyres.KEY_INFO.items():
        si = keyres.UNITS.get(key)
        if si in (None, "-", "%") or info.unit in ("-", "%"):
            continue
        for unit in filter(None, (info.unit, info.also)):
            assert unit in keyres.DISPLAY_UNITS, (key, unit)
            factor = (1 * parse(unit)).to(parse(si).units).magnitude
            assert factor == pytest.approx(info.factor(unit), rel=1e-12), (key, unit)


def test_every_result_key_has_a_description():
    assert set(keyres.UNITS) <= set(keyres.KEY_INFO)
    # and every description is of a key that exists (a result of the contract or a parameter):
    # a renamed key's old entry once stayed behind, with the same symbol as the new one
    from nutrunner_lib.params import SCHEMA
    assert set(keyres.KEY_INFO) <= set(keyres.UNITS) | set(SCHEMA)
    unknown = keyres.key_info("task99.new_stress")
    assert unknown.description and unknown.unit == "-"
    assert json.loads(keyres.as_json({"parameters": {}, "results": {"a": 1.5}})) == {
        "parameters": {}, "results": {"a": 1.5}}
    assert report.EXTRAS_FROM == 13


def test_a_first_build_runs_the_machines_longest_notebooks_first(tmp_path, monkeypatch):
    """Without a previous build in --out, the last build's times on this machine order the run.

    So a fresh folder (bench's, a new student's) does not end on one long notebook either.
    """
    from types import SimpleNamespace

    from nutrunner_lib.params import CACHE_ENV

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    paths = [Path(f"task{k:02d}.ipynb") for k in (1, 2, 3)]
    out = tmp_path / "out"
    assert report._order(paths, out) == paths                   # nothing known: as given
    new = tmp_path / "new"
    new.mkdir()
    report._keep_timings(new, [SimpleNamespace(path=p, seconds=s)
                               for p, s in zip(paths, (1.0, 3.0, 5.0), strict=True)])
    assert json.loads((new / report.TIMINGS).read_text()) == {"task01.ipynb": 1.0,
                                                              "task02.ipynb": 3.0,
                                                              "task03.ipynb": 5.0}
    assert report._order(paths, out) == paths[::-1]             # the machine's times
    report._keep_timings(new, [SimpleNamespace(path=paths[0], seconds=9.0)])   # one notebook
    assert report._order(paths, out) == [paths[0], paths[2], paths[1]]          # merged
    out.mkdir()
    (out / report.TIMINGS).write_text(json.dumps({"task02.ipynb": 20.0}))
    assert report._order(paths, out)[0] == paths[1]             # the folder's own come first


def test_the_estimate_of_the_rest_uses_the_previous_times_of_what_is_left():
    """Longest first, the mean so far overestimates; the previous times, scaled, do not."""
    import io
    from types import SimpleNamespace

    paths = [Path(f"task{k:02d}.ipynb") for k in (1, 2, 3)]
    stream = io.StringIO()
    prog = report._Progress(paths, 2, stream, expected={"task01.ipynb": 10.0,
                                                        "task02.ipynb": 4.0,
                                                        "task03.ipynb": 2.0})
    prog(SimpleNamespace(path=paths[0], seconds=5.0, ok=True))   # twice as fast as before
    assert prog.estimate() == pytest.approx((4.0 + 2.0) * 0.5 / 2)
    assert "[1/3, about 2 s left]" in stream.getvalue()
    prog.close()
    naive = report._Progress(paths, 2, io.StringIO(), expected={"task01.ipynb": 10.0})
    naive(SimpleNamespace(path=paths[0], seconds=5.0, ok=True))
    before = time.perf_counter() - naive.t0
    estimate = naive.estimate()                  # some left unknown: the mean so far, twice
    after = time.perf_counter() - naive.t0
    assert 2 * before <= estimate <= 2 * after
    naive.close()


def test_a_print_flushed_in_two_chunks_is_saved_as_one_output(tmp_path, code_notebook):
    """The same text gives the same file, however the kernel's flushes split it."""
    path = code_notebook(tmp_path / "chunks.ipynb",
                         "import sys, time\n"
                         "print('switch-off at', end=''); sys.stdout.flush(); time.sleep(0.3)\n"
                         "print(' 0.358 s'); print('stderr', file=sys.stderr)")
    (outcome,) = notebooks.execute_all([path], 1)
    assert outcome.ok, outcome.error
    outputs = outcome.notebook.cells[0].outputs
    assert [(o.name, o.text) for o in outputs] == [("stdout", "switch-off at 0.358 s\n"),
                                                   ("stderr", "stderr\n")]


def test_the_contents_numbers_of_the_last_build_make_one_print_where_they_hold(tmp_path,
                                                                               monkeypatch):
    """A first build prints a draft for the numbers, then the whole; a next build of the same
    pages prints once; where a page moved, it prints again, and the contents say the new page."""
    from nutrunner_lib.params import CACHE_ENV

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    entries = [("front", "answers-title", "Answers"), ("task", "task01", "Task 1"),
               ("task", "task02", "Task 2")]
    pages_found = {"answers-title": 2, "task01": 5, "task02": 9}
    monkeypatch.setattr(report, "_pdf_facts", lambda pdf: (dict(pages_found), 12))

    class Printer:
        def __init__(self):
            self.drafts, self.contents = [], []

        def print(self, html_path, pdf_path, draft=False):
            self.drafts.append(draft)
            self.contents.append(re.findall(r"<span class='page'>([^<]*)</span>",
                                            Path(html_path).read_text(encoding="utf-8")))

    def build(kind="a4"):
        printer = Printer()
        assert report._print_pdf(tmp_path, lambda c: c, "", entries, printer, kind) == 12
        return printer

    first = build()
    assert first.drafts == [True, False] and first.contents[-1] == ["2", "5", "9"]
    again = build()
    assert again.drafts == [False] and again.contents == [["2", "5", "9"]]
    pages_found["task02"] = 10                                   # a task grew by a page
    moved = build()
    assert moved.drafts == [False, False] and moved.contents[-1] == ["2", "5", "10"]
    assert build("letter").drafts == [True, False]               # another kind of PDF


def test_a_lead_in_is_marked_to_stay_with_what_follows():
    nb = new_notebook(cells=[new_markdown_cell("The same step through both models:"),
                             new_markdown_cell("A conclusion."),
                             new_code_cell("x")])
    html = pages.render_notebook(nb, "hidden")
    assert html.count("class='md lead-in'") == 1 and html.count("class='md'") == 1
    # the print CSS keeps a lead-in's block with the next one
    rule = re.search(r"div\.lead-in[^{]*\{([^}]*)\}", pages.CSS)
    assert rule and re.search(r"break-after:\s*avoid", rule.group(1)), rule


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_the_cover_names_the_data_files_each_number_comes_from(tmp_path, monkeypatch):
    """As committed, changed since the commit, or a variant named by its variable, each with
    its content's digest: a grader can tell which design an appendix shows."""
    import hashlib

    from nutrunner_lib.params import DESIGN_ENV, DESIGN_FILE, FACTS_ENV, FACTS_FILE

    def digest(path):
        return "sha256 " + hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]

    repo = tmp_path / "repo"
    (repo / "data").mkdir(parents=True)
    facts, design = repo / "data" / "parameters.toml", repo / "data" / "design.toml"
    shutil.copy(FACTS_FILE, facts)
    shutil.copy(DESIGN_FILE, design)
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "commit", "-qm", "x")
    monkeypatch.setattr(report, "pages_root", lambda: repo)
    monkeypatch.setenv(FACTS_ENV, str(facts))
    monkeypatch.setenv(DESIGN_ENV, str(design))
    assert report._data_provenance() == (
        f"parameters: data/parameters.toml (as committed), named by {FACTS_ENV}, "
        f"{digest(facts)}; design: data/design.toml (as committed), named by {DESIGN_ENV}, "
        f"{digest(design)}")
    design.write_text(design.read_text(encoding="utf-8") + "\n", encoding="utf-8")
    assert f"design: data/design.toml (changed since the commit), named by {DESIGN_ENV}, " \
           f"{digest(design)}" in report._data_provenance()
    variant = tmp_path / "student.toml"
    shutil.copy(DESIGN_FILE, variant)
    monkeypatch.setenv(DESIGN_ENV, str(variant))
    assert report._data_provenance().endswith(
        f"design: {variant.resolve()}, named by {DESIGN_ENV}, {digest(variant)}")
