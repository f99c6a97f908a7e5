"""Resolve a system description against its FMUs: validation, data flow and step order.

:func:`make_plan` reads every component's model description (no FMU is instantiated),
checks every connection, parameter binding, override and recorded variable, and reports
*all* problems at once in a :class:`~rapm_cosim.master.errors.SystemValidationError`.
Warnings (:class:`~rapm_cosim.master.errors.CosimWarning`) are issued for unconnected
inputs, skipped parameter bindings and algebraic loops.

Step order (Gauss-Seidel). An output *feeds through* if it depends on an input of its
component: its ``ModelStructure/Outputs/Unknown/@dependencies`` names an input, or the
attribute is absent (FMI 2.0: depends on every input) and the component has inputs. For a
connection ``A.y -> B.u`` between two components:

* ``A.y`` feeds through: A steps before B (B needs the value A computes at t_k);
* otherwise: B steps before A (B must read A's value at t_k before A advances).

The constraints are sorted topologically, ties broken by the order of the components in
the system description; a cycle is reported with a warning naming its components and
broken by that order.
"""

from __future__ import annotations

import difflib
import heapq
import math

from rapm_cosim.timegrid import communication_steps
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

from rapm_cosim.master.errors import CosimWarning, SspError, SystemValidationError
from rapm_cosim.master.ssp import SystemDescription, Value, materialize_fmu

__all__ = [
    "Algorithm",
    "ComponentPlan",
    "Link",
    "Plan",
    "RunOptions",
    "Slot",
    "gauss_seidel_order",
    "make_plan",
]

SETTABLE = ("parameter", "input")


class Algorithm(str, Enum):
    """Fixed-step co-simulation algorithm."""

    GAUSS_SEIDEL = "gauss-seidel"
    JACOBI = "jacobi"


@dataclass(frozen=True)
class RunOptions:
    """Options of one co-simulation run.

    Attributes:
        step_size: communication step h [s]; None takes the system's default experiment.
        stop_time: [s]; None takes the system's default experiment.
        start_time: [s]; None takes the system's default experiment (else 0).
        algorithm: Gauss-Seidel (default) or Jacobi (accepts the strings too).
        parameters: per-run overrides ``{"component.variable": value}``, applied after the
            system's parameter bindings.
        fmus: ``{"component": path}`` replaces a component's FMU.
        record: extra ``component.variable`` columns (outputs are always recorded).
        skip_unknown_parameters: a system parameter binding naming a variable its FMU does
            not have is skipped with a warning instead of being a problem (for swapped FMUs).
        report_every: steps between CSV flushes and progress callbacks.
    """

    step_size: float | None = None
    stop_time: float | None = None
    start_time: float | None = None
    algorithm: Algorithm | str = Algorithm.GAUSS_SEIDEL
    parameters: Mapping[str, Value] = field(default_factory=dict)
    fmus: Mapping[str, str | Path] = field(default_factory=dict)
    record: Sequence[str] = ()
    skip_unknown_parameters: bool = False
    report_every: int = 100


@dataclass(frozen=True)
class Slot:
    """A recorded value: a column of the results (``component.variable``)."""

    index: int  # position in the master's value buffer (column = index + 1 after time)
    component: str
    name: str
    type: str
    value_reference: int
    feedthrough: bool  # recorded after the component stepped (Gauss-Seidel)

    @property
    def column(self) -> str:
        """``component.variable``."""
        return f"{self.component}.{self.name}"


@dataclass(frozen=True)
class Link:
    """An input (or parameter) of a component fed by a slot."""

    source: int  # slot index
    value_reference: int
    type: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class ComponentPlan:
    """One component: its FMU, what to set and what to read."""

    name: str
    fmu: Path
    model_description: Any  # fmpy.model_description.ModelDescription
    inputs: list[Link] = field(default_factory=list)  # set before every step
    init_links: list[Link] = field(default_factory=list)  # parameter connections
    slots: list[Slot] = field(default_factory=list)  # outputs, then extra recorded variables
    parameters: list[tuple[int, str, Value]] = field(default_factory=list)  # (vr, type, value)
    feedthrough: bool = False  # any output depends on an input


@dataclass
class Plan:
    """Everything the master needs to run a validated system."""

    system: SystemDescription
    algorithm: Algorithm
    start_time: float
    stop_time: float
    step_size: float
    n_steps: int
    components: list[ComponentPlan]  # in the order of the system description
    order: list[str]  # step order (Gauss-Seidel; Jacobi uses the description order)
    slots: list[Slot]
    warnings: list[str] = field(default_factory=list)

    @property
    def columns(self) -> list[str]:
        """The result columns after ``time``."""
        return [s.column for s in self.slots]


# --------------------------------------------------------------------------------------


def _names(items: Sequence[str], limit: int = 60) -> str:
    items = list(items)
    if not items:
        return "none"
    shown = ", ".join(items[:limit])
    return shown + (f", ... ({len(items) - limit} more)" if len(items) > limit else "")


def _hint(name: str, candidates: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, candidates, n=3, cutoff=0.5)
    return f" (did you mean {', '.join(sorted(close))}?)" if close else ""


def _coerce(value: Any, vtype: str) -> Value:
    """``value`` as a value of FMI type ``vtype`` (ValueError if it is not one)."""
    if vtype == "Real":
        if isinstance(value, bool):
            raise ValueError("a Boolean is not a Real")
        return float(value)
    if vtype in ("Integer", "Enumeration"):
        if isinstance(value, bool):
            raise ValueError("a Boolean is not an Integer")
        if isinstance(value, float):
            if not value.is_integer():
                raise ValueError(f"{value!r} is not an integer")
            return int(value)
        return int(value)
    if vtype == "Boolean":
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
            return value.lower() in ("true", "1")
        raise ValueError(f"{value!r} is not a Boolean")
    if vtype == "String":
        if not isinstance(value, str):
            raise ValueError(f"{value!r} is not a String")
        return value
    raise ValueError(f"type {vtype} is not supported")


def _output_feedthrough(md: Any) -> dict[str, bool]:
    """output name -> depends on an input of its FMU (FMI 2.0 rules)."""
    has_inputs = any(v.causality == "input" for v in md.modelVariables)
    result = {}
    declared = {u.variable.name: u.dependencies for u in md.outputs}
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        deps = declared.get(v.name)
        if deps is None:
            result[v.name] = has_inputs
        else:
            result[v.name] = any(d.causality == "input" for d in deps)
    return result


def make_plan(system: SystemDescription, options: RunOptions, work_dir: Path) -> Plan:
    """Validate ``system`` with ``options`` against its FMUs and return the run plan.

    FMUs inside an ``.ssp`` are extracted into ``work_dir``. Raises
    :class:`SystemValidationError` listing every problem; issues a :class:`CosimWarning`
    for each warning (also returned in ``Plan.warnings``).
    """
    from fmpy import read_model_description  # noqa: PLC0415

    problems: list[str] = []
    notes: list[str] = []
    try:
        algorithm = Algorithm(options.algorithm)
    except ValueError:
        problems.append(
            f"algorithm {options.algorithm!r} is not one of "
            f"{', '.join(a.value for a in Algorithm)}"
        )
        algorithm = Algorithm.GAUSS_SEIDEL

    names = system.component_names
    for comp in options.fmus:
        if comp not in names:
            problems.append(
                f"FMU override for {comp!r}: no such component (components: {_names(names)})"
            )

    # ---- model descriptions
    mds: dict[str, Any] = {}
    fmu_files: dict[str, Path] = {}
    for comp in system.components:
        try:
            if comp.name in options.fmus:
                path = Path(options.fmus[comp.name])
                if not path.is_file():
                    raise SspError(str(path), f"FMU of component {comp.name!r}", "does not exist")
            else:
                path = materialize_fmu(system, comp.name, work_dir)
            md = read_model_description(str(path), validate=True)
        except SspError as exc:
            problems.append(str(exc))
            continue
        except Exception as exc:  # noqa: BLE001  (fmpy raises bare Exceptions)
            problems.append(f"component {comp.name!r}: cannot read the FMU: {exc}")
            continue
        if md.fmiVersion == "2.0" and md.coSimulation is None and md.modelExchange is not None:
            problems.append(
                f"component {comp.name!r}: {path.name} is a model-exchange FMU (it has no "
                "CoSimulation interface); this master only runs FMI 2.0 co-simulation FMUs, it does "
                "not integrate model-exchange FMUs itself: export the model as a co-simulation FMU "
                "(with its own solver) instead"
            )
            continue
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            problems.append(
                f"component {comp.name!r}: {path.name} is not an FMI 2.0 co-simulation FMU "
                f"(fmiVersion {md.fmiVersion}, co-simulation: {md.coSimulation is not None}); "
                "this master only runs FMI 2.0 co-simulation FMUs"
            )
            continue
        mds[comp.name] = md
        fmu_files[comp.name] = path
    variables = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}
    feedthrough = {n: _output_feedthrough(md) for n, md in mds.items()}

    # ---- declared connectors vs. the FMU
    for comp in system.components:
        if comp.name not in variables:
            continue
        for con in comp.connectors:
            v = variables[comp.name].get(con.name)
            if v is None:
                continue  # only an error if a connection or binding uses it (below)
            kind_ok = con.kind == v.causality or (
                con.kind == "inout" and v.causality in ("input", "output")
            )
            type_ok = con.type is None or con.type == v.type
            if not (kind_ok and type_ok):
                problems.append(
                    f"connector {comp.name}.{con.name} is declared kind={con.kind} "
                    f"type={con.type} in the system description, but the FMU variable has "
                    f"causality={v.causality} type={v.type}"
                )

    # ---- slots: every output, then the extra recorded variables
    slots_by_comp: dict[str, list[Slot]] = {n: [] for n in names}
    slot_of: dict[tuple[str, str], int] = {}
    count = 0
    for comp in system.components:
        if comp.name not in mds:
            continue
        for v in mds[comp.name].modelVariables:
            if v.causality == "output" and v.type in ("Real", "Integer", "Boolean"):
                slots_by_comp[comp.name].append(
                    Slot(count, comp.name, v.name, v.type, v.valueReference,
                         feedthrough[comp.name][v.name])
                )
                slot_of[(comp.name, v.name)] = count
                count += 1
    comp_ft = {n: any(ft.values()) for n, ft in feedthrough.items()}
    for qualified in options.record:
        split = system.split_name(qualified)
        if split is None:
            problems.append(
                f"recorded variable {qualified!r}: expected component.variable with a "
                f"component among {_names(names)}"
            )
            continue
        cname, var = split
        if cname not in variables:
            continue
        v = variables[cname].get(var)
        if v is None:
            problems.append(
                f"recorded variable {qualified!r}: {cname} has no variable {var!r}"
                f"{_hint(var, list(variables[cname]))}"
            )
            continue
        if v.type not in ("Real", "Integer", "Boolean"):
            problems.append(f"recorded variable {qualified!r}: type {v.type} cannot be recorded")
            continue
        if (cname, var) in slot_of:
            continue  # outputs are recorded anyway
        slots_by_comp[cname].append(
            Slot(count, cname, var, v.type, v.valueReference, comp_ft[cname])
        )
        slot_of[(cname, var)] = count
        count += 1
    # renumber so that each component's slots are contiguous, in description order
    slots: list[Slot] = []
    renumber: dict[int, int] = {}
    for cname in names:
        new = []
        for s in slots_by_comp[cname]:
            renumber[s.index] = len(slots)
            s2 = Slot(len(slots), s.component, s.name, s.type, s.value_reference, s.feedthrough)
            slots.append(s2)
            new.append(s2)
        slots_by_comp[cname] = new
    slot_of = {k: renumber[i] for k, i in slot_of.items()}

    # ---- connections
    plans = {
        n: ComponentPlan(name=n, fmu=fmu_files[n], model_description=mds[n])
        for n in names
        if n in mds
    }
    for n, p in plans.items():
        p.slots = slots_by_comp[n]
        p.feedthrough = comp_ft[n]
    sources_of: dict[tuple[str, str], list[str]] = {}
    edges: set[tuple[str, str]] = set()  # (before, after)
    self_loops: list[str] = []
    for c in system.connections:
        ok = True
        for role, elem in (("start", c.start_element), ("end", c.end_element)):
            if elem not in names:
                problems.append(
                    f"connection {c}: no component {elem!r} (components: {_names(names)})"
                )
                ok = False
        if not ok or c.start_element not in mds or c.end_element not in mds:
            continue
        sv = variables[c.start_element].get(c.start_connector)
        ev = variables[c.end_element].get(c.end_connector)
        if sv is None:
            outs = [v.name for v in mds[c.start_element].modelVariables
                    if v.causality == "output"]
            problems.append(
                f"connection {c}: {c.start_element} has no variable {c.start_connector!r}"
                f"{_hint(c.start_connector, outs)}; its FMU {fmu_files[c.start_element].name} "
                f"has outputs: {_names(outs)}"
            )
        if ev is None:
            ins = [v.name for v in mds[c.end_element].modelVariables
                   if v.causality in ("input", "parameter")]
            problems.append(
                f"connection {c}: {c.end_element} has no variable {c.end_connector!r}"
                f"{_hint(c.end_connector, ins)}; its FMU {fmu_files[c.end_element].name} "
                f"has inputs/parameters: {_names(ins)}"
            )
        if sv is None or ev is None:
            continue
        is_param = ev.causality == "parameter"
        if ev.causality not in ("input", "parameter"):
            problems.append(
                f"connection {c}: the end {c.end_element}.{c.end_connector} has causality "
                f"{ev.causality!r}; a connection must end at an input (or a parameter)"
            )
            ok = False
        if sv.causality != "output":
            problems.append(
                f"connection {c}: the start {c.start_element}.{c.start_connector} has causality "
                f"{sv.causality!r}; a connection must start at an output"
            )
            ok = False
        if is_param and ev.variability not in ("fixed", "tunable"):
            problems.append(
                f"connection {c}: the end {c.end_element}.{c.end_connector} is a parameter "
                f"with variability {ev.variability!r}; it cannot be set"
            )
            ok = False
        if sv.type != ev.type:
            problems.append(
                f"connection {c}: type mismatch, {c.start_element}.{c.start_connector} is "
                f"{sv.type} but {c.end_element}.{c.end_connector} is {ev.type}"
            )
            ok = False
        elif sv.type not in ("Real", "Integer", "Boolean"):
            problems.append(f"connection {c}: {sv.type} connections are not supported")
            ok = False
        if c.transformation is not None and sv.type != "Real":
            problems.append(
                f"connection {c}: a LinearTransformation needs Real ends, not {sv.type}"
            )
            ok = False
        key = (c.end_element, c.end_connector)
        sources_of.setdefault(key, []).append(f"{c.start_element}.{c.start_connector}")
        if not ok:
            continue
        source = slot_of[(c.start_element, c.start_connector)]
        tr = c.transformation
        link = Link(
            source=source,
            value_reference=ev.valueReference,
            type=ev.type,
            factor=1.0 if tr is None else tr.factor,
            offset=0.0 if tr is None else tr.offset,
        )
        if is_param:
            plans[c.end_element].init_links.append(link)
            continue
        plans[c.end_element].inputs.append(link)
        a, b = c.start_element, c.end_element
        ft = feedthrough[a].get(c.start_connector, False)
        if a == b:
            if ft:
                self_loops.append(f"{c}")
            continue
        edges.add((a, b) if ft else (b, a))
    for (comp, var), srcs in sources_of.items():
        if len(srcs) > 1:
            problems.append(
                f"input {comp}.{var} has {len(srcs)} sources ({', '.join(srcs)}); "
                "an input takes at most one"
            )
    # ---- parameters: component bindings, system bindings, then per-run overrides
    values: dict[tuple[str, str], tuple[Value, str]] = {}
    skipped: dict[str, list[str]] = {}
    for name in system.unresolved_system_parameters():
        problems.append(
            f"system parameter binding {name!r}: expected component.variable with a "
            f"component among {_names(names)}"
        )
    for (cname, var), p in system.parameter_values().items():
        values[(cname, var)] = (p.value, f"parameter binding {cname}.{var}")
    for qualified, value in options.parameters.items():
        split = system.split_name(qualified)
        if split is None:
            problems.append(
                f"parameter override {qualified!r}: expected component.variable with a "
                f"component among {_names(names)}"
            )
            continue
        values[split] = (value, f"parameter override {qualified}")
    # an unconnected input keeps its start value: a warning, unless the system or the run
    # gives it a value explicitly (a parameter binding or override on the input)
    for n, md in mds.items():
        unconnected = [
            v.name
            for v in md.modelVariables
            if v.causality == "input" and (n, v.name) not in sources_of and (n, v.name) not in values
        ]
        if unconnected:
            notes.append(
                f"unconnected inputs of {n!r} keep their start values: {_names(unconnected)}"
            )

    overridden = {system.split_name(q) for q in options.parameters}
    for (cname, var), (value, what) in values.items():
        if cname not in variables:
            continue
        v = variables[cname].get(var)
        if v is None:
            if options.skip_unknown_parameters and (cname, var) not in overridden:
                skipped.setdefault(cname, []).append(var)
                continue
            settable = [x.name for x in mds[cname].modelVariables if x.causality in SETTABLE]
            problems.append(
                f"{what}: the FMU {fmu_files[cname].name} of {cname!r} has no variable "
                f"{var!r}{_hint(var, settable)}"
            )
            continue
        if v.causality not in SETTABLE or v.variability == "constant":
            problems.append(
                f"{what}: {cname}.{var} has causality {v.causality!r} and variability "
                f"{v.variability!r}; only parameters and inputs can be set"
            )
            continue
        try:
            coerced = _coerce(value, v.type)
        except (ValueError, TypeError) as exc:
            problems.append(f"{what}: {value!r} is not a valid {v.type} value ({exc})")
            continue
        plans[cname].parameters.append((v.valueReference, v.type, coerced))
    for cname, vars_ in skipped.items():
        notes.append(
            f"skipping parameter bindings that the FMU {fmu_files[cname].name} of {cname!r} "
            f"does not have: {_names(vars_)}"
        )

    # ---- experiment
    de = system.default_experiment
    start = options.start_time
    if start is None:
        start = de.start_time if de is not None else 0.0
    stop = options.stop_time if options.stop_time is not None else (de and de.stop_time)
    step = options.step_size if options.step_size is not None else (de and de.step_size)
    n_steps = 0
    step_ok = stop_ok = False
    if step is None:
        problems.append("no step size: give one (the system has no OSP FixedStepAlgorithm)")
    elif not (math.isfinite(step) and step > 0):
        problems.append(f"step size {step!r} must be finite and > 0")
    else:
        step_ok = True
    if stop is None:
        problems.append("no stop time: give one (the system's DefaultExperiment has none)")
    elif not (math.isfinite(stop) and math.isfinite(start) and stop > start):
        problems.append(f"stop time {stop!r} must be finite and after the start time {start!r}")
    else:
        stop_ok = True
    if step_ok and stop_ok:
        assert step is not None and stop is not None
        n_steps = communication_steps(start, stop, step)
        if n_steps < 1:
            problems.append(f"the run [{start!r}, {stop!r}] s is shorter than one step of {step!r} s")
        elif not math.isclose(start + n_steps * step, stop, rel_tol=1e-9, abs_tol=1e-12):
            notes.append(
                f"the run [{start!r}, {stop!r}] s is not a whole number of steps of {step!r} s: "
                f"it ends at the last communication point before the stop time, "
                f"t = {start + n_steps * step!r} s"
            )
    if options.report_every < 1:
        problems.append(f"report_every = {options.report_every!r} must be >= 1")

    if problems:
        raise SystemValidationError(system.name, problems)

    order, loop_note = gauss_seidel_order(list(plans), edges)
    if loop_note:
        notes.append(loop_note)
    for loop in self_loops:
        notes.append(f"algebraic loop: {loop} connects a feedthrough output to its own input")
    for note in notes:
        warnings.warn(note, CosimWarning, stacklevel=3)
    assert start is not None and stop is not None and step is not None
    return Plan(
        system=system,
        algorithm=algorithm,
        start_time=float(start),
        stop_time=float(stop),
        step_size=float(step),
        n_steps=int(n_steps),
        components=[plans[n] for n in names],
        order=order if algorithm is Algorithm.GAUSS_SEIDEL else list(names),
        slots=slots,
        warnings=notes,
    )


def gauss_seidel_order(
    names: Sequence[str], edges: set[tuple[str, str]]
) -> tuple[list[str], str | None]:
    """Topological order of ``names`` under ``edges`` (``(a, b)``: a steps before b).

    Ties and cycles are resolved by the order of ``names``. Returns the order and, if there
    was a cycle, a message naming the components on it.
    """
    rank = {n: i for i, n in enumerate(names)}
    succ: dict[str, set[str]] = {n: set() for n in names}
    indeg = dict.fromkeys(names, 0)
    for a, b in edges:
        if b not in succ[a]:
            succ[a].add(b)
            indeg[b] += 1
    ready = [rank[n] for n in names if indeg[n] == 0]
    heapq.heapify(ready)
    order: list[str] = []
    done: set[str] = set()
    cycles: list[list[str]] = []
    while len(order) < len(names):
        if not ready:
            remaining = [n for n in names if n not in done]
            cycles.extend(_cycles(remaining, succ))
            forced = min(remaining, key=rank.__getitem__)
            indeg[forced] = 0
            heapq.heappush(ready, rank[forced])
        n = names[heapq.heappop(ready)]
        if n in done:
            continue
        done.add(n)
        order.append(n)
        for m in succ[n]:
            if m in done:
                continue
            indeg[m] -= 1
            if indeg[m] == 0:
                heapq.heappush(ready, rank[m])
    if not cycles:
        return order, None
    loops = "; ".join(" <-> ".join(c) for c in cycles)
    return order, (
        f"algebraic loop between components {loops}: feedthrough connections form a cycle; "
        f"broken by the order in the system description, stepping {', '.join(order)}"
    )


def _cycles(nodes: Sequence[str], succ: Mapping[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node among ``nodes`` (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    result: list[list[str]] = []
    allowed = set(nodes)
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in allowed:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                order = {n: i for i, n in enumerate(nodes)}
                result.append(sorted(comp, key=order.__getitem__))

    for v in nodes:
        if v not in index:
            visit(v)
    return result
