"""The planner's parameter phase: the system's bindings and the run's overrides bound
to the FMU variables, coerced to their types and converted to their units; once the
experiment is known, the values set are checked against the ranges their FMUs declare and
the run's component checks (``RunOptions.component_checks``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from rapm_cosim.common.component_checks import PlannedComponent
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.common.validation import finite_or_none
from rapm_cosim.master.fmi3 import FMI3_ONLY, INTEGER_RANGES, coerce_fmi3, fixed_shape, unsupported_reason
from rapm_cosim.master.model_descriptions import duplicate_names
from rapm_cosim.master.plan_state import PlannerState, _enum_name, _hint, _names
from rapm_cosim.master.plan_types import FLOAT_TYPES, SETTABLE, variable_unit
from rapm_cosim.master.ssp import Parameter, Value, ValueCoercionError, coerce_value
from rapm_cosim.master.units import unit_transformation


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


class ParameterPhase(PlannerState):
    """Phase 5 of the planner."""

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

    def check_values(self) -> None:
        """The values the run sets, refused by the range their FMU declares or by the check
        of their component (``RunOptions.component_checks``, by the FMU's ``modelName``),
        which sees them as the FMU will get them, with the step; only once the step is known."""
        if self.step is None or not math.isfinite(self.step) or self.step <= 0:
            return
        for cname in self.names:
            cp = self.plans.get(cname)
            if cp is None:
                continue
            check = self.options.component_checks.get(str(cp.model_description.modelName))
            if check is not None:
                planned = PlannedComponent(
                    cname, str(cp.model_description.modelName),
                    {cp.set_names[(vr, vtype)]: value for vr, vtype, value in cp.parameters},
                    float(self.step), self.options.step_size is not None)
                self.refused.extend(check(planned))
        refused = {p.field for p in self.refused}
        for cname in self.names:
            cp = self.plans.get(cname)
            if cp is None:
                continue
            by_ref = {(v.valueReference, v.type): v for v in cp.model_description.modelVariables}
            for vr, vtype, value in cp.parameters:
                v = by_ref.get((vr, vtype))
                problem = None if v is None else _range_problem(f"{cname}.{v.name}", value, v)
                if problem is not None and problem.field not in refused:
                    self.refused.append(problem)



def _range_problem(name: str, value: Any, v: Any) -> ParameterError | None:
    """The refusal of a number outside the [min, max] the FMU declares for ``v`` (its own, else
    its declared type's; None: inside, not a number, or no range declared)."""
    if v.type not in (*FLOAT_TYPES, *INTEGER_RANGES) or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    declared = getattr(v, "declaredType", None)
    lo = finite_or_none(v.min if v.min is not None else getattr(declared, "min", None))
    hi = finite_or_none(v.max if v.max is not None else getattr(declared, "max", None))
    if (lo is not None and number < lo) or (hi is not None and number > hi):
        shown = f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
        unit = variable_unit(v)
        return ParameterError(name, value, f"a value in {shown}{' ' + unit if unit else ''}, the range its FMU declares")
    return None
