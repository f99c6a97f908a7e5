"""Writing the shipped system with B in place of A (``check-swap --write-mapping``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from rapm_cosim.app.check_swap.fmu_info import SwapArgumentError
from rapm_cosim.app.check_swap.report import SwapReport
from rapm_cosim.app.systems import named_system
from rapm_cosim.common.errors import Arg, Message
from rapm_cosim.master.ssp import KINDS, TYPES, Connection, Connector, Parameter, write_ssd, write_ssp
from rapm_cosim.master.units import unit_transformation
from rapm_cosim.sim.scenarios import SCENARIOS


def write_mapping(report: SwapReport, path: str | Path, *, system: str | None = None, scenario: str = "nominal",
                  fmu_dir: str | Path | None = None) -> Path:
    """Write shipped ``system`` (default: the first of ``report.systems``) with the scenario's
    parameters, B in place of A, the connections renamed and carrying the unit
    transformations, as an ``.ssd`` at ``path`` (an ``.ssp`` if ``path`` ends in ``.ssp``: the
    FMUs packed in it). The other components' FMUs are taken from ``fmu_dir`` (default: A's
    folder). A system reads only files inside its folder, so the FMUs outside the ``.ssd``'s
    folder are hard-linked (or copied) into ``<stem>_fmus/`` beside it
    (:func:`~rapm_cosim.master.ssp.writer.write_ssd` with ``link_fmus``); those inside it are
    named where they are. Sources are written relative to the ``.ssd``."""
    if not report.ok:
        raise SwapArgumentError(f"B ({report.b.path}) cannot replace A: no mapping written "
                                f"({len(report.blocking)} blocking differences)")
    system = system or report.systems[0]
    if system not in report.systems:
        raise SwapArgumentError(Message(Arg("system", system), f": component {report.component!r} with A's model "
                                        f"{report.a.model_name!r} is in {', '.join(report.systems)}"))
    if scenario not in SCENARIOS:
        raise SwapArgumentError(Message(Arg("scenario", scenario), f": expected one of {', '.join(SCENARIOS)}"))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else report.a.path.resolve().parent
    base = named_system(system, fmu_dir.resolve(), scenario)
    comp, b = report.component, report.b
    mapping = report.mapping
    components = []
    for c in base.components:
        if c.name != comp:
            components.append(dataclasses.replace(c, source=str(Path(c.source).resolve())))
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
        components.append(dataclasses.replace(c, source=str(b.path.resolve()), connectors=connectors,
                                              parameter_bindings=tuple(bindings)))
    others = {c.name: c for c in base.components}
    connections = []
    for conn in base.connections:
        s, e = conn.start_connector, conn.end_connector
        s_con, e_con = others[conn.start_element].connector(s), others[conn.end_element].connector(e)
        s_unit = s_con.unit if s_con is not None else None
        e_unit = e_con.unit if e_con is not None else None
        if conn.start_element == comp:
            s = mapping[s].b_port
            s_unit = b.ports[s].unit or s_unit
        if conn.end_element == comp:
            e = mapping[e].b_port
            e_unit = b.ports[e].unit or e_unit
        uc = unit_transformation(s_unit, e_unit, b.units if conn.start_element == comp else None,
                                 b.units if conn.end_element == comp else None)
        # the transformation does the unit conversion: a conforming tool must not convert again
        connections.append(Connection(conn.start_element, s, conn.end_element, e, uc.transformation,
                                      suppress_unit_conversion=uc.transformation is not None,
                                      mapping=conn.mapping))
    new = dataclasses.replace(base, components=tuple(components), connections=tuple(connections))
    if path.suffix.lower() == ".ssp":
        return write_ssp(new, {c.name: c.source for c in new.components}, path)
    return write_ssd(new, path, link_fmus=True)
