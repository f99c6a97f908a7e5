"""Connectors and connections of an SSP system: ``ssd:Connector`` (kind, type, unit),
``ssd:Connection`` with its transformation (``ssc:LinearTransformation`` or a Boolean,
Integer or Enumeration mapping table, :class:`~rapm_cosim.master.ssp.model.ValueMapping`),
and the ``ssc:Unit`` definitions the values are in.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from rapm_cosim.master.errors import SspError
from rapm_cosim.master.names import check_connector_name
from rapm_cosim.master.ssp.documents import _boolean_attr, _describe, _float, _qn, _Report, _required, _short
from rapm_cosim.master.ssp.model import (
    BASE_UNIT_EXPONENTS,
    KINDS,
    SSC,
    SSD,
    TYPES,
    Connection,
    Connector,
    Unit,
    ValueMapping,
)
from rapm_cosim.master.ssp.values import Value, coerce_value
from rapm_cosim.master.units import LinearTransformation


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


#: the table transformations of a mapping entry or a connection and the SSP type their values have
_TABLES = {"BooleanMappingTransformation": "Boolean", "IntegerMappingTransformation": "Integer",
           "EnumerationMappingTransformation": "Enumeration"}
