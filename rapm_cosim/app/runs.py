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

import contextlib
import logging
import math
import os
import warnings
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.sim.metrics import StreamingMetrics, compute_metrics, write_metrics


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
               log: Callable[[str], None] = lambda m: None, overwrite: bool = False,
               fmu_log: Callable[[str], None] | None = None) -> RunReport:
    """Run and write ``out_dir/results.csv``, ``out_dir/results.units.json`` (the column units,
    from the FMUs' model descriptions) and ``out_dir/metrics.json``.

    Before anything is written the system is validated and ``out_dir`` is locked for this
    run (:class:`~rapm_cosim.common.errors.BusyError` naming the holder if another process
    has it) and checked for an earlier result (:class:`~rapm_cosim.common.errors.RefusedError`
    unless ``overwrite``). ``metrics.json`` is written atomically, first with status
    ``running``, at the end with ``completed``, ``terminated`` (an FMU asked to end the run:
    ``terminated_at`` [s] and ``termination_reason``), ``failed`` or ``interrupted``, with the
    wall-clock ``start_time``/``end_time`` and ``elapsed``, the rows of ``results.csv``, the
    FMUs used, ``stop_time`` as requested and ``last_time`` the last communication point,
    and the message. A SIGINT/SIGTERM (see :mod:`rapm_cosim.common.interrupts`) is taken
    between steps: the rows so far are kept, metrics.json says ``interrupted`` and
    :class:`~rapm_cosim.common.errors.Interrupted` propagates. FMU log messages go to
    ``fmu_log`` (default: nowhere).
    """
    import time

    from rapm_cosim.app.provenance import system_facts
    from rapm_cosim.common import interrupts
    from rapm_cosim.common.errors import Interrupted, RefusedError
    from rapm_cosim.common.files import count_rows, now_iso, prepare_output_dir
    from rapm_cosim.common.units import write_units
    from rapm_cosim.master import CosimError, CosimWarning, RunOptions, check_system, read_system, run

    sys_desc, overrides = resolve_system(system, Path(fmu_dir), scenario, log)
    shipped = not isinstance(sys_desc, (str, Path))
    if not shipped:
        sys_desc = read_system(sys_desc)
    overrides = {**overrides, **(params or {})}
    swaps = resolve_fmus(fmus or {}, Path(fmu_dir))
    _check_step(sys_desc, step, overrides)
    check_parameters(sys_desc, overrides, swaps)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise RefusedError(f"--out {out}: exists and is not a directory")
    options = RunOptions(step_size=step, stop_time=stop_time, algorithm=algorithm, parameters=overrides,
                         fmus=swaps, skip_unknown_parameters=bool(swaps))
    csv = out / "results.csv"
    with warnings.catch_warnings(record=True) as caught, _fmu_messages(fmu_log):
        warnings.simplefilter("always", CosimWarning)
        check_system(sys_desc, options)  # validation before the folder is created or locked
        facts = system_facts(sys_desc, options)
        info: dict[str, Any] = {
            "system": system, "scenario": scenario or ("nominal" if shipped else None), "algorithm": algorithm,
            "runner": "co-simulation (fmpy master)", "fmus": facts.fmus,
            "stop_time": stop_time if stop_time is not None else facts.default_stop_time}
        lock = prepare_output_dir(out, overwrite=overwrite, purpose="run")
        try:
            if lock.stale:
                log(f"note: took over the lock of {out} left by {lock.stale}")
            write_units(csv, facts.units)
            started = now_iso()
            clock = time.perf_counter()
            write_metrics(out / "metrics.json", {**info, "status": "running", "completed": False,
                                                 "start_time": started, "pid": os.getpid()})

            def finish(status: str, message: str | None, extra: Mapping[str, Any]) -> dict[str, Any]:
                m = {**info, "status": status, "completed": status in ("completed", "terminated"),
                     "error": message, "start_time": started, "end_time": now_iso(),
                     "elapsed": time.perf_counter() - clock, "rows": count_rows(csv), **extra}
                if message is None:
                    del m["error"]
                write_metrics(out / "metrics.json", m)
                return m

            def tick(t: float, stop: float) -> None:
                interrupts.check()
                if progress is not None:
                    progress(t, stop)

            acc: list[StreamingMetrics] = []
            last: list[float] = []

            def on_block(block: Any) -> None:  # metrics as the rows stream by: memory stays bounded
                if not acc:
                    with csv.open() as f:
                        acc.append(StreamingMetrics(f.readline().strip().split(",")))
                acc[0].add(block)
                last[:] = [float(block[-1][0])]

            def streamed() -> dict[str, Any]:
                found = acc[0].result() if acc and acc[0].usable() else {}
                return {**({"last_time": last[0]} if last else {}), **found}

            try:
                with interrupts.deferred():
                    result = run(sys_desc, options, csv_path=csv, progress=tick, keep_rows=False,
                                 on_block=on_block)
            except CosimError as exc:
                extra: dict[str, Any] = streamed()
                interrupts.check()
                message = _without_pythonfmu_noise(exc)
                metrics = finish("failed", message, extra)
                if _at_initialisation(exc):
                    from rapm_cosim.common.errors import StartError

                    raise StartError(exc.component, f"{message} (the run did not start)") from None
                return RunReport(system, out, metrics, _unique_messages(caught))
            except Interrupted as exc:
                name = {2: "SIGINT", 15: "SIGTERM"}.get(exc.signum, f"signal {exc.signum}")
                finish("interrupted", f"interrupted by {name}; the rows before it are kept", streamed())
                raise
            done: dict[str, Any] = {"step": result.step_size, "step_order": list(result.step_order), **streamed(),
                                    "last_time": float(result.time[-1])}
            if result.terminated:
                done.update(terminated_at=result.end_time, termination_reason=result.reason)
            metrics = finish("terminated" if result.terminated else "completed", None, done)
            return RunReport(system, out, metrics, _unique_messages(caught))
        finally:
            lock.release()


_INIT_CALLS = ("fmi2Instantiate", "fmi2SetReal/Integer/Boolean/String (parameters)", "fmi2SetupExperiment",
               "fmi2EnterInitializationMode", "fmi2ExitInitializationMode")
_NOISE = ("Fatal py exception encountered", "unknown error")


def _at_initialisation(exc: Any) -> bool:
    """A failure of the instantiation or initialisation calls (before the first step)."""
    return any(str(exc.function).startswith(c) for c in _INIT_CALLS) or "initial" in str(exc.function)


def _without_pythonfmu_noise(exc: Any) -> str:
    """The CosimError message without pythonfmu's generic lines ("Fatal py exception ...")."""
    parts = [p for p in str(exc.message).split(" | ")
             if p.strip() and not any(p.strip().startswith(n) for n in _NOISE)]
    parts = [" ".join(ln for ln in p.splitlines() if ln.strip() and ln.strip() not in _NOISE) for p in parts]
    text = " | ".join(p for p in parts if p) or "(the FMU logged no message)"
    return f"component {exc.component!r} failed at t = {exc.time!r} s: {exc.function} returned {exc.status}: {text}"


@contextlib.contextmanager
def _fmu_messages(sink: Callable[[str], None] | None) -> Iterator[None]:
    """Route the master's FMU log messages to ``sink`` (or nowhere) while running."""
    logger = logging.getLogger("rapm_cosim.master.fmu")
    handler: logging.Handler
    if sink is None:
        handler = logging.NullHandler()
    else:
        forward: Callable[[str], None] = sink

        class _Forward(logging.Handler):
            def emit(self, record: logging.LogRecord) -> None:
                forward(record.getMessage())

        handler = _Forward()
    propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _check_step(sys_desc: Any, step: float | None, overrides: Mapping[str, Any]) -> None:
    """``--step`` must equal the controller's sample period h of a shipped system."""
    if step is None or "controller" not in sys_desc.component_names:
        return
    from rapm_cosim.fmu.interface import STEP

    if "controller.h" in overrides:
        raw: Any = overrides["controller.h"]
    else:
        bound = sys_desc.parameter_values().get(("controller", "h"))
        raw = bound.value if bound is not None else STEP
    try:
        h = float(raw)
    except (TypeError, ValueError):
        return  # the master names the bad value
    if not math.isclose(step, h, rel_tol=1e-9, abs_tol=0.0):
        raise ParameterError("--step", step, f"the controller's sample period h = {h!r} s: pass "
                             f"--param controller.h={step!r} with --step {step!r}, or leave --step out")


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


#: FMUs whose parameters can be checked in process before a run (model name -> component model)
_CHECKABLE = {"RapmPlant": "RapmPlant", "RapmPlantNative": "RapmPlant", "RoseTrajectory": "RoseTrajectory",
              "CtcController": "CtcController", "RafsmscController": "RafsmscController"}


def _typed(var: Any, raw: Any) -> Any:
    if var.type == "Real":
        return float(raw)
    if var.type == "Integer":
        if isinstance(raw, str):
            return int(raw.strip())
        if isinstance(raw, float) and not raw.is_integer():
            raise ValueError(raw)
        return int(raw)
    if var.type == "Boolean":
        if isinstance(raw, str):
            return {"true": True, "1": True, "false": False, "0": False}[raw.strip().lower()]
        return bool(raw)
    return raw


def check_parameters(sys_desc: Any, overrides: Mapping[str, Any], fmus: Mapping[str, str]) -> None:
    """Build each component of this package's FMUs in process with the parameters it will
    get, so that a bad value is refused before the run (ParameterError naming
    ``component.parameter`` as the user typed it, and the value) instead of failing at
    initialisation inside the FMU. Values the master cannot convert are left to it."""
    from rapm_cosim.fmu.components import COMPONENTS

    bound = sys_desc.parameter_values()
    for comp in sys_desc.components:
        model = _CHECKABLE.get(Path(str(comp.source)).stem)
        if model is None or comp.name in fmus:
            continue
        cls = COMPONENTS[model]
        variables = {v.name: v for v in cls.interface.variables if v.causality == "parameter"}
        given: dict[str, Any] = {}
        for (cname, var), p in bound.items():
            if cname == comp.name and var in variables:
                given[var] = p.value
        for key, raw in overrides.items():
            split = sys_desc.split_name(key)
            if split is not None and split[0] == comp.name and split[1] in variables:
                given[split[1]] = raw
        values: dict[str, Any] = {}
        for name, raw in given.items():
            try:
                values[name] = _typed(variables[name], raw)
            except (TypeError, ValueError, KeyError):
                continue  # the master reports the value it cannot convert
        problem = _build_problem(cls, values)
        if problem is None:
            continue
        # name the culprit: the first value that fails on its own (defaults elsewhere)
        for name, value in values.items():
            alone = _build_problem(cls, {name: value})
            if alone is not None:
                raise ParameterError(f"{comp.name}.{name}", value, f"a value {comp.name} ({model}) accepts: "
                                     f"{_reason(alone)}") from None
        raise ParameterError(f"{comp.name} parameters", {k: values[k] for k in values}, _reason(problem))


def _reason(exc: Exception) -> str:
    from rapm_cosim.common.errors import ParameterError as PE

    if isinstance(exc, PE):
        return f"{exc.allowed}" if exc.allowed else str(exc)
    return str(exc)


def _build_problem(cls: Any, values: Mapping[str, Any]) -> Exception | None:
    import math as _m

    from rapm_cosim.common.errors import RapmError

    comp = cls()
    for name, value in values.items():
        comp.set(name, value)
    try:
        comp.outputs_at_start()
        if cls.__name__ == "TrajectoryComponent":
            for t in (0.0, 1e-3, 1.0):
                if not all(_m.isfinite(v) for v in comp.path.evaluate(t)):
                    return ValueError(f"the reference is not finite at t = {t} s")
        if cls.__name__ == "PlantComponent":
            comp.step(0.0, 1e-3)  # one dry step with zero torques: a model that cannot move fails here
        outs = [comp.values[n] for n in comp.interface.names("output")]
        if not all(_m.isfinite(float(v)) for v in outs):
            return ValueError("the initial outputs are not finite")
    except (RapmError, ValueError, ArithmeticError, TypeError) as exc:
        return exc
    return None
