"""Reading files under limits: the bounds of reading (:class:`Limits`), a regular file
read under a byte limit (:func:`read_bounded`: device files, FIFOs and directories are
refused) and the identity of one version of a file (:func:`file_version`, for caches).

The limits have defaults and can be raised by environment variables:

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
compressed size). The archive checks are in :mod:`rapm_cosim.common.archives`.
"""

from __future__ import annotations

import dataclasses
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import LimitError

__all__ = ["MiB", "Limits", "exceeded", "file_version", "limits", "plain_number", "read_bounded"]

MiB = 1 << 20


# ------------------------------------------------------------------------------ limits
@dataclass(frozen=True)
class Limits:
    """The bounds of reading (see the module docstring for the environment variables)."""

    max_xml_bytes: int = 16 * MiB
    max_archive_bytes: int = 1024 * MiB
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


def exceeded(limit: str, what: str, found: str, value: float) -> LimitError:
    """The error of ``what`` (``found``) over the limit ``limit`` (``value``), naming its variable."""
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
            raise exceeded("max_xml_bytes", f"{path}", f"{st.st_size} bytes", limit)
        chunks = []
        total = 0
        while True:
            chunk = os.read(fd, min(1 << 16, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise exceeded("max_xml_bytes", f"{path}", f"more than {limit} bytes", limit)
        return b"".join(chunks)
    finally:
        os.close(fd)


def file_version(path: str | Path) -> tuple[Any, ...]:
    """The identity of one version of a file: its ``stat`` identity (device, inode, size,
    modification and change times); a rewritten or replaced file has another, and the names
    of one file (links, hard links such as ``check-swap --write-mapping`` makes) share one."""
    st = os.stat(path)
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)

