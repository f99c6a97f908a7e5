"""The SSP feature table of docs/cosimulation.md names tests that exist: every ``test_x.py`` it
cites is a file of tests/, and every ``test_x.py::name`` a test function in it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).parent.parent


def test_the_feature_table_cites_tests_that_exist() -> None:
    doc = (ROOT / "docs" / "cosimulation.md").read_text()
    start = doc.index("## SSP 1.0 / 1.0.1: what the master reads")
    section = doc[start:doc.index("\n## ", start + 1)]
    cited = re.findall(r"`(test_\w+\.py)(?:::(\w+))?`", section)
    assert len(cited) >= 20
    for file, name in cited:
        path = ROOT / "tests" / file
        assert path.is_file(), file
        if name:
            assert re.search(rf"^def {name}\(", path.read_text(), re.M), f"{file}::{name}"
