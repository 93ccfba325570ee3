"""Kernels forked from a kernel parent (nutrunner_lib.workbook.kernels) are fresh kernels.

Each check runs the same small notebook in a kernel started the usual way and in a forked one,
and compares what a notebook can see; and it checks the processes: an interrupt reaches the
forked kernel, the kernel ends with its stand-in, the parent with the run.
"""
import asyncio
import contextlib
import json
import os
import signal
import socket
import struct
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_notebook

from nutrunner_lib.workbook import kernels, notebooks

pytestmark = pytest.mark.skipif(not kernels.available(), reason="kernels are forked on Linux")

#: What a notebook sees of its kernel; the same for a forked kernel as for a usual one.
PROBE = [
    "import os, sys\nprint(os.getcwd())\nprint(os.environ.get('NUTRUNNER_PROBE'))\n"
    "print(os.environ.get('NUTRUNNER_LATE'))\n"
    "print(sys.path[0], '' in sys.path)\nprint(os.path.basename(sys.argv[0]), sys.argv[1:2])\n"
    "print(len(sys.argv))",
    "import matplotlib\nprint(matplotlib.get_backend())\nimport matplotlib.pyplot as plt\n"
    "plt.plot([0, 1], [1, 0])\nplt.show()",
    "import ipywidgets as W\nW.IntSlider(value=3)",
    "from ipykernel.kernelapp import IPKernelApp\n"
    "print(IPKernelApp.instance().parent_handle == int(os.environ['JPY_PARENT_PID']))\n"
    "print(type(get_ipython()).__name__)",
    "import threading\nprint(sorted(t.name for t in threading.enumerate()))\n"
    "print(threading.Thread().name)",            # as numbered as in a usual kernel
    "import numpy as np\nprint(np.arange(3) @ np.arange(3))",
    # what the kernel's own start did: the environment's names (the debugger sets one), hooks
    "print(sorted(os.environ))\nprint(os.environ.get('PYDEVD_USE_FRAME_EVAL'))\n"
    "print(sys.breakpointhook.__module__, sys.breakpointhook.__name__)\n"
    "print('rfc3987_syntax' in sys.modules)",    # no stand-in of the parent's (workbook._iri)
]
#: Not the same: how the kernel was started, and the seeds drawn at its start.
HOW = "print(open('/proc/self/cmdline', 'rb').read().split(b'\\0')[1:3])"
SEEDS = ("import random, numpy, sympy.core.random as sr\n"
         "print(random.random(), numpy.random.random(), sr.rng.random())")


def _notebook(path: Path, *cells) -> Path:
    nb = new_notebook(cells=[new_code_cell(c) for c in cells])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nbformat.write(nb, path)
    return path


def _seen(nb) -> list:
    """Each cell's outputs: their kind, text and data's types (an image's bytes aside)."""
    return [[(o.output_type, o.get("text"), sorted(o.get("data", {})),
              o.get("data", {}).get("text/plain")) for o in cell.outputs] for cell in nb.cells]


def _run(path, parent=None, **kw):
    nb = nbformat.read(path, as_version=4)
    client = notebooks.notebook_client(nb, path, parent=parent)
    for key, value in kw.items():
        setattr(client, key, value)
    client.execute()
    # as execute_all does: where the kernel flushed within a print is timing, not the kernel
    return notebooks.coalesce_streams(nb)


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs)


def test_a_forked_kernel_sees_what_a_fresh_kernel_sees(tmp_path, monkeypatch):
    folder, elsewhere, plain = tmp_path / "notebooks", tmp_path / "elsewhere", tmp_path / "plain"
    for f in (folder, elsewhere, plain):
        f.mkdir()
    (elsewhere / "matplotlibrc").write_text("axes.grid: True\n")   # matplotlib reads it there
    a, b, late = (_notebook(folder / f"{name}.ipynb", *PROBE, HOW, SEEDS)
                  for name in ("a", "b", "late"))
    other = _notebook(elsewhere / "other.ipynb", HOW)
    monkeypatch.setenv("NUTRUNNER_PROBE", "the run's environment")
    with kernels.kernel_parent(cwd=folder) as parent:
        assert parent is not None and parent.alive()
        forked = [_run(p, parent) for p in (a, b)]
        # another folder without a matplotlibrc (as the parent's): forked, and in that folder
        (moved,) = [_run(_notebook(plain / "moved.ipynb", PROBE[0], HOW), parent)]
        # a folder with a matplotlibrc, another environment: started the usual way
        monkeypatch.setenv("NUTRUNNER_LATE", "set after the parent started")
        late_nb, other_nb = _run(late, parent), _run(other, parent)
    assert parent.process.poll() is not None, "the parent ends with its block"
    monkeypatch.delenv("NUTRUNNER_LATE")
    (cold,) = notebooks.execute_all([a], 1, forked=False)
    assert cold.ok, cold.error
    cold = cold.notebook
    n = len(PROBE)
    assert _seen(forked[0])[:n] == _seen(cold)[:n] == _seen(forked[1])[:n]
    text = "".join(_text(cell) for cell in forked[0].cells[:n])
    assert str(folder) in text and "the run's environment" in text
    assert "module://matplotlib_inline.backend_inline" in text
    assert any("image/png" in o.get("data", {}) for o in forked[0].cells[1].outputs)
    assert "application/vnd.jupyter.widget-view+json" in forked[0].cells[2].outputs[0]["data"]
    assert _text(forked[0].cells[3]) == "True\nZMQInteractiveShell\n"
    # forked where asked, the usual way where the folder or the environment is another
    assert all("workbook.kernels" in _text(nb.cells[n]) for nb in forked)
    assert "ipykernel_launcher" in _text(cold.cells[n])
    assert "ipykernel_launcher" in _text(late_nb.cells[n])
    assert "set after the parent started" in _text(late_nb.cells[0])
    assert "ipykernel_launcher" in _text(other_nb.cells[0])
    assert "workbook.kernels" in _text(moved.cells[1]) and str(plain) in _text(moved.cells[0])
    # each kernel drew its own seeds, as fresh kernels do (random, numpy, sympy)
    seeds = [_text(nb.cells[n + 1]).split() for nb in forked]
    assert all(x != y for x, y in zip(*seeds, strict=True)), seeds


def test_an_interrupt_reaches_a_forked_kernel_and_its_children(tmp_path):
    path = _notebook(tmp_path / "slow.ipynb", "import os\nprint(os.system('sleep 20'))",
                     "print('after')", HOW)
    with kernels.kernel_parent(cwd=tmp_path) as parent:
        t0 = time.monotonic()
        nb = _run(path, parent, timeout=3, interrupt_on_timeout=True)
        took = time.monotonic() - t0
    # the shell got the interrupt too (its status: killed by SIGINT), as a usual kernel's does
    assert [_text(c) for c in nb.cells[:2]] == ["2\n", "after\n"]
    assert "workbook.kernels" in _text(nb.cells[2])
    assert took < 15


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


async def _start(km, code: str, cwd) -> dict:
    """Start ``km``'s kernel, run ``code`` and return the values of ``pid`` and ``child``."""
    await km.start_kernel(cwd=str(cwd))
    kc = km.client()
    kc.start_channels()
    try:
        await kc.wait_for_ready(timeout=60)
        reply = await kc.execute_interactive(
            code, user_expressions={"pid": "os.getpid()", "child": "child.pid"}, timeout=60)
        kc.execute("sum(range(10**11))")           # C code that keeps the GIL for minutes
        await asyncio.sleep(0.5)
        return {k: int(v["data"]["text/plain"])
                for k, v in reply["content"]["user_expressions"].items()}
    finally:
        kc.stop_channels()


def _gone(pids, within=10.0) -> bool:
    deadline = time.monotonic() + within
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not any(_alive(p) for p in pids)


def test_a_killed_stand_in_ends_the_kernel_and_its_children_at_once(tmp_path):
    with kernels.kernel_parent(cwd=tmp_path) as parent:
        km = kernels.manager_class(parent)(kernel_name="python3")
        pids = {}
        try:
            pids = asyncio.run(_start(km, "import os, subprocess\n"
                                          "child = subprocess.Popen(['sleep', '301'])", tmp_path))
            stand_in = km.provisioner.process
            assert stand_in.pid not in pids.values() and all(map(_alive, pids.values()))
            t0 = time.monotonic()
            os.kill(stand_in.pid, signal.SIGKILL)      # as nbclient's immediate shutdown does
            assert _gone(pids.values()), "the kernel and its child should end with the stand-in"
            assert time.monotonic() - t0 < 3
            stand_in.wait(5)
        finally:                                       # nothing left running, whatever failed
            for pid in (*pids.values(), getattr(km.provisioner, "pid", None)):
                with contextlib.suppress(OSError, TypeError):
                    os.kill(pid, signal.SIGKILL)
            asyncio.run(km.cleanup_resources())


def _children(pid: int) -> list[int]:
    out = []
    for proc in Path("/proc").iterdir():
        with contextlib.suppress(OSError, ValueError, IndexError):
            if proc.name.isdigit() and int(
                    (proc / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(proc.name))
    return out


def test_a_stand_in_gone_before_its_reply_leaves_no_kernel(tmp_path):
    log = tmp_path / "parent.log"
    with kernels.kernel_parent(log, cwd=tmp_path) as parent:
        conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        conn.connect(parent.path)
        request = json.dumps({"argv": ["-f", str(tmp_path / "kernel.json")],
                              "cwd": str(tmp_path), "env": dict(os.environ)}).encode()
        socket.send_fds(conn, [struct.pack("!I", len(request)) + request], [0, 1, 2])
        conn.close()                             # gone before the parent (still importing) forks
        deadline = time.monotonic() + 30
        while "a request failed" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert "BrokenPipeError" in log.read_text()
        assert _gone(_children(parent.process.pid), within=3), "the forked kernel is killed"
        assert parent.alive()


PIDS = "import os\nprint(os.getppid(), os.getpid())"


def _pids(outcome) -> tuple[int, int]:
    """The kernel's parent process and its own, as the notebook printed them."""
    assert outcome.ok, outcome.error
    parent, own = _text(outcome.notebook.cells[0]).split()
    return int(parent), int(own)


def test_a_process_keeps_its_kernel_parent_for_its_next_runs(tmp_path, monkeypatch):
    """A second run forks its kernels from the parent the first run started (that start costs
    seconds), in another folder too; the kernels still end with their run. A run with another
    start-time environment gets a parent of its own, and the kept one ends."""
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir()
    two.mkdir()
    a, b = (_notebook(f / "nb.ipynb", PIDS, HOW) for f in (one, two))
    (first,) = notebooks.execute_all([a], 1)
    (second,) = notebooks.execute_all([b], 1)
    parent, kernel = _pids(first)
    assert "workbook.kernels" in _text(first.notebook.cells[1])
    assert _pids(second)[0] == parent and _alive(parent), "the kept parent forked it"
    assert _gone([kernel, _pids(second)[1]], within=3), "the kernels end with their run"
    monkeypatch.setenv("NUTRUNNER_PROBE", "another start-time environment")
    (third,) = notebooks.execute_all([a], 1)
    assert _pids(third)[0] != parent and "workbook.kernels" in _text(third.notebook.cells[1])
    assert _gone([parent], within=3), "the parent kept before is replaced, not left running"


def test_the_kept_parent_is_another_for_an_edited_library_a_matplotlibrc_or_relative_paths(
        tmp_path, monkeypatch):
    library = tmp_path / "lib"
    library.mkdir()
    (library / "a.py").write_text("x = 1\n")
    (library / ".#a.py").symlink_to(library / "gone")    # an editor's lock file: no stat
    monkeypatch.setattr(kernels, "_LIBRARY", library)
    folder = tmp_path / "notebooks"
    folder.mkdir()
    key = kernels._kept_key(folder)
    assert kernels._kept_key(tmp_path) == key           # a folder the imports read nothing of
    (library / "a.py").write_text("x = 2  # edited\n")
    assert kernels._kept_key(folder) != key
    key = kernels._kept_key(folder)
    (folder / "matplotlibrc").write_text("axes.grid: True\n")
    with_rc = kernels._kept_key(folder)
    assert with_rc != key and with_rc[3][0] == str(folder)
    (folder / "matplotlibrc").write_text("axes.grid: False\n")   # edited: another parent
    assert kernels._kept_key(folder) != with_rc
    (folder / "matplotlibrc").unlink()
    # a relative path the imports resolve against the folder: that folder's own parent
    monkeypatch.setenv("PYTHONPATH", "src")
    assert kernels._kept_key(folder)[3][0] == str(folder)
    assert not kernels._serves(str(folder), str(tmp_path), {"PYTHONPATH": "src"})
    assert kernels._serves(str(folder), str(tmp_path), {"PYTHONPATH": str(tmp_path)})
    assert not kernels._serves(str(folder), str(tmp_path), {"PYTHONPATH": f"{tmp_path}::"})


def test_a_kept_parent_in_use_is_not_replaced_a_dead_one_is_and_a_child_forgets_it(
        tmp_path, monkeypatch):
    with kernels.kept_parent(tmp_path) as first:
        monkeypatch.setenv("NUTRUNNER_PROBE", "another key")
        with kernels.kept_parent(tmp_path) as own:       # while the kept one is in use
            assert own is not None and own.process.pid != first.process.pid
        assert first.alive() and not own.alive(), "its own parent ends with its block"
        pid = os.fork()
        if pid == 0:                                     # a forked child: not its parent
            code = 1
            try:
                kernels._release_kept()
                code = 0 if kernels._Kept.parent is None else 1
            finally:
                os._exit(code)                           # never back into pytest
        assert os.waitpid(pid, 0)[1] == 0
        assert first.alive() and os.path.exists(first.path), "the child ended it"
    with kernels.kept_parent(tmp_path) as second:        # not in use now: replaced
        assert second.process.pid != first.process.pid
    assert _gone([first.process.pid], within=3) and not os.path.exists(first.path)
    second.process.kill()
    second.process.wait()
    with kernels.kept_parent(tmp_path) as third:         # a dead one: replaced
        assert third.alive() and third.process.pid != second.process.pid

def test_a_dead_kernel_is_a_dead_kernel_even_with_a_forked_child(tmp_path):
    path = _notebook(tmp_path / "dying.ipynb",
                     "import os, time\nif os.fork() == 0:\n"
                     "    open('child.pid', 'w').write(str(os.getpid()))\n"
                     "    time.sleep(600)\n    os._exit(0)",
                     "os._exit(3)")
    t0 = time.monotonic()
    try:
        (outcome,) = notebooks.execute_all([path], 1)
        assert outcome.kernel_died and "the kernel died" in outcome.error
        # not kept waiting for the child (a machine 5x slower than this one needs some 25 s)
        assert time.monotonic() - t0 < 300
    finally:
        # a child outlives its dead kernel here, as it does a kernel started the usual way
        with contextlib.suppress(OSError, ValueError):
            os.kill(int((tmp_path / "child.pid").read_text()), signal.SIGKILL)


def test_only_this_interpreters_own_kernel_is_forked(tmp_path):
    usual = [sys.executable, "-m", "ipykernel_launcher", "-f", "c.json"]
    assert kernels.forkable(usual, {})
    assert not kernels.forkable(usual, {"OMP_NUM_THREADS": "1"})   # a spec's own environment
    other = tmp_path / "venv" / "bin" / "python"                   # another venv's python,
    other.parent.mkdir(parents=True)                               # the same file resolved
    other.symlink_to(sys.executable)
    assert not kernels.forkable([str(other), *usual[1:]], {})
    assert not kernels.forkable([sys.executable, "-m", "other_kernel", "-f", "c.json"], {})
    with kernels.kernel_parent(cwd=tmp_path) as parent:
        parent.process.kill()                      # a parent that is gone: the usual way
        parent.process.wait(5)
        assert not parent.alive()
        km = kernels.manager_class(parent)(kernel_name="python3")
        assert km.format_kernel_cmd()[1:3] == ["-m", "ipykernel_launcher"]
        nb = _run(_notebook(tmp_path / "after.ipynb", HOW), parent)
        assert "ipykernel_launcher" in _text(nb.cells[0])


def test_forked_kernels_can_be_switched_off_and_fall_back(monkeypatch, tmp_path):
    monkeypatch.setenv(kernels.ENV, "0")
    assert not kernels.available()
    with kernels.kernel_parent() as parent:
        assert parent is None
    monkeypatch.setenv(kernels.ENV, "1")
    assert kernels.available() == sys.platform.startswith("linux")
    # a temporary folder whose socket path is too long for AF_UNIX (108 bytes): no parent,
    # and the run goes on with kernels started the usual way
    deep = tmp_path / ("d" * 120)
    deep.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(deep))
    with kernels.kernel_parent() as parent:
        assert parent is None
    path = _notebook(deep / "usual.ipynb", HOW)
    (outcome,) = notebooks.execute_all([path], 1)
    assert outcome.ok and "ipykernel_launcher" in outcome.notebook.cells[0].outputs[0]["text"]


class _ScriptedKernel:
    """A kernel as the ready wait sees it: replies to kernel_info on shell, statuses on IOPub.

    It comes up after ``lost`` requests went unanswered, then replies to all of them while its
    IOPub is not yet connected: their statuses are lost. IOPub connects (saying so with
    "iopub_welcome") when first read. ``alive`` False: the kernel is gone; ``iopub`` False:
    IOPub never connects. ``waited`` adds up the IOPub waits a real kernel would make last.
    """

    def __init__(self, lost=0, alive=True, iopub=True):
        self.asked, self.shell, self.events, self.lost = [], [], [], lost
        self.up, self.connected, self.alive, self.iopub = False, False, alive, iopub
        self.waited = 0.0

    def reply(self, msg_id):
        self.shell.append({"msg_type": "kernel_info_reply", "parent_header": {"msg_id": msg_id},
                           "content": {"protocol_version": "5.3"}})
        if self.connected:
            self.events += [_status(msg_id, "busy"), _status(msg_id, "idle")]

    def client(self):
        from queue import Empty

        kernel = self
        ready_client = kernels._quick_classes()[0]

        class Scripted(ready_client):
            def kernel_info(self):
                msg_id = f"k{len(kernel.asked) + 1}"
                kernel.asked.append(msg_id)
                if kernel.up:
                    kernel.reply(msg_id)
                return msg_id

            async def get_shell_msg(self, timeout=None):
                if not kernel.alive:
                    raise Empty
                if not kernel.up and len(kernel.asked) > kernel.lost:
                    kernel.up = True                   # it answers every request asked
                    for msg_id in kernel.asked:
                        kernel.reply(msg_id)
                if not kernel.shell:
                    raise Empty
                return kernel.shell.pop(0)

            async def get_iopub_msg(self, timeout=None):
                if not kernel.connected and kernel.iopub and kernel.up:
                    kernel.connected = True
                    return {"msg_type": "iopub_welcome", "parent_header": {},
                            "content": {"subscription": ""}}
                if not kernel.events:
                    kernel.waited += timeout or 0.0     # as long as a real wait would last
                    raise Empty
                return kernel.events.pop(0)

            async def is_alive(self):
                return kernel.alive

        return Scripted()


def _status(msg_id, state):
    return {"msg_type": "status", "parent_header": {"msg_id": msg_id},
            "content": {"execution_state": state}}


def test_the_ready_wait_ends_at_a_replied_requests_idle_even_with_statuses_lost():
    # three requests unanswered, then four replied to before IOPub connected (a kernel that
    # came up late): their statuses never come; the wait asks once more when IOPub says it is
    # connected
    kernel = _ScriptedKernel(lost=3)
    client = kernel.client()
    asyncio.run(asyncio.wait_for(client.wait_for_ready(timeout=5), 5))
    # four replied to with their statuses lost, one asked when IOPub said it was connected
    assert len(kernel.asked) == 5 and kernel.connected
    assert kernel.waited == 0.0, "no wait for a status that was lost"
    assert not kernel.events, "it read IOPub up to the last request's idle, no further"
    # one that never hears from IOPub does not call the kernel ready; a dead one says so
    for kernel, said in ((_ScriptedKernel(iopub=False), "didn't respond"),
                         (_ScriptedKernel(alive=False), "died before replying")):
        with pytest.raises(RuntimeError, match=said):
            asyncio.run(kernel.client().wait_for_ready(timeout=0.3))


def test_a_killed_kernel_is_seen_ended_without_the_tenth_of_a_second_poll():
    manager = kernels.manager_class()(kernel_name="python3")
    polls = []

    async def watch():
        async def is_alive():
            polls.append(time.monotonic())
            return len(polls) < 3
        manager._async_is_alive = is_alive
        await manager._async_wait()

    t0 = time.monotonic()
    asyncio.run(watch())
    # jupyter_client's own wait sleeps 0.1 s after each look: 0.2 s here
    assert len(polls) == 3 and time.monotonic() - t0 < 0.1
