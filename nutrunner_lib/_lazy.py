"""A module imported on first use, and python-control (``ct``) imported that way.

``python-control`` costs about a second to import (most of it scipy.signal), and many uses of the
workbook — the exact and vectorised routes, the sweeps, the data loader — never touch it.
"""
from __future__ import annotations

import importlib

__all__ = ["LazyModule", "ct"]


class LazyModule:
    """Stands in for a module until an attribute is first read."""

    def __init__(self, name: str):
        self._name = name
        self._module = None

    def __getattr__(self, attr):
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return getattr(self._module, attr)

    def __repr__(self):
        return f"<lazy module {self._name!r} ({'loaded' if self._module else 'not loaded'})>"


#: python-control, imported on first use.
ct = LazyModule("control")
