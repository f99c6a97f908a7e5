"""Metrics on synthetic series with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rapm_cosim.sim.metrics import compute_metrics, contour_error_series


def _series(n=1001, dx=0.0, dy=0.0, tau=None):
    t = np.linspace(0.0, 1.0, n)
    # reference moving along +x at 0.2 m/s: the normal is +y
    r = {"time": t, "trajectory.x_d": 0.3 + 0.2 * t, "trajectory.y_d": np.full(n, 0.25),
         "trajectory.vx_d": np.full(n, 0.2), "trajectory.vy_d": np.zeros(n)}
    r["plant.x"] = r["trajectory.x_d"] - dx
    r["plant.y"] = r["trajectory.y_d"] - dy
    for i in (1, 2, 3):
        r[f"controller.tau_a{i}"] = np.zeros(n) if tau is None else tau
    return r


def test_constant_error_along_and_across_the_path():
    m = compute_metrics(_series(dx=3e-3, dy=4e-3))
    assert m["rms_e"] == pytest.approx(5e-3, rel=1e-12)
    assert m["max_ex"] == pytest.approx(3e-3, rel=1e-12)
    # only the y part is normal to a path moving along x
    assert m["rms_contour"] == pytest.approx(4e-3, rel=1e-12)
    assert m["bounded"] is True


def test_settled_window_excludes_the_transient():
    r = _series()
    r["plant.y"] = r["plant.y"] - np.where(r["time"] < 0.5, 1e-2, 1e-4)
    m = compute_metrics(r)
    assert m["max_e"] == pytest.approx(1e-2)
    assert m["max_e_settled"] == pytest.approx(1e-4)


def test_torque_measures_ignore_the_missing_last_value():
    n = 11
    tau = np.array([0.0, 1.0] * 5 + [math.nan])
    m = compute_metrics(_series(n=n, tau=tau))
    assert m["max_tau1"] == 1.0
    assert m["rms_tau1"] == pytest.approx(math.sqrt(0.5))
    assert m["tv_tau1"] == pytest.approx(9.0)  # 9 jumps of 1 N m between the 10 defined values


def test_contour_error_sign_follows_the_normal():
    r = _series(dy=2e-3)
    assert np.allclose(contour_error_series(r), 2e-3)


def test_unbounded_run_is_flagged():
    assert compute_metrics(_series(dx=0.1))["bounded"] is False


def _block(r, names):
    return np.column_stack([r[n] for n in names])


def test_torque_metrics_read_whatever_feeds_the_plant_with_its_conversion():
    from rapm_cosim.sim.metrics import StreamingMetrics

    r = _series(n=11, dx=3e-3, tau=np.linspace(0.0, 1.0, 11))
    expected = compute_metrics(r)
    # the controller's torques named tau1..tau3 and in N.mm: the sources name them and convert
    renamed = {("controller.tau" + n[-1] if "tau_a" in n else n): (v * 1000.0 if "tau_a" in n else v)
               for n, v in r.items()}
    names = list(renamed)
    s = StreamingMetrics(names, sources={f"controller.tau_a{i}": (f"controller.tau{i}", 1e-3, 0.0) for i in (1, 2, 3)})
    s.add(_block(renamed, names))
    got = s.result()
    assert got is not None and not s.missing
    for name, value in expected.as_dict().items():
        assert got[name] == pytest.approx(value, rel=1e-12, abs=1e-18), name
    # without the sources, nothing names the torques: they are missing, the errors are not
    s = StreamingMetrics(names)
    s.add(_block(renamed, names))
    doc = s.available()
    assert s.result() is None
    assert doc["rms_e"] == pytest.approx(3e-3) and doc["rms_contour"] == 0.0 and doc["bounded"] is True
    assert "rms_tau1" not in doc and "max_tau" not in doc
    assert set(doc["metrics_missing"]) == {n for n in expected.as_dict() if "tau" in n}
    assert "no column feeds the plant's torque inputs (looked for controller.tau_a1" in doc["metrics_missing"]["tv_tau"]


def test_without_the_plant_or_the_trajectory_no_metric_is_computed_and_each_says_why():
    from rapm_cosim.sim.metrics import Metrics, StreamingMetrics

    r = _series(n=11)
    names = [n for n in r if n != "plant.y"]
    s = StreamingMetrics(names)
    s.add(_block(r, names))
    doc = s.available()
    assert s.result() is None and set(doc) == {"metrics_missing"}
    assert set(doc["metrics_missing"]) == set(Metrics.names())
    assert doc["metrics_missing"]["rms_e"] == "the run has no column plant.y"
