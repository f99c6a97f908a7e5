"""Checks of one component's values before a run: registered by the layer that owns the
component (the ``fmu`` layer for this package's FMUs,
:data:`rapm_cosim.fmu.components.COMPONENT_CHECKS`), called by the co-simulation planner
(:func:`rapm_cosim.master.plan.make_plan`, ``RunOptions.component_checks``) for each
component whose FMU's ``modelName`` has one.

A check sees the component as the planner resolved it (:class:`PlannedComponent`) and
returns the values it refuses, each a :class:`~rapm_cosim.common.errors.ParameterError`
naming ``component.parameter``, the value and what is allowed; the planner reports them
with its own problems, before any FMU is loaded.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rapm_cosim.common.errors import ParameterError

__all__ = ["ComponentCheck", "PlannedComponent"]


@dataclass(frozen=True)
class PlannedComponent:
    """One component of a planned run, as a check sees it.

    Attributes:
        name: the component's name in the system (``plant``).
        model_name: its FMU's ``modelName``.
        values: parameter name -> the value the run sets on it (the system's bindings, then
            the run's overrides), coerced to the FMU variable's type and in its unit: what
            the FMU will get. A parameter the run does not set keeps the FMU's start value.
        step_size: the run's communication step [s].
        step_given: the step was asked for the run (``RunOptions.step_size``), not taken
            from the system's or the FMUs' default experiment.
    """

    name: str
    model_name: str
    values: Mapping[str, Any] = field(default_factory=dict)
    step_size: float = 0.0
    step_given: bool = False


#: a component's check: the values it refuses ([]: none)
ComponentCheck = Callable[[PlannedComponent], Sequence[ParameterError]]
