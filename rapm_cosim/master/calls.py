"""The calls into an FMU: the lifecycle calls each binding names
(:class:`Call`), the steps of the lifecycle the loop names in a failure (:class:`Step`),
the status of an fmpy call's exception (:func:`status_of`), and the raw calls the bindings
prepare: an exported function of the FMU's library as a ctypes function of its own
(``_exported``), values read with one getter call per type (``_read_grouped``). A call that
fails is :class:`~rapm_cosim.master.failures.Failure`.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from enum import Enum
from typing import Any

from rapm_cosim.master.plan import UnmappedValue

__all__ = ["MAPPING", "Call", "Step", "TerminateRequest", "raise_call_status", "status_of"]


_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


class Call(Enum):
    """An FMI function (or family of functions) of the lifecycle, which each binding names as
    its FMI version and interface call it (:attr:`Instance.FUNCTIONS`)."""

    INSTANTIATE = "instantiate"
    SETUP = "setup"  # the experiment's times (FMI 2.0's fmi2SetupExperiment)
    SET_TYPED = "set, each type's"  # the setter of every type (the parameters)
    SET = "set"
    GET = "get"
    ENTER_INIT = "enter initialization"
    EXIT_INIT = "exit initialization"
    DO_STEP = "step"  # a communication step (model exchange: the integration over it)
    COMPLETED_INTEGRATOR_STEP = "completed integrator step"  # model exchange only


class Step(Enum):
    """A step of the lifecycle as the loop names it in a failure: the calls it makes
    (:class:`Call`) and what they are for (empty: the call says it)."""

    INSTANTIATE = ((Call.INSTANTIATE,), "")
    SETUP = ((Call.SETUP,), "")
    SET_PARAMETERS = ((Call.SET_TYPED,), "parameters")
    ENTER_INIT = ((Call.ENTER_INIT,), "")
    SET_INPUT_STARTS = ((Call.SET,), "input start values")
    GET_INITIAL_OUTPUTS = ((Call.GET,), "initial outputs")
    SET_INITIAL_INPUTS = ((Call.SET,), "initial inputs")
    SET_PARAMETER_LINKS = ((Call.SET,), "parameter connections")
    EXIT_INIT = ((Call.EXIT_INIT,), "")
    GET_OUTPUTS_AFTER_INIT = ((Call.GET,), "outputs after initialization")
    READ_BACK = ((Call.GET,), "the values set, read back")
    DO_STEP = ((Call.SET, Call.DO_STEP, Call.GET), "")
    FINAL_VALUES = ((Call.SET, Call.GET), "the values at the stop time")
    GET_OUTPUTS = ((Call.GET,), "outputs")
    GET_OUTPUTS_AT_LAST = ((Call.GET,), "outputs at the last successful time")

    def __init__(self, calls: tuple[Call, ...], purpose: str) -> None:
        self.calls = calls
        self.purpose = purpose


def _read_grouped(refs: Sequence[tuple[int, str]], getters: dict[str, Callable[[list[int]], Any]]) -> list[Any]:
    """``refs``' values read with one getter call per type, in the order of ``refs``."""
    out: list[Any] = [None] * len(refs)
    by_type: dict[str, list[int]] = {}
    for i, (_, vtype) in enumerate(refs):
        by_type.setdefault(vtype, []).append(i)
    for vtype, positions in by_type.items():
        got = getters[vtype]([refs[i][0] for i in positions])
        for i, v in zip(positions, got, strict=True):
            out[i] = v.decode("utf-8", "replace") if isinstance(v, bytes) else v
    return out


def _exported(fmu: Any, name: str, argtypes: list[Any] | None = None) -> Any:
    """The FMU library's exported function ``name`` as a ctypes function of its own (fmpy's
    are left as they are), returning the fmi2Status as an int; without ``argtypes`` it takes
    ctypes objects only."""
    f = fmu.dll[name]
    if argtypes is not None:
        f.argtypes = argtypes
    f.restype = ctypes.c_int
    return f


def _raise_status(f: Any, status: int) -> None:
    """Raise what fmpy raises for a call that returned ``status`` above warning."""
    raise_call_status(f.__name__, status)


def raise_call_status(function: str, status: int) -> None:
    """Raise what fmpy raises for a call of ``function`` that returned ``status`` above warning."""
    from fmpy.fmi1 import FMICallException

    raise FMICallException(function=function, status=status)


class TerminateRequest(Exception):
    """A model-exchange FMU asked to end the run (``terminateSimulation``) in ``function`` at
    ``time`` (:mod:`rapm_cosim.master.model_exchange`): raised as fmpy raises a call's failure,
    with status ok, so that the loop asks the instance's ``is_terminate_request``."""

    def __init__(self, function: str, time: float) -> None:
        super().__init__(function)
        self.function = function
        self.status = 0
        self.time = time


#: what a failure names when a connection's mapping transformation has no target for a value
#: (:class:`~rapm_cosim.master.plan.UnmappedValue`: the master refuses it, no FMU is called)
MAPPING = "the mapping transformation of a connection"


def status_of(exc: BaseException) -> tuple[str, str]:
    """(function, status) of an exception raised by an fmpy call (or a terminate request, or
    the master's refusal of a value a connection's mapping does not list: status ``refused``)."""
    from fmpy.fmi1 import FMICallException

    if isinstance(exc, UnmappedValue):
        return MAPPING, "refused"
    if isinstance(exc, (FMICallException, TerminateRequest)):
        status = _STATUS[exc.status] if 0 <= exc.status < len(_STATUS) else "illegal status"
        return exc.function, status
    return "fmpy call", "exception"


