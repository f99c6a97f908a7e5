"""``rapm-cosim export``: a self-contained ``.ssp`` of a shipped system and scenario.

The archive holds ``SystemStructure.ssd`` (the system with the scenario's
parameters bound inline on the components, the flat subset libcosim reads, and
the OSP fixed-step annotation) and the FMUs under ``resources/``. libcosim loads
it with ``CosimExecution.from_ssp_file``; the project's master runs it as well.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from rapm_cosim.app.systems import shipped_system
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.master.ssp import write_ssp


def export_system(name: str, out: Path | str, fmu_dir: Path | str = "fmus", scenario: str = "nominal",
                  log: Callable[[str], None] = lambda m: None) -> Path:
    """Write ``out`` (an ``.ssp``) for shipped system ``name`` in ``scenario``; FMUs from ``fmu_dir``."""
    from rapm_cosim.build.fmus import ensure_fmus

    out = Path(out)
    if out.suffix != ".ssp":
        raise ParameterError("--out", str(out), "a file name ending in .ssp")
    fmu_dir = Path(fmu_dir)
    ensure_fmus(fmu_dir, log=log)
    system = shipped_system(name, fmu_dir.resolve(), scenario)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_ssp(system, {c.name: c.source for c in system.components}, out)
