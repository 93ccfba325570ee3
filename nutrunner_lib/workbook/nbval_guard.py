"""A pytest plugin for the notebooks under nbval: a kernel that dies fails at once, saying so.

nbval waits for a cell's reply for its whole cell timeout (``--nbval-cell-timeout``; 2000 s
by default) even when the kernel is gone, and then reports a timeout. With this plugin
(``-p nutrunner_lib.workbook.nbval_guard``, set in ``pyproject.toml``) the wait is cut into
slices of :data:`POLL` seconds and the kernel's process is checked between them: a dead
kernel fails its cell within seconds with "the kernel died". A kernel that is alive but stuck
still fails at the cell timeout (``pyproject.toml`` sets it to minutes).

Each notebook's kernel is forked from this process's kept kernel parent
(:func:`.kernels.kept_parent`), as the report's are: still a fresh kernel per notebook, one
that has run no cell, but without importing numpy, scipy, sympy, python-control and the
library again (about 2 s of one core per notebook). ``NUTRUNNER_FORKED_KERNELS=0`` starts
them the usual way; where kernels cannot be forked (not Linux), they are started so anyway.

It also leaves the answers' and checks' machine-readable records (:data:`RECORDS`) out of
nbval's comparison. Each such output carries its text twice, as ``text/plain`` and
``text/html``, which nbval still compares; the record adds the raw SI values to ten digits,
and those digits differ between machines (another BLAS kernel, another rounding of an ODE
step) where the printed four do not. ``tests/test_answers.py`` checks the raw values against
the key results instead.
"""
from __future__ import annotations

import contextlib
import functools
import time
from queue import Empty

from ..display import answers, checks
from . import kernels

__all__ = ["KernelDied", "POLL", "RECORDS", "pytest_configure", "pytest_collection_modifyitems"]

#: Seconds between two checks that the kernel still lives.
POLL = 1.0

#: The mimetypes nbval does not compare: the answers' and checks' records.
RECORDS = (answers.MIME, checks.MIME)


class KernelDied(RuntimeError):
    """The notebook's kernel process ended while a cell was running."""


def _exit_status(kernel) -> str:
    try:
        code = kernel.km.provisioner.process.returncode
    except AttributeError:
        return ""
    if code is None:
        return ""
    return f" (killed by signal {-code})" if code < 0 else f" (exit code {code})"


def _guarded(original):
    def get_message(self, stream, timeout=None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = POLL if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                return original(self, stream, timeout=min(POLL, left))
            except Empty:
                if not self.is_alive():
                    raise KernelDied(f"the kernel died{_exit_status(self)} while this cell "
                                     f"ran; the notebook's later cells cannot run") from None
                if deadline is not None and time.monotonic() >= deadline:
                    raise

    get_message.nutrunner_guard = True
    return get_message


@functools.cache
def _forked_manager():
    """The kernel manager class for nbval: its kernels are forked from the kept kernel parent.

    The parent is asked for when a kernel starts (:func:`.kernels.kept_parent` for the
    notebook's folder) and held until that kernel is shut down, so that no other run of this
    process replaces it meanwhile. A kernel the parent cannot serve (another environment,
    another kernel than this interpreter's) is started the usual way, as
    :func:`.kernels.manager_class`'s are.
    """
    from jupyter_client.manager import KernelManager

    class ForkedKernelManager(KernelManager):
        _nutrunner_cwd = None
        _nutrunner_hold = None

        def start_kernel(self, **kw):
            self._nutrunner_cwd = kw.get("cwd")
            return super().start_kernel(**kw)

        def format_kernel_cmd(self, extra_arguments=None):
            cmd = super().format_kernel_cmd(extra_arguments)
            if not kernels.forkable(cmd, self.kernel_spec.env):
                return cmd
            self._release()                          # a restart asks again
            self._nutrunner_hold = contextlib.ExitStack()
            parent = self._nutrunner_hold.enter_context(
                kernels.kept_parent(cwd=self._nutrunner_cwd))
            return kernels.forked_command(cmd, parent)

        async def _async_cleanup_resources(self, restart: bool = False) -> None:
            await super()._async_cleanup_resources(restart)
            if not restart:
                self._release()

        def _release(self) -> None:
            hold, self._nutrunner_hold = self._nutrunner_hold, None
            if hold is not None:
                hold.close()

    return ForkedKernelManager


def pytest_configure(config) -> None:
    """Wrap nbval's message wait so that it notices a dead kernel; fork its kernels."""
    try:
        import nbval.kernel as nbval_kernel
        from nbval.kernel import RunningKernel
    except ImportError:          # nbval not installed: nothing to guard
        return
    if not getattr(RunningKernel.get_message, "nutrunner_guard", False):
        RunningKernel.get_message = _guarded(RunningKernel.get_message)
    if kernels.available():
        nbval_kernel.KernelManager = _forked_manager()


def pytest_collection_modifyitems(items) -> None:
    """Leave the records (:data:`RECORDS`) out of every notebook's comparison."""
    for notebook in {item.parent for item in items}:
        skip = getattr(notebook, "skip_compare", None)
        if isinstance(skip, tuple) and not set(RECORDS) <= set(skip):
            notebook.skip_compare = skip + RECORDS
