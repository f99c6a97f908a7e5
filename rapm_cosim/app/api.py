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
thin layer over these functions, and :func:`run`, :func:`simulate`, :func:`compare` and
:func:`paper` are thin layers over :func:`rapm_cosim.execution.execute`: each builds a
:class:`~rapm_cosim.execution.RunSpec` (backend ``cosim`` or ``inprocess``) and returns the
:class:`Run` view of its :class:`~rapm_cosim.execution.Outcome`.

Units: arrays and metrics are in SI (m, m/s, N.m, s) as in the files; ``Results.units``
and ``Metrics.unit_of`` name them. The one-line summaries (:meth:`Run.summary`) and the
tables give errors in mm, torques in N m.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rapm_cosim.app.runs import Run, RunFailedError
from rapm_cosim.common.errors import MissingDependencyError
from rapm_cosim.common.results import Results
from rapm_cosim.fmu.interface import STOP_TIME
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.sim.metrics import Metrics

if TYPE_CHECKING:
    from rapm_cosim.app.check_swap.report import SwapReport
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
    "montecarlo_plants",
    "paper",
    "plot_fuzzy",
    "plot_runs",
    "read_run",
    "run",
    "simulate",
]

ProgressCallback = Callable[[float, float], None]


def read_run(out_dir: Path | str) -> Run:
    """Read the files of an earlier run: ``results.csv``, ``results.units.json``, ``metrics.json``.

    Parameters
    ----------
    out_dir : Path or str
        The run's folder (``rapm-cosim run --out DIR``, ``simulate --out DIR``).

    Returns
    -------
    Run
        The run as :func:`run` or :func:`simulate` returned it (without the warnings).
    """
    from rapm_cosim.app.runs import read_run as _read

    return _read(out_dir)


def run(system: str | Path, out: Path | str | None = None, *, scenario: str | None = None,
        stop_time: float | None = None, step: float | None = None, algorithm: str = "gauss-seidel",
        params: Mapping[str, Any] | None = None, fmus: Mapping[str, str | Path] | None = None,
        fmu_dir: Path | str = "fmus", check: bool = True, progress: ProgressCallback | None = None,
        overwrite: bool = False, keep_rows: bool = True, refuse_ignored_values: bool = False,
        strict: bool = False, solver: str = "cvode", tolerance: float | None = None) -> Run:
    """Co-simulate a shipped system or an ``.ssd``/``.ssp`` file with the fmpy master.

    Parameters
    ----------
    system : str or Path
        A system ``rapm-cosim build`` writes, by name: ``"rose-ctc"``, ``"rose-rafsmsc"``, the
        variants, the all-native and the FMI 3.0 ones
        (:func:`rapm_cosim.app.systems.system_names`; FMUs from ``fmu_dir``, the FMI 2.0 ones
        built there if missing), or a path to an ``.ssd``/``.ssp``.
    out : Path or str, optional
        Folder for ``results.csv``, ``results.units.json`` and ``metrics.json`` (None: no
        files; the run is returned from memory either way).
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
    overwrite : bool, default False
        Replace an earlier result in ``out`` (else refused).
    keep_rows : bool, default True
        Keep every row in memory (``run.results``); False keeps the last row only, so a run
        of any length needs bounded memory (the metrics and the files are the same).
    refuse_ignored_values : bool, default False
        A value the run set (a binding, ``params``) that an FMU reports otherwise after its
        initialization fails the run before the first step (status ``failed``, the message
        naming component.variable, the value set and the value read) instead of a warning
        (``run.warnings`` and ``metrics.json``'s ``warnings``).
    strict : bool, default False
        Refuse an FMU whose modelDescription fails fmpy's strict validation even when no
        problem affects the run (by default it runs, with a warning naming each problem).
    solver : {"cvode", "euler"}, default "cvode"
        How the master integrates a model-exchange FMU inside each communication step
        (:class:`rapm_cosim.master.RunOptions`; Euler's step is the communication step).
    tolerance : float, optional
        CVode's relative tolerance; default the FMU's DefaultExperiment tolerance, else 1e-6.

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
    NotBuiltError
        A system named whose FMUs are not in ``fmu_dir`` (the message names the build command).
    RunFailedError
        With ``check``: the run stopped early.
    """
    from rapm_cosim.app.runs import run_system

    result = run_system(str(system), out, scenario=scenario, stop_time=stop_time, step=step,
                        algorithm=algorithm, params=dict(params or {}),
                        fmus={k: str(v) for k, v in (fmus or {}).items()}, fmu_dir=Path(fmu_dir),
                        progress=progress, overwrite=overwrite, keep_rows=keep_rows,
                        refuse_ignored_values=refuse_ignored_values, strict=strict, solver=solver,
                        tolerance=tolerance)
    return result.raise_for_status() if check else result


def simulate(controller: str = "rafsmsc", scenario: str = "nominal", out: Path | str | None = None, *,
             stop_time: float = STOP_TIME, step: float = 1e-3, substeps: int = 1,
             params: Mapping[str, Any] | None = None, algorithm: str = "gauss-seidel",
             check: bool = True, progress: ProgressCallback | None = None, overwrite: bool = False,
             keep_rows: bool = True, gains: Mapping[str, float | bool] | None = None,
             plant: ManipulatorParams | Mapping[str, Any] | None = None) -> Run:
    """Run the closed loop in process (no FMI): the reference the co-simulation reproduces.

    Parameters
    ----------
    controller : str, default "rafsmsc"
        ``ctc``, ``rafsmsc``, an ablation (``rafsmsc-const``, ``rafsmsc-noadapt``, ``rafsmsc-nosync``),
        the sampling-aware ``rafsmsc-sampled`` or a baseline (``ctc-integral``, ``ctc-sampled``).
    scenario : str, default "nominal"
        The scenario.
    out : Path or str, optional
        Folder for ``results.csv``, ``results.units.json`` and ``metrics.json`` (None: no files).
    stop_time : float, default 6.283
        [s]; the shipped systems' default experiment, as :func:`run`.
    step : float, default 1e-3
        The control period h [s].
    substeps : int, default 1
        RK4 steps of the plant per control period.
    params : Mapping[str, Any], optional
        ``{"component.name": value}`` overrides, named as in :func:`run`:
        ``controller.A_x``, ``plant.m_payload``, ``trajectory.omega``, after the scenario's.
    algorithm : {"gauss-seidel", "jacobi"}
        Gauss-Seidel: the plant gets the torques computed at t_k; Jacobi: those of t_(k-1).
    check : bool, default True
        Raise :class:`RunFailedError` when the run stops early.
    progress : callable, optional
        Called as ``progress(t, stop_time)``.
    overwrite : bool, default False
        Replace an earlier result in ``out`` (else refused: nothing is silently destroyed).
    keep_rows : bool, default True
        Keep every row in memory; False keeps the last row only.
    gains : Mapping, optional
        Deprecated: bare controller names (``{"A_x": 10}``); pass
        ``params={"controller.A_x": 10}``.
    plant : ManipulatorParams or Mapping, optional
        The plant: a :class:`~rapm_cosim.model.parameters.ManipulatorParams` (every mechanism
        parameter) or RapmPlant parameters by name (``{"m_a1": 1.4, "m_payload": 0.8}``, the
        ``plant.`` prefix optional, e.g. one of :func:`montecarlo_plants`), bound after the
        scenario's; a name ``params`` sets too is refused.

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
    from rapm_cosim.execution import RunSettings, RunSpec, execute
    from rapm_cosim.execution.spec import plant_parameters

    if gains:
        warnings.warn("simulate(gains={'A_x': ...}) is deprecated: pass params={'controller.A_x': ...}, "
                      "the names rc.run takes", DeprecationWarning, stacklevel=2)
        params = {**{f"controller.{k}": v for k, v in gains.items()}, **dict(params or {})}
    if params:
        from rapm_cosim.app.describe import shipped_port_finder, with_units
        from rapm_cosim.control.registry import CONTROLLERS

        params = with_units(params, shipped_port_finder([c for c in (controller,) if c in CONTROLLERS]))
    if plant is not None:
        params = {**plant_parameters(plant, params), **dict(params or {})}
    settings = RunSettings(stop_time=stop_time, step=step, substeps=substeps, algorithm=algorithm,
                           out=Path(out) if out is not None else None, overwrite=overwrite, keep_rows=keep_rows,
                           progress=progress)
    res = Run(execute(RunSpec(controller, scenario, dict(params or {}), settings, backend="inprocess")))
    return res.raise_for_status() if check else res


def montecarlo_plants(runs: int = 30, seed: int | None = None) -> list[dict[str, float]]:
    """The Monte Carlo study's sampled plants (``rapm-cosim study montecarlo``), in sample order, as
    absolute ``plant.*`` parameters: what :func:`simulate` takes as ``plant`` (or in ``params``)
    to rerun one of them in process.

    Parameters
    ----------
    runs : int, default 30
        The number of plants (the study's ``--runs``).
    seed : int, optional
        The study's seed (default: the shipped Monte Carlo's).

    Returns
    -------
    list[dict[str, float]]
        One mapping per plant: masses and inertias (drawn relative to the nominal), payload,
        friction.
    """
    from rapm_cosim.study import catalog
    from rapm_cosim.study.execute import resolved_parameters

    study = catalog.montecarlo(runs=runs, seed=catalog.MC_SEED if seed is None else seed, names=("ctc",))
    plants = []
    for v in study.variations():
        params = resolved_parameters(v)
        plants.append({k: float(val) for k, val in sorted(params.items()) if k.startswith("plant.")})
    return plants


def build(fmu_dir: Path | str = "fmus", *, fmi_version: int = 2) -> list[Path]:
    """Build every FMU and write the shipped ``.ssd`` systems into ``fmu_dir`` (``rapm-cosim build``);
    each file is logged at INFO (logger ``rapm_cosim``).

    Parameters
    ----------
    fmu_dir : Path or str, default "fmus"
        The output folder.
    fmi_version : int, default 2
        3 (``rapm-cosim build --fmi-version 3``): the FMI 3.0 co-simulation builds, named
        ``<model>-fmi3.fmu``, and the systems using them (``rose-ctc-fmi3.ssd``, ...), beside
        the FMI 2.0 files, which are left alone.

    Returns
    -------
    list[Path]
        Every file written.
    """
    from rapm_cosim.app.building import build as _build

    return _build(fmu_dir, fmi_version)


def compare(out: Path | str, *, stop_time: float = STOP_TIME, step: float = 1e-3, substeps: int = 1,
            overwrite: bool = False, params: Mapping[str, Any] | None = None) -> dict[str, dict[str, dict[str, Any]]]:
    """Every controller and ablation in every scenario, in process (``rapm-cosim compare``);
    each run's outcome is logged at INFO.

    Writes ``out/<scenario>/<controller>/`` run folders, ``out/comparison.json`` and
    ``out/comparison.md``. ``params``: ``component.name`` overrides in every run, as
    :func:`simulate` takes them.

    Returns
    -------
    dict
        scenario -> controller -> metrics.
    """
    from rapm_cosim.app.compare import run_comparison
    from rapm_cosim.app.describe import shipped_port_finder, with_units
    from rapm_cosim.control.registry import CONTROLLERS

    params = with_units(params or {}, shipped_port_finder(CONTROLLERS)) or None
    return run_comparison(out, stop_time=stop_time, h=step, substeps=substeps, overwrite=overwrite, params=params)


def paper(out: Path | str, *, fmu_dir: Path | str = "fmus", stop_time: float | None = None,
          progress: ProgressCallback | None = None, overwrite: bool = False,
          params: Mapping[str, Any] | None = None, scale: str = "own") -> PaperReport:
    """The paper's comparison by co-simulation, with every table and figure (``rapm-cosim paper``);
    each run is logged at INFO as it starts. ``params``: ``component.name`` overrides in
    every run, as :func:`run` takes them. ``scale``: the figures' (:func:`plot_runs`). A
    second call on an interrupted comparison's folder resumes it: the runs it finished with
    the same FMUs, stop time and parameters are read back, not run again.

    Returns
    -------
    PaperReport
        The runs, the table, and ``files``: every file written.
    """
    from rapm_cosim.app.paper import run_paper

    return run_paper(out, fmu_dir=fmu_dir, stop_time=stop_time, progress=progress, overwrite=overwrite,
                     params=params, scale=scale)


def export(system: str | Path, out: Path | str, *, scenario: str = "nominal", fmu_dir: Path | str = "fmus",
           parameters: Mapping[str, Any] | None = None) -> Path:
    """A self-contained ``.ssp`` of a system by name (any of :func:`rapm_cosim.app.systems.system_names`) or of
    an ``.ssd`` file (``rapm-cosim export``);
    ``parameters`` (``component.variable`` -> value, e.g. a tuned .ssv's) are bound after the scenario's.

    Returns
    -------
    Path
        The ``.ssp`` written.
    """
    from rapm_cosim.app.export import export_system

    return export_system(str(system), out, fmu_dir, scenario, parameters=parameters)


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


def plot_runs(runs: Mapping[str, Run | Results], out_dir: Path | str, scenario: str = "",
              scale: str = "own") -> list[Path]:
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
    scale : str
        ``"own"`` (each run's magnification and unit) or ``"shared"`` (one for all).

    Returns
    -------
    list[Path]
        The PNGs written.
    """
    from rapm_cosim.app.figures import run_figures

    cols = {k: (r.results if isinstance(r, Run) else r).as_dict() for k, r in runs.items()}
    return run_figures(cols, Path(out_dir), scenario, scale)


def plot_fuzzy(out_dir: Path | str) -> list[Path]:
    """The fuzzy system's figures: the membership functions and the eps and K control surfaces.

    Returns
    -------
    list[Path]
        ``fuzzy_membership.png``, ``fuzzy_surfaces.png``.
    """
    from rapm_cosim.app.figures import fuzzy_figures

    return fuzzy_figures(Path(out_dir))
