"""The paper's comparison by co-simulation: what ``rapm-cosim paper`` does.

Runs both shipped systems (rose-ctc, rose-rafsmsc) in every scenario with the
fmpy master (Gauss-Seidel), and writes ``DIR/<scenario>/<system>/{results.csv,
results.units.json, metrics.json}``, ``DIR/comparison.md`` (metrics table and the check of
the paper's claim), ``DIR/comparison.json``, per scenario ``DIR/fig4_<scenario>.png``
(desired and actual paths, the error magnified k times, k on the figure),
``DIR/fig5_<scenario>.png`` (x, y tracking errors and x, y synchronisation errors over
time), ``DIR/torques_<scenario>.png`` (both controllers' torques over time) and
``DIR/sliding_terms_<scenario>.png`` (RAFSMSC's eps and K terms over time), and once
``DIR/fuzzy_membership.png`` and ``DIR/fuzzy_surfaces.png``. :attr:`PaperReport.files`
lists every file written.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rapm_cosim.app.compare import comparison_markdown, param_options
from rapm_cosim.app.runs import Run, run_system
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


def run_paper(out_dir: Path | str, fmu_dir: Path | str = "fmus", stop_time: float | None = None,
              progress: Callable[[float, float], None] | None = None,
              overwrite: bool = False, params: Mapping[str, Any] | None = None) -> PaperReport:
    """Run the comparison and write its files; raises what :func:`run_system` raises.
    ``params`` (``component.name``) are set in every run, after each scenario's.
    ``out_dir`` is locked for the whole comparison; an earlier comparison in it is refused
    unless ``overwrite``. Each run is logged (``rapm_cosim.app.paper``, INFO) as it starts."""
    from rapm_cosim.common.files import prepare_output_dir

    out = Path(out_dir)
    with prepare_output_dir(out, overwrite=overwrite, purpose="paper", files=("comparison.md", "comparison.json")):
        return _run_paper(out, out_dir, fmu_dir, stop_time, progress, overwrite, dict(params or {}))


def _run_paper(out: Path, out_dir: Path | str, fmu_dir: Path | str, stop_time: float | None,
               progress: Callable[[float, float], None] | None, overwrite: bool,
               params: dict[str, Any]) -> PaperReport:
    from rapm_cosim.app.figures import fuzzy_figures, run_figures
    from rapm_cosim.common.files import atomic_write_text

    report = PaperReport()
    for scen in SCENARIOS:
        report.table[scen] = {}
        runs = {}
        for system, label in SYSTEMS.items():
            log.info("%s / %s", scen, system)
            run_dir = out / scen / system
            run = run_system(system, run_dir, scenario=scen, stop_time=stop_time, params=params,
                             fmu_dir=Path(fmu_dir), progress=progress, overwrite=overwrite)
            report.runs.append(run)
            report.table[scen][label] = dict(run.info)
            runs[label.upper()] = run.results.as_dict()
            csv = run_dir / "results.csv"
            report.files += [p for p in (csv, units_path(csv), run_dir / "metrics.json") if p.exists()]
        report.files += run_figures(runs, out, scen)
    report.files += fuzzy_figures(out)
    atomic_write_text(out / "comparison.json", json.dumps(report.table, indent=1) + "\n")
    report.markdown = comparison_markdown("The paper's comparison by co-simulation",
                                          f"rapm-cosim paper --out {out_dir}" + param_options(params), report.table,
                                          note="(fmpy master, Gauss-Seidel, 1 ms)")
    atomic_write_text(out / "comparison.md", report.markdown)
    report.files += [out / "comparison.json", out / "comparison.md"]
    return report
