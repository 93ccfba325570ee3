"""The report appendix: execute every task notebook and write HTML pages, an index and a PDF.

``python -m nutrunner_lib report [--out DIR] [--jobs N] [--code] [--no-extras] [--paper a4]
[--browser PATH] [--no-pdf] [--in-place [--force] | --as-saved] [NOTEBOOK ...]``

* Each notebook runs top to bottom in a fresh kernel, ``--jobs`` at once (default: the number
  of cores), on a copy: ``notebooks/`` is untouched unless ``--in-place``, which refuses to
  overwrite a notebook that differs from its committed version (or that git cannot vouch for)
  unless ``--force``.
* ``--as-saved`` runs nothing: the report shows the notebooks as saved (as run in JupyterLab,
  or as committed). A notebook with a cell not run or an error is listed as failed, and one
  whose answers are not those of the current design (``data/design.toml``) as stale, with the
  key results that differ: the report is still written, and the exit status is 1.
* ``DIR/taskNN_....html``: one page per task, its figures embedded, its code collapsed,
  inert (sanitised, no scripts, nothing from a network: see :mod:`.pages`).
* ``DIR/index.html``: date and commit, package versions, contents, the key results grouped by
  task in engineering units and the parameter table (estimates marked). ``DIR/results.json``
  holds the raw SI numbers of ``results --json``. A notebook that fails is listed with its
  failing cell, and the rest of the report is still written.
* ``DIR/appendix.pdf``: cover, contents with page numbers, the front tables, tasks 1-12, and
  tasks 13-16 as a part "Beyond the exercise" (``--no-extras`` leaves it out); A4 (or
  ``--paper letter``), page numbers and the commit in the footer, code only with ``--code``.
  Printed by a Chromium-based browser (:mod:`.browser`); where none is found the HTML is still
  written and a one-line message says so.

The report is written to a new folder beside ``DIR`` and swapped in at the end: an interrupted
or failed build leaves the previous report as it was.
"""
from __future__ import annotations

import contextlib
import copy
import hashlib
import html
import importlib.metadata as md
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..display import answers
from ..display import checks as chk
from ..params import DESIGN_ENV, DESIGN_FILE, FACTS_ENV, design_file, facts_file, load, user_cache
from ..studies import results as keyres
from . import pages
from .browser import BrowserNotFound, Printer, find_browser
from .notebooks import (
    Interrupted,
    Outcome,
    default_jobs,
    execute_all,
    handle_signals,
    kernel_parent_for,
    notebook_text,
    optional,
    task_notebooks,
    write_atomic,
)

__all__ = ["build_report", "ReportResult", "eng", "pdf_page_count", "pdf_kind", "EXTRAS_FROM",
           "main"]

TITLE = "Nut-runner design workbook"
PACKAGES = ("numpy", "scipy", "sympy", "control", "matplotlib", "pint", "ipywidgets",
            "nbclient", "ipykernel", "latex2mathml", "nh3")
#: Tasks from this number on are the studies beyond the exercise.
EXTRAS_FROM = 13
MARKER = ".nutrunner-report"
#: Where the key results of the tasks beyond the exercise go, at the head of their part.
EXTRAS_KEYS = "<!--nutrunner: extras key results-->"
#: The id of the part beyond the exercise (its line in the PDF's contents links to it).
PART_ID = "beyond-the-exercise"
TIMINGS = ".timings.json"
#: The folder (inside the build, removed before it is swapped in) of the shared key results.
SHARE_DIR = ".key-results-share"


@dataclass
class ReportResult:
    """What the report command produced."""

    out: Path
    pages: list = field(default_factory=list)      # (notebook stem, html path, title)
    failures: list = field(default_factory=list)   # (notebook name, message)
    pdf: Path | None = None
    pdf_pages: int = 0
    pdf_note: str = ""
    seconds: dict = field(default_factory=dict)    # wall time of each stage [s]


# --- numbers as an engineer reads them ------------------------------------------------------

def eng(value, digits: int = 4) -> str:
    """A number to ``digits`` significant digits, as an engineer writes it.

    No exponent between 0.001 and 10^digits; outside, a power of ten (``0.0001234`` ->
    ``1.234·10⁻⁴``, and ``10367`` -> ``1.037·10⁴``, which does not pass for an exact count),
    except for a whole number below 10⁶ that the digits give exactly (``10000``, ``120000``);
    a true minus sign.
    """
    if isinstance(value, bool):
        return "yes" if value else "no"
    v = float(value)
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    rounded = float(f"{v:.{digits - 1}e}")
    exponent = math.floor(math.log10(abs(rounded)))
    if digits <= exponent < 6 and rounded == v and v == int(v):
        text = str(int(v))                    # exact as written: a count, a data sheet's 120000
    elif exponent < -3 or exponent >= digits:
        mantissa = f"{v / 10 ** exponent:.{digits - 1}f}".rstrip("0").rstrip(".")
        text = f"{mantissa}·10{str(exponent).translate(answers.SUPERSCRIPT)}"
    else:
        text = f"{v:.{max(0, digits - 1 - exponent)}f}"
        if "." in text:
            text = text.rstrip("0").rstrip(".")
    return text.replace("-", "−")


def _said(info) -> str:
    """A key's description as the front tables show it (yes/no, not results.json's 1/0)."""
    return info.description.replace(" (1) or not (0)", "")


def _symbol_html(symbol: str) -> str:
    """``T_stall`` -> T<sub>stall</sub> (each of a comma-separated list)."""
    out = []
    for part in symbol.split(", "):
        base, _, sub = part.partition("_")
        out.append(f"<i>{html.escape(base)}</i>" + (f"<sub>{html.escape(sub)}</sub>"
                                                     if sub else ""))
    return ", ".join(out) if symbol else ""


def _value_cells(key: str, value) -> tuple[str, str]:
    """The value and unit cells of one key: engineering units, 4 significant digits."""
    info = keyres.key_info(key)
    if key.endswith(".reached"):
        return ("yes" if value else "no"), ""
    unit = "" if info.unit == "-" else info.unit
    if isinstance(value, (list, tuple)):
        if not value:
            return info.none(), ""
        return ", ".join(eng(v / info.factor()) for v in value), unit
    if 0 < abs(value) < keyres.TINY:
        return f"&lt; {eng(keyres.TINY / info.factor())}", unit
    text = eng(value / info.factor())
    if info.also:
        text += f" ({eng(value / info.factor(info.also))} {info.also})"
    return text, unit


def _key_results_html(data: dict, titles: dict, extras: bool, given=(),
                      part: str = "exercise") -> str:
    """The key results grouped by task: description, symbol, value, unit.

    ``part='exercise'``: tasks 1-12 (the front matter), then the parameters the computations
    used that are not entries of data/ (those are ``given``, in the parameter table).
    ``part='extras'``: the tasks beyond the exercise (the head of their part); of task 16's
    elasticities only each result's largest, the others are in ``results.json``.
    """
    groups: dict = {}
    top = {f"{keyres.ELASTICITY}{r}.{inp}" for r, (inp, _e) in
           keyres.top_drivers(data["results"]).items() if inp is not None}
    for key in data["results"]:
        task = keyres.task_of(key)
        if task is None:
            continue
        if part == "exercise" and task >= EXTRAS_FROM:
            continue
        if part == "extras" and (task < EXTRAS_FROM or not extras or
                                 (key.startswith(keyres.ELASTICITY) and key not in top)):
            continue
        groups.setdefault(task, []).append(key)
    rows = []
    for task in sorted(groups):
        title = titles.get(task, f"Task {task}")
        rows.append(f"<tr class='group'><th colspan='4'>{html.escape(title)}</th></tr>")
        for key in groups[task]:
            value, unit = _value_cells(key, data["results"][key])
            info = keyres.key_info(key)
            rows.append(f"<tr data-key='{html.escape(key)}'><td>{answers.readable(_said(info))}"
                        f"</td><td>{_symbol_html(info.symbol)}</td><td class='num'>{value}</td>"
                        f"<td>{html.escape(unit)}</td></tr>")
    if part == "extras":
        return _front_table(rows) if rows else ""
    rows.append("<tr class='group'><th colspan='4'>Parameters computed from data/ (the "
                "others are in the parameter table)</th></tr>")
    for key, v in data["parameters"].items():
        if key in given:
            continue
        value, unit = _value_cells(key, v)
        info = keyres.key_info(key)
        rows.append(f"<tr data-key='{html.escape(key)}'><td>{answers.readable(_said(info))}"
                    f"</td><td>{_symbol_html(info.symbol)}</td><td class='num'>{value}</td>"
                    f"<td>{html.escape(unit)}</td></tr>")
    return _front_table(rows, "key-results")


def _front_table(rows, table_id: str = "") -> str:
    ident = f" id='{table_id}'" if table_id else ""
    return (f"<table{ident} class='front'><colgroup><col style='width:49%'>"
            "<col style='width:13%'><col style='width:25%'><col style='width:13%'></colgroup>"
            "<thead><tr><th>result</th><th>symbol</th><th class='num'>value</th><th>unit</th>"
            "</tr></thead><tbody>" + "".join(rows)
            + "</tbody></table>")


def _answers_html(found: list[dict], titles: dict) -> str:
    """The Answers of the task notebooks, task by task.

    What each notebook's Answers section printed, collected from its outputs.
    """
    rows = []
    for rec in sorted((r for r in found if r["task"] is not None and r["answers"]),
                      key=lambda r: r["task"]):
        title = titles.get(rec["task"], rec["title"])
        rows.append(f"<tr class='group'><th colspan='3'>{html.escape(title)}</th></tr>")
        for a in rec["answers"]:
            rows.append(f"<tr><td>{html.escape(a['label'])}. {answers.readable(a['question'])}</td>"
                        f"<td>{answers.readable(a['shown'])}</td></tr>")
    return ("<table id='answers' class='front'><colgroup><col style='width:48%'>"
            "<col style='width:52%'></colgroup><thead><tr>"
            "<th>question</th><th>answer</th></tr></thead><tbody>"
            + "".join(rows) + "</tbody></table>")


#: Entries of data/ that are identifiers, not quantities (named below the table instead).
_IDENTIFIERS = ("task13.seed", "task16.seed")


def _group_order(head: str):
    """Subsystems in the order of data/, then the tasks' entries by task number."""
    return (1, int(head[4:])) if head.startswith("task") and head[4:].isdigit() else (0, 0)


_DETAIL = re.compile(r"^(?P<base>.+?),\s*(?P<detail>rows?\s+[\d, -]+)$")


def _parameter_html(P) -> str:
    """Every entry of data/, grouped by subsystem.

    Each row: description, symbol, value as given (4 significant digits), unit and source;
    estimates shaded and numbered with their reasoning below the table, sources numbered
    below it too; design choices changed since their reasoning was written (``reasoning_for``)
    shaded and listed with the value that reasoning is for.
    """
    groups: dict = {}
    for e in P.entries:
        if e.key not in _IDENTIFIERS:
            groups.setdefault(e.key.split(".")[0], []).append(e)
    bodies, notes, sources, changed, changed_file, resting = [], [], {}, [], "", []
    for head in sorted(groups, key=_group_order):
        label = f"Task {int(head[4:])}" if _group_order(head)[0] else head   # not "task02"
        rows = [f"<tr class='group'><th colspan='5'>{html.escape(label)}</th></tr>"]
        for e in groups[head]:
            unit = "" if e.unit.strip() in ("", "1") else e.unit
            cls = ""
            if e.is_assumption:
                notes.append(f"<li><b>{html.escape(e.key)}</b>: {html.escape(e.reasoning)}</li>")
                source, cls = f"estimate E{len(notes)}", " class='estimate'"
            elif e.kind == "design" and e.reasoning_is_stale:
                changed_file = e.file
                unit_ = f" {html.escape(unit)}" if unit else ""
                changed.append(f"C{len(changed) + 1} <b>{html.escape(e.key)}</b> = "
                               f"{eng(e.value)}{unit_} (reasoned for {eng(e.reasoning_for)}"
                               f"{unit_})")
                source, cls = f"changed C{len(changed)}", " class='changed'"
            elif e.kind == "design":
                source = "design choice"
                rests = P.reasoning_rests_on(e.key)
                if rests:      # its own reasons name a changed choice: may be stale too
                    resting.append(f"<b>{html.escape(e.key)}</b> names "
                                   + ", ".join(html.escape(d.key) for d in rests))
                    source = "design choice (R)"
            else:          # "<data sheet>, row 12" -> the data sheet's number and the row
                m = _DETAIL.match(e.source)
                base, detail = (m["base"], f", {m['detail']}") if m else (e.source, "")
                source = f"[{sources.setdefault(base, len(sources) + 1)}]{detail}"
            rows.append(f"<tr{cls} data-key='{html.escape(e.key)}'><td>"
                        f"{answers.readable(e.description)}</td><td>{_symbol_html(e.symbol)}</td>"
                        f"<td class='num'>{eng(e.value)}</td><td>{html.escape(unit)}</td>"
                        f"<td>{html.escape(source)}</td></tr>")
        small = " class='keep'" if len(rows) <= 8 else ""
        bodies.append(f"<tbody{small}>{''.join(rows)}</tbody>")
    seeds = ", ".join(f"{k} = {int(P.entry(k).value)}" for k in _IDENTIFIERS
                      if any(e.key == k for e in P.entries))
    listed = "".join(f"<li value='{n}'>{html.escape(src)}</li>" for src, n in sources.items())
    # the description wide, the source (a number and a row, "estimate E7") narrow
    return ("<table id='parameters' class='front params'><colgroup><col style='width:52%'>"
            "<col style='width:11%'><col style='width:11%'><col style='width:11%'>"
            "<col style='width:15%'></colgroup><thead><tr><th>parameter</th><th>symbol</th>"
            "<th class='num'>value</th><th>unit</th><th>source</th></tr></thead>"
            + "".join(bodies) + "</table>"
            + (f"<div class='notes'><p class='note'>Estimates (shaded), where no source gives "
               f"the value:</p><ol class='notes'>{''.join(notes)}</ol></div>" if notes else "")
            + (f"<div class='notes'><p class='note'>Changed design choices (shaded), whose "
               f"reasoning in <code>{html.escape(changed_file)}</code> is that of an earlier "
               f"value; the report must give the new reasons: {'; '.join(changed)}"
               + (f". Marked (R), unchanged choices whose reasoning names a changed one, so "
                  f"that it may need new reasons too: {'; '.join(resting)}" if resting else "")
               + ".</p></div>" if changed else "")
            + f"<div class='notes'><p class='note'>Sources:</p><ol class='notes'>{listed}</ol>"
            + (f"<p class='note'>Random draws are seeded ({html.escape(seeds)}, "
               f"<code>{html.escape(_seeds_file(P))}</code>).</p>" if seeds else "") + "</div>")


def _seeds_file(P) -> str:
    """The design file the seeds are in, as the front page names it.

    ``data/design.toml`` for the workbook's own; a design named by its environment variable
    (a student's copy) by its file name, as the notebooks' tables name it.
    """
    name = next(e.file for e in P.entries if e.key in _IDENTIFIERS)
    own = Path(design_file()).resolve() == Path(DESIGN_FILE).resolve()
    return f"data/{name}" if own else name


# --- the front matter ------------------------------------------------------------------------

def _git(*args, cwd=None) -> str | None:
    """Output of a git command, or None where git or the repository is missing."""
    try:
        return subprocess.run(["git", *args], cwd=cwd or pages_root(), capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def pages_root() -> Path:
    """The checkout the notebooks belong to."""
    return Path(__file__).resolve().parents[2]


def _short_commit() -> str:
    """The checkout's commit, abbreviated (the cover's and the footer's)."""
    return _git("rev-parse", "--short", "HEAD") or "unknown"


def _provenance() -> dict:
    commit = _short_commit()
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    date = _git("log", "-1", "--format=%cd", "--date=format:%Y-%m-%d") or "unknown"
    versions = []
    for p in PACKAGES:
        with contextlib.suppress(md.PackageNotFoundError):
            versions.append(f"{p} {md.version(p)}")
    return {"commit": commit + (" with uncommitted changes" if dirty else ""),
            "short": commit, "date": date, "python": sys.version.split()[0],
            "packages": ", ".join(versions), "data": _data_provenance()}


def _data_provenance() -> str:
    """Which data files every number comes from, for the cover.

    Each file as committed, changed since the commit, or named by its environment variable (a
    design variant), with the first 12 hex digits of its SHA-256.
    """
    root, rows = pages_root(), []
    for label, env, path in (("parameters", FACTS_ENV, facts_file()),
                             ("design", DESIGN_ENV, design_file())):
        path = Path(path).resolve()
        try:
            digest = "sha256 " + hashlib.sha256(path.read_bytes()).hexdigest()[:12]
        except OSError:
            digest = "unreadable"
        try:
            rel = path.relative_to(root)
        except ValueError:
            where = f"{path}, named by {env}"
        else:
            changed = _git("status", "--porcelain", "--", str(rel))
            state = ("changed since the commit" if changed else "as committed") \
                if changed is not None else "not under git"
            where = f"{rel.as_posix()} ({state})" if not os.environ.get(env) else \
                f"{rel.as_posix()} ({state}), named by {env}"
        rows.append(f"{label}: {where}, {digest}")
    return "; ".join(rows)


def _task(stem: str) -> int | None:
    m = re.match(r"task(\d+)", stem)
    return int(m.group(1)) if m else None


def _contents_html(entries, numbers: dict | None) -> str:
    """The contents: one line per entry, with its page number where known."""
    lines = []
    for kind, target, title in entries:
        if kind == "part" and not target:
            lines.append(f"<li class='part-line'>{html.escape(title)}</li>")
            continue
        num = (numbers or {}).get(target)
        page = str(num) if num else "&#8199;&#8199;"
        cls = {"failed": " class='failed'", "part": " class='part-line'"}.get(kind, "")
        lines.append(f"<li{cls}><a href='#{html.escape(target)}'>{html.escape(title)}</a>"
                     f"<span class='leader'></span><span class='page'>{page}</span></li>")
    return "<ol class='contents'>" + "".join(lines) + "</ol>"


FRONT_CSS = """
.cover h1 { font-size: 24pt; margin-top: 12mm; }
.cover .sub { font-size: 14pt; color: #333; margin-bottom: 10mm; }
.cover h2 { margin-top: 10mm; }
.cover dl { display: grid; grid-template-columns: 32mm auto; row-gap: 0.4em; }
.cover dt { font-weight: bold; } .cover dd { margin: 0; }
ol.contents { list-style: none; padding: 0; font-size: 11pt; }
ol.contents li { display: flex; align-items: baseline; margin: 0.25em 0; }
ol.contents li.part-line { font-weight: bold; margin-top: 0.8em; }
ol.contents .leader { flex: 1; border-bottom: 1px dotted #888; margin: 0 0.4em; }
ol.contents a { color: inherit; text-decoration: none; }
table.front { width: 100%; table-layout: fixed; }
table.front td, table.front th { padding: 1px 4px; line-height: 1.25; }
table.front td:nth-child(2), table.front td:nth-child(4) { overflow-wrap: normal; }
table.front th.num { text-align: right; }
table.front td.num { white-space: normal; }
table.front tbody.keep { break-inside: avoid; }
table#answers td { overflow-wrap: anywhere; word-break: break-word; }
div.notes { break-inside: auto; } p.note { break-after: avoid; }
ol.notes { margin: 0.2em 0 0.6em; padding-left: 2.2em; }
@media screen { .cover h1 { margin-top: 0; } }
/* the key results and the parameters follow on from the answers, without a page of their own */
@media print { section.front.flow { break-before: auto; margin-top: 1.5em; } }
"""


def _front_html(prov, contents, data, P, titles, failures, extras, answers=(),
                extras_keys: str = "") -> str:
    """Cover (title, date, commit, versions, contents), answers, key results and parameters."""
    fails = "".join(f"<li class='failed'>{html.escape(name)}: {html.escape(msg)}</li>"
                    for name, msg in failures)
    cover = (f"<section class='cover' id='cover'><h1>{TITLE}</h1>"
             f"<p class='sub'>Report appendix: the executed notebooks of the model-based design "
             f"of a cordless electric angle nut-runner</p><dl>"
             f"<dt>Date</dt><dd>{html.escape(prov['date'])} (of the commit)</dd>"
             f"<dt>Commit</dt><dd>{html.escape(prov['commit'])}</dd>"
             f"<dt>Data</dt><dd>{html.escape(prov.get('data', ''))}</dd>"
             f"<dt>Notebooks</dt><dd>{html.escape(prov['run'])}</dd>"
             + (f"<dt>Checks</dt><dd id='checks-tally'>{html.escape(prov['checks'])}</dd>"
                if prov.get("checks") else "")
             + f"<dt>Python</dt><dd>{html.escape(prov['python'])}</dd>"
             f"<dt>Packages</dt><dd>{html.escape(prov['packages'])}</dd></dl>"
             + (f"<h2>What failed</h2><ul id='failures'>{fails}</ul>" if fails else "")
             + f"<h2 id='contents'>Contents</h2>{contents}</section>")
    answered = (f"<section class='front' id='answers-section'><h1 id='answers-title'>Answers"
                f"</h1><p>The questions of each task, paraphrased, with the answers its "
                f"notebook computed; each task's Answers section gives the reason for each."
                f"</p>{_answers_html(answers, titles)}"
                f"</section>") if any(r["answers"] for r in answers) else ""
    results = (f"<section class='front flow' id='key-results-section'>"
               f"<h1 id='key-results-title'>Key results</h1><p>The headline numbers of tasks "
               f"1-12, computed by the library from <code>data/</code> (the same numbers as "
               f"<code>python -m nutrunner_lib results</code>; <code>results.json</code> holds "
               f"them in SI units), to 4 significant digits.</p>"
               f"{_key_results_html(data, titles, extras, {e.key for e in P.entries})}</section>")
    params = (f"<section class='front flow' id='parameters-section'><h1 id='parameters-title'>"
              f"Parameters</h1><p>Every entry of <code>data/</code> with its value and unit as "
              f"printed in its source; estimates are shaded and numbered.</p>"
              f"{_parameter_html(P)}</section>")
    return cover + answered + results + extras_keys + params


# --- the output folder -----------------------------------------------------------------------

#: The heading that opens a task notebook's studies beyond the task (after its Answers).
BEYOND = re.compile(r"^#+\s*Beyond the task", re.M)


def _split_beyond(nb):
    """The notebook up to its "Beyond the task" section, and that section (or None).

    In the PDF, the studies beyond a task go to the part beyond the exercise, so that the
    exercise part holds the tasks themselves; the HTML pages keep each notebook whole.
    """
    cells = nb["cells"]
    k = next((i for i, c in enumerate(cells) if c.get("cell_type") == "markdown"
              and BEYOND.search("".join(c.get("source", "")))), None)
    if k is None:
        return nb, None
    own, rest = copy.deepcopy(nb), copy.deepcopy(nb)
    own["cells"], rest["cells"] = cells[:k], cells[k:]
    return own, rest


def _is_report(folder: Path) -> bool:
    return (folder / MARKER).exists() or ((folder / "index.html").exists()
                                          and (folder / "results.json").exists())


def _new_folder(out: Path) -> Path:
    """A fresh folder beside ``out`` to build into; refuses an ``out`` that is not a report."""
    if out.exists() and not out.is_dir():
        raise SystemExit(f"report --out: {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not _is_report(out):
        raise SystemExit(f"report --out: {out} holds files that are not a report (no "
                         f"{MARKER}); name a new or empty folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    new = Path(tempfile.mkdtemp(prefix=f".{out.name}.new-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    new.chmod(0o777 & ~umask)          # mkdtemp makes it private; a report is not
    return new


def _swap(new: Path, out: Path) -> None:
    """Put the new report in place of the old one (signals held off meanwhile)."""
    block = hasattr(signal, "pthread_sigmask")
    if block:
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        old = None
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            os.replace(out, old)
        os.replace(new, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if block:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)


def _committed_check(paths, force: bool) -> None:
    """``--in-place``: refuse notebooks that differ from their committed version.

    Also those that git cannot vouch for (no repository, not tracked); ``force`` allows all.
    """
    if force:
        return
    for path in paths:
        path = Path(path).resolve()
        where = path.parent
        if _git("rev-parse", "--is-inside-work-tree", cwd=where) != "true":
            raise SystemExit(f"report --in-place: {path} is not in a git repository, so its "
                             f"edits cannot be protected; pass --force to overwrite it anyway")
        tracked = _git("ls-files", "--error-unmatch", "--", str(path), cwd=where)
        differs = _git("diff", "--quiet", "HEAD", "--", str(path), cwd=where) is None
        if tracked is None or differs:
            raise SystemExit(f"report --in-place: {path} differs from its committed version; "
                             f"commit it, or pass --force to overwrite it")


# --- the PDF ---------------------------------------------------------------------------------

def _destinations(pdf: Path) -> dict:
    """Named destinations of a PDF (the ids Chromium exported) -> page number (from 1)."""
    return _pdf_facts(pdf)[0]


def _pdf_facts(pdf: Path) -> tuple[dict, int]:
    """A PDF's named destinations -> page number (from 1), and its page count: one reading.

    Each destination's page is found by its object number in one map of the pages, not by
    pypdf's search of the page tree per destination (with a second reading for the count,
    that took 0.8 s of a 95-page appendix, against 0.35 s now).
    """
    reader = optional("pypdf").PdfReader(str(pdf))
    number = {page.indirect_reference.idnum: k for k, page in enumerate(reader.pages, 1)
              if page.indirect_reference is not None}
    out = {}
    for name, dest in reader.named_destinations.items():
        with contextlib.suppress(Exception):
            page = dest.page
            out[name.lstrip("/")] = (number[page.idnum] if hasattr(page, "idnum") else
                                     reader.get_destination_page_number(dest) + 1)
    return out, len(reader.pages)


def pdf_page_count(path: Path) -> int:
    """Number of pages of a PDF."""
    return len(optional("pypdf").PdfReader(str(path)).pages)


def _write_printable(path: Path, front_for, body: str, entries, numbers: dict | None) -> None:
    """The whole appendix as one page, the one the PDF is printed from.

    ``numbers`` are the contents' page numbers (None: a contents without them).
    """
    path.write_text(pages.page(f"{TITLE}: report appendix",
                               front_for(_contents_html(entries, numbers)) + body, FRONT_CSS),
                    encoding="utf-8")


def pdf_kind(paper: str, code: bool, extras: bool) -> str:
    """The kind of PDF whose contents' page numbers a build keeps for the next of its kind."""
    return f"{paper}, code {code}, extras {extras}"


def _print_pdf(out: Path, front_for, body: str, entries, printer: Printer,
               kind: str = "") -> int:
    """Print the appendix, then again with the contents' page numbers filled in.

    Until the numbers printed are those found (a line of the contents that grows can move a
    page); the last print is a whole one (tagged, with its outline). The first print takes the
    numbers the last build of this ``kind`` of PDF on this machine found: where they still
    hold, that print is the only one; where none are kept, it is a quicker draft for the
    numbers alone.
    """
    targets = [target for _, target, _ in entries if target]
    kept = _kept(PAGES_KEPT).get(kind)
    numbers: dict | None = kept if isinstance(kept, dict) and sorted(kept) == sorted(targets) \
        else None
    combined, pdf = out / "appendix.html", out / "appendix.pdf"
    for _ in range(3):
        _write_printable(combined, front_for, body, entries, numbers)
        printer.print(combined, pdf, draft=numbers is None)   # a draft: for the numbers
        found, count = _pdf_facts(pdf)
        wanted = {target: found.get(target) for target in targets}
        if wanted == numbers:
            break
        numbers = wanted
    _keep(PAGES_KEPT, {kind: numbers})
    return count


# --- the build -------------------------------------------------------------------------------

#: What a task's "Beyond the task" section, printed in the part after the exercise, says first.
BEYOND_NOTE = ("The end of task {task}'s notebook, printed after the exercise: where it says "
               "\u201cabove\u201d, it points back to task {task}'s own sections.")


@dataclass(frozen=True)
class _Rendered:
    """A finished notebook as the report shows it: its title, HTML page and printed body.

    ``own``: the printed notebook, or for a task with a "Beyond the task" section the part
    before it; ``rest``: that section printed (None: none, or the extras left out).
    """

    title: str
    page: str
    own: str
    rest: str | None


def _rendered(o: Outcome, code: bool, extras: bool) -> _Rendered:
    """Render a finished notebook's page and printed body (:class:`_Rendered`)."""
    title = pages.notebook_title(o.notebook)
    nav = f"<p class='note'><a href='index.html'>{TITLE}: contents</a></p>"
    page = pages.page(title, nav + pages.render_notebook(o.notebook, "collapsed"))
    mode = "shown" if code else "hidden"
    task = _task(o.path.stem)
    if task is not None and task >= EXTRAS_FROM:
        return _Rendered(title, page, _printed(o.notebook, mode), None)
    own, rest = _split_beyond(o.notebook)
    return _Rendered(title, page, _printed(own, mode),
                     _printed(rest, mode) if rest is not None and extras else None)


class _Renderer:
    """Renders each notebook as it finishes, in a thread of its own, while others still run.

    The report's pages then take only writing once the last notebook is done (rendering all
    16 took about 1.1 s of one core there, with the other idle). The run's event loop only
    hands each outcome over; a notebook that failed is not rendered. A rendering that raises
    is dropped here and done again (raising) by the report itself.
    """

    def __init__(self, code: bool, extras: bool):
        from concurrent.futures import ThreadPoolExecutor

        self.code, self.extras = code, extras
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="report-render")
        self.futures = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.pool.shutdown(wait=True, cancel_futures=exc[0] is not None)

    def submit(self, o: Outcome) -> None:
        if o.ok:
            self.futures[o.path] = self.pool.submit(_rendered, o, self.code, self.extras)

    def done(self) -> dict:
        """``{path: _Rendered}`` of the notebooks rendered without an error."""
        return {path: f.result() for path, f in self.futures.items()
                if f.done() and not f.cancelled() and f.exception() is None}


def _printed(nb, mode: str) -> str:
    """A notebook's body for the PDF.

    Tuners in a row as one note (:func:`.pages.merge_widget_notes`), a task's own SI key
    results as a line pointing to the front matter (:func:`.pages.fold_key_tables`); its wide
    tables in parts the text width holds, their column heads breakable at an identifier's
    parts, each cell's numbers kept with their units.
    """
    return pages.units_with_numbers(pages.breakable_heads(pages.split_wide_tables(
        pages.fold_key_tables(pages.merge_widget_notes(pages.render_notebook(nb, mode))))))


def _order(paths, out: Path) -> list[Path]:
    """Longest notebooks first, by the previous build's timings.

    So the parallel run does not end on one long notebook. Without a previous build in
    ``out``, the timings of the last build of any report on this machine (kept in the user's
    cache) serve; without either, the given order.
    """
    previous = _previous_times(out)
    return sorted(paths, key=lambda p: -previous.get(p.name, 0.0))


def _previous_times(out: Path) -> dict:
    """Each notebook's time [s] in the previous build: ``out``'s, else this machine's last."""
    previous = {}
    for kept in (_mapping(user_cache() / TIMINGS_KEPT), _mapping(out / TIMINGS)):
        with contextlib.suppress(ValueError, TypeError):
            previous.update({str(k): float(v) for k, v in kept.items()})
    return previous


#: What the builds on this machine keep in the user's cache (:func:`.params.user_cache`): the
#: notebooks' times (to run the longest first) and the contents' page numbers per kind of PDF
#: (the first print's guess).
TIMINGS_KEPT, PAGES_KEPT = "report-timings.json", "report-pages.json"


def _mapping(path: Path) -> dict:
    """The JSON mapping in ``path`` (empty where there is none, or it is unreadable)."""
    with contextlib.suppress(OSError, ValueError):
        kept = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(kept, dict):
            return kept
    return {}


def _kept(name: str) -> dict:
    """A mapping kept by earlier builds on this machine (:func:`_mapping` of the cache's)."""
    return _mapping(user_cache() / name)


def _keep(name: str, updates: dict) -> None:
    """Merge ``updates`` into the kept mapping ``name``, written whole (or not at all)."""
    path = user_cache() / name
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({**_kept(name), **updates}, indent=1))


def _keep_timings(new: Path, outcomes) -> None:
    """The notebooks' times, in the build and (merged with earlier ones) in the user's cache."""
    times = {o.path.name: round(o.seconds, 2) for o in outcomes}
    (new / TIMINGS).write_text(json.dumps(times, indent=1), encoding="utf-8")
    _keep(TIMINGS_KEPT, times)


class _Progress:
    """A progress bar (tqdm, on a terminal) and a line per finished notebook.

    The line gives the notebook's elapsed time and an estimate of the rest: from the previous
    build's times of the notebooks still to finish (scaled by how this build's finished ones
    compare with theirs), shared by the ``jobs`` running at once; without those times, from
    the mean so far.
    """

    def __init__(self, paths, jobs: int, stream, expected: dict | None = None):
        self.total, self.jobs, self.stream, self.done = len(paths), jobs, stream, 0
        self.left = {p.name for p in paths}
        self.expected = dict(expected or {})
        self.took, self.had = 0.0, 0.0        # this build's and the previous one's, finished
        self.t0 = time.perf_counter()
        tty = getattr(stream, "isatty", lambda: False)()
        self.bar = optional("tqdm").tqdm(total=self.total, file=stream, unit="nb", leave=False,
                                         disable=not tty, dynamic_ncols=True,
                                         bar_format="{l_bar}{bar}| {n}/{total} [{elapsed}]")
        self._say(f"executing {self.total} notebook(s), {jobs} at a time, each in a fresh "
                  f"kernel")

    def estimate(self) -> float:
        """Seconds until the last notebook finishes, as far as can be told now."""
        if self.had > 0 and all(name in self.expected for name in self.left):
            rest = sum(self.expected[name] for name in self.left) * self.took / self.had
            return rest / self.jobs
        elapsed = time.perf_counter() - self.t0
        return elapsed / max(self.done, 1) * len(self.left)

    def _say(self, line: str) -> None:
        if self.bar.disable:
            print(line, file=self.stream, flush=True)
        else:
            self.bar.write(line, file=self.stream)

    def __call__(self, outcome: Outcome) -> None:
        self.done += 1
        name = outcome.path.name
        self.left.discard(name)
        if name in self.expected:
            self.took, self.had = self.took + outcome.seconds, self.had + self.expected[name]
        eta = f", about {self.estimate():.0f} s left" if self.left else ""
        state = "ok" if outcome.ok else "FAILED"
        self._say(f"  {outcome.path.stem:<38} {outcome.seconds:6.1f} s  {state:<6} "
                  f"[{self.done}/{self.total}{eta}]")
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def build_report(out: str | Path = "report", *, in_place: bool = False, force: bool = False,
                 pdf: bool = True, notebooks=None, jobs: int | None = None, code: bool = False,
                 extras: bool = True, paper: str = "a4", browser: str | None = None,
                 as_saved: bool = False, stream=sys.stderr) -> ReportResult:
    """Execute the notebooks and write the appendix; see the module docstring.

    Raises
    ------
    Interrupted
        On SIGINT or SIGTERM (under :func:`.notebooks.handle_signals`): every kernel is killed
        and the partial build removed, the previous report is left as it was.
    SystemExit
        With a one-line message for bad arguments (``--out``, ``--in-place``, ``--paper``).
    """
    t_start = time.perf_counter()
    out = Path(out)
    if paper not in ("a4", "letter"):
        raise SystemExit(f"report --paper: expected 'a4' or 'letter', got {paper!r}")
    if as_saved and in_place:
        raise SystemExit("report: --as-saved runs no notebook, so there is nothing to write "
                         "back with --in-place; give one of them")
    jobs = default_jobs() if jobs is None else jobs
    paths = [Path(p) for p in notebooks] if notebooks else task_notebooks()
    for p in paths:
        if not p.is_file():
            raise SystemExit(f"report: {p}: no such notebook")
    if not extras:
        paths = [p for p in paths if (_task(p.stem) or 0) < EXTRAS_FROM]
    if in_place:
        _committed_check(paths, force)
    new = _new_folder(out)
    result = ReportResult(out)
    try:
        # the notebooks' kernels and the front page compute each part of the key results once
        with keyres.shared(new / SHARE_DIR):
            _build(new, out, paths, result, in_place=in_place, pdf=pdf, jobs=jobs, code=code,
                   extras=extras, paper=paper, browser=browser, as_saved=as_saved,
                   stream=stream)
        (new / MARKER).write_text("written by python -m nutrunner_lib report\n")
        _swap(new, out)
    finally:
        if new.exists():
            shutil.rmtree(new, ignore_errors=True)
    result.pages = [(stem, out / page.name, title) for stem, page, title in result.pages]
    if result.pdf is not None:
        result.pdf = out / result.pdf.name
    result.seconds["total"] = time.perf_counter() - t_start
    return result


def _saved(path: Path) -> Outcome:
    """A notebook as saved, as the outcome of a run: failed if a cell was not run or raised."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    for number, cell in enumerate((c for c in nb.cells if c.cell_type == "code"), 1):
        error = next((o for o in cell.get("outputs", []) if o.get("output_type") == "error"),
                     None)
        if error is not None:
            return Outcome(path, None, f"code cell {number} raised {error.get('ename')}: "
                           f"{error.get('evalue')} (as saved)", 0.0)
        if cell.source.strip() and cell.get("execution_count") is None:
            return Outcome(path, None, f"code cell {number} was not run (as saved); run the "
                           "notebook, or build without --as-saved", 0.0)
    return Outcome(path, nb, None, 0.0)


def _stale(found: dict, data: dict) -> str | None:
    """How a saved notebook's answers depart from the current design's key results, if they do.

    ``found`` is :func:`.answers.collect` of the notebook, ``data`` the key results and the
    entries of ``data/`` (SI) that answers may quote.
    """
    differ = []
    for a in found["answers"]:
        saved, now = a["value_si"], data.get(a["key"])
        if a["key"] is None or isinstance(saved, str) or (saved is None and now is None):
            continue
        if saved is not None and now is not None:
            saved, now = (np.atleast_1d(np.asarray(v, float)) for v in (saved, now))
            if saved.shape == now.shape and np.allclose(saved, now, rtol=1e-6,
                                                        atol=a["zero_below"]):
                continue
        # a value against another, or against none (a target reached in one design only)
        shown_now = "none" if now is None else ", ".join(
            answers.number(v * a["scale"]) for v in np.atleast_1d(now)) + f" {a['unit']}".rstrip()
        differ.append(f"{a['key']} is {a['shown']} as saved, {shown_now} now")
    if not differ:
        return None
    more = f"; and {len(differ) - 3} more" if len(differ) > 3 else ""
    return (f"stale: its answers are not those of the current design ({'; '.join(differ[:3])}"
            f"{more}); run it again, or build without --as-saved")


def _start_printer(stack: contextlib.ExitStack, paths, *, pdf: bool, browser, paper: str,
                   run_notebooks: bool):
    """The PDF's browser, started before the notebooks run: ``(printer, why there is none)``.

    Starting Chromium takes about 1.5 s; the notebooks' kernel parent, for its imports, about
    3-4 s of one core before the first kernel, while the other core waits. So the parent is
    started first (the run then finds it kept), and the browser meanwhile; it waits, idle,
    until the notebooks are done. Both end with ``stack``.
    """
    if not pdf:
        return None, None
    try:
        executable = find_browser(browser)
    except BrowserNotFound as exc:
        return None, exc
    if run_notebooks and paths:
        stack.enter_context(kernel_parent_for(paths))
    footer = html.escape(f"{TITLE} · commit {_short_commit()}")
    return stack.enter_context(Printer(executable, paper, footer)), None


def _build(new, out, paths, result, *, pdf, browser, paper, as_saved, **rest) -> None:
    with contextlib.ExitStack() as stack:
        printer, no_browser = _start_printer(stack, paths, pdf=pdf, browser=browser,
                                             paper=paper, run_notebooks=not as_saved)
        _build_with(new, out, paths, result, pdf=pdf, printer=printer, no_browser=no_browser,
                    paper=paper, as_saved=as_saved, **rest)


def _build_with(new, out, paths, result, *, in_place, pdf, printer, no_browser, jobs, code,
                extras, paper, as_saved, stream) -> None:
    t0 = time.perf_counter()
    rendered = {}            # path -> _Rendered, as each notebook finished
    if as_saved:
        outcomes = [_saved(p) for p in paths]
    else:
        progress = _Progress(paths, min(jobs, max(1, len(paths))), stream,
                             expected=_previous_times(out))
        with _Renderer(code, extras) as renderer:
            try:
                outcomes = execute_all(_order(paths, out), jobs,
                                       on_done=lambda o: (progress(o), renderer.submit(o)),
                                       log_dir=new)
            finally:
                progress.close()
        rendered = renderer.done()
        outcomes.sort(key=lambda o: paths.index(o.path))
        _keep_timings(new, outcomes)
        for log in new.glob("*.kernel.log"):
            log.unlink()
    # with the pages' rendering, which runs while the notebooks do
    result.seconds["notebooks"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    bodies, titles, entries = [], {}, []
    part_done = False
    beyond = []                  # the tasks' "Beyond the task" sections, for the second part
    extras_bodies = []
    for o in outcomes:
        task = _task(o.path.stem)
        is_extra = task is not None and task >= EXTRAS_FROM
        if is_extra and not part_done:
            entries.append(("part", "", "Beyond the exercise"))
            part_done = True
        if not o.ok:
            result.failures.append((o.path.name, o.error))
            entries.append(("failed", o.path.stem, f"{o.path.stem}: FAILED ({o.error})"))
            continue
        if in_place:
            write_atomic(o.path, notebook_text(o.notebook))
        r = rendered.get(o.path) or _rendered(o, code, extras)
        title = r.title
        if task is not None:
            titles[task] = title
        page = new / f"{o.path.stem}.html"
        page.write_text(r.page, encoding="utf-8")
        result.pages.append((o.path.stem, page, title))
        entries.append(("task", o.path.stem, title))
        if is_extra:
            extras_bodies.append(f"<section class='task' id='{o.path.stem}'>{r.own}</section>")
            continue
        bodies.append(f"<section class='task' id='{o.path.stem}'>{r.own}</section>")
        if r.rest is not None:
            # printed pages away from the task: its "above" and "the table above" point back
            beyond.append(f"<div class='beyond' id='{o.path.stem}-beyond'>"
                          f"<div class='beyond-head'><h2>{html.escape(title)}: beyond the "
                          f"task</h2><p class='note'>{BEYOND_NOTE.format(task=task)}</p></div>"
                          f"{r.rest}</div>")
    if extras and (beyond or extras_bodies):
        if not part_done:
            entries.append(("part", "", "Beyond the exercise"))
        # the part's line in the contents leads to its head (key results, tasks' studies)
        entries = [("part", PART_ID, t) if k == "part" else (k, t_, t)
                   for k, t_, t in entries]
        bodies.append(f"<section class='task' id='{PART_ID}'><div class='part'>Beyond "
                      "the exercise</div>" + EXTRAS_KEYS + "".join(beyond) + "</section>")
        bodies += extras_bodies
    result.seconds["pages"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    P = load()
    # the studies' key results (seconds each) only for the study notebooks in this report
    shown = {f"task{_task(o.path.stem):02d}" for o in outcomes if _task(o.path.stem)}
    try:
        data = keyres.compute(P, studies=sorted(shown & set(keyres.STUDIES)) if extras else False)
    except Exception as exc:                 # noqa: BLE001 - named in the report, not hidden
        # a design the notebooks ran with but the key results cannot be computed for: the
        # report is still written, with the key results of tasks 1-5, and says what failed
        result.failures.append(("key results", f"{type(exc).__name__}: {exc}"))
        data = keyres.compute(P, drivetrain=False)
    (new / "results.json").write_text(keyres.as_json(data), encoding="utf-8")
    result.seconds["results"] = time.perf_counter() - t2
    run = "each run top to bottom in a fresh kernel by this report"
    found = [answers.collect(o.notebook) for o in outcomes if o.ok]
    if as_saved and any(name == "key results" for name, _ in result.failures):
        run = ("as saved: this report ran none of them, and their answers could not be compared "
               "with the current design (its key results failed)")
    elif as_saved:               # saved outputs of another design would contradict the front
        unchecked, differ = [], 0
        # an answer may quote a key result or an entry of data/ (gear.n_stage)
        quoted = {**data["parameters"], **data["results"]}
        for o, f in zip([o for o in outcomes if o.ok], found, strict=True):
            stale = _stale(f, quoted)
            if stale:
                result.failures.append((o.path.name, stale))
                differ += 1
            if not any(a["key"] for a in f["answers"]):
                unchecked.append(o.path.stem)
        run = ("as saved: this report ran none of them; the answers that quote a key result "
               "were compared with the current design, "
               + ("and all agree" if not differ else
                  f"and those of {differ} notebook{'s' * (differ > 1)} differ (under What "
                  "failed)")
               + (f"; {', '.join(unchecked)} quote no key result, so nothing checks that "
                  "their answers are this design's" if unchecked else ""))
    # the checks every notebook printed, counted for the cover (as run, or as saved)
    tallied = chk.tally({_task(o.path.stem): chk.collect(o.notebook) for o in outcomes
                         if o.ok and _task(o.path.stem)})
    prov = dict(_provenance(), run=run, checks=tallied)
    front_entries = ([("front", "answers-title", "Answers")]
                     if any(r["answers"] for r in found) else []) + \
        [("front", "key-results-title", "Key results"),
         ("front", "parameters-title", "Parameters")] + entries
    extras_table = _key_results_html(data, titles, extras, part="extras")
    elasticities = any(k.startswith(keyres.ELASTICITY) for k in data["results"])
    # a part without key results of its own (tasks 14, 15 alone) has no such section
    extras_keys = ("<section class='extras-keys' id='extras-key-results'><h2>Key results "
                   "beyond the exercise</h2>"
                   + ("<p>Of task 16's elasticities only each result's largest; all of them "
                      "are in <code>results.json</code>.</p>" if elasticities else "")
                   + f"{extras_table}</section>") if extras_table else ""
    bodies = [b.replace(EXTRAS_KEYS, extras_keys) for b in bodies]
    head = f"<section class='task' id='{PART_ID}'>"
    if extras and not extras_keys and not beyond and extras_bodies:
        # nothing to put under the part's own head: its label opens the first notebook of the
        # part instead of standing alone on a page
        bodies.remove(next(b for b in bodies if b.startswith(head)))
        first = bodies.index(extras_bodies[0])
        tag_end = bodies[first].index(">") + 1
        bodies[first] = (bodies[first][:tag_end] + f"<div class='part' id='{PART_ID}'>Beyond the "
                         "exercise</div>" + bodies[first][tag_end:])

    def front(contents):
        return _front_html(prov, contents, data, P, titles, result.failures, extras, found)

    index_entries = [(k, t if k == "part" else f"{t}.html" if k == "task" else t, title)
                     for k, t, title in entries]
    index_contents = "<ol class='contents'>" + "".join(
        f"<li class='part-line'>{html.escape(title)}</li>" if k == "part" else
        f"<li class='failed'>{html.escape(title)}</li>" if k == "failed" else
        f"<li><a href='{html.escape(t)}'>{html.escape(title)}</a></li>"
        for k, t, title in index_entries) + "</ol>"
    # the index (HTML) shows the part beyond the exercise's key results in its front matter;
    # the PDF shows them at the head of that part
    index_front = _front_html(prov, index_contents, data, P, titles, result.failures, extras,
                              found, extras_keys if extras else "")
    (new / "index.html").write_text(pages.page(f"{TITLE}: report appendix", index_front,
                                               FRONT_CSS), encoding="utf-8")
    if not pdf:
        return
    t3 = time.perf_counter()
    body = pages.number_figures("".join(bodies))
    if printer is None:
        # the printable whole is still written: any browser's print dialog makes a PDF of it
        # (without the contents' page numbers)
        _write_printable(new / "appendix.html", front, body, front_entries, None)
        result.pdf_note = f"PDF skipped: {no_browser}"
        return
    result.pdf_pages = _print_pdf(new, front, body, front_entries, printer,
                                  kind=pdf_kind(paper, code, extras))
    result.pdf = new / "appendix.pdf"
    result.seconds["pdf"] = time.perf_counter() - t3     # the browser started before the notebooks


def main(args) -> int:
    """``python -m nutrunner_lib report``: build and say where the report is.

    Exit status 1 if a notebook failed, 130 or 143 if interrupted (SIGINT, SIGTERM).
    """
    try:
        with handle_signals():
            res = build_report(args.out, in_place=args.in_place, force=args.force,
                               as_saved=args.as_saved,
                               pdf=not args.no_pdf, notebooks=args.notebooks or None,
                               jobs=args.jobs, code=args.code, extras=not args.no_extras,
                               paper=args.paper, browser=args.browser)
    except Interrupted as exc:
        print(f"report interrupted ({signal.Signals(exc.signum).name}): every kernel was "
              f"stopped and {args.out} was left as it was", file=sys.stderr)
        return exc.exit_code
    print(f"report written to {res.out}/index.html ({len(res.pages)} pages, "
          f"{res.seconds['total']:.0f} s)")
    if res.pdf:
        print(f"PDF: {res.pdf} ({res.pdf_pages} pages)")
    elif res.pdf_note:
        print(res.pdf_note)
    for name, msg in res.failures:
        print(f"FAILED {name}: {msg}", file=sys.stderr)
    return 1 if res.failures else 0
