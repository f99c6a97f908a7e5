"""Regression guard: metrics of in-process runs equal the recorded ones (tests/data/golden_metrics.json).

Unlike the other tests this is not an independent check: the file records what
the code computed when it was generated (``python scripts/golden_metrics.py``,
which documents the runs). It catches any change of the numbers, intended or
not; an intended one regenerates the file in the same commit. The relative
tolerance 1e-6 is far above the round-off differences between platforms and
far below any real change of a law, a gain or the plant. About 0.6 s per run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rapm_cosim.app.api import simulate

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden_metrics.json").read_text())
CASES = [(c, s) for c, per in GOLDEN["runs"].items() for s in per]


def test_golden_file_covers_both_controllers_in_every_scenario():
    assert set(GOLDEN["runs"]) == {"ctc", "rafsmsc"}
    for per in GOLDEN["runs"].values():
        assert set(per) == {"nominal", "uncertain", "disturbance", "offset", "noise"}
    assert GOLDEN["rtol"] == 1e-6 and GOLDEN["regenerate"] == "python scripts/golden_metrics.py"


@pytest.mark.parametrize(("controller", "scenario"), CASES)
def test_metrics_equal_the_recorded_ones(controller, scenario):
    m = simulate(controller, scenario, stop_time=GOLDEN["stop_time"], step=GOLDEN["step"],
                 substeps=GOLDEN["substeps"], algorithm=GOLDEN["algorithm"], check=False).info
    assert m["completed"] is True
    got = {"rms_e": m["rms_e"], "rms_contour": m["rms_contour"],
           "max_tau": max(m[f"max_tau{i}"] for i in (1, 2, 3))}
    want = GOLDEN["runs"][controller][scenario]
    for key, value in want.items():
        assert math.isclose(got[key], value, rel_tol=GOLDEN["rtol"]), \
            f"{controller}/{scenario} {key}: {got[key]!r}, recorded {value!r} (regenerate: {GOLDEN['regenerate']})"
