"""The comparison of two FMUs for ``check-swap``: the report, its differences and the port mapping."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rapm_cosim.app.check_swap.fmu_info import CAPABILITIES, FmuInfo, Port, SwapArgumentError, read_fmu
from rapm_cosim.app.systems import SYSTEMS, scenario_parameters, shipped_system
from rapm_cosim.fmu.interface import INTERFACES
from rapm_cosim.master.dependencies import gauss_seidel_order, order_edge
from rapm_cosim.master.ssp import LinearTransformation, SystemDescription
from rapm_cosim.master.units import unit_transformation
from rapm_cosim.sim.scenarios import SCENARIOS

#: the component of the shipped systems -> the model name of its FMU (controller: per system)
COMPONENT_MODELS = {"trajectory": ("RoseTrajectory",), "controller": tuple(SYSTEMS.values()),
                    "plant": ("RapmPlant",)}
_WHY_CAPABILITY = {
    "needsExecutionTool": "the master starts no execution tool: the tool must already be running",
    "canBeInstantiatedOnlyOncePerProcess": "each run instantiates it once, but several runs in one process "
                                           "(rapm-cosim paper) instantiate it again",
    "canHandleVariableCommunicationStepSize": "the master uses a fixed step",
    "canGetAndSetFMUstate": "the master does not save states during a run",
    "canSerializeFMUstate": "the master does not serialize states during a run",
}
SIMILARITY = 0.8


def _describe_tr(tr: LinearTransformation | None) -> str:
    if tr is None:
        return "factor 1"
    text = f"factor {tr.factor!r}"
    return text + (f", offset {tr.offset!r}" if tr.offset else "")


@dataclass(frozen=True)
class Difference:
    """One difference between A and B. ``severity``: ``blocking``, ``warning`` or ``note``."""

    kind: str
    port: str | None
    a: Any
    b: Any
    severity: str
    message: str

    @property
    def blocking(self) -> bool:
        return self.severity == "blocking"

    def __str__(self) -> str:
        return f"[{self.kind}] {self.message}"


@dataclass(frozen=True)
class PortMapping:
    """A's port ``a_port`` is B's ``b_port``. ``transformation`` converts along the data flow,
    ``end = factor * start + offset``: for an input or a parameter from A's unit to B's (what
    the connection or the scenario gives, in A's unit, becomes B's value); for an output from
    B's unit to A's (what the consumers expect). None when the units agree."""

    a_port: str
    b_port: str
    causality: str
    a_unit: str | None
    b_unit: str | None
    transformation: LinearTransformation | None
    reason: str
    connected: bool = False

    @property
    def renamed(self) -> bool:
        return self.a_port != self.b_port


@dataclass
class SwapReport:
    """The outcome of :func:`check_swap`."""

    a: FmuInfo
    b: FmuInfo
    component: str
    systems: tuple[str, ...]
    #: A's ports connected in the shipped systems -> ["-> controller.x", ...]
    connected: dict[str, list[str]]
    bound_parameters: tuple[str, ...]
    differences: list[Difference] = field(default_factory=list)
    #: A port name -> its B port, for every A port found in B
    mapping: dict[str, PortMapping] = field(default_factory=dict)

    @property
    def blocking(self) -> list[Difference]:
        return [d for d in self.differences if d.blocking]

    @property
    def ok(self) -> bool:
        """B can replace A in the shipped systems."""
        return not self.blocking

    def of_kind(self, kind: str) -> list[Difference]:
        return [d for d in self.differences if d.kind == kind]

    def format(self) -> str:
        lines = [f"A: {self.a.path} (model {self.a.model_name}, FMI {self.a.fmi_version})",
                 f"B: {self.b.path} (model {self.b.model_name}, FMI {self.b.fmi_version})",
                 f"component {self.component!r} of {', '.join(self.systems)}; connected ports of A: "
                 f"{', '.join(self.connected) or 'none'}"]
        blocking = self.blocking
        if blocking:
            lines.append(f"B cannot replace A: {len(blocking)} blocking difference"
                         f"{'s' if len(blocking) != 1 else ''}")
        elif not self.differences:
            lines.append("B can replace A: no differences")
        else:
            lines.append("B can replace A; differences that do not block it:")
        grouped: dict[str, list[str]] = {}
        for severity in ("blocking", "warning", "note"):
            for d in self.differences:
                if d.severity != severity:
                    continue
                # unconnected parameters only in A or only in B: one line each
                if severity == "note" and d.kind in ("missing-port", "extra-port") and "parameter" in (d.a, d.b):
                    grouped.setdefault(d.kind, []).append(d.port or "")
                    continue
                lines.append(f"  {severity}: {d}")
        for kind, names in grouped.items():
            who = "A has parameters that B lacks" if kind == "missing-port" else "B has extra parameters"
            lines.append(f"  note: [{kind}] {who} (not bound by the scenarios): {', '.join(names)}")
        shown = [m for m in self.mapping.values() if m.connected and (m.renamed or m.transformation)]
        shown += [m for m in self.mapping.values() if not m.connected and m.causality == "parameter"
                  and m.a_port in self.bound_parameters and (m.renamed or m.transformation)]
        if shown:
            lines.append("mapping (A port -> B port):")
            for m in shown:
                extra = "" if m.transformation is None else (
                    f", {_describe_tr(m.transformation)} ({m.a_unit} -> {m.b_unit})" if m.causality != "output"
                    else f", {_describe_tr(m.transformation)} ({m.b_unit} -> {m.a_unit})")
                lines.append(f"  {self.component}.{m.a_port} -> {self.component}.{m.b_port} "
                             f"({m.causality}{extra}; {m.reason})")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "a": str(self.a.path), "b": str(self.b.path), "component": self.component,
            "systems": list(self.systems), "ok": self.ok,
            "differences": [{**dataclasses.asdict(d), "blocking": d.blocking} for d in self.differences],
            "mapping": {k: dataclasses.asdict(m) for k, m in self.mapping.items()},
        }


# --------------------------------------------------------------------------------------
# the check
# --------------------------------------------------------------------------------------


def parse_renames(items: Iterable[str]) -> dict[str, str]:
    """``["a=b", ...]`` (``--rename``) as ``{"a": "b"}``."""
    out: dict[str, str] = {}
    for item in items:
        a, sep, b = item.partition("=")
        a, b = a.strip(), b.strip()
        if not sep or not a or not b:
            raise SwapArgumentError(f"--rename {item!r}: expected A_PORT=B_PORT")
        if a in out:
            raise SwapArgumentError(f"--rename {item!r}: {a!r} is renamed twice")
        out[a] = b
    return out


def _systems_of(component: str, model: str | None) -> tuple[str, ...]:
    if component == "controller":
        matching = tuple(s for s, m in SYSTEMS.items() if m == model)
        return matching or tuple(SYSTEMS)
    return tuple(SYSTEMS)


def _shipped(system: str) -> SystemDescription:
    return shipped_system(system, Path("."), "nominal")


def _connected_ports(component: str, systems: Sequence[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for s in systems:
        for c in _shipped(s).connections:
            if c.start_element == component:
                where = f"-> {c.end_element}.{c.end_connector}"
                port = c.start_connector
            elif c.end_element == component:
                where = f"<- {c.start_element}.{c.start_connector}"
                port = c.end_connector
            else:
                continue
            if where not in out.setdefault(port, []):
                out[port].append(where)
    return out


def _identify(a: FmuInfo, b: FmuInfo, component: str | None) -> tuple[str, tuple[str, ...]]:
    if component is not None:
        if component not in COMPONENT_MODELS:
            raise SwapArgumentError(f"--component {component!r}: expected one of {', '.join(COMPONENT_MODELS)}")
        model = a.model_name if a.model_name in COMPONENT_MODELS[component] else b.model_name
        return component, _systems_of(component, model)
    for info in (a, b):
        for comp, models in COMPONENT_MODELS.items():
            if info.model_name in models:
                return comp, _systems_of(comp, info.model_name)
    fits = []
    for comp in COMPONENT_MODELS:
        ports = _connected_ports(comp, _systems_of(comp, None))
        if all(p in a.ports for p in ports):
            fits.append(comp)
    if len(fits) == 1:
        return fits[0], _systems_of(fits[0], None)
    known = ", ".join(m for ms in COMPONENT_MODELS.values() for m in ms)
    raise SwapArgumentError(
        f"{a.path}: model {a.model_name!r} (and B's {b.model_name!r}) is none of the shipped models ({known}) "
        f"and its ports fit {'no component' if not fits else 'several components: ' + ', '.join(fits)}; "
        "give --component trajectory|controller|plant")


def _bound_parameters(component: str) -> tuple[str, ...]:
    names: list[str] = []
    for scenario in SCENARIOS:
        for key in scenario_parameters(scenario):
            comp, var = key.split(".", 1)
            if comp == component and var not in names:
                names.append(var)
    return tuple(names)


def _normalise(name: str, unit: str | None) -> str:
    n = name.lower()
    if unit:
        token = re.sub(r"[^0-9a-zµ]", "", unit.lower())
        for sep in ("_", "-", "."):
            if token and n.endswith(sep + token) and len(n) > len(token) + 1:
                n = n[: -len(token) - 1]
                break
    return re.sub(r"[^0-9a-zµ]", "", n)


def _same_dimension(pa: Port, pb: Port, a: FmuInfo, b: FmuInfo) -> bool:
    return unit_transformation(pa.unit, pb.unit, a.units, b.units).status in (
        "same", "unspecified", "equivalent", "linear")


def _reference_ports(a: FmuInfo, component: str, systems: Sequence[str]) -> dict[str, Port]:
    """A's ports, plus the shipped connectors of connected ports A lacks."""
    ports = dict(a.ports)
    for s in systems:
        comp = _shipped(s).component(component)
        for con in comp.connectors:
            if con.name not in ports and con.kind in ("input", "output"):
                ports[con.name] = Port(con.name, con.kind, con.type or "Real", None, con.unit, None,
                                       INTERFACES[Path(comp.source).stem].dependencies.get(con.name)
                                       if Path(comp.source).stem in INTERFACES else None)
    return ports


def _float_or_text(v: str | None) -> Any:
    if v is None:
        return None
    try:
        return float(v)
    except ValueError:
        return v.strip().lower()


def _port_kind(p: Port) -> str:
    return p.causality if p.causality in ("input", "output", "parameter") else p.causality or "?"


def check_swap(a_path: str | Path, b_path: str | Path, *, component: str | None = None,
               renames: Mapping[str, str] | None = None) -> SwapReport:
    """Compare FMU ``a_path`` with ``b_path`` and decide whether B can replace A in the shipped
    systems (``report.ok``). ``component``: trajectory, controller or plant (default: found
    from the model names or the ports). ``renames``: A port -> B port, taken first.
    Raises :class:`SwapArgumentError` for unreadable files and bad arguments.

    The phases: the interfaces (version, flags, experiment), the mapping of A's ports to
    B's, each port of A against its B port, B's extra ports, the output dependencies.
    """
    a, b = read_fmu(a_path), read_fmu(b_path)
    comp, systems = _identify(a, b, component)
    connected = _connected_ports(comp, systems)
    bound = _bound_parameters(comp)
    report = SwapReport(a=a, b=b, component=comp, systems=systems, connected=connected, bound_parameters=bound)
    diffs = report.differences

    def add(kind: str, port: str | None, av: Any, bv: Any, sev: str, msg: str) -> None:
        diffs.append(Difference(kind, port, av, bv, sev, msg))

    _compare_interfaces(a, b, add)
    ref = _reference_ports(a, comp, systems)
    ports = _map_ports(report, ref, dict(renames or {}))
    for n in ports.order:
        _compare_port(report, add, n, ref[n], ports)
    _note_extra_ports(report, add)
    _check_dependencies(report, add)
    return report


_Add = Callable[[str, "str | None", Any, Any, str, str], None]


def _compare_interfaces(a: FmuInfo, b: FmuInfo, add: _Add) -> None:
    """Interface, FMI version, validation, model name, capability flags, default experiment."""
    if b.co_simulation is None:
        add("co-simulation", None, a.co_simulation is not None, False, "blocking",
            f"B has no co-simulation interface (no CoSimulation element"
            f"{'; model exchange only' if b.model_exchange else ''}): the master runs co-simulation FMUs only")
    if a.model_exchange != b.model_exchange:
        add("model-exchange", None, a.model_exchange, b.model_exchange, "note",
            f"model-exchange interface: A {'has' if a.model_exchange else 'has none'}, "
            f"B {'has' if b.model_exchange else 'has none'} (the master does not use it)")
    if b.fmi_version != "2.0":
        add("fmi-version", None, a.fmi_version, b.fmi_version, "blocking",
            f"B is FMI {b.fmi_version}: the master runs FMI 2.0 FMUs only")
    elif a.fmi_version != b.fmi_version:
        add("fmi-version", None, a.fmi_version, b.fmi_version, "note",
            f"FMI version {a.fmi_version} (A) vs {b.fmi_version} (B)")
    if b.validation_error:
        add("model-description", None, a.validation_error, b.validation_error, "blocking",
            f"B's modelDescription.xml does not validate (the master reads it with validation on): "
            f"{b.validation_error}")
    if a.model_name != b.model_name:
        add("model-name", None, a.model_name, b.model_name, "note",
            f"model name {a.model_name!r} (A) vs {b.model_name!r} (B)")
    if a.co_simulation is not None and b.co_simulation is not None:
        for flag in CAPABILITIES:
            va, vb = a.co_simulation.get(flag), b.co_simulation.get(flag)
            if va != vb:
                why = _WHY_CAPABILITY.get(flag)
                add("capability", None, va, vb, "note",
                    f"{flag}: {va} (A) vs {vb} (B)" + (f"; {why}" if why else ""))
    for key in ("startTime", "stopTime", "tolerance", "stepSize"):
        va, vb = a.default_experiment.get(key), b.default_experiment.get(key)
        if _float_or_text(va) != _float_or_text(vb):
            add("default-experiment", None, va, vb, "note",
                f"DefaultExperiment {key}: {va} (A) vs {vb} (B); the shipped systems set their own experiment")



@dataclass
class _PortChoice:
    """The mapping of A's ports to B's: the order to report them in, the chosen B port and
    why, the ambiguous candidates and the suggestions that need a --rename."""

    order: list[str]
    chosen: dict[str, tuple[str, str]]
    ambiguous: dict[str, list[str]]
    suggested: dict[str, str]


def _map_ports(report: SwapReport, ref: Mapping[str, Port], renames: dict[str, str]) -> _PortChoice:
    """Which B port each of A's ports is (see the module docstring: renames, same name, normalised name)."""
    a, b, connected, bound = report.a, report.b, report.connected, report.bound_parameters
    for an, bn in renames.items():
        if an not in ref:
            raise SwapArgumentError(f"--rename {an}={bn}: A ({a.path}) has no port {an!r}")
        if bn not in b.ports:
            raise SwapArgumentError(f"--rename {an}={bn}: B ({b.path}) has no port {bn!r}")
    targets = list(renames.values())
    for bn in set(targets):
        if targets.count(bn) > 1:
            raise SwapArgumentError(f"--rename: B's port {bn!r} is the target of several renames")
    order = (list(connected) + [n for n in bound if n not in connected]
             + [n for n in ref if n not in connected and n not in bound])
    order = [n for n in order if n in ref]
    chosen: dict[str, tuple[str, str]] = {an: (bn, "--rename") for an, bn in renames.items()}
    taken = set(renames.values())
    for n in order:
        if n not in chosen and n in b.ports and n not in taken:
            chosen[n] = (n, "same name")
            taken.add(n)
    ambiguous: dict[str, list[str]] = {}
    suggested: dict[str, str] = {}
    for n in order:
        if n in chosen:
            continue
        pa = ref[n]
        cands = [pb for bn, pb in b.ports.items() if bn not in taken and bn not in ref
                 and pb.causality == pa.causality and pb.type == pa.type and _same_dimension(pa, pb, a, b)]
        key = _normalise(n, pa.unit)
        exact = [pb.name for pb in cands if _normalise(pb.name, pb.unit) == key]
        if len(exact) == 1:
            chosen[n] = (exact[0], "names equal after normalising case, separators and a unit suffix")
            taken.add(exact[0])
        elif exact:
            ambiguous[n] = exact
        else:
            scored = sorted(((difflib.SequenceMatcher(None, key, _normalise(pb.name, pb.unit)).ratio(), pb.name)
                             for pb in cands), reverse=True)
            if scored and scored[0][0] >= SIMILARITY and (len(scored) == 1 or scored[1][0] < scored[0][0]):
                suggested[n] = scored[0][1]

    return _PortChoice(order, chosen, ambiguous, suggested)


def _compare_port(report: SwapReport, add: _Add, n: str, pa: Port, ports: _PortChoice) -> None:
    """A's port ``n`` against the B port it maps to (or its absence); records the mapping."""
    a, b, connected, bound = report.a, report.b, report.connected, report.bound_parameters
    chosen, ambiguous, suggested = ports.chosen, ports.ambiguous, ports.suggested
    is_conn = n in connected
    is_bound = n in bound and pa.causality == "parameter"
    where = f" (connected {', '.join(connected[n])})" if is_conn else (
        " (bound by the scenarios)" if is_bound else "")
    sev = "blocking" if (is_conn or is_bound) else "note"
    if n not in a.ports:
        add("missing-in-A", n, None, None, "note",
            f"A has no port {n!r} that the shipped systems connect; B is checked against the shipped connector")
    if n not in chosen:
        if is_bound:
            add("missing-parameter", n, pa.start, None, "warning",
                f"parameter {n!r}{where}: B has none; the master skips the binding with a warning, "
                f"so B keeps its own value")
            return
        hint = ""
        if n in ambiguous:
            hint = f"; several B ports could be it: {', '.join(ambiguous[n])} (choose with --rename {n}=NAME)"
        elif n in suggested:
            hint = f"; did you mean {suggested[n]!r}? confirm with --rename {n}={suggested[n]}"
        add("missing-port", n, _port_kind(pa), None, sev,
            f"{_port_kind(pa)} {n!r}{where}: B has no such port{hint}")
        return
    bn, reason = chosen[n]
    pb = b.ports[bn]
    if bn != n:
        add("renamed-port", n, n, bn, "note", f"{_port_kind(pa)} {n!r}{where} is B's {bn!r} ({reason})")
    label = n if bn == n else f"{n!r} (B: {bn!r})"
    if pa.causality != pb.causality:
        # a bound parameter only has to stay settable (the master sets parameters and inputs)
        c_sev = ("note" if pb.causality in ("parameter", "input") else "blocking") if is_bound else sev
        add("causality", n, pa.causality, pb.causality, c_sev,
            f"{label}{where}: causality {pa.causality} (A) vs {pb.causality} (B)"
            + ("; still settable" if is_bound and c_sev == "note" else ""))
    if pa.type != pb.type:
        add("type", n, pa.type, pb.type, sev, f"{label}{where}: type {pa.type} (A) vs {pb.type} (B)")
    if (pa.variability and pb.variability and pa.variability != pb.variability
            and pa.causality == pb.causality):
        add("variability", n, pa.variability, pb.variability, "note",
            f"{label}: variability {pa.variability} (A) vs {pb.variability} (B)")
    tr = _compare_units(report, add, n, pa, pb, label, where, sev, is_bound)
    report.mapping[n] = PortMapping(n, bn, pa.causality, pa.unit, pb.unit, tr, reason, is_conn)



def _compare_units(report: SwapReport, add: _Add, n: str, pa: Port, pb: Port, label: str, where: str, sev: str,
                   is_bound: bool) -> LinearTransformation | None:
    """A's and B's units (and start values, in B's unit) of one port; the conversion along the data flow."""
    a, b = report.a, report.b
    # along the data flow: input / parameter value A-unit -> B-unit, output B-unit -> A-unit
    flow = (pb.unit, pa.unit, b.units, a.units) if pa.causality == "output" else (pa.unit, pb.unit, a.units,
                                                                                  b.units)
    uc = unit_transformation(*flow)
    tr = uc.transformation
    if uc.status == "linear":
        add("unit", n, pa.unit, pb.unit, "note",
            f"{label}{where}: unit {pa.unit} (A) vs {pb.unit} (B), converted linearly ({_describe_tr(tr)} "
            f"from {flow[0]} to {flow[1]})")
    elif uc.status == "equivalent":
        add("unit", n, pa.unit, pb.unit, "note", f"{label}: unit {pa.unit} (A) vs {pb.unit} (B), equivalent")
    elif uc.status == "unspecified":
        add("unit", n, pa.unit, pb.unit, "note",
            f"{label}: unit {pa.unit or 'none'} (A) vs {pb.unit or 'none'} (B); assumed the same")
    elif uc.status in ("incompatible", "unknown"):
        why = ("other dimensions" if uc.status == "incompatible"
               else "the unit table does not know one of them, so no conversion can be proven")
        add("unit", n, pa.unit, pb.unit, sev, f"{label}{where}: unit {pa.unit} (A) vs {pb.unit} (B): {why}")
    if pa.causality in ("input", "parameter") and pa.causality == pb.causality:
        sa, sb = _float_or_text(pa.start), _float_or_text(pb.start)
        shown = f"{pa.start}"
        if tr is not None and isinstance(sa, float) and isinstance(sb, float):
            sa = tr.factor * sa + tr.offset  # in B's unit
            shown = f"{pa.start} {pa.unit} = {sa!r} {pb.unit}"
        if sa != sb and not (isinstance(sa, float) and isinstance(sb, float) and math.isclose(sa, sb)):
            add("start", n, pa.start, pb.start, "note",
                f"{label}: start value {shown} (A) vs {pb.start}{' ' + str(pb.unit) if tr else ''} (B)"
                + ("; the scenarios bind it" if is_bound else ""))
    return tr


def _note_extra_ports(report: SwapReport, add: _Add) -> None:
    """B's inputs, outputs and parameters that none of A's ports maps to."""
    b = report.b
    mapped_b = {m.b_port for m in report.mapping.values()}
    for bn, pb in b.ports.items():
        if bn in mapped_b or pb.causality not in ("input", "output", "parameter"):
            continue
        extra = (f"; unconnected in the shipped systems, it keeps its start value {pb.start}"
                 if pb.causality == "input" else "")
        add("extra-port", bn, None, pb.causality, "note", f"B has an extra {pb.causality} {bn!r}{extra}")


def _graphs(report: SwapReport, system: str, use_b: bool) -> tuple[dict, dict[str, dict[str, frozenset[str]]],
                                                                     list[tuple[str, str, str, str]]]:
    """The port graph of ``system`` with A (or B, renamed) as the component: nodes
    ``(component, port)``, edges along connections and from inputs to the outputs that depend
    on them. Also the per-component dependencies and the connections used."""
    sd = _shipped(system)
    comp = report.component
    deps: dict[str, dict[str, frozenset[str]]] = {}
    for c in sd.components:
        if c.name == comp:
            info = report.b if use_b else report.a
            deps[c.name] = {o: info.deps(o) for o, p in info.ports.items() if p.causality == "output"}
        else:
            iface = INTERFACES[Path(c.source).stem]
            deps[c.name] = {o: frozenset(d) for o, d in iface.dependencies.items()}
    rename = {a: m.b_port for a, m in report.mapping.items()} if use_b else {}
    conns = []
    for conn in sd.connections:
        s, e = conn.start_connector, conn.end_connector
        if conn.start_element == comp:
            if use_b and s not in rename:
                continue
            s = rename.get(s, s) if use_b else s
        if conn.end_element == comp:
            if use_b and e not in rename:
                continue
            e = rename.get(e, e) if use_b else e
        conns.append((conn.start_element, s, conn.end_element, e))
    succ: dict[tuple[str, str], set[tuple[str, str]]] = {}
    for se, sc, ee, ec in conns:
        succ.setdefault((se, sc), set()).add((ee, ec))
    for cname, outs in deps.items():
        for o, ins in outs.items():
            for i in ins:
                succ.setdefault((cname, i), set()).add((cname, o))
    return succ, deps, conns


def _path(succ: Mapping, start: tuple[str, str], goal: tuple[str, str]) -> list[tuple[str, str]] | None:
    parent: dict[tuple[str, str], tuple[str, str] | None] = {start: None}
    queue = [start]
    while queue:
        node = queue.pop(0)
        if node == goal:
            out = []
            cur: tuple[str, str] | None = node
            while cur is not None:
                out.append(cur)
                cur = parent[cur]
            return out[::-1]
        for nxt in succ.get(node, ()):
            if nxt not in parent:
                parent[nxt] = node
                queue.append(nxt)
    return None


def _check_dependencies(report: SwapReport, add) -> None:
    a, b, comp = report.a, report.b, report.component
    inverse = {m.b_port: an for an, m in report.mapping.items()}
    for an, m in report.mapping.items():
        if m.causality != "output" or b.ports[m.b_port].causality != "output" or an not in a.ports:
            continue
        deps_a = {report.mapping[i].b_port if i in report.mapping else i for i in a.deps(an)}
        deps_b = set(b.deps(m.b_port))
        if deps_a == deps_b:
            continue
        new, gone = sorted(deps_b - deps_a), sorted(deps_a - deps_b)
        label = an if m.b_port == an else f"{an!r} (B: {m.b_port!r})"
        loops = []
        for system in report.systems:
            succ, _, _ = _graphs(report, system, use_b=True)
            for i in new:
                path = _path(succ, (comp, m.b_port), (comp, i))
                if path is not None:
                    loops.append(f"{system}: " + " -> ".join(f"{c}.{p}" for c, p in path + [(comp, m.b_port)]))
        shown_new = [f"{inverse.get(i, i)}" + (f" (B: {i})" if inverse.get(i, i) != i else "") for i in new]
        text = f"output {label}: declared dependencies on inputs differ"
        if new:
            text += f"; B adds {', '.join(shown_new)}"
        if gone:
            text += f"; B drops {', '.join(inverse.get(i, i) for i in gone)}"
        if loops:
            add("dependency", an, sorted(a.deps(an)), sorted(deps_b), "blocking",
                text + "; that closes an algebraic loop in the shipped connections: " + "; ".join(loops))
        else:
            add("dependency", an, sorted(a.deps(an)), sorted(deps_b), "note",
                text + ("; no algebraic loop in the shipped systems" if new else ""))
    for system in report.systems:
        orders = []
        for use_b in (False, True):
            _, deps, conns = _graphs(report, system, use_b)
            edges = set()
            for se, sc, ee, _ in conns:
                if se == ee:
                    continue
                edges.add(order_edge(se, ee, bool(deps.get(se, {}).get(sc))))
            orders.append(gauss_seidel_order(list(_shipped(system).component_names), edges)[0])
        if orders[0] != orders[1]:
            add("step-order", None, orders[0], orders[1], "note",
                f"{system}: the Gauss-Seidel step order changes from {', '.join(orders[0])} (A) to "
                f"{', '.join(orders[1])} (B), because B declares other output dependencies: "
                f"the Gauss-Seidel results change (Jacobi steps all components from the same values)")
