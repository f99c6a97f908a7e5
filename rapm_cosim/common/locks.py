"""Directory locks: :class:`DirLock` makes a directory belong to one process at a time:
an ``fcntl`` lock on ``<dir>/.rapm-cosim.lock``, whose content names the holder (pid, start
time, command). The kernel releases the lock when its holder dies, so a lock file left by a
dead process is simply taken over (:attr:`DirLock.stale` then names the dead holder).
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import fcntl
import json
import os
import stat
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from rapm_cosim.common.atomic import current_umask, refuse_link
from rapm_cosim.common.errors import BusyError, RefusedError

__all__ = ["LOCK_NAME", "DirLock", "locked"]

LOCK_NAME = ".rapm-cosim.lock"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _describe_holder(info: dict[str, Any]) -> str:
    parts = [f"pid {info.get('pid', '?')}"]
    if info.get("started"):
        parts.append(f"started {info['started']}")
    if info.get("command"):
        parts.append(f"command {info['command']!r}")
    return ", ".join(parts)


class DirLock:
    """An exclusive lock on a directory (``<dir>/.rapm-cosim.lock``), for one process.

    ``wait=None`` refuses at once when another process holds it (:class:`BusyError`
    naming the holder's pid and start time); ``wait=seconds`` waits up to that long first.
    The directory is created if needed. Use as a context manager; the lock file is removed
    on release.
    """

    def __init__(self, directory: str | Path, purpose: str = "run", wait: float | None = None) -> None:
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self.purpose = purpose
        self.wait = wait
        self.stale: str | None = None  # the dead holder whose lock was taken over
        self._file: IO[str] | None = None

    def acquire(self) -> DirLock:
        self.directory.mkdir(parents=True, exist_ok=True)
        deadline = None if self.wait is None else time.monotonic() + self.wait
        while True:
            f = self._open()
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                f.seek(0)
                holder = _read_holder(f.read())
                f.close()
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                if deadline is not None and time.monotonic() < deadline:
                    time.sleep(0.2)
                    continue
                raise BusyError(str(self.directory), _describe_holder(holder),
                                f"{self.directory} is in use by another {holder.get('purpose', 'run')} "
                                f"({_describe_holder(holder)}); wait for it to finish or choose another "
                                "directory") from None
            # the file we locked must still be the one at the path (not unlinked by a releaser)
            try:
                same = os.path.samestat(os.fstat(f.fileno()), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:
                f.close()
                continue
            f.seek(0)
            old = _read_holder(f.read())
            if old.get("pid") and old.get("pid") != os.getpid():
                self.stale = _describe_holder(old) + (" (dead)" if not _pid_alive(int(old["pid"])) else "")
            f.seek(0)
            f.truncate()
            f.write(json.dumps({"pid": os.getpid(), "purpose": self.purpose,
                                "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                                "command": " ".join(sys.argv)[:300]}))
            f.flush()
            self._file = f
            return self

    def _open(self) -> IO[str]:
        """The lock file, created if needed, never through a symbolic link (``O_NOFOLLOW``)
        and only if it is a regular file (:class:`RefusedError` otherwise)."""
        flags = (os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
                 | getattr(os, "O_NONBLOCK", 0))
        try:
            fd = os.open(self.path, flags, 0o666 & ~current_umask())
        except OSError as exc:
            refuse_link(self.path, exc)
            if exc.errno == errno.ENXIO:
                raise RefusedError(f"{self.path}: exists and is not a regular file") from None
            raise
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise RefusedError(f"{self.path}: exists and is not a regular file; remove it or choose "
                               "another folder")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "a+")

    def release(self) -> None:
        f = self._file
        if f is None:
            return
        self._file = None
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with contextlib.suppress(OSError):
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
        f.close()

    def __enter__(self) -> DirLock:
        return self if self._file is not None else self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _read_holder(text: str) -> dict[str, Any]:
    try:
        info = json.loads(text)
    except ValueError:
        return {}
    return info if isinstance(info, dict) else {}


@contextlib.contextmanager
def locked(directory: str | Path, purpose: str = "run", wait: float | None = None) -> Iterator[DirLock]:
    """``with locked(dir):`` — a :class:`DirLock` held for the block."""
    lock = DirLock(directory, purpose, wait)
    with lock:
        yield lock
