"""The Python API of rapm-cosim: one import, everything the command line does.

``import rapm_cosim as rc`` gives every name of :data:`__all__` (loaded on first use, so
``import rapm_cosim`` stays light)::

    import rapm_cosim as rc

    run = rc.run("rose-rafsmsc", scenario="uncertain", fmu_dir="fmus")   # co-simulation
    ref = rc.simulate("rafsmsc", "uncertain")                             # the in-process loop
    run.results["plant.x"], run.results.unit("plant.x")                    # array, "m"
    run.metrics.rms_e, rc.Metrics.unit_of("rms_e")                         # float, "m"
    df = run.results.to_pandas()                                           # needs pandas

Every function returns a value and raises the package's exceptions (subclasses of
:class:`~rapm_cosim.common.errors.RapmError`); none prints. ``rapm-cosim`` (the CLI) is a
thin layer over these functions.

Units: arrays and metrics are in SI (m, m/s, N.m, s) as in the files; ``Results.units``
and ``Metrics.unit_of`` name them. The one-line summaries (:meth:`Run.summary`) and the
tables give errors in mm, torques in N m.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rapm_cosim.common.errors import RapmError

if TYPE_CHECKING:
    import pandas

    from rapm_cosim.app.check_swap.comparison import SwapReport
    from rapm_cosim.app.paper import PaperReport

__all__ = [
    "Metrics",
    "MissingDependencyError",
    "Results",
    "Run",
    "RunFailedError",
    "build",
    "check_swap",
    "compare",
    "export",
    "paper",
    "plot_fuzzy",
    "plot_runs",
    "read_run",
    "run",
    "simulate",
]

ProgressCallback = Callable[[float, float], None]
LogCallback = Callable[[str], None]


def _quiet(_msg: str) -> None:
    """The default log: nothing."""


class MissingDependencyError(RapmError, ImportError):
    """An optional package is needed (``to_pandas`` needs pandas: ``pip install 'rapm-cosim[pandas]'``)."""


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
class Results:
    """The time series of a run, with units.

    Attributes
    ----------
    time : numpy.ndarray
        The communication points [s], shape (N + 1,).
    columns : Mapping[str, numpy.ndarray]
        ``component.variable`` -> values at each time (NaN where a value does not exist,
        e.g. the controller's torques at the stop time).
    units : Mapping[str, str]
        Column (``time`` included) -> unit in FMI notation (``""``: none).
    """

    time: np.ndarray
    columns: Mapping[str, np.ndarray]
    units: Mapping[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        """The column ``name`` (``"time"`` included).

        Raises
        ------
        KeyError
            No such column (the message lists them).
        """
        if name == "time":
            return self.time
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column {name!r} (columns: {', '.join(self.columns)})") from None

    def __contains__(self, name: object) -> bool:
        return name == "time" or name in self.columns

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.time)

    @property
    def names(self) -> list[str]:
        """Every column name, ``time`` first."""
        return ["time", *self.columns]

    def unit(self, name: str) -> str:
        """The unit of column ``name`` (``""``: none or unknown)."""
        self[name]
        return self.units.get(name, "")

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{"time": ..., "component.variable": ...}``: the mapping the metrics and plots take."""
        return {"time": self.time, **self.columns}

    def to_pandas(self) -> pandas.DataFrame:
        """A DataFrame, one column per result column (``time`` included), the units in
        ``DataFrame.attrs["units"]``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (``pip install 'rapm-cosim[pandas]'``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise MissingDependencyError(
                "Results.to_pandas needs pandas: pip install 'rapm-cosim[pandas]'") from None
        df = pd.DataFrame(self.as_dict())
        df.attrs["units"] = {n: self.units.get(n, "") for n in self.names}
        return df

    @classmethod
    def read(cls, csv_path: Path | str) -> Results:
        """Read ``results.csv`` and its units sidecar (``results.units.json``).

        Parameters
        ----------
        csv_path : Path or str
            The results table.

        Returns
        -------
        Results
            The columns and their units.
        """
        from rapm_cosim.common.results_csv import read_results
        from rapm_cosim.common.units import read_units

        cols = read_results(csv_path)
        time = cols.pop("time")
        return cls(time, cols, read_units(csv_path))


@dataclass(frozen=True)
class Metrics:
    """The metrics of a run (:func:`rapm_cosim.sim.metrics.compute_metrics`), in SI.

    Tracking error e = P_d - P, contour error n . e (normal to the desired path); the
    ``_settled`` fields leave out t < 0.5 s; torques as applied over each step. Each field's
    unit is in its metadata: :meth:`unit_of` (``Metrics.unit_of("rms_e") == "m"``).
    """

    rms_e: float = field(metadata={"unit": "m", "doc": "RMS tracking error norm |P_d - P|"})
    max_e: float = field(metadata={"unit": "m", "doc": "max tracking error norm"})
    rms_ex: float = field(metadata={"unit": "m", "doc": "RMS tracking error, x"})
    max_ex: float = field(metadata={"unit": "m", "doc": "max |tracking error|, x"})
    rms_ey: float = field(metadata={"unit": "m", "doc": "RMS tracking error, y"})
    max_ey: float = field(metadata={"unit": "m", "doc": "max |tracking error|, y"})
    rms_contour: float = field(metadata={"unit": "m", "doc": "RMS contour error n . e"})
    max_contour: float = field(metadata={"unit": "m", "doc": "max |contour error|"})
    rms_e_settled: float = field(metadata={"unit": "m", "doc": "RMS tracking error norm |P_d - P| after the settling time (t >= 0.5 s)"})
    max_e_settled: float = field(metadata={"unit": "m", "doc": "max tracking error norm after the settling time (t >= 0.5 s)"})
    rms_ex_settled: float = field(metadata={"unit": "m", "doc": "RMS tracking error, x after the settling time (t >= 0.5 s)"})
    max_ex_settled: float = field(metadata={"unit": "m", "doc": "max |tracking error|, x after the settling time (t >= 0.5 s)"})
    rms_ey_settled: float = field(metadata={"unit": "m", "doc": "RMS tracking error, y after the settling time (t >= 0.5 s)"})
    max_ey_settled: float = field(metadata={"unit": "m", "doc": "max |tracking error|, y after the settling time (t >= 0.5 s)"})
    rms_contour_settled: float = field(metadata={"unit": "m", "doc": "RMS contour error n . e after the settling time (t >= 0.5 s)"})
    max_contour_settled: float = field(metadata={"unit": "m", "doc": "max |contour error| after the settling time (t >= 0.5 s)"})
    rms_tau1: float = field(metadata={"unit": "N.m", "doc": "RMS torque of actuator 1"})
    max_tau1: float = field(metadata={"unit": "N.m", "doc": "max |torque| of actuator 1"})
    tv_tau1: float = field(metadata={"unit": "N.m", "doc": "total variation of torque 1 over the run (chattering)"})
    tv_rate_tau1: float = field(metadata={"unit": "N.m/s", "doc": "total variation of torque 1 per second"})
    rms_tau2: float = field(metadata={"unit": "N.m", "doc": "RMS torque of actuator 2"})
    max_tau2: float = field(metadata={"unit": "N.m", "doc": "max |torque| of actuator 2"})
    tv_tau2: float = field(metadata={"unit": "N.m", "doc": "total variation of torque 2 over the run (chattering)"})
    tv_rate_tau2: float = field(metadata={"unit": "N.m/s", "doc": "total variation of torque 2 per second"})
    rms_tau3: float = field(metadata={"unit": "N.m", "doc": "RMS torque of actuator 3"})
    max_tau3: float = field(metadata={"unit": "N.m", "doc": "max |torque| of actuator 3"})
    tv_tau3: float = field(metadata={"unit": "N.m", "doc": "total variation of torque 3 over the run (chattering)"})
    tv_rate_tau3: float = field(metadata={"unit": "N.m/s", "doc": "total variation of torque 3 per second"})
    final_time: float = field(metadata={"unit": "s", "doc": "time of the last row"})
    bounded: bool = field(metadata={"unit": "", "doc": "the tracking error stayed finite and below 0.05 m"})

    @classmethod
    def unit_of(cls, name: str) -> str:
        """The unit of field ``name`` (``""``: dimensionless).

        Raises
        ------
        KeyError
            No such field.
        """
        for f in fields(cls):
            if f.name == name:
                return str(f.metadata["unit"])
        raise KeyError(f"no metric {name!r} (metrics: {', '.join(f.name for f in fields(cls))})")

    @classmethod
    def units(cls) -> dict[str, str]:
        """Field -> unit, every field."""
        return {f.name: str(f.metadata["unit"]) for f in fields(cls)}

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> Metrics | None:
        """The metrics in ``m`` (a ``metrics.json`` or :func:`compute_metrics` mapping);
        None when ``m`` has none (a run of a system without the shipped columns). A null
        (NaN in the file) becomes ``nan``."""
        names = [f.name for f in fields(cls)]
        if not all(n in m for n in names):
            return None
        values: dict[str, Any] = {n: (math.nan if m[n] is None and n != "bounded" else m[n]) for n in names}
        values["bounded"] = bool(values["bounded"])
        return cls(**values)

    def as_dict(self) -> dict[str, float | bool]:
        """Field -> value."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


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
        The time series (up to the last good step when the run failed).
    metrics : Metrics or None
        None when the system does not have the shipped systems' columns.
    info : Mapping[str, Any]
        The content of ``metrics.json`` (run facts, metrics, ``units``, ``fmus``).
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
    def completed(self) -> bool:
        """The run reached its stop time."""
        return bool(self.info.get("completed"))

    @property
    def error(self) -> str | None:
        """Why the run stopped early (None: it completed)."""
        return self.info.get("error")

    @property
    def stop_time(self) -> float | None:
        """The requested stop time [s]."""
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

    def summary(self) -> str:
        """One line: system, scenario, algorithm, errors [mm], run time [s], output folder."""
        head = f"{self.system} / {self.scenario or 'file parameters'} / {self.algorithm} ({self.runner})"
        parts = [head]
        if self.metrics is not None:
            parts.append(f"RMS tracking error {self.metrics.rms_e * 1e3:.4g} mm, "
                         f"RMS contour error {self.metrics.rms_contour * 1e3:.4g} mm")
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
    """Read a run's files back: ``results.csv``, ``results.units.json``, ``metrics.json``.

    Parameters
    ----------
    out_dir : Path or str
        The run's folder (``rapm-cosim run --out DIR``, ``simulate --out DIR``).

    Returns
    -------
    Run
        The run as :func:`run` or :func:`simulate` returned it (without the warnings).
    """
    out = Path(out_dir)
    info = json.loads((out / "metrics.json").read_text())
    system = info.get("system") or info.get("controller") or str(out)
    return Run(system=str(system), scenario=info.get("scenario"), algorithm=info.get("algorithm", "gauss-seidel"),
               runner=info.get("runner", ""), results=Results.read(out / "results.csv"),
               metrics=Metrics.from_mapping(info), info=info, out_dir=out)


def _detached(run_: Run) -> Run:
    """``run_`` without its (temporary) folder."""
    return Run(run_.system, run_.scenario, run_.algorithm, run_.runner, run_.results, run_.metrics,
               run_.info, None, run_.warnings)


def run(system: str | Path, out: Path | str | None = None, *, scenario: str | None = None,
        stop_time: float | None = None, step: float | None = None, algorithm: str = "gauss-seidel",
        params: Mapping[str, Any] | None = None, fmus: Mapping[str, str | Path] | None = None,
        fmu_dir: Path | str = "fmus", check: bool = True, progress: ProgressCallback | None = None,
        log: LogCallback = _quiet, overwrite: bool = False) -> Run:
    """Co-simulate a shipped system or an ``.ssd``/``.ssp`` file with the fmpy master.

    Parameters
    ----------
    system : str or Path
        ``"rose-ctc"``, ``"rose-rafsmsc"`` (FMUs from ``fmu_dir``, built there if missing) or
        a path to an ``.ssd``/``.ssp``.
    out : Path or str, optional
        Folder for ``results.csv``, ``results.units.json`` and ``metrics.json`` (None: a
        temporary folder, removed after the results are read).
    scenario : str, optional
        Bind the scenario's parameters (``nominal``, ``uncertain``, ``disturbance``,
        ``offset``, ``noise``); default nominal for shipped systems, the file's own otherwise.
    stop_time, step : float, optional
        [s]; default the system's default experiment (6.283 s, 1 ms for the shipped ones).
    algorithm : {"gauss-seidel", "jacobi"}
        The master algorithm.
    params : Mapping[str, Any], optional
        ``{"component.variable": value}`` overrides, after the scenario's.
    fmus : Mapping[str, str or Path], optional
        ``{"component": "Other.fmu"}`` swaps; a name that is not an existing path is looked
        up in ``fmu_dir``.
    fmu_dir : Path or str, default "fmus"
        Where the shipped systems' FMUs are.
    check : bool, default True
        Raise :class:`RunFailedError` when the run stops early (else return the partial run).
    progress : callable, optional
        Called as ``progress(t, stop_time)`` while running.
    log : callable, optional
        Called with what is being built.

    Returns
    -------
    Run
        The run, its results and metrics.

    Raises
    ------
    SystemValidationError
        The system does not validate (every problem listed); nothing ran.
    ParameterError
        An unknown system, scenario or value.
    RunFailedError
        With ``check``: the run stopped early.
    """
    from rapm_cosim.app.runs import run_system

    with tempfile.TemporaryDirectory(prefix="rapm_run_") as tmp:
        folder = Path(out) if out is not None else Path(tmp)
        report = run_system(str(system), folder, scenario=scenario, stop_time=stop_time, step=step,
                            algorithm=algorithm, params=dict(params or {}),
                            fmus={k: str(v) for k, v in (fmus or {}).items()}, fmu_dir=Path(fmu_dir),
                            progress=progress, log=log, overwrite=overwrite)
        result = read_run(folder)
        result = Run(result.system, result.scenario, result.algorithm, result.runner, result.results,
                     result.metrics, result.info, folder, report.warnings)
        if out is None:
            result = _detached(result)
    return result.raise_for_status() if check else result


def simulate(controller: str = "rafsmsc", scenario: str = "nominal", out: Path | str | None = None, *,
             stop_time: float = 2 * math.pi, step: float = 1e-3, substeps: int = 1,
             gains: Mapping[str, float | bool] | None = None, algorithm: str = "gauss-seidel",
             check: bool = True, progress: ProgressCallback | None = None, overwrite: bool = False) -> Run:
    """Run the closed loop in process (no FMI): the reference the co-simulation reproduces.

    Parameters
    ----------
    controller : str, default "rafsmsc"
        ``ctc``, ``rafsmsc`` or an ablation (``rafsmsc-const``, ``rafsmsc-noadapt``, ``rafsmsc-nosync``).
    scenario : str, default "nominal"
        The scenario.
    out : Path or str, optional
        Folder for ``results.csv``, ``results.units.json`` and ``metrics.json`` (None: no files).
    stop_time : float, default 2 pi
        [s].
    step : float, default 1e-3
        The control period h [s].
    substeps : int, default 1
        RK4 steps of the plant per control period.
    gains : Mapping, optional
        Controller gain overrides.
    algorithm : {"gauss-seidel", "jacobi"}
        Gauss-Seidel: the plant gets the torques computed at t_k; Jacobi: those of t_(k-1).
    check : bool, default True
        Raise :class:`RunFailedError` when the run stops early.
    progress : callable, optional
        Called as ``progress(t, stop_time)``.
    overwrite : bool, default False
        Replace an earlier result in ``out`` (else refused: nothing is silently destroyed).

    Returns
    -------
    Run
        The run (``runner == "in-process"``).

    Raises
    ------
    ParameterError
        An unknown controller or scenario, or a bad value.
    RunFailedError
        With ``check``: the run stopped early.
    """
    from rapm_cosim.fmu.column_units import column_units
    from rapm_cosim.sim.closed_loop import SimulationError
    from rapm_cosim.sim.metrics import metric_units
    from rapm_cosim.sim.runner import simulate as _simulate

    try:
        loop, metrics = _simulate(controller, scenario, stop_time, step, substeps, out, gains=gains,
                                  algorithm=algorithm, progress=progress, overwrite=overwrite)
        columns = loop.columns
    except SimulationError as exc:
        columns = exc.result.columns
        if out is not None:
            metrics = json.loads((Path(out) / "metrics.json").read_text())
        else:
            from rapm_cosim.sim.metrics import compute_metrics

            metrics = {"controller": controller, "scenario": scenario, "stop_time": stop_time, "step": step,
                       "algorithm": algorithm, "runner": "in-process", "completed": False, "error": str(exc),
                       **compute_metrics(columns)}
    cols = {k: v for k, v in columns.items() if k != "time"}
    info = {**metrics, "units": metric_units(metrics)}
    res = Run(system=controller, scenario=scenario, algorithm=algorithm, runner="in-process",
              results=Results(columns["time"], cols, column_units(columns)), metrics=Metrics.from_mapping(info),
              info=info, out_dir=Path(out) if out is not None else None)
    return res.raise_for_status() if check else res


def build(fmu_dir: Path | str = "fmus", log: LogCallback = _quiet) -> list[Path]:
    """Build every FMU and write the shipped ``.ssd`` systems into ``fmu_dir`` (``rapm-cosim build``).

    Parameters
    ----------
    fmu_dir : Path or str, default "fmus"
        The output folder.
    log : callable, optional
        Called with a line per file.

    Returns
    -------
    list[Path]
        Every file written.
    """
    from rapm_cosim.app.building import build as _build

    return _build(fmu_dir, log=log)


def compare(out: Path | str, *, stop_time: float = 2 * math.pi, step: float = 1e-3, substeps: int = 1,
            log: LogCallback = _quiet, overwrite: bool = False) -> dict[str, dict[str, dict[str, Any]]]:
    """Every controller and ablation in every scenario, in process (``rapm-cosim compare``).

    Writes ``out/<scenario>/<controller>/`` run folders, ``out/comparison.json`` and
    ``out/comparison.md``.

    Returns
    -------
    dict
        scenario -> controller -> metrics.
    """
    from rapm_cosim.app.compare import run_comparison

    return run_comparison(out, stop_time=stop_time, h=step, substeps=substeps, log=log, overwrite=overwrite)


def paper(out: Path | str, *, fmu_dir: Path | str = "fmus", stop_time: float | None = None,
          progress: ProgressCallback | None = None, log: LogCallback = _quiet,
          overwrite: bool = False) -> PaperReport:
    """The paper's comparison by co-simulation, with every table and figure (``rapm-cosim paper``).

    Returns
    -------
    PaperReport
        The runs, the table, and ``files``: every file written.
    """
    from rapm_cosim.app.paper import run_paper

    return run_paper(out, fmu_dir=fmu_dir, stop_time=stop_time, progress=progress, log=log, overwrite=overwrite)


def export(system: str | Path, out: Path | str, *, scenario: str = "nominal", fmu_dir: Path | str = "fmus",
           log: LogCallback = _quiet, parameters: Mapping[str, Any] | None = None) -> Path:
    """A self-contained ``.ssp`` of a shipped system (name) or of an ``.ssd`` file (``rapm-cosim export``);
    ``parameters`` (``component.variable`` -> value, e.g. a tuned .ssv's) are bound after the scenario's.

    Returns
    -------
    Path
        The ``.ssp`` written.
    """
    from rapm_cosim.app.export import export_system

    return export_system(str(system), out, fmu_dir, scenario, log=log, parameters=parameters)


def check_swap(a: Path | str, b: Path | str, *, component: str | None = None,
               renames: Mapping[str, str] | None = None) -> SwapReport:
    """Can FMU ``b`` replace FMU ``a`` in the shipped systems (``rapm-cosim check-swap``)?

    Returns
    -------
    SwapReport
        ``.ok`` and every difference (``.format()`` for the text).
    """
    from rapm_cosim.app.check_swap import check_swap as _check

    return _check(a, b, component=component, renames=dict(renames or {}))


def plot_runs(runs: Mapping[str, Run | Results], out_dir: Path | str, scenario: str = "") -> list[Path]:
    """The run figures: Fig. 4 (paths, with the error magnified), Fig. 5 (errors over time),
    torques over time, and RAFSMSC's eps and K terms over time (when a run has them).

    Parameters
    ----------
    runs : Mapping[str, Run or Results]
        Label (``"CTC"``, ``"RAFSMSC"``) -> run.
    out_dir : Path or str
        Folder for the PNGs (``fig4_<scenario>.png``, ``fig5_...``, ``torques_...``, ``sliding_terms_...``).
    scenario : str
        Named in the titles and the file names.

    Returns
    -------
    list[Path]
        The PNGs written.
    """
    from rapm_cosim.app.figures import run_figures

    cols = {k: (r.results if isinstance(r, Run) else r).as_dict() for k, r in runs.items()}
    return run_figures(cols, Path(out_dir), scenario)


def plot_fuzzy(out_dir: Path | str) -> list[Path]:
    """The fuzzy system's figures: the membership functions and the eps and K control surfaces.

    Returns
    -------
    list[Path]
        ``fuzzy_membership.png``, ``fuzzy_surfaces.png``.
    """
    from rapm_cosim.app.figures import fuzzy_figures

    return fuzzy_figures(Path(out_dir))
