"""The planner's connection phase: both ends of every connection checked (causality,
variability, type, shape, units, mapping), and the links and step-order edges it gives."""

from __future__ import annotations

import math
from typing import Any

from rapm_cosim.master.dependencies import order_edge
from rapm_cosim.master.fmi3 import INTEGER_RANGES, fixed_shape, unsupported_reason
from rapm_cosim.master.plan_state import PlannerState, _enum_name, _hint, _names
from rapm_cosim.master.plan_types import FLOAT_TYPES, VALUE_TYPES, Link, LinkMapping
from rapm_cosim.master.units import UnitCheck, unit_transformation


class ConnectionPhase(PlannerState):
    """Phase 4 of the planner."""

    # ---- phase 4: connections
    def connect(self) -> None:
        for c in self.system.connections:
            ends = self._connection_ends(c)
            if ends is None:
                continue
            sv, ev = ends
            ok = self._connection_ok(c, sv, ev)
            key = (c.end_element, c.end_connector)
            self.sources_of.setdefault(key, []).append(f"{c.start_element}.{c.start_connector}")
            if ok:
                self._link(c, ev)
        for (comp, var), srcs in self.sources_of.items():
            if len(srcs) > 1:
                self.problems.append(
                    f"input {comp}.{var} has {len(srcs)} sources ({', '.join(srcs)}); "
                    "an input takes at most one"
                )

    def _connection_ends(self, c: Any) -> tuple[Any, Any] | None:
        """The FMU variables at both ends of connection ``c``, or None (problems noted)."""
        ok = True
        for elem in (c.start_element, c.end_element):
            if elem not in self.names:
                ok = False
                if self.system.unread(elem):
                    continue
                self.problems.append(
                    f"connection {c}: no component {elem!r} (components: {_names(self.names)})"
                )
                ok = False
        if not ok or c.start_element not in self.mds or c.end_element not in self.mds:
            return None
        sv = self.variables[c.start_element].get(c.start_connector)
        ev = self.variables[c.end_element].get(c.end_connector)
        if sv is None:
            outs = [v.name for v in self.mds[c.start_element].modelVariables
                    if v.causality == "output"]
            self.problems.append(
                f"connection {c}: {c.start_element} has no variable {c.start_connector!r}"
                f"{_hint(c.start_connector, outs)}; its FMU {self.fmu_files[c.start_element].name} "
                f"has outputs: {_names(outs)}"
            )
        if ev is None:
            ins = [v.name for v in self.mds[c.end_element].modelVariables
                   if v.causality in ("input", "parameter")]
            self.problems.append(
                f"connection {c}: {c.end_element} has no variable {c.end_connector!r}"
                f"{_hint(c.end_connector, ins)}; its FMU {self.fmu_files[c.end_element].name} "
                f"has inputs/parameters: {_names(ins)}"
            )
        if sv is None or ev is None:
            return None
        return sv, ev

    def _connection_ok(self, c: Any, sv: Any, ev: Any) -> bool:
        """Causality, variability and type of both ends (problems noted)."""
        found = []
        if ev.causality not in ("input", "parameter"):
            found.append(
                f"connection {c}: the end {c.end_element}.{c.end_connector} has causality "
                f"{ev.causality!r}; a connection must end at an input (or a parameter)"
            )
        if sv.causality != "output":
            found.append(
                f"connection {c}: the start {c.start_element}.{c.start_connector} has causality "
                f"{sv.causality!r}; a connection must start at an output"
            )
        if ev.causality == "parameter" and ev.variability not in ("fixed", "tunable"):
            found.append(
                f"connection {c}: the end {c.end_element}.{c.end_connector} is a parameter "
                f"with variability {ev.variability!r}; it cannot be set"
            )
        unrunnable = [f"connection {c}: {end} {why.split(' ', 1)[1]}"
                      for end, v in ((f"{c.start_element}.{c.start_connector}", sv),
                                     (f"{c.end_element}.{c.end_connector}", ev))
                      if (why := unsupported_reason(v))]
        found += unrunnable
        if unrunnable:
            pass  # a clock's type and shape are not compared: the master runs neither end
        elif fixed_shape(sv) != fixed_shape(ev):
            found.append(f"connection {c}: {c.start_element}.{c.start_connector} has the shape "
                         f"{list(fixed_shape(sv) or ())} but {c.end_element}.{c.end_connector} "
                         f"{list(fixed_shape(ev) or ())}; an array connects to an array of the same dimensions")
        elif c.mapping is not None:
            found += self._mapping_problems(c, sv, ev)
        elif sv.type != ev.type:
            found.append(
                f"connection {c}: type mismatch, {c.start_element}.{c.start_connector} is "
                f"{sv.type} but {c.end_element}.{c.end_connector} is {ev.type}"
            )
        elif sv.type not in VALUE_TYPES:
            found.append(f"connection {c}: {sv.type} connections are not supported")
        elif sv.type == "Enumeration" and _enum_name(sv) != _enum_name(ev):
            found.append(
                f"connection {c}: {c.start_element}.{c.start_connector} is an Enumeration of type "
                f"{_enum_name(sv)!r} but {c.end_element}.{c.end_connector} one of type {_enum_name(ev)!r}"
            )
        if c.transformation is not None and sv.type not in FLOAT_TYPES:
            found.append(
                f"connection {c}: a LinearTransformation needs Real ends, not {sv.type}"
            )
        if not found and sv.type in FLOAT_TYPES and not c.suppress_unit_conversion:
            check = self._unit_check(c, sv, ev)
            if check.status in ("incompatible", "unknown"):
                su, eu = self._unit(c.start_element, c.start_connector, sv), self._unit(
                    c.end_element, c.end_connector, ev)
                why = ("their dimensions differ" if check.status == "incompatible"
                       else "a unit is not defined (no ssd:Units or FMU UnitDefinitions entry, not a known SI unit)")
                found.append(
                    f"connection {c}: units do not convert, {c.start_element}.{c.start_connector} "
                    f"is in {su!r} but {c.end_element}.{c.end_connector} in {eu!r} ({why}); "
                    "connect ports of convertible units, or set suppressUnitConversion=\"true\" "
                    "(with a LinearTransformation if a scaling is needed)"
                )
        self.problems += found
        return not found

    def _mapping_problems(self, c: Any, sv: Any, ev: Any) -> list[str]:
        """What makes connection ``c``'s mapping transformation unusable between ``sv`` and ``ev``:
        Boolean maps Boolean ends, Integer maps Integer and Enumeration ends (an Enumeration by
        its item values), Enumeration maps Enumeration ends by item names; every value it maps
        to must be one the end takes."""
        m = c.mapping
        allowed = {"Boolean": ("Boolean",), "Integer": (*INTEGER_RANGES, "Enumeration"),
                   "Enumeration": ("Enumeration",)}[m.kind]
        bad = [f"{end} is {v.type}" for end, v in ((f"{c.start_element}.{c.start_connector}", sv),
                                                  (f"{c.end_element}.{c.end_connector}", ev))
               if v.type not in allowed]
        if bad:
            return [f"connection {c}: {m.element} maps {' or '.join(allowed)} values, but {' and '.join(bad)}"]
        try:
            self._link_mapping(c, sv, ev)
        except ValueError as exc:
            return [f"connection {c}: {m.element}: {exc}"]
        return []

    def _link_mapping(self, c: Any, sv: Any, ev: Any) -> LinkMapping:
        """Connection ``c``'s mapping in the FMUs' values (ValueError naming a value that the end
        it belongs to does not take)."""
        m = c.mapping

        def items(v: Any) -> dict[str, int]:
            return {str(i.name): int(i.value) for i in getattr(v.declaredType, "items", None) or []}

        def fmu_value(value: Any, v: Any, end: str) -> Any:
            if m.kind == "Boolean":
                return bool(value)
            declared = items(v)
            if m.kind == "Enumeration":
                if value not in declared:
                    raise ValueError(f"{value!r} is not an item of {end}'s enumeration {_enum_name(v)!r} "
                                     f"(items: {', '.join(declared) or 'none declared'})")
                return declared[value]
            if v.type == "Enumeration":
                if value not in declared.values():
                    raise ValueError(f"{value!r} is not a value of {end}'s enumeration {_enum_name(v)!r} "
                                     f"(values: {', '.join(f'{k}={n}' for k, n in declared.items()) or 'none'})")
            else:
                low, high = INTEGER_RANGES[v.type]
                if not low <= int(value) <= high:
                    raise ValueError(f"{value!r} is out of the range of {end}, {v.type} [{low}, {high}]")
            return int(value)

        start, end = f"{c.start_element}.{c.start_connector}", f"{c.end_element}.{c.end_connector}"
        table = tuple((fmu_value(s, sv, start), fmu_value(t, ev, end)) for s, t in m.table)
        names = tuple((n, name) for name, n in items(sv).items()) if sv.type == "Enumeration" else ()
        return LinkMapping(str(c), m.element, table, names, boolean=m.kind == "Boolean")

    def _unit_check(self, c: Any, sv: Any, ev: Any) -> UnitCheck:
        return unit_transformation(
            self._unit(c.start_element, c.start_connector, sv),
            self._unit(c.end_element, c.end_connector, ev),
            self._unit_defs(c.start_element), self._unit_defs(c.end_element),
        )

    def _link(self, c: Any, ev: Any) -> None:
        """Record a valid connection: the end's link, and the step-order constraint."""
        tr = c.transformation
        factor = 1.0 if tr is None else tr.factor
        offset = 0.0 if tr is None else tr.offset
        if ev.type in FLOAT_TYPES and not c.suppress_unit_conversion:
            # SSP: the unit conversion first, then the LinearTransformation on the converted value
            sv = self.variables[c.start_element][c.start_connector]
            conv = self._unit_check(c, sv, ev).transformation
            if conv is not None:
                factor, offset = factor * conv.factor, factor * conv.offset + offset
        shape = fixed_shape(ev) or ()
        first = self.slot_of[(c.start_element, c.start_connector)]
        mapping = None if c.mapping is None else self._link_mapping(
            c, self.variables[c.start_element][c.start_connector], ev)
        links = [Link(source=first + k, value_reference=ev.valueReference, type=ev.type, factor=factor,
                      offset=offset, element=k if shape else -1, mapping=mapping) for k in range(math.prod(shape))]
        if ev.causality == "parameter":
            self.plans[c.end_element].init_links.extend(links)
            return
        self.plans[c.end_element].inputs.extend(links)
        a, b = c.start_element, c.end_element
        ft = self.feedthrough[a].get(c.start_connector, False)
        if a == b:
            if ft:
                self.self_loops.append(f"{c}")
            return
        self.edges.add(order_edge(a, b, ft))

