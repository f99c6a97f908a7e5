"""The failure path of ``simulate``: a run that really fails keeps its partial files.

Two real failures: the plant pushed out of its workspace by a 300 N force (a
scenario added for the test), and a controller that raises part-way. In both, the run
returns its partial result with status ``failed``, results.csv keeps every row up to the
failure and metrics.json says ``completed: false`` with the error message, which the
returned document equals.
"""

# one `from rapm_cosim.X import Y` per name, so the imports can be re-pointed with sed
# ruff: noqa: I001

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from rapm_cosim.control.registry import make_controller
from rapm_cosim.model.disturbance import ForceProfile
from rapm_cosim.common.errors import InputError
from rapm_cosim.common.errors import WorkspaceError
from rapm_cosim.sim.metrics import compute_metrics
from rapm_cosim.model.plant import Plant
from rapm_cosim.common.results_csv import read_results
from rapm_cosim.sim.scenarios import SCENARIOS
from rapm_cosim.sim.scenarios import Scenario
from rapm_cosim.app.api import simulate

H = 1e-3
SHOVE = Scenario("shove", "a 300 N push along +x from t = 0.1 s",
                 disturbance=ForceProfile(pulse_fx=300.0, pulse_start=0.1, pulse_duration=1.0))


def _same(a, b):
    np.testing.assert_array_equal(a, b)   # NaN == NaN here (the controller columns of a last row)


@pytest.fixture
def shove(monkeypatch):
    monkeypatch.setitem(SCENARIOS, "shove", SHOVE)
    return "shove"


def test_plant_leaving_the_workspace_keeps_rows_up_to_the_failure(tmp_path, shove):
    out = tmp_path / "run"
    run = simulate("ctc", shove, out, stop_time=1.0, check=False)
    partial, doc = run.results, run.info
    assert partial.status == "failed" and partial.completed is False
    assert re.match(r"^plant failed at t = 0\.\d+ s: chain \d cannot reach P", partial.error)

    rows = read_results(out / "results.csv")
    n = len(rows["time"])
    assert 100 < n < 1000                                   # failed after the push started, before the end
    np.testing.assert_array_equal(rows["time"], np.arange(n) * H)
    for name, col in partial.as_dict().items():
        _same(rows[name], col)
    t_fail = rows["time"][-1]
    assert partial.error.startswith(f"plant failed at t = {t_fail:.6g} s")

    # up to the push the rows are those of the undisturbed run
    ok = read_results(simulate("ctc", "nominal", tmp_path / "ok", stop_time=0.1).csv_path)
    for name in ("plant.x", "plant.y", "controller.tau_a1"):
        _same(rows[name][:100], ok[name][:100])
    # the last row holds the last good state and the torques it got: stepping them really fails
    last = [float(rows[f"plant.{v}"][-1]) for v in ("x", "y", "vx", "vy")]
    tau = [float(rows[f"controller.tau_a{i}"][-1]) for i in (1, 2, 3)]
    plant = Plant(SHOVE.plant, last, disturbance=SHOVE.disturbance)
    with pytest.raises(WorkspaceError, match="cannot reach"):
        plant.step(float(t_fail), H, tau)

    m = json.loads((out / "metrics.json").read_text())
    assert m == doc
    assert m["completed"] is False and m["status"] == "failed" and m["error"] == partial.error
    assert m["controller"] == "ctc" and m["scenario"] == "shove" and m["stop_time"] == 1.0
    assert m["final_time"] == t_fail and m["bounded"] is False
    want = compute_metrics(rows)
    for key in ("rms_e", "max_e", "rms_contour", "max_tau1"):
        assert math.isclose(m[key], want[key], rel_tol=1e-12), key


def test_controller_failure_keeps_rows_and_reports_it(tmp_path, monkeypatch):
    """A controller that raises at t >= 0.05 s: the row at the failure has the state and no torque."""

    def failing(*args, **kwargs):
        ctrl = make_controller(*args, **kwargs)
        step = ctrl.step

        def broken(t, *inputs):
            if t >= 0.05 - 1e-12:
                raise InputError("sensor lost")
            return step(t, *inputs)

        ctrl.step = broken
        return ctrl

    monkeypatch.setattr("rapm_cosim.fmu.objects.make_controller", failing)
    out = tmp_path / "run"
    partial = simulate("rafsmsc", "offset", out, stop_time=0.2, check=False).results
    assert partial.status == "failed" and partial.error == "controller failed at t = 0.05 s: sensor lost"
    rows = read_results(out / "results.csv")
    assert len(rows["time"]) == 51 and rows["time"][-1] == pytest.approx(0.05)
    assert np.all(np.isfinite(rows["controller.tau_a1"][:50])) and math.isnan(rows["controller.tau_a1"][50])
    m = json.loads((out / "metrics.json").read_text())
    assert m["completed"] is False and m["error"] == "controller failed at t = 0.05 s: sensor lost"
    assert m["final_time"] == pytest.approx(0.05)
