"""Key results computed once per design and run, shared by the processes of that run.

A report executes sixteen notebooks, each in a fresh kernel, and most of them show key results
(:func:`.results.compute`) whose simulations take about a second; the front page needs them all
again, with task 13's and task 16's studies. With :func:`shared` around the run, the first
process that needs a part computes it and writes it (as JSON, which gives the same floats back)
to a folder named by :data:`SHARE_ENV`, under the design's :func:`fingerprint`; every later
process of the run reads it. A changed design is a different fingerprint, so a different file.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import shutil
import tempfile
from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..params import Parameters

__all__ = ["SHARE_ENV", "MEMO_SIZE", "fingerprint", "shared", "once", "once_object"]

#: Names the folder in which the processes of one run keep the key results' parts.
SHARE_ENV = "NUTRUNNER_RESULTS_SHARE"
#: How many designs' parts one process keeps.
MEMO_SIZE = 32
_MEMO: OrderedDict = OrderedDict()


def fingerprint(P: Parameters) -> str:
    """A digest of everything ``P`` holds (its repr: every value exactly, every entry)."""
    return hashlib.sha256(repr(P).encode("utf-8")).hexdigest()[:24]


@contextlib.contextmanager
def shared(folder: str | Path):
    """Within the block, this process and those it starts share the key results' parts.

    ``folder`` is created and removed afterwards; where :data:`SHARE_ENV` already names a
    folder (a test session's), that one is used and kept.
    """
    if os.environ.get(SHARE_ENV):
        yield Path(os.environ[SHARE_ENV])
        return
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    os.environ[SHARE_ENV] = str(folder)
    try:
        yield folder
    finally:
        os.environ.pop(SHARE_ENV, None)
        shutil.rmtree(folder, ignore_errors=True)


def _write_share(path: Path, text: str | bytes) -> None:
    """Write a shared part whole or not at all (a reader never sees half a file)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if isinstance(text, bytes) else "w",
                       encoding=None if isinstance(text, bytes) else "utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError:
        if os.path.exists(tmp):
            os.unlink(tmp)


def once(name: str, P: Parameters, make) -> dict:
    """Part ``name`` of the key results of ``P``: ``make()``, once per design and run.

    ``make`` returns a dict of plain numbers and lists. It is kept as JSON (which gives the
    same floats back) in this process, and in the folder :data:`SHARE_ENV` names if set, under
    the design's :func:`fingerprint`: a changed design is a different file. Every caller gets
    its own copy.
    """
    key = (name, P)
    text = _MEMO.get(key)
    if text is None:
        folder = os.environ.get(SHARE_ENV)
        path = Path(folder) / f"{name}-{fingerprint(P)}.json" if folder else None
        if path is not None and path.is_file():
            text = path.read_text(encoding="utf-8")
        if text is None:
            text = json.dumps(make())
            if path is not None and path.parent.is_dir():
                _write_share(path, text)
        _MEMO[key] = text
        while len(_MEMO) > MEMO_SIZE:
            _MEMO.popitem(last=False)
    return json.loads(text)


def once_object(name: str, P: Parameters, make):
    """A study's whole result for ``P`` (``make()``): computed once per design and run.

    For the studies a notebook shows whole (task 13's Monte Carlo, task 16's sensitivity
    study: seconds each) and the key results read in part. Where :data:`SHARE_ENV` names a
    folder, the first process to compute it keeps it there (pickled: the folder is this run's
    own, made by :func:`shared`), under the design's :func:`fingerprint`; later processes of
    the run read it back. Without the folder it is ``make()``: callers cache in-process.
    """
    folder = os.environ.get(SHARE_ENV)
    path = Path(folder) / f"{name}-{fingerprint(P)}.pickle" if folder else None
    if path is not None and path.is_file():
        with contextlib.suppress(OSError, EOFError, pickle.UnpicklingError, AttributeError):
            return pickle.loads(path.read_bytes())
    value = make()
    if path is not None and path.parent.is_dir():
        _write_share(path, pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
    return value
