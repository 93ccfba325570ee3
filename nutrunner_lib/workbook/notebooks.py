"""Executing the workbook's notebooks: one client for ``refresh``, ``report`` and the bench."""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

__all__ = ["NOTEBOOK_DIR", "notebook_client", "execute_notebook", "refresh", "optional"]

NOTEBOOK_DIR = Path(__file__).resolve().parents[2] / "notebooks"


def optional(module: str, extra: str = "report"):
    """Import an optional dependency, or say in one line which extra installs it.

    Executing notebooks and writing the report need packages that the library's models do not
    (nbformat, nbclient, nbconvert, ...); they are the ``report`` extra of the package, which
    ``environment.txt`` installs.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise SystemExit(f"this command needs {module.split('.')[0]!r}: install the "
                         f"workbook's '{extra}' extra (python -m pip install -e '.[{extra}]', "
                         f"or python -m pip install -r environment.txt)") from None


def notebook_client(nb, path: Path, timeout: int = 600):
    """A client that runs ``nb`` top to bottom in a fresh kernel, in the notebook's folder.

    It records no timing metadata, so the same inputs give the same file; ``timeout`` [s] is
    per cell.
    """
    return optional("nbclient").NotebookClient(
        nb, timeout=timeout, kernel_name="python3",
        resources={"metadata": {"path": str(Path(path).parent)}},
        record_timing=False, store_widget_state=True)


def execute_notebook(path: Path, timeout: int = 600):
    """Execute a notebook top to bottom in a fresh kernel (cwd = its folder); return it."""
    nb = optional("nbformat").read(path, as_version=4)
    notebook_client(nb, path, timeout).execute()
    return nb


def refresh(paths) -> int:
    """Re-execute notebooks in place, so their committed outputs match the library.

    A notebook that fails is named with its failing cell and left unchanged; the others are
    still refreshed. Returns 1 if any failed.
    """
    nbformat = optional("nbformat")
    CellExecutionError = optional("nbclient.exceptions").CellExecutionError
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
