"""jsonschema's IRI check, built when it is first used instead of when nbformat is imported.

nbformat imports jsonschema, and jsonschema imports ``rfc3987_syntax`` (the IRI syntax check of
its ``format-nongpl`` extra, which jupyter's packages install) for the formats "iri" and
"iri-reference". That module builds its Lark grammar parsers as it is imported: about 1 s of
one core in every process that reads a notebook (the report, ``refresh``, each pytest process),
though no notebook schema uses those formats (jsonschema's issue #1428 asked for it to be lazy).

:func:`defer` puts a stand-in in its place before nbformat is imported. jsonschema takes
``is_valid_syntax`` from it; that imports the real module on its first call and hands the
call on, so an IRI is checked as before, and only a process that checks one pays the 1 s.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
import threading
import types

__all__ = ["NAME", "defer", "withdraw"]

NAME = "rfc3987_syntax"


_LOCK = threading.Lock()            # a second thread waits for the import, not half of it
_LOADED: list = []


def _real() -> types.ModuleType:
    """The real module, imported in the stand-in's place (once)."""
    if _LOADED:
        return _LOADED[0]
    with _LOCK:
        if not _LOADED:
            if sys.modules.get(NAME) is _STAND_IN:
                del sys.modules[NAME]
            try:
                _LOADED.append(importlib.import_module(NAME))
            except BaseException:
                sys.modules.setdefault(NAME, _STAND_IN)
                raise
    return _LOADED[0]


def _is_valid_syntax(term: str, value: str):
    return _real().is_valid_syntax(term, value)


def _getattr(name: str):
    if name.startswith("__"):        # what importing asks of any module (``__path__``, ...)
        raise AttributeError(f"module {NAME!r} has no attribute {name!r}")
    return getattr(_real(), name)


_STAND_IN = types.ModuleType(NAME, "A stand-in that imports rfc3987_syntax when first used.")
_STAND_IN.is_valid_syntax = _is_valid_syntax
_STAND_IN.__getattr__ = _getattr


def defer() -> None:
    """Put the stand-in in place, unless the module is imported already or not installed."""
    if NAME in sys.modules:
        return
    spec = importlib.util.find_spec(NAME)
    if spec is not None:
        _STAND_IN.__spec__ = spec            # what importlib reports for it, as for the real one
        sys.modules[NAME] = _STAND_IN


def withdraw() -> None:
    """Take the stand-in away again (a kernel parent: its kernels import as usual kernels do)."""
    if sys.modules.get(NAME) is _STAND_IN:
        del sys.modules[NAME]
