"""Layer 7 — the commands.

``cli`` (``python -m nutrunner_lib``), ``notebooks`` (execution and refresh), ``report`` (the
appendix, with ``pages`` and ``browser``), ``bench`` (benchmarks) and ``nbval_guard`` (a
pytest plugin for the notebooks).
"""
from . import _iri

_iri.defer()        # before anything here imports nbformat: 1 s less per process (see _iri)
