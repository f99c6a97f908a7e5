"""FMI 3.0 co-simulation instances of the master, beside the FMI 2.0 ones
(:mod:`rapm_cosim.master.instances`), with the interface the stepping loop uses.

:class:`Instance3` wraps fmpy's ``FMU3Slave``. It is instantiated with
``fmi3InstantiateCoSimulation(eventModeUsed = false, earlyReturnAllowed = false)``, no
intermediate update and the master's log callback (its instance environment names the
instance, so the messages go to the instance's log as for FMI 2.0). The plan's types are the
master's names (:mod:`rapm_cosim.master.fmi3`): ``Real`` is set and read with
``fmi3Set/GetFloat64``, ``Integer`` with ``Int32``, ``Enumeration`` with ``Int64``, the others
(Boolean, String, Float32, Int8 ... UInt64, Binary) with their own functions; an array's
elements are one value reference with nValues the elements (row-major). Binary values are
hexadecimal text in the master's value buffer, bytes for the FMU (``fmi3Set/GetBinary`` with
their sizes).

FMI 3.0 has no ``fmi2SetupExperiment``: the start and stop times are given to
``fmi3EnterInitializationMode``. A terminate request is ``fmi3DoStep``'s
``terminateSimulation = true`` (with any status below error), the time reached its
``lastSuccessfulTime``; the loop sees it as the FMI 2.0 one (discard with fmi2Terminated).
The master does not use FMU states (neither for FMI 2.0).
"""

from __future__ import annotations

import ctypes
import math
import os
from collections.abc import Callable, Sequence
from typing import Any

from rapm_cosim.master.calls import Call
from rapm_cosim.master.instances import Instance
from rapm_cosim.master.log_dispatch import _LOG_SINKS
from rapm_cosim.master.plan import ComponentPlan

__all__ = ["Instance3"]

_CTYPE3: dict[str, Any] = {"Real": ctypes.c_double, "Integer": ctypes.c_int32, "Boolean": ctypes.c_bool,
                           "Enumeration": ctypes.c_int64, "String": ctypes.c_char_p,
                           "Float32": ctypes.c_float, "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8,
                           "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16, "UInt32": ctypes.c_uint32,
                           "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64, "Binary": ctypes.c_void_p}
#: the master's type -> the FMI 3.0 functions' type name (fmi3SetFloat64, ...)
_FUNCTION = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Int64",
             "String": "String", **{t: t for t in ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32",
                                                    "Int64", "UInt64", "Binary")}}
_DISPATCHER3: Any = None


def _dispatch_log3(env: int | None, status: int, category: bytes | None, message: bytes | None) -> None:
    try:
        sink = _LOG_SINKS.get(env or 0)
        if sink is not None:
            sink.on_log(status, category, message)
    except Exception:
        pass


def _log_dispatcher3() -> Any:
    """The one ctypes ``fmi3LogMessageCallback`` of the master (kept alive for the process)."""
    global _DISPATCHER3
    if _DISPATCHER3 is None:
        from fmpy.fmi3 import fmi3LogMessageCallback

        _DISPATCHER3 = fmi3LogMessageCallback(_dispatch_log3)
    return _DISPATCHER3


class Instance3(Instance):
    """One FMI 3.0 co-simulation instance with the buffers of its per-step calls."""

    fmi = "fmi3"
    _ctypes = _CTYPE3
    FUNCTIONS = {
        Call.INSTANTIATE: "fmi3InstantiateCoSimulation",
        Call.SETUP: "fmi3EnterInitializationMode (times)",  # FMI 3.0 passes them there
        Call.SET_TYPED: "fmi3SetFloat64/Int32/Boolean/String", Call.SET: "fmi3SetXxx", Call.GET: "fmi3GetXxx",
        Call.ENTER_INIT: "fmi3EnterInitializationMode", Call.EXIT_INIT: "fmi3ExitInitializationMode",
        Call.DO_STEP: "fmi3DoStep",
    }

    def __init__(self, plan: ComponentPlan) -> None:
        from fmpy.fmi3 import FMU3Slave

        self._load(plan, FMU3Slave)
        self._init_fmi3()
        self.state = "loaded"
        self._prepare_buffers()

    def _init_fmi3(self) -> None:
        self._terminate = ctypes.c_bool(False)
        self._event = ctypes.c_bool(False)
        self._early = ctypes.c_bool(False)
        self._last = ctypes.c_double(math.nan)
        self._times: tuple[float, float | None] = (0.0, None)

    def _raw_functions(self) -> tuple[dict[str, Callable[..., int]], dict[str, Callable[..., int]]]:
        fmu = self.fmu

        def with_count(f: Callable[..., int]) -> Callable[..., int]:
            # fmi3Set/GetXxx(instance, vr, nvr, values, nValues): nValues the buffer's length
            # (an array's elements each)
            def raw(component: Any, vr: Any, n: int, buf: Any) -> int:
                return f(component, vr, n, buf, len(buf))

            return raw

        setters = {t: with_count(getattr(fmu, f"fmi3Set{f}")) for t, f in _FUNCTION.items() if t != "Binary"}
        getters = {t: with_count(getattr(fmu, f"fmi3Get{f}")) for t, f in _FUNCTION.items() if t != "Binary"}
        setters["Binary"], getters["Binary"] = fmu.fmi3SetBinary, fmu.fmi3GetBinary
        return setters, getters

    def _make_setter(self, links: Any, vtype: str, raw: Callable[..., int]) -> Callable[[list[Any]], None]:
        if vtype != "Binary":
            return super()._make_setter(links, vtype, raw)
        # fmi3SetBinary(instance, vr, nvr, valueSizes, values, nValues): the values are hex text
        from rapm_cosim.master.instances import _value_references

        vrs = _value_references(links)
        vr = (ctypes.c_uint * len(vrs))(*vrs)
        n = len(links)
        sizes = (ctypes.c_size_t * n)()
        pointers = (ctypes.POINTER(ctypes.c_uint8) * n)()
        sources = [ln.source for ln in links]
        component = self._carg
        keep: list[Any] = []

        def set_binary(values: list[Any]) -> None:
            keep.clear()
            for k, i in enumerate(sources):
                data = bytes.fromhex(values[i]) if isinstance(values[i], str) else b""
                buf = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data.ljust(1, b"\0"))
                keep.append(buf)
                sizes[k] = len(data)
                pointers[k] = ctypes.cast(buf, ctypes.POINTER(ctypes.c_uint8))
            raw(component, vr, len(vrs), sizes, pointers, n)  # fmpy raises above warning

        return set_binary

    def _make_getter(self, slots: list[int], vrs: list[int], vtype: str,
                     raw: Callable[..., int]) -> Callable[[list[Any]], None]:
        if vtype != "Binary":
            return super()._make_getter(slots, vrs, vtype, raw)
        vr = (ctypes.c_uint * len(vrs))(*vrs)
        n = len(slots)
        sizes = (ctypes.c_size_t * n)()
        pointers = (ctypes.POINTER(ctypes.c_uint8) * n)()
        component = self._carg

        def get_binary(values: list[Any]) -> None:
            raw(component, vr, len(vrs), sizes, pointers, n)  # fmpy raises above warning
            for k, i in enumerate(slots):
                values[i] = ctypes.string_at(pointers[k], sizes[k]).hex() if sizes[k] else ""

        return get_binary

    # ---------------------------------------------------------------- lifecycle
    def instantiate(self) -> None:
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3ValueReference

        fmu = self.fmu
        resources = os.path.join(fmu.unzipDirectory, "resources") + os.path.sep
        self._intermediate = fmi3IntermediateUpdateCallback()  # NULL: no intermediate update
        self._required = (fmi3ValueReference * 0)()
        component = fmu.fmi3InstantiateCoSimulation(
            fmu.instanceName.encode("utf-8"), fmu.guid.encode("utf-8"), resources.encode("utf-8"),
            False, True, False, False, self._required, 0, ctypes.c_void_p(self.env),
            _log_dispatcher3(), self._intermediate)
        if not component:
            raise RuntimeError("fmi3InstantiateCoSimulation returned NULL")
        fmu.component = component
        self._carg.value = component
        self.state = "instantiated"

    def set_parameters(self, values: Sequence[tuple[int, str, Any]] | None = None) -> None:
        fmu = self.fmu
        for vtype, (vrs, vals) in self._by_type(values).items():
            # an array's value is the list of its elements: one value reference, all of them
            flat = [x for v in vals for x in (v if isinstance(v, list) else [v])]
            if vtype == "Boolean":
                flat = [bool(v) for v in flat]
            elif vtype == "String":
                flat = [str(v) for v in flat]
            elif vtype == "Binary":
                flat = [bytes.fromhex(v) for v in flat]
            getattr(fmu, f"set{_FUNCTION[vtype]}")(vrs, flat)

    def read_values(self, refs: Sequence[tuple[int, str]], sizes: Sequence[int | None] | None = None) -> list[Any]:
        """The values of ``refs`` ((value reference, type) each), one get a reference: an array's
        (``sizes``: its element count, None for a scalar) as the list of its elements, a Binary
        value as hexadecimal text, as the master's value buffer holds them."""
        fmu = self.fmu
        out: list[Any] = []
        for k, (vr, vtype) in enumerate(refs):
            n = None if sizes is None else sizes[k]
            got = getattr(fmu, f"get{_FUNCTION[vtype]}")([vr], nValues=1 if n is None else n)
            got = [g.hex() if isinstance(g, bytes) and vtype == "Binary" else g for g in got]
            got = [g.decode("utf-8", "replace") if isinstance(g, bytes) else g for g in got]
            out.append(got[0] if n is None else list(got))
        return out

    def setup_experiment(self, t0: float, t_stop: float | None) -> None:
        """FMI 3.0 has no fmi2SetupExperiment: the times go to fmi3EnterInitializationMode."""
        self._times = (t0, t_stop)

    def enter_initialization(self) -> None:
        t0, t_stop = self._times
        self.fmu.enterInitializationMode(tolerance=self.plan.tolerance, startTime=t0, stopTime=t_stop)

    def do_step(self, t: float, h: float) -> None:
        self.bind_step()
        self.do_step(t, h)

    def bind_step(self) -> None:
        from fmpy.fmi1 import FMICallException

        raw = self.fmu.fmi3DoStep
        component = self.fmu.component
        refs = tuple(ctypes.byref(flag) for flag in self.step_flags())
        terminate = self._terminate

        def do_step(t: float, h: float) -> None:
            status = raw(component, t, h, True, *refs)  # raises FMICallException above warning
            if terminate.value:
                raise FMICallException(function="fmi3DoStep", status=status)

        self.do_step = do_step  # type: ignore[method-assign]

    def step_flags(self) -> tuple[Any, Any, Any, Any]:
        """What ``fmi3DoStep`` writes, in its order: eventHandlingNeeded, terminateSimulation,
        earlyReturn, lastSuccessfulTime (the instance's own ctypes objects, which
        :meth:`is_terminate_request` and :meth:`last_successful_time` read; the master's C loop
        passes them too)."""
        return self._event, self._terminate, self._early, self._last

    def is_terminate_request(self, function: str, status: str) -> bool:
        """``fmi3DoStep`` set ``terminateSimulation`` (status ok, warning or discard) and the FMU
        logged no message of status error or fatal during the run."""
        return (function == "fmi3DoStep" and status in ("ok", "warning", "discard")
                and bool(self._terminate.value) and not self.errors_logged)

    def last_successful_time(self) -> float | None:
        """``fmi3DoStep``'s ``lastSuccessfulTime`` of the step that asked to terminate (None: not
        a finite number)."""
        value = float(self._last.value)
        return value if math.isfinite(value) else None

    def termination_note(self, t: float, reached: float | None) -> str:
        """The terminate request as the FMU made it (for the run's reason)."""
        return (f"fmi3DoStep from t = {t!r} s returned terminateSimulation = true"
                + (f", lastSuccessfulTime = {reached!r} s" if reached is not None else ""))


