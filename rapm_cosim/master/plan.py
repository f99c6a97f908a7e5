"""Resolve a system description against its FMUs: validation, data flow and step order.

:func:`make_plan` reads every component's model description (no FMU is instantiated),
checks every connection, parameter binding, override and recorded variable, and reports
*all* problems at once in a :class:`~rapm_cosim.master.errors.SystemValidationError`.
Warnings (:class:`~rapm_cosim.master.errors.CosimWarning`) are issued for unconnected
inputs, skipped parameter bindings and algebraic loops.

The Gauss-Seidel step order follows from the connections and the FMUs' declared output
dependencies (:mod:`rapm_cosim.master.dependencies`); an algebraic loop is a warning.

:func:`make_plan` runs in named phases (:class:`_Planner`): read the FMUs, check the
declared connectors, lay out the recorded slots, resolve the connections, bind the
parameters, then the experiment (times and steps).
"""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

from rapm_cosim.common.archives import ExtractionBudget
from rapm_cosim.common.timegrid import communication_steps
from rapm_cosim.master.dependencies import declared_dependencies, feedthrough, gauss_seidel_order, order_edge
from rapm_cosim.master.errors import CosimWarning, SspError, SystemValidationError
from rapm_cosim.master.fmi3 import (
    FMI3_ONLY,
    INTEGER_RANGES,
    coerce_fmi3,
    element_names,
    fixed_shape,
    is_fmi3,
    master_view,
    unsupported_reason,
)
from rapm_cosim.master.model_descriptions import binary_problem, duplicate_names, read_lenient, read_validated
from rapm_cosim.master.ssp import (
    Parameter,
    SystemDescription,
    Value,
    ValueCoercionError,
    check_fmu,
    coerce_value,
    fmu_where,
    materialize_fmu,
    raise_problems,
)
from rapm_cosim.master.units import UnitCheck, unit_definitions, unit_transformation

__all__ = [
    "Algorithm",
    "ComponentPlan",
    "Link",
    "Plan",
    "RunOptions",
    "Slot",
    "make_plan",
]

SETTABLE = ("parameter", "input")
#: the types the master connects, records and sets: FMI 2.0's (and SSP 1.0's) and FMI 3.0's
#: others (:mod:`rapm_cosim.master.fmi3`)
VALUE_TYPES = ("Real", "Integer", "Boolean", "Enumeration", "String", *FMI3_ONLY)
#: the floating-point types (units and LinearTransformations apply to them)
FLOAT_TYPES = ("Real", "Float32")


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
        refuse_ignored_values: a value the run set (a parameter binding, an override, a
            parameter set) that an FMU reports otherwise after its initialization refuses the
            run before the first step (:class:`~rapm_cosim.master.errors.CosimError`, status
            ``refused``) instead of a warning (docs/cosimulation.md, "Initialization").
        strict: an FMU whose modelDescription fails fmpy's strict validation is refused even
            when every problem is harmless to the run (by default such an FMU runs, with a
            warning naming each problem; docs/cosimulation.md, "Lenient reading").
        solver: how the master integrates a model-exchange FMU inside each communication
            step: ``cvode`` (fmpy's CVode wrapper, variable step, state events located) or
            ``euler`` (forward Euler with the fixed step ``solver_step``).
        tolerance: the relative tolerance given to every FMU (``fmi2SetupExperiment``,
            ``fmi3EnterInitializationMode``, FMI 1.0 model exchange's ``fmiInitialize``; FMI 1.0
            co-simulation's ``fmiInitializeSlave`` takes none) and CVode's; None: each FMU's
            DefaultExperiment tolerance, else none for a co-simulation FMU (as fmpy) and 1e-6
            for CVode.
        solver_step: Euler's step, CVode's largest step [s]; None: the communication step.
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
    refuse_ignored_values: bool = False
    strict: bool = False
    solver: str = "cvode"
    tolerance: float | None = None
    solver_step: float | None = None


#: the integration methods of model-exchange FMUs (``RunOptions.solver``)
SOLVERS = ("cvode", "euler")
#: CVode's relative tolerance where neither the run nor the FMU gives one
DEFAULT_TOLERANCE = 1e-6
#: the FMI interfaces a component can run (``ssd:Component implementation``; ``any``: either)
IMPLEMENTATIONS = ("any", "CoSimulation", "ModelExchange")


@dataclass(frozen=True)
class Integration:
    """How the master integrates a model-exchange component (:mod:`rapm_cosim.master.model_exchange`)."""

    method: str = "cvode"
    tolerance: float = DEFAULT_TOLERANCE
    step: float = math.inf  # Euler's step, CVode's largest step


@dataclass(frozen=True)
class Slot:
    """A recorded value: a column of the results (``component.variable``)."""

    index: int  # position in the master's value buffer (column = index + 1 after time)
    component: str
    name: str
    type: str
    value_reference: int
    feedthrough: bool  # depends on an input of its component (an extra variable: the component feeds through)
    variability: str = "continuous"  # the FMU's: "continuous" (Real) or "discrete" (sampled; non-Real)
    #: an array's element: its position in the array's row-major values (-1: a scalar); the
    #: name is then ``variable[i][j]`` (:func:`rapm_cosim.master.fmi3.element_names`)
    element: int = -1
    variable: str = ""  # the FMU variable (an array's name; "": the name itself)
    #: its ModelStructure declares ``dependencies`` (the attribute present) naming an input (an
    #: extra variable: an output of its component does); without it, a discrete output is
    #: recorded as a continuous one (FMI's default "every input" says nothing of sampling)
    declares_inputs: bool = True

    @property
    def column(self) -> str:
        """``component.variable``."""
        return f"{self.component}.{self.name}"

    @property
    def read_at_inputs(self) -> bool:
        """Recorded at t_k as read after its component's inputs of t_k are set, before the
        step: a value that depends on an input (its value at t_k), continuous or without
        declared dependencies (what fmpy, libcosim and Ecos record at t_k)."""
        return self.feedthrough and (self.variability == "continuous" or not self.declares_inputs)

    @property
    def read_after_step(self) -> bool:
        """Recorded at t_k as read after its component stepped from t_k (Gauss-Seidel): a
        discrete output whose declared dependencies name an input, which a sampled component
        computes in its step (the value held over [t_k, t_k+1))."""
        return self.feedthrough and self.variability != "continuous" and self.declares_inputs


class UnmappedValue(ValueError):
    """A connection's mapping transformation met a value its table does not list."""


@dataclass(frozen=True)
class LinkMapping:
    """A connection's Boolean, Integer or Enumeration mapping transformation as the master
    applies it: ``table`` maps the start's value to the end's (Booleans, integers: an
    Enumeration's item values); ``connection`` and ``element`` name it, ``names`` the
    Enumeration items of the start's values (for the message); ``boolean``: the start's value
    is taken as a Boolean (an FMI 2.0 FMU may give any non-zero integer for true)."""

    connection: str
    element: str
    table: tuple[tuple[Any, Any], ...]
    names: tuple[tuple[int, str], ...] = ()
    boolean: bool = False
    _lookup: dict[Any, Any] = field(default_factory=dict, compare=False, hash=False, repr=False)

    def __post_init__(self) -> None:
        self._lookup.update(self.table)

    def __call__(self, value: Any) -> Any:
        """The mapped value; :class:`UnmappedValue` naming the connection and the value where the
        table lists none (a value passed through would be a silently wrong one)."""
        if self.boolean:
            value = bool(value)
        try:
            return self._lookup[value]
        except (KeyError, TypeError):
            pass
        named = dict(self.names)
        shown = f"{value!r} ({named[value]!r})" if value in named else repr(value)
        sources = ", ".join(f"{s!r} ({named[s]!r})" if s in named else repr(s) for s, _ in self.table)
        raise UnmappedValue(f"connection {self.connection}: the value {shown} is not a source of its "
                            f"{self.element} (sources: {sources or 'none'})") from None


@dataclass(frozen=True)
class Link:
    """An input (or parameter) of a component fed by a slot: the slot's value, converted
    (``factor * value + offset``) or mapped (``mapping``)."""

    source: int  # slot index
    value_reference: int
    type: str
    factor: float = 1.0
    offset: float = 0.0
    element: int = -1  # an array's element, as Slot.element
    mapping: LinkMapping | None = None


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
    #: the values set on inputs (an input may be set in initialization mode, FMI 2.0 and 3.0)
    input_values: list[tuple[int, str, Value]] = field(default_factory=list)  # (vr, type, value)
    #: the variable name of each value set, by (vr, type) (what the read-back guard names)
    set_names: dict[tuple[int, str], str] = field(default_factory=dict)
    feedthrough: bool = False  # any output depends on an input
    extract_bytes: int | None = None  # the uncompressed bytes the run's budget counted for it (the extraction's cap)
    where: str = ""  # the FMU as messages name it (x.ssp!/resources/a.fmu for a copy out of an .ssp)
    kind: str = "CoSimulation"  # the FMI interface it runs: CoSimulation or ModelExchange
    integration: Integration = field(default_factory=Integration)  # model exchange only
    #: the relative tolerance given to a co-simulation FMU (the run's, else its DefaultExperiment's;
    #: None: none, toleranceDefined = false); a model-exchange FMU gets ``integration.tolerance``
    tolerance: float | None = None

    @property
    def identifier(self) -> str:
        """The model identifier of the interface it runs (the binary's name)."""
        md = self.model_description
        return str((md.modelExchange if self.kind == "ModelExchange" else md.coSimulation).modelIdentifier)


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
    options: RunOptions = field(default_factory=RunOptions)
    work_dir: Path | None = None  # where the FMUs of an .ssp were extracted (lives with the plan)
    sources: dict[str, str] = field(default_factory=dict)  # component -> the FMU file it runs

    @property
    def columns(self) -> list[str]:
        """The result columns after ``time``."""
        return [s.column for s in self.slots]

    def column_units(self) -> dict[str, str]:
        """``time`` and every result column -> its unit, from the FMUs' model descriptions
        (the variable's unit, else its declared type's; ``""``: none), in column order."""
        units = {"time": "s"}
        for cp in self.components:
            variables = {v.name: v for v in cp.model_description.modelVariables}
            for slot in cp.slots:
                units[slot.column] = variable_unit(variables.get(slot.variable or slot.name))
        return {"time": "s", **{c: units.get(c, "") for c in self.columns}}

    def fmu_sources(self) -> dict[str, str]:
        """Component -> the FMU file it runs: the resolved path, ``archive.ssp!/resources/X.fmu``
        for an FMU inside an ``.ssp``."""
        return dict(self.sources)


def _variability(v: Any) -> str:
    """``continuous`` for a Real variable of variability continuous (FMI 2.0's default for a
    Real), ``discrete`` otherwise (a sampled Real; Integer, Boolean, Enumeration, String)."""
    if v.type in FLOAT_TYPES and (v.variability or "continuous") == "continuous":
        return "continuous"
    return "discrete"


def variable_unit(variable: Any) -> str:
    """The unit of a model variable: its own, else its declared type's (``""``: none)."""
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or ""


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


def _enum_name(v: Any) -> str | None:
    """The declared type name of an Enumeration variable."""
    return getattr(v.declaredType, "name", None)


def _enum_value(value: Any, v: Any) -> Any:
    """An Enumeration item given by name (``"Fast"``) as its integer value; other values as given."""
    if v.type != "Enumeration" or not isinstance(value, str):
        return value
    items = getattr(v.declaredType, "items", None) or []
    for item in items:
        if item.name == value:
            return int(item.value)
    try:
        return int(value)
    except ValueError:
        names = ", ".join(f"{i.name}={i.value}" for i in items) or "none declared"
        raise ValueError(f"not an item of the enumeration {_enum_name(v)!r} (items: {names})") from None


#: an SSP 1.0 connector type and the FMI 3.0 variable types it declares (SSP 1.0 has no
#: Float32 or sized integers)
_SSP_FAMILY = {("Real", "Float32"), *(("Integer", t) for t in INTEGER_RANGES if t != "Integer")}


def _coerce(value: Any, v: Any) -> Any:
    """``value`` as a value of the variable ``v``: its elements (a sequence, or a text of values
    separated by blanks) for an array, each coerced to ``v``'s type."""
    shape = fixed_shape(v) or ()
    if not shape:
        return _coerce_scalar(value, v)
    try:
        items = value.split() if isinstance(value, str) else list(value)
    except TypeError:
        raise ValueError(f"{v.name} is an array (dimensions {list(shape)}): give every element, as a sequence "
                         "or a text of values separated by blanks") from None
    n = math.prod(shape)
    if len(items) != n:
        raise ValueError(f"{v.name} is an array of {n} values (dimensions {list(shape)}); {len(items)} given")
    return [_coerce_scalar(item, v) for item in items]


def _coerce_scalar(value: Any, v: Any) -> Any:
    if v.type in FMI3_ONLY:
        return coerce_fmi3(value, v.type)
    return coerce_value(_enum_value(value, v), v.type)


def make_plan(system: SystemDescription, options: RunOptions, work_dir: Path) -> Plan:
    """Validate ``system`` with ``options`` against its FMUs and return the run plan.

    FMUs inside an ``.ssp`` are extracted into ``work_dir``. Raises
    :class:`SystemValidationError` listing every problem, the system's ``reading_problems``
    first (a system read with ``collect=True``; those alone are raised as the reader raises
    them, :class:`SspError`); issues a :class:`CosimWarning` for each warning (also returned
    in ``Plan.warnings``). What names a component that could not be read is no problem of
    its own (its reading problem says it).
    """
    p = _Planner(system, options)
    p.work_dir = work_dir
    p.read_fmus(work_dir)
    p.check_connectors()
    p.lay_out_slots()
    p.connect()
    p.bind_parameters()
    p.check_duplicate_names()
    p.experiment()
    return p.finish()


class _Planner:
    """The phases of :func:`make_plan`, sharing what they found; problems are collected, not raised."""

    def __init__(self, system: SystemDescription, options: RunOptions) -> None:
        self.system = system
        self.options = options
        self.names = system.component_names
        self.problems: list[str] = []
        self.notes: list[str] = []
        try:
            self.algorithm = Algorithm(options.algorithm)
        except ValueError:
            self.problems.append(
                f"algorithm {options.algorithm!r} is not one of "
                f"{', '.join(a.value for a in Algorithm)}"
            )
            self.algorithm = Algorithm.GAUSS_SEIDEL
        for comp in options.fmus:
            if comp not in self.names and not system.unread(comp):
                self.problems.append(
                    f"FMU override for {comp!r}: no such component (components: {_names(self.names)})"
                )
        self.mds: dict[str, Any] = {}
        self.fmu_files: dict[str, Path] = {}
        self.extract_bytes: dict[str, int | None] = {}  # component -> declared uncompressed size
        self.kinds: dict[str, str] = {}  # component -> the FMI interface it runs
        self.sources: dict[str, str] = {}
        self.work_dir: Path | None = None
        self.variables: dict[str, dict[str, Any]] = {}
        self.feedthrough: dict[str, dict[str, bool]] = {}
        self.slots: list[Slot] = []
        self.slot_of: dict[tuple[str, str], int] = {}
        self.plans: dict[str, ComponentPlan] = {}
        self.sources_of: dict[tuple[str, str], list[str]] = {}
        self.edges: set[tuple[str, str]] = set()  # (before, after)
        self.self_loops: list[str] = []
        self.start: float | None = None
        self.stop: float | None = None
        self.step: float | None = None
        self.n_steps = 0
        self._experiment_conflict: set[str] = set()  # DefaultExperiment attributes the FMUs disagree on

    # ---- phase 1: model descriptions
    def read_fmus(self, work_dir: Path) -> None:
        budget = ExtractionBudget()  # what the run extracts in all, under the per-archive limit
        for comp in self.system.components:
            try:
                if comp.name in self.options.fmus:
                    path = Path(self.options.fmus[comp.name])
                    if not path.is_file():
                        raise SspError(str(path), f"FMU of component {comp.name!r}",
                                       "is a directory, not an .fmu file" if path.is_dir() else
                                       "is not a regular file" if path.exists() else "does not exist")
                    declared = check_fmu(path)
                    self.extract_bytes[comp.name] = declared or None
                    budget.add(declared, str(path))
                else:
                    path = materialize_fmu(self.system, comp.name, work_dir)
                    inside = path.is_relative_to(work_dir)  # copied out of an .ssp
                    where = (fmu_where(self.system, comp) or str(path)) if inside else str(path)
                    declared = check_fmu(path, where=where)
                    self.extract_bytes[comp.name] = declared or None
                    budget.add(declared + (path.stat().st_size if inside else 0), where)
                if self.options.strict:
                    md = read_validated(path)
                else:
                    md, harmless = read_lenient(path)
                    self.notes.extend(
                        f"component {comp.name!r}: the modelDescription of {path.name} fails strict validation, "
                        f"run anyway: {p}; strict=True (--strict) refuses it" for p in harmless)
            except SspError as exc:
                self.problems.append(str(exc))
                continue
            except Exception as exc:
                self.problems.append(f"component {comp.name!r}: cannot read the FMU: {exc}")
                continue
            kind, problem = _interface(comp.name, path, md, comp.implementation)
            if problem:
                self.problems.append(problem)
                continue
            self.kinds[comp.name] = kind
            if is_fmi3(md):
                md = master_view(md)
            self.mds[comp.name] = md
            self.fmu_files[comp.name] = path
            self.sources[comp.name] = self._source(comp, path)
        self.variables = {n: {v.name: v for v in md.modelVariables} for n, md in self.mds.items()}
        self.feedthrough = {n: feedthrough(md) for n, md in self.mds.items()}

    def _source(self, comp: Any, path: Path) -> str:
        """What ``metrics.json``'s ``fmus`` names for ``comp``'s FMU at ``path``."""
        where = fmu_where(self.system, comp)
        if comp.name not in self.options.fmus and where is not None:
            return where
        return str(Path(path).resolve())

    # ---- phase 2: declared connectors vs. the FMU
    def check_connectors(self) -> None:
        for comp in self.system.components:
            if comp.name not in self.variables:
                continue
            for con in comp.connectors:
                v = self.variables[comp.name].get(con.name)
                if v is None:
                    continue  # only an error if a connection or binding uses it (below)
                kind_ok = con.kind == v.causality or (
                    con.kind == "inout" and v.causality in ("input", "output")
                )
                type_ok = con.type is None or con.type == v.type or (con.type, v.type) in _SSP_FAMILY
                if not (kind_ok and type_ok):
                    self.problems.append(
                        f"connector {comp.name}.{con.name} is declared kind={con.kind} "
                        f"type={con.type} in the system description, but the FMU variable has "
                        f"causality={v.causality} type={v.type}"
                    )
                elif con.unit and v.type in FLOAT_TYPES and comp.name not in self.options.fmus:
                    # (an FMU override brings its own units: the connectors describe the old FMU)
                    self._check_connector_unit(comp.name, con, v)

    def _check_connector_unit(self, comp: str, con: Any, v: Any) -> None:
        """A system connector's unit against its FMU variable's: the FMU's is what the value is
        in; a unit that does not convert to it is a problem, one that converts a note."""
        fmu_unit = self._unit(comp, con.name, v)
        check = unit_transformation(str(con.unit), fmu_unit, self._unit_defs(comp), self._unit_defs(comp))
        fmu = self.fmu_files[comp].name
        if check.status in ("incompatible", "unknown"):
            why = ("their dimensions differ" if check.status == "incompatible"
                   else "a unit is not defined (no ssd:Units or FMU UnitDefinitions entry, not a known SI unit)")
            self.problems.append(
                f"connector {comp}.{con.name} is declared in {con.unit!r} in the system description, "
                f"but its FMU {fmu} declares the variable in {fmu_unit!r} ({why}); declare the "
                "connector in the FMU's unit (or a convertible one)"
            )
        elif check.status == "linear":
            self.notes.append(
                f"connector {comp}.{con.name} is declared in {con.unit!r} in the system description, "
                f"but its FMU {fmu} declares the variable in {fmu_unit!r}: the values are in "
                f"{fmu_unit!r}, and the connections convert from and to it"
            )

    # ---- phase 3: slots, every output, then the extra recorded variables
    def lay_out_slots(self) -> None:
        by_comp: dict[str, list[tuple[str, str, int, bool, str, bool]]] = {n: [] for n in self.names}
        for comp in self.system.components:
            if comp.name not in self.mds:
                continue
            skipped = []
            declared = declared_dependencies(self.mds[comp.name])
            for v in self.mds[comp.name].modelVariables:
                if v.causality == "output" and v.type in VALUE_TYPES and fixed_shape(v) is not None:
                    by_comp[comp.name].append((v.name, v.type, v.valueReference,
                                               self.feedthrough[comp.name][v.name], _variability(v),
                                               bool(declared.get(v.name))))
                elif v.causality == "output":
                    skipped.append(v.name)
            if skipped:
                self.notes.append(f"outputs of {comp.name!r} the master does not run are not recorded: "
                                  f"{_names(skipped)}")
        comp_ft = {n: any(ft.values()) for n, ft in self.feedthrough.items()}
        comp_declares = {n: any(bool(d) for d in declared_dependencies(md).values()) for n, md in self.mds.items()}
        for qualified in self.options.record:
            recorded = self._recorded(qualified)
            if recorded is None:
                continue
            cname, v = recorded
            if any(name == v.name for name, *_ in by_comp[cname]):
                continue  # outputs are recorded anyway
            by_comp[cname].append((v.name, v.type, v.valueReference, comp_ft[cname], _variability(v),
                                   comp_declares[cname]))
        # each component's slots contiguous, in description order; an array's elements
        # contiguous, in its row-major order (the order fmi3GetXxx gives them)
        for cname in self.names:
            for name, vtype, vr, ft, variability, declares in by_comp[cname]:
                self.slot_of[(cname, name)] = len(self.slots)
                shape = fixed_shape(self.variables[cname][name]) or ()
                for element, element_name in enumerate(element_names(name, shape)):
                    self.slots.append(Slot(len(self.slots), cname, element_name, vtype, vr, ft, variability,
                                           element if shape else -1, name if shape else "", declares))
        self.plans = {
            n: ComponentPlan(name=n, fmu=self.fmu_files[n], model_description=self.mds[n],
                             slots=[s for s in self.slots if s.component == n], feedthrough=comp_ft[n],
                             extract_bytes=self.extract_bytes.get(n), where=self.sources.get(n, ""),
                             kind=self.kinds.get(n, "CoSimulation"))
            for n in self.names
            if n in self.mds
        }

    def _recorded(self, qualified: str) -> tuple[str, Any] | None:
        """(component, variable) of an extra recorded variable, or None (a problem noted)."""
        split = self.system.split_name(qualified)
        if split is None:
            if self.system.unread(qualified):
                return None
            self.problems.append(
                f"recorded variable {qualified!r}: expected component.variable with a "
                f"component among {_names(self.names)}"
            )
            return None
        cname, var = split
        if cname not in self.variables:
            return None
        v = self.variables[cname].get(var)
        if v is None:
            self.problems.append(
                f"recorded variable {qualified!r}: {cname} has no variable {var!r}"
                f"{_hint(var, list(self.variables[cname]))}"
            )
            return None
        why = unsupported_reason(v)
        if why or v.type not in VALUE_TYPES:
            self.problems.append(f"recorded variable {qualified!r}: "
                                 + (why or f"type {v.type} cannot be recorded"))
            return None
        return cname, v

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

    def _unit(self, comp: str, connector: str, v: Any) -> str | None:
        """The unit a connection end carries: its FMU variable's (the FMU that runs, the new
        one after an FMU override); a system connector declaring another unit is checked
        against it (:meth:`check_connectors`)."""
        unit = v.unit or getattr(v.declaredType, "unit", None)
        return None if unit is None else str(unit)

    def _unit_defs(self, comp: str) -> dict[str, Any]:
        """Unit definitions visible at a component: its FMU's, overridden by the ssd:Units."""
        return {**unit_definitions(self.mds[comp]), **self.system.unit_definitions()}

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

    # ---- phase 5: parameters: component bindings, system bindings, then per-run overrides
    def bind_parameters(self) -> None:
        system, options = self.system, self.options
        values: dict[tuple[str, str], tuple[Value, str]] = {}
        bound: dict[tuple[str, str], Parameter] = {}  # the binding's parameter: its unit and transformation
        unresolved = system.unresolved_system_parameters()
        if unresolved:  # one problem: a parameter set written for another system names hundreds
            which = (f"binding {unresolved[0]!r}" if len(unresolved) == 1 else
                     f"bindings name no component ({len(unresolved)}: {_names([repr(n) for n in unresolved], 5)})")
            self.problems.append(f"system parameter {which}: expected component.variable with a "
                                 f"component among {_names(self.names)}")
        for (cname, var), p in system.parameter_values().items():
            values[(cname, var)] = (p.value, f"parameter binding {cname}.{var}")
            bound[(cname, var)] = p
        for qualified, value in options.parameters.items():
            split = system.split_name(qualified)
            if split is None:
                self.problems.append(
                    f"parameter override {qualified!r}: expected component.variable with a "
                    f"component among {_names(self.names)}"
                )
                continue
            values[split] = (value, f"parameter override {qualified}")
            bound.pop(split, None)
        self._note_unconnected(values)
        overridden = {system.split_name(q) for q in options.parameters}
        skipped: dict[str, list[str]] = {}
        for (cname, var), (value, what) in values.items():
            if cname not in self.variables:
                continue
            v = self.variables[cname].get(var)
            if v is None:
                if options.skip_unknown_parameters and (cname, var) not in overridden:
                    skipped.setdefault(cname, []).append(var)
                    continue
                settable = [x.name for x in self.mds[cname].modelVariables if x.causality in SETTABLE]
                self.problems.append(
                    f"{what}: the FMU {self.fmu_files[cname].name} of {cname!r} has no variable "
                    f"{var!r}{_hint(var, settable)}"
                )
                continue
            coerced = self._bound_value(cname, var, v, value, what, bound.get((cname, var)))
            if coerced is None:
                continue
            cp = self.plans[cname]
            (cp.input_values if v.causality == "input" else cp.parameters).append((v.valueReference, v.type, coerced))
            cp.set_names[(v.valueReference, v.type)] = var
        for cname, vars_ in skipped.items():
            self.notes.append(
                f"skipping parameter bindings that the FMU {self.fmu_files[cname].name} of {cname!r} "
                f"does not have: {_names(vars_)}"
            )

    def _bound_value(self, cname: str, var: str, v: Any, value: Value, what: str,
                     param: Parameter | None) -> Value | None:
        """The value ``value`` bound to the FMU variable ``v`` (``cname.var``), coerced to its
        type and, for a binding (``param``), in its unit; None and a problem where it cannot be set."""
        if v.causality not in SETTABLE or v.variability == "constant":
            self.problems.append(
                f"{what}: {cname}.{var} has causality {v.causality!r} and variability "
                f"{v.variability!r}; only parameters and inputs can be set"
            )
            return None
        why = unsupported_reason(v)
        if why:
            self.problems.append(f"{what}: {why}")
            return None
        try:
            coerced = _coerce(value, v)
        except ValueCoercionError as exc:
            self.problems.append(f"{what}: {value!r} is not a valid {v.type} value ({exc.reason})")
            return None
        except ValueError as exc:  # an Enumeration item name the FMU does not declare
            self.problems.append(f"{what}: {value!r} is not a valid {v.type} value ({exc})")
            return None
        if param is not None:
            converted = self._in_fmu_unit(cname, var, v, param, coerced, what)
            if converted is None:
                return None
            coerced = converted
        return coerced

    def _in_fmu_unit(self, cname: str, var: str, v: Any, param: Parameter, value: Value, what: str) -> Value | None:
        """A bound Real value in its FMU variable's unit: converted from the unit the binding
        gives (``ssv:Real/@unit``, or its system connector's), unless the binding suppresses the
        conversion, then its transformation applied (SSP: the conversion first); None and a
        problem naming both units where they do not convert (or a transformation of a value
        that is not Real)."""
        if not isinstance(value, float) or v.type != "Real":
            if param.transformation is not None:
                self.problems.append(f"{what}: a LinearTransformation needs a Real variable, {cname}.{var} is {v.type}")
                return None
            return value
        if param.unit and not param.suppress_unit_conversion:
            fmu_unit = self._unit(cname, var, v)
            own = param.unit_definition
            source_defs = self._unit_defs(cname) | ({} if own is None else {own.name: (own.factor, own.offset, own.exponents)})
            check = unit_transformation(param.unit, fmu_unit, source_defs, self._unit_defs(cname))
            if check.status in ("incompatible", "unknown"):
                why = ("their dimensions differ" if check.status == "incompatible"
                       else "a unit is not defined (no ssd:Units, ssv:Units or FMU UnitDefinitions entry, "
                       "not a known SI unit)")
                self.problems.append(f"{what}: the value {value!r} is in {param.unit!r} but {cname}.{var} of the FMU "
                                     f"{self.fmu_files[cname].name} in {fmu_unit!r}, and they do not convert ({why})")
                return None
            if check.status == "unspecified":
                self.notes.append(f"{what}: the value {value!r} in {param.unit!r} is bound as given: the FMU "
                                  f"{self.fmu_files[cname].name} declares no unit for {cname}.{var}")
            elif check.transformation is not None:
                value = check.transformation.factor * value + check.transformation.offset
        if param.transformation is not None:
            value = param.transformation.factor * value + param.transformation.offset
        return value

    def _note_unconnected(self, values: Mapping[tuple[str, str], object]) -> None:
        """An unconnected input keeps its start value: a warning, unless the system or the
        run gives it a value explicitly (a parameter binding or override on the input)."""
        for n, md in self.mds.items():
            unconnected = [
                v.name
                for v in md.modelVariables
                if v.causality == "input" and (n, v.name) not in self.sources_of and (n, v.name) not in values
            ]
            if unconnected:
                self.notes.append(
                    f"unconnected inputs of {n!r} keep their start values: {_names(unconnected)}"
                )

    def check_duplicate_names(self) -> None:
        """A variable name declared more than once (a description read leniently) that the run
        records, connects or sets is a problem: which declaration is meant is ambiguous."""
        for cname, md in self.mds.items():
            duplicates = duplicate_names(md)
            if not duplicates or cname not in self.plans:
                continue
            uses: dict[str, list[str]] = {}
            for s in self.plans[cname].slots:
                uses.setdefault(s.variable or s.name, []).append("records")
            for c in self.system.connections:
                for element, connector in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
                    if element == cname:
                        uses.setdefault(connector, []).append("connects")
            for name in self.plans[cname].set_names.values():
                uses.setdefault(name, []).append("sets")
            for name, vrs in duplicates.items():
                if name in uses:
                    what = " and ".join(dict.fromkeys(uses[name]))
                    self.problems.append(
                        f"component {cname!r}: the run {what} {name!r}, which {self.fmu_files[cname].name} "
                        f"declares {len(vrs)} times (value references {', '.join(map(str, vrs))}): which one "
                        "is meant is ambiguous; leave it out of the run or give the FMU unique names")

    # ---- phase 6: experiment
    def experiment(self) -> None:
        """Start, stop and step: the run's options, else the system's DefaultExperiment, else
        the FMUs' own (when they agree); every problem with them noted."""
        start = self._experiment_value(self.options.start_time, "start_time", "startTime", 0.0)
        stop = self._experiment_value(self.options.stop_time, "stop_time", "stopTime")
        step = self._experiment_value(self.options.step_size, "step_size", "stepSize")
        assert start is not None
        step_ok = stop_ok = False
        if step is None:
            if "stepSize" not in self._experiment_conflict:
                self.problems.append("no step size: give one (RunOptions.step_size; the command line: --step): "
                                     "the system has no OSP FixedStepAlgorithm and no FMU a DefaultExperiment "
                                     "stepSize")
        elif not (math.isfinite(step) and step > 0):
            self.problems.append(f"step size {step!r} must be finite and > 0")
        else:
            step_ok = True
        if stop is None:
            if "stopTime" not in self._experiment_conflict:
                self.problems.append(f"no stop time: give one (RunOptions.stop_time; the command line: "
                                     f"--stop-time): neither the system's DefaultExperiment nor any FMU's has "
                                     f"one (the run starts at {start!r} s); the master does not guess one, "
                                     "where fmpy.simulate_fmu stops at start + 1 s")
        elif not (math.isfinite(stop) and math.isfinite(start) and stop > start):
            self.problems.append(f"stop time {stop!r} must be finite and after the start time {start!r}")
        else:
            stop_ok = True
        if step_ok and stop_ok:
            assert step is not None and stop is not None
            self._check_grid(start, stop, step)
        if self.options.report_every < 1:
            self.problems.append(f"report_every = {self.options.report_every!r} must be >= 1")
        self.start, self.stop, self.step = start, stop, step
        self._integration(step if step_ok else None)

    def _integration(self, step: float | None) -> None:
        """The solver options (every problem with them noted) and each model-exchange
        component's :class:`Integration`."""
        o = self.options
        ok = True
        if o.solver not in SOLVERS:
            self.problems.append(f"solver {o.solver!r} is not one of {', '.join(SOLVERS)}")
            ok = False
        for what, value in (("tolerance", o.tolerance), ("solver_step", o.solver_step)):
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                self.problems.append(f"{what} {value!r} must be a finite number > 0")
                ok = False
        if not ok or step is None:
            return
        for name, cp in self.plans.items():
            tolerance = o.tolerance
            if tolerance is None:
                de = cp.model_description.defaultExperiment
                raw = getattr(de, "tolerance", None) if de is not None else None
                try:
                    tolerance = float(raw) if raw is not None else None
                except ValueError:
                    self.problems.append(f"component {name!r}: DefaultExperiment tolerance={raw!r} is not a number")
                    continue
                if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0):
                    self.problems.append(f"component {name!r}: DefaultExperiment tolerance={raw!r} must be "
                                         "a finite number > 0")
                    continue
            if cp.kind != "ModelExchange":
                cp.tolerance = tolerance
                continue
            if tolerance is None:
                tolerance = DEFAULT_TOLERANCE
            solver_step = step if o.solver_step is None else min(o.solver_step, step)
            if o.solver == "euler" and not math.isclose(round(step / solver_step) * solver_step, step,
                                                        rel_tol=1e-9):
                self.problems.append(f"solver_step {o.solver_step!r}: Euler's step must divide the "
                                     f"communication step {step!r} s")
                continue
            cp.integration = Integration(o.solver, float(tolerance), float(solver_step))

    def _experiment_value(self, given: float | None, system_attr: str, fmu_attr: str,
                          default: float | None = None) -> float | None:
        if given is not None:
            return given
        de = self.system.default_experiment
        from_system = getattr(de, system_attr) if de is not None else None
        if from_system is not None:
            return float(from_system)
        return self._fmu_experiment(fmu_attr, default)

    def _check_grid(self, start: float, stop: float, step: float) -> None:
        self.n_steps = communication_steps(start, stop, step)
        if self.n_steps < 1:
            self.problems.append(f"the run [{start!r}, {stop!r}] s is shorter than one step of {step!r} s")
        elif not math.isclose(start + self.n_steps * step, stop, rel_tol=1e-9, abs_tol=1e-12):
            self.notes.append(
                f"the run [{start!r}, {stop!r}] s is not a whole number of steps of {step!r} s: "
                f"it ends at the last communication point before the stop time, "
                f"t = {start + self.n_steps * step!r} s"
            )

    def _fmu_experiment(self, attr: str, default: float | None = None) -> float | None:
        """The FMUs' ``DefaultExperiment/@attr`` where the system gives none: the value they
        agree on (FMUs without one are left out), else ``default``; a problem naming every
        FMU's value where they disagree."""
        found: dict[str, float] = {}
        for name, md in self.mds.items():
            de = md.defaultExperiment
            raw = getattr(de, attr, None) if de is not None else None
            if raw is None:
                continue
            try:
                found[name] = float(raw)
            except (TypeError, ValueError):
                self.problems.append(f"component {name!r}: DefaultExperiment {attr}={raw!r} is not a number")
        values = set(found.values())
        if len(values) > 1:
            self._experiment_conflict.add(attr)
            listed = ", ".join(f"{n} ({self.fmu_files[n].name}) {attr}={v!r}" for n, v in found.items())
            self.problems.append(
                f"the system has no DefaultExperiment {attr} and its FMUs' DefaultExperiments "
                f"disagree: {listed}; give the value for the run (RunOptions stop_time/step_size; the command line: --stop-time/--step)"
            )
            return None
        if values:
            value = values.pop()
            return value
        return default

    # ---- the plan, or every problem at once
    def finish(self) -> Plan:
        reading = list(self.system.reading_problems)
        if reading and not self.problems:
            raise_problems(str(self.system.origin or self.system.name), reading)
        if self.problems:
            raise SystemValidationError(self.system.name, [str(p) for p in reading] + self.problems)
        order, loop_note = gauss_seidel_order(list(self.plans), self.edges)
        if loop_note:
            if self.algorithm is not Algorithm.GAUSS_SEIDEL:  # Jacobi: no step order breaks the loop
                loop_note = (loop_note.split("; broken by", 1)[0] + "; under Jacobi every component reads the "
                             "outputs valued at t_k, so the loop is broken by a delay of one step")
            self.notes.append(loop_note)
        for loop in self.self_loops:
            self.notes.append(f"algebraic loop: {loop} connects a feedthrough output to its own input")
        for note in self.notes:
            warnings.warn(note, CosimWarning, stacklevel=4)
        assert self.start is not None and self.stop is not None and self.step is not None
        return Plan(
            system=self.system,
            algorithm=self.algorithm,
            start_time=float(self.start),
            stop_time=float(self.stop),
            step_size=float(self.step),
            n_steps=int(self.n_steps),
            components=[self.plans[n] for n in self.names],
            order=order if self.algorithm is Algorithm.GAUSS_SEIDEL else list(self.names),
            slots=self.slots,
            warnings=self.notes,
            options=self.options,
            work_dir=self.work_dir,
            sources=self.sources,
        )


def _interface(name: str, path: Path, md: Any, implementation: str = "any") -> tuple[str, str | None]:
    """The FMI interface the component runs (``CoSimulation`` or ``ModelExchange``: the one
    ``implementation`` asks for, else co-simulation where the FMU has it) and why it cannot
    (None: it can)."""
    version = str(md.fmiVersion)
    if version not in ("1.0", "2.0") and not is_fmi3(md):
        return "CoSimulation", (f"component {name!r}: {path.name} has fmiVersion {version!r}; this master runs "
                                "FMI 1.0, 2.0 and 3.0 FMUs")
    offered = [k for k, interface in (("CoSimulation", md.coSimulation), ("ModelExchange", md.modelExchange))
               if interface is not None]
    if implementation not in IMPLEMENTATIONS:
        return "CoSimulation", (f"component {name!r}: implementation {implementation!r} is not one of "
                                f"{', '.join(IMPLEMENTATIONS)}")
    if implementation == "any":
        if not offered:
            return "CoSimulation", (f"component {name!r}: {path.name} declares neither a CoSimulation nor a "
                                    "ModelExchange interface")
        kind = offered[0]  # co-simulation first
    else:
        kind = implementation
        if kind not in offered:
            return kind, (f"component {name!r}: the system asks for implementation=\"{kind}\" but {path.name} "
                          f"(FMI {version}) offers {' and '.join(offered) or 'no interface'}; set implementation "
                          f"to {' or '.join(repr(k) for k in offered) or 'another value'} (or \"any\")")
    identifier = (md.modelExchange if kind == "ModelExchange" else md.coSimulation).modelIdentifier
    return kind, binary_problem(name, path, md, identifier=identifier)
