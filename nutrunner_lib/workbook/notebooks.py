"""Executing the workbook's notebooks: one engine for ``refresh``, ``report`` and the bench.

Each notebook runs top to bottom in a fresh kernel of its own; up to ``jobs`` notebooks run at
once. The kernels' own chatter (their stdout and stderr, e.g. ipykernel's warning about TCP
without encryption) goes to a log file, not to the terminal. Ctrl-C or SIGTERM stops the run:
every kernel that was started is killed, and :class:`Interrupted` is raised within seconds. A
notebook whose kernel dies is reported as such and the others go on.
"""
from __future__ import annotations

import asyncio
import atexit
import contextlib
import importlib
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..studies.share import shared
from . import kernels

__all__ = ["NOTEBOOK_DIR", "Interrupted", "Outcome", "optional", "notebook_client",
           "execute_notebook", "execute_all", "write_atomic", "notebook_text", "default_jobs",
           "task_notebooks", "handle_signals", "refresh", "kernel_parent_for"]

NOTEBOOK_DIR = Path(__file__).resolve().parents[2] / "notebooks"
#: Longest a single cell may run [s] before its notebook fails.
CELL_TIMEOUT = 600
#: How long a stopped run waits for its kernels to shut down before killing them [s].
SHUTDOWN_GRACE = 2.0


def optional(module: str, extra: str = "report"):
    """Import an optional dependency, or say in one line which extra installs it.

    Executing notebooks and writing the report need packages that the library's models do not
    (nbformat, nbclient, ...); they are the ``report`` extra of the package, which
    ``environment.txt`` installs.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise SystemExit(f"this command needs {module.split('.')[0]!r}: install the "
                         f"workbook's '{extra}' extra (python -m pip install -e '.[{extra}]', "
                         f"or python -m pip install -r environment.txt)") from None


class Interrupted(Exception):
    """The run was stopped by a signal (Ctrl-C is SIGINT, ``kill`` sends SIGTERM)."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """The shell's convention: 128 + the signal's number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


@dataclass(frozen=True)
class Outcome:
    """One executed notebook: the executed notebook, or a one-line error."""

    path: Path
    notebook: object | None
    error: str | None
    seconds: float
    kernel_died: bool = False

    @property
    def ok(self) -> bool:
        """True if every cell ran."""
        return self.error is None


def default_jobs() -> int:
    """Notebooks run at once by default: the number of CPU cores."""
    return max(1, os.cpu_count() or 1)


def task_notebooks() -> list[Path]:
    """The workbook's task notebooks, in task order."""
    return sorted(NOTEBOOK_DIR.glob("task*.ipynb"))


def notebook_client(nb, path: Path, timeout: int = CELL_TIMEOUT,
                    parent: kernels.KernelParent | None = None):
    """A client that runs ``nb`` top to bottom in a fresh kernel, in the notebook's folder.

    The kernel is forked from the kernel parent ``parent`` if given (:mod:`.kernels`). The
    client records no timing metadata, so that the same inputs give the same file.
    """
    return optional("nbclient").NotebookClient(
        nb, timeout=timeout, kernel_name="python3",
        kernel_manager_class=kernels.manager_class(parent),
        resources={"metadata": {"path": str(Path(path).parent)}},
        record_timing=False, store_widget_state=True, shutdown_kernel="immediate")


def coalesce_streams(nb):
    """Join each cell's consecutive outputs of one stream into one (nbconvert's preprocessor).

    How a cell's printed text arrives in chunks depends on when the kernel flushed it: one
    ``print`` came as one output in one run and two in another, and the saved notebook changed
    with no text changed. Joined, the same text gives the same file.
    """
    optional("nbconvert.preprocessors").CoalesceStreamsPreprocessor().preprocess(nb, {})
    return nb


def execute_notebook(path: Path, timeout: int = CELL_TIMEOUT):
    """Execute one notebook top to bottom in a fresh kernel (cwd = its folder); return it.

    Raises what nbclient raises (``CellExecutionError``, ``DeadKernelError``); the quiet,
    parallel and interruptible way is :func:`execute_all`.
    """
    nb = optional("nbformat").read(path, as_version=4)
    notebook_client(nb, path, timeout).execute()
    return coalesce_streams(nb)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader (or a crash) sees the old or the new file.

    Never a part: a temporary file in the same folder, flushed, then renamed over it. The
    file's mode is kept.
    """
    path = Path(path)
    mode = path.stat().st_mode & 0o7777 if path.exists() else None
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def notebook_text(nb) -> str:
    """A notebook as nbformat writes it to a file (with the final newline)."""
    text = optional("nbformat").writes(nb)
    return text if text.endswith("\n") else text + "\n"


def _cell_label(nb, index: int | None) -> str:
    if index is None:
        return "before the first cell"
    src = nb.cells[index].source.strip()
    first = src.splitlines()[0] if src else ""
    return f"cell {index} ({first[:60]!r})"


def _failure(nb, exc, index) -> tuple[str, bool]:
    """The one-line message for a failed notebook, and whether its kernel died."""
    exceptions = optional("nbclient.exceptions")
    if isinstance(exc, exceptions.DeadKernelError):
        return f"the kernel died while running {_cell_label(nb, index)}", True
    if isinstance(exc, exceptions.CellTimeoutError):
        return f"{_cell_label(nb, index)} ran longer than the cell timeout", False
    if isinstance(exc, exceptions.CellExecutionError):
        for k, cell in enumerate(nb.cells):
            errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
            if errors:
                return (f"{_cell_label(nb, k)}: {errors[0].get('ename')}: "
                        f"{errors[0].get('evalue')}", False)
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[-1] if lines else ''}", False


class _Run:
    """Executes notebooks on an asyncio loop in a worker thread.

    The loop lives outside the main thread so that nbclient installs no signal handlers of its
    own (it would replace ours and only kill the current kernel); the main thread keeps the
    signals and stops the loop through :meth:`stop`.
    """

    def __init__(self, paths, jobs, timeout, log_dir, on_done, parent=None):
        self.paths, self.jobs, self.timeout = list(paths), jobs, timeout
        self.parent = parent
        self.log_dir, self.on_done = Path(log_dir), on_done
        self.outcomes: dict[Path, Outcome] = {}
        self.kernels: list = []             # Popen objects of every kernel started
        self.clients: list = []
        self.loop: asyncio.AbstractEventLoop | None = None
        self.main: asyncio.Task | None = None
        self.error: BaseException | None = None
        self.stopping = False

    async def _one(self, path: Path, slots: asyncio.Semaphore) -> None:
        nbformat = optional("nbformat")
        async with slots:
            t0 = time.perf_counter()
            nb, current = None, {"index": None}
            log = open(self.log_dir / f"{path.stem}.kernel.log", "wb")   # noqa: SIM115
            try:
                nb = nbformat.read(path, as_version=4)
                client = notebook_client(nb, path, self.timeout, self.parent)
                self.clients.append(client)

                def started(**_):
                    self.kernels.append(client.km.provisioner.process)

                def cell_start(cell_index, **_):
                    current["index"] = cell_index

                client.on_notebook_start = started
                client.on_cell_start = cell_start
                await client.async_execute(stdout=log, stderr=log)
                outcome = Outcome(path, coalesce_streams(nb), None, time.perf_counter() - t0)
            except asyncio.CancelledError:
                raise
            except Exception as exc:         # a failing cell, a dead kernel, a broken file
                message, died = _failure(nb, exc, current["index"]) if nb is not None else (
                    f"{type(exc).__name__}: {exc}", False)
                outcome = Outcome(path, None, message, time.perf_counter() - t0, died)
            finally:
                log.close()
            if not self.stopping:
                self.outcomes[path] = outcome
                self.on_done(outcome)

    async def _all(self) -> None:
        slots = asyncio.Semaphore(self.jobs)
        await asyncio.gather(*(self._one(p, slots) for p in self.paths))

    def _thread(self) -> None:
        self.loop = asyncio.new_event_loop()
        try:
            self.main = self.loop.create_task(self._all())
            self.loop.run_until_complete(self.main)
        except asyncio.CancelledError:
            pass
        except BaseException as exc:         # handed to the main thread
            self.error = exc
        finally:
            pending = asyncio.all_tasks(self.loop)
            for task in pending:
                task.cancel()
            with contextlib.suppress(Exception):
                if pending:
                    self.loop.run_until_complete(asyncio.wait(pending, timeout=SHUTDOWN_GRACE))
                self.loop.run_until_complete(self.loop.shutdown_asyncgens())
            self.loop.close()

    def stop(self) -> None:
        """Cancel every running notebook (callable from a signal handler)."""
        self.stopping = True
        if self.loop is not None and self.main is not None and not self.loop.is_closed():
            with contextlib.suppress(RuntimeError):
                self.loop.call_soon_threadsafe(self.main.cancel)

    def kill_kernels(self) -> None:
        """Kill every kernel still running (its whole process group)."""
        for client in self.clients:      # nbclient's exit hook would clean up a second time
            atexit.unregister(client._cleanup_kernel)
        for proc in self.kernels:
            if proc.poll() is None:
                with contextlib.suppress(OSError):
                    if hasattr(os, "killpg"):
                        os.killpg(proc.pid, signal.SIGKILL)
                    else:
                        proc.kill()
            with contextlib.suppress(Exception):
                proc.wait(timeout=SHUTDOWN_GRACE)


_stop_hooks: list[Callable[[], None]] = []
_received: list[int] = []


def _on_signal(signum, _frame) -> None:
    _received.append(signum)
    if _stop_hooks:
        for hook in list(_stop_hooks):
            hook()
    else:
        raise Interrupted(signum)


@contextlib.contextmanager
def handle_signals():
    """Turn SIGINT and SIGTERM into :class:`Interrupted` for the code inside.

    Outside :func:`execute_all` the exception is raised at once; inside it the running
    notebooks are cancelled first and their kernels killed.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = [signal.SIGINT] + ([signal.SIGTERM] if hasattr(signal, "SIGTERM") else [])
    old = {s: signal.signal(s, _on_signal) for s in sigs}
    _received.clear()
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def kernel_parent_for(paths):
    """The kept kernel parent (:func:`.kernels.kept_parent`) a run of ``paths`` forks from.

    For the folder most of the notebooks are in (the others get usual kernels). Entered before
    :func:`execute_all`, it starts importing at once, and the run finds it ready sooner.
    """
    folders = [Path(p).resolve().parent for p in paths]
    return kernels.kept_parent(cwd=max(folders, key=folders.count))


def execute_all(paths, jobs: int | None = None, timeout: int = CELL_TIMEOUT,
                on_done: Callable[[Outcome], None] | None = None,
                log_dir: Path | None = None, forked: bool = True) -> list[Outcome]:
    """Execute notebooks, each in a fresh kernel, up to ``jobs`` at once.

    Parameters
    ----------
    paths : iterable of path
        The notebooks.
    jobs : int, optional
        Notebooks run at once (default: the number of CPU cores).
    timeout : int
        Longest a cell may run [s].
    on_done : callable, optional
        Called with each :class:`Outcome` as its notebook finishes (in the worker thread).
    log_dir : path, optional
        Where the kernels' output goes (``<notebook>.kernel.log``); a temporary folder if not
        given.
    forked : bool
        Fork the kernels from a kernel parent that has imported the libraries once, where
        that is available (:mod:`.kernels`); False: start each the usual way, importing all.

    Returns
    -------
    list of Outcome
        In the order of ``paths``.

    Raises
    ------
    Interrupted
        On SIGINT or SIGTERM (under :func:`handle_signals`), after every kernel was killed.
    """
    paths = [Path(p) for p in paths]
    jobs = default_jobs() if jobs is None else jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs: expected a whole number >= 1, got {jobs!r}")
    with contextlib.ExitStack() as stack:
        if log_dir is None:
            log_dir = stack.enter_context(tempfile.TemporaryDirectory(prefix="nutrunner-logs-"))
        parent = stack.enter_context(kernel_parent_for(paths)) if forked and paths else None
        run = _Run(paths, jobs, timeout, log_dir, on_done or (lambda outcome: None), parent)
        worker = threading.Thread(target=run._thread, name="notebooks", daemon=True)
        _stop_hooks.append(run.stop)
        try:
            worker.start()
            while worker.is_alive():
                worker.join(0.1)
                if _received:
                    break
            if _received:
                run.stop()
                worker.join(SHUTDOWN_GRACE)
                run.kill_kernels()
                worker.join(SHUTDOWN_GRACE)
                raise Interrupted(_received[0])
        finally:
            _stop_hooks.remove(run.stop)
            run.kill_kernels()
        if run.error is not None:
            raise run.error
    return [run.outcomes[p] for p in paths]


def refresh(paths, jobs: int | None = None, stream=sys.stderr) -> int:
    """Re-execute notebooks in place, so their committed outputs match the library.

    Each notebook is written (atomically) as soon as it has run; one that fails — a failing
    cell, a kernel that dies — is named with the reason and left unchanged, and the others
    are still refreshed. Returns 1 if any failed.
    """
    paths = [Path(p) for p in paths] or task_notebooks()
    missing = [p for p in paths if not p.is_file()]
    for p in missing:
        print(f"{p}: no such notebook", file=stream)
    todo = [p for p in paths if p.is_file()]
    failed = [(p, "no such notebook") for p in missing]
    lock = threading.Lock()

    def done(outcome: Outcome) -> None:
        with lock:
            if outcome.ok:
                write_atomic(outcome.path, notebook_text(outcome.notebook))
                print(f"refreshed {outcome.path} ({outcome.seconds:.1f} s)", file=stream,
                      flush=True)
            else:
                failed.append((outcome.path, outcome.error))
                print(f"FAILED {outcome.path}: {outcome.error}", file=stream, flush=True)

    print(f"executing {len(todo)} notebook(s), {jobs or default_jobs()} at a time ...",
          file=stream, flush=True)
    # the notebooks compute each part of the key results once (studies.share)
    with handle_signals(), tempfile.TemporaryDirectory(prefix="nutrunner-share-") as tmp, \
            shared(Path(tmp) / "parts"):
        execute_all(todo, jobs, on_done=done)
    if failed:
        print(f"{len(failed)} notebook(s) failed: "
              + "; ".join(f"{p.name} ({why})" for p, why in failed), file=stream)
    return 1 if failed else 0
