"""FMUs that hold only a modelDescription.xml (FMI 2.0 co-simulation, no binaries): what
``check-swap`` and the other readers of model descriptions read, made from one of our FMU
interfaces (``rapm_cosim.fmu.interface``) with ports renamed, retyped or given other units."""

from __future__ import annotations

import dataclasses
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from rapm_cosim.fmu.interface import INTERFACES, Variable


def write_md_fmu(path: Path, model: str, interface_of: str | None = None,
                 edit: dict[str, dict[str, object]] | None = None) -> Path:
    """``path`` (``<model>.fmu``): modelName ``model``, the variables and output dependencies
    of the interface of ``interface_of`` (default ``model``), each variable named in ``edit``
    changed by ``dataclasses.replace`` (``{"x": {"name": "x_mm", "unit": "mm"}}``)."""
    iface = INTERFACES[interface_of or model]
    edit = edit or {}
    variables: list[Variable] = [dataclasses.replace(v, **edit.get(v.name, {})) for v in iface.variables]
    renamed = dict(zip((v.name for v in iface.variables), (v.name for v in variables)))
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    rows = []
    for i, v in enumerate(variables):
        causality = v.causality
        variability = v.variability if v.causality != "output" or v.type == "Real" else "discrete"
        start = "" if causality == "output" else f" start={quoteattr(str(int(v.start) if v.type != 'Real' else v.start))}"
        unit = f" unit={quoteattr(v.unit)}" if v.unit and v.type == "Real" else ""
        rows.append(f'    <ScalarVariable name={quoteattr(v.name)} valueReference="{i}" causality="{causality}" '
                    f'variability="{variability}"><{v.type}{unit}{start}/></ScalarVariable>')
    outputs = []
    for v in variables:
        if v.causality == "output":
            original = next(o for o, n in renamed.items() if n == v.name)
            deps = iface.dependencies.get(original)
            attr = "" if deps is None else f' dependencies="{" ".join(str(index[renamed[d]]) for d in deps)}"'
            outputs.append(f'      <Unknown index="{index[v.name]}"{attr}/>')
    xml = "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model)} guid="{{{uuid.uuid4()}}}">',
        f'  <CoSimulation modelIdentifier={quoteattr(model)} canHandleVariableCommunicationStepSize="true"/>',
        "  <ModelVariables>", *rows, "  </ModelVariables>",
        "  <ModelStructure>", "    <Outputs>", *outputs, "    </Outputs>", "  </ModelStructure>",
        "</fmiModelDescription>", ""])
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", xml)
    return path
