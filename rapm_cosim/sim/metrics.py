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


#: the unit of every metric and run fact in ``metrics.json`` (SI, FMI notation; the files are in SI,
#: the tables and summary lines in mm, see :mod:`rapm_cosim.app.compare`)
_UNIT_OF_PREFIX = (("rms_tau", "N.m"), ("max_tau", "N.m"), ("tv_rate_tau", "N.m/s"), ("tv_tau", "N.m"),
                   ("rms_", "m"), ("max_", "m"))
RUN_FACT_UNITS = {"final_time": "s", "stop_time": "s", "requested_stop_time": "s", "last_time": "s",
                  "start_time": "s", "step": "s", "elapsed": "s", "settle_time": "s", "bound": "m"}


def metric_unit(name: str) -> str | None:
    """The unit of metric ``name`` (``rms_e`` -> ``m``, ``tv_rate_tau1`` -> ``N.m/s``), None if it has none.

    Parameters
    ----------
    name : str
        A key of :func:`compute_metrics` or a run fact of ``metrics.json`` (``stop_time``, ``step``).

    Returns
    -------
    str or None
        The unit in FMI notation.
    """
    if name in RUN_FACT_UNITS:
        return RUN_FACT_UNITS[name]
    for prefix, unit in _UNIT_OF_PREFIX:
        if name.startswith(prefix):
            return unit
    return None


def metric_units(metrics: Mapping[str, object]) -> dict[str, str]:
    """The ``units`` entry of ``metrics.json``: every key of ``metrics`` that has a unit -> its unit.

    Parameters
    ----------
    metrics : Mapping[str, object]
        The metrics and run facts.

    Returns
    -------
    dict[str, str]
        Key -> unit.
    """
    out = {}
    for k, v in metrics.items():
        unit = metric_unit(k)
        if unit is not None and (v is None or isinstance(v, (int, float))) and not isinstance(v, bool):
            out[k] = unit
    return out


def write_metrics(path: Path, metrics: Mapping) -> None:
    """metrics.json: plain JSON, floats at full precision, NaN written as null, and a ``units``
    entry (:func:`metric_units`) naming the unit of every quantity; written atomically."""
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()
             if k != "units"}
    clean["units"] = metric_units(clean)
    atomic_write_text(path, json.dumps(clean, indent=2, sort_keys=False) + "\n")  # never half-written


class StreamingMetrics:
    """:func:`compute_metrics` over rows that arrive in blocks, in bounded memory.

    ``add(block)`` takes an array of rows (columns ``names``); :meth:`result` gives the
    metrics. Up to ``exact_rows`` rows are kept and the metrics computed exactly as
    :func:`compute_metrics` does; past that the blocks are folded into running sums
    (sums of squares, maxima, total variation), equal to the exact values to rounding.
    """

    _KEYS = ("e", "ex", "ey", "contour")

    def __init__(self, names: list[str], settle_time: float = SETTLE_TIME, exact_rows: int = 100_000) -> None:
        self.index = {n: i for i, n in enumerate(names)}
        self.settle = settle_time
        self.exact_rows = exact_rows
        self.kept: list[np.ndarray] | None = []
        self.n_kept = 0
        self.sq: dict[str, float] = {}
        self.count: dict[str, int] = {}
        self.mx: dict[str, float] = {}
        self.tau_last: dict[int, float | None] = {1: None, 2: None, 3: None}
        self.tv = {1: 0.0, 2: 0.0, 3: 0.0}
        self.t_first = math.nan
        self.t_last = math.nan
        self.all_finite = True
        self.n = 0

    def usable(self) -> bool:
        needed = ("time", "trajectory.x_d", "trajectory.y_d", "trajectory.vx_d", "trajectory.vy_d", "plant.x",
                  "plant.y", "controller.tau_a1", "controller.tau_a2", "controller.tau_a3")
        return all(n in self.index for n in needed)

    def _columns(self, block: np.ndarray) -> dict[str, np.ndarray]:
        return {n: block[:, i] for n, i in self.index.items()}

    def add(self, block: np.ndarray) -> None:
        if not len(block):
            return
        if self.kept is not None:
            self.kept.append(np.array(block, dtype=float))
            self.n_kept += len(block)
            if self.n_kept <= self.exact_rows:
                return
            kept, self.kept = self.kept, None
            for b in kept:
                self._fold(b)
            return
        self._fold(np.asarray(block, dtype=float))

    def _acc(self, key: str, values: np.ndarray) -> None:
        self.sq[key] = self.sq.get(key, 0.0) + float(np.sum(np.square(values)))
        self.count[key] = self.count.get(key, 0) + values.size
        if values.size:
            m = float(np.max(np.abs(values)))
            old = self.mx.get(key, -math.inf)
            self.mx[key] = math.nan if (math.isnan(m) or math.isnan(old)) else max(old, m)

    def _fold(self, block: np.ndarray) -> None:
        r = self._columns(block)
        t = r["time"]
        if self.n == 0:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        self.n += len(t)
        ex = r["trajectory.x_d"] - r["plant.x"]
        ey = r["trajectory.y_d"] - r["plant.y"]
        en = np.hypot(ex, ey)
        ec = contour_error_series(r)
        if not np.all(np.isfinite(en)):
            self.all_finite = False
        settled = t >= self.settle - 1e-12
        for suffix, mask in (("", slice(None)), ("_settled", settled)):
            for key, arr in zip(self._KEYS, (en, ex, ey, ec), strict=True):
                self._acc(key + suffix, arr[mask])
        for i in (1, 2, 3):
            tau = r[f"controller.tau_a{i}"]
            tau = tau[np.isfinite(tau)]
            if not tau.size:
                continue
            self._acc(f"tau{i}", tau)
            last = self.tau_last[i]
            seq = tau if last is None else np.concatenate(([last], tau))
            self.tv[i] += float(np.sum(np.abs(np.diff(seq))))
            self.tau_last[i] = float(tau[-1])

    def result(self) -> dict[str, float | bool]:
        if self.kept is not None:
            if not self.kept:
                return {}
            return compute_metrics(self._columns(np.concatenate(self.kept)), self.settle)
        out: dict[str, float | bool] = {}

        def rms(key: str) -> float:
            c = self.count.get(key, 0)
            return math.sqrt(self.sq[key] / c) if c else math.nan

        for suffix in ("", "_settled"):
            for key in self._KEYS:
                name = "e" if key == "e" else key
                out[f"rms_{name}{suffix}"] = rms(key + suffix)
                out[f"max_{name}{suffix}"] = self.mx.get(key + suffix, math.nan)
        duration = self.t_last - self.t_first if self.n > 1 else math.nan
        for i in (1, 2, 3):
            out[f"rms_tau{i}"] = rms(f"tau{i}")
            out[f"max_tau{i}"] = self.mx.get(f"tau{i}", math.nan)
            out[f"tv_tau{i}"] = self.tv[i]
            out[f"tv_rate_tau{i}"] = self.tv[i] / duration if duration > 0 else math.nan
        out["final_time"] = self.t_last
        max_e = self.mx.get("e", math.nan)
        out["bounded"] = bool(self.all_finite and self.n > 0 and max_e < BOUND)
        return out
