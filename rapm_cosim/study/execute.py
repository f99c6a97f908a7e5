"""One run of a variation, in whatever process runs it (the worker side of the engine).

Two bases:

- :class:`InProcessBase`: the closed loop of :mod:`rapm_cosim.sim` (no FMI). The
  ``plant.*``, ``controller.*``, ``trajectory.*`` names are the shipped FMUs' parameters:
  each component gets its FMU's defaults, the scenario's values
  (:func:`~rapm_cosim.sim.scenarios.scenario_parameters`), the controller variant's gains
  and the variation's values (``run.step`` sets ``controller.h``), and
  :mod:`rapm_cosim.fmu.objects` builds the plant, the controller and the reference from
  them, as the FMUs do.
- :class:`FmuBase`: an ``.ssd``/``.ssp`` and its FMUs carried as bytes (a
  :class:`Bundle`): each worker writes them once into its own cache folder (no shared
  disk) and runs them with the fmpy master, keeping its FMU instances between runs
  (:class:`~rapm_cosim.master.instance_cache.InstanceCache`, ``fmi2Reset``).

:func:`execute` never raises for a run that fails: the record says ``status = "failed"``
with the component, the time and the message.
"""

from __future__ import annotations

import atexit
import hashlib
import math
import os
import shutil
import tempfile
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError, RapmError
from rapm_cosim.control.registry import CONTROLLERS, default_gain_parameters
from rapm_cosim.fmu import objects
from rapm_cosim.fmu.interface import LAW_INTERFACES, PLANT, STOP_TIME, TRAJECTORY
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.trajectory import RoseCurve
from rapm_cosim.sim.metrics import compute_metrics
from rapm_cosim.sim.scenarios import scenario_parameters
from rapm_cosim.study.spec import Value, Variation

#: the per-run metrics kept in the study table: fields of :class:`~rapm_cosim.sim.metrics.Metrics`
SUMMARY = ("rms_e", "max_e", "rms_contour", "max_contour", "rms_e_settled", "rms_contour_settled",
           "max_tau", "tv_tau", "tv_rate_tau", "final_time")


@dataclass(frozen=True)
class InProcessBase:
    """The in-process loop (:func:`rapm_cosim.sim.closed_loop.run_closed_loop`)."""

    substeps: int = 1
    kind: str = "inprocess"

    def fingerprint(self) -> str:
        """A hash of the sources the in-process runs depend on (model, control, fmu, sim)."""
        root = Path(__file__).resolve().parents[1]
        h = hashlib.sha256(f"substeps={self.substeps}".encode())
        for sub in ("model", "control", "fmu", "sim"):
            for p in sorted((root / sub).rglob("*.py")):
                h.update(p.read_bytes())
        return "inprocess:" + h.hexdigest()[:16]


@dataclass(frozen=True)
class Bundle:
    """Files shipped to the workers: relative path -> bytes (the system file and its FMUs)."""

    files: Mapping[str, bytes]
    digest: str = ""

    def __post_init__(self) -> None:
        if not self.digest:
            h = hashlib.sha256()
            for name in sorted(self.files):
                h.update(name.encode() + b"\0" + hashlib.sha256(self.files[name]).digest())
            object.__setattr__(self, "digest", h.hexdigest()[:16])

    def write(self, folder: str | Path) -> Path:
        """The files under ``folder`` (created), for other processes to :meth:`read`: the
        bundle goes to pool workers through the disk, not through the pipe that starts them
        (a process that dies before reading a large start-up argument leaves its parent
        blocked in the write)."""
        root = Path(folder)
        for name, data in self.files.items():
            target = root / name
            if Path(name).is_absolute() or ".." in Path(name).parts:
                raise ParameterError("bundle file", name, "a relative path inside the bundle")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        return root

    @classmethod
    def read(cls, folder: str | Path, digest: str) -> Bundle:
        """The bundle :meth:`write` put in ``folder``; its content must have ``digest``."""
        root = Path(folder)
        files = {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
        bundle = cls(files)
        if bundle.digest != digest:
            raise ParameterError(f"bundle in {root}", f"digest {bundle.digest}", f"the bundle written, digest {digest}")
        return bundle


@dataclass(frozen=True)
class FmuBase:
    """An ``.ssd``/``.ssp`` system: its file name in the bundle and the controller FMUs to swap in.

    Attributes:
        system_file: the system's relative path in the bundle.
        controller_fmus: law (``ctc``, ``rafsmsc``) -> relative path of its controller FMU in
            the bundle; a variation whose controller has another law than the system's
            gets the ``controller`` component swapped (none: no swap).
        digest: the bundle's digest (the FMUs' part of the resume key).
    """

    system_file: str
    digest: str
    controller_fmus: Mapping[str, str] = field(default_factory=dict)
    kind: str = "fmu"
    #: the law of the system's own ``controller`` component (its FMU or that FMU's native
    #: twin), which a variation of that law runs without a swap; None: not known
    own_law: str | None = None

    def fingerprint(self) -> str:
        return f"fmu:{self.system_file}:{self.digest}"


Base = InProcessBase | FmuBase

#: controller law -> the interface of its FMU (the in-process controller has the same parameters)
CONTROLLER_INTERFACES = LAW_INTERFACES


def bundle_from_system(path: str | Path) -> tuple[FmuBase, Bundle]:
    """Read a system file and every FMU it references (and the controller FMUs beside it)."""
    from rapm_cosim.master.errors import SspError
    from rapm_cosim.master.ssp import fmu_file, read_system

    p = Path(path)
    if not p.is_file():
        raise ParameterError("system", str(p), "an existing .ssd or .ssp file")
    files: dict[str, bytes] = {p.name: p.read_bytes()}
    controllers: dict[str, str] = {}
    own: str | None = None
    native = False
    if p.suffix.lower() == ".ssd":
        system = read_system(p)
        for comp in system.components:
            folder = p.resolve().parent
            try:  # where its own .ssd names it, inside the system file's folder, links resolved
                src = fmu_file(system, comp, within=folder)
            except SspError:
                src = None
            nested = comp.origin  # a nested .ssd/.ssp: shipped too, at its place
            if nested is not None and nested.is_relative_to(folder):
                files.setdefault(os.path.relpath(nested, folder), nested.read_bytes())
            if src is None and nested is not None and comp.archive_dir is not None:
                continue  # inside a nested .ssp
            if src is None:
                raise ParameterError(f"component {comp.name} source", comp.source,
                                     "an FMU in the system file's folder or below it")
            files[os.path.relpath(src, folder)] = src.read_bytes()
            if comp.name == "controller":
                own, native = _law_of(src)
    for law, iface in LAW_INTERFACES.items():
        # a system whose controller is a native twin gets the other laws' native twins too
        names = ([f"{iface.model_name}Native.fmu"] if native else []) + [f"{iface.model_name}.fmu"]
        for fname in names:
            cand = p.parent / fname
            if cand.is_file():
                files.setdefault(fname, cand.read_bytes())
                controllers[law] = fname
                break
    if own is not None:
        controllers.pop(own, None)  # its own controller runs that law (a native twin stays native)
    bundle = Bundle(files)
    return FmuBase(p.name, bundle.digest, controllers, own_law=own), bundle


def _law_of(fmu: Path) -> tuple[str | None, bool]:
    """The controller law an FMU implements, from its model name (a law's FMU or its native
    twin, ``<model>Native``; None for any other FMU), and whether it is the native twin."""
    from rapm_cosim.master.model_descriptions import read_validated

    try:
        name = read_validated(fmu).modelName
    except Exception:  # an unreadable FMU is reported by the run that uses it
        return None, False
    for law, iface in LAW_INTERFACES.items():
        if name in (iface.model_name, f"{iface.model_name}Native"):
            return law, name != iface.model_name
    return None, False


def missing_controllers(base: FmuBase, laws: set[str]) -> list[str]:
    """The laws of ``laws`` that ``base`` cannot run: neither its own controller's law nor a
    controller FMU beside its system file."""
    return sorted(law for law in laws if law != base.own_law and law not in base.controller_fmus)


# ---------------------------------------------------------------------- worker state
class _WorkerState:
    """Per process: the bundles written to disk and the kept FMU instances.

    The bundle folder is removed by :func:`release_worker_state` (serial batches) or at the
    process's exit (a worker that ends normally); a worker that is killed cannot remove it,
    so the engine gives its pool and LocalCluster workers a temporary folder of their own
    that it removes after them.
    """

    def __init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="rapm_study_worker_"))
        atexit.register(shutil.rmtree, self.root, ignore_errors=True)
        self.dirs: dict[str, Path] = {}
        self.cache: Any = None
        self.reuse = True

    def folder(self, bundle: Bundle) -> Path:
        d = self.dirs.get(bundle.digest)
        if d is None:
            d = self.root / bundle.digest
            for name, data in bundle.files.items():
                target = d / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            self.dirs[bundle.digest] = d
        return d

    def instances(self) -> Any:
        if not self.reuse:
            return None
        if self.cache is None:
            from rapm_cosim.master.instance_cache import InstanceCache

            self.cache = InstanceCache()
        return self.cache


_STATE: _WorkerState | None = None


def worker_state() -> _WorkerState:
    global _STATE
    if _STATE is None:
        _STATE = _WorkerState()
    return _STATE


def release_worker_state() -> None:
    """Free this process's kept FMU instances and bundle folders (after a serial batch)."""
    global _STATE
    if _STATE is not None:
        if _STATE.cache is not None:
            _STATE.cache.close()
        shutil.rmtree(_STATE.root, ignore_errors=True)
        _STATE = None


def set_instance_reuse(on: bool) -> None:
    """Keep FMU instances between runs in this process (default on)."""
    st = worker_state()
    st.reuse = on
    if not on and st.cache is not None:
        st.cache.close()
        st.cache = None


# ---------------------------------------------------------------------- parameters
def _split(params: Mapping[str, Value]) -> dict[str, dict[str, Value]]:
    out: dict[str, dict[str, Value]] = {"plant": {}, "controller": {}, "trajectory": {}, "run": {}}
    for name, value in params.items():
        comp, _, var = name.partition(".")
        out.setdefault(comp, {})[var] = value
    return out


def _path(params: Mapping[str, Value]) -> RoseCurve:
    """The reference of the variation's ``trajectory.*`` parameters (the others at their defaults)."""
    return objects.trajectory({**TRAJECTORY.defaults(), **_split(params)["trajectory"]})


def _base_values(v: Variation, path: RoseCurve) -> dict[str, Value]:
    """The value every parameter has before the variation (for relative draws)."""
    scenario = scenario_parameters(v.scenario, path)
    base: dict[str, Value] = {k: val for k, val in scenario.items() if k.startswith("plant.")}
    base.update({f"controller.{k}": val for k, val in ManipulatorParams().to_flat().items()})
    base.update({f"controller.{k}": val for k, val in default_gain_parameters(v.controller.controller).items()})
    base.update({k: val for k, val in scenario.items() if k.startswith("controller.")})
    base.update({f"trajectory.{k}": val for k, val in path.__dict__.items()})
    base["run.step"] = 1e-3
    return base


def resolved_parameters(v: Variation) -> dict[str, Value]:
    """The variation's parameters with the relative draws applied to their base values."""
    params = dict(v.params)
    if v.relative:
        base = _base_values(v, _path(params))
        for name, factor in v.relative.items():
            if name not in base:
                raise ParameterError(name, factor, "a parameter with a base value for a relative draw")
            params[name] = float(base[name]) * factor
    return params


def _component_parameters(v: Variation, params: Mapping[str, Value], substeps: int) -> dict[str, dict[str, Value]]:
    """Every FMU parameter of the in-process run's plant, controller and trajectory, as the
    shipped system in the variation's scenario would have them: the interface defaults
    (``plant.substeps``: the base's), the scenario's values, the controller's variant, the
    variation's values; ``run.step`` sets ``controller.h``."""
    p = _split(params)
    ctrl_iface = CONTROLLER_INTERFACES[v.controller.law]
    trajectory = {**TRAJECTORY.defaults(), **p["trajectory"]}
    scenario = _split(scenario_parameters(v.scenario, objects.trajectory(trajectory)))
    plant = {**PLANT.defaults(), "substeps": substeps, **scenario["plant"], **p["plant"]}
    controller = {**ctrl_iface.defaults(), **default_gain_parameters(v.controller.controller),
                  **scenario["controller"], **p["controller"]}
    if "step" in p["run"]:
        controller["h"] = p["run"]["step"]
    for comp, values, iface in (("plant", plant, PLANT), ("trajectory", trajectory, TRAJECTORY)):
        known = iface.names("parameter")
        for name in values:
            if name not in known:
                raise ParameterError(f"{comp}.{name}", values[name], f"a parameter of {comp}: one of {', '.join(known)}")
    return {"plant": plant, "controller": controller, "trajectory": trajectory}


# ---------------------------------------------------------------------- one run
def _summary(columns: Mapping[str, np.ndarray], tau_max: float) -> dict[str, Any]:
    m = compute_metrics(columns)
    out: dict[str, Any] = {k: m[k] for k in ("rms_e", "max_e", "rms_contour", "max_contour", "rms_e_settled",
                                            "rms_contour_settled", "final_time", "max_tau", "tv_tau",
                                            "tv_rate_tau", "bounded")}
    out["saturated"] = bool(math.isfinite(out["max_tau"]) and out["max_tau"] >= tau_max * (1 - 1e-9))
    return out


def _run_inprocess(v: Variation, params: Mapping[str, Value], stop_time: float, substeps: int,
                   csv: Path | None) -> tuple[dict[str, np.ndarray], str | None, float | None]:
    from rapm_cosim.sim.closed_loop import SimulationError, run_closed_loop

    values = _component_parameters(v, params, substeps)
    path = objects.trajectory(values["trajectory"])
    ctrl = objects.controller(v.controller.controller, values["controller"])
    plant = objects.plant(values["plant"])
    h = float(values["controller"]["h"])
    try:
        result = run_closed_loop(ctrl, plant, path, stop_time, h, csv_path=csv)
    except SimulationError as exc:
        t = exc.result.time
        return exc.result.as_dict(), str(exc), float(t[-1]) if t.size else 0.0
    return result.as_dict(), None, None


def _run_fmu(base: FmuBase, bundle: Bundle, v: Variation, params: Mapping[str, Value], stop_time: float | None,
             csv: Path | None) -> tuple[dict[str, np.ndarray], str | None, float | None, str | None]:
    from rapm_cosim.master import CosimError, RunOptions, run

    st = worker_state()
    folder = st.folder(bundle)
    overrides: dict[str, Value] = scenario_parameters(v.scenario, _path(params))
    overrides.update({f"controller.{k}": val for k, val in CONTROLLERS[v.controller.controller][1].items()})
    step = params.get("run.step")
    overrides.update({k: val for k, val in params.items() if not k.startswith("run.")})
    if step is not None:
        overrides["controller.h"] = step
    fmus = {}
    law = v.controller.law
    if law in base.controller_fmus:
        fmus["controller"] = str(folder / base.controller_fmus[law])
    options = RunOptions(step_size=None if step is None else float(step), stop_time=stop_time,
                         parameters=overrides, fmus=fmus)
    try:
        result = run(folder / base.system_file, options, csv_path=csv, keep=st.instances())
    except CosimError as exc:
        partial: Any = exc.result
        cols = partial.as_dict() if partial is not None else {}
        return cols, exc.message, exc.time, exc.component
    return result.as_dict(), None, None, None


def execute(base: Base, bundle: Bundle | None, v: Variation, key: str, stop_time: float | None,
            results_dir: str | None = None) -> dict[str, Any]:
    """Run variation ``v``; a record (its parameters, outcome and metrics), never an exception."""
    t_start = _time.perf_counter()
    record: dict[str, Any] = {"key": key, "index": v.index, "controller": v.controller.label,
                              "law": v.controller.law, "scenario": v.scenario, "sample": v.sample}
    csv = None
    if results_dir is not None:
        d = Path(results_dir) / f"run_{v.index:05d}_{key}"
        d.mkdir(parents=True, exist_ok=True)
        csv = d / "results.csv"
    component: str | None = None
    try:
        params = resolved_parameters(v)
        record["params"] = params
        stop = stop_time if stop_time is not None else STOP_TIME
        if isinstance(base, InProcessBase):
            cols, error, when = _run_inprocess(v, params, stop, base.substeps, csv)
            component = "closed loop" if error else None
            if error:
                component = "plant" if error.startswith("plant") else "controller"
        else:
            if bundle is None:
                raise ParameterError("bundle", None, "the FMU bundle of an FMU base")
            cols, error, when, component = _run_fmu(base, bundle, v, params, stop_time, csv)
    except (RapmError, ValueError) as exc:
        record.update(status="failed", error_component=component or "setup", error_time=0.0, error=str(exc))
        record["wall_s"] = _time.perf_counter() - t_start
        return record
    tau_max = float(params.get("controller.tau_max", default_gain_parameters(v.controller.controller)["tau_max"]))
    try:
        metrics = _summary(cols, tau_max) if cols and len(cols.get("time", ())) > 1 else {}
    except KeyError:
        metrics = {}
    record.update(metrics)
    if error is not None:
        record.update(status="failed", error_component=component, error_time=when, error=error)
    else:
        record.update(status="ok", error_component=None, error_time=None, error=None)
    record["wall_s"] = _time.perf_counter() - t_start
    return record
