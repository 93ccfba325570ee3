"""nutrunner_lib — models, controllers and simulation for the nut-runner design workbook.

Load the data once with :func:`nutrunner_lib.load`; the models take the frozen dataclasses it
returns. The sub-packages are the layers, in dependency order (each imports only those before
it; ``tests/test_layers.py`` checks it):

``checks``
    input validation (:class:`ParameterError`);
``models``
    the physics: motor, gearbox, drivetrain, human (the operator), bolt, energy, block
    diagrams, symbolic derivations;
``controllers``
    PD and PI speed control, and ``limits``: every limit, tolerance and gain range, once;
``params``
    loading ``data/`` into those dataclasses and the typed design specification
    (``P.design.task09.omega_ref``);
``sim``
    results with named signals, and the simulation routes (solver, piecewise exact, batch);
``studies``
    the task runs, the tightening strategies, the auto-tuner, the gear-ratio explorer, the
    sensitivity study of the estimates and the key-results table;
``display``
    plots, block-diagram pictures, tables and the slider tuners;
``workbook``
    the command line, notebook execution, the report and the benchmarks.
"""
from importlib.metadata import PackageNotFoundError, version

from .checks import ParameterError
from .params import load

try:
    __version__ = version("nutrunner-lib")
except PackageNotFoundError:      # a checkout used without installing it
    __version__ = "0+unknown"
__all__ = ["ParameterError", "load", "__version__"]
