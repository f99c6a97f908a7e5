"""The state the planner's phases share (:class:`PlannerState`), and the helpers of
their messages."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.master.plan_types import Algorithm, ComponentPlan, RunOptions, Slot
from rapm_cosim.master.ssp import SystemDescription
from rapm_cosim.master.units import unit_definitions


def _names(items: Sequence[str], limit: int = 60) -> str:
    items = list(items)
    if not items:
        return "none"
    shown = ", ".join(items[:limit])
    return shown + (f", ... ({len(items) - limit} more)" if len(items) > limit else "")


def _hint(name: str, candidates: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, candidates, n=3, cutoff=0.5)
    return f" (did you mean {', '.join(sorted(close))}?)" if close else ""


def _enum_name(v: Any) -> str | None:
    """The declared type name of an Enumeration variable."""
    return getattr(v.declaredType, "name", None)


class PlannerState:
    """What the phases of :func:`~rapm_cosim.master.plan.make_plan` share: the system, the run's
    options, what each phase found, and the problems and notes collected (not raised)."""

    def __init__(self, system: SystemDescription, options: RunOptions) -> None:
        self.system = system
        self.options = options
        self.names = system.component_names
        self.problems: list[str] = []
        self.notes: list[str] = []
        #: the values refused by their FMU's declared range or by a component check (reported
        #: with the problems; one alone keeps its own message, :class:`InvalidParameterError`)
        self.refused: list[ParameterError] = []
        try:
            self.algorithm = Algorithm(options.algorithm)
        except ValueError:
            self.problems.append(
                f"algorithm {options.algorithm!r} is not one of "
                f"{', '.join(a.value for a in Algorithm)}"
            )
            self.algorithm = Algorithm.GAUSS_SEIDEL
        for comp in options.fmus:
            if comp not in self.names and not system.unread(comp):
                self.problems.append(
                    f"FMU override for {comp!r}: no such component (components: {_names(self.names)})"
                )
        self.mds: dict[str, Any] = {}
        self.fmu_files: dict[str, Path] = {}
        self.extract_bytes: dict[str, int | None] = {}  # component -> declared uncompressed size
        self.kinds: dict[str, str] = {}  # component -> the FMI interface it runs
        self.sources: dict[str, str] = {}
        self.work_dir: Path | None = None
        self.variables: dict[str, dict[str, Any]] = {}
        self.feedthrough: dict[str, dict[str, bool]] = {}
        self.slots: list[Slot] = []
        self.slot_of: dict[tuple[str, str], int] = {}
        self.plans: dict[str, ComponentPlan] = {}
        self.sources_of: dict[tuple[str, str], list[str]] = {}
        self.edges: set[tuple[str, str]] = set()  # (before, after)
        self.self_loops: list[str] = []
        self.start: float | None = None
        self.stop: float | None = None
        self.step: float | None = None
        self.n_steps = 0
        self._experiment_conflict: set[str] = set()  # DefaultExperiment attributes the FMUs disagree on


    def _unit(self, comp: str, connector: str, v: Any) -> str | None:
        """The unit a connection end carries: its FMU variable's (the FMU that runs, the new
        one after an FMU override); a system connector declaring another unit is checked
        against it (:meth:`check_connectors`)."""
        unit = v.unit or getattr(v.declaredType, "unit", None)
        return None if unit is None else str(unit)

    def _unit_defs(self, comp: str) -> dict[str, Any]:
        """Unit definitions visible at a component: its FMU's, overridden by the ssd:Units."""
        return {**unit_definitions(self.mds[comp]), **self.system.unit_definitions()}

