"""One co-simulation run with its files: what ``rapm-cosim run`` does.

Resolves the system (a shipped name or an ``.ssd``/``.ssp`` path), binds the
scenario's parameters, applies ``--param`` overrides and ``--fmu`` swaps, runs
the fmpy master streaming ``results.csv``, and writes ``metrics.json`` (also
after a failure, for the rows that were recorded). Exit codes: 0 done, 1 the
run failed (partial results kept), 2 the system did not validate.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Callable, Mapping

from .metrics import compute_metrics
from .simulation import write_metrics


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def resolve_system(system: str, fmu_dir: Path, scenario: str | None):
    """(SystemDescription or path, scenario overrides) for a shipped name or a file."""
    from .systems import SYSTEMS, scenario_parameters, shipped_system

    if system in SYSTEMS:
        from .cli import ensure_fmus

        ensure_fmus(fmu_dir)
        return shipped_system(system, fmu_dir.resolve(), scenario or "nominal"), {}
    path = Path(system)
    if not path.exists():
        raise FileNotFoundError(f"system {system!r}: neither a shipped system ({', '.join(SYSTEMS)}) "
                                "nor an existing .ssd/.ssp file")
    return path, (scenario_parameters(scenario) if scenario else {})


def run_system(system: str, out_dir: Path, *, scenario: str | None = None, stop_time: float | None = None,
               step: float | None = None, algorithm: str = "gauss-seidel",
               params: Mapping[str, str] | None = None, fmus: Mapping[str, str] | None = None,
               fmu_dir: Path = Path("fmus"), progress: Callable[[float, float], None] | None = None,
               end_progress: Callable[[], None] = lambda: None, quiet: bool = False) -> int:
    """Run and write ``out_dir/results.csv`` and ``out_dir/metrics.json``; returns the exit code."""
    from .master import CosimError, CosimWarning, RunOptions, SystemValidationError, run

    say = (lambda m: None) if quiet else _say
    try:
        sys_desc, overrides = resolve_system(system, Path(fmu_dir), scenario)
    except (FileNotFoundError, ValueError) as exc:
        say(f"error: {exc}")
        return 2
    overrides = {**overrides, **(params or {})}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    options = RunOptions(step_size=step, stop_time=stop_time, algorithm=algorithm, parameters=overrides,
                         fmus=dict(fmus or {}), skip_unknown_parameters=bool(fmus))
    info = {"system": system, "scenario": scenario or ("nominal" if isinstance(sys_desc, str) else None),
            "algorithm": algorithm, "runner": "co-simulation (fmpy master)", "fmus": dict(fmus or {})}
    csv = out / "results.csv"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CosimWarning)
        try:
            result = run(sys_desc, options, csv_path=csv, progress=progress)
        except SystemValidationError as exc:
            end_progress()
            say(f"error: {exc}")
            return 2
        except CosimError as exc:
            end_progress()
            _report_warnings(caught, say)
            say(f"error: {exc}\npartial results kept in {csv}")
            partial = getattr(exc, "result", None)
            metrics = {**info, "completed": False, "error": str(exc)}
            if partial is not None and len(partial.time) > 0:
                metrics.update(_metrics_or_empty({"time": partial.time, **partial.values}))
            write_metrics(out / "metrics.json", metrics)
            return 1
    end_progress()
    _report_warnings(caught, say)
    metrics = {**info, "completed": True, "stop_time": float(result.time[-1]), "step": result.step_size,
               "step_order": list(result.step_order), **_metrics_or_empty({"time": result.time, **result.values})}
    write_metrics(out / "metrics.json", metrics)
    if "rms_e" in metrics and not quiet:
        print(f"{system}: RMS tracking error {metrics['rms_e']:.4g} m, RMS contour error "
              f"{metrics['rms_contour']:.4g} m -> {out}")
    return 0


def _report_warnings(caught: list, say: Callable[[str], None]) -> None:
    seen = set()
    for w in caught:
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            say(f"warning: {text}")


def _metrics_or_empty(columns: Mapping) -> dict:
    """The metrics when the result has the shipped systems' columns, else nothing."""
    needed = ("trajectory.x_d", "trajectory.y_d", "trajectory.vx_d", "trajectory.vy_d", "plant.x", "plant.y",
              "controller.tau_a1", "controller.tau_a2", "controller.tau_a3")
    if not all(n in columns for n in needed):
        return {}
    return compute_metrics(columns)  # NaN becomes null in write_metrics
