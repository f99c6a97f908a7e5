"""SSP 1.0 system descriptions: read and write ``.ssd`` files and ``.ssp`` archives.

The object model is a set of frozen dataclasses (:class:`SystemDescription`,
:class:`Component`, :class:`Connector`, :class:`Connection`, :class:`ParameterBinding`,
:class:`Parameter`, :class:`DefaultExperiment`) holding what a flat, fixed-step
co-simulation needs:

* one ``ssd:System`` whose ``ssd:Elements`` are ``ssd:Component`` s with a ``source`` (an
  FMU path relative to the ``.ssd``, or inside the ``.ssp`` archive, or a ``file:`` URI) and
  their ``ssd:Connectors`` (kind input/output/inout/parameter/calculatedParameter, type
  Real/Integer/Boolean/String; the type may be left out);
* ``ssd:Connections`` between component connectors, optionally with an
  ``ssc:LinearTransformation`` (``end = factor * start + offset``);
* ``ssd:ParameterBindings`` on the system (parameter names ``component.variable``) and on
  components (plain variable names), each an inline ``ssv:ParameterSet`` or a ``source``
  ``.ssv`` file, with the optional ``prefix`` prepended to every name;
* ``ssd:DefaultExperiment`` (``startTime``, ``stopTime``; a step size from the Open
  Simulation Platform annotation ``osp:FixedStepAlgorithm/@baseStepSize`` if present).

Not supported (an :class:`~rapm_cosim.master.errors.SspError` names the element): nested
systems, connections to the system's own connectors, signal dictionaries, parameter
mappings, non-linear transformations, Enumeration/Binary types.

The writer (:func:`write_ssd`, :func:`write_ssp`) produces what libcosim
(``CosimExecution.from_ssp_file``) loads: libcosim reads only component-level parameter
bindings and only the first parameter set of each component, and requires each connection
end to be a declared connector with a type; so by default the writer merges every binding
that applies to a component (its own, then the system's, which take precedence) into one
inline ``ssv:ParameterSet`` on the component, and :func:`write_ssp` declares the missing
connectors from the FMUs' model descriptions. A step size is written as the OSP annotation.
"""

from __future__ import annotations

import dataclasses
import posixpath
import re
import shutil
import tempfile
import urllib.parse
import urllib.request
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rapm_cosim.common.files import (
    atomic_output,
    atomic_write_bytes,
    check_zip,
    check_zip_file,
    read_bounded,
    read_member,
)
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.units import LinearTransformation, parse_unit

__all__ = [
    "SSC",
    "SSD",
    "SSV",
    "Component",
    "Connection",
    "Connector",
    "DefaultExperiment",
    "LinearTransformation",
    "Parameter",
    "ParameterBinding",
    "SystemDescription",
    "Unit",
    "connectors_from_fmus",
    "materialize_fmu",
    "read_ssd",
    "read_ssp",
    "read_system",
    "write_ssd",
    "write_ssp",
]

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
_PREFIX = {SSD: "ssd", SSC: "ssc", SSV: "ssv", OSP: "osp"}

FMU_TYPE = "application/x-fmu-sharedlibrary"
KINDS = ("input", "output", "inout", "parameter", "calculatedParameter")
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
#: the exponent attributes of ssc:BaseUnit, in the schema's order
BASE_UNIT_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SSD_FILE_NAME = "SystemStructure.ssd"

Value = float | int | bool | str


# --------------------------------------------------------------------------------------
# object model
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Connector:
    """A component's port: ``kind`` as in SSP, ``type`` Real/Integer/Boolean/String/Enumeration
    or None; ``enumeration`` names an Enumeration connector's type (``ssc:Enumeration/@name``)."""

    name: str
    kind: str
    type: str | None = "Real"
    unit: str | None = None
    enumeration: str | None = None


@dataclass(frozen=True)
class Unit:
    """An ``ssc:Unit``: ``value_SI = factor * value + offset``, SI exponents in
    :data:`BASE_UNIT_EXPONENTS` order (kg, m, s, A, K, mol, cd, rad)."""

    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Parameter:
    """One parameter value of a parameter set; ``type`` is Real/Integer/Boolean/String."""

    name: str
    type: str
    value: Value


@dataclass(frozen=True)
class ParameterBinding:
    """A parameter set bound to a component (names are variable names) or to the system
    (names are ``component.variable``); ``prefix`` is prepended to every name.

    ``source`` is the ``.ssv`` file it was read from (None: inline); ``name`` the set's name.
    """

    parameters: tuple[Parameter, ...]
    prefix: str = ""
    source: str | None = None
    name: str = "parameters"

    def names(self) -> tuple[str, ...]:
        """The parameter names with the prefix applied."""
        return tuple(self.prefix + p.name for p in self.parameters)


@dataclass(frozen=True)
class Component:
    """An FMU instance of the system; ``source`` is relative to the system description."""

    name: str
    source: str
    connectors: tuple[Connector, ...] = ()
    parameter_bindings: tuple[ParameterBinding, ...] = ()

    def connector(self, name: str) -> Connector | None:
        """The declared connector called ``name``, or None."""
        for c in self.connectors:
            if c.name == name:
                return c
        return None


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector -> end_element.end_connector``."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    transformation: LinearTransformation | None = None
    #: SSP ``suppressUnitConversion``: no unit conversion; the transformation (if any) alone
    suppress_unit_conversion: bool = False

    def __str__(self) -> str:
        return (
            f"{self.start_element}.{self.start_connector} -> "
            f"{self.end_element}.{self.end_connector}"
        )


@dataclass(frozen=True)
class DefaultExperiment:
    """Default start/stop time [s] and (OSP annotation) fixed step size [s]."""

    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None


@dataclass(frozen=True)
class SystemDescription:
    """A flat SSP system.

    ``origin`` is the ``.ssd`` file or ``.ssp`` archive it was read from (None if built in
    code; then component sources are relative to the current directory or absolute);
    ``archive_dir`` is the directory of the ``.ssd`` inside the archive (``""``: its root).
    """

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    parameter_bindings: tuple[ParameterBinding, ...] = ()
    default_experiment: DefaultExperiment | None = None
    description_name: str | None = None
    #: the ``ssd:Units`` of the description (written for every unit the connectors use)
    units: tuple[Unit, ...] = ()
    origin: Path | None = field(default=None, compare=False)
    archive_dir: str | None = field(default=None, compare=False)

    @property
    def component_names(self) -> tuple[str, ...]:
        """The component names in the order of the system description."""
        return tuple(c.name for c in self.components)

    def component(self, name: str) -> Component:
        """The component called ``name`` (KeyError naming the available ones if none)."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"no component {name!r} (components: {', '.join(self.component_names)})")

    def with_source(self, component: str, source: str | Path) -> SystemDescription:
        """A copy with ``component``'s FMU replaced by ``source`` (a path on disk)."""
        comp = self.component(component)
        new = dataclasses.replace(comp, source=Path(source).resolve().as_uri())
        return dataclasses.replace(
            self, components=tuple(new if c is comp else c for c in self.components)
        )

    def unit_definitions(self) -> dict[str, tuple[float, float, tuple[int, ...]]]:
        """The ``ssd:Units`` as ``name -> (factor, offset, exponents)`` (as
        :func:`rapm_cosim.master.units.parse_unit` gives)."""
        return {u.name: (u.factor, u.offset, u.exponents) for u in self.units}

    def split_name(self, qualified: str) -> tuple[str, str] | None:
        """Split ``component.variable`` at the longest matching component name."""
        best = None
        for name in self.component_names:
            if qualified.startswith(name + ".") and (best is None or len(name) > len(best)):
                best = name
        if best is None:
            return None
        return best, qualified[len(best) + 1 :]

    def parameter_values(self) -> dict[tuple[str, str], Parameter]:
        """Every bound parameter as ``{(component, variable): Parameter}``.

        Component bindings are applied in document order, then the system's bindings, which
        take precedence. System-level names matching no component are left out (see
        :meth:`unresolved_system_parameters`).
        """
        values: dict[tuple[str, str], Parameter] = {}
        for comp in self.components:
            for binding in comp.parameter_bindings:
                for name, p in zip(binding.names(), binding.parameters, strict=True):
                    values[(comp.name, name)] = p
        for binding in self.parameter_bindings:
            for name, p in zip(binding.names(), binding.parameters, strict=True):
                split = self.split_name(name)
                if split is not None:
                    values[split] = p
        return values

    def unresolved_system_parameters(self) -> list[str]:
        """System-level parameter names whose prefix names no component."""
        return [
            name
            for b in self.parameter_bindings
            for name in b.names()
            if self.split_name(name) is None
        ]


# --------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------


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
    try:
        data = read_bounded(path, what="system description")
    except OSError as exc:
        raise SspError(str(path), "file", f"cannot be read: {exc.strerror or exc}") from exc

    def load(source: str) -> tuple[str, bytes]:
        file = _local_path(source, path.parent)
        try:
            return str(file), read_bounded(file, what="parameter file")
        except OSError as exc:
            raise SspError(str(file), "file", f"cannot be read: {exc.strerror or exc}") from exc

    system = _parse_ssd(data, str(path), load)
    return dataclasses.replace(system, origin=path.resolve(), archive_dir=None)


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
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise SspError(file, "XML", f"is not well-formed: {exc}") from None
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
    name = _required(el, "name", file)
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
    name = _required(el, "name", file)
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
            ssv_file, data = load(source)
            try:
                set_el = ET.fromstring(data)
            except ET.ParseError as exc:
                raise SspError(ssv_file, "XML", f"is not well-formed: {exc}") from None
            where = ssv_file
        elif inline is not None:
            found = inline.find(_qn(SSV, "ParameterSet"))
            where = file
            if found is None:
                raise SspError(file, _describe(inline), "holds no ssv:ParameterSet")
            set_el = found
        else:
            raise SspError(file, _describe(el), "has neither a source nor ssd:ParameterValues")
        if set_el.tag != _qn(SSV, "ParameterSet"):
            raise SspError(
                where, f"<{_short(set_el.tag)}>", f"expected ssv:ParameterSet (namespace {SSV})"
            )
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
        try:
            value: Value
            if local == "Real":
                value = float(raw)
            elif local == "Integer":
                value = int(raw)
            elif local == "Boolean":
                if raw not in ("true", "false", "1", "0"):
                    raise ValueError(raw)
                value = raw in ("true", "1")
            elif local in ("String", "Enumeration"):  # an Enumeration value is an item name
                value = raw
            else:
                raise SspError(file, _describe(el), f"type ssv:{local} is not supported")
        except ValueError:
            raise SspError(
                file, _describe(el), f"value {raw!r} is not a valid {local}"
            ) from None
        params.append(Parameter(name=name, type=local, value=value))
    return tuple(params)


def _is_uri(source: str) -> bool:
    scheme = urllib.parse.urlsplit(source).scheme
    return len(scheme) > 1  # a one-letter "scheme" is a Windows drive letter


def _local_path(source: str, base_dir: Path) -> Path:
    """A file-system path for ``source`` relative to ``base_dir`` (or a ``file:`` URI)."""
    if _is_uri(source):
        parts = urllib.parse.urlsplit(source)
        if parts.scheme != "file":
            raise SspError(source, "source", f"URI scheme {parts.scheme!r} is not supported")
        return Path(urllib.request.url2pathname(parts.path))
    path = Path(source)
    return path if path.is_absolute() else base_dir / path


def _archive_member(source: str, base: str) -> str:
    member = posixpath.normpath(posixpath.join(base, source))
    if member.startswith("../") or member == "..":
        raise SspError(source, "source", "points outside the archive")
    return member


def materialize_fmu(system: SystemDescription, component: str, dest_dir: Path) -> Path:
    """A path on disk to ``component``'s FMU.

    A source in a ``.ssd`` (or a ``file:`` URI) is resolved relative to the ``.ssd``; a
    source inside an ``.ssp`` is extracted into a new directory under ``dest_dir`` (keeping
    its file name, which the FMU swap messages show).
    Raises :class:`SspError` if the FMU cannot be found.
    """
    comp = system.component(component)
    origin = system.origin
    if system.archive_dir is not None and origin is not None and not _is_uri(comp.source):
        member = _archive_member(comp.source, system.archive_dir)
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", component)
        target = Path(tempfile.mkdtemp(prefix=f"ssp_{safe}_", dir=dest_dir)) / posixpath.basename(
            member
        )
        try:
            with zipfile.ZipFile(origin) as zf:
                check_zip(zf, str(origin))
                with zf.open(member) as src, target.open("wb") as dst:
                    shutil.copyfileobj(src, dst)
        except KeyError:
            raise SspError(
                f"{origin}!/{member}",
                f'<ssd:Component name="{component}">',
                "FMU not in the archive",
            ) from None
        check_fmu(target)
        return target
    base = origin.parent if origin is not None else Path.cwd()
    path = _local_path(comp.source, base)
    if not path.is_file():
        raise SspError(
            str(origin or "<system>"),
            f'<ssd:Component name="{component}" source="{comp.source}">',
            f"FMU {path} " + ("is a directory, not an .fmu file" if path.is_dir() else "does not exist"),
        )
    check_fmu(path)
    return path


def check_fmu(path: str | Path, what: str = "FMU") -> None:
    """Refuse an FMU that is not a regular file or whose archive exceeds the reading limits
    (:class:`~rapm_cosim.common.errors.LimitError` naming the limit), before fmpy opens it."""
    check_zip_file(path, what)


# --------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------


def _sub(parent: ET.Element, tag: str, **attrib: str | None) -> ET.Element:
    """A child element with the attributes that are not None."""
    return ET.SubElement(parent, tag, {k: v for k, v in attrib.items() if v is not None})


def _fmt(value: Value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parameter_set(parent: ET.Element, name: str, parameters: Iterable[Parameter]) -> None:
    pset = _sub(parent, "ssv:ParameterSet", version="1.0", name=name)
    params = _sub(pset, "ssv:Parameters")
    for p in parameters:
        el = _sub(params, "ssv:Parameter", name=p.name)
        _sub(el, f"ssv:{p.type}", value=_fmt(p.value))


def _ssd_tree(system: SystemDescription, *, flatten_parameters: bool) -> ET.Element:
    """The ``ssd:SystemStructureDescription`` element, in the order the SSP 1.0 schema
    requires: ``ssd:System`` (its ``ssd:ParameterBindings``, then ``ssd:Elements``, then
    ``ssd:Connections``), ``ssd:Units`` (every unit a connector uses, SSP 1.0 §4.4.2, §5.1),
    ``ssd:DefaultExperiment``."""
    root = ET.Element(
        "ssd:SystemStructureDescription",
        {
            "xmlns:ssd": SSD,
            "xmlns:ssc": SSC,
            "xmlns:ssv": SSV,
            "xmlns:osp": OSP,
            "name": system.description_name or system.name,
            "version": "1.0",
        },
    )
    sys_el = _sub(root, "ssd:System", name=system.name)
    if not flatten_parameters and system.parameter_bindings:
        _write_bindings(sys_el, system.parameter_bindings)  # TElement: before Elements
    elements = _sub(sys_el, "ssd:Elements")
    merged = system.parameter_values() if flatten_parameters else {}
    for comp in system.components:
        _write_component(elements, comp, merged if flatten_parameters else None)
    if system.connections:
        _write_connections(_sub(sys_el, "ssd:Connections"), system.connections)
    _write_units(root, _units_used(system))
    if system.default_experiment is not None:
        _write_default_experiment(root, system.default_experiment)
    ET.indent(root, space="  ")
    return root


def _write_component(elements: ET.Element, comp: Component,
                     merged: Mapping[tuple[str, str], Parameter] | None) -> None:
    """One ``ssd:Component``: its connectors and parameter bindings (``merged``: every
    parameter value of the system, flattened onto the component, or None to keep the
    bindings as they are)."""
    c_el = _sub(elements, "ssd:Component", name=comp.name, source=comp.source, type=FMU_TYPE)
    if comp.connectors:
        conns = _sub(c_el, "ssd:Connectors")
        for con in comp.connectors:
            con_el = _sub(conns, "ssd:Connector", name=con.name, kind=con.kind)
            if con.type == "Enumeration":
                if con.enumeration:  # ssc:Enumeration needs the enumeration's name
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


def _write_units(root: ET.Element, units: Sequence[Unit]) -> None:
    if units:
        units_el = _sub(root, "ssd:Units")
        for u in units:
            u_el = _sub(units_el, "ssc:Unit", name=u.name)
            attrs = {k: str(e) for k, e in zip(BASE_UNIT_EXPONENTS, u.exponents, strict=True) if e}
            attrs["factor"] = repr(float(u.factor))
            if u.offset:
                attrs["offset"] = repr(float(u.offset))
            _sub(u_el, "ssc:BaseUnit", **attrs)


def _write_default_experiment(root: ET.Element, de: DefaultExperiment) -> None:
    de_el = _sub(
        root,
        "ssd:DefaultExperiment",
        startTime=repr(float(de.start_time)),
        stopTime=None if de.stop_time is None else repr(float(de.stop_time)),
    )
    if de.step_size is not None:
        ann = _sub(
            _sub(de_el, "ssd:Annotations"), "ssc:Annotation", type="com.opensimulationplatform"
        )
        _sub(
            _sub(ann, "osp:Algorithm"),
            "osp:FixedStepAlgorithm",
            baseStepSize=repr(float(de.step_size)),
        )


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
    system: SystemDescription, path: str | Path, *, flatten_parameters: bool = True
) -> Path:
    """Write ``system`` as an ``.ssd`` file (parameter sets inline).

    With ``flatten_parameters`` (the default, what libcosim needs) every binding that
    applies to a component is written as one parameter set on that component; otherwise
    the bindings are written where they are (system-level bindings are ignored by libcosim).
    Component sources are written as they are (relative to the new file's directory).
    """
    path = Path(path)
    atomic_write_bytes(path, _ssd_bytes(system, flatten_parameters))
    return path


def connectors_from_fmus(
    system: SystemDescription, fmu_paths: Mapping[str, str | Path]
) -> SystemDescription:
    """A copy where every connection end missing from a component's ``Connectors`` is
    declared, with kind and type from the FMU's model description."""
    from fmpy import read_model_description

    used: dict[str, list[str]] = {c.name: [] for c in system.components}
    for c in system.connections:
        for elem, conn in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
            if elem in used and conn not in used[elem]:
                used[elem].append(conn)
    new_components = []
    for comp in system.components:
        missing = [n for n in used[comp.name] if comp.connector(n) is None]
        if missing and comp.name in fmu_paths:
            md = read_model_description(str(fmu_paths[comp.name]), validate=False)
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
        new_components.append(comp)
    return dataclasses.replace(system, components=tuple(new_components))


def write_ssp(
    system: SystemDescription, fmu_paths: Mapping[str, str | Path], path: str | Path
) -> Path:
    """Write an ``.ssp`` archive: ``SystemStructure.ssd`` plus every FMU under ``resources/``.

    ``fmu_paths`` maps component names to FMU files (components not in it keep the FMU their
    source points at, resolved as the master does). Components sharing one FMU file share
    one archive entry. Connectors missing for connection ends are declared from the FMUs
    and the parameter bindings are flattened onto the components (see :func:`write_ssd`).
    """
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
    system = connectors_from_fmus(system, files)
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
