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

Use :func:`kernel_parent` around the runs; :func:`manager_class` gives nbclient the manager that
starts kernels from it.
"""
from __future__ import annotations

import contextlib
import importlib
import importlib.util
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["PRELOAD", "KernelParent", "available", "forkable", "kernel_parent", "manager_class"]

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
#: IPython's and Jupyter's folders, the library's own): a kernel whose manager gives it other
#: values than the parent started with is started the usual way. The others (a terminal's
#: COLUMNS, ...) are the kernel's as its manager gives them.
AT_START = ("PYTHON", "LC_", "LANG", "TZ", "OMP_", "OPENBLAS_", "MKL_", "NUMEXPR_", "VECLIB_",
            "MPL", "SYMPY", "IPYTHON", "JUPYTER", "XDG_", "HOME", "TMPDIR", "NUTRUNNER_")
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


def _die_with_parent(parent: int) -> None:
    """Linux: the kernel is killed when the kernel parent ends (so with the run)."""
    import ctypes

    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    if os.getppid() != parent:                   # the parent ended before that took hold
        os._exit(1)


def _kernel(request: dict, fds, inherited) -> None:
    """In the forked child: become the kernel the request asks for; never return."""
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
        os.environ.setdefault("MPLBACKEND", INLINE_BACKEND)
        # as ``python -m ipykernel_launcher`` in the notebook's folder would have them
        sys.argv = [importlib.util.find_spec("ipykernel_launcher").origin, *request["argv"]]
        if "numpy.random" in sys.modules:        # their own seeds, as a fresh import would
            sys.modules["numpy.random"].seed()   # draw (the random module reseeds on fork)
        if "sympy.core.random" in sys.modules:
            sys.modules["sympy.core.random"].rng.seed()
        from ipykernel import kernelapp

        # ipykernel reads JPY_PARENT_PID when imported, as the parent did: given here
        handle = int(request["env"].get("JPY_PARENT_PID") or 0)
        kernelapp.launch_new_instance(argv=request["argv"], parent_handle=handle)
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
            if request["cwd"] != self.cwd or differs or len(fds) != 3:
                print(f"kernel parent: a usual kernel for {request['cwd']} (its folder is not "
                      f"{self.cwd}, or it differs in {differs})", file=sys.stderr, flush=True)
                conn.sendall(b"usual\n")
                return
            pid = os.fork()
            if pid == 0:
                _kernel(request, fds, [*self.inherited(), conn.fileno()])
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
    state = _Parent(fd)                          # the environment as the run gave it
    os.environ.setdefault("MPLBACKEND", INLINE_BACKEND)
    for name in PRELOAD:
        with contextlib.suppress(Exception):     # a kernel imports what is missing itself
            importlib.import_module(name)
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
        finally:                    # it kills what is left of its kernels, then ends; while
            with contextlib.suppress(OSError):      # still importing, it is killed
                proc.stdin.close()
            try:
                proc.wait(timeout=0.5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def forkable(cmd: list[str], spec_env: dict | None) -> bool:
    """Whether a kernel command is this interpreter's ipykernel, with no environment of its own.

    The path as written: another virtual environment's python may resolve to the same file.
    """
    return (len(cmd) >= 3 and cmd[0] == sys.executable
            and cmd[1:3] == ["-m", "ipykernel_launcher"] and not spec_env)


def manager_class(parent: KernelParent):
    """The kernel manager class (for nbclient) whose kernels are forked from ``parent``.

    A kernel other than this interpreter's ipykernel, or one asked for when the parent is no
    longer running, is started the usual way (the stand-in also starts it so when the parent
    declines or cannot be reached).
    """
    from jupyter_client.manager import AsyncKernelManager

    class ForkedKernelManager(AsyncKernelManager):
        """Starts its kernel as a fork of the kernel parent (through the stand-in)."""

        def format_kernel_cmd(self, extra_arguments=None):
            cmd = super().format_kernel_cmd(extra_arguments)
            if not forkable(cmd, self.kernel_spec.env) or not parent.alive():
                return cmd
            return [sys.executable, "-I", "-S", str(LAUNCHER), parent.path, *cmd[3:]]

    return ForkedKernelManager
