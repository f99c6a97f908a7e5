"""Resolve a system description against its FMUs: validation, data flow and step order.

:func:`make_plan` reads every component's model description (no FMU is instantiated),
checks every connection, parameter binding, override and recorded variable, and reports
*all* problems at once in a :class:`~rapm_cosim.master.errors.SystemValidationError`.
Warnings (:class:`~rapm_cosim.master.errors.CosimWarning`) are issued for unconnected
inputs, skipped parameter bindings and algebraic loops.

The Gauss-Seidel step order follows from the connections and the FMUs' declared output
dependencies (:mod:`rapm_cosim.master.dependencies`); an algebraic loop is a warning.

:func:`make_plan` runs in named phases (:class:`_Planner`), one module each, sharing a
:class:`~rapm_cosim.master.plan_state.PlannerState`: read the FMUs, check the declared
connectors and lay out the recorded slots (:mod:`~rapm_cosim.master.plan_fmus`), resolve the
connections (:mod:`~rapm_cosim.master.plan_connections`), bind the parameters
(:mod:`~rapm_cosim.master.plan_parameters`), the experiment, times and steps
(:mod:`~rapm_cosim.master.plan_experiment`), then check the values set against the ranges
the FMUs declare and the component checks the run passes
(:mod:`~rapm_cosim.master.plan_parameters`, :mod:`rapm_cosim.common.component_checks`). The plan's types are in
:mod:`~rapm_cosim.master.plan_types`, importable from here.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from rapm_cosim.common.errors import message_of
from rapm_cosim.master.dependencies import gauss_seidel_order
from rapm_cosim.master.errors import CosimWarning, InvalidParameterError, SystemValidationError
from rapm_cosim.master.plan_connections import ConnectionPhase
from rapm_cosim.master.plan_experiment import ExperimentPhase
from rapm_cosim.master.plan_fmus import FmuPhase
from rapm_cosim.master.plan_parameters import ParameterPhase
from rapm_cosim.master.plan_types import (
    DEFAULT_TOLERANCE,
    FLOAT_TYPES,
    IMPLEMENTATIONS,
    SETTABLE,
    SOLVERS,
    VALUE_TYPES,
    Algorithm,
    ComponentPlan,
    Integration,
    Link,
    LinkMapping,
    Plan,
    RunOptions,
    Slot,
    UnmappedValue,
    variable_unit,
)
from rapm_cosim.master.ssp import SystemDescription, raise_problems

__all__ = [
    "DEFAULT_TOLERANCE",
    "FLOAT_TYPES",
    "IMPLEMENTATIONS",
    "SETTABLE",
    "SOLVERS",
    "VALUE_TYPES",
    "Algorithm",
    "ComponentPlan",
    "Integration",
    "Link",
    "LinkMapping",
    "Plan",
    "RunOptions",
    "Slot",
    "UnmappedValue",
    "make_plan",
    "variable_unit",
]


def make_plan(system: SystemDescription, options: RunOptions, work_dir: Path) -> Plan:
    """Validate ``system`` with ``options`` against its FMUs and return the run plan.

    FMUs inside an ``.ssp`` are extracted into ``work_dir``. Raises
    :class:`SystemValidationError` listing every problem, the system's ``reading_problems``
    first (a system read with ``collect=True``; those alone are raised as the reader raises
    them, :class:`SspError`); issues a :class:`CosimWarning` for each warning (also returned
    in ``Plan.warnings``). What names a component that could not be read is no problem of
    its own (its reading problem says it). A value the run sets outside the range its FMU
    declares, or refused by its component's check (``RunOptions.component_checks``), is one
    of the problems; when it is the only one, the error is an
    :class:`~rapm_cosim.master.errors.InvalidParameterError` (also a
    :class:`~rapm_cosim.common.errors.ParameterError`) with the refusal's own message.
    """
    p = _Planner(system, options)
    p.work_dir = work_dir
    p.read_fmus(work_dir)
    p.check_connectors()
    p.lay_out_slots()
    p.connect()
    p.bind_parameters()
    p.check_duplicate_names()
    p.experiment()
    p.check_values()
    return p.finish()


class _Planner(FmuPhase, ConnectionPhase, ParameterPhase, ExperimentPhase):
    """The phases of :func:`make_plan`, sharing what they found (:class:`PlannerState`); the
    plan, or every problem at once."""

    def finish(self) -> Plan:
        reading = list(self.system.reading_problems)
        if reading and not self.problems and not self.refused:
            raise_problems(str(self.system.origin or self.system.name), reading)
        if reading or self.problems or len(self.refused) > 1:
            raise SystemValidationError(self.system.name, [str(p) for p in reading] + self.problems
                                        + [message_of(p) for p in self.refused])
        if self.refused:
            raise InvalidParameterError(self.system.name, self.refused[0])
        order, loop_note = gauss_seidel_order(list(self.plans), self.edges)
        if loop_note:
            if self.algorithm is not Algorithm.GAUSS_SEIDEL:  # Jacobi: no step order breaks the loop
                loop_note = (loop_note.split("; broken by", 1)[0] + "; under Jacobi every component reads the "
                             "outputs valued at t_k, so the loop is broken by a delay of one step")
            self.notes.append(loop_note)
        for loop in self.self_loops:
            self.notes.append(f"algebraic loop: {loop} connects a feedthrough output to its own input")
        for note in self.notes:
            warnings.warn(note, CosimWarning, stacklevel=4)
        assert self.start is not None and self.stop is not None and self.step is not None
        return Plan(
            system=self.system,
            algorithm=self.algorithm,
            start_time=float(self.start),
            stop_time=float(self.stop),
            step_size=float(self.step),
            n_steps=int(self.n_steps),
            components=[self.plans[n] for n in self.names],
            order=order if self.algorithm is Algorithm.GAUSS_SEIDEL else list(self.names),
            slots=self.slots,
            warnings=self.notes,
            options=self.options,
            work_dir=self.work_dir,
            sources=self.sources,
        )

