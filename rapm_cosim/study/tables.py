"""The tables of a study's records: per controller (or per swept value) the outcome counts and
the median / p95 / max of the metrics, as rows and as markdown.

Metric definitions (one for the whole project): RMS tracking error |P_d - P| and RMS contour
error over the whole run; max |tau| the largest |tau_ai| of the three actuators;
TV(tau) = sum over the three actuators of sum_k |tau_ai(t_k+1) - tau_ai(t_k)| [N m] over
the run. A run *saturates* when max |tau| reaches tau_max (10 N m); it *fails* when it stops
early (the plant leaves the workspace, a singular pose); it is *unbounded* when the tracking
error reaches 5 cm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

METRICS = (("rms_e", 1e3, "RMS tracking [mm]"), ("rms_contour", 1e3, "RMS contour [mm]"),
           ("max_tau", 1.0, "max |tau| [N m]"), ("tv_tau", 1.0, "TV(tau) [N m]"))


def _stats(values: Sequence[float | None]) -> tuple[float, float, float]:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    return float(np.median(a)), float(np.percentile(a, 95)), float(a.max())


def outcome(rec: Mapping[str, Any]) -> str:
    """ok, saturated, unbounded or failed."""
    if rec.get("status") != "ok":
        return "failed"
    if not rec.get("bounded", False):
        return "unbounded"
    if rec.get("saturated", False):
        return "saturated"
    return "ok"


def summarize(records: Sequence[Mapping[str, Any]], by: str = "controller") -> list[dict[str, Any]]:
    """Per group: n, counts (failed, unbounded, saturated) and median/p95/max of each metric
    over the runs that completed."""
    groups: dict[Any, list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault(r.get(by) if by != "param" else None, []).append(r)
    out = []
    for g, rs in groups.items():
        row: dict[str, Any] = {by: g, "n": len(rs)}
        oc = [outcome(r) for r in rs]
        row.update(failed=oc.count("failed"), unbounded=oc.count("unbounded"),
                   saturated=sum(1 for r in rs if r.get("saturated")))
        done = [r for r in rs if r.get("status") == "ok"]
        for m, _, _ in METRICS:
            med, p95, mx = _stats([r.get(m) for r in done])
            row[f"{m}_median"], row[f"{m}_p95"], row[f"{m}_max"] = med, p95, mx
        out.append(row)
    return out


def _num(v: float, scale: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v * scale:.3g}"


def summary_markdown(rows: Sequence[Mapping[str, Any]], by: str = "controller") -> str:
    """The summary as a markdown table (median / p95 / max per metric)."""
    head = [by, "runs", "failed", "unbounded", "saturating"] + [f"{label} med / p95 / max" for _, _, label in METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r[by]), str(r["n"]), str(r["failed"]), str(r["unbounded"]), str(r["saturated"])]
        for m, scale, _ in METRICS:
            cells.append(" / ".join(_num(r[f"{m}_{s}"], scale) for s in ("median", "p95", "max")))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def sweep_value(rec: Mapping[str, Any], param: str) -> Any:
    return rec.get("params", {}).get(param)


def sweep_rows(records: Sequence[Mapping[str, Any]], param: str) -> list[dict[str, Any]]:
    """Per controller and swept value: median / p95 of the RMS tracking error and outcome counts."""
    groups: dict[tuple[str, Any], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((str(r["controller"]), sweep_value(r, param)), []).append(r)
    rows = []
    for (ctrl, value), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        oc = [outcome(r) for r in rs]
        done = [r for r in rs if r.get("status") == "ok" and r.get("bounded")]
        med, p95, _ = _stats([r.get("rms_e") for r in done])
        tmed, _, _ = _stats([r.get("tv_tau") for r in done])
        rows.append({"controller": ctrl, "value": value, "n": len(rs), "failed": oc.count("failed"),
                     "unbounded": oc.count("unbounded"), "saturated": sum(1 for r in rs if r.get("saturated")),
                     "rms_e_median": med, "rms_e_p95": p95, "tv_tau_median": tmed})
    return rows


def break_points(rows: Sequence[Mapping[str, Any]]) -> dict[str, tuple[Any, str] | None]:
    """Per controller: the first swept value where half the runs or more fail, leave the 5 cm
    bound or saturate, and which of these it is (None: it never breaks in the range)."""
    out: dict[str, tuple[Any, str] | None] = {}
    for r in rows:
        c = r["controller"]
        out.setdefault(c, None)
        if out[c] is not None:
            continue
        for what in ("failed", "unbounded", "saturated"):
            if 2 * r[what] >= r["n"] and r[what] > 0:
                out[c] = (r["value"], {"failed": "workspace exit / run stopped", "unbounded": "error > 5 cm",
                                       "saturated": "actuator saturation"}[what])
                break
    return out


def sweep_markdown(rows: Sequence[Mapping[str, Any]], label: str) -> str:
    lines = [f"| controller | {label} | runs | failed | unbounded | saturating | RMS tracking median / p95 [mm] "
             "| TV(tau) median [N m] |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['value']:g} | {r['n']} | {r['failed']} | {r['unbounded']} | "
                     f"{r['saturated']} | {_num(r['rms_e_median'], 1e3)} / {_num(r['rms_e_p95'], 1e3)} | "
                     f"{_num(r['tv_tau_median'], 1.0)} |")
    return "\n".join(lines) + "\n"
