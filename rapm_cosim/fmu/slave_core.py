"""The FMI-library-independent part of the Python FMU slaves: the state machine, the checks,
the FMU state documents and the workarounds of pythonfmu's export library, over one
:mod:`rapm_cosim.fmu.components` class.

Bound to FMI 2.0 by :mod:`rapm_cosim.fmu.slave` (pythonfmu 0.7.0) and to FMI 3.0 by
:mod:`rapm_cosim.fmu.slave3` (pythonfmu3 0.3.4); it imports neither library, so an FMU bundles
it with only the library it runs on. What each library does with the Python side, and what
this code does about it, is in those modules' docstrings (pythonfmu3's export library is a fork
of pythonfmu's and shares the behaviours handled here: an escaping exception over-releases the
slave, statuses, state as an opaque Python object).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import re
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, NoReturn, TypeVar

from rapm_cosim import __version__
from rapm_cosim.common.errors import RapmError
from rapm_cosim.common.python_modules import remove_from_sys_path
from rapm_cosim.fmu.components import Component, step_problem
from rapm_cosim.fmu.interface import Variable
from rapm_cosim.fmu.slave_lifetime import leak_reference, track_instance

#: format tag of the FMU state documents
STATE_FORMAT = "rapm_cosim.fmu_state/1"
#: set to 1 to let an FMU run although the process already runs another rapm_cosim version
ALLOW_MIXED_VERSIONS = "RAPM_COSIM_ALLOW_MIXED_VERSIONS"

INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED = "instantiated", "initialization", "stepping", "terminated"
MODES = (INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED)


def keep_module_globals(module_globals: dict) -> None:
    """Work around pythonfmu's over-release of the slave module's namespace.

    pythonfmu's ``findClass`` (``PySlaveInstance.cpp``, read at commit 6e6f489, the
    sources of 0.6.9+/0.7.0) takes the slave module's ``__dict__`` with
    ``PyModule_GetDict`` (a borrowed reference) and then ``Py_DECREF``s it: every
    ``fmi2Instantiate`` releases one reference too many. It also re-executes the
    slave script in that namespace at every instantiation. A slave module whose
    functions are defined elsewhere holds few references to its namespace, so after
    an instantiation or two the namespace is freed while the module still points at
    it; the next access to the module (``module.__file__``) crashes the process
    (measured: a segmentation fault in the master after the first run).
    Each slave script calls this at top level, so each execution adds back exactly
    the one reference that the instantiation takes away (a reference never released, see
    :func:`~rapm_cosim.fmu.slave_lifetime.leak_reference`).
    """
    leak_reference(module_globals)


class FmiCallRefused(RapmError):
    """An FMI call the instance refuses (out of sequence, or invalid); nothing was changed.

    Raised out of the slave so that pythonfmu reports a non-OK status (fmi2Fatal, the only
    one it can return from Python outside ``fmi2DoStep``)."""


_F = TypeVar("_F", bound=Callable[..., Any])


def _fmi_entry(fn: _F) -> _F:
    """Wrap a method called by pythonfmu's export library so that an exception leaves the
    instance alive.

    When a Python call fails, ``PySlaveInstance::handle_py_exception`` calls
    ``cleanPyObject``, which ``Py_XDECREF``s the slave class, the instance and its log
    queue without forgetting the pointers, and returns fmi2Fatal. One extra reference to
    each, taken here before the exception leaves and never released, balances that
    release for good (the instance is leaked).
    """

    @functools.wraps(fn)
    def wrapper(self: ComponentSlaveCore, *args: Any) -> Any:
        try:
            return fn(self, *args)
        except BaseException as exc:
            if not isinstance(exc, FmiCallRefused):
                self.log(f"{self.modelName}: {fn.__name__}: internal error\n{traceback.format_exc()}",
                         self.STATUS.error)
            for obj in (self, type(self), self.log_queue):
                leak_reference(obj)
            raise

    return wrapper  # type: ignore[return-value]


_CAST = {"Real": float, "Integer": int, "Boolean": bool}
_VERSION_RE = re.compile(r"""^__version__\s*=\s*["']([^"']+)["']""", re.MULTILINE)


def bundled_version(package_dir: Path) -> str | None:
    """``__version__`` written in ``package_dir/__init__.py`` (None if there is none)."""
    try:
        m = _VERSION_RE.search((package_dir / "__init__.py").read_text(encoding="utf-8"))
    except OSError:
        return None
    return m.group(1) if m else None


@functools.lru_cache(maxsize=64)
def _differing_files(bundle: Path, running: Path) -> tuple[str, ...]:
    """Files of the bundled package (``*.py`` and the ``*.npz`` tables) that the running package
    lacks or has with other contents.

    Cached per (bundle, running) pair: an extracted FMU folder is never rewritten (the master
    extracts each FMU content once per process), and the comparison cost 8 ms per
    instantiation, 3 per run, a quarter of the setup of a study run with kept instances
    (``fmi2Reset`` instantiates the slave again; measured with cProfile in benchmarks/bench_studies.py's setting).
    """
    out = []
    for f in sorted(bundle.rglob("*")):
        if not f.is_file() or "__pycache__" in f.parts or f.suffix not in (".py", ".npz"):
            continue
        rel = f.relative_to(bundle)
        other = running / rel
        try:
            same = other.is_file() and (hashlib.sha256(f.read_bytes()).digest()
                                        == hashlib.sha256(other.read_bytes()).digest())
        except OSError:
            same = False
        if not same:
            out.append(rel.as_posix())
    return tuple(out)


def _json_default(obj: Any) -> Any:
    """numpy scalars and arrays (``item()``/``tolist()``), tuples and sets as lists."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "item"):
        return obj.item()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _getter(comp: Component, name: str, cast: Callable[[Any], Any]) -> Callable[[], Any]:
    return lambda: cast(comp.get(name))


def _setter(comp: Component, name: str, cast: Callable[[Any], Any]) -> Callable[[Any], None]:
    return lambda value: comp.set(name, cast(value))


class ComponentSlaveCore:
    """Declares the component's FMI interface and forwards every FMI call to it: the part of a
    slave common to FMI 2.0 (:class:`rapm_cosim.fmu.slave.ComponentSlave`, pythonfmu) and FMI 3.0
    (:class:`rapm_cosim.fmu.slave3.ComponentSlave`, pythonfmu3). A binding subclasses it before
    its library's slave class, calls :meth:`_setup_component` after that class's ``__init__`` and
    adds the library's get/set methods (they call :meth:`_get` and :meth:`_set`)."""

    component_class: ClassVar[type[Component]]
    #: prefix of the FMI function names in messages (``fmi2``, ``fmi3``)
    FMI: ClassVar[str] = "fmi2"
    #: interface type -> the FMI type name in messages (``fmi2SetReal``, ``fmi3SetFloat64``)
    TYPE_NAMES: ClassVar[dict[str, str]] = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean",
                                            "String": "String"}
    #: the library's status enumeration (members ok, warning, discard, error, fatal)
    STATUS: ClassVar[Any]
    # provided by the library's slave class
    modelName: str
    description: str | None
    version: str | None
    default_experiment: Any
    resources: str | None
    log_queue: Any
    vars: Any
    log: Callable[..., None]
    register_variable: Callable[..., None]

    def _variable(self, v: Variable, getter: Callable[[], Any], setter: Callable[[Any], None]) -> Any:
        """The library's variable object for ``v`` (registered by :meth:`_setup_component`)."""
        raise NotImplementedError

    def _experiment(self, start: float, stop: float, step: float) -> Any:
        """The library's default experiment object."""
        raise NotImplementedError

    def _setup_component(self) -> None:
        # pythonfmu put this FMU's resources folder first on sys.path to import the slave script
        # (once per instantiation) and never takes it out: the host's sys.path is left as it was
        # (the slave script's prelude, fmu_src/rapm_cosim_bundle.py, says which rapm_cosim runs).
        # Not in pythonfmu's build, which instantiates the class as "dummyInstance" and takes
        # out its own entry.
        tracked = bool(self.resources) and getattr(self, "instance_name", None) != "dummyInstance"
        if tracked:
            resources = self.resources
            remove_from_sys_path(lambda entry: entry == resources)
        self.mode = INSTANTIATED
        self._built = False  # the component has been built (EnterInitializationMode succeeded)
        self._time: float | None = None  # the FMU's time once stepping: the end of its last step
        comp = self.component = self.component_class()
        iface = comp.interface
        self.modelName = iface.model_name
        self.description = iface.description
        self.version = __version__  # pythonfmu writes it as the modelDescription's `version`
        start, stop, step = iface.default_experiment
        self.default_experiment = self._experiment(start, stop, step)
        #: value reference -> (name, type, causality)
        self._ports: dict[int, tuple[str, str, str]] = {}
        for v in iface.variables:
            cast = _CAST[v.type]
            var = self._variable(v, _getter(comp, v.name, cast), _setter(comp, v.name, cast))
            self.register_variable(var)
            self._ports[var.value_reference] = (v.name, v.type, v.causality)
        # value reference -> name, per type, for the get/set fast path (below)
        self._names = {t: {vr: p[0] for vr, p in self._ports.items() if p[1] == t} for t in _CAST}
        self._inputs = {t: {vr: p[0] for vr, p in self._ports.items() if p[1] == t and p[2] == "input"}
                        for t in _CAST}
        self._check_bundled_package()
        if tracked:  # an instance refused above was never live
            track_instance(self, str(self.resources))

    # ---------------------------------------------------------------- version check
    def _check_bundled_package(self) -> None:
        """Refuse to run another rapm_cosim version than the one this FMU bundles."""
        if not self.resources:
            return
        bundle = Path(self.resources) / "rapm_cosim"
        mine = bundled_version(bundle)
        if mine is None:  # not run from an FMU (pythonfmu's build instantiates the class)
            return
        running = Path(__file__).resolve().parents[1]  # rapm_cosim/, this file is rapm_cosim/fmu/slave.py
        if running == bundle.resolve():
            return
        if mine != __version__:
            msg = (f"{self.modelName}: this FMU bundles rapm_cosim {mine} ({bundle}) but the process already runs "
                   f"rapm_cosim {__version__} ({running}), imported first by the host or by another FMU: "
                   "pythonfmu runs every Python FMU of a process in one interpreter with one sys.modules, so "
                   f"this FMU would run {__version__}'s code. Run FMUs built from different rapm_cosim versions "
                   f"in separate processes, or rebuild them from one version (set {ALLOW_MIXED_VERSIONS}=1 to "
                   "run anyway)")
            if os.environ.get(ALLOW_MIXED_VERSIONS) != "1":
                raise FmiCallRefused(msg)
            self.log(msg + f"; running anyway ({ALLOW_MIXED_VERSIONS}=1)", self.STATUS.warning)
            return
        differing = _differing_files(bundle, running)
        if differing:
            shown = ", ".join(differing[:5]) + (", ..." if len(differing) > 5 else "")
            self.log(f"{self.modelName}: this FMU bundles rapm_cosim {mine} ({bundle}) but runs the copy already "
                     f"imported in this process ({running}), whose files differ: {shown}", self.STATUS.warning)

    # ---------------------------------------------------------------- state machine
    def _refuse(self, message: str) -> NoReturn:
        text = f"{self.modelName}: {message}"
        self.log(text, self.STATUS.error)
        raise FmiCallRefused(text)

    def _require(self, call: str, *modes: str) -> None:
        if self.mode not in modes:
            self._refuse(f"{call} called in {self.mode} mode (allowed in: {', '.join(modes)}); refused")

    @_fmi_entry
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._require(f"{self.FMI}SetupExperiment", INSTANTIATED)
        if not math.isfinite(start_time):
            self._refuse(f"{self.FMI}SetupExperiment: start time {start_time!r} is not finite; refused")
        self.component.start_time = float(start_time)

    @_fmi_entry
    def enter_initialization_mode(self) -> None:
        self._require(f"{self.FMI}EnterInitializationMode", INSTANTIATED)
        self._run(f"{self.FMI}EnterInitializationMode", self.component.enter_initialization_mode,
                  self.component.start_time)
        self.mode = INITIALIZATION
        self._built = True

    @_fmi_entry
    def exit_initialization_mode(self) -> None:
        self._require(f"{self.FMI}ExitInitializationMode", INITIALIZATION)
        self._run(f"{self.FMI}ExitInitializationMode", self.component.exit_initialization_mode)
        self.mode = STEPPING
        self._time = self.component.start_time

    def _run(self, call: str, fn: Callable[..., Any], *args: Any) -> None:
        try:
            fn(*args)
        except Exception as exc:
            self._refuse(f"{call}: {exc}")

    @_fmi_entry
    def terminate(self) -> None:
        if self.mode != STEPPING:
            self.log(f"{self.modelName}: {self.FMI}Terminate called in {self.mode} mode (expected after the "
                     "initialization); accepted", self.STATUS.warning)
        self.mode = TERMINATED

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.mode != STEPPING:
            self.log(f"{self.modelName}: {self.FMI}DoStep at t = {current_time!r} s called in {self.mode} mode (allowed "
                     f"after {self.FMI}ExitInitializationMode, before {self.FMI}Terminate); refused", self.STATUS.error)
            return False
        problem = step_problem(current_time, step_size, self._time)
        if problem is not None:
            # fmi2Error is unreachable from Python: discard (the instance stays usable, nothing
            # changed) with the reason logged at status error
            self.log(f"{self.modelName}: {self.FMI}DoStep(currentCommunicationPoint={current_time!r}, "
                     f"communicationStepSize={step_size!r}): {problem}; refused", self.STATUS.error)
            return False
        try:
            self.component.step(current_time, step_size)
        except RapmError as exc:
            self.log(f"{self.modelName} at t = {current_time!r} s: {exc}", self.STATUS.error)
            return False
        except Exception:
            self.log(f"{self.modelName} at t = {current_time!r} s: internal error\n{traceback.format_exc()}",
                     self.STATUS.error)
            return False
        self._time = current_time + step_size
        return True

    # ---------------------------------------------------------------- variables
    def _check_refs(self, call: str, vtype: str, vrs: list[int]) -> None:
        for vr in vrs:
            port = self._ports.get(vr)
            if port is None:
                self._refuse(f"{call}: no variable has value reference {vr}; refused")
            if port[1] != vtype:
                names = self.TYPE_NAMES
                self._refuse(f"{call}: {port[0]} (value reference {vr}) is a {names.get(port[1], port[1])}, not a "
                             f"{names.get(vtype, vtype)}; refused")

    def _set(self, vtype: str, vrs: list[int], values: list[Any]) -> None:
        if self.mode == STEPPING:
            # fast path, the one taken every communication step: inputs only, no other check
            # needed. Measured with benchmarks/bench_cosim.py, without and with the fast
            # paths, one after the other: the plant's set + doStep + get 65.0 -> 53.0 us, the
            # trajectory's 15.0 -> 11.4 us per step. Anything else goes through the checks below
            # (a KeyError for a reference that is not an input, instead of all(vr in inputs ...):
            # 0.87 against 1.55 us for ten references, timeit)
            inputs = self._inputs[vtype]
            try:
                targets = [inputs[vr] for vr in vrs]
            except KeyError:
                pass
            else:
                comp, cast = self.component, _CAST[vtype]
                for target, value in zip(targets, values):
                    comp.set(target, cast(value))
                return
        call = f"{self.FMI}Set{self.TYPE_NAMES[vtype]}"
        vrs, values = list(vrs), list(values)
        self._check_refs(call, vtype, vrs)
        for vr in vrs:
            name, _, causality = self._ports[vr]
            if causality not in ("input", "parameter"):  # an output (or FMI 3.0's independent time)
                self._refuse(f"{call}: {name} is an {causality}, it cannot be set; refused")
            if self.mode == TERMINATED:
                self._refuse(f"{call}: {name} set after {self.FMI}Terminate; refused")
            if causality == "parameter" and self.mode not in (INSTANTIATED, INITIALIZATION):
                self._refuse(f"{call}: {name} is a fixed parameter, it cannot change after the initialization "
                             f"(mode {self.mode}); refused, the value stays {self.component.values[name]!r}")
        for vr, value in zip(vrs, values):
            self.vars[vr].setter(value)

    def _get(self, vtype: str, vrs: list[int]) -> list[Any]:
        if self.mode == STEPPING:  # fast path (see _set)
            names, values, cast = self._names[vtype], self.component.values, _CAST[vtype]
            try:
                return [cast(values[names[vr]]) for vr in vrs]
            except KeyError:
                pass
        vrs = list(vrs)
        self._check_refs(f"{self.FMI}Get{self.TYPE_NAMES[vtype]}", vtype, vrs)
        cast = _CAST[vtype]
        return [cast(self.vars[vr].getter()) for vr in vrs]

    # the FMI calls whose method names pythonfmu and pythonfmu3 share (the bindings in
    # slave.py and slave3.py add the ones named after their Real and Integer types)
    @_fmi_entry
    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._set("Boolean", vrs, values)

    @_fmi_entry
    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return self._get("Boolean", vrs)

    @_fmi_entry
    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._check_refs(f"{self.FMI}SetString", "String", list(vrs))

    @_fmi_entry
    def get_string(self, vrs: list[int]) -> list[str]:
        self._check_refs(f"{self.FMI}GetString", "String", list(vrs))
        return []

    # ---------------------------------------------------------------- FMU state
    @_fmi_entry
    def _get_fmu_state(self) -> bytes:
        comp = self.component
        if not self._built:  # nothing built yet: the variables are the whole state
            payload = {"values": dict(comp.values), "start_time": comp.start_time, "internal": None}
        else:
            payload = comp.get_state()
        doc = {"format": STATE_FORMAT, "model": self.modelName, "version": __version__, "mode": self.mode,
               "built": self._built, "time": self._time, "component": payload}
        return json.dumps(doc, default=_json_default, allow_nan=True, separators=(",", ":")).encode("utf-8")

    @_fmi_entry
    def _set_fmu_state(self, state: Any) -> None:
        try:
            doc = json.loads(bytes(state).decode("utf-8"))
            ok = isinstance(doc, dict) and doc.get("format") == STATE_FORMAT and doc.get("mode") in MODES
        except (TypeError, ValueError):
            ok = False
        if not ok:
            self._refuse(f"{self.FMI}SetFMUstate: not an FMU state of this FMU (or a corrupt one); refused")
        if doc["model"] != self.modelName:
            self._refuse(f"{self.FMI}SetFMUstate: a state of {doc['model']}, not of {self.modelName}; refused")
        comp, payload = self.component, doc["component"]
        if doc["built"]:
            self._run(f"{self.FMI}SetFMUstate", comp.set_state, payload)
        else:
            comp.values = dict(payload["values"])
            comp.start_time = payload["start_time"]
            comp._dirty = True
        self._built = bool(doc["built"])
        time = doc.get("time")
        self._time = float(time) if isinstance(time, (int, float)) else None
        comp._init_mode = doc["mode"] == INITIALIZATION
        self.mode = doc["mode"]

    @staticmethod
    def _fmu_state_to_bytes(state: Any) -> bytes:
        # called on the class, so it must never raise (see the module docstring)
        if isinstance(state, (bytes, bytearray)):
            return bytes(state)
        try:
            return json.dumps(state, default=_json_default).encode("utf-8")
        except Exception:
            return b"{}"

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> bytes:
        # checked by _set_fmu_state, which can refuse without harm
        return bytes(data)
