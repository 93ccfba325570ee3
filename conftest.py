"""Settings for the whole test suite (unit tests and every notebook under nbval).

Design checks in the notebooks are strict under the tests: a failed check raises
(``nutrunner_lib.display.checks``), so the committed design must pass every check. The
kernels nbval starts inherit this environment. A test that runs a student's design variant
sets ``NUTRUNNER_STRICT=0`` for its kernels, where failed checks show as failed lines.

Every figure a notebook shows and every tuner's redraw is checked for texts that overlap
(``NUTRUNNER_FIGURE_CHECK``, ``nutrunner_lib.display.plotting.check_figure``), for the
committed design and the variants alike: a label run into its neighbour does not read.
"""
import os

os.environ.setdefault("NUTRUNNER_STRICT", "1")
os.environ.setdefault("NUTRUNNER_FIGURE_CHECK", "1")
