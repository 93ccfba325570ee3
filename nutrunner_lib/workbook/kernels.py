"""Fresh kernels that do not each import the libraries again: forked from a kernel parent.

Starting a kernel and importing what a notebook imports (numpy, scipy, sympy, python-control,
matplotlib, pint, the library) takes about 3 s of one core; for the workbook's 16 notebooks that
is most of what the report costs. A *kernel parent* imports those modules once and then forks
one kernel per notebook (Linux only: ``fork`` after these imports is safe there). Each kernel is
still a fresh one: a new process that has run no cell, whose modules are as importing left them,
in the notebook's folder and with the environment its manager gave it. Only what importing
does is shared, and it is done before any notebook runs.

What the parent must not import is what looks for a running kernel when imported (ipywidgets
registers its comm target then, matplotlib's inline backend hooks into the shell): those the
kernel imports itself, as a fresh kernel would. The kernel's manager talks to a small stand-in
process (:mod:`._forked_kernel`) that passes signals on and ends with the kernel.

Use :func:`kernel_parent` around the runs (or :func:`kept_parent`, which this process keeps for
its later runs); :func:`manager_class` gives nbclient the manager that starts kernels from it.
"""
from __future__ import annotations

import atexit
import contextlib
import functools
import importlib
import importlib.util
import itertools
import json
import os
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["PRELOAD", "KernelParent", "available", "forkable", "forked_command", "kernel_parent",
           "manager_class"]

#: Modules the kernel parent imports before it forks: all that the notebooks load and that
#: behave the same imported before the kernel exists (not ipywidgets, matplotlib_inline or
#: the library's widgets, which look for a running kernel when imported).
PRELOAD = (
    "numpy", "scipy.integrate", "scipy.linalg", "scipy.optimize", "scipy.signal", "sympy",
    "control", "matplotlib", "matplotlib.pyplot", "pint",
    "ipykernel.kernelapp", "ipykernel.ipkernel",
    "nutrunner_lib", "nutrunner_lib.params", "nutrunner_lib.models", "nutrunner_lib.sim",
    "nutrunner_lib.controllers", "nutrunner_lib.studies", "nutrunner_lib.display.tables",
    "nutrunner_lib.display.plotting", "nutrunner_lib.display.maths",
    "nutrunner_lib.display.checks", "nutrunner_lib.display.answers",
    "nutrunner_lib.display.diagrams",
)
#: What a kernel imports as it starts (its debugger, as its kernel object is made; its history,
#: ...): 0.15-0.25 s of each kernel's start, which the parent does once.
KERNEL_START = ("ipykernel.debugger", "sqlite3", "psutil", "pdb", "cProfile", "faulthandler",
                "pstats")
#: The backend a kernel gives matplotlib (ipykernel sets it unless one is set): matplotlib
#: reads it when imported, so the parent sets it first.
INLINE_BACKEND = "module://matplotlib_inline.backend_inline"
#: Switches kernel parents off ("0"), e.g. to compare with kernels started the usual way.
ENV = "NUTRUNNER_FORKED_KERNELS"
LAUNCHER = Path(__file__).with_name("_forked_kernel.py")


def available() -> bool:
    """True where kernels are forked: Linux, unless ``NUTRUNNER_FORKED_KERNELS=0``."""
    return sys.platform.startswith("linux") and os.environ.get(ENV, "1") not in ("", "0")


# --- the kernel parent (a process of its own) ----------------------------------------------

#: Environment variables read when a process starts or a module is imported (the interpreter's
#: PYTHON*, locale and time zone, the BLAS and OpenMP thread counts, matplotlib's, sympy's,
#: IPython's and Jupyter's folders, the library's own, the debugger's): a kernel whose manager
#: gives it other values than the parent started with is started the usual way. The others (a
#: terminal's COLUMNS, ...) are the kernel's as its manager gives them.
AT_START = ("PYTHON", "LC_", "LANG", "TZ", "OMP_", "OPENBLAS_", "MKL_", "NUMEXPR_", "VECLIB_",
            "NPY_", "NUMPY_", "SCIPY_", "MPL", "SYMPY", "IPYTHON", "JUPYTER", "XDG_", "HOME",
            "TMPDIR", "NUTRUNNER_", "PYDEVD", "DEBUGPY")
#: Of those, the ones that name files or folders the imports read: a relative value (or an
#: empty entry of PYTHONPATH) is resolved against the folder the parent imported in.
PATH_VARIABLES = ("PYTHONPATH", "PYTHONSTARTUP", "MATPLOTLIBRC", "MPLCONFIGDIR", "IPYTHONDIR",
                  "JUPYTER_CONFIG_DIR", "JUPYTER_DATA_DIR", "JUPYTER_PATH", "XDG_CONFIG_HOME",
                  "XDG_CACHE_HOME", "HOME", "TMPDIR", "NUTRUNNER_CACHE")
#: How long the parent waits for a stand-in's request [s].
REQUEST_TIMEOUT = 5.0


def _recv_exactly(conn: socket.socket, n: int, data: bytes = b"") -> bytes:
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        if not chunk:
            raise ConnectionError("the stand-in closed before its request was read")
        data += chunk
    return data


def _differs(env: dict, start_env: dict) -> list[str]:
    """The :data:`AT_START` variables whose values differ from the parent's at its start."""
    keys = set(env) | set(start_env)
    return sorted(k for k in keys if k.startswith(AT_START) and env.get(k) != start_env.get(k))


def _reads_folder(folder, env) -> bool:
    """Whether importing the preloaded modules in ``folder`` reads something of that folder.

    A ``matplotlibrc`` there (matplotlib's first place to look), or a relative path in one of
    :data:`PATH_VARIABLES` (resolved against it). Nothing else the parent imports takes
    anything from the folder it is imported in.
    """
    if os.path.isfile(os.path.join(folder, "matplotlibrc")):
        return True
    for name in PATH_VARIABLES:
        value = env.get(name)
        if value and any(not os.path.isabs(part) for part in value.split(os.pathsep)):
            return True
    return False


def _serves(folder: str, parent_folder: str, env: dict) -> bool:
    """Whether a kernel in ``folder`` can be forked from a parent that imported in its own.

    The same folder; or two folders that the imports read nothing of (:func:`_reads_folder`).
    """
    return folder == parent_folder or not (_reads_folder(folder, env)
                                           or _reads_folder(parent_folder, env))


def _die_with_parent(parent: int) -> None:
    """Linux: the kernel is killed when the kernel parent ends (so with the run)."""
    import ctypes

    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    if os.getppid() != parent:                   # the parent ended before that took hold
        os._exit(1)


def _env_changes(before: dict) -> dict:
    """What importing did to the environment since ``before``: name -> value (None: removed)."""
    changed = {k: v for k, v in os.environ.items() if before.get(k) != v}
    return changed | {k: None for k in before if k not in os.environ}


def _next_thread_number(reset_to: int | None = None) -> int:
    """The number the next unnamed thread would get ("Thread-N"); ``reset_to``: set it first."""
    counter = getattr(threading, "_counter", None)
    if counter is None:                          # not CPython's threading: not kept
        return 0
    n = counter() if reset_to is None else reset_to
    threading._counter = itertools.count(n).__next__
    return n


def _draw_once() -> None:
    """Draw one small figure off-screen, not through pyplot (no figure of pyplot's is made).

    A process's first figure loads the fonts and builds the mathematics parser (0.1 s more
    than its later ones); these are caches, which no output depends on.
    """
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3, 2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot([0, 1], [1, 0], label=r"$\omega_1$ in rad/s")
    ax.set(xlabel="time t [s]", ylabel="torque [N·m]", title="T")
    ax.legend()
    FigureCanvasAgg(fig).print_png(io.BytesIO())


def _kernel(request: dict, fds, inherited, imported: dict, thread_names: int) -> None:
    """In the forked child: become the kernel the request asks for; never return.

    ``imported`` is what the parent's imports did to the environment (:func:`_env_changes`);
    ``thread_names`` how many numbers of unnamed threads its imports of :data:`KERNEL_START`
    took. Both as those imports would have done them in a kernel started the usual way.
    """
    code = 1
    try:
        parent = os.getppid()
        signal.set_wakeup_fd(-1)                 # before its pipe closes
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        for fd in inherited:                     # the parent's sockets and pipes
            with contextlib.suppress(OSError):
                os.close(fd)
        os.setsid()                              # its own group: killed with its children
        _die_with_parent(parent)
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        for key, value in imported.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value              # with MPLBACKEND, set before them
        # as ``python -m ipykernel_launcher`` in the notebook's folder would have them
        sys.argv = [importlib.util.find_spec("ipykernel_launcher").origin, *request["argv"]]
        if "numpy.random" in sys.modules:        # their own seeds, as a fresh import would
            sys.modules["numpy.random"].seed()   # draw (the random module reseeds on fork)
        if "sympy.core.random" in sys.modules:
            sys.modules["sympy.core.random"].rng.seed()
        from ipykernel import kernelapp

        # ipykernel reads JPY_PARENT_PID when imported, as the parent did: given here
        handle = int(request["env"].get("JPY_PARENT_PID") or 0)
        app = kernelapp.IPKernelApp.instance(parent_handle=handle)   # as launch_new_instance
        init_kernel = app.init_kernel

        def init_kernel_after_its_imports():
            for _ in range(thread_names):        # as importing its debugger there would
                threading._counter()
            init_kernel()

        app.init_kernel = init_kernel_after_its_imports
        app.initialize(request["argv"])
        app.start()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:                        # noqa: BLE001 - said on the kernel's stderr
        import traceback
        traceback.print_exc()
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


class _Parent:
    """The kernel parent's state: its sockets, and each forked kernel's stand-in."""

    def __init__(self, fd: int):
        self.listener = socket.socket(fileno=fd)   # bound and listening: requests wait
        self.start_env = dict(os.environ)
        self.imported: dict[str, str | None] = {}   # what the imports did to the environment
        self.thread_names = 0                    # thread numbers KERNEL_START's imports took
        self.cwd = os.getcwd()
        self.kernels: dict[int, socket.socket | None] = {}   # pid -> its stand-in's connection
        self.wake_r, self.wake_w = os.pipe()
        os.set_blocking(self.wake_w, False)
        signal.signal(signal.SIGCHLD, lambda *_: None)
        signal.set_wakeup_fd(self.wake_w)

    def inherited(self) -> list[int]:
        conns = [c.fileno() for c in self.kernels.values() if c is not None]
        return [self.listener.fileno(), self.wake_r, self.wake_w, *conns]

    def reap(self) -> None:
        """Tell each ended kernel's stand-in how it ended (its exit status), and close."""
        while True:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            conn = self.kernels.pop(pid, None)
            if conn is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(f"exit {os.waitstatus_to_exitcode(status)}\n".encode())
                conn.close()

    def kill(self, pid: int) -> None:
        """Kill a kernel and its process group.

        The group is its own once it has called setsid; until then the kernel alone is killed
        (a pid not yet reaped is never another process's).
        """
        for kill in (os.killpg, os.kill):
            with contextlib.suppress(OSError):
                kill(pid, signal.SIGKILL)

    def stand_in_gone(self, pid: int) -> None:
        """Its stand-in ended (killed, as at a shutdown): kill the kernel and its children."""
        conn = self.kernels[pid]
        self.kernels[pid] = None
        conn.close()
        self.kill(pid)

    def accept(self) -> None:
        """Read one stand-in's request; fork its kernel, or tell it to start the usual way.

        Whatever goes wrong with one request is said on the parent's log and ends neither the
        parent nor the other kernels.
        """
        conn, fds, pid = None, [], None
        try:
            conn, _ = self.listener.accept()
            conn.settimeout(REQUEST_TIMEOUT)
            head, fds, _, _ = socket.recv_fds(conn, 65536, 3)
            size = struct.unpack("!I", _recv_exactly(conn, 4, head[:4]))[0]
            request = json.loads(_recv_exactly(conn, 4 + size, head)[4:])
            differs = _differs(request["env"], self.start_env)
            if not _serves(request["cwd"], self.cwd, request["env"]) or differs or \
                    len(fds) != 3:
                print(f"kernel parent: a usual kernel for {request['cwd']} (the imports read "
                      f"that folder or {self.cwd}, or it differs in {differs})",
                      file=sys.stderr, flush=True)
                conn.sendall(b"usual\n")
                return
            pid = os.fork()
            if pid == 0:
                _kernel(request, fds, [*self.inherited(), conn.fileno()], self.imported,
                        self.thread_names)
            self.kernels[pid] = None             # reaped whatever happens next
            conn.settimeout(None)
            conn.sendall(f"pid {pid}\n".encode())
            self.kernels[pid], conn = conn, None
        except Exception as exc:                 # noqa: BLE001 - one request, not the parent
            print(f"kernel parent: a request failed: {exc!r}", file=sys.stderr, flush=True)
            if pid:                              # its stand-in is gone: so is the kernel
                self.kill(pid)
        finally:
            for fd in fds:
                with contextlib.suppress(OSError):
                    os.close(fd)
            if conn is not None:
                conn.close()

    def serve(self) -> None:
        while True:
            conns = {c: pid for pid, c in self.kernels.items() if c is not None}
            readable, _, _ = select.select([self.listener, sys.stdin, self.wake_r, *conns],
                                           [], [])
            if sys.stdin in readable and not sys.stdin.buffer.read1(64):
                for pid in self.kernels:         # the run is over (or its process died):
                    self.kill(pid)               # no kernel, nor a child of one, outlives it
                os._exit(0)
            if self.wake_r in readable:
                with contextlib.suppress(BlockingIOError):
                    os.read(self.wake_r, 512)
            self.reap()
            for conn, pid in conns.items():
                if conn in readable and self.kernels.get(pid) is conn:
                    with contextlib.suppress(OSError):
                        if conn.recv(64):
                            continue
                    self.stand_in_gone(pid)
            if self.listener in readable:
                self.accept()


def _serve(fd: int) -> None:
    """The kernel parent: import, then fork a kernel per request until its stdin closes.

    It then ends at once: tearing its modules down would only cost time (about 0.7 s); the
    kernels it forked end with it.
    """
    from . import _iri

    _iri.withdraw()                              # the kernels' modules as a usual kernel's
    state = _Parent(fd)                          # the environment as the run gave it
    os.environ.setdefault("MPLBACKEND", INLINE_BACKEND)
    first = _next_thread_number()

    def preload(names):
        for name in names:
            with contextlib.suppress(Exception):     # a kernel imports what is missing itself
                importlib.import_module(name)

    preload(PRELOAD)
    start = _next_thread_number()
    preload(KERNEL_START)
    state.thread_names = _next_thread_number() - start
    with contextlib.suppress(Exception):
        _draw_once()
    state.imported = _env_changes(state.start_env)
    _next_thread_number(reset_to=first)          # a kernel numbers its threads from the start
    state.serve()


# --- in the run ---------------------------------------------------------------------------

@dataclass(frozen=True)
class KernelParent:
    """A running kernel parent: the socket it listens on, and its process."""

    path: str
    process: subprocess.Popen

    def alive(self) -> bool:
        """True while it forks kernels (its process runs)."""
        return self.process.poll() is None


def _start_parent(path: str, log: Path | None, cwd: Path | None) -> subprocess.Popen:
    """Start the kernel parent on a socket at ``path`` that listens before it has started."""
    with contextlib.ExitStack() as stack:
        listener = stack.enter_context(socket.socket(socket.AF_UNIX, socket.SOCK_STREAM))
        listener.bind(path)
        listener.listen(64)
        out = stack.enter_context(open(log, "ab")) if log else subprocess.DEVNULL
        # as ipykernel_launcher: no folder of the caller's on the path before importing
        code = (f"import sys; del sys.path[0]; from {__name__} import _serve; "
                f"_serve({listener.fileno()})")
        return subprocess.Popen(
            [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=out, stderr=out,
            pass_fds=[listener.fileno()], cwd=cwd,
            start_new_session=True)          # Ctrl-C is the run's to handle, not the parent's


@contextlib.contextmanager
def kernel_parent(log: Path | None = None, cwd: Path | None = None):
    """A :class:`KernelParent` for the runs inside (None where not :func:`available`).

    It forks kernels for notebooks in ``cwd`` (default: this process's folder), where a
    usual kernel would import matplotlib (which reads a ``matplotlibrc`` there); a kernel for
    another folder, or with another environment, is started the usual way. The parent starts
    importing at once; a kernel asked for meanwhile waits only for the rest of the imports (the
    socket listens from the start). The parent, and any kernel it forked, end with the block.
    """
    if not available():
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="nutrunner-kernels-") as tmp:
        path = str(Path(tmp) / "parent.sock")
        try:
            proc = _start_parent(path, log, cwd)
        except OSError:             # no socket here (a path too long, ...): the usual kernels
            proc = None
        if proc is None:
            yield None
            return
        try:
            yield KernelParent(path, proc)
        finally:
            _end_parent(proc)


def _end_parent(proc: subprocess.Popen) -> None:
    """End a kernel parent (it kills what is left of its kernels); one still importing is killed."""
    with contextlib.suppress(OSError):
        proc.stdin.close()
    try:
        proc.wait(timeout=0.5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class _Kept:
    """The kernel parent this process keeps for its later runs (:func:`kept_parent`).

    Its folder (socket and log) is made with ``mkdtemp`` and removed by :func:`_drop_kept`
    only, in the process that made it: a child forked from this process forgets the parent
    (:func:`_forget_in_child`) and can neither end it nor remove its socket.
    """

    lock = threading.Lock()
    key: tuple | None = None
    parent: KernelParent | None = None
    home: str | None = None
    users = 0                       # runs using it now: it is not replaced under them


_LIBRARY = Path(__file__).resolve().parents[1]


def _kept_key(cwd: Path) -> tuple:
    """What a kept parent must share with a run to serve it.

    This process; the start-time environment (:data:`AT_START`: a kernel whose differs is
    started the usual way); the library's sources as the parent imported them (an edited file
    needs a parent that imports it); and, where the imports read the folder
    (:func:`_reads_folder`), the folder and its ``matplotlibrc`` as it is now.
    """
    env = tuple(sorted((k, v) for k, v in os.environ.items() if k.startswith(AT_START)))
    sources = []
    for f in _LIBRARY.rglob("*.py"):
        with contextlib.suppress(OSError):     # an editor's lock file, a file just removed
            st = f.stat()
            sources.append((str(f), st.st_mtime_ns, st.st_size))
    folder = None
    if _reads_folder(cwd, os.environ):
        rc = None
        with contextlib.suppress(OSError):
            st = os.stat(os.path.join(cwd, "matplotlibrc"))
            rc = (st.st_mtime_ns, st.st_size)
        folder = (str(cwd), rc)
    return os.getpid(), env, hash(tuple(sorted(sources))), folder


def _drop_kept() -> None:
    """End the kept parent (and what is left of its kernels) and remove its folder."""
    if _Kept.parent is not None:
        _end_parent(_Kept.parent.process)
        shutil.rmtree(_Kept.home, ignore_errors=True)
    _Kept.key = _Kept.parent = _Kept.home = None


def _release_kept() -> None:
    """:func:`_drop_kept` under the lock; called at the process's exit."""
    with _Kept.lock:
        _drop_kept()


def _forget_in_child() -> None:
    """In a child forked from this process: the kept parent is not the child's."""
    _Kept.lock = threading.Lock()            # a thread of the parent may have held it
    _Kept.key = _Kept.parent = _Kept.home = None
    _Kept.users = 0


atexit.register(_release_kept)
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_in_child)


def _start_kept(cwd: Path, key: tuple) -> None:
    """Start the parent to keep for ``key`` (under the lock); none where no socket is made."""
    home = tempfile.mkdtemp(prefix="nutrunner-kept-")
    path = os.path.join(home, "parent.sock")
    try:
        proc = _start_parent(path, Path(home) / "kernel-parent.log",
                             cwd if key[3] else Path(home))
    except OSError:             # no socket here (a path too long, ...): the usual kernels
        shutil.rmtree(home, ignore_errors=True)
        return
    _Kept.key, _Kept.parent, _Kept.home = key, KernelParent(path, proc), home


@contextlib.contextmanager
def kept_parent(cwd: Path | None = None):
    """A kernel parent for the runs inside, which this process keeps for its later runs.

    As :func:`kernel_parent`, except that the parent does not end with the block: a later run
    of this process with the same :func:`_kept_key` forks its kernels from it too. Starting a
    parent costs about 3 s of one core, more than a small notebook's whole run, and a process
    that runs notebooks again and again (a test session) would pay it each time. One parent is
    kept; it ends with the process, or when a run needs another and none uses it (a run that
    needs another meanwhile gets one of its own, ended with its block). The kernels end with
    their run (:func:`.notebooks.execute_all` kills them), as before. It serves every folder
    the imports read nothing of (:func:`_serves`), so it runs in a folder of its own, unless
    the run's folder is one they read. Not seen by a kept parent: an edit of the user's own
    matplotlib settings, or a package upgraded, while the process runs (a new process sees
    them).
    """
    if not available():
        yield None
        return
    cwd = Path(cwd or os.getcwd()).resolve()
    key = _kept_key(cwd)
    kept = None
    try:
        with _Kept.lock:
            if _Kept.users == 0 and (_Kept.key != key or not _Kept.parent.alive()):
                _drop_kept()                 # another run's, or ended: replaced
                _start_kept(cwd, key)
            if _Kept.key == key and _Kept.parent.alive():
                kept = _Kept.parent
                _Kept.users += 1
        if kept is None:             # another run uses the kept one: a parent of its own
            with kernel_parent(cwd=cwd) as parent:
                yield parent
            return
        yield kept
    finally:
        if kept is not None:
            with _Kept.lock:
                _Kept.users -= 1


def forkable(cmd: list[str], spec_env: dict | None) -> bool:
    """Whether a kernel command is this interpreter's ipykernel, with no environment of its own.

    The path as written: another virtual environment's python may resolve to the same file.
    """
    return (len(cmd) >= 3 and cmd[0] == sys.executable
            and cmd[1:3] == ["-m", "ipykernel_launcher"] and not spec_env)


#: Where the kernel's manager waits for the kernel to end after killing it [s]; jupyter_client
#: looks every 0.1 s, which the notebook's slot waits through.
END_POLL = 0.005
#: How long a kernel's IOPub may take to bring the status of a kernel_info request after the
#: reply [s] before another is sent (as jupyter_client waits for a message there).
IOPUB_WAIT = 0.2


@functools.cache
def _quick_classes():
    """The kernel client and manager that wait for a kernel no longer than it takes."""
    from queue import Empty

    from jupyter_client.asynchronous import AsyncKernelClient
    from jupyter_client.manager import AsyncKernelManager
    from traitlets import default

    class ReadyKernelClient(AsyncKernelClient):
        """A client whose wait for a new kernel ends when the kernel is ready.

        jupyter_client's wait asks for the kernel's info until it replies and IOPub brings a
        message, then reads IOPub until 0.2 s pass with none: every notebook waits 0.2 s for
        nothing. This one ends, once the kernel has replied, at its status "idle" for one of
        the info requests sent, the last message a request makes (which also shows IOPub
        connected; where none comes, a request is sent again, as there).
        """

        async def wait_for_ready(self, timeout: float | None = None) -> None:
            deadline = time.monotonic() + (float("inf") if timeout is None else timeout)
            asked, idle, reply = set(), set(), None   # requests sent; their "idle" seen
            while True:
                asked.add(self.kernel_info())
                with contextlib.suppress(Empty):
                    msg = await self.get_shell_msg(timeout=1)
                    if msg["msg_type"] == "kernel_info_reply":
                        reply = msg
                if reply is not None and await self._idle_for(asked, idle):
                    self._handle_kernel_info_reply(reply)
                    return
                if not await self.is_alive():
                    raise RuntimeError("Kernel died before replying to kernel_info")
                if time.monotonic() > deadline:
                    raise RuntimeError(f"Kernel didn't respond in {timeout:.0f} seconds")

        async def _idle_for(self, asked: set, idle: set) -> bool:
            """True once IOPub has brought the status "idle" of a request in ``asked``.

            A request the kernel handled before IOPub was connected has its status lost: when
            IOPub says it is connected (ipykernel's "iopub_welcome"), one more is asked, whose
            status comes. ``idle`` collects the requests whose "idle" came.
            """
            end = time.monotonic() + IOPUB_WAIT
            while not asked & idle:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                try:
                    msg = await self.get_iopub_msg(timeout=left)
                except Empty:
                    return False
                if msg["msg_type"] == "iopub_welcome":
                    asked.add(self.kernel_info())
                elif msg["msg_type"] == "status" and \
                        msg["content"].get("execution_state") == "idle":
                    idle.add(msg["parent_header"].get("msg_id"))
            return True

    class QuickKernelManager(AsyncKernelManager):
        """A manager with :class:`ReadyKernelClient` that sees its killed kernel end at once."""

        @default("client_factory")
        def _client_factory_default(self):
            return ReadyKernelClient

        async def _async_wait(self, pollinterval: float = 0.1) -> None:
            # jupyter_client's wait for the killed kernel to end, looking more often
            await super()._async_wait(pollinterval=min(pollinterval, END_POLL))

    return ReadyKernelClient, QuickKernelManager


def manager_class(parent: KernelParent | None = None):
    """The kernel manager class (for nbclient) whose kernels are forked from ``parent``.

    Without ``parent``: one that starts them the usual way. Both wait for a kernel no longer
    than it takes (:func:`_quick_classes`). A kernel other than this interpreter's ipykernel, or
    one asked for when the parent is no longer running, is started the usual way (the stand-in
    also starts it so when the parent declines or cannot be reached).
    """
    quick = _quick_classes()[1]
    if parent is None:
        return quick

    class ForkedKernelManager(quick):
        """Starts its kernel as a fork of the kernel parent (through the stand-in)."""

        def format_kernel_cmd(self, extra_arguments=None):
            cmd = super().format_kernel_cmd(extra_arguments)
            if not forkable(cmd, self.kernel_spec.env):
                return cmd
            return forked_command(cmd, parent)

    return ForkedKernelManager


def forked_command(cmd: list[str], parent: KernelParent | None) -> list[str]:
    """The command that starts the :func:`forkable` kernel ``cmd`` as a fork of ``parent``.

    The stand-in (:mod:`._forked_kernel`) with ``cmd``'s arguments; ``cmd`` itself where there
    is no parent running (the kernel is then started the usual way).
    """
    if parent is None or not parent.alive():
        return cmd
    return [sys.executable, "-I", "-S", str(LAUNCHER), parent.path, *cmd[3:]]
