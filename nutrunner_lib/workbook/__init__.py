"""Layer 7 — the commands: ``cli`` (``python -m nutrunner_lib``), ``notebooks`` (execution
and refresh), ``report`` (the appendix) and ``bench`` (benchmarks).
"""
