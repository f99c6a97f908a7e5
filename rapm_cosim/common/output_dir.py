"""The output folder of a run: :func:`prepare_output_dir` locks it and refuses one that
holds an earlier result (:data:`RESULT_FILES`); :func:`now_iso` is the time stamp a run's
files carry.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import stat
from pathlib import Path

from rapm_cosim.common.errors import ANOTHER_OUT, OVERWRITE, LimitError, Message, RefusedError
from rapm_cosim.common.locks import DirLock
from rapm_cosim.common.reading import read_bounded

__all__ = ["RESULT_FILES", "now_iso", "prepare_output_dir"]


#: the files whose presence means a folder holds an earlier result
RESULT_FILES = ("results.csv", "metrics.json", "comparison.md")


def prepare_output_dir(directory: str | Path, *, overwrite: bool = False, purpose: str = "run",
                       files: tuple[str, ...] = RESULT_FILES) -> DirLock:
    """Lock ``directory`` for one run (created if needed) and check that it does not hold an
    earlier result; returns the held :class:`DirLock` (release it when the run ends).

    Refuses (:class:`~rapm_cosim.common.errors.RefusedError`, before anything is written):
    a path that exists and is not a directory, a result file that is not a regular file,
    and, without ``overwrite``, a folder holding one of ``files``. With ``overwrite`` the
    earlier ``metrics.json`` is removed first, so it never describes the new results.
    """
    d = Path(directory)
    if not str(directory).strip():
        raise RefusedError("--out '': an empty path; name a folder (. for the current one)")
    if d.exists() and not d.is_dir():
        raise RefusedError(Message(f"{d}: exists and is not a directory; choose ", ANOTHER_OUT))
    lock = DirLock(d, purpose).acquire()
    try:
        for name in files:
            p = d / name
            if not os.path.lexists(p):
                continue
            if not stat.S_ISREG(os.lstat(p).st_mode):
                raise RefusedError(Message(f"{p}: exists and is not a regular file (a symbolic link, a folder or a "
                                           "special file); remove it or choose ", ANOTHER_OUT))
            if not overwrite:
                raise RefusedError(Message(f"{d} holds an earlier result ({_describe_result(d, name)}); pass ",
                                           OVERWRITE, " to replace it, or choose ", ANOTHER_OUT))
        if overwrite:
            for name in files:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(d / name)
    except BaseException:
        lock.release()
        raise
    return lock


def _describe_result(d: Path, name: str) -> str:
    try:
        info = json.loads(read_bounded(d / "metrics.json", 1 << 20))
    except (OSError, ValueError, LimitError):
        return name
    if not isinstance(info, dict):
        return name
    status = info.get("status") or ("completed" if info.get("completed") else "failed")
    ended = info.get("end_time")
    return f"{name}, status {status}" + (f", ended {ended}" if ended else "")


def now_iso() -> str:
    """The local time, ISO 8601 to the second, with the offset."""
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")
