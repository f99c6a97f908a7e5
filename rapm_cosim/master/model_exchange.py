"""Model-exchange instances of the master: an FMI 1.0, 2.0 or 3.0 model-exchange FMU
integrated by the master inside each communication step, behind the interface of a
co-simulation instance (:class:`~rapm_cosim.master.instances.Instance`).

The integrator is fmpy's: its CVode wrapper (``fmpy.sundials.CVodeSolver``, BDF with a dense
linear solver, root finding on the event indicators; the default, ``solver="cvode"``) or its
fixed-step forward Euler (``fmpy.simulation.ForwardEuler``, ``solver="euler"``, step
``solver_step``, the communication step by default). The events are handled as
``fmpy.simulation`` handles them:

* **state events**: a zero crossing of an event indicator (CVode locates it; Euler sees it at
  the end of the sub-step where the sign changed);
* **step events**: ``completedIntegratorStep`` asking for event mode (called after each
  integration step: always for FMI 1.0, for FMI 2.0 unless the FMU declares
  ``completedIntegratorStepNotNeeded``, for FMI 3.0 if it declares ``needsCompletedIntegratorStep``);
* **time events**: the ``nextEventTime`` of the last event iteration, integrated up to exactly.

At an event: event mode (FMI 2.0/3.0), the event iteration (``fmi2NewDiscreteStates`` /
``fmi3UpdateDiscreteStates`` / ``fmiEventUpdate`` until no new discrete states are needed),
continuous-time mode, the integrator restarted from the event time. The same iteration runs
after initialization. ``terminateSimulation`` in it (or in ``completedIntegratorStep``) is a
terminate request: the run ends at that time, as for a co-simulation FMU's.

Inputs are set at each communication point t_k and held over [t_k, t_k+1) (zero-order hold,
as every co-simulation FMU sees them); the integrator is restarted at t_k when the component
has inputs, so that it never integrates across their jump. A change of an input is not itself
an event (an event indicator that jumps at t_k with the input is not a zero crossing).
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

from rapm_cosim.master.calls import Call, TerminateRequest
from rapm_cosim.master.instances import Instance
from rapm_cosim.master.instances1 import Instance1, fmi1_callbacks
from rapm_cosim.master.instances3 import Instance3, _log_dispatcher3
from rapm_cosim.master.plan import ComponentPlan

__all__ = ["ModelExchange", "ModelExchange1", "ModelExchange2", "ModelExchange3", "SOLVERS"]

#: the integration methods (``RunOptions.solver``)
SOLVERS = ("cvode", "euler")


class _HeldInputs:
    """What fmpy's integrators call ``input``: the master sets the inputs itself (held over
    the step), so applying them again is nothing."""

    def apply(self, time: float, continuous: bool = True, discrete: bool = True, after_event: bool = False) -> None:
        return None

    def nextEvent(self, time: float) -> float:
        return math.inf


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-14)


class ModelExchange(Instance):
    """The integration of a model-exchange FMU over the communication steps (the binding of
    its FMI version: :class:`ModelExchange1`, :class:`ModelExchange2`, :class:`ModelExchange3`)."""

    kind = "ModelExchange"
    #: the function that sets terminateSimulation, for the messages
    _update_function = "fmi2NewDiscreteStates"

    def _init_integration(self) -> None:
        md = self.plan.model_description
        self.nx = int(md.numberOfContinuousStates)
        self.nz = int(md.numberOfEventIndicators)
        me = md.modelExchange
        # completedIntegratorStep after each integration step: always for FMI 1.0 (it has no
        # flag); FMI 2.0 and 3.0 when needed (fmpy reads FMI 2.0's completedIntegratorStepNotNeeded
        # into needsCompletedIntegratorStep, its negation)
        self._completed_needed = self.fmi == "fmi1" or bool(getattr(me, "needsCompletedIntegratorStep", False))
        self.solver: Any = None
        self._time = 0.0
        self._next_event: float | None = None
        self._terminated: TerminateRequest | None = None
        self._has_inputs = False

    # ---- per version
    def _event_iteration(self) -> tuple[bool, float | None]:
        """Run the event iteration to its end: (terminateSimulation, the next time event or None)."""
        raise NotImplementedError

    def _enter_event_mode(self) -> None:
        self.fmu.enterEventMode()

    def _enter_continuous_time_mode(self) -> None:
        self.fmu.enterContinuousTimeMode()

    def _completed_integrator_step(self) -> tuple[bool, bool]:
        step_event, terminate = self.fmu.completedIntegratorStep()
        return bool(step_event), bool(terminate)

    def _get_dx(self) -> Any:
        return self.fmu.getDerivatives

    def _get_nominals(self) -> Any:
        return self.fmu.getNominalsOfContinuousStates

    # ---- common
    def _after_events(self, time: float) -> None:
        """The event iteration at ``time`` (in event mode), then continuous-time mode."""
        terminate, self._next_event = self._event_iteration()
        if terminate:
            self._terminated = TerminateRequest(self._update_function, time)
            raise self._terminated
        self._enter_continuous_time_mode()

    def _start_integration(self) -> None:
        """After initialization (the FMU in continuous-time mode): the integrator."""
        fmu = self.fmu
        integration = self.plan.integration
        self._has_inputs = bool(self.plan.inputs)  # this run's plan (a kept instance gets a new one)
        args = {"nx": self.nx, "nz": self.nz, "get_x": fmu.getContinuousStates, "set_x": fmu.setContinuousStates,
                "get_dx": self._get_dx(), "get_z": fmu.getEventIndicators, "input": _HeldInputs()}
        if integration.method == "euler":
            from fmpy.simulation import ForwardEuler

            self.solver = ForwardEuler(**args)
        else:
            from fmpy.sundials import CVodeSolver

            self.solver = CVodeSolver(get_nominals=self._get_nominals(), set_time=fmu.setTime,
                                      startTime=self._time, maxStep=integration.step,
                                      relativeTolerance=integration.tolerance, maxNumSteps=100000, **args)

    def do_step(self, t: float, h: float) -> None:
        """Integrate from ``t`` to ``t + h`` with the inputs set, handling every event on the way."""
        fmu, solver = self.fmu, self.solver
        if self._terminated is not None:
            raise self._terminated
        t_end = t + h
        time = t
        if self._has_inputs:
            solver.reset(time)
        # Euler: n fixed sub-steps of h / n; CVode: one call to t_end (it chooses its own steps)
        n_sub = max(1, round(h / self.plan.integration.step)) if self.plan.integration.method == "euler" else 1
        k = 0
        while time < t_end and not _close(time, t_end):
            sub_end = t_end if k + 1 >= n_sub else t + (k + 1) * h / n_sub
            target = sub_end
            # a time event up to the target, and not one the last event iteration handled
            time_event = (self._next_event is not None and self._next_event > time and not _close(self._next_event, time)
                          and (self._next_event < target or _close(self._next_event, target)))
            if time_event:
                assert self._next_event is not None
                target = self._next_event
            state_event, _roots, reached = solver.step(time, target)
            time = float(reached)
            if _close(time, sub_end):
                k += 1
            fmu.setTime(time)
            step_event = False
            if self._completed_needed:
                step_event, terminate = self._completed_integrator_step()
                if terminate:
                    self._terminated = TerminateRequest(self.FUNCTIONS[Call.COMPLETED_INTEGRATOR_STEP], time)
                    raise self._terminated
            if state_event or step_event or (time_event and _close(time, target)):
                self._enter_event_mode()
                self._after_events(time)
                solver.reset(time)
        if time != t_end:
            fmu.setTime(t_end)
        self._time = t_end

    def bind_step(self) -> None:
        """The Python step is the only one (an integration is many calls)."""

    def is_terminate_request(self, function: str, status: str) -> bool:
        return self._terminated is not None and function == self._terminated.function and not self.errors_logged

    def last_successful_time(self) -> float | None:
        return None if self._terminated is None else self._terminated.time

    def termination_note(self, t: float, reached: float | None) -> str:
        assert self._terminated is not None
        return f"{self._terminated.function} returned terminateSimulation = true at t = {reached!r} s"

    def requests_termination(self) -> bool:
        return self._terminated is not None

    def reset(self) -> None:
        super().reset()
        self.solver = None
        self._terminated = None
        self._next_event = None


class ModelExchange2(ModelExchange):
    """An FMI 2.0 model-exchange instance (fmpy's ``FMU2Model``)."""

    FUNCTIONS = {**Instance.FUNCTIONS,
                 Call.DO_STEP: "the integration (fmi2SetTime/SetContinuousStates/GetDerivatives/...)",
                 Call.COMPLETED_INTEGRATOR_STEP: "fmi2CompletedIntegratorStep"}

    def __init__(self, plan: ComponentPlan) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Model,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )

        from rapm_cosim.master.log_dispatch import _fmi2_callbacks

        self._load(plan, FMU2Model)
        self._callbacks = _fmi2_callbacks(self.env, fmi2CallbackFunctions, fmi2CallbackAllocateMemoryTYPE,
                                          fmi2CallbackFreeMemoryTYPE, calloc, free)
        self._init_integration()
        self.state = "loaded"
        self._prepare_buffers()

    def setup_experiment(self, t0: float, t_stop: float | None) -> None:
        self._time = t0
        self.fmu.setupExperiment(self.plan.integration.tolerance, t0, t_stop)

    def exit_initialization(self) -> None:
        """``fmi2ExitInitializationMode`` (into event mode), the event iteration, continuous-time
        mode, the integrator."""
        self.fmu.exitInitializationMode()
        self._after_events(self._time)
        self._start_integration()

    def _event_iteration(self) -> tuple[bool, float | None]:
        while True:
            needed, terminate, _nominals, _values, defined, next_time = self.fmu.newDiscreteStates()
            if terminate or not needed:
                return bool(terminate), float(next_time) if defined else None


class ModelExchange3(ModelExchange, Instance3):
    """An FMI 3.0 model-exchange instance (fmpy's ``FMU3Model``)."""

    _update_function = "fmi3UpdateDiscreteStates"
    FUNCTIONS = {**Instance3.FUNCTIONS,
                 Call.INSTANTIATE: "fmi3InstantiateModelExchange",
                 Call.DO_STEP: "the integration (fmi3SetTime/SetContinuousStates/GetContinuousStateDerivatives/...)",
                 Call.COMPLETED_INTEGRATOR_STEP: "fmi3CompletedIntegratorStep"}

    def __init__(self, plan: ComponentPlan) -> None:
        from fmpy.fmi3 import FMU3Model

        self._load(plan, FMU3Model)
        self._init_fmi3()
        self._init_integration()
        self.state = "loaded"
        self._prepare_buffers()

    def instantiate(self) -> None:
        from fmpy.fmi3 import fmi3Boolean

        fmu = self.fmu
        resources = fmu.unzipDirectory.rstrip("/\\") + "/resources/"
        component = fmu.fmi3InstantiateModelExchange(
            fmu.instanceName.encode("utf-8"), fmu.guid.encode("utf-8"), resources.encode("utf-8"),
            fmi3Boolean(False), fmi3Boolean(True), ctypes.c_void_p(self.env), _log_dispatcher3())
        if not component:
            raise RuntimeError("fmi3InstantiateModelExchange returned NULL")
        fmu.component = component
        self._carg.value = component
        self.state = "instantiated"

    def setup_experiment(self, t0: float, t_stop: float | None) -> None:
        self._time = t0
        self._times = (t0, t_stop)

    def enter_initialization(self) -> None:
        t0, t_stop = self._times
        self.fmu.enterInitializationMode(tolerance=self.plan.integration.tolerance, startTime=t0, stopTime=t_stop)

    def exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()
        self._after_events(self._time)
        self._start_integration()

    def _event_iteration(self) -> tuple[bool, float | None]:
        while True:
            needed, terminate, _nominals, _values, defined, next_time = self.fmu.updateDiscreteStates()
            if terminate or not needed:
                return bool(terminate), float(next_time) if defined else None

    def _get_dx(self) -> Any:
        return self.fmu.getContinuousStateDerivatives

    def do_step(self, t: float, h: float) -> None:
        ModelExchange.do_step(self, t, h)

    def bind_step(self) -> None:
        ModelExchange.bind_step(self)

    def is_terminate_request(self, function: str, status: str) -> bool:
        return ModelExchange.is_terminate_request(self, function, status)

    def last_successful_time(self) -> float | None:
        return ModelExchange.last_successful_time(self)

    def termination_note(self, t: float, reached: float | None) -> str:
        return ModelExchange.termination_note(self, t, reached)


class ModelExchange1(ModelExchange, Instance1):
    """An FMI 1.0 model-exchange instance (fmpy's ``FMU1Model``). FMI 1.0 has no event mode:
    ``fmiInitialize`` runs the first event iteration, ``fmiEventUpdate`` the others."""

    fmi = "fmi1"
    _update_function = "fmiEventUpdate"
    FUNCTIONS = {**Instance1.FUNCTIONS,
                 Call.INSTANTIATE: "fmiInstantiateModel",
                 Call.SETUP: "fmiSetTime",
                 Call.ENTER_INIT: "fmiInitialize",
                 Call.DO_STEP: "the integration (fmiSetTime/SetContinuousStates/GetDerivatives/...)",
                 Call.COMPLETED_INTEGRATOR_STEP: "fmiCompletedIntegratorStep"}

    def __init__(self, plan: ComponentPlan) -> None:
        from fmpy.fmi1 import FMU1Model

        self._load(plan, FMU1Model)
        self._times = (0.0, None)
        self._init_integration()
        self.state = "loaded"
        self._prepare_buffers()

    def instantiate(self) -> None:
        from rapm_cosim.master.log_dispatch import _LOG_SINKS, _LOG_SINKS_BY_NAME

        _LOG_SINKS_BY_NAME[self.name.encode("utf-8")] = self
        self.fmu.instantiate(functions=fmi1_callbacks(), loggingOn=True)
        _LOG_SINKS[int(self.fmu.component)] = self
        self._carg.value = self.fmu.component
        self.state = "instantiated"

    def setup_experiment(self, t0: float, t_stop: float | None) -> None:
        self._time = t0
        self._times = (t0, t_stop)
        self.fmu.setTime(t0)

    def enter_initialization(self) -> None:
        """``fmiInitialize`` with its event iteration (``fmiEventUpdate`` until converged)."""
        tolerance = self.plan.integration.tolerance
        converged, _refs, _values, terminate, upcoming, next_time = self.fmu.initialize(
            toleranceControlled=True, relativeTolerance=tolerance)
        while not converged and not terminate:
            converged, _refs, _values, terminate, upcoming, next_time = self.fmu.eventUpdate()
        if terminate:
            self._terminated = TerminateRequest("fmiInitialize", self._time)
            raise RuntimeError("the FMU asked to terminate in fmiInitialize")
        self._next_event = float(next_time) if upcoming else None

    def exit_initialization(self) -> None:
        self._start_integration()

    def _enter_event_mode(self) -> None:
        """FMI 1.0 has no event mode."""

    def _enter_continuous_time_mode(self) -> None:
        """FMI 1.0 has no continuous-time mode."""

    def _event_iteration(self) -> tuple[bool, float | None]:
        while True:
            converged, _refs, _values, terminate, upcoming, next_time = self.fmu.eventUpdate()
            if terminate or converged:
                return bool(terminate), float(next_time) if upcoming else None

    def _completed_integrator_step(self) -> tuple[bool, bool]:
        return bool(self.fmu.completedIntegratorStep()), False

    def _get_nominals(self) -> Any:
        return self.fmu.getNominalContinuousStates

    def reset(self) -> None:
        raise RuntimeError("FMI 1.0 model exchange has no reset")

    def do_step(self, t: float, h: float) -> None:
        ModelExchange.do_step(self, t, h)

    def bind_step(self) -> None:
        ModelExchange.bind_step(self)

    def is_terminate_request(self, function: str, status: str) -> bool:
        return ModelExchange.is_terminate_request(self, function, status)

    def requests_termination(self) -> bool:
        return ModelExchange.requests_termination(self)

    def last_successful_time(self) -> float | None:
        return ModelExchange.last_successful_time(self)

    def termination_note(self, t: float, reached: float | None) -> str:
        return ModelExchange.termination_note(self, t, reached)
