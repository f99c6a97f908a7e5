"""``rapm-cosim export``: a self-contained ``.ssp`` of a shipped system and scenario.

The archive holds ``SystemStructure.ssd`` (the system with the scenario's
parameters bound inline on the components, the flat subset libcosim reads, and
the OSP fixed-step annotation) and the FMUs under ``resources/``. libcosim loads
it with ``CosimExecution.from_ssp_file``; the project's master runs it as well.
"""

from __future__ import annotations

from pathlib import Path

from .master.ssp import write_ssp
from .systems import shipped_system


def export_system(name: str, out: Path | str, fmu_dir: Path | str = "fmus", scenario: str = "nominal") -> Path:
    """Write ``out`` (an ``.ssp``) for shipped system ``name`` in ``scenario``; FMUs from ``fmu_dir``."""
    from .cli import ensure_fmus

    out = Path(out)
    if out.suffix != ".ssp":
        raise ValueError(f"--out {out}: expected a file name ending in .ssp")
    fmu_dir = Path(fmu_dir)
    ensure_fmus(fmu_dir)
    system = shipped_system(name, fmu_dir.resolve(), scenario)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_ssp(system, {c.name: c.source for c in system.components}, out)
