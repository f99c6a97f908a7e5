"""Exceptions and warnings of the co-simulation master."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rapm_cosim.common.errors import Message, ParameterError, RapmError

__all__ = ["PHASES", "CosimError", "CosimWarning", "InvalidParameterError", "SspError", "SystemValidationError"]


class CosimWarning(UserWarning):
    """A configuration the master accepts but the user should know about.

    Issued with :func:`warnings.warn`: an unconnected input (keeps its start value), a
    skipped parameter binding (``skip_unknown_parameters=True``), an algebraic loop broken
    by the order of the components in the system description.
    """


class SspError(RapmError, ValueError):
    """A system description (.ssd, .ssv, .ssp) that cannot be read.

    The message names the file, the element and what is wrong.
    """

    def __init__(self, file: str, element: str, reason: str) -> None:
        self.file = file
        self.element = element
        self.reason = reason
        super().__init__(f"{file}: {element}: {reason}")


#: the problems a :class:`SystemValidationError`'s message lists (100000 unknown parameter
#: names printed 12 MB); the exception's ``problems`` holds them all
MAX_PROBLEMS_SHOWN = 50


class SystemValidationError(RapmError, ValueError):
    """A system whose connections or parameters do not match its FMUs.

    ``problems`` lists every problem found (the check does not stop at the first).
    """

    def __init__(self, system: str, problems: Sequence[str | Message]) -> None:
        self.system = system
        self.problems = [str(p) for p in problems]
        lines: list[str | Message] = []
        for i, p in enumerate(problems[:MAX_PROBLEMS_SHOWN], 1):
            lines += ["\n" if i > 1 else "", f"  {i}. ", p]
        more = len(self.problems) - MAX_PROBLEMS_SHOWN
        if more > 0:
            lines.append(f"\n  ... and {more} more (the first {MAX_PROBLEMS_SHOWN} shown; all in .problems)")
        super().__init__(Message(f"system {system!r} has {len(self.problems)} problem(s):\n", *lines))



class InvalidParameterError(SystemValidationError, ParameterError):
    """A system whose one problem is a value refused by its FMU's declared range or by its
    component's check: a :class:`SystemValidationError` (``problems`` holds the one message)
    and a :class:`~rapm_cosim.common.errors.ParameterError` (``field``, ``value``,
    ``allowed``), whose message it is."""

    def __init__(self, system: str, refused: ParameterError) -> None:
        self.system = system
        self.problems = [str(refused)]
        self.field, self.value, self.allowed = refused.field, refused.value, refused.allowed
        self.message_parts = refused.message_parts
        Exception.__init__(self, str(refused))

    def __reduce__(self) -> Any:
        return type(self), (self.system, ParameterError(self.field, self.value, self.allowed))

#: the phases of a run a :class:`CosimError` can happen in, in their order
PHASES = ("instantiate", "initialise", "step", "terminate")


class CosimError(RapmError, RuntimeError):
    """An FMU failed during a co-simulation run.

    Attributes:
        component: the component (FMU instance) name.
        time: the communication point [s] of the failing call (the start time for a failure
            during initialization).
        function: the FMI function that failed (e.g. ``fmi2DoStep``).
        status: ``"discard"``, ``"error"``, ``"fatal"``, ``"exception"`` (raised in fmpy), or
            ``"refused"`` (the master refused a value: the read-back, a connection's mapping).
        message: the FMU's log messages about it (or the exception text).
        phase: when it failed, one of :data:`PHASES`: ``"instantiate"`` (loading or
            instantiating the FMU), ``"initialise"`` (parameters, setupExperiment and
            initialization mode: the run did not start), ``"step"`` (the stepping loop) or
            ``"terminate"``.
        result: the :class:`~rapm_cosim.common.results.Results` of the rows recorded
            before the failure (set by the master), or None.
    """

    def __init__(
        self, component: str, time: float, function: str, status: str, message: str,
        phase: str = "step",
    ) -> None:
        if phase not in PHASES:
            raise ValueError(f"phase {phase!r}: expected one of {', '.join(PHASES)}")
        self.component = component
        self.time = time
        self.function = function
        self.status = status
        self.message = message
        self.phase = phase
        self.result: Any = None
        super().__init__(
            f"component {component!r} failed at t = {time!r} s: {function} returned "
            f"{status}: {message}"
        )
