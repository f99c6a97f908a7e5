"""SIGINT and SIGTERM as :class:`~rapm_cosim.common.errors.Interrupted`, raised where it is safe.

:func:`install` (called by the CLI) makes both signals raise ``Interrupted(signum)`` in the
main thread. Inside :func:`deferred` (a run's stepping loop, where the signal could
otherwise land inside an FMU's Python code and be reported as that FMU's failure) a
signal only sets a flag, and :func:`check`, called between steps, raises it; a second
signal inside :func:`deferred` raises at once.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

from rapm_cosim.common.errors import Interrupted

__all__ = ["check", "deferred", "forget", "ignore", "install", "pending", "received"]

_state = {"defer": 0, "pending": 0, "received": 0, "active": 0}


def _handler(signum: int, frame: FrameType | None) -> None:
    _state["received"] = signum
    if _state["defer"] and not _state["pending"]:
        _state["pending"] = signum
        return
    # raised now, and left pending too: an exception raised while a weakref callback or a
    # __del__ runs is only printed ("Exception ignored in ..."), and check() then raises it
    _state["pending"] = signum
    raise Interrupted(signum)


def _unraisable(unraisable: Any) -> None:
    """``sys.unraisablehook`` while :func:`install`'s handlers are set: an ``Interrupted`` that
    the interpreter could not raise (the signal landed in a weakref callback or a ``__del__``,
    e.g. importlib's module-lock callback) is not printed: the signal is still pending, and
    :func:`check` raises it. Only while a command runs (from :func:`install` to :func:`forget`
    or :func:`ignore`): after it, nothing would raise it. Anything else goes to the hook that
    was there before."""
    if isinstance(getattr(unraisable, "exc_value", None), Interrupted) and _state["pending"] and _state["active"]:
        return  # while a command runs (install .. forget): the next check raises it
    _previous_hook[0](unraisable)


_previous_hook: list[Any] = [sys.unraisablehook]


def install() -> None:
    """Route SIGINT and SIGTERM to :class:`Interrupted` (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        return
    _state["received"] = _state["pending"] = 0
    _state["active"] = 1
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _handler)
    if sys.unraisablehook is not _unraisable:
        _previous_hook[0] = sys.unraisablehook
        sys.unraisablehook = _unraisable


def forget() -> None:
    """Forget the signals received so far (:func:`pending`, :func:`received`): the command
    that took them is done."""
    _state["received"] = _state["pending"] = _state["active"] = 0


def received() -> int:
    """The last signal :func:`install`'s handler received (0: none since it was installed),
    raised or not: a command that ends with another error after one reports the signal (an
    exception can replace the ``Interrupted``, e.g. while a C extension is imported)."""
    return _state["received"]


def ignore() -> None:
    """Ignore SIGINT and SIGTERM from now on: for a process that has finished its work and is
    exiting (a signal then would interrupt the interpreter's clean-up, the removal of the
    temporary FMU folders among it, with a traceback). Main thread only; else a no-op."""
    if threading.current_thread() is not threading.main_thread():
        return
    _state["active"] = 0
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def pending() -> int:
    """The signal number waiting to be raised by :func:`check` (0: none)."""
    return _state["pending"]


def check() -> None:
    """Raise the signal that arrived inside :func:`deferred`, if any."""
    signum = _state["pending"]
    if signum:
        _state["pending"] = 0
        raise Interrupted(signum)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Signals inside the block set a flag for :func:`check`; the block's end checks it."""
    _state["defer"] += 1
    try:
        yield
    finally:
        _state["defer"] -= 1
    check()
