"""Layer 7 — the commands: the command line, notebook execution, the report and benchmarks.

The modules: ``cli`` (``python -m nutrunner_lib``), ``notebooks`` (execution and refresh),
``report`` (the appendix) and ``bench`` (benchmarks).
"""
