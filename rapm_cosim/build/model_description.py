"""The one modelDescription generator of every FMU the project builds: a
:class:`ModelDescription` (what an FMU declares, independent of the FMI version) and its two
serialisers, :func:`fmi2_xml` and :func:`fmi3_xml` (:func:`serialise` picks one).

Two sources make one:

* :func:`from_interface`: every variable from an :class:`~rapm_cosim.fmu.interface.FmuInterface`
  (value reference = position, start values as ``repr``), the header and the capability flags
  given by the builder: the native FMUs (:mod:`rapm_cosim.build.native`, both versions);
* :func:`read`: the modelDescription.xml pythonfmu or pythonfmu3 wrote (its header, capability
  flags, log categories, variables and value references are those of its binary, kept as
  written; the outputs' dependencies as declared; the initial unknowns are derived again);
  an element it cannot carry is refused, never dropped.

:func:`declare` then writes what the interface adds: the output ``dependencies`` (checked
against the variables), ``unit`` attributes, the ``DefaultExperiment`` and the
``description``. The serialisers derive the rest the same way for both versions:

* ``UnitDefinitions``: every unit used (and any defined), sorted;
* ``ModelStructure``: every output, with its dependencies where declared (FMI 2.0: 1-based
  indices; FMI 3.0: value references), then the initial unknowns (every output whose
  ``initial`` is approx or calculated, explicitly or by the FMI default, and every calculated
  parameter) with the declared dependencies plus every parameter (the knowns of
  initialization mode it may depend on);
* FMI 3.0's independent variable ``time`` (Float64, the first free value reference, unit s),
  first, when the description has none (FMI 2.0 has none).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

from rapm_cosim.build.errors import FmuBuildError
from rapm_cosim.fmu.interface import FmuInterface, Variable

__all__ = ["Experiment", "FMI3_TYPES", "ModelDescription", "ModelVariable", "declare", "fmi2_xml", "fmi3_xml",
           "from_interface", "read", "serialise"]

#: FMI 2.0 type -> FMI 3.0 type
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_FMI2_TYPES = {v: k for k, v in FMI3_TYPES.items()}
#: the attributes of a variable itself (FMI 2.0 ``ScalarVariable``); the others are its type's
_VARIABLE_KEYS = ("name", "valueReference", "description", "causality", "variability", "initial",
                  "canHandleMultipleSetPerTimeInstant")
# FMI default of `initial` (FMI 2.0 section 2.2.7, the same in FMI 3.0), by (causality, variability)
_INITIAL_DEFAULT = {
    ("parameter", "fixed"): "exact", ("parameter", "tunable"): "exact",
    ("calculatedParameter", "fixed"): "calculated", ("calculatedParameter", "tunable"): "calculated",
    ("output", "constant"): "exact", ("output", "discrete"): "calculated", ("output", "continuous"): "calculated",
    ("local", "constant"): "exact", ("local", "fixed"): "calculated", ("local", "tunable"): "calculated",
    ("local", "discrete"): "calculated", ("local", "continuous"): "calculated",
}


@dataclass(frozen=True)
class Experiment:
    """The ``DefaultExperiment`` of a modelDescription (times in s); None leaves it out."""

    start_time: float | None = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    tolerance: float | None = None

    def attributes(self) -> dict[str, str]:
        return {k: repr(float(v)) for k, v in (("startTime", self.start_time), ("stopTime", self.stop_time),
                                                ("tolerance", self.tolerance), ("stepSize", self.step_size))
                if v is not None}


@dataclass(frozen=True)
class ModelVariable:
    """One variable: its FMI 2.0 type name (``Real``, ``Integer``, ``Boolean``, ``String``), its
    own attributes (name, valueReference, description, causality, variability, initial; in
    order) and its type's (start, unit, ...; the start value as written)."""

    type: str
    attributes: dict[str, str]
    values: dict[str, str] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.attributes["name"]

    @property
    def causality(self) -> str:
        return self.attributes.get("causality", "local")

    @property
    def value_reference(self) -> int:
        return int(self.attributes["valueReference"])


@dataclass(frozen=True)
class ModelDescription:
    """What an FMU declares, for either FMI version (see the module docstring): the root's
    attributes but ``fmiVersion`` (in order), the ``CoSimulation`` attributes, FMI 2.0's
    ``SourceFiles``, the log categories' and the default experiment's attributes, the units
    defined, the variables, and output -> the inputs it depends on (an output not in it
    depends on every input)."""

    attributes: dict[str, str]
    co_simulation: dict[str, str]
    variables: tuple[ModelVariable, ...]
    source_files: tuple[str, ...] = ()
    log_categories: tuple[dict[str, str], ...] = ()
    experiment: dict[str, str] | None = None
    units: tuple[str, ...] = ()
    dependencies: Mapping[str, tuple[str, ...]] = field(default_factory=dict)


def _start(v: Variable) -> str:
    if v.type == "Real":
        return repr(float(v.start))
    if v.type == "Boolean":
        return "true" if v.start else "false"
    return str(int(v.start))


def from_interface(iface: FmuInterface, attributes: Mapping[str, str], co_simulation: Mapping[str, str],
                   source_files: Sequence[str] = (),
                   log_categories: Iterable[tuple[str, str]] = ()) -> ModelDescription:
    """The description of an FMU built from ``iface`` (value reference = position; start values
    of all but the outputs; units on the Reals), its output dependencies and default
    experiment, with the builder's root ``attributes``, ``co_simulation`` flags, FMI 2.0
    ``source_files`` and (name, description) ``log_categories``."""
    variables = []
    for vr, v in enumerate(iface.variables):
        attrib = {"name": v.name, "valueReference": str(vr)}
        if v.description:
            attrib["description"] = v.description
        attrib.update(causality=v.causality, variability=v.variability)
        values = {} if v.causality == "output" else {"start": _start(v)}
        if v.unit and v.type == "Real":
            values["unit"] = v.unit
        variables.append(ModelVariable(v.type, attrib, values))
    start, stop, step = iface.default_experiment
    return ModelDescription(
        attributes=dict(attributes), co_simulation=dict(co_simulation), variables=tuple(variables),
        source_files=tuple(source_files),
        log_categories=tuple({"name": n, "description": d} for n, d in log_categories),
        experiment=Experiment(start, stop, step).attributes(),
        dependencies={o: tuple(d) for o, d in iface.dependencies.items()})


# ------------------------------------------------------------------------------ reading

def read(xml: bytes, where: str = "modelDescription.xml") -> ModelDescription:
    """The description pythonfmu or pythonfmu3 wrote (FMI 2.0 or 3.0), as written: of its
    ``ModelStructure`` the outputs' declared dependencies (the serialisers derive the rest).
    Anything else this module cannot carry is refused (:class:`FmuBuildError` naming ``where``
    and the element)."""
    root = ET.fromstring(xml)
    version = root.get("fmiVersion")
    if version not in ("2.0", "3.0"):
        raise FmuBuildError(where, [f"fmiVersion {version!r}: only FMI 2.0 and 3.0 are generated here"])
    attributes = {k: v for k, v in root.attrib.items() if k != "fmiVersion"}
    co_simulation: dict[str, str] = {}
    source_files: tuple[str, ...] = ()
    categories: tuple[dict[str, str], ...] = ()
    experiment = None
    units: tuple[str, ...] = ()
    variables: tuple[ModelVariable, ...] = ()
    structure = None
    problems = []
    for child in root:
        if child.tag == "CoSimulation":
            co_simulation = dict(child.attrib)
            files = [c for c in child if c.tag == "SourceFiles"]
            problems += [f"CoSimulation/{c.tag}" for c in child if c.tag != "SourceFiles"]
            source_files = tuple(str(f.get("name")) for s in files for f in s)
        elif child.tag == "LogCategories":
            categories = tuple(dict(c.attrib) for c in child)
        elif child.tag == "DefaultExperiment":
            experiment = dict(child.attrib)
        elif child.tag == "UnitDefinitions":
            problems += [f"UnitDefinitions/Unit {u.get('name')}/{c.tag}" for u in child for c in u]
            units = tuple(str(u.get("name")) for u in child)
        elif child.tag == "ModelVariables":
            variables = tuple(_read_variable(v, version, problems) for v in child)
        elif child.tag == "ModelStructure":
            kept = ("Outputs", "InitialUnknowns") if version == "2.0" else ("Output", "InitialUnknown")
            problems += [f"ModelStructure/{c.tag}" for c in child if c.tag not in kept]
            structure = child
        else:
            problems.append(child.tag)
    if problems:
        raise FmuBuildError(where, [f"cannot carry {p} of the FMI {version} modelDescription" for p in problems])
    return ModelDescription(attributes, co_simulation, variables, source_files, categories, experiment, units,
                            _read_dependencies(structure, version, variables))


def _read_dependencies(structure: ET.Element | None, version: str,
                       variables: Sequence[ModelVariable]) -> dict[str, tuple[str, ...]]:
    """Output -> the inputs it depends on, of the outputs that declare them (the initial unknowns
    are derived from these and the parameters, :func:`_structure`)."""
    if structure is None:
        return {}
    if version == "2.0":
        by_key = {str(i + 1): v.name for i, v in enumerate(variables)}
        unknowns, key = structure.findall("Outputs/Unknown"), "index"
    else:
        by_key = {str(v.value_reference): v.name for v in variables}
        unknowns, key = structure.findall("Output"), "valueReference"
    return {by_key[str(u.get(key))]: tuple(by_key[d] for d in str(u.get("dependencies")).split())
            for u in unknowns if u.get("dependencies") is not None}


def _read_variable(el: ET.Element, version: str, problems: list[str]) -> ModelVariable:
    if version == "2.0":
        types = list(el)
        if el.tag != "ScalarVariable" or len(types) != 1 or list(types[0]):
            problems.append(f"ModelVariables/{el.tag} {el.get('name')}")
            return ModelVariable("Real", dict(el.attrib))
        return ModelVariable(types[0].tag, dict(el.attrib), dict(types[0].attrib))
    if el.tag not in _FMI2_TYPES or list(el):
        problems.append(f"ModelVariables/{el.tag} {el.get('name')}")
    own = {k: v for k, v in el.attrib.items() if k in _VARIABLE_KEYS}
    values = {k: v for k, v in el.attrib.items() if k not in _VARIABLE_KEYS}
    return ModelVariable(_FMI2_TYPES.get(el.tag, el.tag), own, values)


# ------------------------------------------------------------------------------ declaring

def declare(md: ModelDescription, *, where: str, dependencies: Mapping[str, Sequence[str]] | None = None,
            units: Mapping[str, str] | None = None, experiment: Experiment | None = None,
            description: str | None = None) -> ModelDescription:
    """``md`` with the output ``dependencies`` (output -> input names; ``[]``: none), the
    ``units`` (variable name -> unit, on Reals), the default ``experiment`` and the
    ``description`` given (None: as they are). Raises :class:`FmuBuildError` naming ``where``
    and each unknown output, input or variable."""
    deps = dict(dependencies or {})
    units = dict(units or {})
    problems = _problems(md.variables, deps, units)
    if problems:
        raise FmuBuildError(where, problems)
    variables = tuple(v if v.name not in units else replace(v, values={**v.values, "unit": units[v.name]})
                      for v in md.variables)
    attributes = dict(md.attributes)
    if description is not None:
        attributes["description"] = description
    return replace(md, attributes=attributes, variables=variables,
                   experiment=md.experiment if experiment is None else experiment.attributes(),
                   dependencies={**md.dependencies, **{o: tuple(i) for o, i in deps.items()}})


def _problems(variables: Sequence[ModelVariable], deps: Mapping[str, Sequence[str]],
              units: Mapping[str, str]) -> list[str]:
    """What is wrong with the ``dependencies`` and ``units`` given for these variables."""
    by_name = {v.name: v for v in variables}
    outputs = [v.name for v in variables if v.causality == "output"]
    inputs = [v.name for v in variables if v.causality == "input"]
    problems: list[str] = []
    for out, ins in deps.items():
        if out not in by_name:
            problems.append(f"dependencies: no output {out!r} (outputs: {', '.join(outputs)})")
            continue
        if by_name[out].causality != "output":
            problems.append(f"dependencies: {out!r} has causality {by_name[out].causality!r}, not output")
        if isinstance(ins, str):
            problems.append(f"dependencies[{out!r}] must be a list of input names, not a string")
            continue
        problems += [f"dependencies[{out!r}]: {n!r} is not an input (inputs: {', '.join(inputs) or 'none'})"
                     for n in ins if n not in by_name or by_name[n].causality != "input"]
    for name in units:
        if name not in by_name:
            problems.append(f"units: no variable {name!r}")
        elif by_name[name].type != "Real":
            problems.append(f"units: {name!r} is not a Real variable")
    return problems


# ------------------------------------------------------------------------------ serialising

def serialise(md: ModelDescription, fmi_version: int) -> bytes:
    """``md`` as the modelDescription.xml of FMI ``fmi_version`` (2 or 3)."""
    if fmi_version == 2:
        return fmi2_xml(md)
    if fmi_version == 3:
        return fmi3_xml(md)
    raise FmuBuildError(md.attributes.get("modelName", "?"), [f"fmi_version {fmi_version!r}: 2 or 3"])


def _initial_unknowns(variables: Sequence[ModelVariable]) -> list[ModelVariable]:
    out = []
    for v in variables:
        initial = v.attributes.get("initial") or _INITIAL_DEFAULT.get(
            (v.causality, v.attributes.get("variability", "continuous")))
        if (v.causality == "output" and initial in ("approx", "calculated")) or v.causality == "calculatedParameter":
            out.append(v)
    return out


def _structure(md: ModelDescription, variables: Sequence[ModelVariable], key: dict[str, int]
               ) -> list[tuple[str, ModelVariable, str | None]]:
    """(``Output`` or ``InitialUnknown``, variable, its ``dependencies`` attribute or None), in
    order; ``key``: variable name -> what FMI version's dependencies list (index or value reference)."""
    parameters = [v.name for v in variables if v.causality == "parameter"]

    def deps(v: ModelVariable, extra: Sequence[str]) -> str | None:
        if v.name not in md.dependencies:
            return None
        return " ".join(str(i) for i in sorted({key[n] for n in (*md.dependencies[v.name], *extra)}))

    return ([("Output", v, deps(v, ())) for v in variables if v.causality == "output"]
            + [("InitialUnknown", v, deps(v, parameters)) for v in _initial_unknowns(variables)])


def _root(md: ModelDescription, version: str, variables: Sequence[ModelVariable]) -> ET.Element:
    """The root with ``CoSimulation``, ``UnitDefinitions``, ``LogCategories``, ``DefaultExperiment``."""
    root = ET.Element("fmiModelDescription", {"fmiVersion": version, **md.attributes})
    cs = ET.SubElement(root, "CoSimulation", md.co_simulation)
    if md.source_files:
        files = ET.SubElement(cs, "SourceFiles")
        for name in md.source_files:
            ET.SubElement(files, "File", {"name": name})
    units = sorted(set(md.units) | {v.values["unit"] for v in variables if v.values.get("unit")})
    if units:
        defs = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            ET.SubElement(defs, "Unit", {"name": unit})
    if md.log_categories:
        cats = ET.SubElement(root, "LogCategories")
        for category in md.log_categories:
            ET.SubElement(cats, "Category", category)
    if md.experiment is not None:
        ET.SubElement(root, "DefaultExperiment", md.experiment)
    return root


def _bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def fmi2_xml(md: ModelDescription) -> bytes:
    """The FMI 2.0 modelDescription.xml of ``md`` (``ScalarVariable`` elements, ``Outputs`` and
    ``InitialUnknowns`` of ``Unknown`` elements by 1-based index)."""
    root = _root(md, "2.0", md.variables)
    mv = ET.SubElement(root, "ModelVariables")
    for v in md.variables:
        ET.SubElement(ET.SubElement(mv, "ScalarVariable", v.attributes), v.type, v.values)
    structure = ET.SubElement(root, "ModelStructure")
    index = {v.name: i + 1 for i, v in enumerate(md.variables)}
    groups: dict[str, ET.Element] = {}
    for tag, v, deps in _structure(md, md.variables, index):
        group = groups.get(tag) or groups.setdefault(tag, ET.SubElement(structure, f"{tag}s"))
        ET.SubElement(group, "Unknown", {"index": str(index[v.name]), **({} if deps is None else {"dependencies": deps})})
    return _bytes(root)


def fmi3_xml(md: ModelDescription) -> bytes:
    """The FMI 3.0 modelDescription.xml of ``md`` (``Float64``, ``Int32``, ``Boolean`` elements;
    ``Output`` and ``InitialUnknown`` by value reference), with the independent variable
    ``time`` first if ``md`` has none. FMI 2.0's ``SourceFiles`` are refused (FMI 3.0 declares
    sources in ``sources/buildDescription.xml``)."""
    if md.source_files:
        raise FmuBuildError(md.attributes.get("modelName", "?"), ["FMI 3.0 has no SourceFiles in the "
                                                                  "modelDescription (use buildDescription.xml)"])
    variables = list(md.variables)
    if not any(v.causality == "independent" for v in variables):
        if any(v.name == "time" for v in variables):
            raise FmuBuildError(md.attributes.get("modelName", "?"),
                                ["a variable is named 'time', the name of the independent variable"])
        free = max((v.value_reference for v in variables), default=-1) + 1
        variables.insert(0, ModelVariable("Real", {
            "name": "time", "valueReference": str(free), "description": "simulation time",
            "causality": "independent", "variability": "continuous"}, {"unit": "s"}))
    unsupported = sorted({v.type for v in variables} - set(FMI3_TYPES))
    if unsupported:
        raise FmuBuildError(md.attributes.get("modelName", "?"),
                            [f"type {', '.join(unsupported)} has no FMI 3.0 mapping here (supported: "
                             f"{', '.join(FMI3_TYPES)})"])
    root = _root(md, "3.0", variables)
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        ET.SubElement(mv, FMI3_TYPES[v.type], {**v.attributes, **v.values})
    structure = ET.SubElement(root, "ModelStructure")
    vr = {v.name: v.value_reference for v in variables}
    for tag, v, deps in _structure(md, variables, vr):
        ET.SubElement(structure, tag, {"valueReference": str(vr[v.name]),
                                       **({} if deps is None else {"dependencies": deps})})
    return _bytes(root)
