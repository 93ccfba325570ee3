"""Layer 5 — the workbook's studies, computed from the loaded parameters.

``pd_loop`` (task 3), ``tightening`` (tasks 6-12), ``strategies`` (13), ``autotune`` (14),
``explorer`` (15), ``sensitivity`` (16) and ``results`` (the key-results table).
"""
