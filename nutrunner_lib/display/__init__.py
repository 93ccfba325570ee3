"""Layer 6 — what a reader sees: plots, block-diagram pictures, tables and slider tuners.

The modules: ``plotting``, ``diagrams`` (block-diagram pictures), ``tables`` and ``widgets`` (the
slider tuners).
"""
