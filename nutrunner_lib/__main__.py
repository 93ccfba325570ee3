"""Command line: ``python -m nutrunner_lib {results,report,refresh,bench} ...``."""
from .workbook.cli import main

raise SystemExit(main())
