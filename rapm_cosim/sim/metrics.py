"""Performance metrics computed from time series (no simulation needed to test them).

All functions take a results mapping ``component.variable -> array`` as written
by the runner and the master (see :mod:`rapm_cosim.common.results_csv`). Tracking error
e = P_d - P (true plant state), contour error = the component of e normal to the
desired path (n . e, n = (-sin theta, cos theta), theta the tangent angle of the
reference), torques as applied over each step (the NaN at the stop time is
ignored).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from rapm_cosim.common.files import atomic_write_text

#: metrics are also reported for the part of the run after this time [s] (transient excluded)
SETTLE_TIME = 0.5

#: a run counts as bounded when the tracking error stays below this [m] (the rose has radius 0.1 m)
BOUND = 0.05


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else float("nan")


def _max(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if a.size else float("nan")


def contour_error_series(r: Mapping[str, np.ndarray]) -> np.ndarray:
    """Signed contour error n . e [m] at every row."""
    ex = r["trajectory.x_d"] - r["plant.x"]
    ey = r["trajectory.y_d"] - r["plant.y"]
    theta = np.arctan2(r["trajectory.vy_d"], r["trajectory.vx_d"])
    return -np.sin(theta) * ex + np.cos(theta) * ey


def contour_vector_series(r: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The synchronisation (contour) error vector e_s = H e (eq. 10) at every row, (x, y) [m]."""
    theta = np.arctan2(r["trajectory.vy_d"], r["trajectory.vx_d"])
    ec = contour_error_series(r)
    return -np.sin(theta) * ec, np.cos(theta) * ec


def compute_metrics(r: Mapping[str, np.ndarray], settle_time: float = SETTLE_TIME) -> dict[str, float | bool]:
    """RMS / max tracking error (norm, x, y), RMS / max contour error, each over the whole run
    and after ``settle_time``; RMS / max torque and total variation of the torque
    per actuator (chattering measure, [N m] summed over the run and per second)."""
    t = r["time"]
    ex = r["trajectory.x_d"] - r["plant.x"]
    ey = r["trajectory.y_d"] - r["plant.y"]
    en = np.hypot(ex, ey)
    ec = contour_error_series(r)
    out: dict[str, float] = {}
    for suffix, mask in (("", np.ones_like(t, dtype=bool)), ("_settled", t >= settle_time - 1e-12)):
        out[f"rms_e{suffix}"] = _rms(en[mask])
        out[f"max_e{suffix}"] = _max(en[mask])
        out[f"rms_ex{suffix}"] = _rms(ex[mask])
        out[f"max_ex{suffix}"] = _max(ex[mask])
        out[f"rms_ey{suffix}"] = _rms(ey[mask])
        out[f"max_ey{suffix}"] = _max(ey[mask])
        out[f"rms_contour{suffix}"] = _rms(ec[mask])
        out[f"max_contour{suffix}"] = _max(ec[mask])
    duration = float(t[-1] - t[0]) if t.size > 1 else float("nan")
    for i in (1, 2, 3):
        tau = r[f"controller.tau_a{i}"]
        tau = tau[np.isfinite(tau)]
        out[f"rms_tau{i}"] = _rms(tau)
        out[f"max_tau{i}"] = _max(tau)
        tv = float(np.sum(np.abs(np.diff(tau)))) if tau.size > 1 else 0.0
        out[f"tv_tau{i}"] = tv
        out[f"tv_rate_tau{i}"] = tv / duration if duration > 0 else float("nan")
    out["final_time"] = float(t[-1]) if t.size else float("nan")
    out["bounded"] = bool(np.all(np.isfinite(en)) and en.size > 0 and _max(en) < BOUND)
    return out


def write_metrics(path: Path, metrics: Mapping) -> None:
    """metrics.json: plain JSON, floats at full precision, NaN written as null."""
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}
    atomic_write_text(path, json.dumps(clean, indent=2, sort_keys=False) + "\n")  # never half-written
