"""The records of a batch: the resume log ``runs.jsonl`` read back, the record of a run that
was lost (its worker died, its task was cancelled), and ``table.csv`` (one row per run, in
study order: its parameters, outcome and metrics) written and read.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.common.atomic import atomic_output
from rapm_cosim.study.execute import SUMMARY
from rapm_cosim.study.spec import Variation

__all__ = ["TABLE_FIXED", "TABLE_TAIL", "read_table", "write_table"]


TABLE_FIXED = ("index", "key", "controller", "law", "scenario", "sample", "status")
TABLE_TAIL = ("bounded", "saturated", "error_component", "error_time", "error", "wall_s")


# ---------------------------------------------------------------------- records
def _read_log(path: Path) -> dict[str, dict[str, Any]]:
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line torn by a kill
        if isinstance(rec, dict) and "key" in rec:
            done[rec["key"]] = rec
    return done


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else repr(v))
    return str(v)


def write_table(records: Sequence[dict[str, Any]], path: Path) -> Path:
    """The study table: fixed columns, the parameters (sorted), the metrics, the outcome."""
    params = sorted({k for r in records for k in r.get("params", {})})
    header = [*TABLE_FIXED, *params, *SUMMARY, *TABLE_TAIL]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in records:
            p = r.get("params", {})
            w.writerow([_fmt(r.get(c)) for c in TABLE_FIXED] + [_fmt(p.get(c)) for c in params]
                       + [_fmt(r.get(c)) for c in SUMMARY] + [_fmt(r.get(c)) for c in TABLE_TAIL])
    return path


def read_table(path: str | Path) -> list[dict[str, str]]:
    """The rows of a study table (strings)."""
    with Path(path).open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _lost(v: Variation, key: str, why: str) -> dict[str, Any]:
    return {"key": key, "index": v.index, "controller": v.controller.label, "law": v.controller.law,
            "scenario": v.scenario, "sample": v.sample, "params": dict(v.params), "status": "failed",
            "error_component": "worker", "error_time": None, "error": why}
