"""Kernels forked from a kernel parent (nutrunner_lib.workbook.kernels) are fresh kernels.

Each check runs the same small notebook in a kernel started the usual way and in a forked one,
and compares what a notebook can see; and it checks the processes: an interrupt reaches the
forked kernel, the kernel ends with its stand-in, the parent with the run.
"""
import asyncio
import os
import signal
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
    "print(sys.path[0], '' in sys.path)\nprint(os.path.basename(sys.argv[0]), sys.argv[1])",
    "import matplotlib\nprint(matplotlib.get_backend())\nimport matplotlib.pyplot as plt\n"
    "plt.plot([0, 1], [1, 0])\nplt.show()",
    "import ipywidgets as W\nW.IntSlider(value=3)",
    "from ipykernel.kernelapp import IPKernelApp\n"
    "print(IPKernelApp.instance().parent_handle == int(os.environ['JPY_PARENT_PID']))\n"
    "print(type(get_ipython()).__name__)",
    "import numpy as np\nprint(np.arange(3) @ np.arange(3))",
]
#: Not the same: how the kernel was started, and the seeds drawn at its start.
HOW = "print(open('/proc/self/cmdline', 'rb').read().split(b'\\0')[1:3])"
SEEDS = "import random, numpy\nprint(random.random(), numpy.random.random())"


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


def test_a_forked_kernel_sees_what_a_fresh_kernel_sees(tmp_path, monkeypatch):
    folder = tmp_path / "notebooks"
    folder.mkdir()
    paths = [_notebook(folder / f"probe{k}.ipynb", *PROBE, HOW, SEEDS) for k in range(2)]
    with kernels.kernel_parent() as parent:
        assert parent is not None and parent.alive()
        monkeypatch.setenv("NUTRUNNER_PROBE", "set after the parent started")
        forked = notebooks.execute_all(paths, 2)
    usual = notebooks.execute_all(paths[:1], 1, forked=False)
    assert all(o.ok for o in forked + usual), [o.error for o in forked + usual]
    a, b, cold = (o.notebook for o in (*forked, *usual))
    n = len(PROBE)
    assert _seen(a)[:n] == _seen(cold)[:n] == _seen(b)[:n]
    text = "".join(o.get("text", "") for cell in a.cells[:n] for o in cell.outputs)
    assert str(folder) in text and "set after the parent started" in text
    assert "module://matplotlib_inline.backend_inline" in text
    assert any("image/png" in o.get("data", {}) for o in a.cells[1].outputs)
    assert "application/vnd.jupyter.widget-view+json" in a.cells[2].outputs[0]["data"]
    assert a.cells[3].outputs[0]["text"] == "True\nZMQInteractiveShell\n"
    # the forked ones were forked, the other not
    assert "workbook.kernels" in a.cells[n].outputs[0]["text"]
    assert "ipykernel_launcher" in cold.cells[n].outputs[0]["text"]
    # each kernel drew its own seeds, as fresh kernels do
    assert a.cells[n + 1].outputs[0]["text"] != b.cells[n + 1].outputs[0]["text"]
    assert parent.process.poll() is not None, "the parent ends with its run"


def test_an_interrupt_reaches_a_forked_kernel(tmp_path):
    path = _notebook(tmp_path / "slow.ipynb",
                     "import time\ntry:\n    time.sleep(60)\nexcept KeyboardInterrupt:\n"
                     "    print('interrupted')", "print('after')")
    nb = nbformat.read(path, as_version=4)
    with kernels.kernel_parent() as parent:
        client = notebooks.notebook_client(nb, path, timeout=3, parent=parent)
        client.interrupt_on_timeout = True
        t0 = time.monotonic()
        client.execute()
    assert time.monotonic() - t0 < 30
    assert [o.get("text") for c in nb.cells for o in c.outputs] == ["interrupted\n", "after\n"]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


async def _kernel_pid(km) -> int:
    await km.start_kernel()
    kc = km.client()
    kc.start_channels()
    try:
        await kc.wait_for_ready(timeout=60)
        reply = await kc.execute_interactive("import os", user_expressions={"pid": "os.getpid()"},
                                             timeout=60)
        return int(reply["content"]["user_expressions"]["pid"]["data"]["text/plain"])
    finally:
        kc.stop_channels()


def test_a_forked_kernel_ends_with_its_stand_in_and_falls_back_without_a_parent(tmp_path):
    with kernels.kernel_parent() as parent:
        km = kernels.manager_class(parent)(kernel_name="python3")
        pid = asyncio.run(_kernel_pid(km))
        stand_in = km.provisioner.process
        assert pid != stand_in.pid and _alive(pid)
        os.kill(stand_in.pid, signal.SIGKILL)          # no signal to pass on: the kernel sees
        deadline = time.monotonic() + 10               # its connection close
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(pid), "the kernel should end when its stand-in is killed"
        stand_in.wait(5)
        asyncio.run(km.cleanup_resources())
        # a parent that is gone: kernels start the usual way, and the notebook still runs
        parent.process.kill()
        parent.process.wait(5)
        assert not parent.alive()
        cmd = kernels.manager_class(parent)(kernel_name="python3")
        cmd.kernel_spec                                # noqa: B018 - loads it
        assert cmd.format_kernel_cmd()[1:3] == ["-m", "ipykernel_launcher"]
        path = _notebook(tmp_path / "after.ipynb", HOW)
        nb = nbformat.read(path, as_version=4)
        notebooks.notebook_client(nb, path, parent=parent).execute()
        assert "ipykernel_launcher" in nb.cells[0].outputs[0]["text"]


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
