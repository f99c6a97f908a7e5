"""Writing files safely: :func:`atomic_output`, :func:`atomic_write_text` /
:func:`atomic_write_bytes` write a temporary file in the same directory, flushed, given the
umask's mode (:func:`apply_umask`), then renamed over the target (a reader sees the old or
the new file, never half of one); :func:`rewrite_in_place` replaces a file in the space it
holds (a full disk); :func:`open_output` opens an output without following a link.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from rapm_cosim.common.errors import RefusedError

__all__ = ["DISK_FULL", "apply_umask", "atomic_output", "atomic_write_bytes", "atomic_write_text", "current_umask",
           "open_output", "refuse_link", "rewrite_in_place"]


def current_umask() -> int:
    """The process's umask (read by setting it and setting it back), e.g. ``0o022``."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def apply_umask(path: str | Path) -> Path:
    """Give ``path`` the mode a plain ``open(path, "w")`` would: ``0o666`` less the umask.

    ``tempfile.mkstemp`` creates its file ``-rw-------`` whatever the umask, so a file
    written through a temporary file and renamed into place would be unreadable to others
    in a shared folder."""
    p = Path(path)
    os.chmod(p, 0o666 & ~current_umask())
    return p


@contextlib.contextmanager
def atomic_output(path: str | Path, durable: bool = True) -> Iterator[Path]:
    """A temporary path in ``path``'s directory to write to; on success it is flushed to disk
    (``durable``: fsync, so it survives a power loss too), given the umask's mode and renamed
    over ``path`` (a reader sees the old or the new file, never half of one); on an
    exception it is removed and ``path`` is left as it was."""
    path = Path(path)
    # mkstemp creates with O_EXCL | O_NOFOLLOW; its descriptor stays open to check, before
    # the rename, that the path still names the file created (not a link put in its place)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:  # name the target, not a temporary file the user never asked for
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        yield Path(tmp)
        if not os.path.samestat(os.fstat(fd), os.lstat(tmp)):
            raise RefusedError(f"{path}: the temporary file written was replaced by another process")
        if durable:
            os.fsync(fd)
        os.fchmod(fd, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            # a failed write names no file (the disk is full): name the target
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    finally:
        os.close(fd)


#: the errors of a full disk or of the file-size limit
DISK_FULL = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)


def rewrite_in_place(path: str | Path, data: bytes) -> bool:
    """Overwrite the regular file ``path`` with ``data`` in the space it already holds: for a
    status that must replace an earlier one when the disk is full and :func:`atomic_output`
    cannot create its temporary file. Only when ``data`` fits in the blocks the file has (so
    the write needs no new space and cannot stop half-way); never through a link. True if
    written, False if it does not fit or ``path`` is not such a file."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return False
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or len(data) > st.st_blocks * 512:
            return False
        os.pwrite(fd, data, 0)
        os.ftruncate(fd, len(data))
        os.fsync(fd)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def refuse_link(path: Path, exc: OSError) -> None:
    """Refuse (:class:`RefusedError`) when ``exc`` says ``path`` is a symbolic link (``O_NOFOLLOW``)."""
    if exc.errno == errno.ELOOP:
        raise RefusedError(f"{path}: is a symbolic link; only files this program creates are written "
                           "(remove it or choose another folder)") from None


def open_output(path: str | Path) -> IO[str]:
    """``path`` opened for writing text (created or truncated), without following a symbolic
    link (``O_NOFOLLOW``: refused, :class:`RefusedError`) and only if it is a regular file
    (a FIFO or a device is refused without blocking)."""
    p = Path(path)
    flags = (os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
             | getattr(os, "O_NONBLOCK", 0))
    try:
        fd = os.open(p, flags, 0o666)
    except OSError as exc:
        refuse_link(p, exc)
        if exc.errno == errno.ENXIO:  # a FIFO without a reader
            raise RefusedError(f"{p}: exists and is not a regular file") from None
        raise
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise RefusedError(f"{p}: exists and is not a regular file")
        os.set_blocking(fd, True)
        os.ftruncate(fd, 0)
        return os.fdopen(fd, "w", newline="")
    except BaseException:
        os.close(fd)
        raise


def atomic_write_bytes(path: str | Path, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_output`."""
    with atomic_output(path, durable) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | Path, text: str, durable: bool = True) -> None:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"), durable)
