"""The error of a failed FMU build."""

from __future__ import annotations

import os
from collections.abc import Sequence

from rapm_cosim.common.errors import RapmError

__all__ = ["FmuBuildError"]


class FmuBuildError(RapmError, RuntimeError):
    """Building or post-processing an FMU failed; the message names the FMU and the cause."""

    def __init__(self, fmu: str | os.PathLike[str], problems: Sequence[str]) -> None:
        self.fmu = str(fmu)
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{self.fmu}: {len(self.problems)} problem(s):\n{lines}")
