"""End-to-end browser test of the task 3 tuner: JupyterLab + headless Chromium via Playwright.

It starts JupyterLab on 127.0.0.1 (random free port, random token) on a temporary copy of
``notebooks/`` (the committed notebooks are never touched), opens the task 3 notebook in headless
Chromium, runs all cells from the menu, moves the k_p slider and asserts that both the metrics
text and the plot image of the tuner change.

Screenshots, the server log and (on failure) the page's HTML and console messages are written to
``tests/artifacts/browser/`` (git-ignored).

Requirements: ``playwright`` from PyPI (pinned in environment.txt) and a system Chromium
(Debian package ``chromium``). Playwright's own browser download is not used: the browser is
launched from the system Chromium's executable path. The test skips only when one of those two
is missing.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import pytest

sync_api = pytest.importorskip(
    "playwright.sync_api", exc_type=ImportError,
    reason="playwright is not importable (pip install playwright; see environment.txt)")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
NOTEBOOK = "task03_pd_speed_control.ipynb"
TASK09 = "task09_clamping_speed_control.ipynb"
TASK14 = "task14_constrained_tuning.ipynb"
LATENCY_NOTEBOOKS = ("task07_rundown_pi_control.ipynb", "task11_operator_model.ipynb")
OPENED = (NOTEBOOK, TASK09, TASK14, *LATENCY_NOTEBOOKS)
ARTIFACTS = Path(__file__).resolve().parent / "artifacts" / "browser"

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-quic"]

# Timeouts are generous on purpose: the notebook takes ~10 s here, CI machines can be 2-3x slower.
SERVER_START_S = 60        # until /api/status answers
SERVER_STOP_S = 10         # after SIGTERM, before SIGKILL
PAGE_LOAD_MS = 90_000      # JupyterLab's page and the notebook panel
KERNEL_READY_S = 90        # kernel started and idle
RUN_ALL_S = 180            # every code cell executed
UPDATE_S = 30              # tuner updated after the slider moved
POLL_S = 0.1               # polling interval of the explicit waits

pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no Chromium executable on PATH (install the Debian package 'chromium')")


# --------------------------------------------------------------------------------------------
# JupyterLab server
# --------------------------------------------------------------------------------------------

@dataclass
class Lab:
    """A running JupyterLab server started by this test."""

    port: int
    token: str
    root: Path
    proc: subprocess.Popen
    log_path: Path
    log_file: object = field(repr=False)
    n_code: dict = field(default_factory=dict)  # code cells of each opened notebook
    design: Path | None = None                  # the design file the kernels read and write

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def api(self, path: str, method: str = "GET", timeout: float = 10):
        req = urllib.request.Request(f"{self.base}{path}", method=method,
                                     headers={"Authorization": f"token {self.token}"})
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            body = resp.read()
        return json.loads(body) if body else None

    def url(self, notebook: str) -> str:
        return f"{self.base}/lab/tree/{notebook}?token={self.token}"

    def log_tail(self, n: int = 60) -> str:
        self.log_file.flush()
        lines = self.log_path.read_text(encoding="utf-8", errors="replace").splitlines()
        return "\n".join(lines[-n:])


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, ensure_ascii=False), encoding="utf-8")


def _isolated_jupyter_env(home: Path) -> dict:
    """Environment for the server: the current interpreter's kernel, no user config/workspaces."""
    env = dict(os.environ)
    # The kernel must be this interpreter (the venv with nutrunner_lib installed editable): a
    # "python3" kernelspec first on JUPYTER_PATH shadows any user-level or system one.
    _write_json(home / "path" / "kernels" / "python3" / "kernel.json", {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (ipykernel)", "language": "python",
        "metadata": {"debugger": True}})
    # Lab settings: render every cell (no windowing, so all prompts are in the DOM), no news,
    # no toasts that could cover the notebook.
    settings = home / "lab-settings"
    _write_json(settings / "@jupyterlab" / "notebook-extension" / "tracker.jupyterlab-settings",
                {"windowingMode": "none"})
    _write_json(settings / "@jupyterlab" / "apputils-extension"
                / "notification.jupyterlab-settings",
                {"fetchNews": "false", "checkForUpdates": False, "doNotDisturbMode": True})
    dirs = {"JUPYTER_CONFIG_DIR": home / "config", "JUPYTER_DATA_DIR": home / "data",
            "JUPYTER_RUNTIME_DIR": home / "runtime", "IPYTHONDIR": home / "ipython",
            "JUPYTERLAB_SETTINGS_DIR": settings, "JUPYTERLAB_WORKSPACES_DIR": home / "workspaces"}
    for key, path in dirs.items():
        path.mkdir(parents=True, exist_ok=True)
        env[key] = str(path)
    env["JUPYTER_PATH"] = os.pathsep.join(
        [str(home / "path")] + [p for p in env.get("JUPYTER_PATH", "").split(os.pathsep) if p])
    # the kernel must use its inline backend (a CI-wide MPLBACKEND=Agg would hide the figures)
    env.pop("MPLBACKEND", None)
    return env


def _prepare_notebooks(dest: Path) -> dict:
    """Copy notebooks/ to ``dest``; strip the outputs of the notebooks the test opens.

    Without outputs and saved widget state, nothing of the committed run is shown before the
    kernel runs: every prompt starts empty and a tuner can only come from the live kernel.
    Returns the code-cell count of each stripped notebook.
    """
    shutil.copytree(NOTEBOOKS, dest, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    counts = {}
    for name in OPENED:
        path = dest / name
        nb = json.loads(path.read_text(encoding="utf-8"))
        counts[name] = 0
        for cell in nb["cells"]:
            if cell["cell_type"] == "code":
                counts[name] += 1
                cell["outputs"] = []
                cell["execution_count"] = None
        nb.get("metadata", {}).pop("widgets", None)
        _write_json(path, nb)
    return counts


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    proc.terminate()  # jupyter_server shuts its kernels down on SIGTERM
    try:
        proc.wait(timeout=SERVER_STOP_S)
    except subprocess.TimeoutExpired:
        # the server runs in its own session: kill it together with any kernel it left
        if os.name == "posix":
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.kill()
        proc.wait(timeout=SERVER_STOP_S)


def _start_lab(root: Path, env: dict, log_path: Path) -> Lab:
    token = secrets.token_hex(24)
    port = _free_port()
    log_file = open(log_path, "a", encoding="utf-8")  # noqa: SIM115 (closed by the caller)
    log_file.write(f"=== starting JupyterLab on port {port} ===\n")
    log_file.flush()
    cmd = [sys.executable, "-m", "jupyter", "lab", "--allow-root", "--no-browser",
           "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}", "--ServerApp.port_retries=0",
           f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root}",
           "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
           "--LabApp.extension_manager=readonly"]
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdin=subprocess.DEVNULL, stdout=log_file,
                            stderr=subprocess.STDOUT, start_new_session=(os.name == "posix"))
    lab = Lab(port, token, root, proc, log_path, log_file)
    deadline = time.monotonic() + SERVER_START_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            log_file.close()
            raise RuntimeError(f"JupyterLab exited with code {proc.returncode}")
        try:
            with urllib.request.urlopen(f"{lab.base}/api/status?token={token}", timeout=5) as r:
                if r.status == 200:
                    return lab
        except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
            pass
        time.sleep(POLL_S)
    _stop(proc)
    log_file.close()
    raise RuntimeError(f"JupyterLab did not answer /api/status within {SERVER_START_S} s")


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """JupyterLab serving a stripped copy of notebooks/; stopped (kernels too) at teardown.

    The kernels read and write a temporary copy of data/design.toml (``NUTRUNNER_DESIGN``):
    the test's Keep presses never touch the checkout's file. Design checks are not strict
    there (``NUTRUNNER_STRICT=0``): a kept design shows its checks, as for a student.
    """
    tmp_path = tmp_path_factory.mktemp("browser")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    log_path = ARTIFACTS / "jupyter-server.log"
    log_path.unlink(missing_ok=True)
    root = tmp_path / "notebooks"
    n_code = _prepare_notebooks(root)
    design = tmp_path / "design.toml"
    shutil.copy(ROOT / "data" / "design.toml", design)
    env = _isolated_jupyter_env(tmp_path / "jupyter-home")
    env["NUTRUNNER_DESIGN"] = str(design)
    env["NUTRUNNER_STRICT"] = "0"
    server = None
    for _attempt in range(3):  # a free port can be taken between the probe and the bind
        try:
            server = _start_lab(root, env, log_path)
            break
        except RuntimeError as exc:
            error = exc
    if server is None:
        pytest.fail(f"{error} (3 attempts); log {log_path}:\n"
                    + log_path.read_text(encoding="utf-8", errors="replace")[-4000:])
    server.n_code = n_code
    server.design = design
    try:
        yield server
    finally:
        try:  # shut the kernels down cleanly first; terminating the server would do it too
            for kernel in server.api("/api/kernels", timeout=5):
                server.api(f"/api/kernels/{kernel['id']}", method="DELETE", timeout=15)
        except (urllib.error.URLError, OSError, ValueError):
            pass
        _stop(server.proc)
        server.log_file.close()


# --------------------------------------------------------------------------------------------
# Browser helpers
# --------------------------------------------------------------------------------------------

def _poll(condition, timeout_s: float, what: str, page=None):
    """Call ``condition()`` until it returns a truthy value; fail with ``what`` on timeout."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        if page is not None:
            page.wait_for_timeout(POLL_S * 1000)  # keeps Playwright's event loop running
        else:
            time.sleep(POLL_S)


def _accept_kernel_dialog(page) -> None:
    """If JupyterLab asks for a kernel, take the proposed one (Python 3)."""
    dialog = page.locator(".jp-Dialog")
    if dialog.count() and dialog.first.is_visible() and \
            "kernel" in (dialog.first.inner_text() or "").lower():
        dialog.first.locator(".jp-Dialog-button.jp-mod-accept").click()


PROMPTS_JS = """() => Array.from(
    document.querySelectorAll('.jp-NotebookPanel:not(.lm-mod-hidden) .jp-CodeCell'),
    c => (c.querySelector('.jp-InputPrompt')?.textContent || '').trim())"""

TRACEBACKS_JS = """() => Array.from(
    document.querySelectorAll('.jp-NotebookPanel:not(.lm-mod-hidden) .jp-OutputArea-output'),
    o => o.textContent || '').filter(t => t.includes('Traceback'))"""


def _wait_run_all_done(page, n_code: int) -> None:
    """Every code cell shows an execution count; fail fast on a traceback."""
    prompts: list[str] = []

    def done():
        _accept_kernel_dialog(page)
        tracebacks = page.evaluate(TRACEBACKS_JS)
        if tracebacks:
            raise AssertionError("a notebook cell failed:\n" + tracebacks[0][-3000:])
        prompts[:] = page.evaluate(PROMPTS_JS)
        return len(prompts) == n_code and all(re.fullmatch(r"\[\d+\]:", p) for p in prompts)

    try:
        _poll(done, RUN_ALL_S, f"all {n_code} code cells to run", page)
    except AssertionError as exc:
        raise AssertionError(f"{exc}; prompts: {prompts}") from None


def _wait_kernel_idle(lab: Lab, page, notebook: str = NOTEBOOK) -> None:
    """The notebook's session exists, uses the python3 kernel and is idle (server and page)."""
    def session_idle():
        sessions = [s for s in lab.api("/api/sessions") if s["path"].endswith(notebook)]
        return sessions and sessions[0]["kernel"]["execution_state"] == "idle" and sessions[0]

    def page_idle():
        _accept_kernel_dialog(page)
        return page.locator(".jp-NotebookPanel-toolbar "
                            ".jp-Notebook-ExecutionIndicator[data-status='idle']").count() > 0

    session = _poll(session_idle, KERNEL_READY_S, "the kernel of the notebook to be idle", page)
    assert session["kernel"]["name"] == "python3", session
    spec = lab.api("/api/kernelspecs")["kernelspecs"]["python3"]["spec"]
    assert spec["argv"][0] == sys.executable, (
        f"the kernel would not run this interpreter: {spec['argv']}")
    _poll(page_idle, KERNEL_READY_S, "the page to show the kernel as idle", page)


def _save_failure_artefacts(page, console: list[str]) -> None:
    try:
        page.screenshot(path=str(ARTIFACTS / "failure.png"), full_page=False)
    except Exception as exc:  # noqa: BLE001 (best effort, the test is already failing)
        console.append(f"[test] failure screenshot failed: {exc}")
    try:
        html = page.evaluate("() => (document.querySelector("
                             "'.jp-NotebookPanel:not(.lm-mod-hidden)') || document.body).outerHTML")
        html = re.sub(r"data:image/[^\"']+", "data:image/(stripped)", html)  # plots' PNGs
        (ARTIFACTS / "failure-page.html").write_text(html[-400_000:], encoding="utf-8")
    except Exception as exc:  # noqa: BLE001
        console.append(f"[test] failure HTML failed: {exc}")
    (ARTIFACTS / "failure-console.txt").write_text("\n".join(console), encoding="utf-8")


# --------------------------------------------------------------------------------------------
# The tests: one JupyterLab and one browser page for all of them
# --------------------------------------------------------------------------------------------

#: The tuners whose latency is recorded: notebook, index of the tuner cell in it, gain moved.
LATENCY_CASES = {"task 3": (NOTEBOOK, 0, "k_p"), "task 7": (LATENCY_NOTEBOOKS[0], 0, "k_p"),
                 "task 9": (TASK09, 0, "k_p"), "task 11": (LATENCY_NOTEBOOKS[1], 0, "k_p"),
                 "task 14 (task 3's)": (TASK14, 0, "k_p")}
MOVES = 12
LATENCY_FILE = ARTIFACTS / "latency.json"
#: Set (by ``python -m nutrunner_lib bench``) to time every tuner of LATENCY_CASES. In the
#: suite the latency test times the tuners the other tests have run anyway: running tasks 7's
#: and 11's notebooks in the browser only to time them cost 40 s of the suite, and their
#: tuners are the same component, tested without a browser in test_widgets.py.
ALL_CASES_ENV = "NUTRUNNER_BROWSER_LATENCY_ALL"


@pytest.fixture(scope="module")
def page(lab):
    """A headless Chromium page, 1280 px wide; failure artefacts saved on a failing test."""
    console: list[str] = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1280, "height": 1000},
                                      device_scale_factor=2)
        pg = context.new_page()
        pg.set_default_timeout(PAGE_LOAD_MS)
        pg.on("console", lambda m: console.append(f"[{m.type}] {m.text}"))
        pg.on("pageerror", lambda e: console.append(f"[pageerror] {e}"))
        pg.console_log = console
        try:
            yield pg
        finally:
            context.close()
            browser.close()


@contextlib.contextmanager
def _artefacts(page):
    """Save a screenshot, the page's HTML and the console if the block fails."""
    try:
        yield
    except BaseException:
        _save_failure_artefacts(page, page.console_log)
        raise


def _prompts(page) -> list[str]:
    return page.evaluate(PROMPTS_JS)


VISIBLE = ".jp-NotebookPanel:not(.lm-mod-hidden)"


def _open(page, lab: Lab, notebook: str) -> None:
    """Open ``notebook`` (a fresh page load: earlier notebooks' tabs stay hidden behind it)."""
    page.goto(lab.url(notebook), wait_until="domcontentloaded")
    page.locator(VISIBLE).filter(has=page.locator(".jp-Notebook")).first \
        .wait_for(state="visible")

    _poll(lambda: len(_prompts(page)) == lab.n_code[notebook], PAGE_LOAD_MS / 1000,
          f"the {lab.n_code[notebook]} code cells of {notebook} to render", page)
    _wait_kernel_idle(lab, page, notebook)


def _run_all(page, lab: Lab, notebook: str) -> None:
    """Run > Run All Cells; wait until every cell has run again, failing on a traceback."""
    before = [int(p[1:-2]) for p in _prompts(page) if re.fullmatch(r"\[\d+\]:", p)]
    floor = max(before, default=0)
    page.locator(".lm-MenuBar-item", has_text=re.compile(r"^Run$")).click()
    page.get_by_role("menuitem", name=re.compile(r"^Run All Cells")).click()
    n_code = lab.n_code[notebook]

    def done():
        _accept_kernel_dialog(page)
        tracebacks = page.evaluate(TRACEBACKS_JS)
        if tracebacks:
            raise AssertionError(f"a cell of {notebook} failed:\n" + tracebacks[0][-3000:])
        prompts = _prompts(page)
        return len(prompts) == n_code and all(
            re.fullmatch(r"\[\d+\]:", p) and int(p[1:-2]) > floor for p in prompts)

    _poll(done, RUN_ALL_S, f"all {n_code} code cells of {notebook} to run", page)
    _wait_kernel_idle(lab, page, notebook)


def _tuner(page, index: int = 0):
    cells = page.locator(f"{VISIBLE} .jp-CodeCell").filter(has=page.locator(".widget-slider"))
    cells.nth(index).wait_for(state="visible")
    return cells.nth(index)


def _gain_box(tuner, gain: str):
    return tuner.locator(".widget-hbox").filter(
        has=tuner.page.locator(".widget-slider", has_text=f"{gain} [")).first


def _readout(tuner, gain: str):
    return _gain_box(tuner, gain).locator(".widget-text input")


def _image_src(tuner) -> str | None:
    img = tuner.locator("img.widget-image")
    return img.get_attribute("src") if img.count() == 1 else None


def _type_gain(page, tuner, gain: str, value: str) -> None:
    """Type ``value`` into the gain's readout and wait for the new plot image."""
    src = _image_src(tuner)
    box = _readout(tuner, gain)
    box.click()
    page.keyboard.press("ControlOrMeta+a")
    page.keyboard.type(value)
    page.keyboard.press("Enter")
    _poll(lambda: _image_src(tuner) != src, UPDATE_S, f"the tuner to redraw after {gain} = "
                                                       f"{value}", page)


def _button(tuner, label: str):
    return tuner.locator("button.jupyter-button").filter(has_text=label).first


def _message(tuner) -> str:
    return " ".join(tuner.locator(".widget-html-content").all_inner_texts())


def _design_value(lab: Lab, key: str):
    import tomllib
    data = tomllib.loads(lab.design.read_text(encoding="utf-8"))
    for part in key.split("."):
        data = data[part]
    return data["value"]


def _table_row_text(page, key: str) -> str:
    rows = page.locator(f"{VISIBLE} .jp-OutputArea-output tr").filter(has_text=key)
    return rows.first.inner_text() if rows.count() else ""


@pytest.mark.parametrize("notebook, gain, value, key", [
    (NOTEBOOK, "k_p", "1.8", "task03.k_p"),
    (TASK09, "k_i", "30", "task09.pi.k_i"),
])
def test_type_keep_and_run_all_again(lab, page, notebook, gain, value, key):
    """A student's loop: run the notebook, type a new valid gain, Keep it, Run All again:
    no cell fails and the notebook's design table shows the kept value."""
    with _artefacts(page):
        _keep_and_rerun(lab, page, notebook, gain, value, key)


def _keep_and_rerun(lab, page, notebook, gain, value, key):
    _open(page, lab, notebook)
    _run_all(page, lab, notebook)
    case = next(c for c, (nb, _, _) in LATENCY_CASES.items() if nb == notebook)
    _measure(page, case)
    tuner = _tuner(page)
    tuner.scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / f"{notebook[:6]}-1-run.png"))
    _type_gain(page, tuner, gain, value)
    assert _readout(tuner, gain).input_value() == value      # exactly what was typed
    assert "all limits respected" in _message(tuner)
    keep = _button(tuner, "Keep")
    assert keep.is_enabled()
    keep.click()
    _poll(lambda: re.search(r"wrote to \S*design\.toml:", _message(tuner)), UPDATE_S,
          "Keep's message", page)
    assert "refresh" in _message(tuner) and notebook in _message(tuner)
    assert _design_value(lab, key) == float(value)
    # the whole tuner: its message (what was written, what to re-run) sits below its figure
    tuner.screenshot(path=str(ARTIFACTS / f"{notebook[:6]}-2-kept.png"))
    _run_all(page, lab, notebook)                              # with the kept design
    row = _table_row_text(page, key)
    assert row and re.search(rf"\b{re.escape(value)}\b", row), row
    assert "changed design choice" in row, row      # its reasoning is the earlier value's
    assert _readout(_tuner(page), gain).input_value() == value  # the tuner opens at it
    page.screenshot(path=str(ARTIFACTS / f"{notebook[:6]}-3-rerun.png"))


def test_suggest_sets_exactly_the_suggested_value(lab, page):
    with _artefacts(page):
        _suggest(lab, page)


def _suggest(lab, page):
    _open(page, lab, TASK14)
    _run_all(page, lab, TASK14)
    _measure(page, "task 14 (task 3's)")
    tuner = _tuner(page, 0)                                    # the task 3 tuner of task 14
    tuner.scroll_into_view_if_needed()
    before = _image_src(tuner)
    _button(tuner, "Suggest").click()
    _poll(lambda: "at the suggested gains" in _message(tuner), UPDATE_S, "Suggest", page)
    msg = _message(tuner)
    for gain in ("k_p", "k_d"):
        shown = re.search(rf"{gain} = ([0-9.e+-]+)", msg).group(1)
        assert _readout(tuner, gain).input_value() == shown
    assert _image_src(tuner) != before
    page.screenshot(path=str(ARTIFACTS / "task14-suggest.png"))


def test_tuner_latency_in_the_browser(lab, page):
    """Per tuner, the time from the input event (the Enter that submits a typed gain) to the
    new plot image, over MOVES moves; written to tests/artifacts/browser/latency.json (the
    bench reports it). The assertion is loose on purpose (machines differ 5x); the targets
    (median <= 150 ms, max <= 400 ms on the 2-core machine) are judged by the bench."""
    with _artefacts(page):
        results = _latencies(lab, page)
    for case, r in results.items():
        assert r["median_ms"] < 2000, (case, r)


#: Latencies measured so far in this session, by case (the tests that run a tuner's notebook
#: anyway measure it there; the latency test writes them all, and with ALL_CASES_ENV measures
#: the rest).
MEASURED: dict = {}


def _measure(page, case: str) -> None:
    """Time MOVES typed moves of the case's tuner in the open, already-run notebook."""
    _notebook, index, gain = LATENCY_CASES[case]
    tuner = _tuner(page, index)
    tuner.scroll_into_view_if_needed()
    box = _readout(tuner, gain)
    start = float(box.input_value())
    times = []
    for k in range(MOVES):
        value = f"{start * (1.02 if k % 2 == 0 else 0.99):.4g}"
        page.evaluate(LATENCY_ARM_JS, index)
        box.click()
        page.keyboard.press("ControlOrMeta+a")
        page.keyboard.type(value)
        page.keyboard.press("Enter")
        # the browser's own wait (each animation frame): no polling interval added per move
        try:
            times.append(page.wait_for_function("() => window.__nr_latency", timeout=UPDATE_S
                                                * 1000).json_value())
        except sync_api.TimeoutError:
            raise AssertionError(f"timed out after {UPDATE_S} s waiting for the {case} tuner's "
                                 f"image after {gain} = {value}") from None
    _type_gain(page, tuner, gain, f"{start:.4g}")         # back where it started
    MEASURED[case] = {"moves": MOVES, "median_ms": float(sorted(times)[MOVES // 2]),
                      "max_ms": float(max(times)), "times_ms": times}


def _latencies(lab, page) -> dict:
    wanted = (list(LATENCY_CASES) if os.environ.get(ALL_CASES_ENV) else
              list(MEASURED) or [next(iter(LATENCY_CASES))])
    for case in wanted:
        notebook = LATENCY_CASES[case][0]
        if case not in MEASURED:
            _open(page, lab, notebook)
            _run_all(page, lab, notebook)
            _measure(page, case)
    LATENCY_FILE.write_text(json.dumps(MEASURED, indent=1), encoding="utf-8")
    return dict(MEASURED)


LATENCY_ARM_JS = """(index) => {
    window.__nr_latency = null;
    const cells = Array.from(document.querySelectorAll('.jp-NotebookPanel:not(.lm-mod-hidden) '
        + '.jp-CodeCell')).filter(c => c.querySelector('.widget-slider'));
    const img = cells[index].querySelector('img.widget-image');
    let t0 = null;
    const onKey = (e) => {
        if (e.key === 'Enter') {
            t0 = performance.now();
            document.removeEventListener('keydown', onKey, {capture: true});
        }
    };
    document.addEventListener('keydown', onKey, {capture: true});
    const obs = new MutationObserver(() => {
        if (t0 !== null) { window.__nr_latency = performance.now() - t0; obs.disconnect(); }
    });
    obs.observe(img, {attributes: true, attributeFilter: ['src']});
}"""
