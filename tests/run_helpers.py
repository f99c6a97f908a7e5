"""The one helper tests use to run a system and read back what it wrote."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.app.runs import run_system
from rapm_cosim.common.errors import RapmError
from rapm_cosim.common.results_csv import read_results


def run_code(system: Any, out: Path, fmu_dir: Path | None = None,
             **kw: Any) -> tuple[int, dict[str, np.ndarray] | None]:
    """(exit code as the CLI gives it: 0 done, 1 failed, 2 refused, results or None)."""
    if fmu_dir is not None:
        kw["fmu_dir"] = fmu_dir
    try:
        code = 0 if run_system(str(system), out, **kw).completed else 1
    except RapmError:
        code = 2
    csv = Path(out) / "results.csv"
    return code, (read_results(csv) if csv.exists() else None)
