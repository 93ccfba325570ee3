"""Layer 1 — the physics: one module per subsystem, pure functions of frozen parameter dataclasses.

``motor``, ``gearbox``, ``drivetrain``, ``human`` (the operator holding the tool), ``bolt``,
``energy`` (battery and energy ledger), ``blockdiagram`` (diagrams wired by signal name) and
``symbolic`` (sympy derivations). Models import only :mod:`nutrunner_lib.checks` and each other.
"""
