"""The report appendix: execute every task notebook and write HTML pages, an index and a PDF.

``python -m nutrunner_lib report [--out DIR] [--in-place] [--force] [--no-pdf]``

* Each notebook runs top to bottom in a fresh kernel (on a copy: ``notebooks/`` is untouched
  unless ``--in-place``, which refuses to overwrite a notebook with uncommitted edits unless
  ``--force``).
* Each becomes ``DIR/taskNN_....html`` with its figures embedded; live widget outputs are
  replaced by a note that points to the static twin next to them.
* ``DIR/index.html``: title, date (of the checked-out commit, so the same inputs give the same
  bytes), environment, a table of contents, the parameter table with units and sources, and the
  key-results table — the numbers of ``results --json``. A notebook that fails is listed there
  with its failing cell, and the rest of the report is still written.
* ``DIR/appendix.pdf``: the index and all pages, printed by headless Chromium (Debian package
  ``chromium``); skipped with a message where Chromium is absent or ``--no-pdf`` is given.
"""
from __future__ import annotations

import html
import importlib.metadata as md
import json
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..display.tables import fmt, pretty_unit
from ..params import load
from ..studies.results import UNITS, compute
from .notebooks import NOTEBOOK_DIR, notebook_client, optional

__all__ = ["build_report", "ReportResult", "find_chromium"]

PACKAGES = ("numpy", "scipy", "sympy", "control", "matplotlib", "ipywidgets", "pint",
            "nbclient", "nbconvert", "nbval", "jupyterlab")
WIDGET_MIME = "application/vnd.jupyter.widget-view+json"
CSS = """
body { font-family: sans-serif; max-width: 1000px; margin: 2em auto; line-height: 1.4; }
table { border-collapse: collapse; font-size: 85%; margin: 1em 0; }
td, th { border: 1px solid #bbb; padding: 2px 6px; vertical-align: top; }
.failed { color: #b00020; font-weight: bold; }
.assumption { background: #fff4e0; }
h1 { font-size: 160%; } h2 { font-size: 130%; margin-top: 1.5em; }
@media print { h2 { page-break-before: always; } }
"""


@dataclass
class ReportResult:
    """What the report command produced."""

    out: Path
    pages: list = field(default_factory=list)      # (notebook name, html path, title)
    failures: list = field(default_factory=list)   # (notebook name, message)
    pdf: Path | None = None
    pdf_note: str = ""


def _title(nb) -> str:
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for line in cell.source.splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return "untitled"


def _static_widgets(nb) -> None:
    """Replace live widget outputs by a note (static HTML cannot run them)."""
    from nbformat.v4 import new_output

    note = ("[interactive tuner — open the notebook in JupyterLab to use it; the static figure "
            "next to it shows the chosen design]")
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        cell.outputs = [new_output("stream", name="stdout", text=note + "\n")
                        if WIDGET_MIME in o.get("data", {}) else o for o in cell.outputs]
    nb.metadata.pop("widgets", None)


_DISPLAY = re.compile(r"\$\$(.+?)\$\$", re.S)
_INLINE = re.compile(r"(?<![\\$])\$([^$]{1,400}?)\$(?!\$)")


def _mathml(tex: str, display: bool) -> str:
    """LaTeX to MathML (which Chromium renders natively, offline); the source on failure."""
    import latex2mathml.converter

    try:
        out = latex2mathml.converter.convert(tex.strip(), display="block" if display
                                             else "inline")
        # HTML5 knows <math> without a namespace; with it, nbconvert's heading anchors would
        # re-serialise the element with an 'ns0:' prefix that browsers do not render
        return out.replace(' xmlns="http://www.w3.org/1998/Math/MathML"', "")
    except Exception:   # an unsupported construct: show the LaTeX source
        return html.escape(f"${tex}$")


def _math_to_mathml(nb) -> None:
    """Replace LaTeX in markdown cells and ``text/latex`` outputs by MathML.

    The pages must read without network access, so MathJax (loaded from a CDN) is not an option.
    """
    from nbformat import NotebookNode

    for cell in nb.cells:
        if cell.cell_type == "markdown":
            src = _DISPLAY.sub(lambda m: _mathml(m.group(1), True), cell.source)
            cell.source = _INLINE.sub(lambda m: _mathml(m.group(1), False), src)
        elif cell.cell_type == "code":
            for out in cell.outputs:
                data = out.get("data", {})
                tex = data.get("text/latex")
                if tex and "text/html" not in data:
                    body = tex.strip().strip("$").replace("\\displaystyle", "", 1)
                    data["text/html"] = _mathml(body, True)
                    del data["text/latex"]
                    out["data"] = NotebookNode(data)


def _execute(path: Path):
    """Execute a notebook in a fresh kernel.

    Returns ``(notebook, None)``, or ``(None, message)`` where the message names the failing cell
    (its number and first line) and the error.
    """
    import nbformat
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.read(path, as_version=4)
    try:
        notebook_client(nb, path).execute()
    except CellExecutionError as exc:
        for k, cell in enumerate(nb.cells):
            errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
            if errors:
                first = cell.source.strip().splitlines()[0] if cell.source.strip() else ""
                return None, (f"cell {k} ({first[:60]!r}): {errors[0].get('ename')}: "
                              f"{errors[0].get('evalue')}")
        return None, str(exc).strip().splitlines()[-1]
    return nb, None


def _git(*args) -> str:
    try:
        return subprocess.run(["git", *args], cwd=NOTEBOOK_DIR.parent, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _dirty(path: Path) -> bool:
    out = _git("status", "--porcelain", "--", str(path))
    return bool(out)


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def print_pdf(html_path: Path, pdf_path: Path, chromium: str, timeout: int = 300) -> None:
    """Print an HTML file to PDF with headless Chromium (no network, fresh profile)."""
    with tempfile.TemporaryDirectory() as profile:
        cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
               "--no-pdf-header-footer", f"--print-to-pdf={pdf_path}", html_path.as_uri()]
        subprocess.run(cmd, capture_output=True, timeout=timeout, check=False)
    if not pdf_path.is_file() or pdf_path.stat().st_size == 0:
        raise RuntimeError(f"Chromium did not write {pdf_path}")


def _progress(k, n, name, stream=sys.stderr):
    width = 24
    done = int(width * k / n)
    stream.write(f"\r[{'#' * done}{'.' * (width - done)}] {k}/{n} {name:<45}")
    stream.flush()


def _tables_html(P, data) -> str:
    rows = []
    for e in P.entries:
        cls = " class='assumption'" if e.is_assumption else ""
        src = ("ASSUMPTION: " + e.reasoning) if e.is_assumption else (
            f"design choice: {e.reasoning}" if e.kind == "design" else e.source)
        rows.append(f"<tr{cls}><td>{html.escape(e.key)}</td><td>{html.escape(e.symbol)}</td>"
                    f"<td>{html.escape(e.description)}</td>"
                    f"<td>{html.escape(fmt(e.value))} "
                    f"{html.escape(e.unit if e.unit.strip() not in ('', '1') else '')}</td>"
                    f"<td>{html.escape(fmt(e.si_value))} {html.escape(pretty_unit(e.si_unit))}"
                    f"</td><td>{html.escape(src)}</td></tr>")
    params = ("<table><tr><th>key</th><th>symbol</th><th>description</th><th>value (as given)"
              "</th><th>SI</th><th>source</th></tr>" + "".join(rows) + "</table>")
    res_rows = []
    for section in ("parameters", "results"):
        for key, value in data[section].items():
            shown = json.dumps(value)
            res_rows.append(f"<tr><td>{section}</td><td>{html.escape(key)}</td>"
                            f"<td class='value'>{html.escape(shown)}</td>"
                            f"<td>{html.escape(UNITS.get(key, ''))}</td></tr>")
    results = ("<table id='key-results'><tr><th>section</th><th>key</th><th>value (SI)</th>"
               "<th>unit</th></tr>" + "".join(res_rows) + "</table>")
    return params, results


def build_report(out: str | Path = "report", in_place: bool = False, force: bool = False,
                 pdf: bool = True, notebooks=None, stream=sys.stderr) -> ReportResult:
    """Execute the notebooks and write the appendix; see the module docstring."""
    nbformat = optional("nbformat")
    HTMLExporter = optional("nbconvert").HTMLExporter

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [Path(p) for p in notebooks] if notebooks else sorted(NOTEBOOK_DIR.glob("task*.ipynb"))
    if in_place and not force:
        dirty = [p for p in paths if _dirty(p)]
        if dirty:
            raise SystemExit("report --in-place: these notebooks have uncommitted edits; commit "
                             "them or pass --force: " + ", ".join(map(str, dirty)))
    result = ReportResult(out)
    exporter = HTMLExporter(template_name="classic")
    bodies = []
    for k, path in enumerate(paths, 1):
        _progress(k - 1, len(paths), f"executing {path.name}", stream)
        try:
            nb, failure = _execute(path)
        except Exception as exc:          # a kernel that dies, a notebook that is not JSON
            nb, failure = None, f"{type(exc).__name__}: {exc}"
        if failure:
            result.failures.append((path.name, failure))
            continue
        if in_place:
            nbformat.write(nb, path)
        _static_widgets(nb)
        _math_to_mathml(nb)
        body, _ = exporter.from_notebook_node(nb)
        page = out / (path.stem + ".html")
        page.write_text(body, encoding="utf-8")
        result.pages.append((path.stem, page, _title(nb)))
        bodies.append((path.stem, _title(nb), nb))
    _progress(len(paths), len(paths), "done", stream)
    stream.write("\n")

    P = load()
    data = compute(P)
    (out / "results.json").write_text(json.dumps(data, indent=2), encoding="utf-8")
    params_html, results_html = _tables_html(P, data)
    commit = _git("rev-parse", "--short", "HEAD") or "unknown"
    date = _git("log", "-1", "--format=%cd", "--date=format:%Y-%m-%d") or "unknown"
    env = ", ".join(f"{p} {md.version(p)}" for p in PACKAGES if _has(p))
    toc = "".join(f"<li><a href='{html.escape(page.name)}'>{html.escape(title)}</a></li>"
                  for _, page, title in result.pages)
    fails = "".join(f"<li class='failed'>{html.escape(name)}: {html.escape(msg)}</li>"
                    for name, msg in result.failures)
    index = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Nut-runner design "
             f"workbook — report appendix</title><style>{CSS}</style></head><body>"
             f"<h1>Nut-runner design workbook — report appendix</h1>"
             f"<p>Commit {html.escape(commit)} of {html.escape(date)}. Python "
             f"{sys.version.split()[0]}; {html.escape(env)}.</p>"
             f"<h2>Contents</h2><ol id='toc'>{toc}</ol>"
             + (f"<h2>Notebooks that failed</h2><ul id='failures'>{fails}</ul>" if fails else "")
             + f"<h2>Key results</h2><p>The numbers of <code>python -m nutrunner_lib results "
             f"--json</code>, SI units.</p>{results_html}"
             f"<h2>Parameters</h2><p>Every value with its unit as printed in its source, the SI "
             f"value used, and the source; assumptions are shaded.</p>{params_html}"
             f"</body></html>")
    (out / "index.html").write_text(index, encoding="utf-8")

    if pdf:
        chromium = find_chromium()
        if chromium is None:
            result.pdf_note = "PDF skipped: no Chromium found (Debian package 'chromium')"
        else:
            combined = out / "appendix.html"
            parts = [index.replace("</body></html>", "")]
            for stem, title, nb in bodies:
                body, _ = HTMLExporter(template_name="basic").from_notebook_node(nb)
                parts.append(f"<h2 id='{html.escape(stem)}'>{html.escape(title)}</h2>{body}")
            combined.write_text("\n".join(parts) + "</body></html>", encoding="utf-8")
            result.pdf = out / "appendix.pdf"
            print_pdf(combined.resolve(), result.pdf.resolve(), chromium)
    return result


def _has(package: str) -> bool:
    try:
        md.version(package)
        return True
    except md.PackageNotFoundError:
        return False


def pdf_page_count(path: Path) -> int:
    """Number of pages of a PDF (counts its page objects)."""
    data = Path(path).read_bytes()
    return len(re.findall(rb"/Type\s*/Page(?![a-zA-Z])", data))


def main(args) -> int:
    res = build_report(args.out, in_place=args.in_place, force=args.force, pdf=not args.no_pdf,
                       notebooks=args.notebooks or None)
    print(f"report written to {res.out}/index.html ({len(res.pages)} pages)")
    if res.pdf:
        print(f"PDF: {res.pdf} ({pdf_page_count(res.pdf)} pages)")
    elif res.pdf_note:
        print(res.pdf_note)
    for name, msg in res.failures:
        print(f"FAILED {name}: {msg}", file=sys.stderr)
    return 1 if res.failures else 0

