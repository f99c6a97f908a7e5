"""``rapm-cosim export``: a self-contained ``.ssp`` of a shipped system and scenario.

The archive holds ``SystemStructure.ssd`` (the system with the scenario's
parameters bound inline on the components, the flat subset libcosim reads, and
the OSP fixed-step annotation) and the FMUs under ``resources/``. libcosim loads
it with ``CosimExecution.from_ssp_file``; the project's master runs it as well.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rapm_cosim.app.systems import shipped_system
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.master.ssp import write_ssp


def export_system(name: str, out: Path | str, fmu_dir: Path | str = "fmus", scenario: str = "nominal",
                  log: Callable[[str], None] = lambda m: None,
                  parameters: Mapping[str, Any] | None = None) -> Path:
    """Write ``out`` (an ``.ssp``) for shipped system ``name`` in ``scenario``; FMUs from ``fmu_dir``.

    ``parameters`` (``component.variable`` -> value, e.g. an .ssv's) are bound after the scenario's."""
    from rapm_cosim.build.fmus import ensure_fmus

    out = Path(out)
    if out.suffix != ".ssp":
        raise ParameterError("--out", str(out), "a file name ending in .ssp")
    fmu_dir = Path(fmu_dir)
    ensure_fmus(fmu_dir, log=log)
    system = shipped_system(name, fmu_dir.resolve(), scenario)
    if parameters:
        system = _bind(system, parameters)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_ssp(system, {c.name: c.source for c in system.components}, out)


def _bind(system: Any, parameters: Mapping[str, Any]) -> Any:
    """The system with one more parameter binding per component named in ``parameters``."""
    from dataclasses import replace

    from rapm_cosim.master.ssp import Parameter, ParameterBinding

    comps = []
    names = {c.name for c in system.components}
    for key in parameters:
        if key.split(".", 1)[0] not in names:
            raise ParameterError("parameter set", key, f"component.variable with component in {', '.join(names)}")
    for c in system.components:
        mine = [(k.split(".", 1)[1], v) for k, v in parameters.items() if k.split(".", 1)[0] == c.name]
        if mine:
            ps = tuple(Parameter(n, "Boolean" if isinstance(v, bool) else "Integer" if isinstance(v, int) else "Real", v)
                       for n, v in mine)
            c = replace(c, parameter_bindings=(*c.parameter_bindings, ParameterBinding(ps, name="parameter-set")))
        comps.append(c)
    return replace(system, components=tuple(comps))
