"""docs/studies/README.md matches the code: its example study is the shipped example.toml, it
expands to the number of runs the page states, and the columns the page lists are the
table's (the example run end to end through the CLI, shortened)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from rapm_cosim.study.execute import SUMMARY
from rapm_cosim.study.run_log import TABLE_FIXED, TABLE_TAIL, read_table
from rapm_cosim.study.spec import load_study

ROOT = Path(__file__).resolve().parents[1]
if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

GUIDE = ROOT / "docs" / "studies" / "README.md"
EXAMPLE = ROOT / "docs" / "studies" / "example.toml"


def test_the_guides_example_is_the_example_file() -> None:
    block = re.search(r"```toml\n(.*?)```", GUIDE.read_text(), re.S)
    assert block is not None
    assert tomllib.loads(block.group(1)) == tomllib.loads(EXAMPLE.read_text())


def test_the_stated_run_count_is_the_expansion() -> None:
    stated = re.search(r"the example has\s+([\d x]+?) = (\d+) runs", GUIDE.read_text())
    assert stated is not None
    factors = [int(f) for f in stated.group(1).split(" x ")]
    study = load_study(EXAMPLE)
    n_grid = 1
    for values in study.grid.values():
        n_grid *= len(values)
    assert factors == [len(study.controllers), len(study.scenarios), max(1, len(study.cases)), n_grid,
                       study.samples]
    assert len(study.variations()) == int(stated.group(2))


def test_the_example_runs_and_its_table_has_the_documented_columns(tmp_path: Path, run_process) -> None:
    out = tmp_path / "example"
    cli = [sys.executable, "-m", "rapm_cosim.app.cli", "study", "run", str(EXAMPLE), "--out", str(out),
           "--stop-time", "0.02"]
    done = run_process(cli, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    rows = read_table(out / "table.csv")
    assert len(rows) == 48 and all(r["status"] == "ok" for r in rows)
    header = list(rows[0])
    assert header[:len(TABLE_FIXED)] == list(TABLE_FIXED)
    assert set(SUMMARY) <= set(header) and set(TABLE_TAIL) <= set(header)
    for p in ("plant.m_a1", "plant.fv_1", "plant.m_payload", "trajectory.omega", "run.step", "controller.kp_x"):
        assert p in header, p
    guide = GUIDE.read_text()
    for col in (*TABLE_FIXED, *SUMMARY, *TABLE_TAIL):
        if col != "wall_s":
            assert f"`{col}`" in guide or col in ("rms_e_settled", "rms_contour_settled"), col
    assert (out / "runs.jsonl").is_file() and (out / "summary.md").is_file()
    # rerunning skips every run (resume)
    again = run_process(cli, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert len((out / "runs.jsonl").read_text().splitlines()) == 48
