"""The errors of a failed FMU build."""

from __future__ import annotations

import os
from collections.abc import Sequence

from rapm_cosim.common.errors import RapmError

__all__ = ["FmuBuildError", "NativeBuildError"]


class FmuBuildError(RapmError, RuntimeError):
    """Building or post-processing an FMU failed; the message names the FMU and the cause."""

    def __init__(self, fmu: str | os.PathLike[str], problems: Sequence[str]) -> None:
        self.fmu = str(fmu)
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{self.fmu}: {len(self.problems)} problem(s):\n{lines}")


class NativeBuildError(FmuBuildError):
    """Compiling or packaging a native FMU failed (the message has the command and its stderr)."""
