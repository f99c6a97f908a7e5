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

Lenient reading (:func:`read_lenient`): a modelDescription that fails fmpy's strict
validation only for problems that cannot change what the master does with it
(:data:`HARMLESS`, docs/cosimulation.md "Lenient reading") is read without validation and
its problems returned, for the caller to warn about; any other problem (the XML schema, a
duplicate value reference, a missing start value, an undefined unit, ...) is raised as fmpy
raises it. A variable name declared twice is harmless only while the run neither sets,
connects nor records it: the caller refuses a run that does (:func:`duplicate_names`).
"""

from __future__ import annotations

import collections
import os
import re
import threading
from pathlib import Path
from typing import Any

from rapm_cosim.common.reading import file_version

#: how many file versions are kept (least recently used dropped first)
MAX_ENTRIES = 64

_LOCK = threading.Lock()
_CACHE: collections.OrderedDict[tuple[Any, ...], Any] = collections.OrderedDict()


def _cached(key: tuple[Any, ...], read: Any) -> Any:
    """The model description cached under ``key`` (a file version), else ``read()``, kept."""
    with _LOCK:
        md = _CACHE.get(key)
        if md is not None:
            _CACHE.move_to_end(key)
            return md
    md = read()
    with _LOCK:
        _CACHE[key] = md
        while len(_CACHE) > MAX_ENTRIES:
            _CACHE.popitem(last=False)
    return md


def read_validated(path: str | Path) -> Any:
    """``fmpy.read_model_description(path, validate=True)``, read once per file version."""
    from fmpy import read_model_description

    def read() -> Any:
        problem = identity_problem(path)
        if problem is not None:
            raise ValueError(problem)
        return read_model_description(str(path), validate=True)

    return _cached(file_version(path), read)


def read_unvalidated(path: str | Path) -> Any:
    """``fmpy.read_model_description(path, validate=False)``, read once per file version
    (``describe`` and the run's unit lookup read any FMU; the master reads so only what
    :func:`read_lenient` lets through)."""
    from fmpy import read_model_description

    return _cached(("unvalidated", *file_version(path)), lambda: read_model_description(str(path), validate=False))


#: fmpy's validation problems the master can run with, and why each is harmless: (pattern of
#: fmpy's message, the reason given in the warning)
HARMLESS: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r'^The variable ".*" \(line \d+\) is of type (Integer|Boolean|Enumeration|String) and must have '
                r'variability != "continuous"\.$'),
     "the master treats every variable that is not Real as discrete, as FMI requires"),
    (re.compile(r'^The display unit ".*" of (variable|the variable alias) ".*" .*is not defined\.$'),
     "the master does not use display units"),
    (re.compile(r'^The variable ".*" \(line \d+\) has initial="calculated" but provides a start value\.$'),
     "the master neither sets nor reads the start value of a calculated variable"),
    (re.compile(r'^The variable name ".*" \(line \d+\) is not unique\.$'),
     "the run neither sets, connects nor records it; a run that does is refused, since which of its "
     "value references is meant is ambiguous"),
)


def harmless_reason(problem: str) -> str | None:
    """Why the validation problem ``problem`` (fmpy's message) does not affect a run, or None."""
    for pattern, reason in HARMLESS:
        if pattern.match(problem):
            return reason
    return None


def read_lenient(path: str | Path) -> tuple[Any, tuple[str, ...]]:
    """(the model description, the harmless problems of strict validation, each with why it is
    harmless): :func:`read_validated` when it validates; else, when every problem is harmless
    (:data:`HARMLESS`), :func:`read_unvalidated`; else fmpy's ``ValidationError`` is raised."""
    from fmpy.model_description import ValidationError

    try:
        return read_validated(path), ()
    except ValidationError as exc:
        reasons = [(p, harmless_reason(p)) for p in exc.problems]
        if not reasons or any(r is None for _, r in reasons):
            raise
        notes = tuple(f"{p} ({r})" for p, r in reasons)
    return read_unvalidated(path), notes


#: the ``fmiVersion`` values of the standards this master implements
FMI_VERSIONS = ("1.0", "2.0", "3.0")


def identity_problem(path: str | Path) -> str | None:
    """What fmpy's reading lets through or reports without a name, in ``modelDescription.xml``
    of the FMU ``path`` (an archive or an extracted folder): an ``fmiVersion`` other than
    :data:`FMI_VERSIONS` (a 3.1 would be run as 3.0), and in FMI 3.0 a ``valueReference``
    held by two variables (fmpy failed with a bare ``1``; FMI 3.0 has no aliases). None: none."""
    import xml.etree.ElementTree as ET
    import zipfile

    from rapm_cosim.common.archives import read_member
    from rapm_cosim.common.reading import read_bounded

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


def duplicate_names(md: Any) -> dict[str, list[int]]:
    """Each variable name the model description declares more than once -> the value references
    of its declarations, in their order (a description read leniently, :func:`read_lenient`)."""
    refs: dict[str, list[int]] = {}
    for v in md.modelVariables:
        refs.setdefault(v.name, []).append(v.valueReference)
    return {name: vrs for name, vrs in refs.items() if len(vrs) > 1}


def binary_problem(name: str, path: str | Path, md: Any, identifier: str | None = None) -> str | None:
    """Why the FMU ``path`` cannot be loaded on this platform (it has no
    ``binaries/<platform>/<identifier><ext>``, or it is not a regular file), or None;
    checked before a run starts so that a damaged FMU is refused with nothing written.
    ``identifier``: the model identifier of the interface that runs (default: co-simulation's)."""
    import zipfile

    from fmpy import platform, platform_tuple, sharedLibraryExtension

    if identifier is None:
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
