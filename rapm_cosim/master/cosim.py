"""A fixed-step FMI 2.0 co-simulation master on fmpy's ``FMU2Slave``.

:func:`run` instantiates every component of a system description, sets the parameters
(the system's bindings, then the per-run overrides) after instantiation, calls
``setupExperiment`` and ``enterInitializationMode``, propagates the initial outputs along
the connections in initialization mode (in the step order, repeated until nothing
changes), calls ``exitInitializationMode``, and then steps all components from the
communication points t_k = t0 + k h (k an integer step counter) up to t_N = stop time.

Algorithms (``RunOptions.algorithm``):

* **Gauss-Seidel** (default): components step one after the other in the order derived
  from the connections and the FMUs' declared output dependencies
  (:func:`rapm_cosim.master.dependencies.gauss_seidel_order`); each one, in turn, gets its inputs
  from the current values of its sources, steps [t_k, t_k + h] and has its outputs read.
  With a sampled feedthrough controller C, a plant P whose outputs are its state and a
  reference T, the order is C, T, P: at t_k, C reads the state and the reference valued at
  t_k, and P integrates [t_k, t_k+1] with the torques C computed from them.
* **Jacobi**: every component gets its inputs from the outputs valued at t_k, then all
  step, then all outputs are read (what libcosim's fixed-step algorithm does): a consumer
  of a feedthrough output sees it one step late.

Each step of the loop is four named calls per component (``set_inputs``, ``do_step``,
``get_outputs``) and one ``record`` per communication point. Value references and ctypes
buffers are prepared once; each component costs one ``fmi2SetReal``, one ``fmi2DoStep``
and one ``fmi2GetReal`` per step (plus one per other type used).

Results: row k of the CSV (and of :class:`~rapm_cosim.master.results.CosimResult`) holds
t_k and the values valid at t_k. An output that depends on no input (a state) is recorded
as read before its component steps at t_k. In Gauss-Seidel, a feedthrough output (one
that depends on an input) is recorded as read after its component stepped at t_k (the
value held over [t_k, t_k+1)); those do not exist yet at t_N, so the final row leaves them
empty (NaN in the arrays). In Jacobi every value of row k is the one read before the
components step at t_k, and the final row is complete. Extra recorded variables follow
their component: after the step if any of its outputs feeds through, before otherwise.

Failure: an FMI call returning discard, error or fatal, or an exception in fmpy, stops
the run; the CSV keeps every row up to t_{k-1} (the rows before the failing step at t_k)
and is closed, every instance that can be is terminated and freed (an instance that
returned fatal is not called again, as FMI 2.0 requires), and a
:class:`~rapm_cosim.master.errors.CosimError` names the component, t_k and the FMU's log
messages (the FMUs are instantiated with logging on; their messages also go to the
``rapm_cosim.master.fmu`` logger).

Python FMUs (pythonfmu) insert their ``resources`` directory into ``sys.path`` and import
their slave module into ``sys.modules``; after a run the master removes the entries that
point into its temporary directory, so that the next run imports its FMUs afresh.
"""

from __future__ import annotations

import collections
import ctypes
import itertools
import logging
import operator
import re
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.common.python_modules import forget_fmu_modules
from rapm_cosim.master.errors import CosimError
from rapm_cosim.master.extraction import acquire as acquire_extraction
from rapm_cosim.master.extraction import release as release_extraction
from rapm_cosim.master.plan import Algorithm, ComponentPlan, Link, Plan, RunOptions, make_plan
from rapm_cosim.master.results import CosimResult, ResultRecorder
from rapm_cosim.master.ssp import SystemDescription, read_system

__all__ = ["InstanceCache", "check_system", "run"]

log = logging.getLogger("rapm_cosim.master")
fmu_log = logging.getLogger("rapm_cosim.master.fmu")

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
          logging.INFO)
_CTYPE: dict[str, Any] = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int,
          "Enumeration": ctypes.c_int, "String": ctypes.c_char_p}
#: the FMI 2.0 types the master connects, records and sets (one fmi2Set/GetXxx each)
_TYPES = ("Real", "Integer", "Boolean", "Enumeration", "String")
#: fmi2StatusKind fmi2Terminated (fmi2FunctionTypes.h: DoStepStatus 0, PendingStatus 1,
#: LastSuccessfulTime 2, Terminated 3)
FMI2_TERMINATED = 3

ProgressCallback = Callable[[float, float], None]


class _Failure(Exception):
    """Internal: an FMI call of one instance failed (carries what CosimError needs)."""

    def __init__(
        self, instance: _Instance, function: str, status: str, detail: str,
        time: float | None = None,
    ) -> None:
        super().__init__(function)
        self.instance = instance
        self.function = function
        self.status = status
        self.detail = detail
        self.time = time  # None: during initialization (reported as the start time)


class _Instance:
    """One FMU instance with the buffers of its per-step calls."""

    def __init__(self, plan: ComponentPlan, work_dir: Path) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )
        from fmpy.logging import addLoggerProxy

        self.name = plan.name
        self.plan = plan
        self.state = "new"  # new, loaded, instantiated, ok, discard, error, fatal, freed
        self.messages: collections.deque[tuple[int, str, str]] = collections.deque(maxlen=50)
        self.errors_logged = 0  # messages of status error or fatal
        md = plan.model_description
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", md.coSimulation.modelIdentifier)
        self.unzip_dir = acquire_extraction(plan.fmu, safe)  # once per FMU and process
        self.released = False
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=str(self.unzip_dir),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=plan.name,
        )
        self.env = _register_log_sink(self)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _log_dispatcher()
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        callbacks.componentEnvironment = self.env
        # fmpy's native proxy formats printf-style messages, then calls the one Python
        # logger registered last (a process-wide variable): ours, which dispatches on
        # componentEnvironment and passes foreign messages on to fmpy's printLogMessage.
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks
        self.state = "loaded"
        self._prepare_buffers()

    # ---------------------------------------------------------------- preparation
    def _prepare_buffers(self) -> None:
        fmu = self.fmu
        plan = self.plan
        raw_set = {"Real": fmu.fmi2SetReal, "Integer": fmu.fmi2SetInteger,
                   "Boolean": fmu.fmi2SetBoolean, "Enumeration": fmu.fmi2SetInteger,
                   "String": fmu.fmi2SetString}
        raw_get = {"Real": fmu.fmi2GetReal, "Integer": fmu.fmi2GetInteger,
                   "Boolean": fmu.fmi2GetBoolean, "Enumeration": fmu.fmi2GetInteger,
                   "String": fmu.fmi2GetString}
        setters: list[Callable[[list[Any]], None]] = []
        for vtype in _TYPES:
            links = [ln for ln in plan.inputs if ln.type == vtype]
            if links:
                setters.append(self._make_setter(links, vtype, raw_set[vtype]))
        getters: list[Callable[[list[Any]], None]] = []
        for vtype in _TYPES:
            slots = [s for s in plan.slots if s.type == vtype]
            if slots:
                getters.append(self._make_getter([s.index for s in slots],
                                                 [s.value_reference for s in slots], vtype,
                                                 raw_get[vtype]))
        init_setters = [
            self._make_setter([ln for ln in plan.init_links if ln.type == vtype], vtype,
                              raw_set[vtype])
            for vtype in _TYPES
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
        #: set the parameter connections (initialization mode only)
        self.set_init_links = _chain(init_setters)

    def _make_setter(
        self, links: Sequence[Link], vtype: str, raw: Callable[..., int]
    ) -> Callable[[list[Any]], None]:
        n = len(links)
        vr = (ctypes.c_uint * n)(*[ln.value_reference for ln in links])
        buf = (_CTYPE[vtype] * n)()
        src = [ln.source for ln in links]
        fmu = self.fmu
        transformed = any(ln.factor != 1.0 or ln.offset != 0.0 for ln in links)
        pick: Callable[[list[Any]], Sequence[Any]]
        if transformed:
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

        def set_values(values: list[Any]) -> None:
            buf[:] = pick(values)
            raw(fmu.component, vr, n, buf)

        return set_values

    def _make_getter(
        self, slots: list[int], vrs: list[int], vtype: str, raw: Callable[..., int]
    ) -> Callable[[list[Any]], None]:
        n = len(slots)
        vr = (ctypes.c_uint * n)(*vrs)
        buf = (_CTYPE[vtype] * n)()
        fmu = self.fmu
        first = slots[0]
        if vtype == "String":

            def get_strings(values: list[Any]) -> None:
                raw(fmu.component, vr, n, buf)
                for i, v in zip(slots, buf, strict=True):
                    values[i] = v.decode("utf-8", "replace") if v is not None else ""

            return get_strings
        if slots == list(range(first, first + n)):
            end = first + n

            def get_values(values: list[Any]) -> None:
                raw(fmu.component, vr, n, buf)
                values[first:end] = buf

        else:

            def get_values(values: list[Any]) -> None:
                raw(fmu.component, vr, n, buf)
                for i, v in zip(slots, buf, strict=True):
                    values[i] = v

        return get_values

    # ---------------------------------------------------------------- lifecycle
    def instantiate(self) -> None:
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.state = "instantiated"

    def set_parameters(self) -> None:
        fmu = self.fmu
        groups: dict[str, tuple[list[int], list[Any]]] = {}
        for vr, vtype, value in self.plan.parameters:
            vrs, vals = groups.setdefault(vtype, ([], []))
            vrs.append(vr)
            vals.append(value)
        for vtype, (vrs, vals) in groups.items():
            if vtype == "Real":
                fmu.setReal(vrs, vals)
            elif vtype in ("Integer", "Enumeration"):
                fmu.setInteger(vrs, vals)
            elif vtype == "Boolean":
                fmu.setBoolean(vrs, [1 if v else 0 for v in vals])
            else:
                fmu.setString(vrs, [str(v) for v in vals])

    def do_step(self, t: float, h: float) -> None:
        """``fmi2DoStep(t, h)``; replaced by the bound raw call in :meth:`bind_step`."""
        self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)

    def bind_step(self) -> None:
        raw = self.fmu.fmi2DoStep
        component = self.fmu.component

        def do_step(t: float, h: float) -> None:
            raw(component, t, h, 1)

        self.do_step = do_step  # type: ignore[method-assign]

    def on_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.messages.append((status, cat, text))
        if status >= 3:
            self.errors_logged += 1
        level = _LEVEL[status] if 0 <= status < len(_LEVEL) else logging.ERROR
        fmu_log.log(level, "%s [%s]: %s", self.name, cat, text)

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

    def failure_text(self) -> str:
        bad = [m for s, _, m in self.messages if s >= 2]
        chosen = bad[-5:] if bad else [m for _, _, m in list(self.messages)[-3:]]
        text = " | ".join(m.strip() for m in chosen if m.strip())
        return text or "(the FMU logged no message)"

    def close(self) -> None:
        """Terminate and free the instance as far as its state allows (never raises)."""
        fmu = self.fmu
        try:
            if self.state in ("ok", "discard"):
                try:
                    fmu.terminate()
                except Exception as exc:
                    log.warning("%s: fmi2Terminate failed: %s", self.name, exc)
            if self.state == "fatal":
                return  # FMI 2.0: no further call, not even fmi2FreeInstance
            if self.state in ("instantiated", "ok", "discard", "error"):
                fmu.freeInstance()  # also unloads the library
            elif self.state == "loaded":
                fmu.freeLibrary()
        except Exception as exc:
            log.warning("%s: freeing the instance failed: %s", self.name, exc)
        finally:
            _LOG_SINKS.pop(self.env, None)
            if self.state != "fatal":
                self.state = "freed"
            if not self.released:
                self.released = True
                release_extraction(self.unzip_dir)


_LOG_SINKS: dict[int, _Instance] = {}
_ENV_IDS = itertools.count(1)
_DISPATCHER: Any = None


def _register_log_sink(inst: _Instance) -> int:
    env = next(_ENV_IDS)
    _LOG_SINKS[env] = inst
    return env


def _dispatch_log(env: int | None, instance: bytes, status: int, category: bytes,
                  message: bytes) -> None:
    try:
        sink = _LOG_SINKS.get(env or 0)
        if sink is None:
            from fmpy.fmi1 import printLogMessage

            printLogMessage(env, instance, status, category, message)
        else:
            sink.on_log(status, category, message)
    except Exception:
        pass


def _log_dispatcher() -> Any:
    """The one ctypes logger callback of the master (kept alive for the process)."""
    global _DISPATCHER
    if _DISPATCHER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _DISPATCHER = fmi2CallbackLoggerTYPE(_dispatch_log)
    return _DISPATCHER


def _status_of(exc: BaseException) -> tuple[str, str]:
    """(function, status) of an exception raised by an fmpy call."""
    from fmpy.fmi1 import FMICallException

    if isinstance(exc, FMICallException):
        status = _STATUS[exc.status] if 0 <= exc.status < len(_STATUS) else "illegal status"
        return exc.function, status
    return "fmpy call", "exception"


def _call(inst: _Instance, function: str, fn: Callable[..., Any], *args: Any) -> Any:
    """Run one lifecycle call, turning a failure into :class:`_Failure`."""
    try:
        return fn(*args)
    except Exception as exc:
        name, status = _status_of(exc)
        if name == "fmpy call":
            name = function
        raise _Failure(inst, name, status, str(exc)) from exc


class InstanceCache:
    """FMU instances kept between runs of one process (opt-in, ``run(..., keep=cache)``).

    An instance is keyed by its component name, FMU file and GUID. After a run that
    completed, :func:`run` terminates it and puts it back; the next run with the same key
    takes it with ``fmi2Reset`` (back to the instantiated state, start values restored)
    instead of extracting, loading and instantiating the FMU again. A run that failed frees
    its instances as usual. :meth:`close` frees every kept instance.
    """

    def __init__(self) -> None:
        self.work_dir = Path(tempfile.mkdtemp(prefix="rapm_cosim_keep_"))
        self._kept: dict[tuple[str, str, str], _Instance] = {}
        self.loads = 0
        self.resets = 0

    def take(self, plan: ComponentPlan) -> _Instance:
        key = (plan.name, str(plan.fmu), str(plan.model_description.guid))
        inst = self._kept.pop(key, None)
        if inst is None:
            self.loads += 1
            return _Instance(plan, self.work_dir)
        try:
            inst.fmu.reset()
        except Exception:
            inst.state = "error"
            inst.close()
            self.loads += 1
            return _Instance(plan, self.work_dir)
        self.resets += 1
        inst.plan = plan
        inst.messages.clear()
        inst.state = "instantiated"
        _LOG_SINKS[inst.env] = inst
        inst.__dict__.pop("do_step", None)
        inst._prepare_buffers()
        return inst

    def put(self, inst: _Instance) -> None:
        try:
            inst.fmu.terminate()
        except Exception:
            inst.close()
            return
        key = (inst.plan.name, str(inst.plan.fmu), str(inst.plan.model_description.guid))
        old = self._kept.pop(key, None)
        if old is not None:
            old.close()
        self._kept[key] = inst

    def close(self) -> None:
        for inst in self._kept.values():
            inst.state = "instantiated"  # terminated: free without a second fmi2Terminate
            inst.close()
        self._kept.clear()
        forget_fmu_modules(self.work_dir)
        shutil.rmtree(self.work_dir, ignore_errors=True)


# ------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------


def check_system(
    system: SystemDescription | str | Path, options: RunOptions | None = None
) -> Plan:
    """Validate a system against its FMUs without running it.

    Raises :class:`~rapm_cosim.master.errors.SystemValidationError` listing every problem;
    warnings are issued as :class:`~rapm_cosim.master.errors.CosimWarning`.
    """
    if not isinstance(system, SystemDescription):
        system = read_system(system)
    options = options or RunOptions()
    with tempfile.TemporaryDirectory(prefix="rapm_cosim_check_") as tmp:
        return make_plan(system, options, Path(tmp))


def run(
    system: SystemDescription | str | Path,
    options: RunOptions | None = None,
    *,
    csv_path: str | Path | None = None,
    progress: ProgressCallback | None = None,
    keep: InstanceCache | None = None,
    keep_rows: bool = True,
    on_block: Callable[[Any], None] | None = None,
) -> CosimResult:
    """Run a co-simulation of ``system`` (a description or a ``.ssd``/``.ssp`` path).

    Parameters:
        system: the system.
        options: step size, stop time, algorithm (Gauss-Seidel by default, or Jacobi),
            parameter overrides, FMU overrides, extra recorded variables...
        csv_path: where to stream the results (None: keep them in memory only).
        progress: called as ``progress(t, stop_time)`` every ``options.report_every`` steps.
        keep: optional :class:`InstanceCache`: instances are taken from it (``fmi2Reset``) and
            put back after a run that completed, instead of being loaded and freed every run.
        keep_rows: False: do not keep the rows in memory (only the CSV and ``on_block`` get
            them; the result holds the last row), so memory does not grow with the run.
        on_block: called with each block of rows (numpy array, columns ``time``, ...) as it
            is written.

    Returns:
        The :class:`CosimResult` (time series as numpy arrays, the CSV path).

    Raises:
        SystemValidationError: before running, listing every problem found.
        CosimError: an FMU failed; the CSV holds the rows before the failing step.
    """
    if not isinstance(system, SystemDescription):
        system = read_system(system)
    options = options or RunOptions()
    path = None if csv_path is None else Path(csv_path)
    with tempfile.TemporaryDirectory(prefix="rapm_cosim_") as tmp:
        work = Path(tmp)
        plan = make_plan(system, options, work)
        try:
            return _execute(plan, options, work, path, progress, keep, keep_rows, on_block)
        finally:
            # ``work`` only holds the FMUs taken out of an .ssp: their extractions (and the
            # Python modules loaded from them) are in master.extraction's folders, released
            # with the instances. (Forgetting the modules under ``work`` here cost 14 ms per
            # run for nothing: cProfile of benchmarks/bench_studies.py's FMU runs.)
            shutil.rmtree(work, ignore_errors=True)


def _execute(
    plan: Plan,
    options: RunOptions,
    work: Path,
    csv_path: Path | None,
    progress: ProgressCallback | None,
    keep: InstanceCache | None = None,
    keep_rows: bool = True,
    on_block: Callable[[Any], None] | None = None,
) -> CosimResult:
    by_name: dict[str, _Instance] = {}
    completed = False
    recorder = ResultRecorder(plan.columns, plan.n_steps + 1, csv_path,
                              types=[s.type for s in plan.slots], keep=keep_rows, on_block=on_block)
    t0, h, t_stop = plan.start_time, plan.step_size, plan.stop_time
    current = t0
    try:
        try:
            for cp in plan.components:
                by_name[cp.name] = keep.take(cp) if keep is not None else _Instance(cp, work)
        except Exception as exc:
            raise CosimError(cp.name, t0, "loading the FMU", "exception", str(exc)) from exc
        instances = [by_name[n] for n in (c.name for c in plan.components)]
        order = [by_name[n] for n in plan.order]
        values: list[Any] = ["" if s.type == "String" else 0.0 for s in plan.slots]
        reason: str | None = None
        try:
            _initialize(instances, order, values, t0, t_stop)
            current, reason = _loop(plan, order, values, recorder, options, progress)
        except _Failure as f:
            if f.instance.state in ("instantiated", "ok"):
                f.instance.state = {"fatal": "fatal", "discard": "discard"}.get(f.status, "error")
            recorder.close()
            message = f.instance.failure_text()
            if f.status == "exception" and f.detail:
                message = f"{f.detail} | {message}"
            when = t0 if f.time is None else f.time
            err = CosimError(f.instance.name, when, f.function, f.status, message)
            err.result = recorder.result(
                algorithm=plan.algorithm.value, step_order=tuple(plan.order), step_size=h
            )
            raise err from f
        recorder.close()
        log.debug("run of %r finished at t = %r", plan.system.name, current)
        completed = True
        return recorder.result(
            algorithm=plan.algorithm.value,
            step_order=tuple(plan.order),
            step_size=h,
            warnings=tuple(plan.warnings),
            terminated=reason is not None,
            end_time=current,
            reason=reason,
        )
    finally:
        recorder.close()
        for inst in reversed(list(by_name.values())):
            if keep is not None and completed:
                keep.put(inst)
            else:
                inst.close()


def _initialize(
    instances: list[_Instance], order: list[_Instance], values: list[Any], t0: float,
    t_stop: float,
) -> None:
    """FMI 2.0 initialization: parameters, setupExperiment, initial exchange."""
    for inst in instances:
        if inst.state != "instantiated":  # a kept instance was reset (InstanceCache)
            _call(inst, "fmi2Instantiate", inst.instantiate)
    for inst in instances:
        _call(inst, "fmi2SetReal/Integer/Boolean/String (parameters)", inst.set_parameters)
    for inst in instances:
        _call(inst, "fmi2SetupExperiment", inst.fmu.setupExperiment, None, t0, t_stop)
        inst.state = "ok"
    for inst in instances:
        _call(inst, "fmi2EnterInitializationMode", inst.fmu.enterInitializationMode)
    for inst in instances:
        _call(inst, "fmi2GetXxx (initial outputs)", inst.get_outputs, values)
    # Propagate the initial outputs along the connections, in the step order, until they
    # settle (an acyclic system settles within len(order) passes).
    for _ in range(len(order) + 1):
        before = list(values)
        for inst in order:
            _call(inst, "fmi2SetXxx (initial inputs)", inst.set_inputs, values)
            _call(inst, "fmi2SetXxx (parameter connections)", inst.set_init_links, values)
            _call(inst, "fmi2GetXxx (initial outputs)", inst.get_outputs, values)
        if values == before:
            break
    for inst in instances:
        _call(inst, "fmi2ExitInitializationMode", inst.fmu.exitInitializationMode)
    for inst in instances:
        _call(inst, "fmi2GetXxx (outputs after initialization)", inst.get_outputs, values)
        inst.bind_step()


def _loop(
    plan: Plan,
    order: list[_Instance],
    values: list[Any],
    recorder: ResultRecorder,
    options: RunOptions,
    progress: ProgressCallback | None,
) -> tuple[float, str | None]:
    """The stepping loop; returns the final time and, if an FMU asked to terminate, why.
    Raises :class:`_Failure`."""
    t0, h, n_steps, t_stop = plan.start_time, plan.step_size, plan.n_steps, plan.stop_time
    every = options.report_every
    gauss_seidel = plan.algorithm is Algorithm.GAUSS_SEIDEL
    # row positions (value index + 1) recorded after the step (Gauss-Seidel only)
    after = [s.index for s in plan.slots if s.feedthrough] if gauss_seidel else []
    record = recorder.add
    steppers = [(inst, inst.set_inputs, inst.do_step, inst.get_outputs) for inst in order]
    inst: _Instance | None = None
    t = t0
    row: list[Any] = []
    for k0 in range(0, n_steps, every):
        k1 = min(n_steps, k0 + every)
        try:
            for k in range(k0, k1):
                t = t0 + k * h
                row = [t, *values]  # values at t_k, before any component steps
                if gauss_seidel:
                    for inst, set_inputs, do_step, get_outputs in steppers:  # noqa: B007  (inst names the failing component)
                        set_inputs(values)
                        do_step(t, h)
                        get_outputs(values)
                    for i in after:
                        row[i + 1] = values[i]
                else:
                    for inst, set_inputs, _, _ in steppers:  # noqa: B007
                        set_inputs(values)
                    for inst, _, do_step, _ in steppers:  # noqa: B007
                        do_step(t, h)
                    for inst, _, _, get_outputs in steppers:  # noqa: B007
                        get_outputs(values)
                record(row)
        except Exception as exc:
            function, status = _status_of(exc)
            assert inst is not None
            if function == "fmi2DoStep" and status == "discard" and inst.requests_termination():
                # t_k is the run's last communication point: its row as the final row at t_N
                inst.state = "discard"
                record(row, missing=[i + 1 for i in after])
                recorder.flush()
                reason = (f"component {inst.name!r} asked to end the run at t = {t!r} s "
                          f"(fmi2DoStep returned discard with fmi2Terminated = true): "
                          f"{inst.failure_text()}")
                log.info("%s", reason)
                return t, reason
            recorder.flush()  # the rows of the steps that completed
            if function == "fmpy call":
                function = "fmi2SetXxx/fmi2DoStep/fmi2GetXxx"
            detail = str(exc) if status == "exception" else ""
            raise _Failure(inst, function, status, detail, time=t) from exc
        recorder.flush()
        if progress is not None:
            progress(t0 + k1 * h, t_stop)
    t_end = t0 + n_steps * h
    final = [t_end, *values]
    record(final, missing=[i + 1 for i in after])
    recorder.flush()
    return t_end, None
