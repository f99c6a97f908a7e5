"""FMU instances of the master: loading and the per-step calls with their buffers.

:class:`Instance` is the instance of one component of a :class:`~rapm_cosim.master.plan.Plan`,
whatever its FMI version and interface, and the binding to FMI 2.0 co-simulation (fmpy's
``FMU2Slave``); the other bindings subclass it (:mod:`rapm_cosim.master.bindings` chooses).
Value references and ctypes buffers are prepared once, so each step costs one
``fmi2SetXxx``, one ``fmi2DoStep`` and one ``fmi2GetXxx`` per type used. The lifecycle calls
and their failures are :mod:`rapm_cosim.master.calls` and :mod:`rapm_cosim.master.failures`, the FMUs' log messages
:mod:`rapm_cosim.master.log_dispatch`, the instances kept between runs
:mod:`rapm_cosim.master.instance_cache`. The stepping algorithm that uses them is
:mod:`rapm_cosim.master.cosim`.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import logging
import math
import operator
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.master.calls import Call, Step, _exported, _raise_status, _read_grouped
from rapm_cosim.master.extraction import acquire as acquire_extraction
from rapm_cosim.master.extraction import release as release_extraction
from rapm_cosim.master.log_dispatch import _LOG_SINKS, _LOG_SINKS_BY_NAME, _fmi2_callbacks, _register_log_sink
from rapm_cosim.master.plan import ComponentPlan, Link

__all__ = ["FMI2_TERMINATED", "Instance", "converts", "release_folders"]


log = logging.getLogger("rapm_cosim.master")
fmu_log = logging.getLogger("rapm_cosim.master.fmu")

_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
          logging.INFO)
_CTYPE: dict[str, Any] = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int,
          "Enumeration": ctypes.c_int, "String": ctypes.c_char_p}
#: fmi2StatusKind fmi2Terminated (fmi2FunctionTypes.h: DoStepStatus 0, PendingStatus 1,
#: LastSuccessfulTime 2, Terminated 3)
FMI2_TERMINATED = 3
FMI2_LAST_SUCCESSFUL_TIME = 2


def _without_folder(text: str, folder: Path) -> str:
    """``text`` with the extraction folder's path replaced by ``<FMU>``: a temporary path
    means nothing to the user."""
    return text.replace(str(folder), "<FMU>")


class Instance:
    """One FMU instance with the buffers of its per-step calls.

    This class is the instance of every FMI version and interface, and its binding to FMI
    2.0 co-simulation; a binding to another version or interface subclasses it, as fmpy's
    classes share one base, and gives its own fmpy class, ctypes types, function names and
    lifecycle: :class:`rapm_cosim.master.instances1.Instance1` (FMI 1.0 co-simulation),
    :class:`rapm_cosim.master.instances3.Instance3` (FMI 3.0 co-simulation) and the
    model-exchange instances of :mod:`rapm_cosim.master.model_exchange` (FMI 1.0, 2.0, 3.0).
    The stepping loop (:mod:`rapm_cosim.master.stepping`) calls the same methods of each:
    ``instantiate``, ``set_parameters``, ``setup_experiment``, ``enter_initialization``,
    ``exit_initialization``, ``set_inputs``, ``do_step`` (``bind_step``), ``get_outputs``,
    ``close``.
    """

    #: the prefix of the FMI functions it calls
    fmi = "fmi2"
    #: the FMI interface it runs: ``CoSimulation`` or ``ModelExchange``
    kind = "CoSimulation"
    _ctypes = _CTYPE
    #: the binding's own name of each function of the lifecycle (:meth:`step_name`)
    FUNCTIONS: dict[Call, str] = {
        Call.INSTANTIATE: "fmi2Instantiate", Call.SETUP: "fmi2SetupExperiment",
        Call.SET_TYPED: "fmi2SetReal/Integer/Boolean/String", Call.SET: "fmi2SetXxx", Call.GET: "fmi2GetXxx",
        Call.ENTER_INIT: "fmi2EnterInitializationMode", Call.EXIT_INIT: "fmi2ExitInitializationMode",
        Call.DO_STEP: "fmi2DoStep",
    }

    def _init_common(self, plan: ComponentPlan) -> None:
        self.name = plan.name
        self.plan = plan
        self.state = "new"  # new, loaded, instantiated, ok, discard, error, fatal, freed
        self.messages: collections.deque[tuple[int, str, str]] = collections.deque(maxlen=50)
        self.errors_logged = 0  # messages of status error or fatal

    def _load(self, plan: ComponentPlan, fmpy_class: Any) -> None:
        """Extract the FMU (once per FMU and process) and load its binary with ``fmpy_class``
        (fmpy's FMU1Slave, FMU2Model, FMU3Slave, ...) into ``self.fmu``."""
        self._init_common(plan)
        identifier = plan.identifier
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", identifier)
        self.unzip_dir = acquire_extraction(plan.fmu, safe, plan.extract_bytes, plan.where or None)
        self.released = False
        cwd = os.getcwd()
        try:
            self.fmu = fmpy_class(guid=plan.model_description.guid, unzipDirectory=str(self.unzip_dir),
                                  modelIdentifier=identifier, instanceName=plan.name)
        except BaseException as exc:
            # fmpy changes into the binaries folder to load the library and stays there when
            # the load fails: every relative path of the run would then point into it
            os.chdir(cwd)
            release_extraction(self.unzip_dir)
            self.released = True
            raise RuntimeError(f"cannot load the binary of {Path(plan.fmu).name}: "
                               f"{_without_folder(str(exc), self.unzip_dir)}") from exc
        self.env = _register_log_sink(self)

    def __init__(self, plan: ComponentPlan) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )

        self._load(plan, FMU2Slave)
        self._callbacks = _fmi2_callbacks(self.env, fmi2CallbackFunctions, fmi2CallbackAllocateMemoryTYPE,
                                          fmi2CallbackFreeMemoryTYPE, calloc, free)
        self.state = "loaded"
        self._prepare_buffers()

    # ---------------------------------------------------------------- preparation
    def _raw_functions(self) -> tuple[dict[str, Callable[..., int]], dict[str, Callable[..., int]]]:
        """The raw fmi2SetXxx and fmi2GetXxx per type, called as ``f(component, vr, n, buf)``
        and returning the status (the caller raises above warning, :func:`_raise_status`).

        The FMU's own exported functions, not fmpy's wrappers around them: a wrapper adds two
        Python calls and a call-logger check to each of the eight calls of a step. Called with
        ctypes objects only (the component a ``c_void_p``, the count a ``c_size_t``, the
        buffers arrays), so they need no argument conversion: 0.9 against 1.8 us a call
        (timeit, fmi2GetReal of the native plant's 10 outputs).
        """
        name = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "Enumeration": "Integer",
                "String": "String"}
        raw_set = {t: _exported(self.fmu, f"fmi2Set{name[t]}") for t in self._ctypes}
        raw_get = {t: _exported(self.fmu, f"fmi2Get{name[t]}") for t in self._ctypes}
        return raw_set, raw_get

    def _prepare_buffers(self) -> None:
        plan = self.plan
        #: the instance as the per-step calls pass it (set by :meth:`instantiate`; a kept
        #: instance prepared again for its next run keeps its instance)
        self._carg = ctypes.c_void_p(getattr(self.fmu, "component", None))
        raw_set, raw_get = self._raw_functions()
        types = list(self._ctypes)  # the binding's types, one fmiXSet/GetXxx each
        setters: list[Callable[[list[Any]], None]] = []
        for vtype in types:
            links = [ln for ln in plan.inputs if ln.type == vtype]
            if links:
                setters.append(self._make_setter(links, vtype, raw_set[vtype]))
        getters: list[Callable[[list[Any]], None]] = []
        for vtype in types:
            slots = [s for s in plan.slots if s.type == vtype]
            if slots:
                getters.append(self._make_getter([s.index for s in slots], _value_references(slots), vtype,
                                                 raw_get[vtype]))
        # continuous values that depend on an input: read into the row (position index + 1)
        # after the inputs of t_k are set, before the step
        at_inputs = [
            self._make_getter([s.index + 1 for s in plan.slots if s.type == vtype and s.read_at_inputs],
                              _value_references([s for s in plan.slots if s.type == vtype and s.read_at_inputs]),
                              vtype, raw_get[vtype])
            for vtype in types
            if any(s.type == vtype and s.read_at_inputs for s in plan.slots)
        ]
        init_setters = [
            self._make_setter([ln for ln in plan.init_links if ln.type == vtype], vtype,
                              raw_set[vtype])
            for vtype in types
            if any(ln.type == vtype for ln in plan.init_links)
        ]

        def _chain(fns: Sequence[Callable[[list[Any]], None]]) -> Callable[[list[Any]], None]:
            if not fns:
                return lambda values: None
            if len(fns) == 1:
                return fns[0]

            def chained(values: list[Any]) -> None:
                for f in fns:
                    f(values)

            return chained

        #: set every input from the value buffer (one fmi2SetXxx per type)
        self.set_inputs = _chain(setters)
        #: read every recorded variable into the value buffer (one fmi2GetXxx per type)
        self.get_outputs = _chain(getters)
        #: read the continuous feedthrough values into a row (None: the component has none)
        self.get_at_inputs: Callable[[list[Any]], None] | None = _chain(at_inputs) if at_inputs else None
        #: set the parameter connections (initialization mode only)
        self.set_init_links = _chain(init_setters)

    def _make_setter(
        self, links: Sequence[Link], vtype: str, raw: Callable[..., int]
    ) -> Callable[[list[Any]], None]:
        n = len(links)
        vrs = _value_references(links)
        vr = (ctypes.c_uint * len(vrs))(*vrs)
        buf = (self._ctypes[vtype] * n)()
        src = [ln.source for ln in links]
        transformed = converts(links)
        pick: Callable[[list[Any]], Sequence[Any]]
        if any(ln.mapping is not None for ln in links):  # a connection's mapping transformation
            mapped = [(ln.source, ln.mapping) for ln in links]

            def pick_mapped(values: list[Any]) -> list[Any]:
                return [values[i] if m is None else m(values[i]) for i, m in mapped]

            pick = pick_mapped
        elif transformed:
            coeffs = [(ln.source, ln.factor, ln.offset) for ln in links]

            def pick_transformed(values: list[Any]) -> list[float]:
                return [f * values[i] + o for i, f, o in coeffs]

            pick = pick_transformed
        elif n == 1:
            only = src[0]

            def pick_one(values: list[Any]) -> tuple[Any, ...]:
                return (values[only],)

            pick = pick_one
        else:
            pick = operator.itemgetter(*src)

        if vtype == "Boolean":
            inner = pick

            def pick_booleans(values: list[Any]) -> list[int]:
                return [1 if v else 0 for v in inner(values)]

            pick = pick_booleans
        elif vtype == "String":
            inner_s = pick

            def pick_strings(values: list[Any]) -> list[bytes]:
                return [("" if v is None else str(v)).encode("utf-8") for v in inner_s(values)]

            pick = pick_strings

        carg, count = self._carg, ctypes.c_size_t(len(vrs))

        def set_values(values: list[Any]) -> None:
            buf[:] = pick(values)
            status = raw(carg, vr, count, buf)
            if status > 1:
                _raise_status(raw, status)

        return set_values

    def _make_getter(
        self, slots: list[int], vrs: list[int], vtype: str, raw: Callable[..., int]
    ) -> Callable[[list[Any]], None]:
        n = len(slots)  # values (an array's elements each); vrs: one per variable
        vr = (ctypes.c_uint * len(vrs))(*vrs)
        buf = (self._ctypes[vtype] * n)()
        carg, count = self._carg, ctypes.c_size_t(len(vrs))
        first = slots[0]
        if vtype == "String":

            def get_strings(values: list[Any]) -> None:
                status = raw(carg, vr, count, buf)
                if status > 1:
                    _raise_status(raw, status)
                for i, v in zip(slots, buf, strict=True):
                    values[i] = v.decode("utf-8", "replace") if v is not None else ""

            return get_strings
        # buf[:] makes the list in C: 0.9 against 4-5 us for ten values copied from the array
        # itself (timeit)
        if slots == list(range(first, first + n)):
            end = first + n

            def get_values(values: list[Any]) -> None:
                status = raw(carg, vr, count, buf)
                if status > 1:
                    _raise_status(raw, status)
                values[first:end] = buf[:]

        else:

            def get_values(values: list[Any]) -> None:
                status = raw(carg, vr, count, buf)
                if status > 1:
                    _raise_status(raw, status)
                for i, v in zip(slots, buf[:], strict=True):
                    values[i] = v

        return get_values

    # ---------------------------------------------------------------- lifecycle
    def instantiate(self) -> None:
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self._carg.value = self.fmu.component
        self.state = "instantiated"

    def _by_type(self, values: Sequence[tuple[int, str, Any]] | None) -> dict[str, tuple[list[int], list[Any]]]:
        """``values`` (vr, type, value), default the plan's parameters and start values, as
        type -> (value references, values): one set call per type."""
        groups: dict[str, tuple[list[int], list[Any]]] = {}
        for vr, vtype, value in self.plan.parameters if values is None else values:
            vrs, vals = groups.setdefault(vtype, ([], []))
            vrs.append(vr)
            vals.append(value)
        return groups

    def set_parameters(self, values: Sequence[tuple[int, str, Any]] | None = None) -> None:
        """Set the plan's parameters and start values (``values``: those (vr, type, value) instead);
        fmpy's FMU1Slave and FMU2Slave take the same calls."""
        fmu = self.fmu
        for vtype, (vrs, vals) in self._by_type(values).items():
            if vtype == "Real":
                fmu.setReal(vrs, vals)
            elif vtype in ("Integer", "Enumeration"):
                fmu.setInteger(vrs, vals)
            elif vtype == "Boolean":
                fmu.setBoolean(vrs, [1 if v else 0 for v in vals])
            else:
                fmu.setString(vrs, [str(v) for v in vals])

    def read_values(self, refs: Sequence[tuple[int, str]]) -> list[Any]:
        """The FMU's values of the variables ``refs`` (vr, type), in their order (the
        read-back of the values the run set: fmi2GetXxx, one call per type)."""
        fmu = self.fmu
        getters = {"Real": fmu.getReal, "Integer": fmu.getInteger, "Enumeration": fmu.getInteger,
                   "Boolean": fmu.getBoolean, "String": fmu.getString}
        return _read_grouped(refs, getters)

    def setup_experiment(self, t0: float, t_stop: float | None) -> None:
        """``fmi2SetupExperiment`` with the run's tolerance (:attr:`ComponentPlan.tolerance`)."""
        self.fmu.setupExperiment(self.plan.tolerance, t0, t_stop)

    def enter_initialization(self) -> None:
        """``fmi2EnterInitializationMode``."""
        self.fmu.enterInitializationMode()

    def exit_initialization(self) -> None:
        """``fmi2ExitInitializationMode``."""
        self.fmu.exitInitializationMode()

    def reset(self) -> None:
        """Back to the state after instantiation (``fmi2Reset``), for a kept instance's next run."""
        self.fmu.reset()

    def step_name(self, step: Step) -> str:
        """The lifecycle ``step`` as a failure names it: the functions this binding calls
        (:attr:`FUNCTIONS`), then what for (``fmi2SetXxx (initial inputs)``)."""
        names = "/".join(self.FUNCTIONS[c] for c in step.calls)
        return f"{names} ({step.purpose})" if step.purpose else names

    def do_step(self, t: float, h: float) -> None:
        """``fmi2DoStep(t, h)``; replaced by the bound raw call in :meth:`bind_step`."""
        self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)

    def bind_step(self) -> None:
        from fmpy.fmi2 import fmi2Boolean, fmi2Component, fmi2Real

        raw = _exported(self.fmu, "fmi2DoStep", [fmi2Component, fmi2Real, fmi2Real, fmi2Boolean])
        component = self.fmu.component

        def do_step(t: float, h: float) -> None:
            status = raw(component, t, h, 1)
            if status > 1:
                _raise_status(raw, status)

        self.do_step = do_step  # type: ignore[method-assign]

    def on_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.messages.append((status, cat, text))
        if status >= 3:
            self.errors_logged += 1
        level = _LEVEL[status] if 0 <= status < len(_LEVEL) else logging.ERROR
        fmu_log.log(level, "%s [%s]: %s", self.name, cat, text)

    def is_terminate_request(self, function: str, status: str) -> bool:
        """Is the failure ``(function, status)`` of a step a terminate request? (FMI 2.0: a
        discard from fmi2DoStep, :meth:`requests_termination`.)"""
        return function == "fmi2DoStep" and status == "discard" and self.requests_termination()

    def termination_note(self, t: float, reached: float | None) -> str:
        """The terminate request as the FMU made it (for the run's reason)."""
        return (f"fmi2DoStep from t = {t!r} s returned discard with fmi2Terminated = true"
                + (f", fmi2LastSuccessfulTime = {reached!r} s" if reached is not None else ""))

    def requests_termination(self) -> bool:
        """After a discard from fmi2DoStep: does the FMU ask to end the run?

        True when ``fmi2GetBooleanStatus(fmi2Terminated)`` says so and the FMU logged no
        message of status error or fatal during the run. pythonfmu sets fmi2Terminated on
        every discard (``do_step`` returning False), also when the step failed; an FMU whose
        step failed says so in its log, and that is a failure, not a terminate request.
        """
        if self.errors_logged:
            return False
        flag = ctypes.c_int(0)
        try:
            self.fmu.fmi2GetBooleanStatus(self.fmu.component, FMI2_TERMINATED, ctypes.byref(flag))
        except Exception:
            return False  # the FMU does not answer the inquiry: not a terminate request
        return bool(flag.value)

    def last_successful_time(self) -> float | None:
        """After a terminate request: ``fmi2GetRealStatus(fmi2LastSuccessfulTime)``, the time
        the FMU reached (None: the FMU does not answer, or not with a finite number)."""
        value = ctypes.c_double(math.nan)
        try:
            status = self.fmu.fmi2GetRealStatus(self.fmu.component, FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(value))
        except Exception:
            return None
        if status not in (0, 1) or not math.isfinite(value.value):  # fmi2OK, fmi2Warning
            return None
        return float(value.value)

    def failure_text(self) -> str:
        bad = [m for s, _, m in self.messages if s >= 2]
        chosen = bad[-5:] if bad else [m for _, _, m in list(self.messages)[-3:]]
        text = " | ".join(m.strip() for m in chosen if m.strip())
        return text or "(the FMU logged no message)"

    def close(self, release: bool = True) -> None:
        """Terminate and free the instance as far as its state allows (never raises);
        ``release=False`` leaves the release of its extraction folder to the caller
        (:func:`release_folders`, which releases several together)."""
        fmu = self.fmu
        try:
            if self.state in ("ok", "discard"):
                try:
                    fmu.terminate()
                except Exception as exc:
                    log.warning("%s: fmi2Terminate failed: %s", self.name, exc)
            if self.state == "fatal":
                return  # FMI 2.0: no further call, not even fmi2FreeInstance
            if self.state == "instantiated" and "pythonfmu" in str(
                    getattr(self.plan.model_description, "generationTool", "") or "").lower():
                # pythonfmu's fmi2FreeInstance logs the messages its slave queued since
                # fmi2Instantiate through a logger it has already deleted: SIGSEGV or not,
                # as the heap happens to lie (an instance freed before any other call, when
                # a later component fails to load). A call with no variables logs them first.
                with contextlib.suppress(Exception):
                    fmu.getReal([])
            if self.state in ("instantiated", "ok", "discard", "error"):
                fmu.freeInstance()  # also unloads the library
            elif self.state == "loaded":
                fmu.freeLibrary()
        except Exception as exc:
            log.warning("%s: freeing the instance failed: %s", self.name, exc)
        finally:
            _LOG_SINKS.pop(self.env, None)
            if _LOG_SINKS_BY_NAME.get(self.name.encode("utf-8")) is self:
                del _LOG_SINKS_BY_NAME[self.name.encode("utf-8")]
            if self.state != "fatal":
                self.state = "freed"
            if release:
                release_folders([self])


def _value_references(items: Sequence[Any]) -> list[int]:
    """The value references of slots or links, one per variable: an array's elements share
    theirs, given once (its first element), as fmi3Set/GetXxx take them."""
    return [x.value_reference for x in items if x.element <= 0]


def release_folders(instances: Sequence[Instance]) -> None:
    """Release the extraction folders of ``instances`` (each once), in one pass."""
    folders = [inst.unzip_dir for inst in instances if not inst.released]
    for inst in instances:
        inst.released = True
    if folders:
        release_extraction(*folders)


def converts(links: Sequence[Link]) -> bool:
    """Does any of these connections convert its value (``factor * value + offset`` with
    factor not 1 or offset not 0)? Else the values are passed as they are."""
    return any(ln.factor != 1.0 or ln.offset != 0.0 for ln in links)
