"""Command line: ``python -m nutrunner_lib {results,refresh} ...``."""
from .cli import main

raise SystemExit(main())
