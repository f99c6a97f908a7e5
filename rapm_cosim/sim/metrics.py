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
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.atomic import atomic_write_text

#: metrics are also reported for the part of the run after this time [s] (transient excluded)
SETTLE_TIME = 0.5

#: a run counts as bounded when the tracking error stays below this [m] (the rose has radius 0.1 m)
BOUND = 0.05


_SETTLED = " after the settling time (t >= 0.5 s)"


def _metric(unit: str, doc: str) -> Any:
    return field(metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class Metrics:
    """The metrics of a run, in SI: the one definition, each field with its unit and meaning
    (:meth:`unit_of`, :meth:`units`; ``Metrics.unit_of("rms_e") == "m"``).

    Tracking error e = P_d - P, contour error n . e (normal to the desired path); the
    ``_settled`` fields leave out t < :data:`SETTLE_TIME`; torques as applied over each step.
    ``metrics["rms_e"]`` reads a field like ``metrics.rms_e``.
    """

    rms_e: float = _metric("m", "RMS tracking error norm |P_d - P|")
    max_e: float = _metric("m", "max tracking error norm")
    rms_ex: float = _metric("m", "RMS tracking error, x")
    max_ex: float = _metric("m", "max |tracking error|, x")
    rms_ey: float = _metric("m", "RMS tracking error, y")
    max_ey: float = _metric("m", "max |tracking error|, y")
    rms_contour: float = _metric("m", "RMS contour error n . e")
    max_contour: float = _metric("m", "max |contour error|")
    rms_e_settled: float = _metric("m", "RMS tracking error norm |P_d - P|" + _SETTLED)
    max_e_settled: float = _metric("m", "max tracking error norm" + _SETTLED)
    rms_ex_settled: float = _metric("m", "RMS tracking error, x" + _SETTLED)
    max_ex_settled: float = _metric("m", "max |tracking error|, x" + _SETTLED)
    rms_ey_settled: float = _metric("m", "RMS tracking error, y" + _SETTLED)
    max_ey_settled: float = _metric("m", "max |tracking error|, y" + _SETTLED)
    rms_contour_settled: float = _metric("m", "RMS contour error n . e" + _SETTLED)
    max_contour_settled: float = _metric("m", "max |contour error|" + _SETTLED)
    rms_tau1: float = _metric("N.m", "RMS torque of actuator 1")
    max_tau1: float = _metric("N.m", "max |torque| of actuator 1")
    tv_tau1: float = _metric("N.m", "total variation of torque 1 over the run (chattering)")
    tv_rate_tau1: float = _metric("N.m/s", "total variation of torque 1 per second")
    rms_tau2: float = _metric("N.m", "RMS torque of actuator 2")
    max_tau2: float = _metric("N.m", "max |torque| of actuator 2")
    tv_tau2: float = _metric("N.m", "total variation of torque 2 over the run (chattering)")
    tv_rate_tau2: float = _metric("N.m/s", "total variation of torque 2 per second")
    rms_tau3: float = _metric("N.m", "RMS torque of actuator 3")
    max_tau3: float = _metric("N.m", "max |torque| of actuator 3")
    tv_tau3: float = _metric("N.m", "total variation of torque 3 over the run (chattering)")
    tv_rate_tau3: float = _metric("N.m/s", "total variation of torque 3 per second")
    max_tau: float = _metric("N.m", "max |torque| over the three actuators")
    tv_tau: float = _metric("N.m", "total variation of the torques, summed over the three actuators")
    tv_rate_tau: float = _metric("N.m/s", "total variation of the torques per second, summed over the actuators")
    final_time: float = _metric("s", "time of the last row")
    bounded: bool = _metric("", "the tracking error stayed finite and below 0.05 m")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Every field, in order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def unit_of(cls, name: str) -> str:
        """The unit of field ``name`` (``""``: dimensionless).

        Raises
        ------
        KeyError
            No such field.
        """
        for f in fields(cls):
            if f.name == name:
                return str(f.metadata["unit"])
        raise KeyError(f"no metric {name!r} (metrics: {', '.join(cls.names())})")

    @classmethod
    def units(cls) -> dict[str, str]:
        """Field -> unit, every field."""
        return {f.name: str(f.metadata["unit"]) for f in fields(cls)}

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> Metrics | None:
        """The metrics in ``m`` (a ``metrics.json`` mapping); None when ``m`` lacks any
        (a run of a system without the shipped columns). A null (NaN in the file) becomes
        ``nan``."""
        names = cls.names()
        if not all(n in m for n in names):
            return None
        values: dict[str, Any] = {n: (math.nan if m[n] is None and n != "bounded" else m[n]) for n in names}
        values["bounded"] = bool(values["bounded"])
        return cls(**values)

    def as_dict(self) -> dict[str, float | bool]:
        """Field -> value."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def __getitem__(self, name: str) -> float | bool:
        if name not in self.names():
            raise KeyError(f"no metric {name!r} (metrics: {', '.join(self.names())})")
        return getattr(self, name)


#: the columns the metrics are computed from (the torques: under these names, or the
#: columns that feed the plant's torque inputs, :class:`StreamingMetrics`' ``sources``)
NEEDED_COLUMNS = ("time", "trajectory.x_d", "trajectory.y_d", "trajectory.vx_d", "trajectory.vy_d", "plant.x",
                  "plant.y", "controller.tau_a1", "controller.tau_a2", "controller.tau_a3")
#: the columns of the tracking and contour errors, and of the torques
ERROR_COLUMNS = NEEDED_COLUMNS[:7]
TORQUE_COLUMNS = NEEDED_COLUMNS[7:]
#: the metrics computed from the torques (all others need only :data:`ERROR_COLUMNS`)
TORQUE_METRICS = tuple(f.name for f in fields(Metrics) if "tau" in f.name)


def _with_totals(out: dict[str, Any]) -> Metrics:
    """The metrics from the per-actuator and error values: the totals over the actuators added."""
    out["max_tau"] = max(out[f"max_tau{i}"] for i in (1, 2, 3))
    out["tv_tau"] = sum(out[f"tv_tau{i}"] for i in (1, 2, 3))
    out["tv_rate_tau"] = sum(out[f"tv_rate_tau{i}"] for i in (1, 2, 3))
    return Metrics(**out)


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


def compute_metrics(r: Mapping[str, np.ndarray], settle_time: float = SETTLE_TIME) -> Metrics:
    """RMS / max tracking error (norm, x, y), RMS / max contour error, each over the whole run
    and after ``settle_time``; RMS / max torque and total variation of the torque
    per actuator (chattering measure, [N m] summed over the run and per second), and their
    totals over the actuators. ``r``: column -> values, every one of :data:`NEEDED_COLUMNS`."""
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
    return _with_totals(out)


#: the unit of every run fact of ``metrics.json`` that has one (the metrics' units are
#: :class:`Metrics`'); the files are in SI, the tables and summary lines in mm
#: (see :mod:`rapm_cosim.app.compare`)
RUN_FACT_UNITS = {"stop_time": "s", "requested_stop_time": "s", "last_time": "s", "terminated_at": "s",
                  "start_time": "s", "step": "s", "elapsed": "s", "settle_time": "s", "bound": "m"}


def metric_unit(name: str) -> str | None:
    """The unit of metric or run fact ``name`` (``rms_e`` -> ``m``, ``tv_rate_tau1`` -> ``N.m/s``),
    None if it has none.

    Parameters
    ----------
    name : str
        A field of :class:`Metrics` or a run fact of ``metrics.json`` (``stop_time``, ``step``).

    Returns
    -------
    str or None
        The unit in FMI notation.
    """
    if name in RUN_FACT_UNITS:
        return RUN_FACT_UNITS[name]
    try:
        return Metrics.unit_of(name) or None
    except KeyError:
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


def metrics_document(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The content of ``metrics.json`` for ``metrics`` (run facts and metric values): NaN and
    infinities as None (null), and a ``units`` entry (:func:`metric_units`) naming the unit
    of every quantity. What a run returns as its ``info`` is this, so it equals the file."""
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()
             if k != "units"}
    clean["units"] = metric_units(clean)
    return clean


def write_metrics(path: Path, metrics: Mapping[str, Any], durable: bool = True) -> dict[str, Any]:
    """Write ``metrics.json`` (:func:`metrics_document`: plain JSON, floats at full precision,
    NaN as null, the units), atomically (``durable``: synced to disk); returns what was written."""
    doc = metrics_document(metrics)
    atomic_write_text(path, json.dumps(doc, indent=2, sort_keys=False) + "\n", durable)  # never half-written
    return doc


class StreamingMetrics:
    """:func:`compute_metrics` over rows that arrive in blocks, in bounded memory.

    ``add(block)`` takes an array of rows (columns ``names``); :meth:`result` gives the
    metrics. Up to ``exact_rows`` rows are kept and the metrics computed exactly as
    :func:`compute_metrics` does; past that the blocks are folded into running sums
    (sums of squares, maxima, total variation), equal to the exact values to rounding.
    """

    _KEYS = ("e", "ex", "ey", "contour")

    def __init__(self, names: list[str], settle_time: float = SETTLE_TIME, exact_rows: int = 100_000,
                 sources: Mapping[str, tuple[str, float, float]] | None = None) -> None:
        """``sources``: a needed column (``controller.tau_a1``) -> the column that holds it and
        the conversion to it (``value = factor * column + offset``), where it is named otherwise
        (the columns that feed the plant's torque inputs). Without the error columns there are
        no metrics; without the torque columns the torque metrics are :attr:`missing`."""
        index = {n: i for i, n in enumerate(names)}
        where = {n: (sources or {}).get(n, (n, 1.0, 0.0)) for n in NEEDED_COLUMNS}
        absent = [n for n in NEEDED_COLUMNS if where[n][0] not in index]
        #: metric -> why it cannot be computed (the columns it needs are not in the run)
        self.missing: dict[str, str] = {}
        #: positions of the needed columns in a block (None: an error column is missing, no metrics)
        self.positions: list[int] | None = [index.get(where[n][0], 0) for n in NEEDED_COLUMNS]
        #: block positions set to NaN (absent torques), or converted: (position, factor, offset)
        self.blank = [j for j, n in enumerate(NEEDED_COLUMNS) if n in absent]
        self.convert = [(j, where[n][1], where[n][2]) for j, n in enumerate(NEEDED_COLUMNS)
                        if n not in absent and (where[n][1] != 1.0 or where[n][2] != 0.0)]
        if any(n in ERROR_COLUMNS for n in absent):
            self.positions = None
            why = f"the run has no column {', '.join(n for n in absent if n in ERROR_COLUMNS)}"
            self.missing = dict.fromkeys(Metrics.names(), why)
        elif absent:
            why = (f"no column feeds the plant's torque inputs (looked for "
                   f"{', '.join(where[n][0] for n in absent)})")
            self.missing = dict.fromkeys(TORQUE_METRICS, why)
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

    def _columns(self, block: np.ndarray) -> dict[str, np.ndarray]:
        return {n: block[:, i] for i, n in enumerate(NEEDED_COLUMNS)}

    def add(self, block: np.ndarray) -> None:
        """Fold in a block of rows (its columns: the ``names`` given at construction)."""
        if not len(block) or self.positions is None:
            return
        block = np.asarray(block, dtype=float)[:, self.positions]  # a copy of the needed columns only
        for j in self.blank:
            block[:, j] = math.nan
        for j, factor, offset in self.convert:
            block[:, j] = factor * block[:, j] + offset
        if self.kept is not None:
            self.kept.append(block)
            self.n_kept += len(block)
            if self.n_kept <= self.exact_rows:
                return
            kept, self.kept = self.kept, None
            for b in kept:
                self._fold(b)
            return
        self._fold(block)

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

    def available(self) -> dict[str, Any]:
        """What ``metrics.json`` holds of the metrics: every metric that can be computed and,
        if some cannot, ``metrics_missing`` (metric -> why); empty without a row."""
        if self.positions is None:
            return {"metrics_missing": dict(self.missing)}
        m = self.result() if not self.missing else self._computed()
        if m is None:
            return {}
        out: dict[str, Any] = {k: v for k, v in m.as_dict().items() if k not in self.missing}
        if self.missing:
            out["metrics_missing"] = dict(self.missing)
        return out

    def result(self) -> Metrics | None:
        """The metrics of the rows so far (None: no row, or a column a metric needs missing:
        :meth:`available` has the others)."""
        if self.missing:
            return None
        return self._computed()

    def _computed(self) -> Metrics | None:
        if self.kept is not None:
            if not self.kept:
                return None
            return compute_metrics(self._columns(np.concatenate(self.kept)), self.settle)
        out: dict[str, Any] = {}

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
        return _with_totals(out)
