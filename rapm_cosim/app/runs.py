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
        from rapm_cosim.app.building import ensure_built

        ensure_built(fmu_dir, log=log)
        return shipped_system(system, fmu_dir.resolve(), scenario or "nominal"), {}
    path = Path(system)
    if not path.exists():
        raise ParameterError("system", system, f"a shipped system ({', '.join(SYSTEMS)}) "
                             "or an existing .ssd/.ssp file")
    return path, (scenario_parameters(scenario) if scenario else {})


def resolve_fmus(fmus: Mapping[str, str], fmu_dir: Path) -> dict[str, str]:
    """The ``--fmu component=FILE`` swaps with each FILE that is not an existing path looked
    up in ``fmu_dir`` (``plant=RapmPlantNative.fmu`` -> ``fmus/RapmPlantNative.fmu``).

    Parameters
    ----------
    fmus : Mapping[str, str]
        Component -> FMU path or file name.
    fmu_dir : Path
        The FMU folder.

    Returns
    -------
    dict[str, str]
        Component -> the path used (unchanged when neither exists: the master reports it).
    """
    out = {}
    for comp, value in fmus.items():
        p = Path(value)
        if not p.exists() and not p.is_absolute() and (Path(fmu_dir) / p).exists():
            p = Path(fmu_dir) / p
        out[comp] = str(p)
    return out


def run_system(system: str, out_dir: Path, *, scenario: str | None = None, stop_time: float | None = None,
               step: float | None = None, algorithm: str = "gauss-seidel",
               params: Mapping[str, str] | None = None, fmus: Mapping[str, str] | None = None,
               fmu_dir: Path = Path("fmus"), progress: Callable[[float, float], None] | None = None,
               log: Callable[[str], None] = lambda m: None) -> RunReport:
    """Run and write ``out_dir/results.csv``, ``out_dir/results.units.json`` (the column units,
    from the FMUs' model descriptions) and ``out_dir/metrics.json`` (the metrics, the FMUs used,
    ``stop_time`` as requested and ``last_time`` the last communication point, ``elapsed`` the
    wall-clock time of the run, ``units``)."""
    import time

    from rapm_cosim.app.provenance import system_facts
    from rapm_cosim.common.units import write_units
    from rapm_cosim.master import CosimError, CosimWarning, RunOptions, run

    sys_desc, overrides = resolve_system(system, Path(fmu_dir), scenario, log)
    overrides = {**overrides, **(params or {})}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    swaps = resolve_fmus(fmus or {}, Path(fmu_dir))
    options = RunOptions(step_size=step, stop_time=stop_time, algorithm=algorithm, parameters=overrides,
                         fmus=swaps, skip_unknown_parameters=bool(swaps))
    csv = out / "results.csv"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CosimWarning)
        facts = system_facts(sys_desc, options)
        write_units(csv, facts.units)
        requested = stop_time if stop_time is not None else facts.default_stop_time
        info: dict[str, Any] = {"system": system, "scenario": scenario or ("nominal" if system in _shipped() else None),
                "algorithm": algorithm, "runner": "co-simulation (fmpy master)", "fmus": facts.fmus,
                "stop_time": requested}
        started = time.perf_counter()
        try:
            result = run(sys_desc, options, csv_path=csv, progress=progress)
        except CosimError as exc:
            partial = getattr(exc, "result", None)
            metrics: dict[str, Any] = {**info, "completed": False, "status": "failed", "error": str(exc),
                                       "elapsed": time.perf_counter() - started}
            if partial is not None and len(partial.time) > 0:
                metrics["last_time"] = float(partial.time[-1])
                metrics.update(_metrics_or_empty({"time": partial.time, **partial.values}))
            write_metrics(out / "metrics.json", metrics)
            return RunReport(system, out, metrics, _unique_messages(caught))
    metrics = {**info, "completed": True, "status": "terminated" if result.terminated else "completed",
               "last_time": float(result.time[-1]), "step": result.step_size,
               "step_order": list(result.step_order), "elapsed": time.perf_counter() - started,
               **_metrics_or_empty({"time": result.time, **result.values})}
    if result.terminated:
        metrics.update(end_time=result.end_time, termination_reason=result.reason)
    write_metrics(out / "metrics.json", metrics)
    return RunReport(system, out, metrics, _unique_messages(caught))


def _shipped() -> tuple[str, ...]:
    from rapm_cosim.app.systems import SYSTEMS

    return tuple(SYSTEMS)


def _unique_messages(caught: list[warnings.WarningMessage]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(str(w.message) for w in caught))


def _metrics_or_empty(columns: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics when the result has the shipped systems' columns, else nothing."""
    needed = ("trajectory.x_d", "trajectory.y_d", "trajectory.vx_d", "trajectory.vy_d", "plant.x", "plant.y",
              "controller.tau_a1", "controller.tau_a2", "controller.tau_a3")
    if not all(n in columns for n in needed):
        return {}
    return compute_metrics(columns)  # NaN becomes null in write_metrics
