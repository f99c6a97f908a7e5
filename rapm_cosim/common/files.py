"""Safe files: directory locks, atomic writes and bounded reading.

* :class:`DirLock` makes a directory belong to one process at a time: an ``fcntl`` lock
  on ``<dir>/.rapm-cosim.lock``, whose content names the holder (pid, start time,
  command). The kernel releases the lock when its holder dies, so a lock file left by a
  dead process is simply taken over (:attr:`DirLock.stale` then names the dead holder).
* :func:`atomic_output`, :func:`atomic_write_text` / :func:`atomic_write_bytes`: a
  temporary file in the same directory, flushed, given the umask's mode (:func:`apply_umask`),
  then renamed over the target (a reader sees the old or the new file, never half of one).
* :func:`read_bounded` reads a regular file under a byte limit (device files, FIFOs and
  directories are refused); :func:`check_zip` checks an archive's member count, total
  uncompressed size and compression ratio before anything is extracted;
  :func:`read_member` reads one member under a byte limit.

The limits (:class:`Limits`) have defaults and can be raised by environment variables:

============================  ==================================  ===========
limit                         environment variable                default
============================  ==================================  ===========
``max_xml_bytes``             ``RAPM_COSIM_MAX_XML_BYTES``        16 MiB
``max_archive_bytes``         ``RAPM_COSIM_MAX_ARCHIVE_BYTES``    1 GiB
``max_archive_members``       ``RAPM_COSIM_MAX_ARCHIVE_MEMBERS``  10000
``max_compression_ratio``     ``RAPM_COSIM_MAX_COMPRESSION_RATIO`` 200
============================  ==================================  ===========

``max_xml_bytes`` applies to every ``.ssd``, ``.ssv`` and XML member read;
``max_archive_bytes`` to the sum of the declared uncompressed sizes of an ``.ssp`` or
``.fmu``; ``max_compression_ratio`` to each member larger than 1 MiB (uncompressed size /
compressed size). zipfile stops reading a member at its declared size, so the declared
sizes bound what is extracted; :func:`extract_bounded` also counts the bytes it writes and
stops at a cap (the declared total the run's :class:`ExtractionBudget` counted), whatever
the archive's headers say.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import errno
import fcntl
import json
import os
import stat
import sys
import tempfile
import time
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from rapm_cosim.common.errors import BusyError, LimitError, RefusedError

__all__ = ["LOCK_NAME", "DirLock", "ExtractionBudget", "Limits", "atomic_write_bytes", "atomic_write_text",
           "CapReached", "check_zip", "copy_bounded", "extract_bounded", "limits", "over_cap", "open_output", "plain_number", "read_bounded", "read_member"]

LOCK_NAME = ".rapm-cosim.lock"
_MiB = 1 << 20


# ------------------------------------------------------------------------------ limits
@dataclass(frozen=True)
class Limits:
    """The bounds of reading (see the module docstring for the environment variables)."""

    max_xml_bytes: int = 16 * _MiB
    max_archive_bytes: int = 1024 * _MiB
    max_archive_members: int = 10_000
    max_compression_ratio: float = 200.0

    @staticmethod
    def env_name(limit: str) -> str:
        return f"RAPM_COSIM_{limit.upper()}"


def limits() -> Limits:
    """The limits in force: the defaults, raised or lowered by the environment variables."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(Limits):
        raw = os.environ.get(Limits.env_name(f.name))
        if raw is None or not raw.strip():
            continue
        try:
            v = float(raw)
        except ValueError:
            raise LimitError(f.name, Limits.env_name(f.name), f"{Limits.env_name(f.name)}={raw!r} "
                             "is not a number") from None
        if not v > 0:
            raise LimitError(f.name, Limits.env_name(f.name), f"{Limits.env_name(f.name)}={raw!r} must be > 0")
        values[f.name] = v if f.name == "max_compression_ratio" else int(v)
    return Limits(**values)


def plain_number(value: float) -> str:
    """``16777216``, ``200``, ``2.5``: a limit as written, never in exponent notation."""
    v = float(value)
    if v.is_integer():
        return str(int(v))
    return f"{v:f}".rstrip("0").rstrip(".")


def _exceeded(limit: str, what: str, found: str, value: float) -> LimitError:
    env = Limits.env_name(limit)
    return LimitError(limit, env, f"{what}: {found} exceeds the limit {limit} = {plain_number(value)} "
                      f"(raise it with the environment variable {env})")


# ------------------------------------------------------------------------------ reading
def read_bounded(path: str | Path, limit: int | None = None, what: str = "file") -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` (default
    :attr:`Limits.max_xml_bytes`); a device, FIFO, socket or directory is refused
    (:class:`LimitError` ``regular_file``) without reading it."""
    path = Path(path)
    limit = limits().max_xml_bytes if limit is None else limit
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a device file"
                    if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a regular file")
            raise LimitError("regular_file", "", f"{path}: {what} is {kind}: only regular files are read")
        if st.st_size > limit:
            raise _exceeded("max_xml_bytes", f"{path}", f"{st.st_size} bytes", limit)
        chunks = []
        total = 0
        while True:
            chunk = os.read(fd, min(1 << 16, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise _exceeded("max_xml_bytes", f"{path}", f"more than {limit} bytes", limit)
        return b"".join(chunks)
    finally:
        os.close(fd)


def check_zip(zf: zipfile.ZipFile, where: str, lim: Limits | None = None) -> int:
    """Refuse an archive whose member count, total uncompressed size or compression ratio
    (of each member larger than 1 MiB, and of the whole archive once it holds more than
    1 MiB: many members of 1 MiB each) exceeds the limits, or that holds a member that is
    neither a regular file nor a folder (a symbolic link, a device: :class:`LimitError`
    naming the limit), before anything is read. Returns the total uncompressed size."""
    lim = lim or limits()
    infos = zf.infolist()
    if len(infos) > lim.max_archive_members:
        raise _exceeded("max_archive_members", where, f"{len(infos)} members", lim.max_archive_members)
    total = 0
    packed = 0
    for info in infos:
        total += info.file_size
        packed += info.compress_size
        kind = stat.S_IFMT(info.external_attr >> 16) if info.create_system == 3 else 0
        if kind and kind not in (stat.S_IFREG, stat.S_IFDIR):
            raise LimitError("regular_file", "", f"{where}!/{info.filename}: not a regular file "
                             "(a symbolic link or a special file): only regular files are extracted")
        if info.file_size > _MiB:
            ratio = info.file_size / max(info.compress_size, 1)
            if ratio > lim.max_compression_ratio:
                raise _exceeded("max_compression_ratio", f"{where}!/{info.filename}",
                                f"{info.file_size} bytes from {info.compress_size} (ratio {ratio:.0f})",
                                lim.max_compression_ratio)
    if total > _MiB:
        ratio = total / max(packed, 1)
        if ratio > lim.max_compression_ratio:
            raise _exceeded("max_compression_ratio", where,
                            f"{total} bytes from {packed} in {len(infos)} members (ratio {ratio:.0f})",
                            lim.max_compression_ratio)
    if total > lim.max_archive_bytes:
        raise _exceeded("max_archive_bytes", where, f"{total} bytes uncompressed", lim.max_archive_bytes)
    return total


def check_zip_file(path: str | Path, what: str = "archive", where: str | None = None) -> int:
    """:func:`check_zip` on the file ``path`` (a regular file; a bad zip is left to the
    caller), and its ``modelDescription.xml``, if any, under :attr:`Limits.max_xml_bytes`;
    returns its total uncompressed size (0 if it cannot be opened). ``where`` names the
    file in messages (default: ``path``; e.g. ``x.ssp!/resources/a.fmu`` for a copy)."""
    p = Path(path)
    name = where or str(p)
    try:
        st = p.stat()
    except OSError:
        return 0  # the caller reports a missing file
    if not stat.S_ISREG(st.st_mode):
        raise LimitError("regular_file", "", f"{name}: {what} is not a regular file")
    try:
        zf = zipfile.ZipFile(p)
    except (OSError, zipfile.BadZipFile):
        return 0
    with zf:
        total = check_zip(zf, name)
        try:
            info = zf.getinfo("modelDescription.xml")
        except KeyError:
            return total
        lim = limits().max_xml_bytes
        if info.file_size > lim:  # an FMU's model description is XML like the others
            raise _exceeded("max_xml_bytes", f"{name}!/modelDescription.xml", f"{info.file_size} bytes", lim)
        return total


class ExtractionBudget:
    """The bytes one run may extract in all (its FMUs, those of an ``.ssp`` and the
    archive members), :attr:`Limits.max_archive_bytes` in total: each archive is under
    the limit by :func:`check_zip`, and so is their sum."""

    def __init__(self, lim: Limits | None = None) -> None:
        self.limit = (lim or limits()).max_archive_bytes
        self.used = 0

    def add(self, nbytes: int, where: str) -> None:
        self.used += int(nbytes)
        if self.used > self.limit:
            raise _exceeded("max_archive_bytes", where, f"{self.used} bytes extracted by this run in all",
                            self.limit)


def read_member(zf: zipfile.ZipFile, name: str, where: str, limit: int | None = None) -> bytes:
    """One member of ``zf`` under a byte limit (default :attr:`Limits.max_xml_bytes`);
    KeyError if absent."""
    limit = limits().max_xml_bytes if limit is None else limit
    info = zf.getinfo(name)
    if info.file_size > limit:
        raise _exceeded("max_xml_bytes", where, f"{info.file_size} bytes", limit)
    with zf.open(info) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise _exceeded("max_xml_bytes", where, f"more than {limit} bytes", limit)
    return data


#: bytes copied between two checks of the extraction budget
_CHUNK = 1 << 20


class CapReached(Exception):
    """The copy reached its cap (the caller names the archive and the limit)."""


def copy_bounded(src: IO[bytes], dst: IO[bytes], limit: int, written: int = 0) -> int:
    """Copy ``src`` to ``dst`` in chunks, counting the bytes written: ``written`` (bytes
    already written by the same extraction) plus this copy never exceed ``limit``; the chunk
    that would is not written (``CapReached``). Returns the new total. CPython's zipfile stops
    a member at the size its central directory declares, so this is the second line: it
    holds whatever the archive's headers say."""
    while True:
        chunk = src.read(min(_CHUNK, limit - written + 1))
        if not chunk:
            return written
        written += len(chunk)
        if written > limit:
            raise CapReached
        dst.write(chunk)


def over_cap(where: str, member: str, cap: int, lim: Limits) -> LimitError:
    """The error of an extraction stopped at ``cap`` bytes (at ``member``)."""
    if cap >= lim.max_archive_bytes:
        return _exceeded("max_archive_bytes", where, f"more than {cap} bytes extracted (at {member})", cap)
    return LimitError("max_archive_bytes", Limits.env_name("max_archive_bytes"),
                      f"{where}: more than the {cap} bytes its headers declare extracted (at {member}): an archive "
                      "whose data is longer than it declares is refused (a run extracts at most max_archive_bytes "
                      f"= {plain_number(lim.max_archive_bytes)} in all)")


def extract_bounded(archive: str | Path, dest: str | Path, limit: int | None = None,
                    where: str | None = None) -> Path:
    """Extract the zip ``archive`` into the folder ``dest`` (created), checked by
    :func:`check_zip` first and the bytes written counted as they stream: at most ``limit``
    (default and at most :attr:`Limits.max_archive_bytes`) in all, else :class:`LimitError`
    naming ``where`` (default: the archive) and the cap. Member names with ``\\``, ``:``, a
    leading ``/`` or a ``..`` part are refused (fmpy's rules, and no way out of ``dest``).
    The caller removes ``dest`` on an error."""
    lim = limits()
    cap = lim.max_archive_bytes if limit is None else min(int(limit), lim.max_archive_bytes)
    where = where or str(archive)
    dest = Path(dest)
    written = 0
    with zipfile.ZipFile(archive) as zf:
        check_zip(zf, where, lim)
        dest.mkdir(parents=True, exist_ok=True)
        for info in zf.infolist():
            name = info.filename
            parts = name.split("/")
            if "\\" in name or ":" in name or name.startswith("/") or ".." in parts:
                raise LimitError("member_name", "", f"{where}!/{name}: a member name with '\\', ':', a leading "
                                 "'/' or a '..' part is not extracted")
            target = dest.joinpath(*(p for p in parts if p not in ("", ".")))
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0),
                         0o666)
            try:
                with os.fdopen(fd, "wb") as dst, zf.open(info) as src:
                    written = copy_bounded(src, dst, cap, written)
            except CapReached:
                raise over_cap(where, name, cap, lim) from None
    return dest


# ------------------------------------------------------------------------------ writing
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


def _refuse_link(path: Path, exc: OSError) -> None:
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
        _refuse_link(p, exc)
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


# ------------------------------------------------------------------------------ locks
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
            _refuse_link(self.path, exc)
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


# ------------------------------------------------------------------------------ outputs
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
        raise RefusedError(f"{d}: exists and is not a directory; choose another output folder")
    lock = DirLock(d, purpose).acquire()
    try:
        for name in files:
            p = d / name
            if not os.path.lexists(p):
                continue
            if not stat.S_ISREG(os.lstat(p).st_mode):
                raise RefusedError(f"{p}: exists and is not a regular file (a symbolic link, a folder or a "
                                   "special file); remove it or choose another output folder")
            if not overwrite:
                raise RefusedError(f"{d} holds an earlier result ({_describe_result(d, name)}); pass "
                                   "overwrite=True to replace it, or choose another output folder")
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


def file_version(path: str | Path) -> tuple[Any, ...]:
    """The identity of one version of a file: its ``stat`` identity (device, inode, size,
    modification and change times); a rewritten or replaced file has another, and the names
    of one file (links, hard links such as ``check-swap --write-mapping`` makes) share one."""
    st = os.stat(path)
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def now_iso() -> str:
    """The local time, ISO 8601 to the second, with the offset."""
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")
