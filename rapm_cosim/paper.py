"""The paper's comparison by co-simulation: what ``rapm-cosim paper`` does.

Runs both shipped systems (rose-ctc, rose-rafsmsc) in every scenario with the
fmpy master (Gauss-Seidel), and writes ``DIR/<scenario>/<system>/{results.csv,
metrics.json}``, ``DIR/comparison.md`` (metrics table and the check of the
paper's claim), ``DIR/comparison.json`` and, per scenario, ``DIR/fig4_<scenario>.png``
(desired and actual paths) and ``DIR/fig5_<scenario>.png`` (x, y tracking errors
and x, y synchronisation errors over time, both controllers).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

from .compare import comparison_markdown
from .cosim_run import run_system
from .results import read_results
from .scenarios import SCENARIOS

SYSTEMS = {"rose-ctc": "ctc", "rose-rafsmsc": "rafsmsc"}


def run_paper(out_dir: Path | str, fmu_dir: Path | str = "fmus", stop_time: float | None = None,
              progress: Callable[[float, float], None] | None = None,
              end_progress: Callable[[], None] = lambda: None) -> int:
    from .plot import plot_errors, plot_paths

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[str, dict]] = {}
    worst = 0
    for scen in SCENARIOS:
        table[scen] = {}
        runs = {}
        for system, label in SYSTEMS.items():
            run_dir = out / scen / system
            print(f"{scen} / {system}", flush=True)
            code = run_system(system, run_dir, scenario=scen, stop_time=stop_time, fmu_dir=Path(fmu_dir),
                              progress=progress, end_progress=end_progress, quiet=True)
            worst = max(worst, code)
            if code == 2:
                return 2
            table[scen][label] = json.loads((run_dir / "metrics.json").read_text())
            runs[label.upper()] = read_results(run_dir / "results.csv")
        plot_paths(runs, out / f"fig4_{scen}.png", f"Desired and actual paths ({scen})")
        plot_errors(runs, out / f"fig5_{scen}.png", f"Tracking and synchronisation errors ({scen})")
    (out / "comparison.json").write_text(json.dumps(table, indent=1) + "\n")
    text = comparison_markdown("The paper's comparison by co-simulation", f"rapm-cosim paper --out {out_dir}",
                               table, note="(fmpy master, Gauss-Seidel, 1 ms)")
    (out / "comparison.md").write_text(text)
    print(text)
    return worst
