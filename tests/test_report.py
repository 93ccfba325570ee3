"""The report appendix, built once for the whole module from the committed notebooks.

One build (``python -m nutrunner_lib report --as-saved``) is shared by every check of its pages
and PDF. It runs no notebook: nbval runs each of them in this same suite and fails where a
re-run would not reproduce the committed outputs, so the pages of a build that runs them
would be these. The stale-check of ``--as-saved`` finds none here (the committed answers are
those of the committed design). What only a build that runs the notebooks shows (its progress,
no kernel warnings, notebooks left untouched) is checked on small notebooks of its own.
"""
import base64
import hashlib
import json
import os
import re
import subprocess
import sys
import time
from html import escape, unescape
from html.parser import HTMLParser
from pathlib import Path

import pytest

from nutrunner_lib.display.plotting import STYLE
from nutrunner_lib.params import CACHE_ENV
from nutrunner_lib.studies import results as keyres
from nutrunner_lib.workbook import pages as pg
from nutrunner_lib.workbook.browser import BrowserNotFound, find_browser
from nutrunner_lib.workbook.pages import PRINT_SCALE
from nutrunner_lib.workbook.report import (
    BEYOND_NOTE,
    EXTRAS_FROM,
    PART_ID,
    _destinations,
    pdf_kind,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pdf_pages  # noqa: E402

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
TASKS = sorted(NOTEBOOKS.glob("task*.ipynb"))
A4 = (595.28, 841.89)            # [pt]
FRONT_AND_EXERCISE_PAGES = 70    # tasks 1-12 and the front matter, at most
TOTAL_PAGES = 100                # with the part beyond the exercise


def _browser():
    try:
        return find_browser()
    except BrowserNotFound:
        return None


BROWSER = _browser()
needs_browser = pytest.mark.skipif(BROWSER is None, reason="no Chromium-based browser found "
                                   "(the PDF and the browser checks need one)")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The one build every check reads: as saved, its first print with stale page numbers.

    A rebuild starts from the contents' page numbers the last build found (kept in the
    workbook's cache); here they are all off by one, as if every task had moved, so the build
    must print again with the right ones (the contents test then checks them).
    """
    out = tmp_path_factory.mktemp("report") / "report"
    cache = tmp_path_factory.mktemp("cache")
    targets = ["answers-title", "key-results-title", "parameters-title", PART_ID,
               *(nb.stem for nb in TASKS)]
    (cache / "report-pages.json").write_text(json.dumps(
        {pdf_kind("a4", False, True): {t: k + 2 for k, t in enumerate(targets)}}))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "nutrunner_lib", "report", "--as-saved",
                           "--out", str(out)],
                          capture_output=True, text=True, timeout=1200, cwd=ROOT,
                          env={**os.environ, CACHE_ENV: str(cache)})
    seconds = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {"out": out, "proc": proc, "seconds": seconds, "cache": cache, "guessed": targets}


@pytest.fixture(scope="module")
def pdf(report):
    path = report["out"] / "appendix.pdf"
    if not path.exists():
        pytest.skip("no PDF: " + report["proc"].stdout[-300:])
    return {"path": path, "pages": pdf_pages.read(path), "dest": _destinations(path)}


def _html_pages(out):
    return [out / "index.html", *sorted(out.glob("task*.html")), out / "appendix.html"]


# --- the command and its pages ---------------------------------------------------------------

def test_quiet_progress_with_times_and_notebooks_untouched(tmp_path):
    # a build that runs its notebooks: three small ones, two at once, each in a fresh kernel
    made = []
    for k, code in enumerate(("import os\nprint(os.getpid())", "import os\nprint(os.getpid())",
                              "import time\ntime.sleep(0.5)"), 1):
        nb = {"cells": [{"cell_type": "markdown", "metadata": {}, "source": f"# Task {k}: small"},
                        {"cell_type": "code", "metadata": {}, "source": code, "outputs": [],
                         "execution_count": None}],
              "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3",
                                          "language": "python"}},
              "nbformat": 4, "nbformat_minor": 5}
        path = tmp_path / f"task0{k}_small.ipynb"
        path.write_text(json.dumps(nb), encoding="utf-8")
        made.append(path)
    before = {p: p.read_bytes() for p in made}
    proc = subprocess.run([sys.executable, "-m", "nutrunner_lib", "report", "--no-pdf",
                           "--jobs", "2", "--out", str(tmp_path / "out"), *map(str, made)],
                          capture_output=True, text=True, timeout=600, cwd=ROOT)
    err = proc.stderr
    assert proc.returncode == 0, err[-3000:]
    assert "WARNING" not in err and "IPKernelApp" not in err and "Traceback" not in err, err
    for path in made:
        assert re.search(rf"{path.stem}\s+\d+\.\d s\s+ok", err), path.stem
    assert "s left]" in err
    assert {p: p.read_bytes() for p in made} == before          # run on copies
    pids = {re.search(r"<pre[^>]*>\s*(\d+)", (tmp_path / "out" / f"{p.stem}.html").read_text())
            .group(1) for p in made[:2]}
    assert len(pids) == 2                                         # a kernel each
    cover = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "each run top to bottom in a fresh kernel" in cover


def test_as_saved_runs_nothing_and_says_so(report):
    assert "s left]" not in report["proc"].stderr and "FAILED" not in report["proc"].stderr
    cover = (report["out"] / "index.html").read_text(encoding="utf-8")
    assert "as saved: this report ran none of them" in cover and "What failed" not in cover
    # the data every number comes from: the committed files, with their contents' digests
    data = re.search(r"<dt>Data</dt><dd>([^<]*)</dd>", cover).group(1)
    for name in ("parameters.toml", "design.toml"):
        digest = hashlib.sha256((ROOT / "data" / name).read_bytes()).hexdigest()[:12]
        assert f"data/{name} (" in data and f"sha256 {digest}" in data, data
    # the notebooks whose answers quote no key result cannot be checked, and are named
    assert "were compared with the current design, and all agree;" in cover
    unchecked = re.search(r"; ([^;]*) quote no key result", cover).group(1).split(", ")
    assert unchecked == ["task01_dc_motor_models", "task13_tightening_strategies",
                         "task14_constrained_tuning", "task15_gear_ratio_explorer",
                         "task16_sensitivity"]


def test_every_task_page_has_its_title_and_figures(report):
    out = report["out"]
    import nbformat
    for nb_path in TASKS:
        page = out / f"{nb_path.stem}.html"
        text = page.read_text(encoding="utf-8")
        title = pg.notebook_title(nbformat.read(nb_path, as_version=4))
        assert title.startswith("Task ")
        assert re.search(r"<title>(.*?)</title>", text).group(1) == pg.html.escape(title)
        assert "data:image/png;base64" in text, page.name
        assert "application/vnd.jupyter.widget-view+json" not in text
        assert "<details class='code'>" in text          # code collapsible
    first = (out / "task01_dc_motor_models.html").read_text(encoding="utf-8")
    assert first.count("<math") > 10 and "$\\omega$" not in first


def test_each_task_printed_after_the_exercise_says_where_its_above_points(report):
    """A task's "Beyond the task" section is printed in the second part, pages after the task:
    it says so first, naming the task its "above" points back to."""
    text = (report["out"] / "appendix.html").read_text(encoding="utf-8")
    parts = re.findall(r"<div class='beyond' id='task(\d+)_[^']*'><div class='beyond-head'>"
                       r"<h2>[^<]*</h2><p class='note'>([^<]*)</p></div>", text)
    assert len(parts) >= 5, parts
    for task, note in parts:
        assert unescape(note) == BEYOND_NOTE.format(task=int(task)), note


def test_sympy_results_are_mathematics_not_tuples(report):
    for stem in ("task01_dc_motor_models", "task06_rundown_model", "task11_operator_model"):
        text = (report["out"] / f"{stem}.html").read_text(encoding="utf-8")
        assert "Eq(" not in text and "Derivative(" not in text and "Matrix([" not in text, stem
        assert "<mtable>" in text, stem                   # matrices as MathML tables
    for page in _html_pages(report["out"]):                # no formula left as TeX source
        text = page.read_text(encoding="utf-8")
        assert "$$" not in text and "\\dfrac" not in text, page.name


def test_no_markers_anchors_or_test_only_lines(report):
    for page in _html_pages(report["out"]):
        text = page.read_text(encoding="utf-8")
        assert "NBVAL" not in text and "¶" not in text and "(reason:" not in text, page.name
    # the printed appendix without --code: no code printed (--code is test_report_parts')
    assert "<pre class='code'>" not in (report["out"] / "appendix.html").read_text(
        encoding="utf-8")


def test_tasks_key_tables_print_as_pointers_to_the_front_matter_where_it_lists_them(report):
    """Printed, a task of the exercise points to the front matter for its key results instead of
    repeating them in SI; every key of those tables is in the front matter (key results or
    parameter table); the task's HTML page keeps its table."""
    out = report["out"]
    printed = (out / "appendix.html").read_text(encoding="utf-8")
    front = (out / "index.html").read_text(encoding="utf-8")
    folded = 0
    for page in sorted(out.glob("task*.html")):
        task = int(page.name[4:6])
        text = page.read_text(encoding="utf-8")
        caption = f"Key results: task{task:02d} (SI)"
        if caption not in text:
            continue
        if task <= pg.LAST_FRONT_TASK:
            folded += 1
            assert caption not in printed, page.name
            assert escape(pg.KEYS_NOTE.format(task=task)) in printed, page.name
            table = text[text.index(caption):text.index("</table>", text.index(caption))]
            keys = re.findall(r"<td>(task\d\d\.[\w.]+)</td>", table)
            assert keys and all(f"data-key='{k}'" in front for k in keys), page.name
        else:
            assert caption in printed, page.name
    assert folded >= 10


def test_the_cover_counts_the_checks_the_notebooks_print(report):
    """The cover's Checks line: every check line of the notebooks, as committed all passed."""
    import nbformat

    from nutrunner_lib.display import checks as chk
    total = sum(len(chk.collect(nbformat.read(nb, as_version=4))) for nb in TASKS)
    front = (report["out"] / "index.html").read_text(encoding="utf-8")
    assert total > 50
    assert f"<dd id='checks-tally'>all {total} checks the notebooks print passed</dd>" in front


class _Refs(HTMLParser):
    """Every reference a page makes: (tag, attribute, value)."""

    def __init__(self):
        super().__init__()
        self.refs, self.tags, self.csp = [], [], None

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        attrs = dict(attrs)
        if tag == "meta" and attrs.get("http-equiv", "").lower() == "content-security-policy":
            self.csp = attrs.get("content")
        for name in ("src", "href", "data", "poster", "srcset", "action"):
            if attrs.get(name):
                self.refs.append((tag, name, attrs[name]))


def test_pages_are_offline_and_inert(report):
    for page in _html_pages(report["out"]):
        text = page.read_text(encoding="utf-8")
        parser = _Refs()
        parser.feed(text)
        assert parser.csp and "default-src 'none'" in parser.csp, page.name
        assert "script-src" not in parser.csp                # falls back to 'none'
        assert "script" not in parser.tags and "link" not in parser.tags, page.name
        for tag, name, value in parser.refs:
            if tag == "a" and name == "href":                 # a plain link in text is fine
                continue
            assert value.startswith("data:") or not re.match(r"^([a-z]+:)?//", value), (
                page.name, tag, value)
        assert not re.search(r"@import|url\((?!['\"]?data:)", text), page.name
        assert not re.search(r"\son[a-z]+\s*=", text), page.name   # no event handlers


def _number_texts(html_table: str):
    cells = re.findall(r"<td class='num'>(.*?)</td>", html_table)
    for cell in cells:
        yield from re.findall(r"[−-]?\d+(?:\.\d+)?(?:·10[⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+)?", cell)


def _significant(number: str) -> int:
    mantissa = number.split("·")[0].lstrip("−-")
    digits = mantissa.replace(".", "").lstrip("0")
    if "." not in mantissa:
        digits = digits.rstrip("0")                           # 10370: 4 digits
    return len(digits)


_SUP = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")


def _parse(number: str) -> float:
    mantissa, _, exponent = number.partition("·10")
    value = float(mantissa.replace("−", "-"))
    return value * 10 ** int(exponent.translate(_SUP)) if exponent else value


def test_front_tables_in_engineering_units_to_four_digits(report):
    index = (report["out"] / "index.html").read_text(encoding="utf-8")
    tables = re.findall(r"<table id='(key-results|parameters)'.*?</table>", index, re.S)
    assert len(tables) == 2
    for table in re.findall(r"<table id='(?:key-results|parameters)'.*?</table>", index, re.S):
        numbers = list(_number_texts(table))
        assert len(numbers) > 50
        too_long = [n for n in numbers if _significant(n) > 4]
        assert not too_long, too_long
    # every result is shown, in its display unit, agreeing with the raw SI number
    data = json.loads((report["out"] / "results.json").read_text())
    rows = dict(re.findall(r"<tr data-key='([^']+)'><td>.*?</td><td>.*?</td>"
                           r"<td class='num'>(.*?)</td>", index))
    top = {f"{keyres.ELASTICITY}{r}.{inp}" for r, (inp, _e) in
           keyres.top_drivers(data["results"]).items() if inp is not None}
    for key, value in data["results"].items():
        if key.startswith(keyres.ELASTICITY) and key not in top:
            assert key not in rows, key      # only each result's largest is shown
            continue
        assert key in rows, key
        if isinstance(value, list) or key.endswith(".reached"):
            continue
        info = keyres.key_info(key)
        shown = rows[key]
        if shown.startswith("&lt;"):
            assert abs(value) < keyres.TINY, key
            continue
        first = next(iter(re.findall(r"[−-]?\d+(?:\.\d+)?(?:·10[⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+)?", shown)))
        assert _parse(first) == pytest.approx(value / info.factor(), rel=6e-4, abs=1e-12), key
    assert "none (no mode is damped less than" in rows["task06.f_osc"]
    assert "rpm" in rows["task02.omega_no_load"]
    # results.json stays raw SI: the numbers of `results --json`
    assert data["results"]["task10.stress_friction"] > 1e8          # Pa, not MPa
    assert "0.043500000000000004" not in index and "2818300604" not in index


def test_estimates_marked_in_the_parameter_table(report):
    index = (report["out"] / "index.html").read_text(encoding="utf-8")
    table = re.search(r"<table id='parameters'.*?</table>", index, re.S).group(0)
    assert table.count("class='estimate'") >= 10
    assert "estimate E1" in table and "battery.mass" in index


# --- the PDF ---------------------------------------------------------------------------------

@needs_browser
def test_pdf_is_a4_and_within_the_page_bounds(pdf):
    pages = pdf["pages"]
    assert all(abs(p.width - A4[0]) < 1 and abs(p.height - A4[1]) < 1 for p in pages)
    first_extra = min(v for k, v in pdf["dest"].items()
                      if re.match(r"task(\d+)_", k) and int(k[4:6]) >= EXTRAS_FROM)
    part = pdf["dest"][PART_ID]            # the part opens with the tasks' own studies
    assert part <= first_extra
    assert part - 1 <= FRONT_AND_EXERCISE_PAGES, part
    assert pdf["pages"][part - 1].body_text.startswith("BEYOND THE EXERCISE")
    assert len(pages) <= TOTAL_PAGES


@needs_browser
def test_pdf_footer_numbers_pages_and_names_the_commit(pdf):
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    n = len(pdf["pages"])
    for p in pdf["pages"]:
        assert f"{p.number} / {n}" in p.footer_text.replace("\n", " "), p.number
        assert commit in p.footer_text


@needs_browser
def test_pdf_text_reads_as_typed_without_ligatures(pdf):
    """No "ff", "fi", "fl" printed as one glyph: the text copied from the PDF is the text
    written (a commit such as 98cffad, "stiffness"), as text extraction and search see it."""
    for p in pdf["pages"]:
        for text in (p.body_text, p.footer_text):
            found = re.findall("[\ufb00-\ufb06]", text)
            assert not found, (p.number, found, text[:200])
    words = " ".join(p.body_text for p in pdf["pages"])
    assert "stiffness" in words and "first" in words


@needs_browser
def test_pdf_has_no_blank_or_near_empty_pages(pdf):
    starts = sorted(set(pdf["dest"][k] for k in pdf["dest"]
                        if k.startswith("task") or k.endswith("-title") or k == PART_ID))
    last_of_section = {s - 1 for s in starts} | {len(pdf["pages"])}
    for p in pdf["pages"]:
        assert p.body_text.strip() or p.images, f"page {p.number} is blank"
        if p.number not in last_of_section:
            assert p.fill >= 0.25, f"page {p.number} is only {p.fill:.0%} full"


#: The smallest fraction of its natural size a figure may print at: its 9 pt tick labels at
#: 5 pt, the 10 pt labels of task 3's block diagram (the widest figure) at 5.5 pt.
MIN_FIGURE_SCALE = 0.55


@needs_browser
def test_pdf_figures_print_at_one_legible_scale(pdf):
    """Every figure prints at pages.PRINT_SCALE of its natural size (its pixels at the
    workbook's dpi), smaller only where the text width or half a page bounds it, and never
    below MIN_FIGURE_SCALE; a figure too tall for that is drawn in columns."""
    dpi = STYLE["figure.dpi"]
    scales = sorted(w_pt / (px / dpi * 72) for p in pdf["pages"] for w_pt, px in p.figures)
    assert len(scales) >= 30, scales
    assert scales[0] >= MIN_FIGURE_SCALE, scales[:5]
    assert scales[-1] <= PRINT_SCALE * 1.01, scales[-5:]
    assert scales[len(scales) // 2] >= PRINT_SCALE * 0.99       # most at the one scale


@needs_browser
def test_every_figure_prints_with_its_number(pdf):
    """Each figure prints with "Fig. <task>.<k>" on its page, for a grader to cite: one number
    per figure, 1, 2, ... within each task (its part beyond the exercise continuing them)."""
    seen = {}
    for p in pdf["pages"]:
        labels = re.findall(r"Fig\.\s*(\d+)\.(\d+)", p.body_text)
        assert len(labels) == len(p.figures), (p.number, labels, len(p.figures))
        for task, k in labels:
            seen.setdefault(int(task), []).append(int(k))
    assert sum(map(len, seen.values())) >= 30, seen
    assert all(ks == list(range(1, len(ks) + 1)) for ks in seen.values()), seen


def test_figures_are_drawn_at_the_workbook_dpi(report):
    """The scale above assumes the workbook's dpi: every figure of the pages declares it."""
    pngs = [b64 for page in sorted(report["out"].glob("task*.html"))
            for b64 in re.findall(r"src='data:image/png;base64,([^']+)'",
                                  page.read_text(encoding="utf-8"))]
    assert pngs
    for b64 in pngs:
        png = base64.b64decode(b64[:4096])
        width_mm, _ = pg.png_size(png)
        pixels = int.from_bytes(png[16:20], "big")
        assert pixels / width_mm * 25.4 == pytest.approx(STYLE["figure.dpi"], rel=1e-3)


def test_printed_tables_have_at_most_eight_columns(report):
    """A table wider than the text width holds without breaking its numbers prints as parts."""
    html = (report["out"] / "appendix.html")
    if not html.exists():
        pytest.skip("no PDF was printed")
    for table in re.findall(r"<table\b.*?</table>", html.read_text(encoding="utf-8"), re.S):
        head = re.search(r"<tr\b.*?</tr>", table, re.S)
        if head and "colspan" not in table:
            assert len(re.findall(r"<t[hd]\b", head.group(0))) <= pg.MAX_PRINT_COLUMNS, \
                table[:300]


@needs_browser
def test_pdf_text_is_at_least_10_pt(pdf):
    """Body text, tables and output are 10 pt or more; what is smaller is the sub- and
    superscripts of formulas and symbols, and the 9 pt footer (not counted).
    """
    total, large = 0, 0
    for p in pdf["pages"]:
        if not p.sizes:
            continue
        chars = sum(p.sizes.values())
        body = sum(c for size, c in p.sizes.items() if size >= 9.95)
        assert p.sizes.most_common(1)[0][0] >= 9.95, (p.number, p.sizes.most_common(4))
        assert body >= 0.7 * chars, (p.number, p.sizes.most_common(4))
        total, large = total + chars, large + body
    assert large >= 0.9 * total


@needs_browser
def test_pdf_contents_give_the_right_page_numbers(report, pdf):
    html = (report["out"] / "appendix.html").read_text(encoding="utf-8")
    listed = dict(re.findall(r"<a href='#([^']+)'>[^<]*</a><span class='leader'></span>"
                             r"<span class='page'>(\d+)</span>", html))
    assert len(listed) == len(TASKS) + 4   # and answers, key results, parameters, the part
    assert {"answers-title", "key-results-title", "parameters-title", PART_ID} <= set(listed)
    for target, page in listed.items():
        assert pdf["dest"][target] == int(page), target
    # the stale guess had exactly these targets (so the build took it, and printed again) and
    # the numbers found are kept for the next build
    assert sorted(report["guessed"]) == sorted(listed)
    kept = json.loads((report["cache"] / "report-pages.json").read_text())
    assert kept[pdf_kind("a4", False, True)] == {t: int(p) for t, p in listed.items()}
    # each task starts a page under its own title
    for nb in TASKS:
        start = pdf["pages"][pdf["dest"][nb.stem] - 1]
        assert re.match(r"(BEYOND THE EXERCISE)?Task \d+", start.body_text), nb.stem


@needs_browser
def test_lead_ins_stay_with_what_they_lead_to(pdf):
    """A paragraph that ends with a colon introduces what follows (a figure, a table, an
    output): the page does not end on it. Without the lead-in rule 12 pages did; one long
    lead-in still breaks inside itself."""
    ends = [[line for line in p.body_text.splitlines() if line.strip()][-1]
            for p in pdf["pages"] if p.body_text.strip()]
    on_lead_in = [line[-60:] for line in ends if line.rstrip().endswith(":")]
    assert len(on_lead_in) <= 2, on_lead_in


@needs_browser
def test_a_part_beyond_its_task_starts_on_the_page_of_its_head(report, pdf):
    """The head of a task's part beyond it (its title and the note on where "above" points)
    is printed whole and on the page where the part's text begins: before the rule, the head
    of task 9's ended a page, its note broken across two."""
    heads = (report["out"] / "appendix.html").read_text(encoding="utf-8").count(
        "<div class='beyond-head'>")
    found = sum(len(re.findall(r"beyondthetaskTheendoftask", _squeezed(p.body_text)))
                for p in pdf["pages"])
    assert heads >= 5 and found == heads, (heads, found)    # each head's title and note meet
    for k, page in enumerate(pdf["pages"]):
        body = _squeezed(page.body_text)
        for m in re.finditer(r"beyondthetaskTheendoftask(\d+)'snotebook", body):
            rest = body[m.end():]
            note = _squeezed(BEYOND_NOTE.format(task=int(m.group(1))))
            assert note[note.index("notebook") + len("notebook"):] in rest, (k + 1, m.group(1))
            after = rest[rest.index("ownsections.") + len("ownsections."):]
            assert len(after) > 40, (k + 1, "the head ends its page")


def _squeezed(text: str) -> str:
    """Text without any white space: as the page's extracted text and the HTML both read."""
    return re.sub(r"\s+", "", text)


def _html_text(fragment: str) -> str:
    """The text an HTML fragment shows, squeezed (:func:`_squeezed`)."""
    return _squeezed(unescape(re.sub(r"<[^>]+>", "", fragment)))


@needs_browser
def test_no_page_ends_with_a_tables_head(report, pdf):
    """A table's head row is printed with its first rows, never alone at a page's foot (the
    reader would turn the page to a table without its head). Without the rule, the heads of
    four tables ended pages (tasks 9 and 10, and beyond the exercise)."""
    printed = (report["out"] / "appendix.html").read_text(encoding="utf-8")
    heads = {_html_text(h) for h in re.findall(r"<thead>(.*?)</thead>", printed, re.S)}
    assert len(heads) > 20
    ends = [(p.number, h) for p in pdf["pages"] for h in heads
            if _squeezed(p.body_text).endswith(h)]
    assert not ends, ends


def _last_rows_alone(printed: str, pages) -> list:
    """The tables whose last row starts a page alone: ``[(page, the row's text)]``.

    Such a row follows its table's second-to-last row at the foot of the page before; the
    continued table may repeat its head first.
    """
    bodies = [_squeezed(p.body_text) for p in pages]
    alone = []
    for table in re.findall(r"<table[ >].*?</table>", printed, re.S):
        head = re.search(r"<thead>(.*?)</thead>", table, re.S)
        head = _html_text(head.group(1)) if head else ""
        body = re.search(r"<tbody>(.*?)</tbody>", table, re.S)
        rows = [_html_text(r) for r in re.findall(r"<tr[ >].*?</tr>", body.group(1), re.S)] \
            if body else []
        if len(rows) < 2 or not rows[-1] or not rows[-2]:
            continue
        for k in range(len(bodies) - 1):
            nxt = bodies[k + 1]
            nxt = nxt[len(head):] if head and nxt.startswith(head) else nxt
            if bodies[k].endswith(rows[-2]) and nxt.startswith(rows[-1]):
                alone.append((pages[k + 1].number, rows[-1][:60]))
    return alone


@needs_browser
def test_no_tables_last_row_starts_a_page_alone(report, pdf):
    """A table's last row is never carried alone to the next page (the reader turns the page
    for one row). Without the rule, six tables did so (tasks 10, 11, 13, 14 and the extras'
    front tables)."""
    printed = (report["out"] / "appendix.html").read_text(encoding="utf-8")
    assert not _last_rows_alone(printed, pdf["pages"])


@needs_browser
def test_a_short_output_prints_on_one_page(report, pdf):
    """An output of a few lines (a matrix, a list of poles) is read whole: it is never split
    between two pages. Without the rule, task 8's stiffness matrix K was."""
    printed = (report["out"] / "appendix.html").read_text(encoding="utf-8")
    shorts = [_html_text(t) for t in re.findall(r"<pre class='out short'>(.*?)</pre>", printed,
                                                re.S)]
    assert len(shorts) > 40
    bodies = [_squeezed(p.body_text) for p in pdf["pages"]]
    split = [t[:60] for t in shorts if not any(t in body for body in bodies)]
    assert not split, split


@needs_browser
def test_pdf_has_no_markers_code_or_raw_sympy(pdf):
    text = "".join(p.body_text for p in pdf["pages"])
    assert "NBVAL" not in text and "¶" not in text
    assert "apply_style()" not in text and "import numpy as np" not in text   # code hidden
    assert "Eq(" not in text and "Derivative(" not in text
    assert "BEYOND THE EXERCISE" in text


@needs_browser
def test_printed_layout_clips_nothing(report):
    """In Chromium's print emulation at the text width, no element's content is wider than
    its box and nothing reaches past the right margin.
    """
    from playwright.sync_api import sync_playwright

    js = """() => {
      const right = document.body.getBoundingClientRect().right, bad = [];
      for (const el of document.querySelectorAll('body *')) {
        const r = el.getBoundingClientRect();
        if (r.right > right + 0.5 || (el.clientWidth > 0 && el.scrollWidth > el.clientWidth + 1))
          bad.push(el.tagName + ': ' + (el.textContent || '').slice(0, 60));
      }
      return bad;
    }"""
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(BROWSER))
        try:
            page = browser.new_page(viewport={"width": 680, "height": 1000})  # 180 mm
            page.emulate_media(media="print")
            page.goto((report["out"] / "appendix.html").as_uri())
            assert page.evaluate(js) == []
        finally:
            browser.close()
