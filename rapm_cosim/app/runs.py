"""One co-simulation run with its files: what ``rapm-cosim run`` does, and the run object
every command returns.

:func:`run_system` resolves the system (a shipped name or an ``.ssd``/``.ssp`` path), binds
the scenario's parameters, applies ``--param`` overrides and ``--fmu`` swaps, plans the run
once (:func:`rapm_cosim.master.planned`: the validation, the column units and the FMUs
used all come from that one plan), and runs the fmpy master inside a
:class:`~rapm_cosim.sim.run_folder.RunFolder`, streaming ``results.csv`` while the result is
built in memory (nothing is read back). It returns a :class:`Run`; a run that failed after
it started is a :class:`Run` whose status is ``failed``. It never prints, and raises
:class:`~rapm_cosim.master.SystemValidationError` or
:class:`~rapm_cosim.common.errors.ParameterError` for a system that cannot start.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError, RapmError
from rapm_cosim.common.results import Results
from rapm_cosim.sim.metrics import Metrics, StreamingMetrics

log = logging.getLogger(__name__)


class RunFailedError(RapmError):
    """A run started but did not complete (an FMU failed, the plant left its workspace).

    Attributes
    ----------
    run : Run
        The partial run: its results up to the last good step and its metrics.
    """

    def __init__(self, run: Run) -> None:
        self.run = run
        super().__init__(f"{run.system}: {run.error}")


@dataclass(frozen=True)
class Run:
    """One run: what was run, its results with units, its metrics, and where its files are.

    Attributes
    ----------
    system : str
        The shipped system's name or the ``.ssd``/``.ssp`` path (co-simulation), or the
        controller's name (in-process loop).
    scenario : str or None
        The scenario whose parameters were bound (None: the file's own).
    algorithm : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    runner : str
        ``"co-simulation (fmpy master)"`` or ``"in-process"``.
    results : Results
        The time series with units and how the run ended (up to the last good step when
        the run failed; the last row only for a run that kept no rows).
    metrics : Metrics or None
        None when the system does not have the columns the metrics need.
    info : Mapping[str, Any]
        The content of ``metrics.json`` (run facts, metrics, ``units``, ``fmus``), also
        when no file was written.
    out_dir : Path or None
        The folder holding ``results.csv``, ``results.units.json`` and ``metrics.json``
        (None: the run was asked for no files).
    warnings : tuple[str, ...]
        The master's warnings, each once.
    """

    system: str
    scenario: str | None
    algorithm: str
    runner: str
    results: Results
    metrics: Metrics | None
    info: Mapping[str, Any]
    out_dir: Path | None = None
    warnings: tuple[str, ...] = ()

    @property
    def status(self) -> str:
        """``completed``, ``terminated`` (an FMU ended the run early through fmi2Terminated:
        a completed run), ``failed`` or ``interrupted``."""
        return str(self.info.get("status", self.results.status))

    @property
    def completed(self) -> bool:
        """The run reached its stop time, or an FMU ended it early on purpose."""
        return bool(self.info.get("completed"))

    @property
    def error(self) -> str | None:
        """Why the run stopped early (None: it completed)."""
        return self.info.get("error")

    @property
    def stop_time(self) -> float | None:
        """The stop time the run used [s]."""
        return self.info.get("stop_time")

    @property
    def last_time(self) -> float | None:
        """The last communication point reached [s] (the last grid point at or before the stop time)."""
        return self.info.get("last_time")

    @property
    def elapsed(self) -> float | None:
        """Wall-clock time of the run [s]."""
        return self.info.get("elapsed")

    @property
    def fmus(self) -> dict[str, str]:
        """Component -> the FMU file it ran (empty for the in-process loop)."""
        return dict(self.info.get("fmus") or {})

    @property
    def csv_path(self) -> Path | None:
        """``out_dir/results.csv`` (None: no files)."""
        return self.out_dir / "results.csv" if self.out_dir is not None else None

    def summary(self) -> str:
        """One line: system, scenario, algorithm, errors [mm], run time [s], output folder."""
        head = f"{self.system} / {self.scenario or 'file parameters'} / {self.algorithm} ({self.runner})"
        parts = [head]
        rms_e, rms_contour = self.info.get("rms_e"), self.info.get("rms_contour")  # also without the torque metrics
        if isinstance(rms_e, float) and isinstance(rms_contour, float):
            parts.append(f"RMS tracking error {rms_e * 1e3:.4g} mm, RMS contour error {rms_contour * 1e3:.4g} mm")
        missing = self.info.get("metrics_missing")
        if missing and isinstance(rms_e, float):  # some computed, some not (none: not a manipulator's run)
            parts.append(f"{len(missing)} metrics not computed ({'; '.join(dict.fromkeys(missing.values()))})")
        if self.last_time is not None:
            parts.append(f"t = 0..{self.last_time:.6g} s")
        if self.elapsed is not None:
            parts.append(f"run time {self.elapsed:.3g} s")
        if self.out_dir is not None:
            parts.append(f"-> {self.out_dir}")
        return ": ".join(parts[:2]) + (", " if len(parts) > 2 else "") + ", ".join(parts[2:])

    def raise_for_status(self) -> Run:
        """``self`` if the run completed.

        Raises
        ------
        RunFailedError
            The run stopped early (``.run`` holds it).
        """
        if not self.completed:
            raise RunFailedError(self)
        return self


def resolve_system(system: str, fmu_dir: Path, scenario: str | None) -> tuple[Any, dict[str, Any]]:
    """(SystemDescription or path, scenario overrides) for a system name
    (:func:`~rapm_cosim.app.systems.system_names`, :func:`~rapm_cosim.app.building.built_system`)
    or a file."""
    from rapm_cosim.app.systems import scenario_parameters, system_names, unknown_system_error

    if system in system_names():
        from rapm_cosim.app.building import built_system

        return built_system(system, fmu_dir, scenario), {}
    path = Path(system)
    if not path.exists():
        raise unknown_system_error(system, "an existing .ssd/.ssp file")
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


def run_system(system: str, out_dir: Path | str | None, *, scenario: str | None = None,
               stop_time: float | None = None, step: float | None = None, algorithm: str = "gauss-seidel",
               params: Mapping[str, Any] | None = None, fmus: Mapping[str, str] | None = None,
               fmu_dir: Path = Path("fmus"), progress: Callable[[float, float], None] | None = None,
               overwrite: bool = False, keep_rows: bool = True) -> Run:
    """Run ``system`` and, with ``out_dir``, write ``out_dir/results.csv``,
    ``out_dir/results.units.json`` (the column units, from the FMUs' model descriptions) and
    ``out_dir/metrics.json``; returns the :class:`Run`, built in memory.

    The system is validated once, before anything is written; ``out_dir`` is then locked
    for this run (:class:`~rapm_cosim.common.errors.BusyError` naming the holder if another
    process has it) and checked for an earlier result
    (:class:`~rapm_cosim.common.errors.RefusedError` unless ``overwrite``). ``metrics.json``
    is written atomically, first with status ``running``, at the end with ``completed``,
    ``terminated`` (an FMU asked to end the run: ``terminated_at`` [s] and
    ``termination_reason``), ``failed`` or ``interrupted``, with the wall-clock
    ``start_time``/``end_time`` and ``elapsed``, the rows, the FMUs used, ``stop_time`` the
    stop time the run used (given, or the system's default experiment), ``last_time`` the
    last communication point, and the message. A SIGINT/SIGTERM is taken between steps:
    the rows so far are kept, ``metrics.json`` says ``interrupted`` and
    :class:`~rapm_cosim.common.errors.Interrupted` propagates. ``keep_rows=False`` keeps
    only the last row in memory (the metrics are computed as the rows stream by). The
    FMUs' log messages go to the ``rapm_cosim.master.fmu`` logger.
    """
    from rapm_cosim.common import interrupts
    from rapm_cosim.common.errors import StartError
    from rapm_cosim.master import CosimError, CosimWarning, RunOptions, planned, read_system
    from rapm_cosim.master import run as run_plan
    from rapm_cosim.sim.run_folder import RowsSeen, RunFolder

    sys_desc, overrides = resolve_system(system, Path(fmu_dir), scenario)
    shipped = not isinstance(sys_desc, (str, Path))
    if not shipped:
        sys_desc = read_system(sys_desc)
    overrides = {**overrides, **(params or {})}
    swaps = resolve_fmus(fmus or {}, Path(fmu_dir))
    _check_step(sys_desc, step, overrides)
    check_parameters(sys_desc, overrides, swaps)
    _check_samples(sys_desc, step, overrides)
    scenario_name = scenario or ("nominal" if shipped else None)
    runner = "co-simulation (fmpy master)"
    options = RunOptions(step_size=step, stop_time=stop_time, algorithm=algorithm, parameters=overrides,
                         fmus=swaps, skip_unknown_parameters=bool(swaps))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CosimWarning)
        with planned(sys_desc, options) as plan:  # the one validation, before the folder is touched
            info: dict[str, Any] = {"system": system, "scenario": scenario_name, "algorithm": algorithm,
                                    "runner": runner, "fmus": plan.fmu_sources(), "stop_time": plan.stop_time}
            streamed = StreamingMetrics(["time", *plan.columns], sources=metric_sources(plan))
            seen = RowsSeen()

            def on_block(block: Any) -> None:  # metrics as the rows stream by: memory stays bounded
                streamed.add(block)
                seen.add(block)

            with RunFolder(out_dir, info, overwrite=overwrite, purpose="run", progress=progress) as folder:
                if folder.stale:
                    log.warning("took over the lock of %s left by %s", out_dir, folder.stale)
                folder.partial = lambda: (streamed.result(), {**seen.facts(), **_partial(streamed)})
                folder.write_units(plan.column_units())
                try:
                    result = run_plan(plan, csv_path=folder.csv_path, progress=folder.tick, keep_rows=keep_rows,
                                      on_block=on_block)
                except CosimError as exc:
                    interrupts.check()  # a signal that made an FMU fail is reported as the signal
                    message = _without_pythonfmu_noise(exc)
                    if exc.phase in ("instantiate", "initialise"):
                        folder.discard()  # nothing ran: nothing is left behind
                        raise StartError(exc.component, f"{message} (the run did not start)") from None
                    doc = folder.finish("failed", metrics=streamed.result(), error=message, **seen.facts(),
                                        **_partial(streamed))
                    result = exc.result.with_outcome(error=message)
                else:
                    done: dict[str, Any] = {"step": result.step_size, "step_order": list(result.step_order),
                                            "rows": result.rows, "last_time": result.end_time}
                    if result.terminated:
                        done.update(terminated_at=result.end_time, termination_reason=result.reason)
                    doc = folder.finish(result.status, metrics=streamed.result(), **done, **_partial(streamed))
    messages = tuple(dict.fromkeys(str(w.message) for w in caught))
    return Run(system, scenario_name, algorithm, runner, result.with_outcome(warnings=messages),
               Metrics.from_mapping(doc), doc, Path(out_dir) if out_dir is not None else None, messages)


def _partial(streamed: StreamingMetrics) -> dict[str, Any]:
    """The metrics that can be computed and ``metrics_missing`` when some cannot (else nothing:
    the full :class:`Metrics` are written)."""
    return streamed.available() if streamed.missing else {}


#: the plant's torque inputs, and the metrics columns they stand for
_PLANT_TORQUES = {f"tau_a{i}": f"controller.tau_a{i}" for i in (1, 2, 3)}


def metric_sources(plan: Any) -> dict[str, tuple[str, float, float]]:
    """The columns the torque metrics read, from the plan's connections: what feeds
    ``plant.tau_a1..3`` (whatever the source's port names), with the conversion on the way
    (units, LinearTransformation), as :class:`StreamingMetrics` takes them."""
    plant = next((c for c in plan.components if c.name == "plant"), None)
    if plant is None:
        return {}
    names = {v.valueReference: v.name for v in plant.model_description.modelVariables if v.causality == "input"}
    # an unconnected torque input: only the plant's own column of it (if recorded) says what it got
    out: dict[str, tuple[str, float, float]] = {needed: (f"plant.{port}", 1.0, 0.0)
                                                for port, needed in _PLANT_TORQUES.items()}
    for link in plant.inputs:
        needed = _PLANT_TORQUES.get(names.get(link.value_reference, ""))
        if needed is not None:
            out[needed] = (plan.slots[link.source].column, link.factor, link.offset)
    return out


_NOISE = ("Fatal py exception encountered", "unknown error")


def _without_pythonfmu_noise(exc: Any) -> str:
    """The CosimError message without pythonfmu's generic lines ("Fatal py exception ...")."""
    # pythonfmu's text is "Fatal py exception encountered: [doStep] ...\nValueError('...')": its first
    # line is noise, the lines after it the Python exception raised in the FMU's code
    parts = [" ".join(ln.strip() for ln in p.splitlines()
                      if ln.strip() and not any(ln.strip().startswith(n) for n in _NOISE))
             for p in str(exc.message).split(" | ")]
    text = " | ".join(p for p in parts if p) or "(the FMU logged no message)"
    return f"component {exc.component!r} failed at t = {exc.time!r} s: {exc.function} returned {exc.status}: {text}"


def _controller_period(sys_desc: Any, overrides: Mapping[str, Any]) -> float | None:
    """The sample period h of the component ``controller`` (None: no such component, or a
    value the master reports)."""
    if "controller" not in sys_desc.component_names:
        return None
    from rapm_cosim.fmu.interface import STEP

    if "controller.h" in overrides:
        raw: Any = overrides["controller.h"]
    else:
        bound = sys_desc.parameter_values().get(("controller", "h"))
        raw = bound.value if bound is not None else STEP
    try:
        return float(raw)
    except (TypeError, ValueError):
        return None  # the master names the bad value


def _check_samples(sys_desc: Any, step: float | None, overrides: Mapping[str, Any]) -> None:
    """The run's communication step (``step``, else the system's default experiment) must be
    n sample periods of the controller, 1 <= n <= MAX_SAMPLES_PER_STEP (ParameterError before
    the run, as the controller FMUs refuse the step)."""
    from rapm_cosim.control.base import MIN_SAMPLE_PERIOD
    from rapm_cosim.fmu.components import check_samples_per_step

    experiment = getattr(sys_desc, "default_experiment", None)
    run_step = step if step is not None else getattr(experiment, "step_size", None)
    h = _controller_period(sys_desc, overrides)
    if run_step is None or h is None or not (math.isfinite(h) and h >= MIN_SAMPLE_PERIOD):
        return  # no step known here, or an h that check_parameters refuses
    if math.isfinite(run_step) and run_step > 0:
        check_samples_per_step(run_step, h)


def _check_step(sys_desc: Any, step: float | None, overrides: Mapping[str, Any]) -> None:
    """``--step`` must equal the controller's sample period h of a shipped system."""
    if step is None:
        return
    h = _controller_period(sys_desc, overrides)
    if h is None:
        return
    if not math.isclose(step, h, rel_tol=1e-9, abs_tol=0.0):
        raise ParameterError("step", step, f"the controller's sample period h = {h!r} s: pass "
                             f"params={{'controller.h': {step!r}}} with step={step!r}, or do not pass step")


#: FMUs whose parameters can be checked in process before a run (model name -> component model)
_CHECKABLE = {"RapmPlant": "RapmPlant", "RapmPlantNative": "RapmPlant", "RoseTrajectory": "RoseTrajectory",
              "RoseTrajectoryNative": "RoseTrajectory", "CtcControllerNative": "CtcController",
              "CtcController": "CtcController", "RafsmscController": "RafsmscController",
              "CtcIntegralController": "CtcIntegralController", "CtcSampledController": "CtcSampledController",
              "RafsmscSampledController": "RafsmscSampledController",
              "RafsmscControllerNative": "RafsmscController"}


def check_parameters(sys_desc: Any, overrides: Mapping[str, Any], fmus: Mapping[str, str]) -> None:
    """Build each component of this package's FMUs in process with the parameters it will
    get, so that a bad value is refused before the run (ParameterError naming
    ``component.parameter`` as the user typed it, and the value) instead of failing at
    initialisation inside the FMU. Values the master cannot convert are left to it."""
    from rapm_cosim.fmu.components import COMPONENTS
    from rapm_cosim.master.ssp import ValueCoercionError, coerce_value

    bound = sys_desc.parameter_values()
    for comp in sys_desc.components:
        model = _CHECKABLE.get(_model_name(sys_desc, comp, fmus))
        if model is None:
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
                values[name] = coerce_value(raw, variables[name].type)
            except ValueCoercionError:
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


def _model_name(sys_desc: Any, comp: Any, fmus: Mapping[str, str]) -> str:
    """The model name of ``comp``'s FMU: read from the FMU swapped in, or from the one the
    system names when it is a local file, else the stem of its source; an FMU that cannot
    be read is left to the master (which reports it)."""
    from rapm_cosim.master.model_descriptions import read_validated
    from rapm_cosim.master.ssp.reader import check_fmu

    path: Path | None = None
    if comp.name in fmus:
        path = Path(fmus[comp.name])
    elif getattr(sys_desc, "archive_dir", None) is None and getattr(sys_desc, "origin", None) is not None:
        from rapm_cosim.master.errors import SspError
        from rapm_cosim.master.ssp.reader import contained_source

        try:  # only a file inside the .ssd's folder is read (the master refuses the others)
            path = contained_source(str(comp.source), Path(sys_desc.origin).parent, str(sys_desc.origin), "source")
        except SspError:
            path = None
    if path is not None:
        try:
            if path.is_file():
                check_fmu(path)
                return str(read_validated(path).modelName)
        except Exception:
            pass
        if comp.name in fmus:
            return ""
    return Path(str(comp.source)).stem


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
