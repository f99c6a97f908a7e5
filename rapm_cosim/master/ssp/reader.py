"""Reading SSP 1.0: ``.ssd`` files, ``.ssp`` archives and ``.ssv`` parameter sets.

Every file is read through the bounded reader (:func:`rapm_cosim.common.files.read_bounded`:
regular files only, at most ``max_xml_bytes``) and every archive is checked
(:func:`~rapm_cosim.common.files.check_zip`) before anything is read from it. What cannot
be read raises :class:`~rapm_cosim.master.errors.SspError` naming the file, the element
and what is wrong (a limit hit: :class:`~rapm_cosim.common.errors.LimitError`).

Supported: one ``ssd:System`` of ``ssd:Component`` s (FMUs) with ``ssd:Connectors``,
``ssd:Connections`` (optionally with an ``ssc:LinearTransformation``),
``ssd:ParameterBindings`` on the system (names ``component.variable``) and on components
(variable names), inline or from an ``.ssv`` file, with an optional ``prefix``;
``ssd:Units``; ``ssd:DefaultExperiment`` (a step size from the Open Simulation Platform
annotation ``osp:FixedStepAlgorithm/@baseStepSize``). Not supported (refused, naming the
element): nested systems, connections to the system's own connectors, signal dictionaries,
parameter mappings, non-linear transformations, the Binary type.
"""

from __future__ import annotations

import dataclasses
import os
import posixpath
import re
import tempfile
import urllib.parse
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from pathlib import Path

from rapm_cosim.common.files import (
    CapReached,
    check_zip,
    check_zip_file,
    copy_bounded,
    limits,
    over_cap,
    read_bounded,
    read_member,
)
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.names import check_component_name, check_connector_name, check_parameter_names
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
    Parameter,
    ParameterBinding,
    SystemDescription,
    Unit,
)
from rapm_cosim.master.ssp.values import Value, coerce_value
from rapm_cosim.master.units import LinearTransformation

__all__ = [
    "check_fmu",
    "contained_source",
    "materialize_fmu",
    "read_parameter_values",
    "read_ssd",
    "read_ssp",
    "read_system",
]

_PREFIX = {SSD: "ssd", SSC: "ssc", SSV: "ssv", OSP: "osp"}


def read_system(path: str | Path) -> SystemDescription:
    """Read a ``.ssd`` file, a ``.ssp`` archive, or a directory holding ``SystemStructure.ssd``."""
    path = Path(path)
    if path.is_dir():
        return read_ssd(path / SSD_FILE_NAME)
    if path.suffix.lower() == ".ssp":
        return read_ssp(path)
    return read_ssd(path)


def read_ssd(path: str | Path) -> SystemDescription:
    """Read an ``.ssd`` file; ``.ssv`` sources are read relative to it."""
    path = Path(path)
    data = _read_file(path, "system description")
    folder = path.resolve().parent  # an .ssd that is a link: the sources are beside its target

    def load(source: str) -> tuple[str, bytes]:
        file = contained_source(source, folder, str(path), f'<ssd:ParameterBinding source="{source}">')
        return str(file), _read_file(file, "parameter file")

    system = _parse_ssd(data, str(path), load)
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


def _xml(data: bytes, file: str) -> ET.Element:
    """The root element of ``data`` (:class:`SspError` naming ``file`` if not well-formed)."""
    # fed in chunks: a signal's handler runs between them (a large file parses for seconds
    # inside expat, where Python cannot raise the KeyboardInterrupt or Interrupted)
    parser = ET.XMLParser()
    try:
        view = memoryview(data)
        for start in range(0, len(view), _PARSE_CHUNK):
            parser.feed(view[start:start + _PARSE_CHUNK])
        return parser.close()
    except ET.ParseError as exc:
        raise SspError(file, "XML", f"is not well-formed: {exc}") from None


def _parameter_set_document(data: bytes, file: str) -> ET.Element:
    """The ``ssv:ParameterSet`` root element of the ``.ssv`` document ``data``."""
    return _check_parameter_set(_xml(data, file), file)


def _check_parameter_set(set_el: ET.Element, file: str) -> ET.Element:
    if set_el.tag != _qn(SSV, "ParameterSet"):
        raise SspError(
            file, f"<{_short(set_el.tag)}>", f"expected ssv:ParameterSet (namespace {SSV})"
        )
    return set_el


def read_ssp(path: str | Path, ssd_name: str = SSD_FILE_NAME) -> SystemDescription:
    """Read the ``.ssd`` (by default ``SystemStructure.ssd`` at the root) of an ``.ssp``."""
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

        def load(source: str) -> tuple[str, bytes]:
            member = _archive_member(source, base)
            where = f"{path}!/{member}"
            try:
                return where, read_member(zf, member, where)
            except KeyError:
                raise SspError(where, "file", "not in the archive") from None

        system = _parse_ssd(data, f"{path}!/{ssd_name}", load)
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


def _parse_ssd(
    data: bytes, file: str, load: Callable[[str], tuple[str, bytes]]
) -> SystemDescription:
    root = _xml(data, file)
    if root.tag != _qn(SSD, "SystemStructureDescription"):
        raise SspError(
            file,
            f"<{_short(root.tag)}>",
            f"the root element must be ssd:SystemStructureDescription (namespace {SSD})",
        )
    systems = root.findall(_qn(SSD, "System"))
    if len(systems) != 1:
        raise SspError(file, _describe(root), f"must hold one ssd:System, found {len(systems)}")
    system_el = systems[0]
    system_name = _required(system_el, "name", file)

    components: list[Component] = []
    elements = system_el.find(_qn(SSD, "Elements"))
    for el in elements if elements is not None else ():
        if el.tag == _qn(SSD, "Component"):
            components.append(_parse_component(el, file, load))
        elif el.tag == _qn(SSD, "System"):
            raise SspError(file, _describe(el), "nested systems are not supported")
        elif el.tag == _qn(SSD, "SignalDictionaryReference"):
            raise SspError(file, _describe(el), "signal dictionaries are not supported")
        else:
            raise SspError(file, _describe(el), "unknown element in ssd:Elements")
    if not components:
        raise SspError(file, _describe(system_el), "has no ssd:Component")
    names = [c.name for c in components]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise SspError(file, _describe(system_el), f"duplicate component names {duplicates}")

    connections: list[Connection] = []
    conns = system_el.find(_qn(SSD, "Connections"))
    for el in conns.findall(_qn(SSD, "Connection")) if conns is not None else ():
        connections.append(_parse_connection(el, file))

    bindings = _parse_bindings(system_el, file, load)

    experiment = None
    de = root.find(_qn(SSD, "DefaultExperiment"))
    if de is not None:
        step = None
        for alg in de.iter(_qn(OSP, "FixedStepAlgorithm")):
            step = _float(alg, "baseStepSize", file)
        start = _float(de, "startTime", file, 0.0)
        experiment = DefaultExperiment(
            start_time=0.0 if start is None else start,
            stop_time=_float(de, "stopTime", file),
            step_size=step,
        )

    return SystemDescription(
        name=system_name,
        components=tuple(components),
        connections=tuple(connections),
        parameter_bindings=bindings,
        default_experiment=experiment,
        description_name=root.get("name"),
        units=_parse_units(root.find(_qn(SSD, "Units")), file),
    )


def _parse_units(units_el: ET.Element | None, file: str) -> tuple[Unit, ...]:
    """The ``ssc:Unit`` definitions of an ``ssd:Units`` element."""
    units = []
    for el in units_el.findall(_qn(SSC, "Unit")) if units_el is not None else ():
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
        units.append(Unit(name, exps, 1.0 if factor is None else factor, 0.0 if offset is None else offset))
    return tuple(units)


def _parse_component(
    el: ET.Element, file: str, load: Callable[[str], tuple[str, bytes]]
) -> Component:
    name = check_component_name(_required(el, "name", file), file, _describe(el))
    source = _required(el, "source", file)
    ctype = el.get("type", FMU_TYPE)
    if ctype != FMU_TYPE:
        raise SspError(file, _describe(el), f"type {ctype!r} is not supported (only {FMU_TYPE})")
    connectors = []
    conns = el.find(_qn(SSD, "Connectors"))
    for c in conns.findall(_qn(SSD, "Connector")) if conns is not None else ():
        connectors.append(_parse_connector(c, file))
    return Component(
        name=name,
        source=source,
        connectors=tuple(connectors),
        parameter_bindings=_parse_bindings(el, file, load),
    )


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
    for attr in ("startElement", "endElement"):
        if not el.get(attr):
            raise SspError(
                file,
                _describe(el),
                f"attribute {attr!r} is missing: connections to the system's own connectors "
                "are not supported",
            )
    transformation = None
    for child in el:
        local = _short(child.tag)
        if child.tag == _qn(SSC, "LinearTransformation"):
            factor = _float(child, "factor", file, 1.0)
            offset = _float(child, "offset", file, 0.0)
            transformation = LinearTransformation(
                factor=1.0 if factor is None else factor, offset=0.0 if offset is None else offset
            )
        elif local.endswith("Transformation"):
            raise SspError(file, _describe(el), f"{local} is not supported")
    return Connection(
        start_element=_required(el, "startElement", file),
        start_connector=_required(el, "startConnector", file),
        end_element=_required(el, "endElement", file),
        end_connector=_required(el, "endConnector", file),
        transformation=transformation,
        suppress_unit_conversion=el.get("suppressUnitConversion", "false").strip() in ("true", "1"),
    )


def _parse_bindings(
    owner: ET.Element, file: str, load: Callable[[str], tuple[str, bytes]]
) -> tuple[ParameterBinding, ...]:
    container = owner.find(_qn(SSD, "ParameterBindings"))
    if container is None:
        return ()
    bindings = []
    for el in container.findall(_qn(SSD, "ParameterBinding")):
        btype = el.get("type", "application/x-ssp-parameter-set")
        if btype != "application/x-ssp-parameter-set":
            raise SspError(file, _describe(el), f"type {btype!r} is not supported")
        if el.find(_qn(SSD, "ParameterMapping")) is not None:
            raise SspError(file, _describe(el), "ssd:ParameterMapping is not supported")
        prefix = el.get("prefix", "")
        source = el.get("source")
        inline = el.find(_qn(SSD, "ParameterValues"))
        if source is not None and inline is not None:
            raise SspError(file, _describe(el), "has both a source and inline ssd:ParameterValues")
        if source is not None:
            if "#" in source:
                raise SspError(file, _describe(el), "source fragments ('#...') are not supported")
            where, data = load(source)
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
        bindings.append(
            ParameterBinding(
                parameters=_parse_parameter_set(set_el, where),
                prefix=prefix,
                source=source,
                name=set_el.get("name", "parameters"),
            )
        )
    return tuple(bindings)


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
        params.append(Parameter(name=name, type=local, value=value))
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


def contained_source(source: str, folder: Path, file: str, element: str) -> Path:
    """The file ``source`` names, relative to ``folder`` (the ``.ssd``'s), resolved (symbolic
    links followed) and inside ``folder``; a URI (``file:`` included) or a path that resolves
    outside the folder (``../x.fmu``, an absolute path elsewhere, a link inside the folder to
    a file outside it) raises :class:`SspError` naming ``file``, ``element`` and the rule.

    Every reader of a system on disk (run, export, check-swap's systems, the studies) takes
    its sources through here: a system names only the files it is shipped with."""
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


def materialize_fmu(system: SystemDescription, component: str, dest_dir: Path) -> Path:
    """A path on disk to ``component``'s FMU.

    A source in a ``.ssd`` is resolved relative to the ``.ssd`` and must be inside its folder
    (:func:`contained_source`; a URI is refused, ``file:`` included, in an ``.ssp`` as in an
    ``.ssd``); a system made in Python (no ``origin``) names its FMUs as it likes; a
    source inside an ``.ssp`` is extracted into a new directory under ``dest_dir`` (keeping
    its file name, which the FMU swap messages show).
    Raises :class:`SspError` if the FMU cannot be found.
    """
    comp = system.component(component)
    origin = system.origin
    element = f'<ssd:Component name="{component}" source="{comp.source}">'
    _refuse_uri(comp.source, str(origin or "<system>"), element)
    if system.archive_dir is not None and origin is not None:
        member = _archive_member(comp.source, system.archive_dir)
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
    if origin is not None:  # a file on disk: its folder's files only
        path = contained_source(comp.source, origin.parent, str(origin), element)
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
