import os
import shutil
import tempfile

import matplotlib
import pytest

matplotlib.use("Agg")

from nutrunner_lib import load  # noqa: E402
from nutrunner_lib.params import CACHE_ENV, DESIGN_FILE, FACTS_FILE  # noqa: E402
from nutrunner_lib.studies.share import SHARE_ENV  # noqa: E402


def pytest_configure(config):
    """The session's processes share the key results' parts (``studies.share``), and a cache.

    Its workers, the notebooks' kernels and the CLI runs compute each part once per design,
    as a report's do. The workbook's cache (pint's parsed units, the reports' notebook times)
    is the session's own, so the test reports of small notebooks do not reorder the user's.
    Both are set before xdist starts its workers, which inherit them.
    """
    made = {}
    for env, prefix in ((SHARE_ENV, "nutrunner-test-share-"), (CACHE_ENV, "nutrunner-test-cache-")):
        if not os.environ.get(env):
            made[env] = os.environ[env] = tempfile.mkdtemp(prefix=prefix)
    config.stash[_MADE_KEY] = made
    # pytest-xdist hands out the test files in the order the collection sorts them
    # (pytest_collection_modifyitems below), not by their number of tests, unless asked to
    if "--loadscope-reorder" not in config.invocation_params.args:
        config.option.loadscopereorder = False


#: The test files that take tens of seconds each (whole-workbook runs, report builds, a browser),
#: longest first. They go to the workers first, before the many short files: in the order
#: pytest-xdist chooses by itself (files with more tests first), they came last, and one worker
#: ran the browser test alone for half a minute while the other had finished.
LONG_FIRST = ("tests/test_report_parts.py", "tests/test_design_variants.py",
              "tests/test_browser.py", "tests/test_report.py", "tests/test_kernels.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.partition("::")[0], len(rank)))


def pytest_unconfigure(config):
    for env, folder in config.stash.get(_MADE_KEY, {}).items():
        os.environ.pop(env, None)
        shutil.rmtree(folder, ignore_errors=True)


_MADE_KEY = pytest.StashKey[dict]()


@pytest.fixture(scope="session")
def P():
    """The workbook's parameters from data/."""
    return load()


@pytest.fixture
def data_copy(tmp_path):
    """Copies of the data files and an editor: ``edit(which, old, new)`` replaces text once."""
    facts = tmp_path / "parameters.toml"
    design = tmp_path / "design.toml"
    shutil.copy(FACTS_FILE, facts)
    shutil.copy(DESIGN_FILE, design)

    def edit(which, old, new):
        path = facts if which == "facts" else design
        text = path.read_text(encoding="utf-8")
        assert text.count(old) >= 1, f"{old!r} not in {path.name}"
        path.write_text(text.replace(old, new, 1), encoding="utf-8")
        return path

    return facts, design, edit


@pytest.fixture
def code_notebook():
    """``write(path, *sources)``: a notebook of these code cells (python3 kernel) at ``path``."""
    import nbformat
    from nbformat.v4 import new_code_cell, new_notebook

    def write(path, *sources):
        nb = new_notebook(cells=[new_code_cell(src) for src in sources])
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                     "language": "python"}
        nbformat.write(nb, path)
        return path

    return write
