"""Exceptions of rapm-cosim. Every domain error subclasses a built-in one.

A message that tells the user which argument to pass, leave out or change names it as data
(:class:`Arg`, in a :class:`Message`): ``str(exc)`` speaks the API's keyword arguments
(``pass overwrite=True``), and the command line renders the same message with its options
(``pass --overwrite``, :func:`rapm_cosim.app.cli_errors.cli_terms`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal


class _Placeholder(str):
    """A value a message leaves for the user to choose: its text, unquoted (``component=NAME``)."""

    def __repr__(self) -> str:
        return str(self)


#: the value of an argument the user chooses (``Arg("component", NAME)``: ``component=NAME``)
NAME = _Placeholder("NAME")


@dataclass(frozen=True)
class Arg:
    """An argument of the call that a message names, as the API calls it (``name``, a keyword
    argument: ``params``, ``step``, ``overwrite``, ``renames``, ``out``, ``component``, ...).
    ``how`` says what the message does with it:

    - ``"pass"``: the argument with ``value`` (``step=0.002``, ``overwrite=True``,
      ``params={'controller.h': 0.002}``, ``component=NAME``);
    - ``"name"``: the argument alone (``renames``);
    - ``"omit"``: leave it out (``do not pass step``);
    - ``"another"``: another value of it; ``value`` is what the API calls the argument's
      value (``another output folder``).
    """

    name: str
    value: Any = None
    how: Literal["pass", "name", "omit", "another"] = "pass"


def api_word(arg: Arg) -> str:
    """``arg`` in the API's terms: its keyword argument."""
    if arg.how == "name":
        return arg.name
    if arg.how == "omit":
        return f"do not pass {arg.name}"
    if arg.how == "another":
        return f"another {arg.value}"
    return f"{arg.name}={arg.value!r}"


#: ``overwrite=True`` (``--overwrite``)
OVERWRITE = Arg("overwrite", True)
#: ``another output folder`` (``another --out``)
ANOTHER_OUT = Arg("out", "output folder", how="another")


class Message:
    """A message in parts: text, the arguments of the call it names (:class:`Arg`) and nested
    messages. ``str()`` is the message in the API's terms; :meth:`render` in another's (the
    command line's options)."""

    def __init__(self, *parts: str | Arg | Message) -> None:
        self.parts = parts

    def render(self, word: Callable[[Arg], str]) -> str:
        """The text, each :class:`Arg` named by ``word``."""
        return "".join(word(p) if isinstance(p, Arg) else p.render(word) if isinstance(p, Message) else p
                       for p in self.parts)

    def __str__(self) -> str:
        return self.render(api_word)

    def __repr__(self) -> str:
        return f"Message({str(self)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Message) and self.parts == other.parts

    def __hash__(self) -> int:
        return hash(self.parts)

    def __reduce__(self) -> Any:
        return Message, self.parts


class RapmError(Exception):
    """Base class of all rapm-cosim errors. Raised with a :class:`Message`, the error keeps it
    in ``message_parts`` (``str(exc)`` is its API text), so that :meth:`render` can name the
    arguments in other terms."""

    #: the message in parts, when it was raised with a :class:`Message` (else None)
    message_parts: Message | None = None

    def __init__(self, *args: object) -> None:
        if args and isinstance(args[0], Message):
            self.message_parts = args[0]
            args = (str(args[0]), *args[1:])
        super().__init__(*args)

    def render(self, word: Callable[[Arg], str]) -> str:
        """The message, each argument of the call it names by ``word`` (``str(exc)``: :func:`api_word`)."""
        return self.message_parts.render(word) if self.message_parts is not None else str(self)


def message_of(exc: BaseException) -> str | Message:
    """``exc``'s message in parts if it has them (to be part of another message), else its text."""
    parts = getattr(exc, "message_parts", None)
    return parts if isinstance(parts, Message) else str(exc)


class ParameterError(RapmError, ValueError):
    """A parameter has a value outside what is allowed.

    The message names the field, the value found and what is allowed.
    """

    def __init__(self, field: str, value: object, allowed: str | Message) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(Message(f"{field} = {value!r} is invalid: expected ", allowed))


class WorkspaceError(RapmError, ValueError):
    """A pose that a chain cannot reach (outside its annulus of reachable points)."""

    def __init__(self, chain: int, pose: tuple[float, float], reason: str) -> None:
        self.chain = chain
        self.pose = pose
        self.reason = reason
        super().__init__(
            f"chain {chain} cannot reach P = ({pose[0]:.6g}, {pose[1]:.6g}) m: {reason}"
        )


class SingularityError(WorkspaceError):
    """A pose at (or too near) a serial singularity of a chain, sin(q_b - q_a) ~ 0."""


class InputError(RapmError, ValueError):
    """A run-time input (measurement, reference, torque) is not finite or has a bad shape."""


# ---- hardening: refusals, limits and interrupts (see rapm_cosim.common.reading, archives, atomic, locks)
class RefusedError(RapmError, ValueError):
    """A request refused before it starts (an output that would be destroyed, a busy folder)."""


class BusyError(RefusedError):
    """A directory locked by another process; ``holder`` names it (pid, start time)."""

    def __init__(self, directory: str, holder: str, message: str) -> None:
        self.directory = directory
        self.holder = holder
        super().__init__(message)


class LimitError(RapmError, ValueError):
    """A file or archive over a reading limit; ``limit`` is the limit's name, ``env`` the
    environment variable that raises it."""

    def __init__(self, limit: str, env: str, message: str) -> None:
        self.limit = limit
        self.env = env
        super().__init__(message)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``signum`` says which (exit 128 + signum)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by signal {signum}")


class StartError(RefusedError):
    """A run refused by an FMU during initialisation (a parameter it does not accept): the
    run did not start. ``component`` names the FMU instance."""

    def __init__(self, component: str, message: str) -> None:
        self.component = component
        super().__init__(message)


class MissingDependencyError(RapmError, ImportError):
    """An optional package is needed (``Results.to_pandas`` needs pandas: ``pip install 'rapm-cosim[pandas]'``)."""


class NotBuiltError(RefusedError):
    """A system known by name whose FMUs are not in the FMU folder; ``missing`` lists them and
    ``command`` is the build command that writes them."""

    def __init__(self, system: str, missing: tuple[str, ...], command: str, message: str) -> None:
        self.system = system
        self.missing = missing
        self.command = command
        super().__init__(message)
