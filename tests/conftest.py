import os
import shutil
import tempfile

import matplotlib
import pytest

matplotlib.use("Agg")

from nutrunner_lib import load  # noqa: E402
from nutrunner_lib.params import DESIGN_FILE, FACTS_FILE  # noqa: E402
from nutrunner_lib.studies.share import SHARE_ENV  # noqa: E402


def pytest_configure(config):
    """The session's processes share the key results' parts (``studies.share``).

    Its workers, the notebooks' kernels and the CLI runs compute each part once per design,
    as a report's do; set before xdist starts its workers, which inherit it.
    """
    if not os.environ.get(SHARE_ENV):
        folder = tempfile.mkdtemp(prefix="nutrunner-test-share-")
        os.environ[SHARE_ENV] = folder
        config.stash[_SHARE_KEY] = folder


def pytest_unconfigure(config):
    folder = config.stash.get(_SHARE_KEY, None)
    if folder:
        os.environ.pop(SHARE_ENV, None)
        shutil.rmtree(folder, ignore_errors=True)


_SHARE_KEY = pytest.StashKey[str]()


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
