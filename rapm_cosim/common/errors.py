"""Exceptions of rapm-cosim. Every domain error subclasses a built-in one."""

from __future__ import annotations


class RapmError(Exception):
    """Base class of all rapm-cosim errors."""


class ParameterError(RapmError, ValueError):
    """A parameter has a value outside what is allowed.

    The message names the field, the value found and what is allowed.
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is invalid: expected {allowed}")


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
