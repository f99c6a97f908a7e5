"""One co-simulation run with its files: what ``rapm-cosim run`` does.

Resolves the system (a shipped name or an ``.ssd``/``.ssp`` path), binds the
scenario's parameters, applies ``--param`` overrides and ``--fmu`` swaps, runs
the fmpy master streaming ``results.csv``, and writes ``metrics.json`` (also
after a failure, for the rows that were recorded).

:func:`run_system` never prints: it returns a :class:`RunReport` (a run that failed
after it started is a report with ``completed=False``) and raises
:class:`~rapm_cosim.master.SystemValidationError` or
:class:`~rapm_cosim.common.errors.ParameterError` for a system that cannot start.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.sim.metrics import compute_metrics, write_metrics


@dataclass(frozen=True)
class RunReport:
    """What one run produced.

    Attributes:
        system: the shipped name or the path that was run.
        out_dir: the folder holding ``results.csv`` and ``metrics.json``.
        metrics: the content of ``metrics.json``.
        warnings: the master's warnings, each once, in order.
    """

    system: str
    out_dir: Path
    metrics: dict[str, Any]
    warnings: tuple[str, ...]

    @property
    def completed(self) -> bool:
        return bool(self.metrics.get("completed"))

    @property
    def status(self) -> str:
        """``completed`` (reached the stop time), ``terminated`` (an FMU ended the run
        early through fmi2Terminated: a completed run) or ``failed``."""
        return str(self.metrics.get("status", "completed" if self.completed else "failed"))

    @property
    def error(self) -> str | None:
        return self.metrics.get("error")

    @property
    def csv_path(self) -> Path:
        return self.out_dir / "results.csv"


def resolve_system(system: str, fmu_dir: Path, scenario: str | None,
                   log: Callable[[str], None] = lambda m: None) -> tuple[Any, dict[str, Any]]:
    """(SystemDescription or path, scenario overrides) for a shipped name or a file."""
    from rapm_cosim.app.systems import SYSTEMS, scenario_parameters, shipped_system

    if system in SYSTEMS:
        from rapm_cosim.build.fmus import ensure_fmus

        ensure_fmus(fmu_dir, log=log)
        return shipped_system(system, fmu_dir.resolve(), scenario or "nominal"), {}
    path = Path(system)
    if not path.exists():
        raise ParameterError("system", system, f"a shipped system ({', '.join(SYSTEMS)}) "
                             "or an existing .ssd/.ssp file")
    return path, (scenario_parameters(scenario) if scenario else {})


def run_system(system: str, out_dir: Path, *, scenario: str | None = None, stop_time: float | None = None,
               step: float | None = None, algorithm: str = "gauss-seidel",
               params: Mapping[str, str] | None = None, fmus: Mapping[str, str] | None = None,
               fmu_dir: Path = Path("fmus"), progress: Callable[[float, float], None] | None = None,
               log: Callable[[str], None] = lambda m: None) -> RunReport:
    """Run and write ``out_dir/results.csv`` and ``out_dir/metrics.json``."""
    from rapm_cosim.master import CosimError, CosimWarning, RunOptions, run

    sys_desc, overrides = resolve_system(system, Path(fmu_dir), scenario, log)
    overrides = {**overrides, **(params or {})}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    options = RunOptions(step_size=step, stop_time=stop_time, algorithm=algorithm, parameters=overrides,
                         fmus=dict(fmus or {}), skip_unknown_parameters=bool(fmus))
    info: dict[str, Any] = {"system": system, "scenario": scenario or ("nominal" if isinstance(sys_desc, str) else None),
            "algorithm": algorithm, "runner": "co-simulation (fmpy master)", "fmus": dict(fmus or {})}
    csv = out / "results.csv"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CosimWarning)
        try:
            result = run(sys_desc, options, csv_path=csv, progress=progress)
        except CosimError as exc:
            partial = getattr(exc, "result", None)
            metrics: dict[str, Any] = {**info, "completed": False, "status": "failed", "error": str(exc)}
            if partial is not None and len(partial.time) > 0:
                metrics.update(_metrics_or_empty({"time": partial.time, **partial.values}))
            write_metrics(out / "metrics.json", metrics)
            return RunReport(system, out, metrics, _unique_messages(caught))
    metrics = {**info, "completed": True, "status": "terminated" if result.terminated else "completed",
               "stop_time": float(result.time[-1]), "step": result.step_size,
               "step_order": list(result.step_order), **_metrics_or_empty({"time": result.time, **result.values})}
    if result.terminated:
        metrics.update(end_time=result.end_time, termination_reason=result.reason)
    write_metrics(out / "metrics.json", metrics)
    return RunReport(system, out, metrics, _unique_messages(caught))


def _unique_messages(caught: list[warnings.WarningMessage]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(str(w.message) for w in caught))


def _metrics_or_empty(columns: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics when the result has the shipped systems' columns, else nothing."""
    needed = ("trajectory.x_d", "trajectory.y_d", "trajectory.vx_d", "trajectory.vy_d", "plant.x", "plant.y",
              "controller.tau_a1", "controller.tau_a2", "controller.tau_a3")
    if not all(n in columns for n in needed):
        return {}
    return compute_metrics(columns)  # NaN becomes null in write_metrics
