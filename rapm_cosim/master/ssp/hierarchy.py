"""Flattening a hierarchical SSP system into the flat :class:`SystemDescription` the planner takes.

The reader parses every ``ssd:System`` (nested in ``ssd:Elements``, or read from another
``.ssd``/``.ssp`` that a component of type ``application/x-ssp-definition`` /
``application/x-ssp-package`` names) into a :class:`SystemNode`; :func:`flatten` joins them:

* **names**: a component of a nested system is named by its path below the top-level
  system, ``Sub.Inner.Component`` (the top-level system's own components keep their names,
  so a flat system's columns stay ``component.variable``);
* **connections** through system connectors (a connection whose ``startElement`` or
  ``endElement`` is empty names the system's own connector; one naming a sub-system names
  that system's connector) become one connection from the component output that feeds the
  chain to each component input at its end. The chain's ``LinearTransformation`` s are
  composed (the first applied first); a chain without transformations keeps the unit
  conversion between its two FMUs (the conversions through the system connectors' units
  compose to it); a chain with one needs every unit declared along it to be the same
  (refused otherwise: the master knows the FMUs' units only at the ends); a mapping
  transformation (Boolean, Integer, Enumeration) is carried to the joined connection where it
  is the chain's only transformation (refused otherwise);
* **signal dictionaries**: the connectors of every ``ssd:SignalDictionaryReference`` to one
  dictionary (defined in the reference's system or an enclosing one) are that dictionary's
  entries, one signal each: an output connected to an entry feeds every input connected to it
  through any reference (at most one source per entry);
* **parameter bindings** on a system name the system's connectors (``x``: the value
  flows along the connections from it, transformed as a connection's), or its elements'
  (``Component.variable``, ``Sub.x``, at any depth), after the binding's ``prefix``; they
  become bindings of the flat system named by path. A value that reaches a parameter through
  a connection from a system's parameter connector takes precedence over a direct binding of
  that parameter (OMSimulator's rule: its test ``import_export_parameters1`` expects the
  connected ``k_cref`` over ``addP.k1``'s own value); otherwise a binding of an outer system
  takes precedence over one of an inner system, and a system's over its components' own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

from rapm_cosim.master.errors import SspError
from rapm_cosim.master.ssp.model import Component, Connection, Connector, Parameter, ParameterBinding
from rapm_cosim.master.units import LinearTransformation, unit_transformation

__all__ = ["DictionaryReference", "SystemNode", "compose", "flatten"]


@dataclass
class DictionaryReference:
    """An ``ssd:SignalDictionaryReference``: its connectors are the entries of the signal
    dictionary ``dictionary`` (looked up in its system, then in the enclosing ones)."""

    name: str
    dictionary: str
    connectors: tuple[Connector, ...] = ()


@dataclass
class SystemNode:
    """One ``ssd:System`` as read: its elements in document order (a :class:`Component` or a
    nested :class:`SystemNode`), its own connectors, its connections (an empty element names
    the system's own connector) and its parameter bindings (names relative to the system)."""

    name: str
    file: str
    connectors: tuple[Connector, ...] = ()
    elements: list[Component | SystemNode | DictionaryReference] = field(default_factory=list)
    connections: list[Connection] = field(default_factory=list)
    bindings: list[ParameterBinding] = field(default_factory=list)
    #: the ``ssd:SignalDictionaries``: name -> {entry: unit or None}
    dictionaries: dict[str, dict[str, str | None]] = field(default_factory=dict)
    #: the elements that could not be read (their problems reported; ``""``: this system's
    #: own description): what names them is not a problem of its own
    unread: set[str] = field(default_factory=set)

    def unread_paths(self, path: tuple[str, ...] = ()) -> list[str]:
        """The dotted paths of the unread elements of this system and the systems in it."""
        found = [_dotted(path + ((n,) if n else ())) for n in sorted(self.unread)]
        for e in self.elements:
            if isinstance(e, SystemNode):
                found += e.unread_paths(path + (e.name,))
        return found

    def connector(self, name: str) -> Connector | None:
        for c in self.connectors:
            if c.name == name:
                return c
        return None

    def element(self, name: str) -> Component | SystemNode | DictionaryReference | None:
        for e in self.elements:
            if e.name == name:
                return e
        return None

    def is_flat(self) -> bool:
        """No nested system, no connection to the system's own connectors, no binding naming
        one: the system as the flat reader took it."""
        if any(not isinstance(e, Component) for e in self.elements):
            return False
        if any(not c.start_element or not c.end_element for c in self.connections):
            return False
        own = {c.name for c in self.connectors}
        return not any(name in own for b in self.bindings for name in b.names())


def compose(first: LinearTransformation | None, then: LinearTransformation | None) -> LinearTransformation | None:
    """``then(first(x))`` (None: the identity)."""
    if first is None:
        return then
    if then is None:
        return first
    return LinearTransformation(then.factor * first.factor, then.factor * first.offset + then.offset)


# an end of a connection: (the owner's path, is the owner a system, the connector's name)
_Key = tuple[tuple[str, ...], bool, str]


@dataclass(frozen=True)
class _Edge:
    start: _Key
    end: _Key
    connection: Connection
    where: str  # the system that holds the connection, as messages name it


def _dotted(path: tuple[str, ...]) -> str:
    return ".".join(path)


class _Flattener:
    def __init__(self, root: SystemNode, problem: Callable[[SspError], None]) -> None:
        self.root = root
        self.problem = problem
        self.components: list[Component] = []
        self.systems: dict[tuple[str, ...], SystemNode] = {}
        self.comp_of: dict[tuple[str, ...], Component] = {}
        self.edges: list[_Edge] = []
        self.incoming: dict[_Key, list[_Edge]] = {}
        self.outgoing: dict[_Key, list[_Edge]] = {}
        #: (through a connection, depth, binding) of each binding read
        self.levels: list[tuple[bool, int, ParameterBinding]] = []
        self.entry_units: dict[_Key, str | None] = {}  # the signal dictionaries' entries
        self.reported: set[_Key] = set()  # connectors whose problem is reported (once)

    # ---- the tree
    def walk(self, node: SystemNode, path: tuple[str, ...]) -> None:
        self.systems[path] = node
        for e in node.elements:
            sub = path + (e.name,)
            if isinstance(e, SystemNode):
                self.walk(e, sub)
            elif isinstance(e, Component):
                flat = dataclasses.replace(e, name=_dotted(sub)) if path else e
                self.components.append(flat)
                self.comp_of[sub] = e
        for c in node.connections:
            start = self._end(node, path, c, c.start_element, c.start_connector)
            end = self._end(node, path, c, c.end_element, c.end_connector)
            if start is not None and end is not None:
                edge = _Edge(start, end, c, _dotted(path) or node.name)
                self.edges.append(edge)
                self.incoming.setdefault(end, []).append(edge)
                self.outgoing.setdefault(start, []).append(edge)

    def _end(self, node: SystemNode, path: tuple[str, ...], c: Connection, element: str,
             connector: str) -> _Key | None:
        where = f"<ssd:Connection {c}> of system {_dotted(path) or node.name!r}"
        if not element:
            if node.connector(connector) is None:
                if "" in node.unread:
                    return None
                self.problem(SspError(node.file, where, f"the system has no connector {connector!r} "
                                      f"(its connectors: {', '.join(x.name for x in node.connectors) or 'none'})"))
                return None
            return path, True, connector
        e = node.element(element)
        if e is None:
            if element in node.unread:
                return None
            self.problem(SspError(node.file, where, f"no element {element!r} in the system (elements: "
                                  f"{', '.join(x.name for x in node.elements) or 'none'})"))
            return None
        if isinstance(e, DictionaryReference):
            return self._entry(node, path, e, connector, where)
        if isinstance(e, SystemNode):
            if e.connector(connector) is None:
                if "" in e.unread:
                    return None
                self.problem(SspError(node.file, where, f"the system {element!r} has no connector {connector!r} "
                                      f"(its connectors: {', '.join(x.name for x in e.connectors) or 'none'})"))
                return None
            return path + (element,), True, connector
        return path + (element,), False, connector

    def _entry(self, node: SystemNode, path: tuple[str, ...], ref: DictionaryReference, connector: str,
               where: str) -> _Key | None:
        """The dictionary entry a reference's connector names: one node for every reference
        to the dictionary (a signal bus), keyed below the system that defines it."""
        for depth in range(len(path), -1, -1):
            owner = self.systems[path[:depth]]
            entries = owner.dictionaries.get(ref.dictionary)
            if entries is None:
                continue
            if connector not in entries:
                self.problem(SspError(node.file, where, f"the signal dictionary {ref.dictionary!r} has no entry "
                                      f"{connector!r} (its entries: {', '.join(entries) or 'none'})"))
                return None
            key: _Key = (path[:depth] + (f"[{ref.dictionary}]",), True, connector)
            self.entry_units[key] = entries[connector]
            return key
        self.problem(SspError(node.file, where, f"the signal dictionary {ref.dictionary!r} of the reference "
                              f"{ref.name!r} is defined neither in its system nor in an enclosing one"))
        return None

    def _unit(self, key: _Key) -> str | None:
        if key in self.entry_units:
            return self.entry_units[key]
        path, is_system, name = key
        con = self.systems[path].connector(name) if is_system else self.comp_of[path].connector(name)
        return None if con is None else con.unit

    # ---- connections
    def connections(self) -> list[Connection]:
        flat: list[Connection] = []
        for edge in self.edges:
            if edge.end[1]:
                continue  # ends at a system connector: followed from the component it reaches
            chain = self._back(edge)
            if chain is None:
                continue
            flat.append(self._joined(chain))
        return flat

    def _back(self, edge: _Edge) -> list[_Edge] | None:
        """The connections from a component output to ``edge``'s end, or None (unfed)."""
        chain = [edge]
        seen = {edge.end}
        key = edge.start
        while key[1]:
            if key in seen:
                if key in self.reported:
                    return None
                self.reported.add(key)
                self.problem(SspError(self.root.file, f"system connector {_dotted(key[0] + (key[2],))}",
                                      "is part of a loop of connections through system connectors"))
                return None
            seen.add(key)
            feeding = self.incoming.get(key, [])
            if not feeding:
                return None  # a system connector nothing feeds: the input keeps its start value
            if len(feeding) > 1:
                if key in self.reported:
                    return None
                self.reported.add(key)
                self.problem(SspError(self.root.file, f"system connector {_dotted(key[0] + (key[2],)) or key[2]}",
                                      f"has {len(feeding)} sources ({', '.join(str(e.connection) for e in feeding)}); "
                                      "a connector takes at most one"))
                return None
            chain.insert(0, feeding[0])
            key = feeding[0].start
        return chain

    def _steps(self, chain: list[_Edge], unit: str | None = None) -> list[tuple[str, str, bool, bool]]:
        """Each connection of ``chain`` as (unit from, unit to, transformed, suppressed)."""
        steps = []
        before = unit or self._unit(chain[0].start) or ""
        for e in chain:
            after = self._unit(e.end) or ""
            steps.append((before, after, e.connection.transformation is not None,
                          e.connection.suppress_unit_conversion))
            before = after or before
        return steps

    def _joined(self, chain: list[_Edge]) -> Connection:
        start, end = chain[0].start, chain[-1].end
        if len(chain) == 1:
            c = chain[0].connection
            if not start[0][:-1] and not end[0][:-1]:
                return c  # a connection of the top-level system's own components: as written
            return dataclasses.replace(c, start_element=_dotted(start[0]), end_element=_dotted(end[0]))
        transformation = None
        for e in chain:
            transformation = compose(transformation, e.connection.transformation)
        suppress = any(e.connection.suppress_unit_conversion for e in chain)
        what = " -> ".join(f"{e.connection} (in {e.where})" for e in chain)
        self._check_steps(self._steps(chain), what)
        mappings = [e.connection.mapping for e in chain if e.connection.mapping is not None]
        if mappings and (len(mappings) > 1 or transformation is not None):
            self.problem(SspError(self.root.file, what, "a mapping transformation with another transformation "
                                  "along the chain of connections is not supported (one transformation per chain)"))
        return Connection(_dotted(start[0]), start[2], _dotted(end[0]), end[2],
                          transformation=transformation, suppress_unit_conversion=suppress,
                          mapping=mappings[0] if len(mappings) == 1 and transformation is None else None)

    def _check_steps(self, steps: list[tuple[str, str, bool, bool]], what: str) -> None:
        """The master applies one unit conversion, between the units at the two ends, then one
        transformation: exact when no unit changes after a transformation, and none at all
        when a step suppresses the conversion. Otherwise a problem naming the units."""
        suppressed = any(s[3] for s in steps)
        transformed = False
        for a, b, t, sup in steps:
            changes = bool(a and b) and unit_transformation(a, b).status not in ("same", "equivalent")
            if changes and unit_transformation(a, b).status == "incompatible":
                self.problem(SspError(self.root.file, what, f"units do not convert along them: {a!r} to {b!r} "
                                      "(their dimensions differ)"))
                return
            if changes and not sup and (transformed or suppressed):
                rule = ("after a LinearTransformation" if transformed else
                        "with suppressUnitConversion on another connection of the chain")
                self.problem(SspError(self.root.file, what, f"the unit changes from {a!r} to {b!r} {rule}: "
                                      "not supported through system connectors (declare the connectors after "
                                      "the transformation in one unit)"))
                return
            transformed = transformed or t

    # ---- parameters
    def bindings(self) -> tuple[ParameterBinding, ...]:
        self._collect(self.root, (), 0)
        # later bindings win: a value through a parameter connection beats a direct binding of
        # the connected parameter (as a connected input's value beats its start value); among
        # each kind, inner systems first, so outer ones win
        ordered = sorted(self.levels, key=lambda lb: (lb[0], -lb[1]))
        return tuple(b for _, _, b in ordered)

    def _collect(self, node: SystemNode, path: tuple[str, ...], depth: int) -> None:
        for e in node.elements:
            if isinstance(e, SystemNode):
                self._collect(e, path + (e.name,), depth + 1)
        for b in node.bindings:
            direct: list[Parameter] = []
            connected: list[Parameter] = []
            for name, p in zip(b.names(), b.parameters, strict=True):
                for flat, through in self._resolve(node, path, name, p):
                    (connected if through else direct).append(flat)
            for kind, params in ((False, direct), (True, connected)):
                if params:
                    self.levels.append((kind, depth, ParameterBinding(tuple(params), prefix="", source=b.source,
                                                                      name=b.name)))

    def _resolve(self, node: SystemNode, path: tuple[str, ...], name: str,
                 p: Parameter) -> list[tuple[Parameter, bool]]:
        """The flat parameters a binding's ``name`` at system ``path`` sets, each with whether
        it reaches the parameter through a connection from a system connector."""
        if node.connector(name) is not None:
            key: _Key = (path, True, name)
            unit = p.unit or node.connector(name).unit  # type: ignore[union-attr]
            return [(self._through(p, chain, unit), True) for chain in self._forward(key, [], {key})]
        best: Component | SystemNode | DictionaryReference | None = None
        for e in node.elements:
            if name.startswith(e.name + ".") and (best is None or len(e.name) > len(best.name)):
                best = e
        if isinstance(best, SystemNode):
            return self._resolve(best, path + (best.name,), name[len(best.name) + 1:], p)
        # a component's variable, or a name the planner reports (no such component)
        return [(dataclasses.replace(p, name=_dotted(path + (name,))), False)]

    def _forward(self, key: _Key, chain: list[_Edge], seen: set[_Key]) -> list[list[_Edge]]:
        found = []
        for e in self.outgoing.get(key, []):
            if not e.end[1]:
                found.append(chain + [e])
            elif e.end not in seen:
                found += self._forward(e.end, chain + [e], seen | {e.end})
        return found

    def _through(self, p: Parameter, chain: list[_Edge], unit: str | None) -> Parameter:
        end = chain[-1].end
        transformation = p.transformation
        for e in chain:
            transformation = compose(transformation, e.connection.transformation)
        suppress = p.suppress_unit_conversion or any(e.connection.suppress_unit_conversion for e in chain)
        what = f"parameter {p.name!r} bound through " + " -> ".join(f"{e.connection} (in {e.where})" for e in chain)
        if transformation is not None and p.type != "Real":
            self.problem(SspError(self.root.file, what, f"a LinearTransformation needs a Real value, not {p.type}"))
        value = p.value
        for m in (e.connection.mapping for e in chain if e.connection.mapping is not None):
            table = dict(m.table)
            if m.kind != p.type or value not in table:
                why = (f"the {p.type} value {value!r}" if m.kind != p.type else
                       f"the value {value!r} is not a source of the map (sources: {', '.join(repr(k) for k in table)})")
                self.problem(SspError(self.root.file, what, f"{m.element}: {why}"))
                break
            value = table[value]
        first = (p.unit or "", self._unit(chain[0].start) or "", p.transformation is not None,
                 p.suppress_unit_conversion)
        self._check_steps([first, *self._steps(chain)], what)
        return dataclasses.replace(p, name=f"{_dotted(end[0])}.{end[2]}", unit=unit, value=value,
                                   transformation=transformation, suppress_unit_conversion=suppress)


def flatten(root: SystemNode, problem: Callable[[SspError], None]) -> tuple[
        tuple[Component, ...], tuple[Connection, ...], tuple[ParameterBinding, ...]]:
    """The components, connections and system-level bindings of ``root`` flattened (each
    problem passed to ``problem``). A flat system (:meth:`SystemNode.is_flat`) comes back as
    written."""
    if root.is_flat():
        return (tuple(e for e in root.elements if isinstance(e, Component)), tuple(root.connections),
                tuple(root.bindings))
    f = _Flattener(root, problem)
    f.walk(root, ())
    return tuple(f.components), tuple(f.connections()), f.bindings()
