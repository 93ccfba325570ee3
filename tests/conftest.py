import shutil

import matplotlib
import pytest

matplotlib.use("Agg")

from nutrunner_lib import load  # noqa: E402
from nutrunner_lib.params import DESIGN_FILE, FACTS_FILE  # noqa: E402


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
