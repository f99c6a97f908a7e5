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
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.master.errors import CosimError
from rapm_cosim.master.plan import Algorithm, ComponentPlan, Link, Plan, RunOptions, make_plan
from rapm_cosim.master.results import CosimResult, ResultRecorder
from rapm_cosim.master.ssp import SystemDescription, read_system

__all__ = ["check_system", "run"]

log = logging.getLogger("rapm_cosim.master")
fmu_log = logging.getLogger("rapm_cosim.master.fmu")

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
          logging.INFO)
_CTYPE = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}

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
        from fmpy import calloc, extract, free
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
        md = plan.model_description
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", plan.name)
        unzip = Path(tempfile.mkdtemp(prefix=f"fmu_{safe}_", dir=work_dir))
        self.unzip_dir = Path(extract(str(plan.fmu), unzipdir=str(unzip)))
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
        setters: list[Callable[[list[Any]], None]] = []
        for vtype, raw in (("Real", fmu.fmi2SetReal), ("Integer", fmu.fmi2SetInteger),
                           ("Boolean", fmu.fmi2SetBoolean)):
            links = [ln for ln in plan.inputs if ln.type == vtype]
            if links:
                setters.append(self._make_setter(links, vtype, raw))
        getters: list[Callable[[list[Any]], None]] = []
        for vtype, raw in (("Real", fmu.fmi2GetReal), ("Integer", fmu.fmi2GetInteger),
                           ("Boolean", fmu.fmi2GetBoolean)):
            slots = [s for s in plan.slots if s.type == vtype]
            if slots:
                getters.append(self._make_getter([s.index for s in slots],
                                                 [s.value_reference for s in slots], vtype, raw))
        init_setters = [
            self._make_setter([ln for ln in plan.init_links if ln.type == vtype], vtype, raw)
            for vtype, raw in (("Real", fmu.fmi2SetReal), ("Integer", fmu.fmi2SetInteger),
                               ("Boolean", fmu.fmi2SetBoolean))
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
        if transformed:
            coeffs = [(ln.source, ln.factor, ln.offset) for ln in links]

            def pick(values: list[Any]) -> list[float]:
                return [f * values[i] + o for i, f, o in coeffs]

        elif n == 1:
            only = src[0]

            def pick(values: list[Any]) -> tuple[Any, ...]:
                return (values[only],)

        else:
            pick = operator.itemgetter(*src)  # type: ignore[assignment]

        if vtype == "Boolean":
            inner = pick

            def pick(values: list[Any]) -> list[int]:  # type: ignore[misc]
                return [1 if v else 0 for v in inner(values)]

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
                fmu.setString(vrs, vals)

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
        level = _LEVEL[status] if 0 <= status < len(_LEVEL) else logging.ERROR
        fmu_log.log(level, "%s [%s]: %s", self.name, cat, text)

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


def _forget_python_fmus(root: Path) -> None:
    """Remove the sys.path entries and sys.modules pythonfmu FMUs added from under ``root``."""
    prefixes = tuple({os.path.join(str(root), ""), os.path.join(os.path.realpath(root), "")})

    def inside(p: object) -> bool:
        return isinstance(p, str) and p.startswith(prefixes)

    sys.path[:] = [p for p in sys.path if not inside(p)]
    classes: list[type] = []
    for entry in [p for p in sys.path_importer_cache if inside(os.path.join(p, ""))]:
        del sys.path_importer_cache[entry]
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if inside(file):
            del sys.modules[name]
            if os.path.basename(os.path.dirname(str(file))) == "resources" and "." not in name:
                # a slave script: pythonfmu keeps its namespace alive for good (one reference
                # never released per module, see rapm_cosim.fmu.slave.keep_module_globals);
                # empty it so that only the empty dict stays, not its classes (memory per run)
                classes += [v for v in vars(module).values() if isinstance(v, type) and v.__module__ == name]
                module.__dict__.clear()
    _release_leaked_mro_lists(classes)


def _release_leaked_mro_lists(classes: list[type]) -> None:
    """Empty the ``cls.mro()`` lists that pythonfmu 0.7.0's export library obtains for each
    slave class (when it looks for the class at instantiation) and never releases: each
    keeps a forgotten slave class, its methods and its ABC data alive for good. Only the
    lists stay (a few dozen bytes each)."""
    import gc

    # every class of the script's executions (pythonfmu runs the script again at each
    # instantiation), found through the bases' subclass lists (weak references)
    every = {sub for cls in classes for base in cls.__bases__ for sub in base.__subclasses__()
             if sub.__module__ == cls.__module__ and sub.__qualname__ == cls.__qualname__}
    if not every:
        return
    mros = {cls.__mro__ for cls in every}
    for ref in gc.get_referrers(*every):  # one pass over the tracked objects
        if type(ref) is list and ref and ref[0] in every and tuple(ref) in mros:
            ref.clear()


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
            return _execute(plan, options, work, path, progress, keep_rows, on_block)
        finally:
            _forget_python_fmus(work)
            shutil.rmtree(work, ignore_errors=True)


def _execute(
    plan: Plan,
    options: RunOptions,
    work: Path,
    csv_path: Path | None,
    progress: ProgressCallback | None,
    keep_rows: bool = True,
    on_block: Callable[[Any], None] | None = None,
) -> CosimResult:
    by_name: dict[str, _Instance] = {}
    recorder = ResultRecorder(plan.columns, plan.n_steps + 1, csv_path, keep_rows, on_block)
    t0, h, t_stop = plan.start_time, plan.step_size, plan.stop_time
    current = t0
    try:
        try:
            for cp in plan.components:
                by_name[cp.name] = _Instance(cp, work)
        except Exception as exc:
            raise CosimError(cp.name, t0, "loading the FMU", "exception", str(exc)) from exc
        instances = [by_name[n] for n in (c.name for c in plan.components)]
        order = [by_name[n] for n in plan.order]
        values: list[Any] = [0.0] * len(plan.slots)
        try:
            _initialize(instances, order, values, t0, t_stop)
            current = _loop(plan, order, values, recorder, options, progress)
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
        return recorder.result(
            algorithm=plan.algorithm.value,
            step_order=tuple(plan.order),
            step_size=h,
            warnings=tuple(plan.warnings),
        )
    finally:
        recorder.close()
        for inst in reversed(list(by_name.values())):
            inst.close()


def _initialize(
    instances: list[_Instance], order: list[_Instance], values: list[Any], t0: float,
    t_stop: float,
) -> None:
    """FMI 2.0 initialization: parameters, setupExperiment, initial exchange."""
    for inst in instances:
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
) -> float:
    """The stepping loop; returns the final time. Raises :class:`_Failure`."""
    t0, h, n_steps, t_stop = plan.start_time, plan.step_size, plan.n_steps, plan.stop_time
    every = options.report_every
    gauss_seidel = plan.algorithm is Algorithm.GAUSS_SEIDEL
    # row positions (value index + 1) recorded after the step (Gauss-Seidel only)
    after = [s.index for s in plan.slots if s.feedthrough] if gauss_seidel else []
    record = recorder.add
    steppers = [(inst, inst.set_inputs, inst.do_step, inst.get_outputs) for inst in order]
    inst: _Instance | None = None
    t = t0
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
            recorder.flush()  # the rows of the steps that completed
            function, status = _status_of(exc)
            if function == "fmpy call":
                function = "fmi2SetXxx/fmi2DoStep/fmi2GetXxx"
            assert inst is not None
            detail = str(exc) if status == "exception" else ""
            raise _Failure(inst, function, status, detail, time=t) from exc
        recorder.flush()
        if progress is not None:
            progress(t0 + k1 * h, t_stop)
    t_end = t0 + n_steps * h
    final = [t_end, *values]
    record(final, missing=[i + 1 for i in after])
    recorder.flush()
    return t_end
