"""Layer 2 — the controllers and the design rules they are judged by.

``limits`` (every limit, tolerance and gain range, once), ``pd`` (task 3: the PD speed loop
around the motor), ``pi`` (tasks 7-11: the PI speed loop with anti-windup and a torque stop).
Controllers import only the models and :mod:`nutrunner_lib.checks`; they do not simulate.
"""
