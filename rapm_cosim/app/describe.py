"""What a component takes and gives: its ports and parameters with units, defaults and ranges
(``rapm-cosim describe``), and parameter values given with a unit (``--param
plant.m_payload=500 g``) converted to the unit the parameter takes.

A component is named as the shipped systems name theirs (``plant``, ``trajectory``), by a
controller's name (``ctc``, ``rafsmsc``, ``rafsmsc-sampled``, ...: the controller with that
name's default gains), or given as any ``.fmu`` file (read with fmpy). Values are SI unless a
unit is given; a unit converts through the master's unit table
(:mod:`rapm_cosim.master.units`: ``g``, ``mm``, ``deg``, ``N.mm``, ``ms``, ...) to the unit the
parameter declares, and a unit of another dimension, or one on a parameter without a unit,
is refused naming the unit the parameter takes.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.common.validation import finite_or_none


@dataclass(frozen=True)
class Port:
    """One variable of a component: ``causality`` is ``input``, ``output`` or ``parameter``;
    ``unit`` None for none; ``minimum``/``maximum`` the declared range (None: unbounded)."""

    name: str
    causality: str
    type: str
    unit: str | None
    start: Any
    minimum: float | None = None
    maximum: float | None = None
    description: str = ""

    @property
    def range(self) -> str:
        """``[min, max]`` as text, ``-`` when neither bound is declared."""
        if self.minimum is None and self.maximum is None:
            return "-"
        lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
        hi = "inf" if self.maximum is None else f"{self.maximum:g}"
        return f"[{lo}, {hi}]"


def component_fmu(sys_desc: Any, comp: Any, fmus: Mapping[str, str], built: bool = True) -> Path | None:
    """The FMU file ``comp`` will run, when it can be read before the run: the one swapped
    in, or the one the system names when it is a local file (inside the ``.ssd``'s folder,
    or, with ``built``, an absolute path of a system built in memory); None otherwise (an FMU
    inside an ``.ssp``, or a path the master refuses and reports)."""
    path: Path | None = None
    if comp.name in fmus:
        path = Path(fmus[comp.name])
    elif getattr(sys_desc, "archive_dir", None) is None and getattr(sys_desc, "origin", None) is not None:
        from rapm_cosim.master.errors import SspError
        from rapm_cosim.master.ssp.sources import contained_source

        try:  # only a file inside the .ssd's folder is read (the master refuses the others)
            path = contained_source(str(comp.source), Path(sys_desc.origin).parent, str(sys_desc.origin), "source")
        except SspError:
            path = None
    elif built and getattr(sys_desc, "origin", None) is None and Path(str(comp.source)).is_absolute():
        path = Path(str(comp.source))
    return path if path is not None and path.is_file() else None


#: the shipped components by the names the systems give them
SHIPPED = ("plant", "trajectory")


def _interface_ports(iface: Any, starts: Mapping[str, Any] | None = None) -> list[Port]:
    return [Port(v.name, v.causality, v.type, v.unit, (starts or {}).get(v.name, v.start), None, None, v.description)
            for v in iface.variables]



def fmu_ports(path: Path | str) -> list[Port]:
    """The inputs, outputs and parameters of an FMU file (FMI 2.0 or 3.0), from its model
    description: unit and range its own or its declared type's. The archive is checked
    against the reading limits first (:func:`rapm_cosim.master.ssp.sources.check_fmu`:
    :class:`~rapm_cosim.common.errors.LimitError` for a zip bomb), as the master does."""
    md = _model_description(path)
    out = []
    for v in md.modelVariables:
        if v.causality not in ("input", "output", "parameter", "structuralParameter"):
            continue
        declared = getattr(v, "declaredType", None)

        def own(attr: str, v: Any = v, declared: Any = declared) -> Any:
            value = getattr(v, attr, None)
            return value if value is not None else getattr(declared, attr, None)

        vtype = {"Float64": "Real", "Float32": "Real", "Int32": "Integer", "Int64": "Integer"}.get(v.type, v.type)
        out.append(Port(v.name, "parameter" if v.causality == "structuralParameter" else v.causality, vtype,
                        own("unit") or None, v.start, finite_or_none(own("min")), finite_or_none(own("max")),
                        v.description or ""))
    return out


def _model_description(path: Path | str) -> Any:
    """The model description of the FMU ``path``: the validated one the planner reads (one
    read of the file serves both), else, for an FMU that fails validation, as written."""
    from rapm_cosim.master.model_descriptions import read_unvalidated, read_validated
    from rapm_cosim.master.ssp.sources import check_fmu

    check_fmu(path)
    try:
        return read_validated(path)
    except Exception:  # described all the same; the master reports what is wrong
        return read_unvalidated(path)


def component_ports(target: str) -> tuple[str, list[Port]]:
    """(what ``target`` is, its ports): a shipped component (:data:`SHIPPED`), a controller's
    name, or an ``.fmu`` file.

    Raises
    ------
    ParameterError
        ``target`` is none of those (with a "did you mean").
    """
    from rapm_cosim.common.validation import did_you_mean
    from rapm_cosim.control.registry import CONTROLLERS, controller_law, default_gain_parameters
    from rapm_cosim.fmu.interface import LAW_INTERFACES, PLANT, TRAJECTORY

    if target in SHIPPED:
        iface = PLANT if target == "plant" else TRAJECTORY
        return f"{target}: {iface.model_name}.fmu, {iface.description}", _interface_ports(iface)
    if target in CONTROLLERS:
        iface = LAW_INTERFACES[controller_law(target)]
        starts = {**iface.defaults(), **default_gain_parameters(target)}
        return (f"controller {target}: {iface.model_name}.fmu, {CONTROLLERS[target][2]}",
                _interface_ports(iface, starts))
    path = Path(target)
    if path.suffix.lower() == ".fmu":
        if not path.is_file():
            raise ParameterError("FMU", target, "an existing .fmu file")
        try:
            md = _model_description(path)
        except (OSError, zipfile.BadZipFile) as exc:
            raise ParameterError("FMU", target, f"an FMU (a zip archive with a modelDescription.xml): {exc}") from None
        return f"{path}: {md.modelName} (FMI {md.fmiVersion}){': ' + md.description if md.description else ''}", \
            fmu_ports(path)
    names = [*SHIPPED, *CONTROLLERS]
    if target == "controller":
        raise ParameterError("COMPONENT", target, f"a controller's name: one of {', '.join(CONTROLLERS)}")
    raise ParameterError("COMPONENT", target, f"one of {', '.join(names)}, or an .fmu file"
                                              f"{did_you_mean(target, names)}")


def describe_text(target: str) -> str:
    """The text ``rapm-cosim describe TARGET`` prints: one table per causality."""
    head, ports = component_ports(target)
    lines = [head, "values are SI; --param takes a unit too (plant.m_payload=500 g)"]
    for causality in ("parameter", "input", "output"):
        rows = [p for p in ports if p.causality == causality]
        if not rows:
            continue
        lines += ["", f"{causality}s ({len(rows)}):", "| name | type | unit | default | range | description |",
                  "| --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {p.name} | {p.type} | {p.unit or '-'} | {_start(p.start)} | {p.range} | {p.description} |"
                  for p in rows]
    return "\n".join(lines)


def _start(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, str) and not isinstance(value, bool):
        try:
            return f"{float(value):g}"
        except ValueError:
            return value
    return f"{value:g}" if isinstance(value, float) else str(value)


# ----------------------------------------------------------------------- values with a unit


_WITH_UNIT = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s.+-].*?)\s*")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def value_in_unit(key: str, value: Any, port: Port | None) -> Any:
    """``value`` for parameter ``key`` (``port``, None: unknown) in the unit the parameter
    takes: a number unchanged (SI), ``"500 g"`` converted (0.5 for a parameter in kg).

    Raises
    ------
    ParameterError
        A unit the table does not know, of another dimension than the parameter's, on a
        parameter without a unit, or text that is no number for a Real parameter: the
        message names the unit the parameter takes.
    """
    from rapm_cosim.master.units import clean_factor, parse_unit

    if not isinstance(value, str) or port is None or port.type != "Real" or _is_number(value.strip()):
        return value
    takes = f"{key} takes {port.unit}" if port.unit else f"{key} has no unit"
    example = f"'1 {port.unit}'" if port.unit else "a plain number"
    found = _WITH_UNIT.fullmatch(value)
    if found is None:
        raise ParameterError(key, value, f"a Real value in SI units ({takes}), or a number and a unit ({example})")
    number, unit = float(found.group(1)), found.group(2)
    if not port.unit:
        raise ParameterError(key, value, f"a plain number: {takes}")
    given, wanted = parse_unit(unit), parse_unit(port.unit)
    if given is None:
        raise ParameterError(key, value, f"a unit the unit table knows ({takes}: e.g. {example})")
    if wanted is None:
        raise ParameterError(key, value, f"a number in {port.unit}, without a unit ({port.unit} is not in the "
                                         "unit table, so no unit converts to it)")
    if given[2] != wanted[2]:
        raise ParameterError(key, value, f"a value in {port.unit} or a unit of the same dimension ({takes})")
    return clean_factor((given[0] * number + given[1] - wanted[1]) / wanted[0])


def with_units(params: Mapping[str, Any], port_of: Callable[[str], Port | None]) -> dict[str, Any]:
    """``params`` with every value given with a unit converted (:func:`value_in_unit`);
    ``port_of(key)`` finds the parameter (None: left to the checks that follow)."""
    return {key: value_in_unit(key, value, port_of(key)) for key, value in params.items()}


def shipped_port_finder(controllers: Iterable[str]) -> Callable[[str], Port | None]:
    """``port_of`` for the in-process runs of ``controllers`` (simulate, compare): the
    ``plant.``, ``trajectory.`` and ``controller.`` parameters of the shipped interfaces."""
    table: dict[str, dict[str, Port]] = {name: {p.name: p for p in component_ports(name)[1]} for name in SHIPPED}
    table["controller"] = {}
    for c in controllers:
        for p in component_ports(c)[1]:
            table["controller"].setdefault(p.name, p)

    def port_of(key: str) -> Port | None:
        comp, _, var = str(key).partition(".")
        return table.get(comp, {}).get(var)

    return port_of


def system_port_finder(sys_desc: Any, fmus: Mapping[str, str]) -> Callable[[str], Port | None]:
    """``port_of`` for a system's ``component.variable`` names: the ports of the FMU each
    component runs (read with fmpy when the file can be read before the run, else the
    shipped interface its file name stands for; None when neither is known)."""
    from rapm_cosim.fmu.components import BY_MODEL_NAME

    cache: dict[str, dict[str, Port]] = {}

    def ports(name: str) -> dict[str, Port]:
        if name not in cache:
            comp = next((c for c in sys_desc.components if c.name == name), None)
            found: list[Port] = []
            if comp is not None:
                path = component_fmu(sys_desc, comp, fmus)
                model = BY_MODEL_NAME.get(Path(str(comp.source)).stem)
                if path is not None:
                    try:
                        found = fmu_ports(path)
                    except Exception:  # an FMU fmpy cannot read: the master reports it
                        found = []
                elif model is not None and name not in fmus:
                    found = _interface_ports(model.interface)
            cache[name] = {p.name: p for p in found}
        return cache[name]

    def port_of(key: str) -> Port | None:
        split = sys_desc.split_name(key)
        return None if split is None else ports(split[0]).get(split[1])

    return port_of
