"""The three co-simulation components as plain Python objects: what each FMU does.

A component holds its FMI variables in ``values`` (name -> value, initialised
from :mod:`rapm_cosim.fmu.interface`), builds its library object from its
parameters (:mod:`rapm_cosim.fmu.objects`) when first needed after a parameter changed, and has

- ``outputs_at_start()``: the outputs valued at the start time (initialization mode);
- ``step(t, h)``: one communication step [t, t + h] from the inputs in ``values``;
- ``get_state()`` / ``set_state()``: the complete state, JSON-serialisable;
- ``check(planned)`` (a class method): the values a planned run would set that the component
  refuses, before the run (:mod:`rapm_cosim.common.component_checks`); each class declares the
  ``model_names`` of the FMUs that run it, and :data:`COMPONENT_CHECKS` (model name -> check),
  built from the classes, is what the callers of the co-simulation planner pass it
  (``RunOptions.component_checks``).

The pythonfmu slaves in ``fmu_src/`` are thin adapters over these classes; the
tests drive the classes directly, without pythonfmu. Failures raise
:class:`~rapm_cosim.common.errors.RapmError` subclasses with a message; the slaves turn
them into an FMI status and a log message.
"""

from __future__ import annotations

import math
from typing import Any

from rapm_cosim.common.component_checks import ComponentCheck, PlannedComponent
from rapm_cosim.common.errors import Arg, InputError, Message, ParameterError, RapmError
from rapm_cosim.control.base import Controller
from rapm_cosim.fmu import objects
from rapm_cosim.fmu.interface import (
    CTC,
    CTC_INTEGRAL,
    CTC_SAMPLED,
    PLANT,
    RAFSMSC,
    RAFSMSC_SAMPLED,
    TRAJECTORY,
    FmuInterface,
)
from rapm_cosim.fmu.ports import CONTROLLER_INPUTS, PLANT_OUTPUTS, TORQUES, TRAJECTORY_OUTPUTS

#: a ``currentCommunicationPoint`` may differ from the FMU's own time (the end of its last
#: step, or the start time) by this much relative to max(1 s, |own time|): 1e-9, i.e. 1 ns
#: at t <= 1 s, far above the rounding of t0 + k h against repeated additions of h (about
#: k * 1e-16 relative) and far below any real step.
TIME_TOLERANCE = 1e-9
#: a communication step of a sampled controller is n sample periods when it is within this
#: relative tolerance of n h
SAMPLE_TOLERANCE = 1e-9


def step_problem(t: float, h: float, own_time: float | None) -> str | None:
    """Why ``fmi2DoStep(t, h)`` is refused, or None: ``h`` must be finite and > 0, ``t``
    finite and (when the FMU knows its time) within :data:`TIME_TOLERANCE` of ``own_time``."""
    # the path of every accepted step, three per communication step of a shipped loop: it
    # accepts a subset of what the checks below accept (timeit: 0.46 -> 0.22 us per call)
    if (type(h) is float and type(t) is float and 0.0 < h < _INF and -_INF < t < _INF
            and (own_time is None
                 or abs(t - own_time) <= TIME_TOLERANCE * (abs(own_time) if abs(own_time) > 1.0 else 1.0))):
        return None
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        return f"the communication step size {h!r} s must be finite and > 0"
    if not (isinstance(t, (int, float)) and math.isfinite(t)):
        return f"the communication point {t!r} s is not finite"
    if own_time is not None and abs(t - own_time) > TIME_TOLERANCE * max(1.0, abs(own_time)):
        return (f"the communication point t = {t!r} s is not the FMU's time {own_time!r} s (the end of "
                f"its last step; tolerance {TIME_TOLERANCE!r} relative to max(1 s, |t|)): this FMU "
                "cannot go back or skip time")
    return None


_INF = math.inf


#: the most sample periods a controller runs in one communication step: a step costs that many
#: samples of the law, and a stop request is taken between steps (RAPM_MAX_SAMPLES_PER_STEP in
#: fmu_src/native/rapm_model.h)
MAX_SAMPLES_PER_STEP = 10_000


def samples_per_step(h: float, period: float) -> int | None:
    """The number n of sample periods in a communication step ``h = n * period``, or None
    when ``h`` is not an integer multiple of ``period`` (within :data:`SAMPLE_TOLERANCE`)."""
    n = round(h / period)
    if n < 1 or abs(n * period - h) > SAMPLE_TOLERANCE * h:
        return None
    return int(n)


def check_samples_per_step(h: float, period: float) -> int:
    """The number n of sample periods in a communication step ``h`` (see
    :func:`samples_per_step`), or ParameterError when ``h`` is not n * ``period`` with
    1 <= n <= :data:`MAX_SAMPLES_PER_STEP`."""
    if h / period > MAX_SAMPLES_PER_STEP + 0.5:  # before round(): h / period can be huge
        raise ParameterError("communication step", h, f"at most MAX_SAMPLES_PER_STEP = {MAX_SAMPLES_PER_STEP} "
                             f"sample periods of the controller's h = {period!r} s (set parameter h, or step "
                             "by a shorter step)")
    n = samples_per_step(h, period)
    if n is None:
        raise ParameterError("communication step", h, f"an integer multiple of the controller's sample period "
                             f"h = {period!r} s (set parameter h, or step by n * h)")
    return n


class Component:
    """Common part: the variable store, the rebuild-on-parameter-change logic and the check of
    a run's values."""

    interface: FmuInterface
    #: the ``modelName`` of every FMU that runs this component (the Python FMU, its native twin)
    model_names: tuple[str, ...] = ()

    @classmethod
    def check(cls, planned: PlannedComponent) -> list[ParameterError]:
        """The values of ``planned`` this component refuses: built in process with them (its
        defaults for the others) and run dry (:meth:`_dry_run`), the first value that fails on
        its own is named (``component.parameter``), else the set of them."""
        names = set(cls.interface.names("parameter"))
        values = {n: v for n, v in planned.values.items() if n in names}
        problem = cls._build_problem(values)
        if problem is None:
            return []
        for name, value in values.items():
            alone = cls._build_problem({name: value})
            if alone is not None:
                return [ParameterError(f"{planned.name}.{name}", value, f"a value {planned.name} "
                                       f"({cls.interface.model_name}) accepts: {_reason(alone)}")]
        return [ParameterError(f"{planned.name} parameters", values, _reason(problem))]

    @classmethod
    def _build_problem(cls, values: dict[str, Any]) -> Exception | None:
        """Why the component with ``values`` cannot start (None: it can): it is built, its
        outputs valued at the start and run dry, and they must be finite."""
        comp = cls()
        for name, value in values.items():
            comp.set(name, value)
        try:
            comp.outputs_at_start()
            comp._dry_run()
            if not all(math.isfinite(float(comp.values[n])) for n in comp.interface.names("output")):
                return ValueError("the initial outputs are not finite")
        except (RapmError, ValueError, ArithmeticError, TypeError) as exc:
            return exc
        return None

    def _dry_run(self) -> None:
        """What the check runs after the outputs at the start (a class whose model can fail
        later than its build says so here)."""

    def __init__(self) -> None:
        self.values: dict[str, Any] = {v.name: v.start for v in self.interface.variables}
        self._parameters = frozenset(self.interface.names("parameter"))
        self._dirty = True
        self._init_mode = False
        self.start_time = 0.0

    def step(self, t: float, h: float) -> None:
        """Advance over [t, t + h] (each component implements it)."""
        raise NotImplementedError

    def set(self, name: str, value: Any) -> None:
        """Set a variable; setting a parameter makes the component rebuild before its next use."""
        self.values[name] = value
        if name in self._parameters:
            self._dirty = True

    def get(self, name: str) -> Any:
        """Read a variable; in initialization mode the outputs follow the parameters set so far."""
        if self._init_mode and self._dirty:
            self.outputs_at_start()
        return self.values[name]

    def enter_initialization_mode(self, start_time: float = 0.0) -> None:
        self.start_time = float(start_time)
        self._init_mode = True
        self.outputs_at_start()

    def exit_initialization_mode(self) -> None:
        if self._dirty:
            self.outputs_at_start()
        self._init_mode = False

    def parameters(self) -> dict[str, Any]:
        return {n: self.values[n] for n in self.interface.names("parameter")}

    def _ensure_built(self) -> None:
        if self._dirty:
            try:
                self._build(self.parameters())
            except ParameterError as exc:
                raise self._named(exc) from None
            self._dirty = False

    def _named(self, exc: ParameterError) -> ParameterError:
        """The error naming the FMU parameter (as set) instead of the model's internal field:
        the first parameter changed from its start value that fails on its own."""
        starts = {v.name: v.start for v in self.interface.variables if v.causality == "parameter"}
        for name, value in self.parameters().items():
            if value == starts[name]:
                continue
            try:
                type(self)()._build({**starts, name: value})
            except ParameterError as alone:
                return ParameterError(name, value, alone.allowed)
            except Exception:  # another failure: not this parameter alone
                continue
        return exc

    def _build(self, params: dict[str, Any]) -> None:
        raise NotImplementedError

    def outputs_at_start(self) -> None:
        """Build from the parameters and set the outputs valued at the start time."""
        self._ensure_built()
        self._initial_outputs()

    def _initial_outputs(self) -> None:
        raise NotImplementedError

    def get_state(self) -> dict:
        return {"values": dict(self.values), "start_time": self.start_time, "internal": self._get_internal()}

    def set_state(self, state: dict) -> None:
        self.values = dict(state["values"])
        self.start_time = state["start_time"]
        self._dirty = True
        self._ensure_built()  # rebuilding may overwrite outputs: restore them after
        self._set_internal(state["internal"])
        self.values = dict(state["values"])

    def _get_internal(self) -> Any:
        return None

    def _set_internal(self, internal: Any) -> None:
        pass


class PlantComponent(Component):
    """RapmPlant: integrates the manipulator over each communication step (RK4)."""

    interface = PLANT
    model_names = ("RapmPlant", "RapmPlantNative")

    def _dry_run(self) -> None:
        self.step(0.0, 1e-3)  # one dry step with zero torques: a model that cannot move fails here

    def _build(self, p: dict[str, Any]) -> None:
        self.plant = objects.plant(p)
        self._write_outputs()

    def _write_outputs(self) -> None:
        v = self.values
        v["x"], v["y"], v["vx"], v["vy"] = self.plant.state
        (v["q_a1"], v["q_a2"], v["q_a3"]), (v["q_b1"], v["q_b2"], v["q_b3"]) = self.plant.joint_angles()

    def _initial_outputs(self) -> None:
        self.plant.reset()
        self._write_outputs()

    def step(self, t: float, h: float) -> None:
        self._ensure_built()
        v = self.values
        tau = (float(v["tau_a1"]), float(v["tau_a2"]), float(v["tau_a3"]))
        f = (float(v["f_ext_x"]), float(v["f_ext_y"]))
        self.plant.step(t, h, tau, f)
        self._write_outputs()

    def _get_internal(self) -> Any:
        return list(self.plant.state)

    def _set_internal(self, internal: Any) -> None:
        x, y, vx, vy = (float(v) for v in internal)
        self.plant.state = (x, y, vx, vy)


class TrajectoryComponent(Component):
    """RoseTrajectory: outputs the reference valued at the end of each step."""

    interface = TRAJECTORY
    model_names = ("RoseTrajectory", "RoseTrajectoryNative")

    def _dry_run(self) -> None:
        for t in (0.0, 1e-3, 1.0):
            if not all(math.isfinite(v) for v in self.path.evaluate(t)):
                raise ValueError(f"the reference is not finite at t = {t} s")

    def _build(self, p: dict[str, Any]) -> None:
        self.path = objects.trajectory(p)

    def _write(self, t: float) -> None:
        for name, value in zip(TRAJECTORY_OUTPUTS, self.path.evaluate(t)):
            self.values[name] = value

    def _initial_outputs(self) -> None:
        self._write(self.start_time)

    def step(self, t: float, h: float) -> None:
        self._ensure_built()
        self._write(t + h)


class ControllerComponent(Component):
    """CtcController / RafsmscController: one control period per communication step.

    ``step(t, h)`` reads the inputs (valued at t), computes the torques to hold over
    [t, t + h] and updates the controller's state; the outputs read after the
    step are those torques. The communication step must be an integer multiple n of the
    sample period h (n = 1 in the shipped systems): the controller then runs n samples at
    t, t + h, ... on the inputs held over the step, and the outputs are the last sample's.
    """

    law: str

    @classmethod
    def check(cls, planned: PlannedComponent) -> list[ParameterError]:
        """A step asked for the run must be the sample period h; the values must build
        (:meth:`Component.check`); then h must divide the step into n = 1 ..
        :data:`MAX_SAMPLES_PER_STEP` samples (the FMU would refuse the step at t = 0)."""
        h = float(planned.values.get("h", cls.interface.defaults()["h"]))
        step = planned.step_size
        if planned.step_given and not math.isclose(step, h, rel_tol=1e-9, abs_tol=0.0):
            return [ParameterError("step", step, Message(
                f"the controller's sample period h = {h!r} s: pass ", Arg("params", {f"{planned.name}.h": step}),
                " with ", Arg("step", step), ", or ", Arg("step", how="omit")))]
        built = super().check(planned)
        if built:
            return built
        if not (math.isfinite(h) and h > 0):
            return [ParameterError(f"{planned.name}.h", h, "a sample period > 0 [s]")]
        try:
            check_samples_per_step(step, h)  # the FMU's own refusal of the step, named here by the parameter
        except ParameterError:
            return [ParameterError(f"{planned.name}.h", h, Message(
                f"a sample period [s] that divides the communication step {step!r} s (step = n h, n = 1, 2, ..., "
                f"at most MAX_SAMPLES_PER_STEP = {MAX_SAMPLES_PER_STEP}): set both, e.g. ",
                Arg("params", {f"{planned.name}.h": step}), ", or a step of n h"))]
        return []

    def _build(self, p: dict[str, Any]) -> None:
        self.controller: Controller = objects.controller(self.law, p)
        self._samples_key: tuple[float, float] | None = None
        self._samples = 0

    def _initial_outputs(self) -> None:
        self.controller.reset()
        for n in self.interface.names("output"):
            self.values[n] = 0.0

    def step(self, t: float, h: float) -> None:
        self._ensure_built()
        period = self.controller.h
        if (h, period) != self._samples_key:  # the same step every time in a fixed-step run
            self._samples = check_samples_per_step(h, period)
            self._samples_key = (h, period)
        n = self._samples
        v = self.values
        try:
            inputs = [float(v[name]) for name in CONTROLLER_INPUTS]
        except (TypeError, ValueError) as exc:
            raise InputError(str(exc)) from None
        # n samples on the inputs held over the step, as a sampled controller between two
        # communication points; the outputs are the last sample's (held over its period)
        for i in range(n):
            out = self.controller.step(t + i * period, *inputs)
        for name, tau in zip(TORQUES, out.tau):
            v[name] = tau
        for name in self.controller.diagnostic_names:
            v[name] = out.diagnostics[name]

    def _get_internal(self) -> Any:
        return self.controller.get_state()

    def _set_internal(self, internal: Any) -> None:
        self.controller.set_state(internal)


class CtcComponent(ControllerComponent):
    interface = CTC
    law = "ctc"
    model_names = ("CtcController", "CtcControllerNative")


class RafsmscComponent(ControllerComponent):
    interface = RAFSMSC
    law = "rafsmsc"
    model_names = ("RafsmscController", "RafsmscControllerNative")


class CtcIntegralComponent(ControllerComponent):
    interface = CTC_INTEGRAL
    law = "ctc-integral"
    model_names = ("CtcIntegralController",)


class CtcSampledComponent(ControllerComponent):
    interface = CTC_SAMPLED
    law = "ctc-sampled"
    model_names = ("CtcSampledController",)


class RafsmscSampledComponent(ControllerComponent):
    interface = RAFSMSC_SAMPLED
    law = "rafsmsc-sampled"
    model_names = ("RafsmscSampledController",)


#: the component classes, one per FMU interface of :mod:`rapm_cosim.fmu.interface`
CLASSES: tuple[type[Component], ...] = (PlantComponent, TrajectoryComponent, CtcComponent, RafsmscComponent,
                                        CtcIntegralComponent, CtcSampledComponent, RafsmscSampledComponent)
#: interface model name -> its component class
COMPONENTS: dict[str, type[Component]] = {cls.interface.model_name: cls for cls in CLASSES}
#: the ``modelName`` of every FMU of this package -> the component class it runs
BY_MODEL_NAME: dict[str, type[Component]] = {name: cls for cls in CLASSES for name in cls.model_names}
#: ``modelName`` -> the check of its component, for ``RunOptions.component_checks``
COMPONENT_CHECKS: dict[str, ComponentCheck] = {name: cls.check for name, cls in BY_MODEL_NAME.items()}


def _reason(exc: Exception) -> str:
    """What a refusal allows: a ParameterError's ``allowed``, else the message."""
    if isinstance(exc, ParameterError) and exc.allowed:
        return str(exc.allowed)
    return str(exc)


__all__ = ["BY_MODEL_NAME", "CLASSES", "COMPONENTS", "COMPONENT_CHECKS", "Component", "CtcComponent", "CtcIntegralComponent", "CtcSampledComponent",
           "PlantComponent", "RafsmscComponent", "RafsmscSampledComponent",
           "TrajectoryComponent", "PLANT_OUTPUTS", "MAX_SAMPLES_PER_STEP", "SAMPLE_TOLERANCE", "TIME_TOLERANCE",
           "check_samples_per_step", "samples_per_step",
           "step_problem"]
