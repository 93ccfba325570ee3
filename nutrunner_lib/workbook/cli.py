"""The command-line entry point.

python -m nutrunner_lib report [--out DIR] ...  execute the workbook, write HTML + PDF
python -m nutrunner_lib results [--json] [--no-studies]  the key-results table
python -m nutrunner_lib bench [--json] [--quick]  benchmarks (simulation routes, sliders,
sweeps, import, the workbook under nbval)
python -m nutrunner_lib refresh [NOTEBOOK ...]  re-execute notebooks in place (fresh kernel)

``report`` and ``refresh`` stop on Ctrl-C or SIGTERM (exit 130 or 143, "interrupted").
"""
from __future__ import annotations

import argparse
import sys

from ..checks import ParameterError
from ..studies.results import as_json, as_table, compute
from . import notebooks, report


def _jobs(text: str) -> int:
    """``--jobs``: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _add_jobs(parser) -> None:
    parser.add_argument("--jobs", "-j", type=_jobs, default=None, metavar="N",
                        help="notebooks executed at once, each in its own fresh kernel "
                             f"(default: the number of cores, {notebooks.default_jobs()})")


def main(argv=None) -> int:
    """Parse the command line and run the command (see the module docstring).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status: 0 on success, 1 if a notebook failed (``refresh``, ``report``), 2
        for an error in the data files (printed as one line naming file, key and line; the
        traceback with ``--debug``), 3 if a headline run did not reach its target
        (``results``).
    """
    parser = argparse.ArgumentParser(prog="python -m nutrunner_lib",
                                     description="Nut-runner design workbook")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error in data/ (not one line)")
    sub = parser.add_subparsers(dest="command", required=True)
    p_res = sub.add_parser("results", help="print the key-results table")
    p_res.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p_res.add_argument("--no-studies", action="store_true",
                       help="leave out the studies beyond the exercise (task 13's Monte Carlo, "
                            "task 16's sensitivity study), which take seconds")
    p_ref = sub.add_parser("refresh", help="re-execute notebooks in place (fresh kernel)")
    p_ref.add_argument("notebooks", nargs="*", help="notebooks (default: all task notebooks)")
    _add_jobs(p_ref)
    p_rep = sub.add_parser("report", help="execute every notebook and write the report appendix "
                                          "(HTML pages, index, PDF)")
    p_rep.add_argument("--out", default="report", help="output folder (default: report/)")
    p_rep.add_argument("--in-place", action="store_true",
                       help="also write the executed notebooks back (refuses a notebook that "
                            "differs from its committed version)")
    p_rep.add_argument("--force", action="store_true",
                       help="with --in-place: overwrite notebooks with uncommitted edits, or "
                            "outside git")
    p_rep.add_argument("--as-saved", action="store_true",
                       help="run no notebook: show them as saved (a notebook not run, or "
                            "whose answers are not those of the current design, is named)")
    p_rep.add_argument("--no-pdf", action="store_true", help="skip the PDF")
    p_rep.add_argument("--code", action="store_true",
                       help="print the code cells in the PDF (the HTML pages always have "
                            "them, collapsed)")
    p_rep.add_argument("--no-extras", action="store_true",
                       help="leave out tasks 13-16 (the part 'Beyond the exercise')")
    p_rep.add_argument("--paper", choices=("a4", "letter"), default="a4",
                       help="paper size of the PDF (default: a4)")
    p_rep.add_argument("--browser", metavar="PATH",
                       help="Chromium, Chrome or Edge that prints the PDF (default: the "
                            "environment variable NUTRUNNER_BROWSER, then the usual places)")
    _add_jobs(p_rep)
    p_rep.add_argument("notebooks", nargs="*", help="notebooks (default: all task notebooks)")
    p_bench = sub.add_parser("bench", help="benchmarks: simulation routes against "
                             "python-control, slider latency, sweep throughput, import time, "
                             "the workbook under nbval")
    p_bench.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p_bench.add_argument("--quick", action="store_true",
                         help="skip the workbook under nbval (the slow part, ~2 min)")
    p_bench.add_argument("--moves", type=int, default=25, help="slider moves per tuner")
    p_bench.add_argument("--report", action="store_true",
                         help="only the report's wall time against its floor (~3 min)")
    args = parser.parse_args(argv)
    try:
        return _run(args, parser)
    except ParameterError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _run(args, parser) -> int:
    """Run the parsed command."""
    if args.command == "bench":
        # its imports (the tuners' widgets): not for the other commands
        from . import bench

        return bench.main(args)
    if args.command == "report":
        return report.main(args)
    if args.command == "results":
        notes = {}
        data = compute(studies=not args.no_studies, notes=notes)
        print(as_json(data) if args.json else as_table(data))
        for run, why in notes.items():
            print(f"not reached: {run}: {why} (no switch-off keys for it)", file=sys.stderr)
        return 3 if notes else 0
    if args.command == "refresh":
        try:
            return notebooks.refresh(args.notebooks, args.jobs)
        except notebooks.Interrupted as exc:
            print(f"refresh interrupted ({exc}); notebooks already written are complete, "
                  f"the others unchanged", file=sys.stderr)
            return exc.exit_code
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
