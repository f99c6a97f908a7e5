"""Can FMU B replace FMU A in the shipped systems? What ``rapm-cosim check-swap`` runs.

:func:`check_swap` reads both model descriptions with ``fmpy.read_model_description``
(no FMU is instantiated), finds which component of the shipped systems A is
(:mod:`rapm_cosim.systems`: by A's model name, else B's, else the one component whose
connected ports A all has, or ``component=``), and compares:

* **ports** (inputs, outputs, parameters): name, causality, type, variability, unit,
  start value, and for outputs the declared dependencies on inputs
  (``ModelStructure/Outputs``; no ``dependencies`` attribute means every input);
* **capability flags** of the ``CoSimulation`` element (``canGetAndSetFMUstate``,
  ``canSerializeFMUstate``, ``canHandleVariableCommunicationStepSize``,
  ``needsExecutionTool``, ``canBeInstantiatedOnlyOncePerProcess``, ...), whether there is
  a ``CoSimulation`` / ``ModelExchange`` interface, the FMI version, the model name;
* the **default experiment**.

Every difference is a :class:`Difference` with a ``severity``:

* ``blocking``: B cannot replace A in the shipped systems as they are. A port of A that a
  shipped system connects is missing from B (and no rename is found), has another
  causality or type, or a unit that does not convert linearly (or that the unit table does
  not know, so nothing can be proven); a B output declares a dependency on an input that
  A's does not, and that dependency closes an algebraic loop through the shipped
  connections; B has no co-simulation interface, is not FMI 2.0, or its model description
  does not validate (the master reads it with validation on); a parameter that the
  scenarios bind exists in B with another type or a causality that cannot be set.
* ``warning``: a parameter bound by the scenarios is missing from B: the master skips it
  with a warning when B is swapped in (``rapm-cosim run --fmu``), and
  :func:`write_mapping` leaves it out, so B runs with its own value.
* ``note``: everything else (an unconnected port missing or added, a renamed port, a unit
  converted by a factor, another start value, variability, dependencies that close no
  loop, a changed Gauss-Seidel step order, capability flags, default experiment, model
  name).

**Renamed ports.** The mapping from A's ports to B's is built in this order:

1. ``renames={"a": "b"}`` (``--rename a=b``) given by the user;
2. the same name in B;
3. the one B port, not already taken and not named like a port of A, with the same
   causality, the same type, a unit of the same dimension (or no unit on one side), whose
   *normalised* name equals A's: lower case, a trailing ``_<unit>`` suffix equal to the
   port's own unit dropped (``x_mm`` with unit ``mm``), and every character other than a
   letter or digit removed (``v_x``, ``VX``, ``Vx`` and ``vx`` are the same). Two or more such
   candidates are ambiguous: no mapping, the candidates are listed.

A B port that is only *similar* (difflib ratio >= 0.8 of the normalised names, a unique best)
is shown as a suggestion ("did you mean ...? confirm with --rename") but never taken
automatically, so a missing connected port stays blocking until the user confirms it.

**Units** (FMI notation: ``.`` multiplies, one ``/``, integer exponents after the symbol:
``N.m.s/rad``, ``m/s2``, ``kg.m2``, ``1/s``). A unit's factor and offset to SI come from the
FMU's own ``UnitDefinitions/Unit/BaseUnit`` when it declares one, else from a small table:
the symbols ``m g s A K mol cd rad N Hz J W Pa``, with the prefixes ``n u µ m c d k M G``, plus
``deg`` (°), ``rev``, ``rpm``, ``min``, ``h``, ``in``, ``ft``, ``lb``, ``lbf`` and the affine
temperatures ``degC`` (°C) and ``degF``. The angle (rad) is a dimension of its own, as in
FMI's BaseUnit, so ``rad/s`` does not convert to ``Hz``. Two units convert when their
dimensions are equal; the conversion along a connection is the SSP
``LinearTransformation`` ``end = factor * start + offset`` from the start connector's unit
to the end connector's: a B output ``x`` in ``mm`` feeding an input in ``m`` gets factor
0.001, an input ``tau`` in ``N.mm`` fed from ``N.m`` gets factor 1000.

:func:`write_mapping` writes a shipped system with B in place of A: B's connectors, the
connections renamed and carrying the transformations, and the scenario's parameter bindings
renamed (values converted) or left out where B lacks them. The master applies a
connection's ``LinearTransformation`` to the value it sets
(:mod:`rapm_cosim.master.plan` builds ``Link.factor``/``offset``,
:mod:`rapm_cosim.master.cosim` sets ``factor * value + offset``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import RapmError
from .fmi_interface import INTERFACES
from .master.ssp import (KINDS, TYPES, Connection, Connector, LinearTransformation, Parameter, SystemDescription,
                         write_ssd)
from .scenarios import SCENARIOS
from .systems import SYSTEMS, scenario_parameters, shipped_system

__all__ = [
    "Difference",
    "FmuInfo",
    "Port",
    "PortMapping",
    "SwapArgumentError",
    "SwapReport",
    "check_swap",
    "parse_renames",
    "parse_unit",
    "read_fmu",
    "unit_transformation",
    "write_mapping",
]

#: the component of the shipped systems -> the model name of its FMU (controller: per system)
COMPONENT_MODELS = {"trajectory": ("RoseTrajectory",), "controller": tuple(SYSTEMS.values()),
                    "plant": ("RapmPlant",)}
#: the CoSimulation flags compared (FMI 2.0)
CAPABILITIES = (
    "needsExecutionTool", "canHandleVariableCommunicationStepSize", "canInterpolateInputs",
    "maxOutputDerivativeOrder", "canRunAsynchronuously", "canBeInstantiatedOnlyOncePerProcess",
    "canNotUseMemoryManagementFunctions", "canGetAndSetFMUstate", "canSerializeFMUstate",
    "providesDirectionalDerivative",
)
_WHY_CAPABILITY = {
    "needsExecutionTool": "the master starts no execution tool: the tool must already be running",
    "canBeInstantiatedOnlyOncePerProcess": "each run instantiates it once, but several runs in one process "
                                           "(rapm-cosim paper) instantiate it again",
    "canHandleVariableCommunicationStepSize": "the master uses a fixed step",
    "canGetAndSetFMUstate": "the master does not save states during a run",
    "canSerializeFMUstate": "the master does not serialize states during a run",
}
SIMILARITY = 0.8


class SwapArgumentError(RapmError, ValueError):
    """A bad argument or an unreadable FMU (the CLI exits with 2)."""


# --------------------------------------------------------------------------------------
# units
# --------------------------------------------------------------------------------------

#: exponents of (kg, m, s, A, K, mol, cd, rad), the order of FMI 2.0's BaseUnit
DIMENSIONS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
Dims = tuple[int, ...]


def _d(**exps: int) -> Dims:
    return tuple(exps.get(k, 0) for k in DIMENSIONS)


_SYMBOLS: dict[str, tuple[float, Dims]] = {
    "m": (1.0, _d(m=1)), "g": (1e-3, _d(kg=1)), "s": (1.0, _d(s=1)), "A": (1.0, _d(A=1)),
    "K": (1.0, _d(K=1)), "mol": (1.0, _d(mol=1)), "cd": (1.0, _d(cd=1)), "rad": (1.0, _d(rad=1)),
    "N": (1.0, _d(kg=1, m=1, s=-2)), "Hz": (1.0, _d(s=-1)), "J": (1.0, _d(kg=1, m=2, s=-2)),
    "W": (1.0, _d(kg=1, m=2, s=-3)), "Pa": (1.0, _d(kg=1, m=-1, s=-2)),
    "deg": (math.pi / 180, _d(rad=1)), "°": (math.pi / 180, _d(rad=1)), "rev": (2 * math.pi, _d(rad=1)),
    "rpm": (2 * math.pi / 60, _d(rad=1, s=-1)), "min": (60.0, _d(s=1)), "h": (3600.0, _d(s=1)),
    "in": (0.0254, _d(m=1)), "ft": (0.3048, _d(m=1)), "lb": (0.45359237, _d(kg=1)),
    "lbf": (4.4482216152605, _d(kg=1, m=1, s=-2)),
}
_PREFIXES = {"n": 1e-9, "u": 1e-6, "µ": 1e-6, "m": 1e-3, "c": 1e-2, "d": 1e-1, "k": 1e3, "M": 1e6, "G": 1e9}
_PREFIXABLE = ("m", "g", "s", "A", "K", "mol", "rad", "N", "Hz", "J", "W", "Pa")
#: units with an offset (value_SI = factor * value + offset), only on their own
_AFFINE = {"degC": (1.0, 273.15), "°C": (1.0, 273.15), "degF": (5 / 9, 273.15 - 32 * 5 / 9)}
_TOKEN = re.compile(r"([^\d^\-+]+)\^?([-+]?\d+)?")


def _symbol(sym: str) -> tuple[float, Dims] | None:
    if sym in _SYMBOLS:
        return _SYMBOLS[sym]
    for prefix, scale in _PREFIXES.items():
        base = sym[len(prefix):]
        if sym.startswith(prefix) and base in _PREFIXABLE:
            f, d = _SYMBOLS[base]
            return scale * f, d
    return None


UnitDefs = Mapping[str, tuple[float, float, Dims]]


def parse_unit(unit: str | None, definitions: UnitDefs | None = None) -> tuple[float, float, Dims] | None:
    """``(factor, offset, dimensions)`` with ``value_SI = factor * value + offset``, or None if
    the unit is not understood. ``definitions`` (an FMU's BaseUnits) take precedence."""
    if unit is None:
        return None
    text = unit.strip()
    if definitions and text in definitions:
        return definitions[text]
    if text in ("", "1", "-"):
        return 1.0, 0.0, _d()
    if text in _AFFINE:
        f, o = _AFFINE[text]
        return f, o, _d(K=1)
    num, slash, den = text.partition("/")
    if "/" in den or (slash and not den):
        return None
    factor, dims = 1.0, [0] * len(DIMENSIONS)
    for part, sign in ((num, 1), (den, -1)):
        if not part or part == "1":
            continue
        for tok in re.split(r"[.*·]", part):
            m = _TOKEN.fullmatch(tok)
            if m is None:
                return None
            found = _symbol(m.group(1))
            if found is None:
                return None
            exp = sign * int(m.group(2) or 1)
            factor *= found[0] ** exp
            dims = [a + exp * b for a, b in zip(dims, found[1])]
    return factor, 0.0, tuple(dims)


def _clean(x: float) -> float:
    """Round away the last-bit noise of products of decimal factors (1000/0.001 ->
    1000.0), leaving other values (180/pi) as they are."""
    r = float(f"{x:.12g}")
    return r if abs(r - x) <= 4 * math.ulp(x) else x


@dataclass(frozen=True)
class UnitCheck:
    """How a value in ``source`` converts to ``target``: ``status`` is ``same`` (equal
    strings), ``unspecified`` (a side declares no unit), ``equivalent`` (factor 1, offset 0),
    ``linear`` (``transformation``), ``incompatible`` (other dimensions) or ``unknown``."""

    status: str
    transformation: LinearTransformation | None = None


def unit_transformation(source: str | None, target: str | None, source_defs: UnitDefs | None = None,
                        target_defs: UnitDefs | None = None) -> UnitCheck:
    """The conversion of a value in unit ``source`` to unit ``target``
    (``target_value = factor * source_value + offset``)."""
    if source == target:
        return UnitCheck("same")
    if not source or not target:
        return UnitCheck("unspecified")
    s, t = parse_unit(source, source_defs), parse_unit(target, target_defs)
    if s is None or t is None:
        return UnitCheck("unknown")
    if s[2] != t[2]:
        return UnitCheck("incompatible")
    factor = _clean(s[0] / t[0])
    offset = _clean((s[1] - t[1]) / t[0])
    if factor == 1.0 and offset == 0.0:
        return UnitCheck("equivalent")
    return UnitCheck("linear", LinearTransformation(factor, offset))


def _describe_tr(tr: LinearTransformation | None) -> str:
    if tr is None:
        return "factor 1"
    text = f"factor {tr.factor!r}"
    return text + (f", offset {tr.offset!r}" if tr.offset else "")


# --------------------------------------------------------------------------------------
# reading an FMU
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Port:
    """One variable of an FMU. ``depends``: for an output, the inputs it depends on (None:
    the attribute is absent, so every input)."""

    name: str
    causality: str
    type: str
    variability: str | None
    unit: str | None
    start: str | None
    depends: tuple[str, ...] | None = None


@dataclass(frozen=True)
class FmuInfo:
    """What the check needs of one FMU's model description."""

    path: Path
    fmi_version: str
    model_name: str
    co_simulation: dict[str, Any] | None  # capability flags; None: no CoSimulation element
    model_exchange: bool
    default_experiment: dict[str, str | None]
    ports: dict[str, Port]
    units: dict[str, tuple[float, float, Dims]]
    validation_error: str | None = None

    def inputs(self) -> tuple[str, ...]:
        return tuple(n for n, p in self.ports.items() if p.causality == "input")

    def deps(self, output: str) -> frozenset[str]:
        """The inputs ``output`` depends on (every input if undeclared)."""
        d = self.ports[output].depends
        return frozenset(self.inputs() if d is None else d)


def read_fmu(path: str | Path) -> FmuInfo:
    """Read an FMU's model description (SwapArgumentError naming the file if it cannot)."""
    from fmpy import read_model_description  # noqa: PLC0415

    path = Path(path)
    if not path.exists():
        raise SwapArgumentError(f"{path}: no such file")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001  (fmpy and zipfile raise many kinds)
        raise SwapArgumentError(f"{path}: cannot read an FMI model description from it: {exc}") from None
    error = None
    try:
        read_model_description(str(path), validate=True)
    except Exception as exc:  # noqa: BLE001
        error = str(exc)
    cs = None
    if md.coSimulation is not None:
        cs = {k: getattr(md.coSimulation, k, None) for k in CAPABILITIES}
    de = md.defaultExperiment
    experiment = {k: (None if de is None else getattr(de, k, None))
                  for k in ("startTime", "stopTime", "tolerance", "stepSize")}
    declared = {u.variable.name: u.dependencies for u in md.outputs}
    ports: dict[str, Port] = {}
    for v in md.modelVariables:
        depends = None
        if v.causality == "output":
            deps = declared.get(v.name)
            depends = None if deps is None else tuple(d.name for d in deps if d.causality == "input")
        start = None if v.start is None else str(v.start)
        ports[v.name] = Port(v.name, v.causality, v.type, v.variability, v.unit, start, depends)
    units = {}
    for u in md.unitDefinitions or ():
        b = u.baseUnit
        if b is not None:
            units[u.name] = (float(b.factor), float(b.offset), tuple(int(getattr(b, k)) for k in DIMENSIONS))
    return FmuInfo(path=path, fmi_version=str(md.fmiVersion), model_name=str(md.modelName), co_simulation=cs,
                   model_exchange=md.modelExchange is not None, default_experiment=experiment, ports=ports,
                   units=units, validation_error=error)


# --------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------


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
    Raises :class:`SwapArgumentError` for unreadable files and bad arguments."""
    a, b = read_fmu(a_path), read_fmu(b_path)
    comp, systems = _identify(a, b, component)
    connected = _connected_ports(comp, systems)
    bound = _bound_parameters(comp)
    report = SwapReport(a=a, b=b, component=comp, systems=systems, connected=connected, bound_parameters=bound)
    diffs = report.differences

    def add(kind: str, port: str | None, av: Any, bv: Any, sev: str, msg: str) -> None:
        diffs.append(Difference(kind, port, av, bv, sev, msg))

    # ---- interface, version, flags, experiment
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

    # ---- the mapping A port -> B port
    ref = _reference_ports(a, comp, systems)
    renames = dict(renames or {})
    for an, bn in renames.items():
        if an not in ref:
            raise SwapArgumentError(f"--rename {an}={bn}: A ({a.path}) has no port {an!r}")
        if bn not in b.ports:
            raise SwapArgumentError(f"--rename {an}={bn}: B ({b.path}) has no port {bn!r}")
    targets = list(renames.values())
    for bn in set(targets):
        if targets.count(bn) > 1:
            raise SwapArgumentError(f"--rename: B's port {bn!r} is the target of several renames")
    order = ([n for n in connected] + [n for n in bound if n not in connected]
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

    # ---- per port of A
    for n in order:
        pa = ref[n]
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
                continue
            hint = ""
            if n in ambiguous:
                hint = f"; several B ports could be it: {', '.join(ambiguous[n])} (choose with --rename {n}=NAME)"
            elif n in suggested:
                hint = f"; did you mean {suggested[n]!r}? confirm with --rename {n}={suggested[n]}"
            add("missing-port", n, _port_kind(pa), None, sev,
                f"{_port_kind(pa)} {n!r}{where}: B has no such port{hint}")
            continue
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
                    f"{label}: start value {shown} (A) vs {pb.start}{' ' + pb.unit if tr else ''} (B)"
                    + ("; the scenarios bind it" if is_bound else ""))
        report.mapping[n] = PortMapping(n, bn, pa.causality, pa.unit, pb.unit, tr, reason, is_conn)

    # ---- B's ports that are none of A's
    mapped_b = {m.b_port for m in report.mapping.values()}
    for bn, pb in b.ports.items():
        if bn in mapped_b or pb.causality not in ("input", "output", "parameter"):
            continue
        extra = (f"; unconnected in the shipped systems, it keeps its start value {pb.start}"
                 if pb.causality == "input" else "")
        add("extra-port", bn, None, pb.causality, "note", f"B has an extra {pb.causality} {bn!r}{extra}")

    # ---- dependencies of outputs, algebraic loops, step order
    _check_dependencies(report, add)
    return report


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
    for c in sd.connections:
        s, e = c.start_connector, c.end_connector
        if c.start_element == comp:
            if use_b and s not in rename:
                continue
            s = rename.get(s, s) if use_b else s
        if c.end_element == comp:
            if use_b and e not in rename:
                continue
            e = rename.get(e, e) if use_b else e
        conns.append((c.start_element, s, c.end_element, e))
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
    from .master.plan import gauss_seidel_order  # noqa: PLC0415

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
                ft = bool(deps.get(se, {}).get(sc))
                edges.add((se, ee) if ft else (ee, se))
            orders.append(gauss_seidel_order(list(_shipped(system).component_names), edges)[0])
        if orders[0] != orders[1]:
            add("step-order", None, orders[0], orders[1], "note",
                f"{system}: the Gauss-Seidel step order changes from {', '.join(orders[0])} (A) to "
                f"{', '.join(orders[1])} (B), because B declares other output dependencies: "
                f"the Gauss-Seidel results change (Jacobi steps all components from the same values)")


# --------------------------------------------------------------------------------------
# writing the mapped system
# --------------------------------------------------------------------------------------


def _rel(target: Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(target.resolve(), base.resolve())).as_posix()
    except ValueError:  # another drive
        return target.resolve().as_uri()


def write_mapping(report: SwapReport, path: str | Path, *, system: str | None = None, scenario: str = "nominal",
                  fmu_dir: str | Path | None = None) -> Path:
    """Write shipped ``system`` (default: the first of ``report.systems``) with the scenario's
    parameters, B in place of A, the connections renamed and carrying the unit
    transformations, as an ``.ssd`` at ``path``. The other components' FMUs are taken from
    ``fmu_dir`` (default: A's folder); sources are written relative to the ``.ssd``."""
    if not report.ok:
        raise SwapArgumentError(f"B ({report.b.path}) cannot replace A: no mapping written "
                                f"({len(report.blocking)} blocking differences)")
    system = system or report.systems[0]
    if system not in report.systems:
        raise SwapArgumentError(f"--system {system!r}: component {report.component!r} with A's model "
                                f"{report.a.model_name!r} is in {', '.join(report.systems)}")
    if scenario not in SCENARIOS:
        raise SwapArgumentError(f"--scenario {scenario!r}: expected one of {', '.join(SCENARIOS)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else report.a.path.resolve().parent
    base = shipped_system(system, fmu_dir.resolve(), scenario)
    comp, b = report.component, report.b
    mapping = report.mapping
    components = []
    for c in base.components:
        if c.name != comp:
            components.append(dataclasses.replace(c, source=_rel(Path(c.source), path.parent)))
            continue
        connectors = tuple(Connector(p.name, p.causality, p.type, p.unit if p.type == "Real" else None)
                           for p in b.ports.values() if p.causality in KINDS and p.type in TYPES)
        bindings = []
        for binding in c.parameter_bindings:
            params = []
            for p in binding.parameters:
                m = mapping.get(p.name)
                if m is None:
                    continue  # B lacks it: the report warns
                value = p.value
                if m.transformation is not None and p.type == "Real":
                    value = m.transformation.factor * float(value) + m.transformation.offset
                params.append(Parameter(m.b_port, b.ports[m.b_port].type, value))
            bindings.append(dataclasses.replace(binding, parameters=tuple(params)))
        components.append(dataclasses.replace(c, source=_rel(b.path, path.parent), connectors=connectors,
                                              parameter_bindings=tuple(bindings)))
    others = {c.name: c for c in base.components}
    connections = []
    for c in base.connections:
        s, e = c.start_connector, c.end_connector
        s_unit = others[c.start_element].connector(s).unit if others[c.start_element].connector(s) else None
        e_unit = others[c.end_element].connector(e).unit if others[c.end_element].connector(e) else None
        if c.start_element == comp:
            s = mapping[s].b_port
            s_unit = b.ports[s].unit or s_unit
        if c.end_element == comp:
            e = mapping[e].b_port
            e_unit = b.ports[e].unit or e_unit
        uc = unit_transformation(s_unit, e_unit, b.units if c.start_element == comp else None,
                                 b.units if c.end_element == comp else None)
        connections.append(Connection(c.start_element, s, c.end_element, e, uc.transformation))
    new = dataclasses.replace(base, components=tuple(components), connections=tuple(connections))
    return write_ssd(new, path)
