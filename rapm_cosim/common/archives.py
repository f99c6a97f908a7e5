"""Zip archives (``.ssp``, ``.fmu``) under limits: :func:`check_zip` checks an archive's
member count, total uncompressed size and compression ratio before anything is extracted,
:func:`read_member` reads one member under a byte limit, :class:`ExtractionBudget` counts
the bytes one run extracts in all, and :func:`extract_bounded` extracts an archive.

zipfile stops reading a member at its declared size, so the declared sizes bound what is
extracted; :func:`extract_bounded` also counts the bytes it writes and stops at a cap (the
declared total the run's :class:`ExtractionBudget` counted), whatever the archive's headers
say. The limits are :class:`~rapm_cosim.common.reading.Limits`.
"""

from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path
from typing import IO

from rapm_cosim.common.errors import LimitError
from rapm_cosim.common.reading import Limits, MiB, exceeded, limits, plain_number

__all__ = ["CapReached", "ExtractionBudget", "check_zip", "check_zip_file", "copy_bounded", "extract_bounded",
           "over_cap", "read_member"]


def check_zip(zf: zipfile.ZipFile, where: str, lim: Limits | None = None) -> int:
    """Refuse an archive whose member count, total uncompressed size or compression ratio
    (of each member larger than 1 MiB, and of the whole archive once it holds more than
    1 MiB: many members of 1 MiB each) exceeds the limits, or that holds a member that is
    neither a regular file nor a folder (a symbolic link, a device: :class:`LimitError`
    naming the limit), before anything is read. Returns the total uncompressed size."""
    lim = lim or limits()
    infos = zf.infolist()
    if len(infos) > lim.max_archive_members:
        raise exceeded("max_archive_members", where, f"{len(infos)} members", lim.max_archive_members)
    total = 0
    packed = 0
    for info in infos:
        total += info.file_size
        packed += info.compress_size
        kind = stat.S_IFMT(info.external_attr >> 16) if info.create_system == 3 else 0
        if kind and kind not in (stat.S_IFREG, stat.S_IFDIR):
            raise LimitError("regular_file", "", f"{where}!/{info.filename}: not a regular file "
                             "(a symbolic link or a special file): only regular files are extracted")
        if info.file_size > MiB:
            ratio = info.file_size / max(info.compress_size, 1)
            if ratio > lim.max_compression_ratio:
                raise exceeded("max_compression_ratio", f"{where}!/{info.filename}",
                                f"{info.file_size} bytes from {info.compress_size} (ratio {ratio:.0f})",
                                lim.max_compression_ratio)
    if total > MiB:
        ratio = total / max(packed, 1)
        if ratio > lim.max_compression_ratio:
            raise exceeded("max_compression_ratio", where,
                            f"{total} bytes from {packed} in {len(infos)} members (ratio {ratio:.0f})",
                            lim.max_compression_ratio)
    if total > lim.max_archive_bytes:
        raise exceeded("max_archive_bytes", where, f"{total} bytes uncompressed", lim.max_archive_bytes)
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
            raise exceeded("max_xml_bytes", f"{name}!/modelDescription.xml", f"{info.file_size} bytes", lim)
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
            raise exceeded("max_archive_bytes", where, f"{self.used} bytes extracted by this run in all",
                            self.limit)


def read_member(zf: zipfile.ZipFile, name: str, where: str, limit: int | None = None) -> bytes:
    """One member of ``zf`` under a byte limit (default :attr:`Limits.max_xml_bytes`);
    KeyError if absent."""
    limit = limits().max_xml_bytes if limit is None else limit
    info = zf.getinfo(name)
    if info.file_size > limit:
        raise exceeded("max_xml_bytes", where, f"{info.file_size} bytes", limit)
    with zf.open(info) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise exceeded("max_xml_bytes", where, f"more than {limit} bytes", limit)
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
        return exceeded("max_archive_bytes", where, f"more than {cap} bytes extracted (at {member})", cap)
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

