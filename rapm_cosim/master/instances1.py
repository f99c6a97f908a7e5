"""FMI 1.0 co-simulation instances of the master (:class:`Instance1`), on fmpy's ``FMU1Slave``.

The FMI 1.0 functions are exported with the model identifier as prefix
(``<modelIdentifier>_fmiDoStep``); the per-step calls are those raw functions, as for FMI 2.0.
Lifecycle: ``fmiInstantiateSlave`` (logging on, not visible, not interactive), the
parameters and start values, ``fmiInitializeSlave(tStart, StopTimeDefined = true, tStop)``;
the initial exchange of the inputs and outputs happens after it (FMI 1.0 has no
initialization mode: inputs may be set, and outputs read, once the slave is initialized),
then ``fmiDoStep`` per step, ``fmiTerminateSlave`` and ``fmiFreeSlaveInstance``.

FMI 1.0's Boolean is a ``char``. FMI 1.0 has no terminate request (its status inquiry has no
``fmiTerminated``): a step that returns discard is a failure. Its logger gets the component,
not an environment: messages are routed to the instance by component, and by instance name
while ``fmiInstantiateSlave`` runs.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import Any

from rapm_cosim.master.calls import Call, _exported, _raise_status
from rapm_cosim.master.instances import Instance
from rapm_cosim.master.log_dispatch import _LOG_SINKS, _LOG_SINKS_BY_NAME, _log_dispatcher
from rapm_cosim.master.plan import ComponentPlan

__all__ = ["Instance1", "fmi1_callbacks"]

_CTYPE1: dict[str, Any] = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int8,
                           "Enumeration": ctypes.c_int, "String": ctypes.c_char_p}
_FUNCTION1 = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "Enumeration": "Integer",
              "String": "String"}
_DISPATCHER1: Any = None


def fmi1_callbacks() -> Any:
    """The FMI 1.0 callback functions (shared by every FMI 1.0 instance: the logger dispatches
    on the component, :func:`rapm_cosim.master.log_dispatch._dispatch_log`)."""
    global _DISPATCHER1
    from fmpy import calloc, free
    from fmpy.fmi1 import (
        fmi1CallbackAllocateMemoryTYPE,
        fmi1CallbackFreeMemoryTYPE,
        fmi1CallbackFunctions,
        fmi1CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    if _DISPATCHER1 is None:
        callbacks = fmi1CallbackFunctions()
        # the FMI 2.0 dispatcher's function: both loggers take (pointer, instance name, status,
        # category, message)
        callbacks.logger = ctypes.cast(_log_dispatcher(), fmi1CallbackLoggerTYPE)
        callbacks.allocateMemory = fmi1CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi1CallbackFreeMemoryTYPE(free)
        callbacks.stepFinished = None
        _DISPATCHER1 = callbacks
    addLoggerProxy(ctypes.byref(_DISPATCHER1))
    return _DISPATCHER1


class Instance1(Instance):
    """One FMI 1.0 co-simulation instance with the buffers of its per-step calls."""

    fmi = "fmi1"
    _ctypes = _CTYPE1
    FUNCTIONS = {
        Call.INSTANTIATE: "fmiInstantiateSlave",
        Call.SETUP: "fmiInitializeSlave (times)",  # FMI 1.0 passes them there
        Call.SET_TYPED: "fmiSetReal/Integer/Boolean/String", Call.SET: "fmiSetXxx", Call.GET: "fmiGetXxx",
        Call.ENTER_INIT: "fmiInitializeSlave", Call.EXIT_INIT: "(FMI 1.0: no initialization mode to exit)",
        Call.DO_STEP: "fmiDoStep",
    }

    def __init__(self, plan: ComponentPlan) -> None:
        from fmpy.fmi1 import FMU1Slave

        self._load(plan, FMU1Slave)
        self._times: tuple[float, float | None] = (0.0, None)
        self.state = "loaded"
        self._prepare_buffers()

    def _function(self, name: str) -> str:
        """The exported name of the FMI 1.0 function ``fmiXxx``."""
        return f"{self.plan.identifier}_{name}"

    def _raw(self, name: str, argtypes: list[Any] | None = None) -> Any:
        """The exported ``<modelIdentifier>_<name>``, named ``name`` in failures."""
        f = _exported(self.fmu, self._function(name), argtypes)
        f.__name__ = name
        return f

    def _raw_functions(self) -> tuple[dict[str, Callable[..., int]], dict[str, Callable[..., int]]]:
        raw_set = {t: self._raw(f"fmiSet{f}") for t, f in _FUNCTION1.items()}
        raw_get = {t: self._raw(f"fmiGet{f}") for t, f in _FUNCTION1.items()}
        return raw_set, raw_get

    # ---------------------------------------------------------------- lifecycle
    def instantiate(self) -> None:
        name = self.name.encode("utf-8")
        _LOG_SINKS_BY_NAME[name] = self
        self.fmu.instantiate(functions=fmi1_callbacks(), loggingOn=True)
        if not self.fmu.component:
            raise RuntimeError("fmiInstantiateSlave returned NULL")
        _LOG_SINKS[int(self.fmu.component)] = self
        self._carg.value = self.fmu.component
        self.state = "instantiated"

    def setup_experiment(self, t0: float, t_stop: float | None) -> None:
        """FMI 1.0 has no fmi2SetupExperiment: the times go to fmiInitializeSlave."""
        self._times = (t0, t_stop)

    def enter_initialization(self) -> None:
        """``fmiInitializeSlave(tStart, StopTimeDefined, tStop)``."""
        t0, t_stop = self._times
        self.fmu.initialize(tStart=t0, stopTime=t_stop)

    def exit_initialization(self) -> None:
        """FMI 1.0 has no initialization mode: nothing to exit."""

    def reset(self) -> None:
        """``fmiResetSlave``."""
        self.fmu.reset()

    def do_step(self, t: float, h: float) -> None:
        self.bind_step()
        self.do_step(t, h)

    def bind_step(self) -> None:
        from fmpy.fmi1 import fmi1Boolean, fmi1Component, fmi1Real

        raw = self._raw("fmiDoStep", [fmi1Component, fmi1Real, fmi1Real, fmi1Boolean])
        component = self.fmu.component

        def do_step(t: float, h: float) -> None:
            status = raw(component, t, h, 1)
            if status > 1:
                _raise_status(raw, status)

        self.do_step = do_step  # type: ignore[method-assign]

    def is_terminate_request(self, function: str, status: str) -> bool:
        """FMI 1.0 has no terminate request."""
        return False

    def requests_termination(self) -> bool:
        return False

    def last_successful_time(self) -> float | None:
        return None

    def close(self, release: bool = True) -> None:
        component = self.fmu.component
        try:
            super().close(release)
        finally:
            if component:
                _LOG_SINKS.pop(int(component), None)
