"""Reading SSP 1.0: ``.ssd`` files, ``.ssp`` archives and ``.ssv`` parameter sets; this
module holds the entry points and the systems and components of a description, and reads
the rest through :mod:`~rapm_cosim.master.ssp.documents` (XML, the problem report),
:mod:`~rapm_cosim.master.ssp.connections`, :mod:`~rapm_cosim.master.ssp.parameter_bindings`
and :mod:`~rapm_cosim.master.ssp.sources` (the files a description names).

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
import posixpath
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from rapm_cosim.common.archives import check_zip, read_member
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.names import check_component_name
from rapm_cosim.master.ssp.annotations import read_experiment
from rapm_cosim.master.ssp.connections import _parse_connection, _parse_connectors, _parse_units
from rapm_cosim.master.ssp.documents import (
    _describe,
    _parameter_set_document,
    _qn,
    _read_file,
    _Report,
    _required,
    _short,
    _xml,
)
from rapm_cosim.master.ssp.hierarchy import DictionaryReference, SystemNode, flatten
from rapm_cosim.master.ssp.model import (
    FMU_TYPE,
    SSB,
    SSC,
    SSD,
    SSD_FILE_NAME,
    SSD_TYPE,
    SSP_TYPE,
    TYPES,
    Component,
    SystemDescription,
    Unit,
)
from rapm_cosim.master.ssp.parameter_bindings import _parse_bindings, _parse_parameter_set
from rapm_cosim.master.ssp.sources import _Place, relative_source
from rapm_cosim.master.ssp.values import Value

__all__ = ["read_parameter_values", "read_ssd", "read_ssp", "read_system"]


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
