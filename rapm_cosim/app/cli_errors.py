"""How the command line tells a failure: the message (in the command line's terms) and the exit
code of a command that ended with an exception, and the refusals of an ``--out`` where
nothing can be written, made before any work."""

from __future__ import annotations

import errno
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from rapm_cosim.common.errors import Arg, ParameterError, RapmError, api_word


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def _failure(exc: Exception) -> int:
    """The message and exit code of a command that ended with ``exc``."""
    if isinstance(exc, RapmError):
        _say(f"error: {cli_terms(exc)}")
        return 2
    if isinstance(exc, OSError):
        if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):  # the run failed, the input was fine
            _say(f"error: the disk is full: {exc.filename or '?'} ({exc.strerror or exc})")
            return 1
        _say(f"error: {_os_error_text(exc)}")
        return 2
    if isinstance(exc, MemoryError):
        _say("error: out of memory")
        return 1
    # a bug: still no traceback, but say what it was
    _say(f"error: internal error ({type(exc).__name__}: {exc}); please report it")
    return 1


#: an API keyword argument -> the command line's option
OPTIONS = {"stop_time": "--stop-time", "step": "--step", "substeps": "--substeps", "out": "--out",
           "params": "--param", "overwrite": "--overwrite", "renames": "--rename", "component": "--component",
           "system": "--system", "scenario": "--scenario"}
#: the ParameterError fields that are API keyword arguments, named as their options
_FIELDS = ("stop_time", "step", "substeps", "out", "params")


def cli_word(arg: Arg) -> str:
    """``arg`` as the command line names it: its option (``overwrite=True`` -> ``--overwrite``,
    ``params={'controller.h': 0.002}`` -> ``--param controller.h=0.002``, ``component=NAME`` ->
    ``--component NAME``); an argument the command line has no option for, as the API names it."""
    option = OPTIONS.get(arg.name)
    if option is None:
        return api_word(arg)
    if arg.how == "name":
        return option
    if arg.how == "omit":
        return f"leave {option} out"
    if arg.how == "another":
        return f"another {option}"
    if isinstance(arg.value, Mapping):  # params, renames: one option per entry
        return " ".join(f"{option} {key}={_value_text(v)}" for key, v in arg.value.items())
    if arg.value is True:  # a flag
        return option
    return f"{option} {_value_text(arg.value)}"


def _value_text(value: object) -> str:
    return value if isinstance(value, str) else repr(value)


def cli_terms(exc: BaseException) -> str:
    """The message of ``exc`` in the command line's terms: every argument of the call it names
    (:class:`~rapm_cosim.common.errors.Arg`) by :func:`cli_word`, and a ParameterError's
    field that is a keyword argument as its option (``stop_time`` -> ``--stop-time``)."""
    if isinstance(exc, ParameterError) and exc.field in _FIELDS:
        exc = ParameterError(OPTIONS[exc.field], exc.value, exc.allowed)
    return exc.render(cli_word) if isinstance(exc, RapmError) else str(exc)


def _refuse_empty_paths(argv: Sequence[str]) -> None:
    """``--out ''`` is refused (``Path('')`` would be the current folder)."""
    from rapm_cosim.common.errors import RefusedError

    items = list(argv)
    for i, item in enumerate(items):
        if (item == "--out" and i + 1 < len(items) and not items[i + 1].strip()) or item.strip() == "--out=":
            raise RefusedError("--out '': an empty path; name a folder or file (. for the current folder)")


def _refuse_unwritable(out: Path) -> None:
    """``--out`` where nothing can be written is refused before any work, naming the folder
    that refuses and why (``--out /proc/x``: /proc takes no new folder)."""
    import os
    import tempfile

    from rapm_cosim.common.errors import RefusedError

    probe = out.absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        if probe != out.absolute():  # a file on the way: out cannot be made under it
            raise RefusedError(f"--out {out}: {probe} is a file, not a folder; choose another --out")
        probe = probe.parent  # a file the command replaces (export's .ssp)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".rapm-write-test-", dir=probe))
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise RefusedError(f"--out {out}: cannot write there: creating a folder in {probe} fails ({reason}); "
                           "choose a writable place") from None


def _os_error_text(exc: OSError) -> str:
    """``path: reason`` (both paths of a rename) of an OSError."""
    reason = exc.strerror or str(exc)
    if exc.filename is not None and exc.filename2 is not None:
        return f"{exc.filename} -> {exc.filename2}: {reason}"
    if exc.filename is not None:
        return f"{exc.filename}: {reason}"
    return reason
