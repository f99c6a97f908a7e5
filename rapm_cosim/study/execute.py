"""One run of a variation, in whatever process runs it (the worker side of the engine).

Every run is one :func:`rapm_cosim.execution.execute` of the variation's
:class:`~rapm_cosim.execution.RunSpec` (:func:`run_spec`), on one of two bases:

- :class:`InProcessBase`: the in-process backend (no FMI). The ``plant.*``,
  ``controller.*``, ``trajectory.*`` names are the shipped FMUs' parameters, layered by
  :func:`rapm_cosim.execution.resolve_parameters` (``run.step`` is the step, ``controller.h``).
- :class:`FmuBase`: an ``.ssd``/``.ssp`` and its FMUs carried as bytes (a
  :class:`Bundle`): each worker writes them once into its own cache folder (no shared
  disk) and runs them on the co-simulation backend, keeping its FMU instances between
  runs (:class:`~rapm_cosim.master.instance_cache.InstanceCache`, ``fmi2Reset``).

:func:`execute` never raises for a run that fails: the record says ``status = "failed"``
with the fields of the outcome's error record (``error_component``, ``error_time``,
``error_phase``, ...; ``setup`` for values refused before the run) and its message.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import os
import shutil
import tempfile
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError, RapmError
from rapm_cosim.control.registry import default_gain_parameters
from rapm_cosim.execution import RunSpec
from rapm_cosim.execution import execute as execute_spec
from rapm_cosim.fmu.interface import LAW_INTERFACES
from rapm_cosim.study.spec import Value, Variation

#: the per-run metrics kept in the study table: fields of :class:`~rapm_cosim.sim.metrics.Metrics`
SUMMARY = ("rms_e", "max_e", "rms_contour", "max_contour", "rms_e_settled", "rms_contour_settled",
           "max_tau", "tv_tau", "tv_rate_tau", "final_time")


#: the subpackages whose sources an in-process run's results depend on (every one the
#: in-process backend imports, the master aside): a change to any of them is another base
INPROCESS_SOURCES = ("common", "model", "control", "fmu", "sim", "execution")


@functools.cache
def _inprocess_fingerprint(substeps: int) -> str:
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(f"substeps={substeps}".encode())
    for sub in INPROCESS_SOURCES:
        for p in sorted((root / sub).rglob("*.py")):
            h.update(p.read_bytes())
    return "inprocess:" + h.hexdigest()[:16]


@dataclass(frozen=True)
class InProcessBase:
    """The in-process loop (:func:`rapm_cosim.sim.closed_loop.run_closed_loop`)."""

    substeps: int = 1
    kind: str = "inprocess"

    def fingerprint(self) -> str:
        """A hash of the sources the in-process runs depend on (:data:`INPROCESS_SOURCES`),
        read once per process: every run key of a batch needs it, and the code a process runs
        is the code it imported. Measured: a ``tune-check --reuse`` that read its 4804 runs back
        took 23.8 s wall reading the sources for each key, 4.7 s reading them once."""
        return _inprocess_fingerprint(self.substeps)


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
def _base_values(v: Variation, params: Mapping[str, Value]) -> dict[str, Value]:
    """The value every parameter has before the variation (for relative draws): the in-process
    run's parameters (:func:`~rapm_cosim.execution.resolve_parameters`) on the variation's reference."""
    from rapm_cosim.execution import RunSettings, resolve_parameters
    from rapm_cosim.execution.spec import COMPONENTS

    path = {k: val for k, val in params.items() if k.startswith("trajectory.")}
    resolved = resolve_parameters(RunSpec(v.controller.controller, v.scenario, path,
                                          RunSettings(controller=v.controller.controller), backend="inprocess"))
    base: dict[str, Value] = {f"{c}.{k}": val for c in COMPONENTS for k, val in resolved.component(c).items()}
    base["run.step"] = base["controller.h"]
    return base


def resolved_parameters(v: Variation) -> dict[str, Value]:
    """The variation's parameters with the relative draws applied to their base values."""
    params = dict(v.params)
    if v.relative:
        base = _base_values(v, params)
        for name, factor in v.relative.items():
            if name not in base:
                raise ParameterError(name, factor, "a parameter with a base value for a relative draw")
            params[name] = float(base[name]) * factor
    return params


# ---------------------------------------------------------------------- one run
def run_spec(base: Base, bundle: Bundle | None, v: Variation, params: Mapping[str, Value],
             stop_time: float | None, out: Path | None) -> RunSpec:
    """The :class:`~rapm_cosim.execution.RunSpec` of variation ``v`` with its resolved ``params``
    (``run.step`` is the step, ``controller.h`` of an FMU base too), keeping its rows in
    ``out/results.csv`` (None: none)."""
    from rapm_cosim.execution import RunSettings

    step = params.get("run.step")
    user = {k: val for k, val in params.items() if not k.startswith("run.")}
    name = v.controller.controller
    if isinstance(base, InProcessBase):
        settings = RunSettings(controller=name, stop_time=stop_time, step=None if step is None else float(step),
                               substeps=base.substeps, out=out, files="csv")
        return RunSpec(name, v.scenario, user, settings, backend="inprocess")
    if bundle is None:
        raise ParameterError("bundle", None, "the FMU bundle of an FMU base")
    st = worker_state()
    folder = st.folder(bundle)
    if step is not None:
        user["controller.h"] = step
    law = v.controller.law
    fmus = {"controller": str(folder / base.controller_fmus[law])} if law in base.controller_fmus else {}
    settings = RunSettings(controller=name, stop_time=stop_time, step=None if step is None else float(step),
                           out=out, files="csv", fmus=fmus, instances=st.instances())
    return RunSpec(folder / base.system_file, v.scenario, user, settings, backend="cosim")


def execute(base: Base, bundle: Bundle | None, v: Variation, key: str, stop_time: float | None,
            results_dir: str | None = None) -> dict[str, Any]:
    """Run variation ``v``; a record (its parameters, outcome and metrics), never an exception."""
    t_start = _time.perf_counter()
    record: dict[str, Any] = {"key": key, "index": v.index, "controller": v.controller.label,
                              "law": v.controller.law, "scenario": v.scenario, "sample": v.sample}
    run_dir = None
    if results_dir is not None:
        run_dir = Path(results_dir) / f"run_{v.index:05d}_{key}"
        run_dir.mkdir(parents=True, exist_ok=True)
    try:
        params = resolved_parameters(v)
        record["params"] = params
        outcome = execute_spec(run_spec(base, bundle, v, params, stop_time, run_dir))
    except (RapmError, ValueError) as exc:
        record.update(status="failed", error_component="setup", error_time=0.0, error=str(exc), error_phase="setup")
        record["wall_s"] = _time.perf_counter() - t_start
        return record
    tau_max = float(params.get("controller.tau_max", default_gain_parameters(v.controller.controller)["tau_max"]))
    record.update(outcome.study_row(tau_max))
    record["wall_s"] = _time.perf_counter() - t_start
    return record
