"""Writing SSP 1.0: ``.ssd`` files, ``.ssp`` archives and ``.ssv`` parameter sets, atomically.

Every file is written through :func:`rapm_cosim.common.atomic.atomic_output` (a reader sees
the old or the new file, never half of one). The writer (:func:`write_ssd`,
:func:`write_ssp`) produces what libcosim (``CosimExecution.from_ssp_file``) loads:
libcosim reads only component-level parameter bindings and only the first parameter set of
each component, and requires each connection end to be a declared connector with a type;
so by default the writer merges every binding that applies to a component (its own, then
the system's, which take precedence) into one inline ``ssv:ParameterSet`` on the
component, and :func:`write_ssp` declares the missing connectors from the FMUs' model
descriptions. A step size is written as the OSP and the OpenModelica annotation
(:func:`~rapm_cosim.master.ssp.annotations.write_experiment`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import re
import shutil
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from rapm_cosim.common.atomic import atomic_output, atomic_write_bytes
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.names import check_system_names
from rapm_cosim.master.ssp.annotations import write_experiment
from rapm_cosim.master.ssp.model import (
    BASE_UNIT_EXPONENTS,
    FMU_TYPE,
    KINDS,
    OSP,
    SSC,
    SSD,
    SSD_FILE_NAME,
    SSV,
    TYPES,
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    Enumeration,
    Parameter,
    ParameterBinding,
    SystemDescription,
    Unit,
)
from rapm_cosim.master.ssp.sources import _is_uri, materialize_fmu
from rapm_cosim.master.ssp.values import format_value
from rapm_cosim.master.units import parse_unit

__all__ = ["connectors_from_fmus", "linked_fmu_dir", "write_parameter_values", "write_ssd", "write_ssp"]

log = logging.getLogger(__name__)


def _sub(parent: ET.Element, tag: str, **attrib: str | None) -> ET.Element:
    """A child element with the attributes that are not None."""
    return ET.SubElement(parent, tag, {k: v for k, v in attrib.items() if v is not None})


def _parameter_set(parent: ET.Element, name: str, parameters: Iterable[Parameter]) -> None:
    _fill_parameter_set(_sub(parent, "ssv:ParameterSet", version="1.0", name=name), parameters)


def _fill_parameter_set(pset: ET.Element, parameters: Iterable[Parameter]) -> None:
    params = _sub(pset, "ssv:Parameters")
    own: dict[str, Unit] = {}  # the set's own ssv:Units
    for p in parameters:
        try:
            p = p.written()  # a mapping's transformation applied; its unit kept
        except ValueError as exc:
            raise SspError("parameter set", f'<ssv:Parameter name="{p.name}">', str(exc)) from None
        el = _sub(params, "ssv:Parameter", name=p.name)
        _sub(el, f"ssv:{p.type}", value=format_value(p.value), unit=p.unit if p.type == "Real" else None)
        if p.unit and p.unit_definition is not None:
            own[p.unit] = p.unit_definition
    _write_units(pset, list(own.values()), "ssv:Units")


def _ssd_tree(system: SystemDescription, *, flatten_parameters: bool) -> ET.Element:
    """The ``ssd:SystemStructureDescription`` element, in the order the SSP 1.0 schema
    requires: ``ssd:System`` (its ``ssd:ParameterBindings``, then ``ssd:Elements``, then
    ``ssd:Connections``), ``ssd:Enumerations`` (every enumeration a connector refers to),
    ``ssd:Units`` (every unit a connector uses, SSP 1.0 §4.4.2, §5.1), ``ssd:DefaultExperiment``.
    The system's names are written as identifiers (:func:`ssp_identifier`)."""
    root = ET.Element(
        "ssd:SystemStructureDescription",
        {
            "xmlns:ssd": SSD,
            "xmlns:ssc": SSC,
            "xmlns:ssv": SSV,
            "xmlns:osp": OSP,
            "name": ssp_identifier(system.description_name or system.name),
            "version": "1.0",
        },
    )
    sys_el = _sub(root, "ssd:System", name=ssp_identifier(system.name))
    if not flatten_parameters and system.parameter_bindings:
        _write_bindings(sys_el, system.parameter_bindings)  # TElement: before Elements
    elements = _sub(sys_el, "ssd:Elements")
    merged = system.parameter_values() if flatten_parameters else {}
    enumerations = _enumerations_used(system)
    for comp in system.components:
        _write_component(elements, comp, merged if flatten_parameters else None, {e.name for e in enumerations})
    if system.connections:
        _write_connections(_sub(sys_el, "ssd:Connections"), system.connections)
    _write_enumerations(root, enumerations)
    _write_units(root, _units_used(system))
    if system.default_experiment is not None:
        write_experiment(root, sys_el, system.default_experiment)
    ET.indent(root, space="  ")
    return root


def _write_component(elements: ET.Element, comp: Component,
                     merged: Mapping[tuple[str, str], Parameter] | None, enumerations: set[str]) -> None:
    """One ``ssd:Component``: its connectors and parameter bindings (``merged``: every
    parameter value of the system, flattened onto the component, or None to keep the
    bindings as they are). An Enumeration connector names its enumeration only when the
    file defines it (``enumerations``); else it is written without a type (the FMU's)."""
    c_el = _sub(elements, "ssd:Component", name=comp.name, source=comp.source, type=FMU_TYPE,
                implementation=None if comp.implementation == "any" else comp.implementation)
    if comp.connectors:
        conns = _sub(c_el, "ssd:Connectors")
        for con in comp.connectors:
            con_el = _sub(conns, "ssd:Connector", name=con.name, kind=con.kind)
            if con.type == "Enumeration":
                if con.enumeration in enumerations:  # a reference into ssd:Enumerations, never dangling
                    _sub(con_el, "ssc:Enumeration", name=con.enumeration)
            elif con.type is not None:
                _sub(con_el, f"ssc:{con.type}", unit=con.unit if con.type == "Real" else None)
    if merged is not None:
        params = [
            dataclasses.replace(p, name=var)
            for (cname, var), p in merged.items()
            if cname == comp.name
        ]
        if params:
            binding = _sub(_sub(c_el, "ssd:ParameterBindings"), "ssd:ParameterBinding")
            _parameter_set(_sub(binding, "ssd:ParameterValues"), "parameters", params)
    elif comp.parameter_bindings:
        _write_bindings(c_el, comp.parameter_bindings)


def _write_connections(conns: ET.Element, connections: Iterable[Connection]) -> None:
    for c in connections:
        c_el = _sub(
            conns,
            "ssd:Connection",
            startElement=c.start_element,
            startConnector=c.start_connector,
            endElement=c.end_element,
            endConnector=c.end_connector,
            suppressUnitConversion="true" if c.suppress_unit_conversion else None,
        )
        if c.transformation is not None:
            _sub(
                c_el,
                "ssc:LinearTransformation",
                factor=repr(float(c.transformation.factor)),
                offset=repr(float(c.transformation.offset)),
            )
        if c.mapping is not None:
            m_el = _sub(c_el, c.mapping.element)
            for source, target in c.mapping.table:
                _sub(m_el, "ssc:MapEntry", source=_map_value(source), target=_map_value(target))


def _map_value(value: object) -> str:
    """A map entry's value as SSP writes it (Booleans ``true``/``false``)."""
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def ssp_identifier(name: str) -> str:
    """``name`` as an identifier (letters, digits, ``_``; not starting with a digit), what the
    names of the systems we write are, so that every SSP importer loads them (OMSimulator
    refuses ``rose-ctc``): ``rose-ctc`` -> ``rose_ctc``."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name) or "_"
    return "_" + ident if ident[0].isdigit() else ident


def _enumerations_used(system: SystemDescription) -> list[Enumeration]:
    """The system's enumerations that its Enumeration connectors refer to, in their order."""
    used = {con.enumeration for comp in system.components for con in comp.connectors
            if con.type == "Enumeration" and con.enumeration}
    return [e for e in system.enumerations if e.name in used]


def _write_enumerations(root: ET.Element, enumerations: Sequence[Enumeration]) -> None:
    if enumerations:
        enums_el = _sub(root, "ssd:Enumerations")
        for e in enumerations:
            e_el = _sub(enums_el, "ssc:Enumeration", name=e.name)
            for item, value in e.items:
                _sub(e_el, "ssc:Item", name=item, value=str(int(value)))


def _write_units(root: ET.Element, units: Sequence[Unit], tag: str = "ssd:Units") -> None:
    if units:
        units_el = _sub(root, tag)
        for u in units:
            u_el = _sub(units_el, "ssc:Unit", name=u.name)
            attrs = {k: str(e) for k, e in zip(BASE_UNIT_EXPONENTS, u.exponents, strict=True) if e}
            attrs["factor"] = repr(float(u.factor))
            if u.offset:
                attrs["offset"] = repr(float(u.offset))
            _sub(u_el, "ssc:BaseUnit", **attrs)


def _units_used(system: SystemDescription) -> list[Unit]:
    """A definition of every unit the connectors use: the system's own ``units`` where it
    has one, else from the unit algebra of :func:`rapm_cosim.master.units.parse_unit`.
    Raises :class:`SspError` for a unit that is neither (the file would be incomplete)."""

    own = {u.name: u for u in system.units}
    names = list(own)
    for comp in system.components:
        for con in comp.connectors:
            if con.type == "Real" and con.unit and con.unit not in names:
                names.append(con.unit)
    for binding in (*system.parameter_bindings, *(b for c in system.components for b in c.parameter_bindings)):
        for p in binding.parameters:  # a value's unit, unless its set defines it (ssv:Units)
            if p.unit and p.unit_definition is None and p.unit not in names:
                names.append(p.unit)
    out = []
    for name in names:
        if name in own:
            out.append(own[name])
            continue
        parsed = parse_unit(name)
        if parsed is None:
            raise SspError(
                system.name, f'unit="{name}"',
                "is not a unit the writer can define (SSP 1.0 requires an ssd:Units entry for "
                "every unit used): give its definition in SystemDescription.units",
            )
        factor, offset, dims = parsed
        out.append(Unit(name, tuple(dims), factor, offset))
    return out


def _write_bindings(owner: ET.Element, bindings: Iterable[ParameterBinding]) -> None:
    container = _sub(owner, "ssd:ParameterBindings")
    for b in bindings:
        el = _sub(container, "ssd:ParameterBinding", prefix=b.prefix or None)
        _parameter_set(_sub(el, "ssd:ParameterValues"), b.name, b.parameters)


def _ssd_bytes(system: SystemDescription, flatten_parameters: bool) -> bytes:
    root = _ssd_tree(system, flatten_parameters=flatten_parameters)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_ssd(
    system: SystemDescription, path: str | Path, *, flatten_parameters: bool = True, link_fmus: bool = False
) -> Path:
    """Write ``system`` as an ``.ssd`` file (parameter sets inline).

    With ``flatten_parameters`` (the default, what libcosim needs) every binding that
    applies to a component is written as one parameter set on that component; otherwise
    the bindings are written where they are (system-level bindings are ignored by libcosim).

    Component sources name files relative to the new file's directory (an absolute source
    inside it is written relative). The reader takes only files inside the ``.ssd``'s folder
    (:func:`~rapm_cosim.master.ssp.sources.contained_source`), so a source that resolves
    outside it (``../x.fmu``, an absolute path elsewhere, a link to a file elsewhere) is
    refused (:class:`SspError` naming the component), or with ``link_fmus`` its FMU is
    hard-linked (copied where a link cannot be made) into :func:`linked_fmu_dir` beside the
    file and named from there: the written ``.ssd`` then runs, and keeps running when the
    originals are rebuilt or moved.
    """
    check_system_names(system)  # before anything is linked or written
    path = Path(path)
    system = _sources_inside(system, path, link_fmus)
    atomic_write_bytes(path, _ssd_bytes(system, flatten_parameters))
    return path


def linked_fmu_dir(ssd: str | Path) -> Path:
    """``<folder>/<stem>_fmus``: where :func:`write_ssd` with ``link_fmus`` puts the FMUs
    that are outside the folder of the ``.ssd`` ``ssd``."""
    ssd = Path(ssd)
    return ssd.parent / f"{ssd.stem}_fmus"


def _sources_inside(system: SystemDescription, path: Path, link: bool) -> SystemDescription:
    """``system`` with every source relative to ``path``'s folder and inside it (see
    :func:`write_ssd`)."""
    if system.archive_dir is not None:
        return system  # members of an archive: not files beside the new .ssd
    folder = path.absolute().parent.resolve()
    linked: dict[Path, str] = {}  # resolved FMU -> source written
    components = []
    for comp in system.components:
        element = f'<ssd:Component name="{comp.name}" source="{comp.source}">'
        if _is_uri(comp.source):
            raise SspError(str(path), element, "a URI is not supported: an .ssd names files relative to its folder")
        if comp.origin is not None and comp.archive_dir is not None:
            raise SspError(str(path), element, f"is a member of the archive {comp.origin}: an .ssd cannot name it "
                           "(write an .ssp, which packs it)")
        # what the written file would name (a nested .ssd's component: the file its .ssd names)
        base = comp.origin.parent if comp.origin is not None and comp.archive_dir is None else folder
        named = Path(os.path.normpath(base / comp.source))
        target = named.resolve()
        if target.is_relative_to(folder):
            source = Path(os.path.relpath(named, folder)).as_posix()
        elif not link:
            raise SspError(str(path), element, f"resolves to {target}, outside the folder of {path}: the "
                           "reader takes only files inside it, so the .ssd would not run (link the FMUs beside "
                           "it with link_fmus=True, or write an .ssp)")
        else:
            source = linked.get(target) or _link_fmu(target, linked_fmu_dir(path), comp.name, set(linked.values()),
                                                     str(path), element)
            linked[target] = source
        components.append(dataclasses.replace(comp, source=source, origin=None, archive_dir=None))
    if linked:
        log.debug("%s: %d FMU(s) from outside its folder linked into %s", path, len(linked), linked_fmu_dir(path))
    return dataclasses.replace(system, components=tuple(components))


def _link_fmu(fmu: Path, folder: Path, component: str, taken: set[str], file: str, element: str) -> str:
    """Hard-link (or copy) the regular file ``fmu`` into ``folder``; the source naming it
    relative to the folder's parent. An existing file of that name is replaced, never
    written through (a link in its place is replaced, not followed)."""
    if not fmu.is_file():
        raise SspError(file, element, f"FMU {fmu} does not exist or is not a regular file")
    with contextlib.suppress(FileExistsError):  # a file of that name: refused below
        folder.mkdir(exist_ok=True)
    if folder.is_symlink() or not folder.is_dir():
        raise SspError(file, element, f"{folder} is not a folder (or is a symbolic link): cannot link the FMUs "
                       "into it")
    name = fmu.name
    if f"{folder.name}/{name}" in taken:  # another FMU of that name: this component's own
        name = f"{component}_{name}"
    dest = folder / name
    if dest.is_file() and not dest.is_symlink() and os.path.samefile(dest, fmu):
        return f"{folder.name}/{name}"  # linked already (a rename onto the same file would do nothing)
    tmp = folder / f".{name}.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    try:
        try:
            os.link(fmu, tmp)
        except OSError:  # another file system, or links not allowed: a copy
            shutil.copyfile(fmu, tmp)
        os.replace(tmp, dest)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise SspError(file, element, f"cannot link {fmu} into {folder}: {exc.strerror or exc}") from exc
    return f"{folder.name}/{name}"


def write_parameter_values(
    values: Mapping[str, object], path: str | Path, *, name: str = "parameters"
) -> Path:
    """Write ``{name: value}`` as the ``.ssv`` parameter set ``path`` (called ``name``), in
    the order given; each type is inferred from the Python value (``bool`` Boolean, ``int``
    Integer, ``float`` Real, ``str`` String, see
    :meth:`~rapm_cosim.master.ssp.model.ParameterBinding.from_values`). Written atomically;
    :func:`~rapm_cosim.master.ssp.reader.read_parameter_values` reads it back exactly."""
    path = Path(path)
    root = ET.Element("ssv:ParameterSet", {"xmlns:ssv": SSV, "version": "1.0", "name": name})
    _fill_parameter_set(root, ParameterBinding.from_values(values).parameters)
    ET.indent(root, space="  ")
    atomic_write_bytes(path, ET.tostring(root, encoding="UTF-8", xml_declaration=True))
    return path


def connectors_from_fmus(
    system: SystemDescription, fmu_paths: Mapping[str, str | Path]
) -> SystemDescription:
    """A copy where every connection end missing from a component's ``Connectors`` is
    declared, with kind and type from the FMU's model description, and every enumeration an
    Enumeration connector refers to is defined (``enumerations``, from the FMU's TypeDefinitions)."""
    from rapm_cosim.master.model_descriptions import read_unvalidated

    used: dict[str, list[str]] = {c.name: [] for c in system.components}
    for c in system.connections:
        for elem, conn in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
            if elem in used and conn not in used[elem]:
                used[elem].append(conn)
    new_components = []
    enumerations = {e.name: e for e in system.enumerations}
    for comp in system.components:
        missing = [n for n in used[comp.name] if comp.connector(n) is None]
        undefined = [c.enumeration for c in comp.connectors
                     if c.type == "Enumeration" and c.enumeration and c.enumeration not in enumerations]
        if (missing or undefined) and comp.name in fmu_paths:
            md = read_unvalidated(fmu_paths[comp.name])
            by_name = {v.name: v for v in md.modelVariables}
            added = []
            for n in missing:
                v = by_name.get(n)
                if v is None or v.type not in TYPES:
                    continue  # the master's validation reports it
                if v.causality not in KINDS:
                    continue  # local/independent: no SSP kind matches (the master reports it)
                enum = getattr(v.declaredType, "name", None) if v.type == "Enumeration" else None
                added.append(Connector(name=n, kind=v.causality, type=v.type,
                                       unit=v.unit if v.type == "Real" else None, enumeration=enum))
            comp = dataclasses.replace(comp, connectors=comp.connectors + tuple(added))
            for t in getattr(md, "typeDefinitions", None) or ():  # the FMU's enumeration types its connectors refer to
                refs = {c.enumeration for c in comp.connectors if c.type == "Enumeration"}
                if t.name in refs and t.name not in enumerations and getattr(t, "items", None):
                    enumerations[t.name] = Enumeration(t.name, tuple((i.name, int(i.value)) for i in t.items))
        new_components.append(comp)
    return dataclasses.replace(system, components=tuple(new_components), enumerations=tuple(enumerations.values()))


def _experiment_from_fmus(system: SystemDescription, fmu_paths: Mapping[str, Path]) -> SystemDescription:
    """``system`` with the stop time and step size it does not give taken from its FMUs'
    ``DefaultExperiment`` where they agree (those without one left out), the values the master
    runs it with: the archive then states its experiment for every engine (OMSimulator's
    importer refuses a system without a step). Where they disagree or none gives one, left
    unset (the master then asks for the value)."""
    from rapm_cosim.master.model_descriptions import read_unvalidated

    de = system.default_experiment
    if de is not None and de.stop_time is not None and de.step_size is not None:
        return system
    found: dict[str, set[float]] = {"startTime": set(), "stopTime": set(), "stepSize": set()}
    for path in dict.fromkeys(fmu_paths.values()):
        try:
            fmu_de = read_unvalidated(path).defaultExperiment
        except Exception as exc:  # fmpy raises what its parser meets (AttributeError on no fmiVersion)
            raise SspError(str(path), "modelDescription.xml", f"cannot be read ({type(exc).__name__}: {exc})") from None
        for attr, values in found.items():
            raw = getattr(fmu_de, attr, None) if fmu_de is not None else None
            with contextlib.suppress(TypeError, ValueError):
                values.add(float(raw))  # type: ignore[arg-type]  # None or not a number: left out

    def agreed(given: float | None, attr: str) -> float | None:
        return given if given is not None or len(found[attr]) != 1 else next(iter(found[attr]))

    # the master takes the start time from the FMUs only when the system has no DefaultExperiment
    start = de.start_time if de is not None else agreed(None, "startTime")
    given = de or DefaultExperiment(stop_time=None, step_size=None)
    new = DefaultExperiment(0.0 if start is None else start, agreed(given.stop_time, "stopTime"),
                            agreed(given.step_size, "stepSize"))
    return system if new == de else dataclasses.replace(system, default_experiment=new)


def write_ssp(
    system: SystemDescription, fmu_paths: Mapping[str, str | Path], path: str | Path
) -> Path:
    """Write an ``.ssp`` archive: ``SystemStructure.ssd`` plus every FMU under ``resources/``.

    ``fmu_paths`` maps component names to FMU files (components not in it keep the FMU their
    source points at, resolved as the master does). Components sharing one FMU file share
    one archive entry. Connectors missing for connection ends are declared from the FMUs
    and the parameter bindings are flattened onto the components (see :func:`write_ssd`); a
    stop time or step size the system does not give is the FMUs' (:func:`_experiment_from_fmus`).
    """
    check_system_names(system)
    path = Path(path)
    files: dict[str, Path] = {}
    for comp in system.components:
        if comp.name in fmu_paths:
            files[comp.name] = Path(fmu_paths[comp.name]).resolve()
        elif system.archive_dir is None:
            files[comp.name] = materialize_fmu(system, comp.name, path.parent)
        else:
            raise SspError(
                str(system.origin), f'<ssd:Component name="{comp.name}">',
                "is inside an archive: pass its FMU in fmu_paths",
            )
    system = _experiment_from_fmus(connectors_from_fmus(system, files), files)
    members: dict[Path, str] = {}
    taken: set[str] = set()
    components = []
    for comp in system.components:
        file = files[comp.name]
        if file not in members:
            member = f"resources/{file.name}"
            if member in taken:
                member = f"resources/{comp.name}_{file.name}"
            members[file] = member
            taken.add(member)
        components.append(dataclasses.replace(comp, source=members[file]))
    system = dataclasses.replace(system, components=tuple(components))
    with atomic_output(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(SSD_FILE_NAME, _ssd_bytes(system, flatten_parameters=True))
        for file, member in members.items():
            zf.write(file, member)
    return path
