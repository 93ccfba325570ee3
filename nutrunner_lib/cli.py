"""The command-line entry point.

    python -m nutrunner_lib report [--out DIR]     execute the workbook, write HTML + PDF
    python -m nutrunner_lib results [--json]       the key-results table
    python -m nutrunner_lib bench [--json] [--quick]  benchmarks (simulation routes, sliders,
                                                   sweeps, import, the workbook under nbval)
    python -m nutrunner_lib refresh [NOTEBOOK ...]  re-execute notebooks in place (fresh kernel)
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"


def notebook_client(nb, path: Path, timeout: int = 600):
    """A client that runs ``nb`` top to bottom in a fresh kernel, in the notebook's folder,
    without timing metadata (so the same inputs give the same file)."""
    from nbclient import NotebookClient

    return NotebookClient(nb, timeout=timeout, kernel_name="python3",
                          resources={"metadata": {"path": str(Path(path).parent)}},
                          record_timing=False, store_widget_state=True)


def execute_notebook(path: Path, timeout: int = 600):
    """Execute a notebook top to bottom in a fresh kernel (cwd = its folder); return it."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    notebook_client(nb, path, timeout).execute()
    return nb


def refresh(paths) -> int:
    """Re-execute notebooks in place, so their committed outputs match the library.

    A notebook that fails is named with its failing cell and left unchanged; the others are
    still refreshed. Returns 1 if any failed.
    """
    import nbformat
    from nbclient.exceptions import CellExecutionError

    paths = [Path(p) for p in paths] or sorted(NOTEBOOK_DIR.glob("task*.ipynb"))
    failed = []
    for path in paths:
        if not path.is_file():
            print(f"{path}: no such notebook", file=sys.stderr)
            failed.append(path)
            continue
        print(f"executing {path} ...", flush=True)
        try:
            nb = execute_notebook(path)
        except CellExecutionError as exc:
            first = str(exc).strip().splitlines()
            print(f"FAILED {path}: {first[-1] if first else exc}", file=sys.stderr)
            failed.append(path)
            continue
        nbformat.write(nb, path)
    if failed:
        print(f"{len(failed)} notebook(s) failed: {', '.join(map(str, failed))}", file=sys.stderr)
    return 1 if failed else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m nutrunner_lib",
                                     description="Nut-runner design workbook")
    sub = parser.add_subparsers(dest="command", required=True)
    p_res = sub.add_parser("results", help="print the key-results table")
    p_res.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p_ref = sub.add_parser("refresh", help="re-execute notebooks in place (fresh kernel)")
    p_ref.add_argument("notebooks", nargs="*", help="notebooks (default: all task notebooks)")
    p_rep = sub.add_parser("report", help="execute every notebook and write the report appendix "
                                          "(HTML pages, index, PDF)")
    p_rep.add_argument("--out", default="report", help="output folder (default: report/)")
    p_rep.add_argument("--in-place", action="store_true",
                       help="also write the executed notebooks back to notebooks/")
    p_rep.add_argument("--force", action="store_true",
                       help="with --in-place: overwrite notebooks with uncommitted edits")
    p_rep.add_argument("--no-pdf", action="store_true", help="skip the PDF")
    p_rep.add_argument("notebooks", nargs="*", help="notebooks (default: all task notebooks)")
    p_bench = sub.add_parser("bench", help="benchmarks: simulation routes against "
                             "python-control, slider latency, sweep throughput, import time, "
                             "the workbook under nbval")
    p_bench.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p_bench.add_argument("--quick", action="store_true",
                         help="skip the workbook under nbval (the slow part, ~2 min)")
    p_bench.add_argument("--moves", type=int, default=25, help="slider moves per tuner")
    args = parser.parse_args(argv)
    if args.command == "bench":
        from .bench import main as bench_main

        return bench_main(args)
    if args.command == "report":
        from .report import main as report_main

        return report_main(args)
    if args.command == "results":
        from .results import as_json, as_table, compute

        data = compute()
        print(as_json(data) if args.json else as_table(data))
        return 0
    if args.command == "refresh":
        return refresh(args.notebooks)
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
