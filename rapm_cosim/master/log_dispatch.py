"""The FMUs' log messages: the one ctypes logger callback of the master, which passes each
message to the instance it belongs to (by FMI 2.0's ``componentEnvironment`` or FMI 1.0's
instance name) and a foreign one on to fmpy.
"""

from __future__ import annotations

import ctypes
import itertools
from typing import Any, Protocol


class LogSink(Protocol):
    """What an FMU's log message is passed to: its instance
    (:meth:`rapm_cosim.master.instances.Instance.on_log`)."""

    def on_log(self, status: int, category: bytes | None, message: bytes | None) -> None: ...


_LOG_SINKS: dict[int, LogSink] = {}

_ENV_IDS = itertools.count(1)
_DISPATCHER: Any = None


def _register_log_sink(inst: LogSink) -> int:
    env = next(_ENV_IDS)
    _LOG_SINKS[env] = inst
    return env


def _fmi2_callbacks(env: int, struct: Any, allocate_type: Any, free_type: Any, calloc: Any, free: Any) -> Any:
    """The FMI 2.0 callback functions of one instance: the master's logger, whose
    ``componentEnvironment`` ``env`` names the instance."""
    from fmpy.logging import addLoggerProxy

    callbacks = struct()
    callbacks.logger = _log_dispatcher()
    callbacks.allocateMemory = allocate_type(calloc)
    callbacks.freeMemory = free_type(free)
    callbacks.componentEnvironment = env
    # fmpy's native proxy formats printf-style messages, then calls the one Python logger
    # registered last (a process-wide variable): ours, which dispatches on
    # componentEnvironment and passes foreign messages on to fmpy's printLogMessage.
    addLoggerProxy(ctypes.byref(callbacks))
    return callbacks


#: FMI 1.0 instances by instance name, while they are instantiated (FMI 1.0's logger gets the
#: component, not an environment; the component is known once fmiInstantiateXxx returns)
_LOG_SINKS_BY_NAME: dict[bytes, LogSink] = {}


def _dispatch_log(env: int | None, instance: bytes, status: int, category: bytes,
                  message: bytes) -> None:
    try:
        sink = _LOG_SINKS.get(env or 0) or _LOG_SINKS_BY_NAME.get(instance or b"")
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
