"""Layer 4 — simulation: results with named signals, and the routes that produce them.

``results`` (:class:`SimResult`, :class:`Stop`, :class:`LoopRun`), ``solver`` (solve_ivp and
python-control with one set of settings), ``loop`` (closed-loop runs: the PD step, the PI loop
by either route), ``exact`` (piecewise-exact matrix exponentials), ``batch`` (thousands of loops
at once), ``metrics`` (step-response metrics) and ``compare`` (one physics through several
forms, solvers against each other, the motor against its data sheet).
"""
