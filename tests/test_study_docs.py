"""The documented study tables are what their commands produce.

- A fast version of the Monte Carlo (2 plants, 0.5 s) must reproduce tests/data/study_montecarlo_fast.md
  exactly (same code path as ``rapm-cosim study montecarlo``).
- Every table in docs/studies/ carries the sha256 recorded in docs/studies/fingerprints.json, with
  the command that regenerates it (``summary.md`` of its output folder); when a study's output
  folder exists (after running the command), its summary must match the documented one.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from rapm_cosim.app.studies import Exec
from rapm_cosim.study.report import run_montecarlo

ROOT = Path(__file__).resolve().parents[1]
FP = json.loads((ROOT / "docs" / "studies" / "fingerprints.json").read_text())


def test_fast_montecarlo_matches_the_recorded_table(tmp_path: Path) -> None:
    r = run_montecarlo(tmp_path, Exec(), runs=2, controllers=("ctc", "rafsmsc"), stop_time=0.5)
    assert r.markdown == (ROOT / "tests" / "data" / "study_montecarlo_fast.md").read_text()


@pytest.mark.parametrize("name", sorted(FP))
def test_documented_table_has_its_fingerprint(name: str) -> None:
    text = (ROOT / "docs" / "studies" / f"{name}.md").read_text()
    assert hashlib.sha256(text.encode()).hexdigest() == FP[name]["sha256"], FP[name]["command"]
    produced = ROOT / FP[name]["summary"]
    if produced.exists():
        assert produced.read_text() == text, f"regenerate with: {FP[name]['command']}"
