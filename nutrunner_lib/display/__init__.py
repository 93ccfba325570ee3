"""Layer 6 — what a reader sees: ``plotting``, ``diagrams`` (block-diagram pictures),
``tables`` and ``widgets`` (the slider tuners).
"""
