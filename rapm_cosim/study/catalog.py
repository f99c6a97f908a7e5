"""The shipped studies (Monte Carlo of the paper's claim, sensitivity sweeps, fair comparison)
and their summaries (median / p95 / max per controller, counts of saturating and failed runs).

Plant distribution of the Monte Carlo (issue 11's audit): every link mass and inertia times
U[0.7, 1.3] (independently), payload U[0, 1] kg, Coulomb friction U[0, 0.1] N m and viscous
friction U[0, 0.05] N m s/rad at each actuated joint; the controllers keep the nominal model.

Metric definitions (one for the whole project): RMS tracking error |P_d - P| and RMS contour
error over the whole run; max |tau| the largest |tau_ai| of the three actuators;
TV(tau) = sum over the three actuators of sum_k |tau_ai(t_k+1) - tau_ai(t_k)| [N m] over
the run. A run *saturates* when max |tau| reaches tau_max (10 N m); it *fails* when it stops
early (the plant leaves the workspace, a singular pose); it is *unbounded* when the tracking
error reaches 5 cm.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.model.parameters import LINK_NAMES
from rapm_cosim.study.spec import ControllerSpec, Distribution, Study, Value

MC_CONTROLLERS = ("ctc", "rafsmsc", "rafsmsc-const", "rafsmsc-noadapt", "rafsmsc-nosync")
MC_SEED = 11
#: held-out plants (tuning reports) come from another seed than the training plants
HELD_OUT_SEED = 9001
TRAIN_SEED = 4242


def plant_distributions(payload: bool = True) -> dict[str, Distribution]:
    """The audit's plant distribution (see the module docstring)."""
    d: dict[str, Distribution] = {}
    for link in LINK_NAMES:
        for what in ("m", "I"):
            d[f"plant.{what}_{link}"] = Distribution("uniform", 0.7, 1.3, relative=True, name=f"plant.{what}_{link}")
    if payload:
        d["plant.m_payload"] = Distribution("uniform", 0.0, 1.0, name="plant.m_payload")
    for i in (1, 2, 3):
        d[f"plant.fc_{i}"] = Distribution("uniform", 0.0, 0.1, name=f"plant.fc_{i}")
        d[f"plant.fv_{i}"] = Distribution("uniform", 0.0, 0.05, name=f"plant.fv_{i}")
    return d


def controllers(names: Iterable[str | ControllerSpec]) -> tuple[ControllerSpec, ...]:
    return tuple(n if isinstance(n, ControllerSpec) else ControllerSpec(n, n) for n in names)


def montecarlo(runs: int = 30, seed: int = MC_SEED, names: Iterable[str | ControllerSpec] = MC_CONTROLLERS,
               stop_time: float | None = None, fixed: Mapping[str, Value] | None = None) -> Study:
    """``runs`` sampled plants x the controllers."""
    return Study(name="montecarlo", controllers=controllers(names), distributions=plant_distributions(),
                 samples=runs, seed=seed, stop_time=stop_time, fixed=dict(fixed or {}))


#: sweep name -> (parameter or None for cases, values, unit/label)
SWEEPS: dict[str, tuple[str, tuple[Any, ...], str]] = {
    "h": ("run.step", (0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.008, 0.010), "sample time h [s]"),
    "omega": ("trajectory.omega", (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0), "trajectory speed omega [rad/s]"),
    "noise": ("controller.noise_pos", (0.0, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4),
              "position noise std [m] (velocity noise std = 100/s x it)"),
    "payload": ("plant.m_payload", (0.0, 0.5, 1.0, 2.0, 3.0, 4.0), "payload [kg]"),
}


def sweep(kind: str, plants: int = 5, seed: int = MC_SEED, names: Iterable[str | ControllerSpec] = ("ctc", "rafsmsc"),
          values: Sequence[Any] | None = None, stop_time: float | None = None) -> Study:
    """A one-parameter sweep over ``plants`` sampled plants per value."""
    if kind not in SWEEPS:
        raise ParameterError("sweep", kind, f"one of {', '.join(SWEEPS)}")
    param, default, _ = SWEEPS[kind]
    vals = tuple(values if values is not None else default)
    dists = plant_distributions(payload=kind != "payload")
    if kind == "noise":
        cases = tuple({"controller.noise_pos": float(v), "controller.noise_vel": 100.0 * float(v),
                       "controller.noise_seed": 1} for v in vals)
        return Study(name="sweep-noise", controllers=controllers(names), distributions=dists, samples=plants,
                     seed=seed, cases=cases, stop_time=stop_time)
    return Study(name=f"sweep-{kind}", controllers=controllers(names), distributions=dists, samples=plants,
                 seed=seed, grid={param: vals}, stop_time=stop_time)


# ---------------------------------------------------------------------- summaries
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
