"""The check of ``check-swap``: A's and B's interfaces, each of A's ports against the B port it
maps to (:mod:`~rapm_cosim.app.check_swap.ports`), B's extra ports and the output dependencies
(:mod:`~rapm_cosim.app.check_swap.loops`), recorded in a
:class:`~rapm_cosim.app.check_swap.report.SwapReport`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.app.check_swap.fmu_info import CAPABILITIES, FmuInfo, Port, SwapArgumentError, read_fmu
from rapm_cosim.app.check_swap.loops import check_dependencies, shipped
from rapm_cosim.app.check_swap.ports import PortChoice, map_ports
from rapm_cosim.app.check_swap.report import Add, Difference, PortMapping, SwapReport, describe_transformation
from rapm_cosim.app.systems import SYSTEM_TABLE, interface_of, system_models
from rapm_cosim.common.errors import NAME, Arg, Message
from rapm_cosim.master.ssp import LinearTransformation
from rapm_cosim.master.units import unit_transformation
from rapm_cosim.sim.scenarios import SCENARIOS, scenario_parameters

#: the systems A is looked for in, by model name: the shipped and the all-native ones first, then the
#: variants (a model in neither group: the shipped systems); the FMI 3.0 systems have the same models
SYSTEM_GROUPS = (tuple(r.name for r in SYSTEM_TABLE if r.fmi_version == 2 and r.kind != "variant"),
                 tuple(r.name for r in SYSTEM_TABLE if r.fmi_version == 2 and r.kind == "variant"))
#: system -> component -> the model name of its FMU
SYSTEM_MODELS = {name: system_models(name) for group in SYSTEM_GROUPS for name in group}
#: the component of those systems -> the model names of its FMU (Python FMUs, native twins, variants)
COMPONENT_MODELS = {comp: tuple(dict.fromkeys(m[comp] for m in SYSTEM_MODELS.values()))
                    for comp in ("trajectory", "controller", "plant")}
_WHY_CAPABILITY = {
    "needsExecutionTool": "the master starts no execution tool; a pythonfmu FMU (built without "
                          "--no-external-tool) runs in the master's own Python and needs none",
    "canBeInstantiatedOnlyOncePerProcess": "each run instantiates it once, but several runs in one process "
                                           "(rapm-cosim paper) instantiate it again",
    "canHandleVariableCommunicationStepSize": "the master uses a fixed step",
    "canGetAndSetFMUstate": "the master does not save states during a run",
    "canSerializeFMUstate": "the master does not serialize states during a run",
}

def _systems_of(component: str, model: str | None) -> tuple[str, ...]:
    """The systems whose ``component`` is ``model`` (:data:`SYSTEM_GROUPS`: the first group that
    has one), else the shipped systems."""
    for group in SYSTEM_GROUPS:
        matching = tuple(s for s in group if SYSTEM_MODELS[s][component] == model)
        if matching:
            return matching
    return tuple(r.name for r in SYSTEM_TABLE if r.fmi_version == 2 and r.kind == "shipped")


def _connected_ports(component: str, systems: Sequence[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for s in systems:
        for c in shipped(s).connections:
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
            raise SwapArgumentError(Message(Arg("component", component),
                                            f": expected one of {', '.join(COMPONENT_MODELS)}"))
        model = a.model_name if a.model_name in COMPONENT_MODELS[component] else b.model_name
        return component, _systems_of(component, model)
    for info in (a, b):
        for comp, models in COMPONENT_MODELS.items():
            if info.model_name in models:
                return comp, _systems_of(comp, info.model_name)
    misfits = {comp: _misfit(a, comp) for comp in COMPONENT_MODELS}
    fits = [comp for comp, why in misfits.items() if why is None]
    if len(fits) == 1:
        return fits[0], _systems_of(fits[0], None)
    known = ", ".join(m for ms in COMPONENT_MODELS.values() for m in ms)
    why = ("no component (" + "; ".join(f"{c}: {w}" for c, w in misfits.items()) + ")" if not fits
           else "several components: " + ", ".join(fits))
    raise SwapArgumentError(Message(
        f"{a.path}: model {a.model_name!r} (and B's {b.model_name!r}) is none of the shipped models ({known}) "
        f"and its ports fit {why}; pass ", Arg("component", NAME), " (trajectory, controller or plant)"))


def _a(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


def _misfit(a: FmuInfo, component: str) -> str | None:
    """Why A is not ``component`` by its ports, or None when it has every port the shipped
    systems connect on it, each with its causality (a controller's input ``x_d`` is no
    trajectory's output ``x_d``)."""
    for s in _systems_of(component, None):
        connected = _connected_ports(component, (s,))
        for con in shipped(s).component(component).connectors:
            if con.name not in connected:
                continue
            port = a.ports.get(con.name)
            if port is None:
                return f"A has no {con.kind} {con.name!r}"
            if port.causality != con.kind:
                return f"A's {con.name!r} is {_a(port.causality)}, not {_a(con.kind)}"
    return None


def _bound_parameters(component: str) -> tuple[str, ...]:
    names: list[str] = []
    for scenario in SCENARIOS:
        for key in scenario_parameters(scenario):
            comp, var = key.split(".", 1)
            if comp == component and var not in names:
                names.append(var)
    return tuple(names)


def _reference_ports(a: FmuInfo, component: str, systems: Sequence[str]) -> dict[str, Port]:
    """A's ports, plus the shipped connectors of connected ports A lacks."""
    ports = dict(a.ports)
    for s in systems:
        comp = shipped(s).component(component)
        for con in comp.connectors:
            if con.name not in ports and con.kind in ("input", "output"):
                ports[con.name] = Port(con.name, con.kind, con.type or "Real", None, con.unit, None,
                                       interface_of(Path(comp.source).stem).dependencies.get(con.name))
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
    ports = map_ports(report, ref, dict(renames or {}))
    for n in ports.order:
        _compare_port(report, add, n, ref[n], ports)
    _note_extra_ports(report, add)
    check_dependencies(report, add)
    return report


def _compare_interfaces(a: FmuInfo, b: FmuInfo, add: Add) -> None:
    """Interface, FMI version, validation, model name, capability flags, default experiment."""
    if b.co_simulation is None:
        add("co-simulation", None, a.co_simulation is not None, False, "blocking",
            f"B has no co-simulation interface (no CoSimulation element"
            f"{'; model exchange only' if b.model_exchange else ''}): the master runs co-simulation FMUs only")
    if a.model_exchange != b.model_exchange:
        add("model-exchange", None, a.model_exchange, b.model_exchange, "note",
            f"model-exchange interface: A {'has' if a.model_exchange else 'has none'}, "
            f"B {'has' if b.model_exchange else 'has none'} (the master does not use it)")
    if b.fmi_version not in ("2.0", "3.0"):
        add("fmi-version", None, a.fmi_version, b.fmi_version, "blocking",
            f"B is FMI {b.fmi_version}: the master runs FMI 2.0 and FMI 3.0 FMUs only")
    elif a.fmi_version != b.fmi_version:
        add("fmi-version", None, a.fmi_version, b.fmi_version, "note",
            f"FMI version {a.fmi_version} (A) vs {b.fmi_version} (B); the ports are compared in the master's "
            "types (FMI 3.0 Float64 as Real, Int32 as Integer, Boolean, String and Enumeration as themselves)")
    for problem in b.unsupported:
        add("fmi3-unsupported", None, None, problem, "blocking", f"B: {problem}")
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


def _compare_port(report: SwapReport, add: Add, n: str, pa: Port, ports: PortChoice) -> None:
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


def _compare_units(report: SwapReport, add: Add, n: str, pa: Port, pb: Port, label: str, where: str, sev: str,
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
            f"{label}{where}: unit {pa.unit} (A) vs {pb.unit} (B), converted linearly ({describe_transformation(tr)} "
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


def _note_extra_ports(report: SwapReport, add: Add) -> None:
    """B's inputs, outputs and parameters that none of A's ports maps to."""
    b = report.b
    mapped_b = {m.b_port for m in report.mapping.values()}
    for bn, pb in b.ports.items():
        if bn in mapped_b or pb.causality not in ("input", "output", "parameter"):
            continue
        extra = (f"; unconnected in the shipped systems, it keeps its start value {pb.start}"
                 if pb.causality == "input" else "")
        add("extra-port", bn, None, pb.causality, "note", f"B has an extra {pb.causality} {bn!r}{extra}")


__all__ = ["COMPONENT_MODELS", "check_swap"]
