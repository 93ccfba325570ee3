"""Every task notebook answers its own questions, and its answers quote the key results.

Read from the committed, executed notebooks (the test suite re-executes them under nbval, so
their outputs are the library's): a task notebook 1-12 opens with a Questions section, ends its
task part with an Answers section (only "Beyond the task" may follow), answers every question it
asks, and every Answers line that names a key result quotes that key's value.
"""
import json
import re
from pathlib import Path

import numpy as np
import pytest

from nutrunner_lib.display import answers
from nutrunner_lib.studies import results

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
TASKS = sorted(p for p in NOTEBOOKS.glob("task*.ipynb") if int(p.name[4:6]) <= 12)
HEADING = re.compile(r"^(#{1,6})\s+(.*)$", re.M)


def _notebook(path):
    return json.loads(path.read_text(encoding="utf-8"))


def _markdown(nb):
    return [("".join(c["source"]) if isinstance(c["source"], list) else c["source"])
            for c in nb["cells"] if c["cell_type"] == "markdown"]


def _headings(nb):
    """``(level, title)`` of every markdown heading, in order."""
    return [(len(h), t.strip()) for md in _markdown(nb) for h, t in HEADING.findall(md)]


def _questions(nb):
    """The Questions section's text (the markdown from '## Questions' to the next heading)."""
    for md in _markdown(nb)[:2]:
        if "## Questions" in md:
            return md.split("## Questions", 1)[1].split("\n#", 1)[0]
    return None


@pytest.fixture(scope="module")
def key_results():
    data = results.compute(studies=False)
    return {**data["parameters"], **data["results"]}


def test_there_are_twelve_task_notebooks():
    assert [int(p.name[4:6]) for p in TASKS] == list(range(1, 13))


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_questions_at_the_top_answers_at_the_end_of_the_task(path):
    nb = _notebook(path)
    questions = _questions(nb)
    assert questions, f"{path.name}: no '## Questions' section in its first markdown cells"
    labels = re.findall(r"\*\*((?:Q\d+|Hint \w|Note))\.\*\*", questions)
    assert labels, f"{path.name}: the Questions section numbers no question"
    heads = [t for level, t in _headings(nb) if level == 2]
    assert "Answers" in heads, f"{path.name}: no '## Answers' section"
    after = heads[heads.index("Answers") + 1:]
    assert all(t.startswith("Beyond the task") for t in after), \
        f"{path.name}: after the Answers only 'Beyond the task' may follow, found {after}"
    got = answers.collect(nb)
    assert got["task"] == int(path.name[4:6]), f"{path.name}: no Answers output of its task"
    answered = {a["label"] for a in got["answers"]}
    assert answered == set(labels), \
        f"{path.name}: questions without an answer line {sorted(set(labels) - answered)}, " \
        f"answer lines without a question {sorted(answered - set(labels))}"


def _numbers(text):
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_answer_lines_quote_the_key_results_they_name(path, key_results):
    quoted = [a for a in answers.collect(_notebook(path))["answers"] if a["key"]]
    for a in quoted:
        where = f"{path.name} {a['label']} [{a['key']}]"
        if a["value_si"] is None:
            assert a["key"] not in key_results, f"{where}: says '{a['shown']}', the key exists"
            continue
        assert a["key"] in key_results, f"{where}: the key result does not exist"
        key = np.atleast_1d(np.asarray(key_results[a["key"]], float))
        si = np.atleast_1d(np.asarray(a["value_si"], float))
        np.testing.assert_allclose(si, key, rtol=1e-6, atol=a["zero_below"], err_msg=where)
        # the printed number is the key's, to the digits shown (0 below the tolerance)
        expected = [0.0 if abs(v) < a["zero_below"] else v * a["scale"] for v in key]
        shown = _numbers(a["shown"].replace(a["unit"], ""))[:len(expected)]
        assert len(shown) == len(expected), f"{where}: prints {a['shown']!r}"
        for s, e in zip(shown, expected, strict=True):
            assert s == pytest.approx(e, rel=5e-4, abs=1e-12), f"{where}: prints {a['shown']!r}"


def test_the_lines_can_be_collected_for_the_report():
    found = answers.collect_files(TASKS)
    assert [r["task"] for r in found] == list(range(1, 13))
    assert all(r["answers"] and all(a["line"] for a in r["answers"]) for r in found)
