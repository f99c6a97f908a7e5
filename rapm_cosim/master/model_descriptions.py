"""Model descriptions read once per FMU file version and process.

fmpy's ``read_model_description(path, validate=True)`` unzips the FMU, parses and validates
its ``modelDescription.xml``: 7 ms for one of the shipped FMUs, three per run. A batch of
study runs with kept instances read the same three files at every run (cProfile of
benchmarks/bench_studies.py's FMU runs: a fifth of their setup). :func:`read_validated`
keeps the result per file version, keyed by the file's resolved path and its ``stat``
identity (device, inode, size, modification and change times), so a rewritten or replaced
FMU is read again.

The :class:`fmpy.model_description.ModelDescription` returned is shared between callers:
it must be treated as read-only (the master never modifies one).
"""

from __future__ import annotations

import collections
import os
import threading
from pathlib import Path
from typing import Any

from rapm_cosim.common.files import file_version

#: how many file versions are kept (least recently used dropped first)
MAX_ENTRIES = 64

_LOCK = threading.Lock()
_CACHE: collections.OrderedDict[tuple[Any, ...], Any] = collections.OrderedDict()


def read_validated(path: str | Path) -> Any:
    """``fmpy.read_model_description(path, validate=True)``, read once per file version."""
    from fmpy import read_model_description

    key = file_version(path)
    with _LOCK:
        md = _CACHE.get(key)
        if md is not None:
            _CACHE.move_to_end(key)
            return md
    problem = identity_problem(path)
    if problem is not None:
        raise ValueError(problem)
    md = read_model_description(str(path), validate=True)
    with _LOCK:
        _CACHE[key] = md
        while len(_CACHE) > MAX_ENTRIES:
            _CACHE.popitem(last=False)
    return md


#: the ``fmiVersion`` values of the standards this master implements
FMI_VERSIONS = ("1.0", "2.0", "3.0")


def identity_problem(path: str | Path) -> str | None:
    """What fmpy's reading lets through or reports without a name, in ``modelDescription.xml``
    of the FMU ``path`` (an archive or an extracted folder): an ``fmiVersion`` other than
    :data:`FMI_VERSIONS` (a 3.1 would be run as 3.0), and in FMI 3.0 a ``valueReference``
    held by two variables (fmpy failed with a bare ``1``; FMI 3.0 has no aliases). None: none."""
    import xml.etree.ElementTree as ET
    import zipfile

    from rapm_cosim.common.files import read_bounded, read_member

    p = Path(path)
    where = f"{p.name}/modelDescription.xml"
    try:
        if p.is_dir():
            data = read_bounded(p / "modelDescription.xml", what="modelDescription.xml")
        else:
            with zipfile.ZipFile(p) as zf:
                data = read_member(zf, "modelDescription.xml", where)
        root = ET.fromstring(data)
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None  # fmpy's reading names these
    version = root.get("fmiVersion")
    if version not in FMI_VERSIONS:
        return f"{where}: fmiVersion {version!r} is not one of {', '.join(FMI_VERSIONS)}"
    if version == "3.0":
        seen: dict[str, str] = {}
        variables = root.find("ModelVariables")
        for var in variables if variables is not None else ():
            vr, name = var.get("valueReference"), str(var.get("name"))
            if vr is None:
                continue
            if vr in seen:
                return (f"{where}: valueReference {vr} is held by both {seen[vr]!r} and {name!r} "
                        "(FMI 3.0: one variable per valueReference)")
            seen[vr] = name
    return None


def binary_problem(name: str, path: str | Path, md: Any) -> str | None:
    """Why the co-simulation FMU ``path`` cannot be loaded on this platform (it has no
    ``binaries/<platform>/<modelIdentifier><ext>``, or it is not a regular file), or None;
    checked before a run starts so that a damaged FMU is refused with nothing written."""
    import zipfile

    from fmpy import platform, platform_tuple, sharedLibraryExtension

    identifier = md.coSimulation.modelIdentifier
    folder = platform_tuple if str(md.fmiVersion).startswith("3.") else platform  # FMI 3.0: x86_64-linux
    member = f"binaries/{folder}/{identifier}{sharedLibraryExtension}"
    p = Path(path)
    if p.is_dir():
        names = {str(f.relative_to(p)).replace(os.sep, "/") for f in p.rglob("*") if f.is_file()}
    else:
        try:
            with zipfile.ZipFile(p) as zf:
                names = {i.filename for i in zf.infolist() if not i.is_dir()}
        except (OSError, zipfile.BadZipFile) as exc:
            return f"component {name!r}: {p.name}: cannot read the archive: {exc}"
    if member in names:
        return None
    platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
    has = f"it has binaries for {', '.join(platforms)}" if platforms else "it has no binaries"
    return (f"component {name!r}: {p.name} has no binary for this platform ({member}; {has}): the FMU "
            "cannot be loaded here; rebuild or export it for this platform")


def clear() -> None:
    """Forget every model description read."""
    with _LOCK:
        _CACHE.clear()
