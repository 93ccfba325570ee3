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
POLL_S = 0.25              # polling interval of the explicit waits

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
    n_code: int = 0  # code cells of the task 3 notebook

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


def _prepare_notebooks(dest: Path) -> int:
    """Copy notebooks/ to ``dest``; strip the task 3 copy's outputs. Returns its code cell count.

    Without outputs and saved widget state, nothing of the committed run is shown before the
    kernel runs: every prompt starts empty and the tuner can only come from the live kernel.
    """
    shutil.copytree(NOTEBOOKS, dest, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    path = dest / NOTEBOOK
    nb = json.loads(path.read_text(encoding="utf-8"))
    n_code = 0
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            n_code += 1
            cell["outputs"] = []
            cell["execution_count"] = None
    nb.get("metadata", {}).pop("widgets", None)
    _write_json(path, nb)
    return n_code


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


@pytest.fixture
def lab(tmp_path):
    """JupyterLab serving a stripped copy of notebooks/; stopped (kernels too) at teardown."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    log_path = ARTIFACTS / "jupyter-server.log"
    log_path.unlink(missing_ok=True)
    root = tmp_path / "notebooks"
    n_code = _prepare_notebooks(root)
    env = _isolated_jupyter_env(tmp_path / "jupyter-home")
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
    document.querySelectorAll('.jp-NotebookPanel .jp-OutputArea-output'),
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


def _wait_kernel_idle(lab: Lab, page) -> None:
    """The notebook's session exists, uses the python3 kernel and is idle (server and page)."""
    def session_idle():
        sessions = [s for s in lab.api("/api/sessions") if s["path"].endswith(NOTEBOOK)]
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
# The test
# --------------------------------------------------------------------------------------------

def test_task03_tuner_updates_in_browser(lab):
    for name in ("01-before.png", "02-after.png", "failure.png", "failure-page.html",
                 "failure-console.txt"):
        (ARTIFACTS / name).unlink(missing_ok=True)
    console: list[str] = []

    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(viewport={"width": 1400, "height": 1100})
            page = context.new_page()
            page.set_default_timeout(PAGE_LOAD_MS)
            page.on("console", lambda m: console.append(f"[{m.type}] {m.text}"))
            page.on("pageerror", lambda e: console.append(f"[pageerror] {e}"))
            try:
                _drive(page, lab)
            except BaseException:
                _save_failure_artefacts(page, console)
                raise
            finally:
                context.close()
        finally:
            browser.close()


def _drive(page, lab: Lab) -> None:
    page.goto(lab.url(NOTEBOOK), wait_until="domcontentloaded")
    panel = page.locator(".jp-NotebookPanel").filter(has=page.locator(".jp-Notebook"))
    panel.first.wait_for(state="visible")
    _poll(lambda: len(page.evaluate(PROMPTS_JS)) == lab.n_code, PAGE_LOAD_MS / 1000,
          f"the notebook's {lab.n_code} code cells to render", page)
    _wait_kernel_idle(lab, page)

    # Run > Run All Cells
    page.locator(".lm-MenuBar-item", has_text=re.compile(r"^Run$")).click()
    page.get_by_role("menuitem", name=re.compile(r"^Run All Cells")).click()
    _wait_run_all_done(page, lab.n_code)
    _wait_kernel_idle(lab, page)  # the kernel has nothing left to do: the tuner is at rest

    tuner = page.locator(".jp-CodeCell").filter(has=page.locator(".widget-slider"))
    assert tuner.count() == 1, "expected exactly one cell with sliders (the tuner)"
    metrics = tuner.locator(".widget-html-content").filter(has_text="overshoot")
    image = tuner.locator("img.widget-image")
    slider = tuner.locator(".widget-slider").filter(has_text="k_p")
    metrics.wait_for(state="visible")
    image.wait_for(state="visible")
    readout = slider.locator(".widget-readout")
    readout.wait_for(state="visible")

    def current():
        text = metrics.inner_text() if metrics.count() == 1 else None
        src = image.get_attribute("src") if image.count() == 1 else None
        return text, src

    text_before, src_before = current()
    assert text_before and src_before, (text_before, src_before)
    kp_before = float(readout.inner_text().strip())
    kp_new = "1" if abs(kp_before - 1.0) > 0.05 else "0.5"

    tuner.scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "01-before.png"), full_page=False)

    readout.click()
    page.keyboard.press("ControlOrMeta+a")
    page.keyboard.type(kp_new)
    page.keyboard.press("Enter")

    def changed():
        text, src = current()
        return text and src and text != text_before and src != src_before and (text, src)

    try:
        text_after, src_after = _poll(changed, UPDATE_S, "the tuner to update", page)
    except AssertionError:
        text, src = current()
        raise AssertionError(
            f"after setting k_p = {kp_new} (readout now {readout.inner_text()!r}): metrics "
            f"changed: {text != text_before}, image changed: {src != src_before}") from None

    # the log slider snaps the typed value to its step
    assert float(readout.inner_text().strip()) == pytest.approx(float(kp_new), rel=0.05)
    assert text_after != text_before
    assert src_after != src_before
    tuner.scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "02-after.png"), full_page=False)
