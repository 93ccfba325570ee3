"""The report appendix, built into a temporary folder (slow: executes every task notebook)."""
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from nutrunner_lib.studies.results import compute
from nutrunner_lib.workbook.report import find_chromium, pdf_page_count

pytestmark = pytest.mark.slow


NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def _digests():
    import hashlib
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(NOTEBOOKS.glob("*.ipynb"))}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    before = _digests()
    proc = subprocess.run([sys.executable, "-m", "nutrunner_lib", "report", "--out", str(out)],
                          capture_output=True, text=True, timeout=1200)
    return out, proc, before


def test_index_lists_all_tasks_and_matches_results(report):
    out, proc, _ = report
    assert proc.returncode == 0, proc.stderr[-2000:]
    index = (out / "index.html").read_text(encoding="utf-8")
    toc = re.search(r"<ol id='toc'>(.*?)</ol>", index, re.S).group(1)
    for nb in sorted(NOTEBOOKS.glob("task*.ipynb")):
        assert nb.stem in toc
    assert "id='failures'" not in index
    shown = dict(re.findall(r"<td>results</td><td>([^<]+)</td><td class='value'>([^<]+)</td>",
                            index))
    data = compute()
    assert set(shown) == set(data["results"])
    for key, value in data["results"].items():
        assert json.loads(shown[key]) == pytest.approx(value, rel=1e-12), key
    assert json.loads((out / "results.json").read_text()) == json.loads(json.dumps(data))


def test_every_page_exists_with_figures(report):
    out, _, _ = report
    pages = sorted(out.glob("task*.html"))
    assert len(pages) == len(list(NOTEBOOKS.glob("task*.ipynb"))) >= 13
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert "data:image/png;base64" in text, page.name
        assert "application/vnd.jupyter.widget-view+json" not in text
    # formulas are MathML (offline), not LaTeX source waiting for MathJax
    first = (out / "task01_dc_motor_models.html").read_text(encoding="utf-8")
    assert first.count("<math") > 10 and "$\\omega$" not in first


@pytest.mark.skipif(find_chromium() is None, reason="Chromium is not installed (Debian package "
                    "'chromium'); the PDF needs it")
def test_pdf_has_pages(report):
    out, _, _ = report
    pdf = out / "appendix.pdf"
    assert pdf.is_file() and pdf_page_count(pdf) > len(list(out.glob("task*.html")))


def test_notebooks_untouched_without_in_place(report):
    _, _, before = report
    assert _digests() == before


def test_failing_notebook_is_named_and_the_rest_written(tmp_path):
    import nbformat
    from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

    from nutrunner_lib.workbook.report import build_report
    good, bad = tmp_path / "task01_good.ipynb", tmp_path / "task02_bad.ipynb"
    for path, src in ((good, "print('fine')"), (bad, "raise ValueError('broken on purpose')")):
        nb = new_notebook(cells=[new_markdown_cell(f"# {path.stem}"), new_code_cell(src)])
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                     "language": "python"}
        nbformat.write(nb, path)
    res = build_report(tmp_path / "out", pdf=False, notebooks=[good, bad])
    assert [p[0] for p in res.pages] == ["task01_good"]
    assert res.failures and res.failures[0][0] == "task02_bad.ipynb"
    assert "broken on purpose" in res.failures[0][1] and "cell 1" in res.failures[0][1]
    index = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "task02_bad.ipynb" in index and "broken on purpose" in index


def test_same_inputs_give_identical_pages(tmp_path):
    import nbformat
    from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

    from nutrunner_lib.workbook.report import build_report
    nbp = tmp_path / "task01_tiny.ipynb"
    nb = new_notebook(cells=[new_markdown_cell("# Tiny, with $\\omega_1$"),
                             new_code_cell("import numpy as np\nprint(np.arange(3) / 7)")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nbformat.write(nb, nbp)
    pages = []
    for k in range(2):
        build_report(tmp_path / f"out{k}", pdf=False, notebooks=[nbp])
        pages.append(((tmp_path / f"out{k}" / "task01_tiny.html").read_bytes(),
                      (tmp_path / f"out{k}" / "index.html").read_bytes()))
    assert pages[0] == pages[1]
    assert b"<math" in pages[0][0]


def test_in_place_refuses_uncommitted_edits(monkeypatch, tmp_path):
    from nutrunner_lib.workbook import report
    monkeypatch.setattr(report, "_dirty", lambda path: True)
    with pytest.raises(SystemExit, match="uncommitted edits"):
        report.build_report(tmp_path, in_place=True, pdf=False)
