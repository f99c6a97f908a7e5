"""Parameter bindings of an SSP system: ``ssd:ParameterBinding`` (inline or from an ``.ssv``
file, with a ``prefix``), its ``ssd:ParameterMapping`` (inline or an ``.ssm`` file; linear and
table transformations) and the ``ssv:ParameterSet`` values.
"""

from __future__ import annotations

import dataclasses
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from rapm_cosim.master.errors import CosimWarning, SspError
from rapm_cosim.master.names import check_parameter_names
from rapm_cosim.master.ssp.connections import _TABLES, _linear, _parse_units, _value_mapping
from rapm_cosim.master.ssp.documents import (
    _boolean_attr,
    _check_parameter_set,
    _describe,
    _qn,
    _Report,
    _required,
    _short,
    _xml,
)
from rapm_cosim.master.ssp.model import SSC, SSD, SSM, SSV, TYPES, Parameter, ParameterBinding, Unit, ValueMapping
from rapm_cosim.master.ssp.sources import _Place
from rapm_cosim.master.ssp.values import Value, coerce_value
from rapm_cosim.master.units import LinearTransformation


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
