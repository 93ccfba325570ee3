"""Key results shared by the processes of one run (``studies.share``): the report's kernels and
its front page compute each part once per design, and read exactly what was computed."""
import json
import os
import subprocess
import sys

import pytest

from nutrunner_lib.params import variant
from nutrunner_lib.studies import results, share


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A share folder of this test alone; the process's memo emptied before and after."""
    path = tmp_path / "share"
    path.mkdir()
    monkeypatch.setenv(share.SHARE_ENV, str(path))
    monkeypatch.setattr(share, "_MEMO", type(share._MEMO)())
    return path


def test_a_part_is_computed_once_and_read_by_the_next_process(P, folder):
    calls = []

    def make():
        calls.append(1)
        return {"x": 0.1 + 0.2, "poles": [-1.5e-300, 3.0]}

    first = share.once("demo", P, make)
    again = share.once("demo", P, make)
    assert calls == [1] and first == again == {"x": 0.1 + 0.2, "poles": [-1.5e-300, 3.0]}
    again["x"] = 0.0                                     # each caller has its own copy
    assert share.once("demo", P, make)["x"] == 0.1 + 0.2
    path = folder / f"demo-{share.fingerprint(P)}.json"
    assert json.loads(path.read_text()) == first
    # a fresh process reads the file instead of computing: planted value comes back
    path.write_text(json.dumps({"x": "planted"}))
    code = ("from nutrunner_lib import load; from nutrunner_lib.studies import share; "
            "print(share.once('demo', load(), lambda: {'x': 'computed'})['x'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ}, check=True).stdout.strip()
    assert out == "planted"


def test_a_changed_design_is_another_part(P, folder):
    Q = variant(P, {"task09.T_target": P.design.task09.T_target * 0.9})
    assert share.fingerprint(Q) != share.fingerprint(P)
    share.once("demo", P, lambda: {"v": 1.0})
    assert share.once("demo", Q, lambda: {"v": 2.0}) == {"v": 2.0}
    assert len(list(folder.glob("demo-*.json"))) == 2


def test_compute_reads_its_parts_from_the_share(P, folder):
    """compute() assembles its parts from the share: planting a value in the tasks 6-12 part
    shows in its result, so the report's front page shows what the kernels computed."""
    data = results.compute(P, studies=False)
    names = sorted(p.name.split("-")[0] for p in folder.glob("*.json"))
    assert names == ["tasks02", "tasks06"]
    part = next(folder.glob("tasks06-12-*.json"))
    text = json.loads(part.read_text())
    text["results"]["task07.u_max"] = 12345.0
    part.write_text(json.dumps(text))
    share._MEMO.clear()
    again = results.compute(P, studies=False)
    assert again["results"]["task07.u_max"] == 12345.0
    assert {k: v for k, v in again["results"].items() if k != "task07.u_max"} == \
        {k: v for k, v in data["results"].items() if k != "task07.u_max"}
    assert list(again["results"]) == list(data["results"])     # the same order, as before


def test_shared_sets_and_removes_its_folder(tmp_path, monkeypatch):
    monkeypatch.delenv(share.SHARE_ENV, raising=False)
    with share.shared(tmp_path / "s") as f:
        assert os.environ[share.SHARE_ENV] == str(f) and f.is_dir()
    assert share.SHARE_ENV not in os.environ and not (tmp_path / "s").exists()
    # a folder named already (a test session's) is used and kept
    monkeypatch.setenv(share.SHARE_ENV, str(tmp_path))
    with share.shared(tmp_path / "other") as f:
        assert f == tmp_path
    assert os.environ[share.SHARE_ENV] == str(tmp_path) and not (tmp_path / "other").exists()


def test_a_whole_study_is_computed_once_per_design_and_run(P, folder, monkeypatch):
    """The studies a notebook shows whole (task 13's Monte Carlo, task 16's study) are kept
    in the run's share: the next process reads them back equal, a changed design or a
    damaged file computes, and without a share folder nothing is kept."""
    import pickle

    import numpy as np

    from nutrunner_lib.studies import sensitivity, strategies

    calls = []

    def make():
        calls.append(1)
        return {"F": np.array([0.1 + 0.2, -1.5e-300])}

    first = share.once_object("demo", P, make)
    path = folder / f"demo-{share.fingerprint(P)}.pickle"
    assert path.is_file() and calls == [1]
    again = share.once_object("demo", P, lambda: pytest.fail("computed again"))
    assert np.array_equal(again["F"], first["F"])
    Q = variant(P, {"task09.T_target": P.design.task09.T_target * 0.9})
    share.once_object("demo", Q, make)
    path.write_bytes(b"not a pickle")
    share.once_object("demo", P, make)
    assert calls == [1, 1, 1]
    # the library's two studies go through it: a planted study is what a process gets
    for name, call in (("task16-study", sensitivity.study_of),
                       ("task13-monte-carlo", strategies.monte_carlo)):
        (folder / f"{name}-{share.fingerprint(P)}.pickle").write_bytes(
            pickle.dumps("planted"))
        call.cache_clear()
        try:
            assert call(P) == "planted"
        finally:
            call.cache_clear()
    monkeypatch.delenv(share.SHARE_ENV)
    before = sorted(folder.iterdir())
    share.once_object("demo", P, make)
    assert calls == [1, 1, 1, 1] and sorted(folder.iterdir()) == before
