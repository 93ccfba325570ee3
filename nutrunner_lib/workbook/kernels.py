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
import threading
from dataclasses import dataclass
from pathlib import Path

__all__ = ["PRELOAD", "KernelParent", "available", "kernel_parent", "manager_class"]

#: Modules the kernel parent imports before it forks: all that the notebooks load and that
#: behave the same imported before the kernel exists.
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
#: What a fresh kernel imports itself: importing it looks for a running kernel.
NOT_PRELOADED = ("ipywidgets", "matplotlib_inline", "nutrunner_lib.display.widgets")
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

def _recv_exactly(conn: socket.socket, n: int, data: bytes = b"") -> bytes:
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        if not chunk:
            raise ConnectionError("the stand-in closed before its request was read")
        data += chunk
    return data


def _kernel(conn: socket.socket, listener: socket.socket, request: dict, fds) -> None:
    """In the forked child: become the kernel the request asks for; never return."""
    code = 1
    try:
        listener.close()
        os.setsid()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        os.environ.setdefault("MPLBACKEND", INLINE_BACKEND)

        parent = os.getppid()

        def watch():        # the stand-in gone (even killed), or the kernel parent: end at once
            with contextlib.suppress(OSError):
                while os.getppid() == parent:
                    if select.select([conn], [], [], 1.0)[0] and not conn.recv(64):
                        break
            os._exit(1)

        threading.Thread(target=watch, name="stand-in watch", daemon=True).start()
        argv = list(request["argv"])
        if request["env"].get("JPY_PARENT_PID"):    # read at import by a fresh kernel
            argv.append(f"--IPKernelApp.parent_handle={request['env']['JPY_PARENT_PID']}")
        # as ``python -m ipykernel_launcher`` in the notebook's folder would have them
        sys.argv = [importlib.util.find_spec("ipykernel_launcher").origin, *argv]
        if "numpy.random" in sys.modules:       # its own seed, as a fresh import would draw
            sys.modules["numpy.random"].seed()  # (the random module reseeds itself on fork)
        from ipykernel import kernelapp
        kernelapp.launch_new_instance(argv=argv)
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:                       # noqa: BLE001 - said on the kernel's stderr
        import traceback
        traceback.print_exc()
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


def _serve(fd: int) -> None:
    """The kernel parent: import, then fork a kernel per request until its stdin closes.

    It then ends at once: tearing its modules down would only cost time (about 0.7 s).
    """
    listener = socket.socket(fileno=fd)         # bound and listening: requests wait for us
    if sys.path and sys.path[0] == "":          # as ipykernel_launcher: no folder of ours on
        del sys.path[0]                         # the path (the kernel adds its own, '')
    os.environ.setdefault("MPLBACKEND", INLINE_BACKEND)
    for name in PRELOAD:
        with contextlib.suppress(Exception):    # a kernel imports what is missing itself
            importlib.import_module(name)
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # the kernels are reaped by the system
    while True:
        readable, _, _ = select.select([listener, sys.stdin], [], [])
        if sys.stdin in readable and not sys.stdin.buffer.read1(64):
            os._exit(0)                         # the run is over (or its process died)
        if listener not in readable:
            continue
        conn, _ = listener.accept()
        try:
            head, fds, _, _ = socket.recv_fds(conn, 4096, 3)
            size = struct.unpack("!I", _recv_exactly(conn, 4, head[:4]))[0]
            request = json.loads(_recv_exactly(conn, 4 + size, head)[4:])
            pid = os.fork()
            if pid == 0:
                _kernel(conn, listener, request, fds)
            for fd in fds:
                os.close(fd)
            conn.sendall(f"{pid}\n".encode())
        except (OSError, ValueError, ConnectionError) as exc:
            print(f"kernel parent: a request failed: {exc}", file=sys.stderr, flush=True)
        finally:
            conn.close()


# --- in the run ---------------------------------------------------------------------------

@dataclass(frozen=True)
class KernelParent:
    """A running kernel parent: the socket it listens on, and its process."""

    path: str
    process: subprocess.Popen

    def alive(self) -> bool:
        """True while it forks kernels (its process runs)."""
        return self.process.poll() is None


def _start_parent(path: str, log: Path | None) -> subprocess.Popen:
    """Start the kernel parent on a socket at ``path`` that listens before it has started."""
    with contextlib.ExitStack() as stack:
        listener = stack.enter_context(socket.socket(socket.AF_UNIX, socket.SOCK_STREAM))
        listener.bind(path)
        listener.listen(64)
        out = stack.enter_context(open(log, "ab")) if log else subprocess.DEVNULL
        code = f"from {__name__} import _serve; _serve({listener.fileno()})"
        return subprocess.Popen(
            [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=out, stderr=out,
            pass_fds=[listener.fileno()],
            start_new_session=True)          # Ctrl-C is the run's to handle, not the parent's


@contextlib.contextmanager
def kernel_parent(log: Path | None = None):
    """A :class:`KernelParent` for the runs inside (None where not :func:`available`).

    The parent starts importing at once; a kernel asked for meanwhile waits only for the rest
    of the imports (the socket is listening from the start). The parent ends with the block
    (its stdin closes), or with this process.
    """
    if not available():
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="nutrunner-kernels-") as tmp:
        path = str(Path(tmp) / "parent.sock")
        try:
            proc = _start_parent(path, log)
        except OSError:             # no socket here (a path too long, ...): the usual kernels
            proc = None
        if proc is None:
            yield None
            return
        try:
            yield KernelParent(path, proc)
        finally:
            with contextlib.suppress(OSError):
                proc.stdin.close()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def manager_class(parent: KernelParent):
    """The kernel manager class (for nbclient) whose kernels are forked from ``parent``.

    A kernel other than this interpreter's ipykernel, or one asked for when the parent is no
    longer running, is started the usual way.
    """
    from jupyter_client.manager import AsyncKernelManager

    class ForkedKernelManager(AsyncKernelManager):
        """Starts its kernel as a fork of the kernel parent (through the stand-in)."""

        def format_kernel_cmd(self, extra_arguments=None):
            cmd = super().format_kernel_cmd(extra_arguments)
            if Path(cmd[0]).resolve() != Path(sys.executable).resolve() or \
                    cmd[1:3] != ["-m", "ipykernel_launcher"] or not parent.alive():
                return cmd
            return [sys.executable, "-I", "-S", str(LAUNCHER), parent.path, *cmd[3:]]

    return ForkedKernelManager
