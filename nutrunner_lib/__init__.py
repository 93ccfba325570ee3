"""nutrunner_lib — models, controllers and simulation for the nut-runner design workbook.

Load the data once with :func:`nutrunner_lib.params.load`; the subsystem modules (``motor``,
``gearbox``, ``controllers``, ...) take the frozen dataclasses it returns.
"""
from .checks import ParameterError
from .params import load

__version__ = "0.1.0"
__all__ = ["ParameterError", "load", "__version__"]
