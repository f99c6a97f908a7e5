"""The types of a run plan: :class:`RunOptions` (what a run asks for), and what
:func:`~rapm_cosim.master.plan.make_plan` resolves it to: :class:`Plan` with
its components (:class:`ComponentPlan`), the recorded values (:class:`Slot`) and the inputs they
feed (:class:`Link`, converted or mapped), and the :class:`Integration` of a model-exchange component."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

from rapm_cosim.common.component_checks import ComponentCheck
from rapm_cosim.master.fmi3 import FMI3_ONLY
from rapm_cosim.master.ssp import SystemDescription, Value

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
        component_checks: FMU ``modelName`` -> the check of a component running that FMU
            (:mod:`rapm_cosim.common.component_checks`): the planner calls it with the values
            it resolved and the step, and reports the values it refuses with its own problems.
            The layer that owns the FMUs provides the table
            (:data:`rapm_cosim.fmu.components.COMPONENT_CHECKS` for this package's).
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
    component_checks: Mapping[str, ComponentCheck] = field(default_factory=dict)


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

    def source_of(self, component: str, port: str) -> tuple[str, float, float] | None:
        """Which slot feeds the scalar input (or parameter) ``component.port`` through a
        connection: (the slot's column, factor, offset), the port getting ``factor * slot +
        offset`` (the unit conversion and LinearTransformation on the way; a mapping
        transformation is ``Link.mapping``); None where no connection feeds it (unconnected,
        an array, no such component or variable)."""
        cp = next((c for c in self.components if c.name == component), None)
        if cp is None:
            return None
        v = next((x for x in cp.model_description.modelVariables if x.name == port), None)
        if v is None:
            return None
        for link in (*cp.inputs, *cp.init_links):
            if link.value_reference == v.valueReference and link.type == v.type and link.element == -1:
                return self.slots[link.source].column, link.factor, link.offset
        return None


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

