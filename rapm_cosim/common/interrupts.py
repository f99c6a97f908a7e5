"""SIGINT and SIGTERM: the package's one signal-handling module.

Nothing else in the package sets a signal handler. Who sets what, and when:

* :func:`start_command`, from the package's first lines when the process is the command
  itself (the ``rapm-cosim`` console script, ``python -m rapm_cosim``: ``rapm_cosim/__init__.py``)
  until :func:`install`: both signals end the process at once with 128 + n and no output
  (nothing of a run exists yet; an exception raised while the command line is imported could
  be lost, or print a traceback). Importing the package as a library sets nothing.
* :func:`install`, by the command (``cli.main``): both signals raise
  ``Interrupted(signum)`` in the main thread, where it is safe (below).
* :func:`deferred`, around every run (its folder, :class:`~rapm_cosim.sim.run_folder.RunFolder`:
  ``run``, ``simulate``, ``paper``, ``compare``, every study batch, from the command line or
  the Python API): where :func:`install`'s handlers are not set (the API called by a program,
  in its main thread), the outermost block sets them and puts back the ones it found at its
  end, so a program gets the run's ``Interrupted`` (a ``KeyboardInterrupt``) with the folder's
  status written, and keeps its own handlers outside the run.
* :func:`ignore`, by the command once it is done: its exit is not interrupted.
* :func:`worker`, in a batch's pool worker: SIGINT (Ctrl-C reaches the whole process
  group) is left to the batch's process, which ends its workers.

Inside :func:`deferred` (a run's stepping loop, where the signal could otherwise land inside
an FMU's Python code and be reported as that FMU's failure) a signal only sets a flag, and
:func:`check`, called between steps, raises it; a second signal inside :func:`deferred`
raises at once.

A signal's Python handler runs only when the main thread runs Python code: while it is inside
a long call into an FMU's C code, neither the first signal nor the second one would act. So
while the outermost :func:`deferred` block runs (with the handlers set), a watcher thread
reads the signal numbers that CPython's C-level handler writes at once to a wakeup pipe
(``signal.set_wakeup_fd``): it sets :data:`stop_flag` at the first one (a C loop polls it
between steps; the handler sets it too, when it runs first) and, at the second one, if the
main thread has not taken it within :data:`GRACE` seconds, calls the block's ``on_end`` (the
run folder writes its final status) and ends the process with ``128 + signum``.

The module imports at its top only what CPython has loaded before the package's first line
(``os``, ``sys``, ``_signal``, ...), so that :func:`start_command` is set within microseconds
of it; the rest (``threading``, ``ctypes``, the package's errors) is imported when used.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (ms)
if TYPE_CHECKING:
    from collections.abc import Callable, Iterator
    from types import FrameType
    from typing import Any

#: the built-in module under :mod:`signal` (loaded at start-up; ``signal`` itself builds its
#: enumerations when first imported, for milliseconds)
_signal = sys.modules.get("_signal") or __import__("_signal")
_SIGNALS = (_signal.SIGINT, _signal.SIGTERM)

__all__ = ["GRACE", "check", "deferred", "forget", "ignore", "install", "pending", "received", "remove_at_end",
           "start_command", "worker"]  # and stop_flag (made at its first use, __getattr__)


def _quiet_exit(signum: int, frame: object) -> None:
    os._exit(128 + signum)


def start_command() -> None:
    """The command's handlers while it starts (from the package's first lines until
    :func:`install`): SIGINT and SIGTERM end the process at once with 130/143 and no output
    (nothing of a run exists yet; an exception could be lost: raised inside a weakref
    callback run by an import, it is only printed, "Exception ignored in ...", and the
    command goes on)."""
    for sig in _SIGNALS:
        _signal.signal(sig, _quiet_exit)


_state = {"defer": 0, "pending": 0, "received": 0, "active": 0, "taken": 0, "seen": 0}
#: how long the main thread has to take a second signal itself before the watcher ends the
#: process [s] (the main thread takes one within microseconds when it runs Python code)
GRACE = 0.5
#: the watcher's pipe and the ``on_end`` callbacks of the :func:`deferred` blocks running
_watch: dict[str, Any] = {"write": -1, "previous": -1, "ends": []}
_flag: list[Any] = []


def _stop_flag() -> Any:
    """:data:`stop_flag` (a ``ctypes.c_int``, made at its first use)."""
    if not _flag:
        import ctypes

        _flag.append(ctypes.c_int(0))
    return _flag[0]


def __getattr__(name: str) -> Any:
    if name == "stop_flag":
        #: set to 1 by the watcher at a signal inside :func:`deferred` (and back to 0 when the
        #: block ends): a loop in C polls it between steps and returns, so that the signal is taken
        return _stop_flag()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _interrupted(signum: int) -> BaseException:
    from rapm_cosim.common.errors import Interrupted

    return Interrupted(signum)


def _handler(signum: int, frame: FrameType | None) -> None:
    _state["received"] = signum
    _state["taken"] += 1
    if _state["defer"] and not _state["pending"]:
        _state["pending"] = signum
        _stop_flag().value = 1  # a C loop entered before the watcher sets it stops after its next step
        return
    # raised now, and left pending too: an exception raised while a weakref callback or a
    # __del__ runs is only printed ("Exception ignored in ..."), and check() then raises it
    _state["pending"] = signum
    raise _interrupted(signum)


def _unraisable(unraisable: Any) -> None:
    """``sys.unraisablehook`` while :func:`install`'s handlers are set: an ``Interrupted`` that
    the interpreter could not raise (the signal landed in a weakref callback or a ``__del__``,
    e.g. importlib's module-lock callback) is not printed: the signal is still pending, and
    :func:`check` raises it. Only while a command runs (from :func:`install` to :func:`forget`
    or :func:`ignore`): after it, nothing would raise it. Anything else goes to the hook that
    was there before."""
    from rapm_cosim.common.errors import Interrupted

    if isinstance(getattr(unraisable, "exc_value", None), Interrupted) and _state["pending"] and _state["active"]:
        return  # while a command runs (install .. forget): the next check raises it
    _previous_hook[0](unraisable)


_previous_hook: list[Any] = [sys.unraisablehook]


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def install() -> None:
    """Route SIGINT and SIGTERM to :class:`Interrupted` (main thread only; else a no-op)."""
    if not _main_thread():
        return
    _state["received"] = _state["pending"] = 0
    _state["active"] = 1
    for sig in _SIGNALS:
        _signal.signal(sig, _handler)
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
    if not _main_thread():
        return
    _state["active"] = 0
    for sig in _SIGNALS:
        _signal.signal(sig, _signal.SIG_IGN)


def worker() -> None:
    """For a worker process of a batch: SIGINT ignored (Ctrl-C reaches the whole process
    group; the batch's process takes it and ends its workers); SIGTERM as it was."""
    _signal.signal(_signal.SIGINT, _signal.SIG_IGN)


def pending() -> int:
    """The signal number waiting to be raised by :func:`check` (0: none)."""
    return _state["pending"]


def check() -> None:
    """Raise the signal that arrived inside :func:`deferred`, if any."""
    signum = _state["pending"]
    if signum:
        _state["pending"] = 0
        raise _interrupted(signum)


#: temporary folders removed when a second signal ends the process (:func:`remove_at_end`)
_folders: set[str] = set()


def remove_at_end(folder: str | os.PathLike[str], keep: bool = False) -> None:
    """Remove ``folder`` (a temporary folder of this process) if a second signal ends the
    process at once (its atexit clean-up does not run then); ``keep``: no longer."""
    (_folders.discard if keep else _folders.add)(os.fspath(folder))


def _end_at_once(signum: int) -> None:
    """The second signal, not taken by the main thread: each running block's ``on_end``
    (innermost first), the temporary folders removed, then the end of the process."""
    import shutil

    for on_end in reversed(_watch["ends"]):
        with contextlib.suppress(BaseException):
            on_end(signum)
    for folder in list(_folders):
        shutil.rmtree(folder, ignore_errors=True)  # an FMU's library stays mapped until the exit
    os._exit(128 + signum)


def _watcher(fd: int) -> None:
    """The watcher thread (module docstring): reads the wakeup pipe until it is closed."""
    flag = _stop_flag()
    try:
        while True:
            data = os.read(fd, 64)
            if not data:
                return
            for signum in data:
                if signum not in _SIGNALS or not _state["defer"]:
                    continue
                flag.value = 1
                _state["seen"] += 1
                if _state["seen"] < 2:
                    continue
                end = time.monotonic() + GRACE
                while time.monotonic() < end and _state["defer"] and _state["taken"] < _state["seen"]:
                    time.sleep(0.01)
                if _state["defer"] and _state["taken"] < _state["seen"]:
                    _end_at_once(signum)
    except OSError:
        return
    finally:
        os.close(fd)


def _watch_start() -> None:
    """The wakeup pipe and its watcher, for the outermost :func:`deferred` block (main thread,
    handlers installed)."""
    if not _state["active"] or not _main_thread():
        return
    import threading

    read, write = os.pipe()
    os.set_blocking(write, False)
    try:
        _watch["previous"] = _signal.set_wakeup_fd(write, warn_on_full_buffer=False)
    except (ValueError, OSError):
        os.close(read)
        os.close(write)
        return
    _watch["write"] = write
    threading.Thread(target=_watcher, args=(read,), name="rapm-cosim-signals", daemon=True).start()


def _watch_stop() -> None:
    if _watch["write"] < 0:
        return
    with contextlib.suppress(ValueError, OSError):
        _signal.set_wakeup_fd(_watch["previous"])
    os.close(_watch["write"])  # the watcher reads the end of the pipe and stops
    _watch["write"] = -1


def _install_for_block() -> tuple[Any, ...] | None:
    """:func:`install` for a run outside the command (the API called by a program, main
    thread): the handlers and hook it replaced, for :func:`_restore`; None when :func:`install`'s
    handlers are set already (the command) or off the main thread (no handler can be set)."""
    if _state["active"] or not _main_thread():
        return None
    found = (*(_signal.getsignal(sig) for sig in _SIGNALS), sys.unraisablehook)
    install()
    return found


def _restore(found: tuple[Any, ...]) -> None:
    """Put back what :func:`_install_for_block` replaced; a signal still pending stays so."""
    _state["active"] = _state["received"] = 0
    for sig, handler in zip(_SIGNALS, found, strict=False):
        _signal.signal(sig, _signal.SIG_DFL if handler is None else handler)  # None: set outside Python
    if sys.unraisablehook is _unraisable:
        sys.unraisablehook = found[-1]


@contextlib.contextmanager
def deferred(on_end: Callable[[int], None] | None = None) -> Iterator[None]:
    """Signals inside the block set a flag for :func:`check`; the block's end checks it.
    ``on_end(signum)`` is called when a second signal ends the process during the block
    (from the watcher thread, while the main thread is inside a call that does not return:
    it must only write what is already known, e.g. the final status). The outermost block
    sets the handlers if they are not set (module docstring) and puts back the ones before
    at its end."""
    found = None
    if _state["defer"] == 0:
        found = _install_for_block()
        _state["taken"] = _state["seen"] = 0
        _stop_flag().value = 0
        _watch_start()
    _state["defer"] += 1
    if on_end is not None:
        _watch["ends"].append(on_end)
    try:
        yield
    finally:
        if on_end is not None:
            _watch["ends"].remove(on_end)
        _state["defer"] -= 1
        if _state["defer"] == 0:
            _watch_stop()
            _stop_flag().value = 0
            if found is not None:
                _restore(found)
    check()
