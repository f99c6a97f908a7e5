"""The planner's first phases: read every component's FMU (its model description and
the interface it runs), check the system's declared connectors against it, and lay out the
recorded slots."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rapm_cosim.common.archives import ExtractionBudget
from rapm_cosim.master.dependencies import declared_dependencies, feedthrough
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.fmi3 import INTEGER_RANGES, element_names, fixed_shape, is_fmi3, master_view, unsupported_reason
from rapm_cosim.master.model_descriptions import binary_problem, read_lenient, read_validated
from rapm_cosim.master.plan_state import PlannerState, _hint, _names
from rapm_cosim.master.plan_types import FLOAT_TYPES, IMPLEMENTATIONS, VALUE_TYPES, ComponentPlan, Slot, _variability
from rapm_cosim.master.ssp import check_fmu, fmu_where, materialize_fmu
from rapm_cosim.master.units import unit_transformation

#: an SSP 1.0 connector type and the FMI 3.0 variable types it declares (SSP 1.0 has no
#: Float32 or sized integers)
_SSP_FAMILY = {("Real", "Float32"), *(("Integer", t) for t in INTEGER_RANGES if t != "Integer")}


class FmuPhase(PlannerState):
    """Phases 1 to 3 of the planner."""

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
