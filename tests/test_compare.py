"""The comparison table and the check of the paper's claim (rapm_cosim.compare), on crafted metrics."""

# one `from rapm_cosim.X import Y` per name, so the imports can be re-pointed with sed
# ruff: noqa: I001

from __future__ import annotations

import json
import logging
import math

import numpy as np

from rapm_cosim.app.compare import TABLE_COLUMNS
from rapm_cosim.app.compare import check_claim
from rapm_cosim.app.compare import comparison_markdown
from rapm_cosim.app.compare import format_table
from rapm_cosim.app.compare import run_comparison
from rapm_cosim.sim.metrics import compute_metrics


def _metrics(rms_e, rms_contour, completed=True, bounded=True, **extra):
    """A metrics dict with every key compute_metrics produces, a few set on purpose."""
    m = {"rms_e": rms_e, "max_e": 2 * rms_e, "rms_e_settled": 0.5 * rms_e,
         "rms_contour": rms_contour, "max_contour": 3 * rms_contour, "rms_contour_settled": 0.25 * rms_contour,
         "max_tau1": 1.5, "max_tau2": 2.5, "max_tau3": 0.5,
         "tv_rate_tau1": 1.0, "tv_rate_tau2": 2.0, "tv_rate_tau3": 4.0,
         "max_tau": 2.5, "tv_rate_tau": 7.0,  # the totals over the actuators, as compute_metrics gives them
         "completed": completed, "bounded": bounded}
    m.update(extra)
    return m


def test_crafted_metrics_have_the_keys_of_compute_metrics():
    t = np.arange(5) * 0.25
    cols = {"time": t, "trajectory.x_d": 0.3 + 0 * t, "trajectory.y_d": 0.25 + 0 * t,
            "trajectory.vx_d": 1 + 0 * t, "trajectory.vy_d": 0 * t, "plant.x": 0.3 + 0 * t,
            "plant.y": 0.25 + 1e-3 + 0 * t}
    for i in (1, 2, 3):
        cols[f"controller.tau_a{i}"] = 0 * t
    real = compute_metrics(cols).as_dict()
    assert set(_metrics(1.0, 1.0)) - {"completed", "bounded"} <= set(real)
    cols["controller.tau_a2"] = np.array([0.0, 2.0, -1.0, 0.0, 0.5])
    cols["controller.tau_a3"] = np.array([0.0, 0.0, 3.0, 0.0, 0.0])
    real = compute_metrics(cols)
    assert real.max_tau == 3.0 == max(real.max_tau1, real.max_tau2, real.max_tau3)
    assert real.tv_tau == 12.5 == real.tv_tau1 + real.tv_tau2 + real.tv_tau3  # 0 + 6.5 + 6
    assert real.tv_rate_tau == 12.5 / 1.0


def test_format_table_rows_and_units():
    table = format_table({"uncertain": {"ctc": _metrics(2e-3, 1e-3),
                                        "rafsmsc": _metrics(1e-3, float("nan"), completed=False)}})
    lines = table.splitlines()
    assert lines[0] == ("| scenario | controller | " + " | ".join(c[1] for c in TABLE_COLUMNS)
                        + " | completed |")
    assert lines[1] == "|" + "---|" * (len(TABLE_COLUMNS) + 3)
    assert len(lines) == 4
    # mm for the errors, max over the actuators of max |tau|, sum of the three TV rates
    assert lines[2] == "| uncertain | ctc | 2 | 4 | 1 | 1 | 3 | 0.25 | 2.5 | 7 | yes |"
    assert lines[3] == "| uncertain | rafsmsc | 1 | 2 | 0.5 | n/a | n/a | n/a | 2.5 | 7 | NO |"


def test_claim_that_holds_and_one_that_does_not():
    lines = check_claim({
        "nominal": {"ctc": _metrics(1e-6, 1e-6), "rafsmsc": _metrics(5e-6, 5e-6)},   # never judged
        "uncertain": {"ctc": _metrics(2e-3, 1e-3), "rafsmsc": _metrics(1e-3, 0.5e-3)},
        "noise": {"ctc": _metrics(1e-3, 1e-3), "rafsmsc": _metrics(2e-3, 0.5e-3)},
    })
    assert lines == [
        "- uncertain: RAFSMSC RMS tracking error 1 mm vs CTC 2 mm: holds (ratio 0.5)",
        "- uncertain: RAFSMSC RMS contour error 0.5 mm vs CTC 1 mm: holds (ratio 0.5)",
        "- noise: RAFSMSC RMS tracking error 2 mm vs CTC 1 mm: DOES NOT HOLD (ratio 2)",
        "- noise: RAFSMSC RMS contour error 0.5 mm vs CTC 1 mm: holds (ratio 0.5)",
    ]


def test_a_failed_rafsmsc_run_does_not_hold_even_when_its_error_is_lower():
    lines = check_claim({"offset": {"ctc": _metrics(2e-3, 2e-3),
                                    "rafsmsc": _metrics(1e-3, 1e-3, completed=False, error="plant failed")}})
    assert lines[0].endswith("DOES NOT HOLD (ratio 0.5)") and lines[1].endswith("DOES NOT HOLD (ratio 0.5)")
    assert lines[2] == "- offset: rafsmsc NOT bounded / not completed (plant failed)"


def test_a_missing_run_is_reported_not_skipped():
    lines = check_claim({
        "nominal": {"ctc": _metrics(1e-6, 1e-6)},                                   # nominal: no claim
        "uncertain": {"ctc": _metrics(2e-3, 1e-3)},
        "disturbance": {"rafsmsc": _metrics(1e-3, 1e-3)},
        "offset": {},
        "noise": {"ctc": _metrics(2e-3, 1e-3), "rafsmsc": _metrics(1e-3, 0.5e-3)},
    })
    assert lines[:4] == [
        "- uncertain: rafsmsc run missing: claim not checked",
        "- disturbance: ctc run missing: claim not checked",
        "- offset: rafsmsc run missing: claim not checked",
        "- offset: ctc run missing: claim not checked",
    ]
    assert len(lines) == 6 and all("holds" in s for s in lines[4:])
    assert not any("nominal" in s for s in lines)


def test_comparison_markdown_layout():
    """The text both ``rapm-cosim compare`` and ``rapm-cosim paper`` write (same layout as before
    the two were merged into one function)."""
    table = {"uncertain": {"ctc": _metrics(2e-3, 1e-3), "rafsmsc": _metrics(1e-3, 0.5e-3)}}
    compare_text = comparison_markdown("Controller comparison (in-process runner)", "rapm-cosim compare --out x",
                                       table)
    assert compare_text == ("# Controller comparison (in-process runner)\n\nGenerated by "
                            "`rapm-cosim compare --out x`.\n\n" + format_table(table)
                            + "\n\n## The paper's claim\n\n" + "\n".join(check_claim(table)) + "\n")
    paper_text = comparison_markdown("The paper's comparison by co-simulation", "rapm-cosim paper --out d",
                                     table, note="(fmpy master, Gauss-Seidel, 1 ms)")
    assert paper_text.startswith("# The paper's comparison by co-simulation\n\nGenerated by "
                                 "`rapm-cosim paper --out d` (fmpy master, Gauss-Seidel, 1 ms).\n\n| scenario |")


def test_run_comparison_writes_the_table_and_the_metrics(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="rapm_cosim")
    out = run_comparison(tmp_path, controllers=["ctc"], scenarios=["uncertain"], stop_time=0.05)
    logged = [r.getMessage() for r in caplog.records if r.name == "rapm_cosim.app.compare"]
    assert list(out) == ["uncertain"] and list(out["uncertain"]) == ["ctc"]
    m = out["uncertain"]["ctc"]
    assert m["completed"] is True and math.isclose(m["final_time"], 0.05)
    stored = json.loads((tmp_path / "comparison.json").read_text())
    assert stored == json.loads(json.dumps(out))
    per_run = json.loads((tmp_path / "uncertain" / "ctc" / "metrics.json").read_text())
    assert per_run["rms_e"] == m["rms_e"]
    assert (tmp_path / "uncertain" / "ctc" / "results.csv").exists()
    text = (tmp_path / "comparison.md").read_text()
    assert text.startswith("# Controller comparison (in-process runner)\n\nGenerated by `rapm-cosim compare "
                           f"--out {tmp_path} --stop-time 0.05 --step 0.001 --substeps 1`.")
    assert "| uncertain | ctc |" in text
    assert "- uncertain: rafsmsc run missing: claim not checked" in text
    assert len(logged) == 1 and logged[0].startswith("uncertain    ctc")
