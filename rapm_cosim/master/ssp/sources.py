"""Where the files of an SSP system are: the sources an ``.ssd`` names relative to it
(:func:`relative_source`, :func:`contained_source`; URIs and absolute paths refused) or
members of an ``.ssp`` (:class:`_Place`, where a description was read from), and the FMU of
a component (:func:`fmu_file`, :func:`fmu_where`, :func:`materialize_fmu`, :func:`check_fmu`).
"""

from __future__ import annotations

import os
import posixpath
import re
import tempfile
import urllib.parse
import zipfile
from pathlib import Path

from rapm_cosim.common.archives import CapReached, check_zip, check_zip_file, copy_bounded, over_cap, read_member
from rapm_cosim.common.reading import limits
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.ssp.documents import _read_file
from rapm_cosim.master.ssp.model import Component, SystemDescription

__all__ = ["check_fmu", "component_origin", "contained_source", "fmu_file", "fmu_where", "materialize_fmu", "relative_source"]


class _Place:
    """Where a system description was read from: how its sources load, and what its
    components' ``origin``/``archive_dir`` are."""

    def __init__(self, file: str, origin: Path, archive_dir: str | None, zf: zipfile.ZipFile | None,
                 chain: tuple[str, ...] = ()) -> None:
        self.file = file
        self.origin = origin
        self.archive_dir = archive_dir
        self.zf = zf
        self.chain = chain + (file,)  # the descriptions that led here (a loop is refused)

    def load(self, source: str, element: str, what: str = "parameter file") -> tuple[str, bytes]:
        """``(where, bytes)`` of the file ``source`` names, relative to this description."""
        if self.zf is None:
            file = relative_source(source, self.origin.parent, self.file, element)
            return str(file), _read_file(file, what)
        _refuse_uri(source, self.file, element)
        member = _archive_member(source, self.archive_dir or "")
        where = f"{self.origin}!/{member}"
        try:
            return where, read_member(self.zf, member, where)
        except KeyError:
            raise SspError(where, "file", "not in the archive") from None

    def nested(self, source: str, element: str) -> _Place:
        """The place of the ``.ssd`` ``source`` names (a component of type x-ssp-definition)."""
        if self.zf is None:
            file = relative_source(source, self.origin.parent, self.file, element)
            return _Place(str(file), file, None, None, self.chain)
        _refuse_uri(source, self.file, element)
        member = _archive_member(source, self.archive_dir or "")
        return _Place(f"{self.origin}!/{member}", self.origin, posixpath.dirname(member), self.zf, self.chain)


def _is_uri(source: str) -> bool:
    scheme = urllib.parse.urlsplit(source).scheme
    return len(scheme) > 1  # a one-letter "scheme" is a Windows drive letter


def _refuse_uri(source: str, file: str, element: str) -> None:
    if _is_uri(source):
        # file: too: a URI names a file anywhere, outside the archive or the .ssd's folder
        parts = urllib.parse.urlsplit(source)
        raise SspError(file, element, f"a URI (scheme {parts.scheme!r}) is not supported: give the "
                       "path relative to the .ssd (or to the archive's SystemStructure.ssd)")


def relative_source(source: str, folder: Path, file: str, element: str) -> Path:
    """The file ``source`` names relative to ``folder`` (the ``.ssd``'s) as written, ``../``
    and symbolic links included (SSP's relative URIs), resolved: what the master reads of a
    system on disk (its FMUs, ``.ssv``, ``.ssm``, nested ``.ssd`` and ``.ssp`` files). A URI
    (``file:`` included) or an absolute path raises :class:`SspError` naming ``file``,
    ``element`` and the rule. (An ``.ssp`` stays closed: :func:`materialize_fmu` reads only
    its members.)"""
    _refuse_uri(source, file, element)
    if Path(source).is_absolute() or source.startswith("/"):
        raise SspError(file, element, f"{source!r} is an absolute path: give the path relative to the "
                       ".ssd's folder (../ is allowed)")
    return (folder.resolve() / source).resolve()


def contained_source(source: str, folder: Path, file: str, element: str) -> Path:
    """The file ``source`` names, relative to ``folder`` (the ``.ssd``'s), resolved (symbolic
    links followed) and inside ``folder``; a URI (``file:`` included) or a path that resolves
    outside the folder (``../x.fmu``, an absolute path elsewhere, a link inside the folder to
    a file outside it) raises :class:`SspError` naming ``file``, ``element`` and the rule.

    What copies or packs a system's files (export, the studies) takes its sources through
    here: it copies only the files the system is shipped with. (The master itself reads a
    system on disk through :func:`relative_source`, ``../`` included.)"""
    _refuse_uri(source, file, element)
    base = folder.resolve()
    target = (base / source).resolve()  # an absolute source replaces base
    if not target.is_relative_to(base):
        via = " through a symbolic link" if Path(os.path.normpath(base / source)).is_relative_to(base) else ""
        raise SspError(file, element, f"resolves to {target}{via}, outside the .ssd's folder {base}: "
                       "a system reads only files inside its folder (put the FMU there, e.g. with "
                       "check-swap --write-mapping, which links them beside the .ssd, or pack the "
                       "system as an .ssp with export)")
    return target


def _archive_member(source: str, base: str) -> str:
    member = posixpath.normpath(posixpath.join(base, source))
    if member.startswith("../") or member == "..":
        raise SspError(source, "source", "points outside the archive")
    return member


def component_origin(system: SystemDescription, comp: Component) -> tuple[Path | None, str | None]:
    """``(origin, archive_dir)`` that ``comp``'s source is relative to: the component's own
    (a component of a nested ``.ssd``/``.ssp``), else the system's."""
    if comp.origin is not None:
        return comp.origin, comp.archive_dir
    return system.origin, system.archive_dir


def fmu_file(system: SystemDescription, comp: Component, within: Path | None = None) -> Path | None:
    """The file on disk ``comp``'s source names, resolved as the master resolves it (relative
    to the description that holds the component, a nested ``.ssd``'s own, ``../`` included; a
    system made in Python: the path as given), or None: inside an ``.ssp`` (see
    :func:`fmu_where`), or a source the master refuses (a URI, an absolute path in an ``.ssd``).

    ``within`` (what copies or packs a system's files): the file must be inside that folder
    once links are resolved (:func:`contained_source`'s rule; :class:`SspError` otherwise)."""
    origin, archive_dir = component_origin(system, comp)
    if archive_dir is not None:
        return None
    if origin is None:
        return Path(comp.source)
    element = f'<ssd:Component name="{comp.name}" source="{comp.source}">'
    if within is not None:
        found = relative_source(comp.source, origin.parent, str(origin), element)
        return contained_source(str(found), within, str(origin), element)
    try:
        return relative_source(comp.source, origin.parent, str(origin), element)
    except SspError:
        return None


def fmu_where(system: SystemDescription, comp: Component) -> str | None:
    """``archive.ssp!/member`` for a component whose FMU is inside an ``.ssp`` (None otherwise):
    how messages and ``metrics.json`` name it."""
    origin, archive_dir = component_origin(system, comp)
    if origin is None or archive_dir is None or _is_uri(comp.source):
        return None
    if comp.origin is None:  # the top-level description's: the source as written
        return f"{origin}!/{comp.source}"
    return f"{origin}!/{posixpath.normpath(posixpath.join(archive_dir, comp.source))}"


def materialize_fmu(system: SystemDescription, component: str, dest_dir: Path) -> Path:
    """A path on disk to ``component``'s FMU.

    A source in a ``.ssd`` is resolved relative to the ``.ssd`` as written, ``../`` included
    (:func:`relative_source`; a URI is refused, ``file:`` included, in an ``.ssp`` as in an
    ``.ssd``, and an absolute path); a system made in Python (no ``origin``) names its FMUs as it likes; a
    source inside an ``.ssp`` is extracted into a new directory under ``dest_dir`` (keeping
    its file name, which the FMU swap messages show).
    Raises :class:`SspError` if the FMU cannot be found.
    """
    comp = system.component(component)
    origin, archive_dir = component_origin(system, comp)
    element = f'<ssd:Component name="{component}" source="{comp.source}">'
    _refuse_uri(comp.source, str(origin or "<system>"), element)
    if archive_dir is not None and origin is not None:
        member = _archive_member(comp.source, archive_dir)
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", component)
        target = Path(tempfile.mkdtemp(prefix=f"ssp_{safe}_", dir=dest_dir)) / posixpath.basename(
            member
        )
        try:
            with zipfile.ZipFile(origin) as zf:
                lim = limits()
                check_zip(zf, str(origin), lim)
                declared = min(zf.getinfo(member).file_size, lim.max_archive_bytes)
                with zf.open(member) as src, target.open("wb") as dst:
                    copy_bounded(src, dst, declared)  # the bytes written, whatever the headers say
        except CapReached:
            target.unlink(missing_ok=True)
            raise over_cap(str(origin), member, declared, lim) from None
        except KeyError:
            raise SspError(
                f"{origin}!/{member}",
                f'<ssd:Component name="{component}">',
                "FMU not in the archive",
            ) from None
        check_fmu(target, where=f"{origin}!/{member}")  # the archive's name, not the copy's
        return target
    if origin is not None:  # a file on disk: relative to it, as written
        path = relative_source(comp.source, origin.parent, str(origin), element)
    else:  # a system made in Python (the shipped systems): its paths as given
        path = Path(comp.source)
    if not path.is_file():
        raise SspError(
            str(origin or "<system>"), element,
            f"FMU {path} " + ("is a directory, not an .fmu file" if path.is_dir() else "does not exist"),
        )
    check_fmu(path)
    return path


def check_fmu(path: str | Path, what: str = "FMU", where: str | None = None) -> int:
    """Refuse an FMU that is not a regular file or whose archive exceeds the reading limits
    (:class:`~rapm_cosim.common.errors.LimitError` naming the limit, and the FMU as ``where``,
    default ``path``), before fmpy opens it; returns its total uncompressed size."""
    return check_zip_file(path, what, where)
