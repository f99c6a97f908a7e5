"""Tables in the docs are what their commands print today."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rafsmsc_sweep():
    """scripts/sweep_rafsmsc.py as a module; its table() runs the sweep (about 50 s of runs)."""
    spec = importlib.util.spec_from_file_location("sweep_rafsmsc", ROOT / "scripts" / "sweep_rafsmsc.py")
    assert spec is not None and spec.loader is not None
    sweep = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sweep)
    return sweep


def test_the_rafsmsc_sweep_table_in_docs_controllers_is_current(rafsmsc_sweep):
    sweep = rafsmsc_sweep
    doc = (ROOT / "docs" / "controllers.md").read_text()
    assert sweep.table() in doc, "docs/controllers.md: stale sweep table; rerun python scripts/sweep_rafsmsc.py"
    assert sweep.CAPTION in doc
