"""One co-simulation run of a system by name or file: what ``rapm-cosim run`` does, and the
run object every command returns.

:func:`run_system` resolves the system (a shipped name, built for its scenario, or an
``.ssd``/``.ssp``/``.fmu`` path), converts the ``--param`` values' units, resolves the
``--fmu`` swaps, runs the app's pre-run checks, and hands a
:class:`~rapm_cosim.execution.RunSpec` to :func:`rapm_cosim.execution.execute` (backend ``cosim``).
It returns a :class:`Run`, a view of the run's :class:`~rapm_cosim.execution.Outcome`; a run
that failed after it started is a :class:`Run` whose status is ``failed``. It never
prints, and raises :class:`~rapm_cosim.master.SystemValidationError` or
:class:`~rapm_cosim.common.errors.ParameterError` for a system that cannot start.
"""

from __future__ import annotations

import dataclasses
import logging
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import RapmError
from rapm_cosim.common.results import Results
from rapm_cosim.execution.outcome import Outcome
from rapm_cosim.sim.metrics import Metrics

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
    """One run as the API returns it: its :class:`~rapm_cosim.execution.outcome.Outcome` (what ran,
    how it ended, its results with units, its metrics) and the warnings of reading its system.

    Attributes
    ----------
    outcome : Outcome
        The outcome of :func:`rapm_cosim.execution.execute`.
    warnings : tuple[str, ...]
        The reader's and the master's warnings, each once.
    """

    outcome: Outcome
    warnings: tuple[str, ...] = ()

    @property
    def system(self) -> str:
        """The shipped system's name or the ``.ssd``/``.ssp`` path (co-simulation), or the
        controller's name (in-process loop)."""
        return self.outcome.provenance.system

    @property
    def scenario(self) -> str | None:
        """The scenario whose parameters were bound (None: the file's own)."""
        return self.outcome.provenance.scenario

    @property
    def algorithm(self) -> str:
        """``"gauss-seidel"`` or ``"jacobi"``."""
        return self.outcome.provenance.algorithm

    @property
    def runner(self) -> str:
        """``"co-simulation (fmpy master)"`` or ``"in-process"``."""
        return self.outcome.provenance.runner

    @property
    def results(self) -> Results:
        """The time series with units and how the run ended (up to the last good step when
        the run failed; the last row only for a run that kept no rows)."""
        assert self.outcome.results is not None  # every run the API returns has its results
        return self.outcome.results

    @property
    def metrics(self) -> Metrics | None:
        """None when the system does not have the columns the metrics need."""
        return self.outcome.metrics

    @property
    def info(self) -> dict[str, Any]:
        """The content of ``metrics.json`` (:meth:`Outcome.to_json`), also when no file was written."""
        return self.outcome.to_json()

    @property
    def out_dir(self) -> Path | None:
        """The folder holding ``results.csv``, ``results.units.json`` and ``metrics.json``
        (None: the run was asked for no files)."""
        return self.outcome.out_dir

    @property
    def status(self) -> str:
        """``completed``, ``terminated`` (an FMU ended the run early through fmi2Terminated:
        a completed run), ``failed`` or ``interrupted``."""
        return self.outcome.status

    @property
    def completed(self) -> bool:
        """The run reached its stop time, or an FMU ended it early on purpose."""
        return self.outcome.completed

    @property
    def error(self) -> str | None:
        """Why the run stopped early (None: it completed): :attr:`Outcome.error` as text."""
        return None if self.outcome.error is None else str(self.outcome.error)

    @property
    def stop_time(self) -> float | None:
        """The stop time the run used [s]."""
        return self.outcome.provenance.stop_time

    @property
    def last_time(self) -> float | None:
        """The last communication point reached [s] (the last grid point at or before the stop time)."""
        return self.outcome.facts.last_time

    @property
    def elapsed(self) -> float | None:
        """Wall-clock time of the run [s]."""
        return self.outcome.facts.elapsed

    @property
    def fmus(self) -> dict[str, str]:
        """Component -> the FMU file it ran (empty for the in-process loop)."""
        return dict(self.outcome.provenance.fmus)

    @property
    def csv_path(self) -> Path | None:
        """``out_dir/results.csv`` (None: no files)."""
        return self.out_dir / "results.csv" if self.out_dir is not None else None

    def summary(self) -> str:
        """One line: system, scenario, algorithm, every FMU swapped in (``with plant =
        RapmPlantNative.fmu``), errors [mm], run time [s], output folder."""
        head = f"{self.system} / {self.scenario or 'file parameters'} / {self.algorithm} ({self.runner})"
        swapped = self.outcome.provenance.swapped
        if swapped:
            head += " with " + ", ".join(f"{c} = {Path(str(p)).name}" for c, p in swapped.items())
        parts = [head]
        doc = self.info  # NaN as None: a metric that is not a number is not shown
        rms_e, rms_contour = doc.get("rms_e"), doc.get("rms_contour")  # also without the torque metrics
        if isinstance(rms_e, float) and isinstance(rms_contour, float):
            parts.append(f"RMS tracking error {rms_e * 1e3:.4g} mm, RMS contour error {rms_contour * 1e3:.4g} mm")
        missing = self.outcome.metrics_missing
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


def read_run(out_dir: Path | str) -> Run:
    """The run whose files are in ``out_dir`` (``results.csv``, ``results.units.json``,
    ``metrics.json``), as :func:`run_system` returned it (without the warnings)."""
    import json

    out = Path(out_dir)
    info = json.loads((out / "metrics.json").read_text())
    if not (info.get("system") or info.get("controller")):
        info["system"] = str(out)
    results = Results.read(out / "results.csv").with_outcome(
        status=info.get("status", "completed"), error=info.get("error"), reason=info.get("termination_reason"),
        algorithm=info.get("algorithm", "gauss-seidel"), fmus=dict(info.get("fmus") or {}))
    return Run(Outcome.from_json(info, results=results, out_dir=out))


def resolve_system(system: str, fmu_dir: Path, scenario: str | None) -> Any:
    """The system description of a system name (:func:`~rapm_cosim.app.systems.system_names`,
    built for ``scenario`` by :func:`~rapm_cosim.app.building.built_system`), or the path of
    a file (whose scenario :func:`rapm_cosim.execution.resolve_parameters` binds)."""
    from rapm_cosim.app.systems import system_names, unknown_system_error

    if system in system_names():
        from rapm_cosim.app.building import built_system

        return built_system(system, fmu_dir, scenario)
    path = Path(system)
    if not path.exists():
        raise unknown_system_error(system, "an existing .ssd/.ssp file or an .fmu")
    return path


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
               overwrite: bool = False, keep_rows: bool = True, refuse_ignored_values: bool = False,
               strict: bool = False, solver: str = "cvode", tolerance: float | None = None) -> Run:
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
    FMUs' log messages go to the ``rapm_cosim.master.fmu`` logger. The master's warnings
    are ``warnings`` in ``metrics.json``; a value an FMU did not keep is one of them, or, with
    ``refuse_ignored_values``, fails the run before its first step (status ``failed``, no rows).
    ``strict`` refuses an FMU whose modelDescription fails strict validation for a harmless
    reason (by default a warning).
    """
    from rapm_cosim.app.describe import system_port_finder, with_units
    from rapm_cosim.execution import RunSettings, RunSpec, execute
    from rapm_cosim.master import CosimWarning, load_system

    sys_desc = resolve_system(system, Path(fmu_dir), scenario)
    shipped = not isinstance(sys_desc, (str, Path))
    with warnings.catch_warnings(record=True) as read_notes:  # the reader's notes are the run's warnings too
        warnings.simplefilter("always", CosimWarning)
        if not shipped:  # its reading problems are reported with the planner's, in one report
            sys_desc = load_system(sys_desc, collect=True)
    swaps = resolve_fmus(fmus or {}, Path(fmu_dir))
    values = with_units(params or {}, system_port_finder(sys_desc, swaps))
    sys_desc = _without_default_bindings(sys_desc, swaps)
    spec = RunSpec(sys_desc, scenario or ("nominal" if shipped else None), values, RunSettings(
        stop_time=stop_time, step=step, algorithm=algorithm, out=Path(out_dir) if out_dir is not None else None,
        overwrite=overwrite, keep_rows=keep_rows, progress=progress, bind_scenario=not shipped, name=system,
        fmus=swaps, refuse_ignored_values=refuse_ignored_values, strict=strict, solver=solver, tolerance=tolerance),
        backend="cosim")
    outcome = execute(spec)
    messages = tuple(dict.fromkeys((*(str(w.message) for w in read_notes), *(outcome.warnings or ()))))
    assert outcome.results is not None
    return Run(dataclasses.replace(outcome, results=outcome.results.with_outcome(warnings=messages)), messages)


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b
    try:
        return float(a) == float(b)
    except (TypeError, ValueError):
        return a == b


def _without_default_bindings(sys_desc: Any, swaps: Mapping[str, str]) -> Any:
    """``sys_desc`` without the bindings of a swapped-in FMU that it lacks and that bind the
    default of the FMU it replaces (the scenarios bind ``noise_pos = 0``: "no noise", what a
    controller without noise parameters does anyway). What is left of those the master
    skips with a warning: only a binding that asks for something the swapped FMU cannot do
    (``--scenario noise`` on a controller without noise)."""
    import dataclasses

    from rapm_cosim.app.describe import fmu_ports, system_port_finder

    if not swaps:
        return sys_desc
    own = system_port_finder(sys_desc, {})
    drop: set[tuple[str, str]] = set()
    bound = sys_desc.parameter_values()
    for comp, path in swaps.items():
        try:
            has = {p.name for p in fmu_ports(path)}
        except Exception:  # not an FMU fmpy reads: the master reports it
            continue
        for (c, var), p in bound.items():
            port = own(f"{c}.{var}") if c == comp and var not in has else None
            if port is not None and _same_value(p.value, port.start):
                drop.add((c, var))
    if not drop:
        return sys_desc

    def kept(binding: Any, component: str | None) -> Any:
        """``binding`` without the dropped names (``component``: its component; None: the system's)."""
        def name_of(n: str) -> tuple[str, str] | None:
            return (component, n) if component is not None else sys_desc.split_name(n)

        params = tuple(q for q in binding.parameters if name_of(binding.prefix + q.name) not in drop)
        return dataclasses.replace(binding, parameters=params)

    components = tuple(dataclasses.replace(c, parameter_bindings=tuple(kept(b, c.name) for b in c.parameter_bindings))
                       for c in sys_desc.components)
    system = tuple(kept(b, None) for b in sys_desc.parameter_bindings)
    return dataclasses.replace(sys_desc, components=components, parameter_bindings=system)
