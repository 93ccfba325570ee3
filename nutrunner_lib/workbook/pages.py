"""Executed notebooks as inert, offline HTML: the report's pages and the PDF's body.

* Markdown is rendered with its LaTeX as MathML (Chromium draws MathML itself: no MathJax, no
  network) and sanitised with nh3 (a ``<script>`` or an ``onerror`` in a markdown cell is
  dropped); HTML outputs are sanitised the same way.
* Every page carries a Content-Security-Policy that forbids scripts and anything from outside
  the page (images are embedded as ``data:`` URLs; styles are inline).
* Code is collapsible in the HTML pages (closed) and left out of the PDF unless asked for;
  the test markers (``# NBVAL_IGNORE_OUTPUT`` and its reason) are never shown.
* Live widget outputs are replaced by a note pointing to their static twins.
"""
from __future__ import annotations

import base64
import html
import re
import struct

from .notebooks import optional

__all__ = ["CSP", "CSS", "page", "render_notebook", "markdown_html", "mathml", "sanitise",
           "notebook_title", "strip_markers", "slug", "split_wide_tables", "breakable_heads",
           "merge_widget_notes", "WIDGET_NOTE", "WIDGETS_NOTE", "fold_key_tables", "KEYS_NOTE"]

#: No scripts, no fetches: only the page's own inline styles and embedded (data:) images.
CSP = ("default-src 'none'; img-src data:; style-src 'unsafe-inline'; font-src data:; "
       "form-action 'none'; base-uri 'none'")
WIDGET_MIME = "application/vnd.jupyter.widget-view+json"
#: What a printed page shows where a notebook has a live tuner: where to use it, and where it
#: starts (a page moved to the part beyond the exercise has no figure "next to it"): at the
#: gains of the design the report was built with, which need not be data/design.toml.
WIDGET_NOTE = ("[interactive tuner: it runs in JupyterLab only; open this task's notebook there "
               "to use it. It starts at the design's gains.]")
#: The same for several tuners in a row (their code hidden, nothing between them in print).
WIDGETS_NOTE = ("[{count} interactive tuners: they run in JupyterLab only; open this task's "
                "notebook there to use them. They start at the design's gains.]")

#: The width beside a figure its number needs ("Fig. 16.3" at 8 pt, and the gap) [mm]: the print
#: style leaves it (span.fig) and number_figures judges by it.
LABEL_MM = 16.0

CSS = """
@page { margin: 13mm 13mm 16mm 13mm; }
span.num { white-space: nowrap; }
html { font-family: "DejaVu Sans", "Liberation Sans", Arial, Helvetica, sans-serif;
       font-size: 10.5pt; line-height: 1.38; color: #111;
       /* no "ff" as one glyph: the PDF's text (a commit, "stiffness") copies and reads as typed */
       font-variant-ligatures: none; }
body { max-width: 190mm; margin: 1.5em auto; padding: 0 1em; }
h1 { font-size: 17pt; margin: 0 0 0.6em; } h2 { font-size: 13.5pt; margin: 1.2em 0 0.4em; }
h3 { font-size: 11.5pt; margin: 1em 0 0.3em; } h4 { font-size: 10.5pt; }
p { margin: 0.45em 0; }
a { color: #0b4f8a; }
pre, code { font-family: "DejaVu Sans Mono", "Liberation Mono", Menlo, Consolas, monospace; }
pre { font-size: 10pt; line-height: 1.3; white-space: pre-wrap; overflow-wrap: anywhere;
      margin: 0.3em 0; padding: 0.25em 0.5em; }
code { font-size: 95%; }
pre.out { background: #f6f6f6; border-left: 3px solid #ccc; }
pre.err { background: #fdecec; border-left: 3px solid #b00020; }
pre.code { background: #f3f6fa; border-left: 3px solid #7a9cc6; }
details.code > summary { cursor: pointer; color: #555; font-size: 90%; }
img { max-width: 100%; height: auto; }
table { border-collapse: collapse; margin: 0.5em 0; max-width: 100%; font-size: 10pt; }
caption { text-align: left; font-weight: bold; padding-bottom: 0.2em; }
td, th { border-bottom: 1px solid #ccc; padding: 2px 6px; text-align: left;
         vertical-align: top; overflow-wrap: break-word; }
th { border-bottom: 1.5px solid #555; }
/* a table of many columns fits the page: its cells may break anywhere (the PDF prints such a
   table as parts, split_wide_tables) */
table:has(tr > :nth-child(9)) :is(th, td) { overflow-wrap: anywhere; padding: 2px 3px; }
math { font-family: "DejaVu Math TeX Gyre", "Latin Modern Math", "STIX Two Math",
       "Cambria Math", math; }   /* a font with a MATH table: brackets stretch */
math[display="block"] { margin: 0.4em 0; overflow-wrap: normal; }
.output math[display="block"] { margin: 0.2em 0; }
.note { color: #555; }
/* an answer's key result, as its text form writes it: a reference, not part of the value */
.nutrunner-answers li > code:last-child { color: #555; font-size: 85%; }
.nutrunner-answers li > code:last-child::before { content: "["; }
.nutrunner-answers li > code:last-child::after { content: "]"; }
.failed { color: #b00020; font-weight: bold; }
tr.estimate td { background: #fff4e0; }
tr.changed td { background: #e8f0fe; }
tr.group th { background: #eef2f6; border-bottom: 1px solid #999; padding-top: 4px; }
td.num { white-space: nowrap; text-align: right; font-variant-numeric: tabular-nums; }
/* a subscript (k_M as k with M below) leaves the line's height as it is */
sub, sup { line-height: 0; }
.part { font-size: 12pt; text-transform: uppercase; letter-spacing: 0.08em; color: #555;
        border-bottom: 2px solid #555; margin-bottom: 0.8em; }
@media print {
  /* dense but readable: 10 pt, a tighter leading; a figure at the width figure_print_width
     gives it (one scale for all, so that their lettering prints alike) */
  html { font-size: 10pt; line-height: 1.25; }
  p { margin: 0.35em 0; } h2 { margin: 0.9em 0 0.3em; } h3 { margin: 0.8em 0 0.25em; }
  pre { line-height: 1.2; }
  body { max-width: none; margin: 0; padding: 0; }
  section.task, section.front { break-before: page; }
  h1, h2, h3, h4, caption { break-after: avoid; }
  h1, h2, h3, h4 { break-inside: avoid; }
  /* a table's or a list's title stays with it, a group's head row with the group */
  p:has(+ ul, + ol, + table) { break-after: avoid; }
  div.lead-in, div.lead-in > :last-child { break-after: avoid; }
  /* the head of a task's part beyond it (its title and where its "above" points) is printed
     whole, on the page of what it heads */
  div.beyond-head { break-inside: avoid; break-after: avoid; }
  tr.group { break-after: avoid; }
  /* a table's head never ends a page: its first row comes with it; a caption is printed
     whole (keeping short tables whole too took 1-3 pages more than the bound leaves) */
  thead, thead tr { break-after: avoid; }
  /* nor does a table's last row start a page alone */
  tbody tr:last-child:not(:first-child) { break-before: avoid; }
  caption { break-inside: avoid; }
  /* a column's head breaks a long identifier at its parts (breakable_heads), not inside a
     word; its numbers never break */
  th { overflow-wrap: break-word; }
  img { width: var(--print-width, auto); max-height: 120mm; break-inside: avoid; }
  /* a figure's number (number_figures), for a grader to cite: beside its top right, where
     it takes no line of the page; above a figure as wide as the text, at its right */
  span.fig { position: relative; display: inline-block; padding-right: LABEL_MMmm; }
  span.fig::before { content: "Fig. " attr(data-n); position: absolute; top: 0.5mm;
                     right: 0; white-space: nowrap; font-size: 8pt; color: #555; }
  span.fig.wide { display: block; break-inside: avoid; padding-right: 0; }
  span.fig.wide::before { position: static; display: block; text-align: right;
                          line-height: 1.1; }
  tr, math[display="block"] { break-inside: avoid; }
  pre { break-inside: auto; } pre.short { break-inside: avoid; }
  details.code { display: none; }
  a { color: inherit; text-decoration: none; }
}
""".replace("LABEL_MMmm", f"{LABEL_MM:g}mm")

_CODE_CSS = None


def _code_css() -> str:
    global _CODE_CSS
    if _CODE_CSS is None:
        from pygments.formatters import HtmlFormatter
        _CODE_CSS = HtmlFormatter(style="default").get_style_defs("pre.code")
    return _CODE_CSS


def page(title: str, body: str, extra_css: str = "") -> str:
    """A whole HTML page: the security policy, the styles, the title and the body."""
    return (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta http-equiv='Content-Security-Policy' content=\"{CSP}\">"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{html.escape(title)}</title><style>{CSS}{_code_css()}{extra_css}</style>"
            f"</head><body>\n{body}\n</body></html>\n")


# --- sanitising ------------------------------------------------------------------------------

def sanitise(fragment: str) -> str:
    """HTML without scripts, event handlers, styles, frames or forms (nh3, a Rust sanitiser)."""
    nh3 = optional("nh3")
    tags = set(nh3.ALLOWED_TAGS) | {"details", "summary", "caption", "figure", "figcaption"}
    attributes = {k: set(v) for k, v in nh3.ALLOWED_ATTRIBUTES.items()}
    attributes["*"] = attributes.get("*", set()) | {"id", "class", "title"}
    attributes.setdefault("img", set()).update({"src", "alt", "width", "height"})
    return nh3.clean(fragment, tags=tags, attributes=attributes,
                     url_schemes={"http", "https", "mailto", "data"}, link_rel=None)


# --- mathematics -----------------------------------------------------------------------------

_DISPLAY = re.compile(r"\$\$(.+?)\$\$", re.S)
# inline: on one line, or over a line break inside a paragraph (not across a blank line)
_INLINE = re.compile(r"(?<![\\$])\$((?:[^$\n]|\n(?![ \t]*\n)){1,600}?)\$(?!\$)")


_PHI = re.compile(r"\\phi(?![A-Za-z])")


def mathml(tex: str, display: bool) -> str:
    """LaTeX to MathML (which Chromium renders natively, offline); the source on failure."""
    import latex2mathml.converter

    # sympy writes \phi for φ; the text uses the curly φ (latex2mathml gives \phi as ϕ)
    tex = _PHI.sub(r"\\varphi", tex)
    try:
        out = latex2mathml.converter.convert(tex.strip(), display="block" if display
                                             else "inline")
    except Exception:   # an unsupported construct: show the LaTeX source
        return f"<code>{html.escape(tex)}</code>"
    # HTML5 knows <math> without a namespace
    return out.replace(' xmlns="http://www.w3.org/1998/Math/MathML"', "")


def _protect_math(source: str) -> tuple[str, list[str]]:
    """Markdown with its formulas replaced by tokens (rendered after sanitising)."""
    formulas = []

    def keep(display):
        def sub(m):
            formulas.append(mathml(m.group(1), display))
            return f"MATHTOKEN{len(formulas) - 1}X"
        return sub

    source = _DISPLAY.sub(keep(True), source)
    return _INLINE.sub(keep(False), source), formulas


def _restore_math(fragment: str, formulas: list[str]) -> str:
    return re.sub(r"MATHTOKEN(\d+)X", lambda m: formulas[int(m.group(1))], fragment)


# --- markdown --------------------------------------------------------------------------------

def slug(text: str) -> str:
    """An id for a heading: lower-case words joined by hyphens."""
    text = re.sub(r"MATHTOKEN\d+X|<[^>]+>|&\w+;", "", text)
    return re.sub(r"[^\w]+", "-", text.lower()).strip("-") or "section"


_MARKDOWN = None


def _markdown():
    global _MARKDOWN
    if _MARKDOWN is None:
        mistune = optional("mistune")

        class Renderer(mistune.HTMLRenderer):
            def heading(self, text, level, **attrs):
                return f"<h{level} id='{slug(text)}'>{text}</h{level}>\n"

        _MARKDOWN = mistune.create_markdown(renderer=Renderer(escape=False),
                                            plugins=["table", "strikethrough"])
    return _MARKDOWN


def markdown_html(source: str) -> str:
    """Markdown to sanitised HTML with its formulas as MathML."""
    protected, formulas = _protect_math(source)
    return _restore_math(sanitise(_markdown()(protected)), formulas)


# --- notebooks -------------------------------------------------------------------------------

def notebook_title(nb) -> str:
    """The text of the notebook's first level-1 heading (markup and formulas stripped)."""
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for line in cell.source.splitlines():
                if line.startswith("# "):
                    return re.sub(r"[$*`]", "", line[2:]).strip()
    return "untitled"


_MARKER = re.compile(r"^\s*#\s*NBVAL_\w+.*$")
_REASON = re.compile(r"^\s*#\s*\(reason:.*$")


def strip_markers(source: str) -> str:
    """Code without the test suite's markers.

    The markers are ``# NBVAL_...`` lines and the ``# (reason: ...)`` line that follows one.
    """
    out, after_marker = [], False
    for line in source.splitlines():
        if _MARKER.match(line):
            after_marker = True
            continue
        if after_marker and _REASON.match(line):
            continue
        after_marker = False
        out.append(line)
    return "\n".join(out).strip("\n")


_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def _text(text) -> str:
    text = "".join(text) if isinstance(text, list) else text
    return html.escape(_ANSI.sub("", text).rstrip("\n"))


_ALIGNED = re.compile(r"\\begin\{aligned\}(.*?)\\end\{aligned\}", re.S)


def _latex_output(tex: str) -> str:
    """A ``text/latex`` output as MathML; an ``aligned`` block as one formula per row.

    latex2mathml has no ``aligned`` environment (it would draw the ``&`` and run every row into
    one line far wider than the page), so its rows become formulas of their own, stacked.
    """
    body = tex.strip()
    for wrap in ("$$", "$"):
        if body.startswith(wrap) and body.endswith(wrap) and len(body) > 2 * len(wrap):
            body = body[len(wrap):-len(wrap)]
            break
    body = body.replace("\\displaystyle", "", 1)
    m = _ALIGNED.fullmatch(body.strip())
    if m:
        rows = [r.replace("&", "", 1).strip() for r in _top_level_rows(m.group(1))]
        return "".join(mathml(r, True) for r in rows if r)
    return mathml(body, True)


def _top_level_rows(tex: str) -> list[str]:
    r"""The rows of an ``aligned`` body, split at its own ``\\``.

    With an optional ``[4pt]`` after it; not at the row breaks of a matrix or other environment
    inside it.
    """
    rows, depth, start, k = [], 0, 0, 0
    while k < len(tex):
        if tex.startswith("\\begin{", k):
            depth += 1
        elif tex.startswith("\\end{", k):
            depth -= 1
        elif tex.startswith("\\\\", k) and depth == 0:
            rows.append(tex[start:k])
            k += 2
            m = re.match(r"\[[^\]]*\]", tex[k:])
            k += m.end() if m else 0
            start = k
            continue
        k += 1
    rows.append(tex[start:])
    return rows


#: A figure prints at this fraction of its natural size (its pixels at the dpi it was drawn
#: with): the workbook's 9 pt tick labels and legends at 5.9 pt, its 10 pt axis labels at
#: 6.5 pt...
PRINT_SCALE = 0.65
#: ... or smaller where the text width or this height would be exceeded (a tall figure stays
#: within half a page and on one page with its heading).
PRINT_TEXT_WIDTH_MM, PRINT_MAX_HEIGHT_MM = 180.0, 120.0
#: The dpi of a PNG that does not say (matplotlib's default; the workbook draws at 90).
DEFAULT_DPI = 100.0


def png_size(png: bytes) -> tuple[float, float] | None:
    """A PNG's natural size ``(width, height)`` [mm]: its pixels at its own dpi (pHYs chunk).

    None if ``png`` is not a PNG.
    """
    if png[:8] != b"\x89PNG\r\n\x1a\n" or png[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", png[16:24])
    dpi_x = dpi_y = DEFAULT_DPI
    k = 8
    while k + 8 <= len(png):
        (n,), kind = struct.unpack(">I", png[k:k + 4]), png[k + 4:k + 8]
        if kind == b"pHYs" and n == 9:
            x, y, metre = struct.unpack(">IIB", png[k + 8:k + 17])
            if metre == 1 and x > 0 and y > 0:
                dpi_x, dpi_y = x * 0.0254, y * 0.0254
            break
        if kind in (b"IDAT", b"IEND"):
            break
        k += 12 + n
    return w / dpi_x * 25.4, h / dpi_y * 25.4


def figure_print_width(png: bytes) -> float | None:
    """The width [mm] a figure prints at (None if ``png`` is not a PNG).

    :data:`PRINT_SCALE` of its natural size, less where the text width or
    :data:`PRINT_MAX_HEIGHT_MM` bounds it.
    """
    size = png_size(png)
    if size is None:
        return None
    w, h = size
    return w * min(PRINT_SCALE, PRINT_TEXT_WIDTH_MM / w, PRINT_MAX_HEIGHT_MM / h)


#: Display mathematics inside an HTML output (python-control's transfer functions give
#: ``&lt;TransferFunction ...&gt; $$\dfrac{...}{...}$$``, typeset by MathJax in JupyterLab).
_HTML_MATH = re.compile(r"\$\$(.+?)\$\$", re.S)


def _html_output(fragment: str) -> str:
    """A ``text/html`` output, sanitised, with its ``$$...$$`` formulas as MathML."""
    parts = _HTML_MATH.split(fragment)
    return "".join(mathml(html.unescape(part), True) if k % 2 else sanitise(part)
                   for k, part in enumerate(parts))


def _data_html(data: dict) -> str:
    """One rich output in the first form that a static page can show."""
    if WIDGET_MIME in data:
        return f"<pre class='out note'>{html.escape(WIDGET_NOTE)}</pre>"
    for mime in ("image/png", "image/jpeg"):
        if mime in data:
            b64 = "".join(data[mime]).replace("\n", "")
            width = figure_print_width(base64.b64decode(b64[:4096])) \
                if mime == "image/png" else None
            style = f" style='--print-width: {width:.1f}mm'" if width else ""
            return f"<img src='data:{mime};base64,{b64}' alt='figure'{style}>"
    if "image/svg+xml" in data:
        svg = "".join(data["image/svg+xml"]).encode("utf-8")
        return (f"<img src='data:image/svg+xml;base64,{base64.b64encode(svg).decode()}' "
                f"alt='figure'>")
    if "text/latex" in data:
        return _latex_output("".join(data["text/latex"]))
    if "text/html" in data:
        return _html_output("".join(data["text/html"]))
    if "text/markdown" in data:
        return markdown_html("".join(data["text/markdown"]))
    if "text/plain" in data:
        return f"<pre class='out'>{_text(data['text/plain'])}</pre>"
    return ""


def _outputs_html(outputs) -> str:
    parts = []
    for out in outputs:
        kind = out.get("output_type")
        if kind == "stream":
            parts.append(f"<pre class='out'>{_text(out.get('text', ''))}</pre>")
        elif kind == "error":
            parts.append(f"<pre class='err'>{_text(chr(10).join(out.get('traceback', [])))}"
                         f"</pre>")
        elif kind in ("display_data", "execute_result"):
            parts.append(_data_html(out.get("data", {})))
    # consecutive text outputs read as one block, and a short one is printed on one page
    joined = re.sub(r"</pre><pre class='out'>", "\n", "".join(parts))
    return _SHORT_OUT.sub(_mark_short, joined)


def _note_cell(text: str) -> str:
    return (f"<div class='cell'><div class='output'><pre class='out note'>{html.escape(text)}"
            "</pre></div></div>")


#: What the PDF prints in place of the key-results table ending a task of the exercise (the
#: notebook's ``key_table``, in SI under the keys' names): the front matter lists every one of
#: those keys, described, in engineering units (the design choices among them in its parameter
#: table), and results.json keeps them in SI. Tasks 13-16 keep theirs: the part beyond the
#: exercise lists only some of their keys (task 16's largest elasticities).
KEYS_NOTE = "[task {task}'s key results: in the front matter, in engineering units]"
_KEY_CELL = re.compile(r"<div class='cell'><div class='output'><table><caption><b>Key results: "
                       r"task(\d+) \(SI\)</b></caption>(?:(?!<table\b).)*?</table></div></div>",
                       re.S)
#: The last task whose key results are all in the front matter.
LAST_FRONT_TASK = 12


def fold_key_tables(body: str) -> str:
    """A printed task of the exercise with its SI key-results table as one line.

    The line says where those results are (:data:`KEYS_NOTE`); the HTML pages keep the table.
    """
    def fold(m):
        task = int(m.group(1))
        return _note_cell(KEYS_NOTE.format(task=task)) if task <= LAST_FRONT_TASK \
            else m.group(0)
    return _KEY_CELL.sub(fold, body)


_WIDGET_RUN = re.compile(rf"(?:{re.escape(_note_cell(WIDGET_NOTE))}\s*){{2,}}")


def merge_widget_notes(body: str) -> str:
    """Tuners in consecutive cells, printed without their code, as one note saying how many.

    Otherwise the page shows the same note once per tuner, one under the other.
    """
    return _WIDGET_RUN.sub(lambda m: _note_cell(WIDGETS_NOTE.format(
        count=m.group(0).count("<div class='cell'>"))) + "\n", body)


#: Text outputs of at most this many lines are printed on one page (a matrix is not split).
SHORT_OUTPUT_LINES = 8
_SHORT_OUT = re.compile(r"<pre class='out'>(.*?)</pre>", re.S)


def _mark_short(match) -> str:
    text = match.group(1)
    if text.rstrip("\n").count("\n") < SHORT_OUTPUT_LINES:
        return f"<pre class='out short'>{text}</pre>"
    return match.group(0)


def _code_html(source: str) -> str:
    from pygments import highlight
    from pygments.formatters import HtmlFormatter
    from pygments.lexers import PythonLexer

    return ("<pre class='code'>" + highlight(source, PythonLexer(), HtmlFormatter(nowrap=True))
            .rstrip("\n") + "</pre>")


#: A table of more columns than this is printed as parts (see :func:`split_wide_tables`).
MAX_PRINT_COLUMNS = 8
_TABLE = re.compile(r"<table\b[^>]*>(?:(?!<table\b).)*?</table>", re.S)
_CELL = re.compile(r"<(t[hd])\b([^>]*)>(.*?)</\1>", re.S)


def _rows(block: str) -> list[list[tuple[str, str, str]]]:
    """The rows of an HTML table block: ``[(tag, attributes, inner HTML), ...]`` each."""
    return [_CELL.findall(row) for row in re.findall(r"<tr\b[^>]*>(.*?)</tr>", block, re.S)]


def _split_table(table: str) -> str:
    """One wide table as parts of at most :data:`MAX_PRINT_COLUMNS` columns.

    Each part repeats the first column (the rows' labels) and has the caption with "columns
    a–b of n"; the table is unchanged if it is narrow enough or not a plain grid (spanned
    cells, rows of unequal length).
    """
    if "colspan" in table or "rowspan" in table:
        return table
    m = re.match(r"(<table\b[^>]*>)(?:\s*<caption\b[^>]*>(.*?)</caption>)?(.*)</table>\s*$",
                 table, re.S)
    if not m:
        return table
    opening, caption, rest = m.group(1), m.group(2), m.group(3)
    head_m = re.search(r"<thead\b[^>]*>(.*?)</thead>", rest, re.S)
    body_m = re.search(r"<tbody\b[^>]*>(.*?)</tbody>", rest, re.S)
    if not head_m or not body_m:
        return table
    head, body = _rows(head_m.group(1)), _rows(body_m.group(1))
    width = len(head[0]) if head else 0
    if width <= MAX_PRINT_COLUMNS or any(len(r) != width for r in head + body):
        return table
    others = width - 1
    parts = -(-others // (MAX_PRINT_COLUMNS - 1))
    size = -(-others // parts)
    out = []
    for k in range(parts):
        cols = [0] + list(range(1 + k * size, min(width, 1 + (k + 1) * size)))

        def row(cells, cols=cols):
            return "<tr>" + "".join(f"<{t}{a}>{c}</{t}>" for t, a, c in
                                    (cells[j] for j in cols)) + "</tr>"
        label = f"columns {cols[1] + 1}–{cols[-1] + 1} of {width}"
        title = (f"{caption} ({label})" if caption else label)
        out.append(f"{opening}<caption style='text-align:left'>{title}</caption><thead>"
                   + "".join(row(r) for r in head) + "</thead><tbody>"
                   + "".join(row(r) for r in body) + "</tbody></table>")
    return "".join(out)


_HEAD_CELL = re.compile(r"(<th\b[^>]*>)(.*?)(</th>)", re.S)
#: Where a column head's identifier may break in print ("task16.elasticity", "T_stall_nut"):
#: after these, between parts of two letters and of three or more ("n_s", "t_stop", "k_p"
#: stay whole), and nowhere inside a word.
_HEAD_BREAKS = re.compile(r"(?<=\w\w[._/·])(?=\w\w\w)")


def breakable_heads(fragment: str) -> str:
    """``fragment`` with breaks (``<wbr>``) in its column heads after ``.``, ``_``, ``/``, ``·``.

    For the PDF: a narrow column breaks a long identifier at its parts instead of inside a word
    ("deviatio|n"); text inside tags and entities is left as it is, and so is a unit in
    brackets ("[V·s/rad]" is not printed as "[V·s/ rad]").
    """
    def head(m):
        parts = re.split(r"(<[^>]*>|&[#\w]+;|\[[^\]<>]*\])", m.group(2))
        inner = "".join(p if len(p) > 1 and (p[0], p[-1]) in (("<", ">"), ("&", ";"), ("[", "]"))
                        else _HEAD_BREAKS.sub("<wbr>", p) for p in parts)
        return m.group(1) + inner + m.group(3)
    return _HEAD_CELL.sub(head, fragment)


_DATA_CELL = re.compile(r"(<td\b[^>]*>)(.*?)(</td>)", re.S)
#: A number and the unit after it ("6.82 A", "0.18 s", "16.8 V,"): kept on one line.
_NUMBER_UNIT = re.compile(r"(?<=\d) (?=(?:[µmkM]?(?:V|A|N·m|N|W|J|Hz|Pa|s|m|rad/s|rad|rpm)|°|%)"
                          r"(?![\w·/]))")


def units_with_numbers(fragment: str) -> str:
    """``fragment`` with each table cell's number and unit joined by a no-break space.

    For the PDF: a narrow column wraps between values, never between "6.82" and its "A".
    """
    def cell(m):
        parts = re.split(r"(<[^>]*>)", m.group(2))
        inner = "".join(p if p.startswith("<") else _NUMBER_UNIT.sub("\u00a0", p) for p in parts)
        return m.group(1) + inner + m.group(3)
    return _DATA_CELL.sub(cell, fragment)


def split_wide_tables(fragment: str) -> str:
    """Every table of ``fragment`` wider than :data:`MAX_PRINT_COLUMNS`, as parts.

    The PDF's text width holds about eight columns of 10 pt numbers without breaking one.
    """
    return _TABLE.sub(lambda m: _split_table(m.group(0)), fragment)


_FIGURE = re.compile(r"<img src='data:image/[^']*'[^>]*>")
_PRINT_WIDTH = re.compile(r"--print-width: ([0-9.]+)mm")
_FIGURE_SCOPE = re.compile(r"<(?:section|div) class='(?:task|beyond)' id='task(\d+)_[^']*'>")


def number_figures(body: str) -> str:
    """Each figure of the printed ``body`` numbered within its task (Fig. 7.1, Fig. 7.2).

    A figure belongs to the task whose section (or "beyond the task" part, which continues its
    numbering) it follows; figures outside any task's are not numbered. The print style shows
    the number beside the figure, or above it where the figure leaves no room beside it (the
    page's margins are not printed on).
    """
    counts: dict[int, int] = {}
    out, at, task = [], 0, None
    scopes = [(m.start(), int(m.group(1))) for m in _FIGURE_SCOPE.finditer(body)]
    for m in _FIGURE.finditer(body):
        while scopes and scopes[0][0] < m.start():
            task = scopes.pop(0)[1]
        out.append(body[at:m.start()])
        if task is None:
            out.append(m.group(0))
        else:
            counts[task] = counts.get(task, 0) + 1
            width = _PRINT_WIDTH.search(m.group(0))
            room = width is not None and float(width.group(1)) <= PRINT_TEXT_WIDTH_MM - LABEL_MM
            out.append(f"<span class='fig{'' if room else ' wide'}' "
                       f"data-n='{task}.{counts[task]}'>{m.group(0)}</span>")
        at = m.end()
    out.append(body[at:])
    return "".join(out)


def render_notebook(nb, code: str = "collapsed") -> str:
    """The body of an executed notebook as HTML.

    Parameters
    ----------
    nb : NotebookNode
        An executed notebook.
    code : {"collapsed", "shown", "hidden"}
        Code cells' source: in a closed ``<details>`` (the HTML pages), printed (the PDF with
        ``--code``) or left out (the PDF by default).
    """
    if code not in ("collapsed", "shown", "hidden"):
        raise ValueError(f"code: expected 'collapsed', 'shown' or 'hidden', got {code!r}")
    parts = []
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            # a lead-in ("... the same 24 V step through both models:") stays with what it leads to
            kind = "md lead-in" if cell.source.rstrip().endswith(":") else "md"
            parts.append(f"<div class='{kind}'>{markdown_html(cell.source)}</div>")
        elif cell.cell_type == "code":
            src = strip_markers(cell.source)
            block = ""
            if src and code == "shown":
                block = _code_html(src)
            elif src and code == "collapsed":
                block = f"<details class='code'><summary>code</summary>{_code_html(src)}</details>"
            outs = _outputs_html(cell.get("outputs", []))
            if block or outs:
                parts.append(f"<div class='cell'>{block}"
                             + (f"<div class='output'>{outs}</div>" if outs else "") + "</div>")
    return "\n".join(parts)
