"""Reading SSP 1.0: ``.ssd`` files, ``.ssp`` archives and ``.ssv`` parameter sets.

Every file is read through the bounded reader (:func:`rapm_cosim.common.reading.read_bounded`:
regular files only, at most ``max_xml_bytes``) and every archive is checked
(:func:`~rapm_cosim.common.archives.check_zip`) before anything is read from it. What cannot
be read raises :class:`~rapm_cosim.master.errors.SspError` naming the file, the element
and what is wrong (a limit hit: :class:`~rapm_cosim.common.errors.LimitError`).

Supported: an ``ssd:System`` of ``ssd:Component`` s (FMUs) and nested ``ssd:System`` s at
any depth, components of type ``application/x-ssp-definition`` (another ``.ssd``) and
``application/x-ssp-package`` (another ``.ssp``, beside an ``.ssd`` on disk), with
``ssd:Connectors`` (on components and systems), ``ssd:Connections`` (to the system's own
connectors too, optionally with an ``ssc:LinearTransformation`` or a Boolean, Integer or
Enumeration mapping transformation: the value mapped through its ``ssc:MapEntry`` table, a
value the table does not list failing the run then), ``ssd:ParameterBindings``
on any system (names relative to it: its connectors, ``component.variable``,
``Sub.component.variable``) and component (variable names), inline or from an ``.ssv`` file,
with an optional ``prefix`` and an ``ssd:ParameterMapping`` (inline or an ``.ssm`` file;
``ssm:MappingEntry`` with a linear, Boolean, Integer or Enumeration mapping transformation);
``ssv:Real/@unit`` with ``ssd:Units`` and ``ssv:Units`` (the master converts the value to the
FMU's unit); ``ssd:DefaultExperiment`` (a step size from the Open Simulation Platform
or OpenModelica annotation: :mod:`~rapm_cosim.master.ssp.annotations`). :mod:`~rapm_cosim.master.ssp.hierarchy`
flattens the systems into one :class:`SystemDescription` (components named by path);
``ssd:SignalDictionaries`` (inline or ``.ssb``) and ``ssd:SignalDictionaryReference`` s (a
signal bus: one signal per entry). Not supported (refused, naming the element): non-linear transformations, the Binary type, an ``.ssp``
inside an ``.ssp``.
Every problem found is reported at once (:class:`SspProblems`).

Paths: an ``.ssd`` on disk names its files relative to it as written, ``../`` and links
included (:func:`relative_source`; URIs and absolute paths refused); an ``.ssp`` names only
its own members.
"""

from __future__ import annotations

import dataclasses
import os
import posixpath
import re
import tempfile
import urllib.parse
import warnings
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from rapm_cosim.common.archives import CapReached, check_zip, check_zip_file, copy_bounded, over_cap, read_member
from rapm_cosim.common.reading import limits, read_bounded
from rapm_cosim.master.errors import CosimWarning, SspError
from rapm_cosim.master.names import check_component_name, check_connector_name, check_parameter_names
from rapm_cosim.master.ssp.annotations import read_experiment
from rapm_cosim.master.ssp.hierarchy import DictionaryReference, SystemNode, flatten
from rapm_cosim.master.ssp.model import (
    BASE_UNIT_EXPONENTS,
    FMU_TYPE,
    KINDS,
    OSP,
    SSB,
    SSC,
    SSD,
    SSD_FILE_NAME,
    SSD_TYPE,
    SSM,
    SSP_TYPE,
    SSV,
    TYPES,
    Component,
    Connection,
    Connector,
    Parameter,
    ParameterBinding,
    SystemDescription,
    Unit,
    ValueMapping,
)
from rapm_cosim.master.ssp.values import Value, coerce_value
from rapm_cosim.master.units import LinearTransformation

__all__ = [
    "SspProblems",
    "check_fmu",
    "component_origin",
    "fmu_file",
    "fmu_where",
    "contained_source",
    "raise_problems",
    "materialize_fmu",
    "read_parameter_values",
    "read_ssd",
    "read_ssp",
    "read_system",
]

_PREFIX = {SSD: "ssd", SSC: "ssc", SSV: "ssv", SSM: "ssm", SSB: "ssb", OSP: "osp"}


def read_system(path: str | Path, *, collect: bool = False) -> SystemDescription:
    """Read a ``.ssd`` file, a ``.ssp`` archive, or a directory holding ``SystemStructure.ssd``.

    ``collect=True``: the problems of a description that parses are not raised but kept in
    the system's ``reading_problems`` (what could be read is kept), for the planner to report
    with its own in one report (:func:`rapm_cosim.master.planned`); a system with reading
    problems is for that only."""
    path = Path(path)
    if path.is_dir():
        return read_ssd(path / SSD_FILE_NAME, collect=collect)
    if path.suffix.lower() == ".ssp":
        return read_ssp(path, collect=collect)
    return read_ssd(path, collect=collect)


class SspProblems(SspError):
    """Every problem of a system description that cannot be read (``problems``, each an
    :class:`SspError` naming its file and element), in one report."""

    def __init__(self, file: str, problems: list[SspError]) -> None:
        self.problems = list(problems)
        lines = "\n".join(f"  {i}. {p}" for i, p in enumerate(self.problems, 1))
        super().__init__(file, "the system description", f"{len(self.problems)} problems:\n{lines}")


class _Report:
    """The problems found while reading, raised together by :meth:`check`."""

    def __init__(self, file: str) -> None:
        self.file = file
        self.problems: list[SspError] = []

    def add(self, problem: SspError) -> None:
        self.problems.append(problem)

    def check(self) -> None:
        raise_problems(self.file, self.problems)


def raise_problems(file: str, problems: list[SspError]) -> None:
    """Raise ``problems`` (one :class:`SspError`, or :class:`SspProblems` for several), if any."""
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise SspProblems(file, problems)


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


def read_ssd(path: str | Path, *, collect: bool = False) -> SystemDescription:
    """Read an ``.ssd`` file; ``.ssv``, ``.ssm``, nested ``.ssd`` and ``.ssp`` sources are read
    relative to it. Every problem found is reported at once (:class:`SspProblems` for more
    than one; ``collect``: see :func:`read_system`)."""
    path = Path(path)
    data = _read_file(path, "system description")
    # an .ssd that is a link: the sources are beside its target
    place = _Place(str(path), path.resolve(), None, None)
    system = _read_description(data, place, collect)
    return dataclasses.replace(system, origin=path.resolve(), archive_dir=None)


def read_parameter_values(path: str | Path) -> dict[str, Value]:
    """The parameters of the ``.ssv`` file ``path`` as ``{name: value}`` (names as written).

    Each value has the file's type: ``ssv:Real`` a float, ``ssv:Integer`` an int,
    ``ssv:Boolean`` a bool, ``ssv:String`` a str, ``ssv:Enumeration`` the item as written
    (a str, resolved against the FMU by the master). The file is read through the bounded
    reader (a non-regular or oversize file: :class:`~rapm_cosim.common.errors.LimitError`);
    an unreadable or malformed one raises :class:`SspError` naming the file.
    """
    path = Path(path)
    set_el = _parameter_set_document(_read_file(path, "parameter file"), str(path))
    return {p.name: p.value for p in _parse_parameter_set(set_el, str(path))}


def _read_file(path: Path, what: str) -> bytes:
    """The bytes of ``path`` through the bounded reader (:class:`SspError` if unreadable)."""
    try:
        return read_bounded(path, what=what)
    except OSError as exc:
        raise SspError(str(path), "file", f"cannot be read: {exc.strerror or exc}") from exc


#: bytes of XML parsed between two chances for a signal's handler to run
_PARSE_CHUNK = 1 << 20


def _xml(data: bytes, file: str, retried: bool = False) -> ET.Element:
    """The root element of ``data`` (:class:`SspError` naming ``file`` if not well-formed).

    A document that uses the SSP prefixes (``ssd``, ``ssc``, ``ssv``, ``ssm``, ``ssb``)
    without declaring them (Ecos's quarter_truck ``.ssv`` files) is read as if its root
    declared them, with a :class:`~rapm_cosim.master.errors.CosimWarning` naming the file."""
    # fed in chunks: a signal's handler runs between them (a large file parses for seconds
    # inside expat, where Python cannot raise the KeyboardInterrupt or Interrupted)
    parser = ET.XMLParser()
    try:
        view = memoryview(data)
        for start in range(0, len(view), _PARSE_CHUNK):
            parser.feed(view[start:start + _PARSE_CHUNK])
        return parser.close()
    except ET.ParseError as exc:
        declared = None if retried or "unbound prefix" not in str(exc) else _declare_prefixes(data)
        if declared is not None:
            try:
                root = _xml(declared, file, retried=True)
            except SspError:
                pass
            else:
                warnings.warn(f"{file}: uses the SSP namespace prefixes without declaring them: read with the "
                              "SSP 1.0 namespaces", CosimWarning, stacklevel=2)
                return root
        raise SspError(file, "XML", f"is not well-formed: {exc}") from None


#: the root element's start tag (after the XML declaration, comments and a doctype)
_ROOT_TAG = re.compile(rb"<(?![?!])([^\s/>]+)([^>]*)>")


def _declare_prefixes(data: bytes) -> bytes | None:
    """``data`` with the SSP prefixes it does not declare declared on its root element, or None."""
    m = _ROOT_TAG.search(data)
    if m is None:
        return None
    missing = [f' xmlns:{prefix}="{ns}"'.encode() for ns, prefix in _PREFIX.items()
               if prefix != "osp" and f"xmlns:{prefix}=".encode() not in m.group(2)]
    if not missing:
        return None
    return data[:m.end(1)] + b"".join(missing) + data[m.end(1):]


def _parameter_set_document(data: bytes, file: str) -> ET.Element:
    """The ``ssv:ParameterSet`` root element of the ``.ssv`` document ``data``."""
    return _check_parameter_set(_xml(data, file), file)


def _check_parameter_set(set_el: ET.Element, file: str) -> ET.Element:
    if set_el.tag != _qn(SSV, "ParameterSet"):
        raise SspError(
            file, f"<{_short(set_el.tag)}>", f"expected ssv:ParameterSet (namespace {SSV})"
        )
    return set_el


def read_ssp(path: str | Path, ssd_name: str = SSD_FILE_NAME, *, collect: bool = False) -> SystemDescription:
    """Read the ``.ssd`` (by default ``SystemStructure.ssd`` at the root) of an ``.ssp``; its
    sources are members of the archive (none outside it; ``collect``: see :func:`read_system`)."""
    path = Path(path)
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise SspError(str(path), "archive", f"is not a readable zip file: {exc}") from exc
    with zf:
        check_zip(zf, str(path))
        base = posixpath.dirname(ssd_name)
        try:
            data = read_member(zf, ssd_name, f"{path}!/{ssd_name}")
        except KeyError:
            ssds = [n for n in zf.namelist() if n.endswith(".ssd")]
            raise SspError(
                str(path), ssd_name, f"not in the archive (.ssd files: {', '.join(ssds) or 'none'})"
            ) from None
        system = _read_description(data, _Place(f"{path}!/{ssd_name}", path.resolve(), base, zf), collect)
    return dataclasses.replace(system, origin=path.resolve(), archive_dir=base)


def _qn(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _short(tag: str) -> str:
    if tag.startswith("{"):
        ns, local = tag[1:].split("}", 1)
        prefix = _PREFIX.get(ns)
        return f"{prefix}:{local}" if prefix else local
    return tag


def _describe(el: ET.Element) -> str:
    """``<ssd:Connection startElement="a" ...>`` with the attributes that identify it."""
    keys = ("name", "startElement", "startConnector", "endElement", "endConnector", "source")
    attrs = " ".join(f'{k}="{el.get(k)}"' for k in keys if el.get(k) is not None)
    return f"<{_short(el.tag)}{' ' + attrs if attrs else ''}>"


def _required(el: ET.Element, attr: str, file: str) -> str:
    value = el.get(attr)
    if value is None or value == "":
        raise SspError(file, _describe(el), f"attribute {attr!r} is missing")
    return value


def _float(el: ET.Element, attr: str, file: str, default: float | None = None) -> float | None:
    value = el.get(attr)
    if value is None:
        return default
    try:
        return float(value)
    except ValueError:
        raise SspError(
            file, _describe(el), f"attribute {attr}={value!r} is not a number"
        ) from None


def _read_description(data: bytes, place: _Place, collect: bool = False) -> SystemDescription:
    """The flat system of the description ``data`` read at ``place`` (every problem at once:
    raised, or with ``collect`` kept in ``reading_problems`` where the system parses)."""
    report = _Report(place.file)
    units: dict[str, Unit] = {}
    root, node = _parse_description(data, place, report, units, name=None)
    if root is None or node is None:
        report.check()
        raise AssertionError("unreachable")  # pragma: no cover
    components, connections, bindings = flatten(node, report.add)
    flat_names = [c.name for c in components]
    clashes = sorted({n for n in flat_names if flat_names.count(n) > 1})
    if clashes:  # a component called "Sub.g" beside a system Sub holding a component g
        report.add(SspError(place.file, f'<ssd:System name="{node.name}">',
                            f"components of different systems have the same path {clashes}"))
    if not components and not report.problems:
        report.add(SspError(place.file, f'<ssd:System name="{node.name}">', "has no ssd:Component"))
    experiment = None
    try:
        experiment = read_experiment(root, place.file)  # ssd:DefaultExperiment and the vendor annotations of the step
    except SspError as exc:
        report.add(exc)
    if not collect or not components:
        report.check()
    return SystemDescription(
        name=node.name,
        components=components,
        connections=connections,
        parameter_bindings=bindings,
        default_experiment=experiment,
        description_name=root.get("name"),
        units=tuple(units.values()),
        reading_problems=tuple(report.problems),
        unread_components=frozenset(node.unread_paths()),
    )



#: systems nested at most this deep (in one description), and descriptions (x-ssp-definition,
#: x-ssp-package) at most this deep
MAX_DEPTH = 32

def _parse_description(data: bytes, place: _Place, report: _Report, units: dict[str, Unit],
                       name: str | None) -> tuple[ET.Element | None, SystemNode | None]:
    """The root element and the system of a description; ``name`` renames the system (the
    component that references it)."""
    file = place.file
    try:
        root = _xml(data, file)
    except SspError as exc:
        report.add(exc)
        return None, None
    if root.tag != _qn(SSD, "SystemStructureDescription"):
        report.add(SspError(
            file,
            f"<{_short(root.tag)}>",
            f"the root element must be ssd:SystemStructureDescription (namespace {SSD})",
        ))
        return None, None
    systems = root.findall(_qn(SSD, "System"))
    if len(systems) != 1:
        report.add(SspError(file, _describe(root), f"must hold one ssd:System, found {len(systems)}"))
        return None, None
    _merge_units(_parse_units(root.find(_qn(SSD, "Units")), file, report), units, file, report)
    node = _parse_system(systems[0], place, report, units)
    if name is not None:
        node.name = name
    return root, node


def _parse_dictionaries(system_el: ET.Element, place: _Place, report: _Report,
                        units: dict[str, Unit]) -> dict[str, dict[str, str | None]]:
    """The ``ssd:SignalDictionaries`` of a system: name -> {entry: unit}, each inline
    (``ssb:SignalDictionary``) or from an ``.ssb`` file."""
    found: dict[str, dict[str, str | None]] = {}
    container = system_el.find(_qn(SSD, "SignalDictionaries"))
    for el in container.findall(_qn(SSD, "SignalDictionary")) if container is not None else ():
        try:
            name = _required(el, "name", place.file)
            dtype = el.get("type", "application/x-ssp-signal-dictionary")
            if dtype != "application/x-ssp-signal-dictionary":
                raise SspError(place.file, _describe(el), f"type {dtype!r} is not supported (only "
                               "application/x-ssp-signal-dictionary)")
            source = el.get("source")
            if source is not None:
                if "#" in source:
                    raise SspError(place.file, _describe(el), "source fragments ('#...') are not supported")
                where, data = place.load(source, f'<ssd:SignalDictionary source="{source}">', "signal dictionary")
                dictionary = _xml(data, where)
            else:
                where = place.file
                inline = el.find(_qn(SSB, "SignalDictionary"))
                if inline is None:
                    raise SspError(place.file, _describe(el), "has neither a source nor an inline ssb:SignalDictionary")
                dictionary = inline
            if dictionary.tag != _qn(SSB, "SignalDictionary"):
                raise SspError(where, f"<{_short(dictionary.tag)}>", f"expected ssb:SignalDictionary (namespace {SSB})")
            _merge_units(_parse_units(dictionary.find(_qn(SSB, "Units")), where, report), units, where, report)
            entries: dict[str, str | None] = {}
            for entry in dictionary.findall(_qn(SSB, "DictionaryEntry")):
                typed = [c for c in entry if c.tag.startswith("{" + SSC + "}") and c.tag.split("}", 1)[1] in TYPES]
                entries[_required(entry, "name", where)] = typed[0].get("unit") if typed else None
        except SspError as exc:
            report.add(exc)
            continue
        found[name] = entries
    return found


def _merge_units(found: tuple[Unit, ...], units: dict[str, Unit], file: str, report: _Report) -> None:
    """Add ``found`` to the system's ``units``; one name defined twice differently is a problem."""
    for u in found:
        known = units.get(u.name)
        if known is not None and known != u:
            report.add(SspError(file, f'<ssc:Unit name="{u.name}">',
                                f"is defined differently elsewhere in the system ({known} and {u})"))
        units.setdefault(u.name, u)


def _parse_system(system_el: ET.Element, place: _Place, report: _Report, units: dict[str, Unit],
                  depth: int = 0) -> SystemNode:
    file = place.file
    if depth > MAX_DEPTH:
        raise SspError(file, _describe(system_el), f"systems nested deeper than {MAX_DEPTH} levels")
    try:
        system_name = _required(system_el, "name", file)
    except SspError as exc:
        report.add(exc)
        system_name = "?"
    node = SystemNode(system_name, file, connectors=_parse_connectors(system_el, file, report),
                      dictionaries=_parse_dictionaries(system_el, place, report, units))
    elements = system_el.find(_qn(SSD, "Elements"))
    for el in elements if elements is not None else ():
        try:
            if el.tag == _qn(SSD, "Component"):
                node.elements.append(_parse_component(el, place, report, units))
            elif el.tag == _qn(SSD, "System"):
                node.elements.append(_parse_system(el, place, report, units, depth + 1))
            elif el.tag == _qn(SSD, "SignalDictionaryReference"):
                node.elements.append(DictionaryReference(_required(el, "name", file), _required(el, "dictionary", file),
                                                         _parse_connectors(el, file, report)))
            else:
                raise SspError(file, _describe(el), "unknown element in ssd:Elements")
        except SspError as exc:
            report.add(exc)
            if el.get("name"):
                node.unread.add(el.get("name", ""))
    names = [e.name for e in node.elements]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        report.add(SspError(file, _describe(system_el), f"duplicate element names {duplicates}"))

    conns = system_el.find(_qn(SSD, "Connections"))
    for el in conns.findall(_qn(SSD, "Connection")) if conns is not None else ():
        try:
            node.connections.append(_parse_connection(el, file))
        except SspError as exc:
            report.add(exc)
    node.bindings = list(_parse_bindings(system_el, place, report, units))
    return node


def _parse_units(units_el: ET.Element | None, file: str, report: _Report) -> tuple[Unit, ...]:
    """The ``ssc:Unit`` definitions of an ``ssd:Units`` or ``ssv:Units`` element."""
    units = []
    for el in units_el.findall(_qn(SSC, "Unit")) if units_el is not None else ():
        try:
            name = _required(el, "name", file)
            base = el.find(_qn(SSC, "BaseUnit"))
            if base is None:
                raise SspError(file, _describe(el), "has no ssc:BaseUnit")
            try:
                exps = tuple(int(base.get(k, "0")) for k in BASE_UNIT_EXPONENTS)
            except ValueError:
                raise SspError(file, _describe(el), "an ssc:BaseUnit exponent is not an integer") from None
            factor = _float(base, "factor", file, 1.0)
            offset = _float(base, "offset", file, 0.0)
        except SspError as exc:
            report.add(exc)
            continue
        units.append(Unit(name, exps, 1.0 if factor is None else factor, 0.0 if offset is None else offset))
    return tuple(units)


def _parse_component(
    el: ET.Element, place: _Place, report: _Report, units: dict[str, Unit]
) -> Component | SystemNode:
    """A component: an FMU, or the system of another ``.ssd`` (``application/x-ssp-definition``)
    or ``.ssp`` (``application/x-ssp-package``) named by the component."""
    file = place.file
    name = check_component_name(_required(el, "name", file), file, _describe(el))
    source = _required(el, "source", file)
    ctype = el.get("type", FMU_TYPE)
    if ctype not in (FMU_TYPE, SSD_TYPE, SSP_TYPE):
        raise SspError(file, _describe(el), f"type {ctype!r} is not supported (only {FMU_TYPE}, "
                       f"{SSD_TYPE} and {SSP_TYPE})")
    if ctype != FMU_TYPE:
        return _nested_system(el, name, source, ctype, place, report, units)
    connectors = _parse_connectors(el, file, report)
    implementation = el.get("implementation", "any")
    if implementation not in ("any", "CoSimulation", "ModelExchange"):
        raise SspError(file, _describe(el), f"implementation {implementation!r} is not one of any, "
                       "CoSimulation, ModelExchange")
    root = place.chain[0] == file  # the top-level description: sources relative to the system's origin
    return Component(
        name=name,
        source=source,
        connectors=connectors,
        parameter_bindings=_parse_bindings(el, place, report, units),
        origin=None if root else place.origin,
        archive_dir=None if root else place.archive_dir,
        implementation=implementation,
    )


def _nested_system(el: ET.Element, name: str, source: str, ctype: str, place: _Place, report: _Report,
                   units: dict[str, Unit]) -> SystemNode:
    """The system of the ``.ssd``/``.ssp`` a component names, called by the component's name,
    with the component's connectors (if it declares any) and bindings."""
    element = _describe(el)
    if "#" in source:
        raise SspError(place.file, element, "source fragments ('#...') are not supported")
    if len(place.chain) >= MAX_DEPTH:
        raise SspError(place.file, element, f"nested deeper than {MAX_DEPTH} descriptions")
    if ctype == SSD_TYPE:
        inner = place.nested(source, element)
        if inner.file in place.chain:
            raise SspError(place.file, element, f"refers back to {inner.file}: the descriptions form a loop")
        where, data = place.load(source, element, "system description")
        node = _parse_nested(data, inner, report, units, name)
    else:
        if place.zf is not None:
            raise SspError(place.file, element, "an .ssp inside an .ssp archive is not supported: put the "
                           "inner system's .ssd and FMUs into the outer archive (type application/x-ssp-definition)")
        path = relative_source(source, place.origin.parent, place.file, element)
        try:
            zf = zipfile.ZipFile(path)
        except (OSError, zipfile.BadZipFile) as exc:
            raise SspError(str(path), "archive", f"is not a readable zip file: {exc}") from exc
        with zf:
            check_zip(zf, str(path))
            where = f"{path}!/{SSD_FILE_NAME}"
            if str(path) in place.chain or where in place.chain:
                raise SspError(place.file, element, f"refers back to {path}: the descriptions form a loop")
            try:
                data = read_member(zf, SSD_FILE_NAME, where)
            except KeyError:
                raise SspError(str(path), SSD_FILE_NAME, "not in the archive") from None
            node = _parse_nested(data, _Place(where, path, "", zf, place.chain), report, units, name)
    if node is None:  # its problems are reported: nothing is said of what it would have held
        return SystemNode(name, place.file, unread={""})
    declared = _parse_connectors(el, place.file, report)
    if declared:
        node.connectors = declared
    node.bindings += _parse_bindings(el, place, report, units)  # the referencing element's: applied after
    return node


def _parse_nested(data: bytes, place: _Place, report: _Report, units: dict[str, Unit],
                  name: str) -> SystemNode | None:
    _root, node = _parse_description(data, place, report, units, name)
    return node


def _parse_connectors(owner: ET.Element, file: str, report: _Report) -> tuple[Connector, ...]:
    connectors = []
    conns = owner.find(_qn(SSD, "Connectors"))
    for c in conns.findall(_qn(SSD, "Connector")) if conns is not None else ():
        try:
            connectors.append(_parse_connector(c, file))
        except SspError as exc:
            report.add(exc)
    return tuple(connectors)


def _parse_connector(el: ET.Element, file: str) -> Connector:
    name = check_connector_name(_required(el, "name", file), file, _describe(el))
    kind = _required(el, "kind", file)
    if kind not in KINDS:
        raise SspError(file, _describe(el), f"kind {kind!r} is not one of {', '.join(KINDS)}")
    ctype = None
    unit = None
    enumeration = None
    for child in el:
        if child.tag.startswith("{" + SSC + "}"):
            local = child.tag.split("}", 1)[1]
            if local in TYPES:
                ctype = local
                unit = child.get("unit")
                enumeration = child.get("name") if local == "Enumeration" else None
            elif local == "Binary":
                raise SspError(file, _describe(el), f"type ssc:{local} is not supported")
    return Connector(name=name, kind=kind, type=ctype, unit=unit, enumeration=enumeration)


def _parse_connection(el: ET.Element, file: str) -> Connection:
    """A connection; an absent ``startElement``/``endElement`` names the system's own connector."""
    transformation = None
    mapping = None
    for child in el:
        local = _short(child.tag)
        if (transformation is not None or mapping is not None) and local.endswith("Transformation"):
            raise SspError(file, _describe(el), f"has more than one transformation ({local} after another)")
        if child.tag == _qn(SSC, "LinearTransformation"):
            transformation = _linear(child, file)
        elif child.tag.startswith("{" + SSC + "}") and local.removeprefix("ssc:") in _TABLES:
            mapping = _value_mapping(child, file, _describe(el))
        elif local.endswith("Transformation"):
            raise SspError(file, _describe(el), f"{local} is not supported on a connection (only "
                           "ssc:LinearTransformation and the Boolean, Integer and Enumeration mapping "
                           "transformations)")
    return Connection(
        start_element=el.get("startElement", ""),
        start_connector=_required(el, "startConnector", file),
        end_element=el.get("endElement", ""),
        end_connector=_required(el, "endConnector", file),
        transformation=transformation,
        suppress_unit_conversion=_boolean_attr(el, "suppressUnitConversion"),
        mapping=mapping,
    )


def _value_mapping(el: ET.Element, file: str, owner: str) -> ValueMapping:
    """A Boolean, Integer or Enumeration mapping transformation (``el``) of ``owner`` (the
    element it transforms): its ``ssc:MapEntry`` s, each value of the transformation's type (an
    Enumeration's: item names), a source listed once."""
    vtype = _TABLES[_short(el.tag).removeprefix("ssc:")]
    table: list[tuple[Value, Value]] = []
    for m in el.findall(_qn(SSC, "MapEntry")):
        pair: list[Value] = []
        for attr in ("source", "target"):
            raw = _required(m, attr, file)
            try:
                pair.append(raw.strip() if vtype == "Enumeration" else coerce_value(raw, vtype))
            except ValueError:
                raise SspError(file, f"{owner} <ssc:MapEntry>", f"{attr}={raw!r} is not a valid {vtype}") from None
        if any(pair[0] == source for source, _ in table):
            raise SspError(file, f"{owner} <ssc:MapEntry>", f"the source {pair[0]!r} is listed twice")
        table.append((pair[0], pair[1]))
    return ValueMapping(vtype, tuple(table))


def _linear(el: ET.Element, file: str) -> LinearTransformation:
    factor = _float(el, "factor", file, 1.0)
    offset = _float(el, "offset", file, 0.0)
    return LinearTransformation(factor=1.0 if factor is None else factor, offset=0.0 if offset is None else offset)


def _boolean_attr(el: ET.Element, attr: str) -> bool:
    return el.get(attr, "false").strip() in ("true", "1")


def _parse_bindings(
    owner: ET.Element, place: _Place, report: _Report, units: dict[str, Unit]
) -> tuple[ParameterBinding, ...]:
    container = owner.find(_qn(SSD, "ParameterBindings"))
    if container is None:
        return ()
    bindings = []
    for el in container.findall(_qn(SSD, "ParameterBinding")):
        try:
            binding = _parse_binding(el, place, report, units)
        except SspError as exc:
            report.add(exc)
            continue
        bindings.append(binding)
    return tuple(bindings)


def _parse_binding(el: ET.Element, place: _Place, report: _Report, units: dict[str, Unit]) -> ParameterBinding:
    file = place.file
    btype = el.get("type", "application/x-ssp-parameter-set")
    if btype != "application/x-ssp-parameter-set":
        raise SspError(file, _describe(el), f"type {btype!r} is not supported")
    prefix = el.get("prefix", "")
    source = el.get("source")
    inline = el.find(_qn(SSD, "ParameterValues"))
    if source is not None and inline is not None:
        raise SspError(file, _describe(el), "has both a source and inline ssd:ParameterValues")
    if source is not None:
        if "#" in source:
            raise SspError(file, _describe(el), "source fragments ('#...') are not supported")
        where, data = place.load(source, f'<ssd:ParameterBinding source="{source}">')
        set_el = _xml(data, where)
    elif inline is not None:
        found = inline.find(_qn(SSV, "ParameterSet"))
        where = file
        if found is None:
            raise SspError(file, _describe(inline), "holds no ssv:ParameterSet")
        set_el = found
    else:
        raise SspError(file, _describe(el), "has neither a source nor ssd:ParameterValues")
    _check_parameter_set(set_el, where)
    # the set's own units define its values' units (they are scoped to the set, SSP 1.0)
    own_units = {u.name: u for u in _parse_units(set_el.find(_qn(SSV, "Units")), where, report)}
    parameters = tuple(dataclasses.replace(p, unit_definition=own_units[p.unit]) if p.unit in own_units else p
                       for p in _parse_parameter_set(set_el, where))
    mapping_el = el.find(_qn(SSD, "ParameterMapping"))
    if mapping_el is not None:
        entries = _parse_mapping(mapping_el, place, report)
        return ParameterBinding(parameters=_mapped(parameters, prefix, entries, report),
                                prefix="", source=source, name=set_el.get("name", "parameters"))
    return ParameterBinding(parameters=parameters, prefix=prefix, source=source,
                            name=set_el.get("name", "parameters"))


@dataclass(frozen=True)
class _MappingEntry:
    """An ``ssm:MappingEntry``: the parameter ``source`` of the set binds ``target``,
    transformed by a ``linear`` transformation or a ``mapping`` (a Boolean, Integer or
    Enumeration table)."""

    source: str
    target: str
    suppress_unit_conversion: bool
    linear: LinearTransformation | None = None
    mapping: ValueMapping | None = None
    element: str = ""
    file: str = ""  # the mapping it is read from (an .ssm, or the .ssd)


#: the table transformations of a mapping entry or a connection and the SSP type their values have
_TABLES = {"BooleanMappingTransformation": "Boolean", "IntegerMappingTransformation": "Integer",
           "EnumerationMappingTransformation": "Enumeration"}


def _parse_mapping(el: ET.Element, place: _Place, report: _Report) -> tuple[_MappingEntry, ...]:
    """The entries of an ``ssd:ParameterMapping`` (inline ``ssm:ParameterMapping`` or an ``.ssm``)."""
    file = place.file
    mtype = el.get("type", "application/x-ssp-parameter-mapping")
    if mtype != "application/x-ssp-parameter-mapping":
        raise SspError(file, _describe(el), f"type {mtype!r} is not supported (only "
                       "application/x-ssp-parameter-mapping)")
    source = el.get("source")
    inline = el.find(_qn(SSM, "ParameterMapping"))
    if source is not None and inline is not None:
        raise SspError(file, _describe(el), "has both a source and an inline ssm:ParameterMapping")
    if source is not None:
        if "#" in source:
            raise SspError(file, _describe(el), "source fragments ('#...') are not supported")
        where, data = place.load(source, f'<ssd:ParameterMapping source="{source}">', "parameter mapping")
        mapping = _xml(data, where)
    elif inline is not None:
        where, mapping = file, inline
    else:
        raise SspError(file, _describe(el), "has neither a source nor an inline ssm:ParameterMapping")
    if mapping.tag != _qn(SSM, "ParameterMapping"):
        raise SspError(where, f"<{_short(mapping.tag)}>", f"expected ssm:ParameterMapping (namespace {SSM})")
    entries = []
    unfilled = []
    for entry in mapping.findall(_qn(SSM, "MappingEntry")):
        if entry.get("source") == "" and entry.get("target"):
            unfilled.append(entry.get("target", ""))
            continue
        try:
            entries.append(_parse_entry(entry, where))
        except SspError as exc:
            report.add(exc)
    if unfilled:
        # OMSimulator writes an entry per start value with source="" as a template for the
        # user to fill in, and skips such entries when it reads them: they map nothing
        warnings.warn(f"{where}: {len(unfilled)} ssm:MappingEntry element(s) with an empty source map no "
                      f"parameter and are skipped (targets {', '.join(unfilled[:3])}"
                      f"{', ...' if len(unfilled) > 3 else ''})", CosimWarning, stacklevel=2)
    return tuple(entries)


def _parse_entry(el: ET.Element, file: str) -> _MappingEntry:
    element = _describe(el)
    entry = _MappingEntry(_required(el, "source", file), _required(el, "target", file),
                          _boolean_attr(el, "suppressUnitConversion"), element=element, file=file)
    for child in el:
        local = _short(child.tag).removeprefix("ssc:")
        if child.tag == _qn(SSC, "LinearTransformation"):
            entry = dataclasses.replace(entry, linear=_linear(child, file))
        elif child.tag.startswith("{" + SSC + "}") and local in _TABLES:
            entry = dataclasses.replace(entry, mapping=_value_mapping(child, file, element))
        elif local.endswith("Transformation"):
            raise SspError(file, element, f"{_short(child.tag)} is not supported")
    return entry


def _mapped(parameters: tuple[Parameter, ...], prefix: str, entries: tuple[_MappingEntry, ...],
            report: _Report) -> tuple[Parameter, ...]:
    """The parameters of a set with a mapping applied: a parameter an entry names (by its name
    in the set, or with the binding's prefix) binds the entry's target, transformed; the others
    bind their own (prefixed) names."""
    by_source = {e.source: e for e in entries}
    names = {p.name for p in parameters} | {prefix + p.name for p in parameters}
    for e in entries:
        if e.source not in names:
            report.add(SspError(e.file, e.element, f"the parameter set has no parameter {e.source!r} "
                                f"(its parameters: {', '.join(p.name for p in parameters) or 'none'})"))
    mapped = []
    for p in parameters:
        entry = by_source.get(prefix + p.name) or by_source.get(p.name)
        if entry is None:
            mapped.append(dataclasses.replace(p, name=prefix + p.name))
            continue
        value: Value = p.value
        if entry.linear is not None and p.type != "Real":
            report.add(SspError(entry.file, entry.element, f"a LinearTransformation needs a Real parameter, "
                                f"{p.name!r} is {p.type}"))
            continue
        if entry.mapping is not None:
            if entry.mapping.kind != p.type:
                report.add(SspError(entry.file, entry.element, f"{entry.mapping.element} on the {p.type} "
                                    f"parameter {p.name!r}"))
                continue
            table = dict(entry.mapping.table)
            if value not in table:
                report.add(SspError(entry.file, entry.element, f"the value {value!r} of {p.name!r} is not a source of "
                                    f"the map (sources: {', '.join(repr(k) for k in table)})"))
                continue
            value = table[value]
        mapped.append(dataclasses.replace(p, name=entry.target, value=value, transformation=entry.linear,
                                          suppress_unit_conversion=entry.suppress_unit_conversion))
    return tuple(mapped)


def _parse_parameter_set(set_el: ET.Element, file: str) -> tuple[Parameter, ...]:
    params = []
    container = set_el.find(_qn(SSV, "Parameters"))
    for el in container.findall(_qn(SSV, "Parameter")) if container is not None else ():
        name = _required(el, "name", file)
        typed = [c for c in el if c.tag.startswith("{" + SSV + "}")]
        if len(typed) != 1:
            raise SspError(file, _describe(el), "must hold exactly one typed value (ssv:Real, ...)")
        t = typed[0]
        local = t.tag.split("}", 1)[1]
        raw = t.get("value")
        if raw is None:
            raise SspError(file, _describe(el), f"ssv:{local} has no 'value' attribute")
        if local not in TYPES:
            raise SspError(file, _describe(el), f"type ssv:{local} is not supported")
        # an Enumeration value is an item name (or number), resolved against the FMU
        try:
            value = raw if local == "Enumeration" else coerce_value(raw, local)
        except ValueError:
            raise SspError(
                file, _describe(el), f"value {raw!r} is not a valid {local}"
            ) from None
        unit = t.get("unit") if local == "Real" else None
        params.append(Parameter(name=name, type=local, value=value, unit=unit or None))
    return tuple(check_parameter_names(params, file, _describe(set_el)))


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
