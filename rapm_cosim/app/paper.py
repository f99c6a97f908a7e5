"""The paper's comparison by co-simulation: what ``rapm-cosim paper`` does.

Runs both shipped systems (rose-ctc, rose-rafsmsc) in every scenario with the
fmpy master (Gauss-Seidel), and writes ``DIR/<scenario>/<system>/{results.csv,
results.units.json, metrics.json}``, ``DIR/comparison.md`` (metrics table and the check of
the paper's claim), ``DIR/comparison.json``, per scenario ``DIR/fig4_<scenario>.png``
(the desired path and desired + k x the tracking error, k on the figure),
``DIR/fig5_<scenario>.png`` (x, y tracking errors and x, y synchronisation errors over
time), ``DIR/torques_<scenario>.png`` (both controllers' torques over time) and
``DIR/sliding_terms_<scenario>.png`` (RAFSMSC's eps and K terms over time), and once
``DIR/fuzzy_membership.png`` and ``DIR/fuzzy_surfaces.png``. :attr:`PaperReport.files`
lists every file written.

An interrupted comparison resumes: ``DIR/paper.runs.json`` records, for each run, what it
was asked (system, scenario, stop time, parameters) and, once it completed, the SHA-256 of
each FMU it ran. A second call on ``DIR`` reads back every run whose record matches the call
and whose FMUs are unchanged, and runs the others again (replacing the folders of this
comparison's unfinished runs); a run folder the record does not describe is refused as
before, unless ``overwrite``.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rapm_cosim.app.compare import comparison_markdown, param_options
from rapm_cosim.app.runs import Run, read_run, run_system
from rapm_cosim.common.units import units_path
from rapm_cosim.sim.scenarios import SCENARIOS

log = logging.getLogger(__name__)

SYSTEMS = {"rose-ctc": "ctc", "rose-rafsmsc": "rafsmsc"}


@dataclass
class PaperReport:
    """What :func:`run_paper` produced: every run, the table and the files written."""

    runs: list[Run] = field(default_factory=list)
    table: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    markdown: str = ""
    files: list[Path] = field(default_factory=list)

    @property
    def all_completed(self) -> bool:
        return all(r.completed for r in self.runs)


#: the resume record of a comparison, in its folder
RUNS_FILE = "paper.runs.json"
_FORMAT = "rapm-cosim paper runs 1"


def run_paper(out_dir: Path | str, fmu_dir: Path | str = "fmus", stop_time: float | None = None,
              progress: Callable[[float, float], None] | None = None,
              overwrite: bool = False, params: Mapping[str, Any] | None = None, scale: str = "own") -> PaperReport:
    """Run the comparison and write its files; raises what :func:`run_system` raises.
    ``params`` (``component.name``) are set in every run, after each scenario's.
    ``out_dir`` is locked for the whole comparison; a finished comparison in it is refused
    unless ``overwrite``, an unfinished one resumes (see the module). Each run is logged
    (``rapm_cosim.app.paper``, INFO) as it starts or is resumed. ``scale``: the figures'
    (:func:`rapm_cosim.app.figures.run_figures`)."""
    from rapm_cosim.app.plot import _check_scale
    from rapm_cosim.common.output_dir import prepare_output_dir

    _check_scale(scale)
    out = Path(out_dir)
    with prepare_output_dir(out, overwrite=overwrite, purpose="paper", files=("comparison.md", "comparison.json")):
        return _run_paper(out, out_dir, fmu_dir, stop_time, progress, overwrite, dict(params or {}), scale)


def _digest(path: str) -> str | None:
    try:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return h.hexdigest()
    except OSError:
        return None


def _request(system: str, scenario: str, stop_time: float | None, params: Mapping[str, Any]) -> dict[str, Any]:
    """What a run was asked, as the resume record keeps it (JSON: params as text)."""
    return {"system": system, "scenario": scenario, "stop_time": stop_time,
            "params": {k: repr(v) if not isinstance(v, str) else v for k, v in sorted(params.items())}}


def _read_record(out: Path) -> dict[str, Any]:
    try:
        doc = json.loads((out / RUNS_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return doc["runs"] if isinstance(doc, dict) and doc.get("format") == _FORMAT and isinstance(
        doc.get("runs"), dict) else {}


def _resumable(entry: Any, request: Mapping[str, Any], run_dir: Path) -> Run | None:
    """The earlier run in ``run_dir`` if the record says it completed as ``request`` asks,
    with FMUs whose files are unchanged; else None."""
    if not isinstance(entry, dict) or entry.get("request") != request or not entry.get("fmus"):
        return None
    try:
        run = read_run(run_dir)
    except (OSError, ValueError, KeyError):
        return None
    if not run.completed or set(run.fmus) != set(entry["fmus"]):
        return None
    if any(_digest(path) != entry["fmus"][comp] for comp, path in run.fmus.items()):
        return None
    return run


def _run_paper(out: Path, out_dir: Path | str, fmu_dir: Path | str, stop_time: float | None,
               progress: Callable[[float, float], None] | None, overwrite: bool,
               params: dict[str, Any], scale: str) -> PaperReport:
    from rapm_cosim.app.figures import fuzzy_figures, run_figures
    from rapm_cosim.common.atomic import atomic_write_text

    report = PaperReport()
    record = {} if overwrite else _read_record(out)

    def note(name: str, entry: dict[str, Any]) -> None:
        record[name] = entry
        atomic_write_text(out / RUNS_FILE, json.dumps({"format": _FORMAT, "runs": record}, indent=1) + "\n")

    for scen in SCENARIOS:
        report.table[scen] = {}
        runs = {}
        for system, label in SYSTEMS.items():
            run_dir = out / scen / system
            name = f"{scen}/{system}"
            request = _request(system, scen, stop_time, params)
            resumed = _resumable(record.get(name), request, run_dir)
            if resumed is not None:
                log.info("%s / %s: resumed from %s", scen, system, run_dir)
                run = resumed
            else:
                log.info("%s / %s", scen, system)
                ours = isinstance(record.get(name), dict) and record[name].get("request") == request
                note(name, {"request": request})
                run = run_system(system, run_dir, scenario=scen, stop_time=stop_time, params=params,
                                 fmu_dir=Path(fmu_dir), progress=progress, overwrite=overwrite or ours)
                if run.completed:
                    note(name, {"request": request, "fmus": {c: _digest(p) for c, p in run.fmus.items()}})
            report.runs.append(run)
            report.table[scen][label] = dict(run.info)
            runs[label.upper()] = run.results.as_dict()
            csv = run_dir / "results.csv"
            report.files += [p for p in (csv, units_path(csv), run_dir / "metrics.json") if p.exists()]
        report.files += run_figures(runs, out, scen, scale)
    report.files += fuzzy_figures(out)
    atomic_write_text(out / "comparison.json", json.dumps(report.table, indent=1) + "\n")
    report.markdown = comparison_markdown("The paper's comparison by co-simulation",
                                          f"rapm-cosim paper --out {out_dir}" + param_options(params), report.table,
                                          note="(fmpy master, Gauss-Seidel, 1 ms)")
    atomic_write_text(out / "comparison.md", report.markdown)
    report.files += [out / "comparison.json", out / "comparison.md", out / RUNS_FILE]
    return report
