"""The SSP 1.0 object model: frozen dataclasses of a flat, fixed-step system.

:class:`SystemDescription` (one ``ssd:System``) holds :class:`Component` s (an FMU each,
with its :class:`Connector` s and :class:`ParameterBinding` s of :class:`Parameter` s),
:class:`Connection` s (optionally with a
:class:`~rapm_cosim.master.units.LinearTransformation`), system-level parameter bindings,
the :class:`Unit` definitions and a :class:`DefaultExperiment`. The namespaces and the
vocabularies (:data:`KINDS`, :data:`TYPES`) are here too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from rapm_cosim.master.errors import SspError
from rapm_cosim.master.ssp.values import Value, coerce_value, ssp_type
from rapm_cosim.master.units import LinearTransformation

__all__ = [
    "KINDS",
    "OSP",
    "SSC",
    "SSD",
    "SSD_FILE_NAME",
    "SSV",
    "TYPES",
    "Component",
    "Connection",
    "Connector",
    "DefaultExperiment",
    "Parameter",
    "ParameterBinding",
    "SystemDescription",
    "Unit",
    "ValueMapping",
]

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
SSB = "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"

FMU_TYPE = "application/x-fmu-sharedlibrary"
#: a component that is the system of another .ssd / .ssp
SSD_TYPE = "application/x-ssp-definition"
SSP_TYPE = "application/x-ssp-package"
KINDS = ("input", "output", "inout", "parameter", "calculatedParameter")
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
#: the exponent attributes of ssc:BaseUnit, in the schema's order
BASE_UNIT_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SSD_FILE_NAME = "SystemStructure.ssd"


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
class Enumeration:
    """An ``ssc:Enumeration`` of ``ssd:Enumerations``: its name and its items ``(name, value)``
    (what an Enumeration connector's ``ssc:Enumeration/@name`` refers to, SSP 1.0)."""

    name: str
    items: tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class Parameter:
    """One parameter value of a parameter set; ``type`` is Real/Integer/Boolean/String/Enumeration.

    ``unit`` is the unit the value is in (``ssv:Real/@unit``, or the unit of the system
    connector it was bound through; None: the FMU variable's); the master converts it to the
    FMU variable's unit, then applies ``transformation`` (a parameter mapping's or the
    connections' through system connectors), unless ``suppress_unit_conversion``.
    """

    name: str
    type: str
    value: Value
    unit: str | None = None
    transformation: LinearTransformation | None = None
    suppress_unit_conversion: bool = False
    #: the unit's definition in the parameter set's own ``ssv:Units`` (None: the system's)
    unit_definition: Unit | None = None

    def written(self) -> Parameter:
        """This value as one ``ssv`` value can hold it (what the writer writes): the
        transformation applied where no unit conversion comes before it (no unit, or the
        conversion suppressed: then the value is the FMU unit's, written without a unit).
        ValueError where the conversion to the FMU's unit, not known here, comes first."""
        if self.transformation is None and not self.suppress_unit_conversion:
            return self
        if self.unit and not self.suppress_unit_conversion:
            raise ValueError(f"the value {self.value!r} in {self.unit!r} is converted to its FMU variable's unit "
                             "before its LinearTransformation: no single ssv value holds that")
        value = self.value
        if self.transformation is not None:
            value = self.transformation.factor * float(value) + self.transformation.offset
        return Parameter(self.name, self.type, value)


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

    @classmethod
    def from_values(
        cls, values: Mapping[str, object], *, prefix: str = "", name: str = "parameters"
    ) -> ParameterBinding:
        """An inline binding of ``{name: value}``, each parameter's type inferred from its
        Python value (:func:`~rapm_cosim.master.ssp.values.ssp_type`) and the value coerced
        to it (:func:`~rapm_cosim.master.ssp.values.coerce_value`: a NumPy float becomes a
        float, ...). Raises :class:`~rapm_cosim.master.ssp.values.ValueCoercionError` for a
        value with no SSP type."""
        params = []
        for pname, value in values.items():
            vtype = ssp_type(value)
            params.append(Parameter(pname, vtype, coerce_value(value, vtype)))
        return cls(tuple(params), prefix=prefix, name=name)

    def names(self) -> tuple[str, ...]:
        """The parameter names with the prefix applied."""
        return tuple(self.prefix + p.name for p in self.parameters)


@dataclass(frozen=True)
class Component:
    """An FMU instance of the system; ``source`` is relative to the system description.

    A component of a nested system read from another ``.ssd`` or ``.ssp`` has the path of
    its systems as its name (``Sub.Component``) and names the file its source is relative
    to in ``origin`` and ``archive_dir`` (as :class:`SystemDescription`'s; None: the
    system's own).
    """

    name: str
    source: str
    connectors: tuple[Connector, ...] = ()
    parameter_bindings: tuple[ParameterBinding, ...] = ()
    origin: Path | None = field(default=None, compare=False)
    archive_dir: str | None = field(default=None, compare=False)
    #: SSP ``implementation``: the FMI interface to run, ``any`` (co-simulation where the FMU
    #: has it), ``CoSimulation`` or ``ModelExchange``
    implementation: str = "any"

    def connector(self, name: str) -> Connector | None:
        """The declared connector called ``name``, or None."""
        for c in self.connectors:
            if c.name == name:
                return c
        return None


@dataclass(frozen=True)
class ValueMapping:
    """An ``ssc:BooleanMappingTransformation``, ``ssc:IntegerMappingTransformation`` or
    ``ssc:EnumerationMappingTransformation`` (``kind``: Boolean, Integer, Enumeration): its
    ``ssc:MapEntry`` s as ``(source, target)`` pairs of Booleans, integers or enumeration item
    names. A value that is no source of the table has no target (SSP gives none)."""

    kind: str
    table: tuple[tuple[Value, Value], ...]

    @property
    def element(self) -> str:
        """The element as SSP names it (``ssc:IntegerMappingTransformation``)."""
        return f"ssc:{self.kind}MappingTransformation"


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector -> end_element.end_connector``, its value transformed
    by a ``transformation`` (Real ends) or a ``mapping`` (Boolean, Integer and Enumeration
    ends; at most one of them)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    transformation: LinearTransformation | None = None
    #: SSP ``suppressUnitConversion``: no unit conversion; the transformation (if any) alone
    suppress_unit_conversion: bool = False
    mapping: ValueMapping | None = None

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
    """A flat SSP system (a hierarchical one as the reader flattens it).

    The components of nested ``ssd:System`` s are named by their path below the top-level
    system (``Sub.Component``; the top-level system's own components keep their names, so
    result columns are ``Sub.Component.variable``); connections through system connectors
    join the components' connectors directly; parameter bindings of nested systems are
    system-level bindings named by path.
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
    #: the ``ssd:Enumerations`` (written for every enumeration the connectors use)
    enumerations: tuple[Enumeration, ...] = ()
    origin: Path | None = field(default=None, compare=False)
    archive_dir: str | None = field(default=None, compare=False)
    #: the problems of reading it, kept by ``read_system(..., collect=True)`` for the planner
    #: to report with its own (empty: read whole)
    reading_problems: tuple[SspError, ...] = field(default=(), compare=False)
    #: the paths of the components (or systems) that could not be read: what names them
    #: is not a problem of its own
    unread_components: frozenset[str] = field(default=frozenset(), compare=False)

    def unread(self, name: str) -> bool:
        """``name`` (a component, or ``component.variable``) is of a component that could not be read."""
        return any(name == u or name.startswith(u + ".") for u in self.unread_components)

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
        """System-level parameter names whose prefix names no component (nor one that could
        not be read: its reading problem says it)."""
        return [
            name
            for b in self.parameter_bindings
            for name in b.names()
            if self.split_name(name) is None and not self.unread(name)
        ]
