"""What one run is, and the one chain that gives its parameters.

A :class:`RunSpec` names the system, the scenario, the user's parameter values, the run's
settings and the backend that runs it: ``"cosim"`` (the fmpy master runs a system of FMUs)
or ``"inprocess"`` (the closed loop of :mod:`rapm_cosim.sim`, the reference the
co-simulation reproduces). :func:`resolve_parameters` is the only place where a run's
parameters are layered, in this order, each layer overriding the ones before it:

1. the interface defaults of the shipped FMUs (in process only: a system of FMUs has its own);
2. the scenario's values (:func:`~rapm_cosim.sim.scenarios.scenario_parameters`, the
   initial state on the run's reference path), unless the system binds them itself;
3. the controller variant's gains (``rafsmsc-const``: ``controller.fuzzy = False``);
4. the user's values (``controller.A_x``, ``plant.m_payload``, ``trajectory.omega``);
5. in process, the run's settings: ``step`` is ``controller.h``, ``substeps`` is
   ``plant.substeps`` (a co-simulation's FMUs keep their own: the app refuses a step that
   is not the controller's ``h``, and a study sets ``controller.h`` as a parameter).

The co-simulation backend passes layers 2 to 5 to the master as parameter overrides; the
in-process backend builds its controller, plant and reference from layers 1 to 5 with
:mod:`rapm_cosim.fmu.objects`, as the FMUs do.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.model.parameters import ManipulatorParams

__all__ = ["BACKENDS", "COMPONENTS", "ResolvedParameters", "RunSettings", "RunSpec", "plant_parameters",
           "resolve_parameters"]

#: the backends :func:`rapm_cosim.execution.execute` runs a spec with
BACKENDS = ("cosim", "inprocess")
#: the components of the in-process loop, named as in the shipped systems
COMPONENTS = ("controller", "plant", "trajectory")

Backend = Literal["cosim", "inprocess"]


@dataclass(frozen=True)
class RunSettings:
    """How a run is run and what it writes (every field has the default of ``rapm-cosim run``).

    Attributes
    ----------
    controller : str or None
        The controller variant (a registry name: ``ctc``, ``rafsmsc-const``, ...) whose gains
        are bound on the component ``controller`` (in process: the controller that runs).
    stop_time, step : float or None
        [s]; None: the system's default experiment (in process: 6.283 s and the controller's ``h``).
    substeps : int or None
        RK4 steps of the plant per step (``plant.substeps``; None: the plant's own).
    algorithm : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    out : Path or None
        The run's folder (None: nothing written).
    files : {"run", "csv"}
        ``run``: ``results.csv``, ``results.units.json`` and ``metrics.json`` in a locked
        folder (:class:`~rapm_cosim.sim.run_folder.RunFolder`); ``csv``: ``out/results.csv``
        only (a study's kept rows).
    overwrite, keep_rows, progress
        As :func:`rapm_cosim.run` takes them.
    bind_scenario : bool
        False: the system binds the scenario's values itself (a shipped system built for it).
    name : str or None
        The system's name in the outcome (default: ``str(spec.system)``).
    fmus : Mapping[str, str]
        ``component -> FMU`` swaps (co-simulation).
    refuse_ignored_values, strict, solver, tolerance
        The master's options (:class:`rapm_cosim.master.RunOptions`).
    instances : object or None
        An :class:`~rapm_cosim.master.cosim.InstanceCache` whose FMU instances are reused.
    """

    controller: str | None = None
    stop_time: float | None = None
    step: float | None = None
    substeps: int | None = None
    algorithm: str = "gauss-seidel"
    out: Path | None = None
    files: Literal["run", "csv"] = "run"
    overwrite: bool = False
    keep_rows: bool = True
    progress: Callable[[float, float], None] | None = None
    bind_scenario: bool = True
    name: str | None = None
    fmus: Mapping[str, str] = field(default_factory=dict)
    refuse_ignored_values: bool = False
    strict: bool = False
    solver: str = "cvode"
    tolerance: float | None = None
    instances: Any = None


@dataclass(frozen=True)
class RunSpec:
    """One run: what runs, in which scenario, with which values, how, and on which backend.

    Attributes
    ----------
    system : object
        Co-simulation: a system description or an ``.ssd``/``.ssp``/``.fmu`` path. In
        process: the controller's name (``settings.controller`` defaults to it).
    scenario : str or None
        The scenario whose values are bound (None: none).
    parameters : Mapping[str, Any]
        The user's ``component.name`` values.
    options : RunSettings
        How it runs and what it writes.
    backend : {"cosim", "inprocess"}
    """

    system: Any
    scenario: str | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)
    options: RunSettings = field(default_factory=RunSettings)
    backend: Backend = "cosim"

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ParameterError("backend", self.backend, f"one of {', '.join(BACKENDS)}")

    @property
    def name(self) -> str:
        """The system's name in the outcome."""
        return self.options.name if self.options.name is not None else str(self.system)

    @property
    def controller(self) -> str | None:
        """The controller variant (in process: the controller that runs)."""
        if self.options.controller is not None:
            return self.options.controller
        return str(self.system) if self.backend == "inprocess" else None


@dataclass(frozen=True)
class ResolvedParameters:
    """A run's parameters after the chain of :func:`resolve_parameters`.

    Attributes
    ----------
    defaults : Mapping[str, Mapping[str, Any]]
        Component -> the interface defaults of its shipped FMU (layer 1; empty for a
        co-simulation, whose FMUs have their own).
    overrides : Mapping[str, Any]
        ``component.name`` -> value of layers 2 to 5, in their order.
    """

    defaults: Mapping[str, Mapping[str, Any]]
    overrides: Mapping[str, Any]

    def component(self, name: str) -> dict[str, Any]:
        """Every parameter of component ``name``: its defaults, then its overrides."""
        prefix = name + "."
        return {**self.defaults.get(name, {}),
                **{k[len(prefix):]: v for k, v in self.overrides.items() if k.startswith(prefix)}}


def resolve_parameters(spec: RunSpec) -> ResolvedParameters:
    """The parameters of ``spec``: interface defaults, scenario, controller variant, user
    values, run settings (see the module's docstring).

    In process, a user's name must be a parameter of ``controller``, ``plant`` or
    ``trajectory`` (``controller.h`` and ``plant.substeps`` are the settings ``step`` and
    ``substeps``), and a value given as text is converted to the parameter's type.

    Raises
    ------
    ParameterError
        An unknown controller, scenario or (in process) parameter name, or a text value
        that is not of its parameter's type.
    """
    from rapm_cosim.control.registry import CONTROLLERS, controller_law
    from rapm_cosim.fmu import objects
    from rapm_cosim.fmu.interface import LAW_INTERFACES, PLANT, TRAJECTORY
    from rapm_cosim.sim.scenarios import scenario_parameters

    opts = spec.options
    controller = spec.controller
    user = dict(spec.parameters)
    defaults: dict[str, dict[str, Any]] = {}
    if spec.backend == "inprocess":
        if controller is None:
            raise ParameterError("controller", None, "the controller of the in-process run")
        ifaces = {"controller": LAW_INTERFACES[controller_law(controller)], "plant": PLANT, "trajectory": TRAJECTORY}
        defaults = {name: dict(iface.defaults()) for name, iface in ifaces.items()}
        user = _checked(user, ifaces)
    elif controller is not None:
        controller_law(controller)  # an unknown name is refused here, naming the known ones
    overrides: dict[str, Any] = {}
    if spec.scenario is not None and opts.bind_scenario:
        trajectory = {**TRAJECTORY.defaults(), **{k.partition(".")[2]: v for k, v in user.items()
                                                  if k.startswith("trajectory.")}}
        overrides.update(scenario_parameters(spec.scenario, objects.trajectory(trajectory)))
    if controller is not None:
        overrides.update({f"controller.{k}": v for k, v in CONTROLLERS[controller][1].items()})
    overrides.update(user)
    if spec.backend == "inprocess":  # a co-simulation's FMUs keep theirs (the planner checks step against h)
        if opts.step is not None:
            overrides["controller.h"] = opts.step
        if opts.substeps is not None:
            overrides["plant.substeps"] = opts.substeps
    return ResolvedParameters(defaults, overrides)


def _checked(params: Mapping[str, Any], ifaces: Mapping[str, Any]) -> dict[str, Any]:
    """``params`` of the in-process run: names of the components' parameters, text values
    as their types (``--param controller.A_x=80``)."""
    from rapm_cosim.common.validation import did_you_mean

    out: dict[str, Any] = {}
    for key, value in params.items():
        comp, _, var = str(key).partition(".")
        if comp not in ifaces:
            raise ParameterError("params", key, "a name component.parameter with component one of "
                                 f"{', '.join(ifaces)}{did_you_mean(comp, ifaces)}")
        types = {v.name: v.type for v in ifaces[comp].variables if v.causality == "parameter"}
        if var not in types:
            raise ParameterError("params", key, f"a parameter of {comp}{did_you_mean(var, types)}: one of "
                                 f"{', '.join(types)}")
        if (comp, var) in (("controller", "h"), ("plant", "substeps")):
            raise ParameterError("params", f"{comp}.{var}",
                                 f"no {comp}.{var} override: pass {'step' if var == 'h' else var}=<value> instead")
        out[str(key)] = _coerce(str(key), value, types[var])
    return out


def _coerce(name: str, value: Any, vtype: str) -> Any:
    """A parameter given as text (``--param controller.A_x=80``) as its FMU type's value."""
    if not isinstance(value, str):
        return value
    text = value.strip()
    try:
        if vtype == "Boolean":
            flag = {"true": True, "1": True, "false": False, "0": False}.get(text.lower())
            if flag is None:
                raise ValueError(text)
            return flag
        return int(text) if vtype == "Integer" else float(text)
    except ValueError:
        raise ParameterError(name, value, f"a {vtype} value") from None


def plant_parameters(plant: ManipulatorParams | Mapping[str, Any],
                     params: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``plant.*`` parameters of a plant given as a :class:`ManipulatorParams` (every mechanism
    parameter) or as a mapping of RapmPlant parameter names (``m_a1``, ``m_payload``, ``fc_1``,
    ``x0``, ...; the ``plant.`` prefix is optional). A name that ``params`` sets as well is
    refused (which one is meant would be a guess)."""
    if isinstance(plant, ManipulatorParams):
        flat: Mapping[str, Any] = plant.to_flat()
    elif isinstance(plant, Mapping):
        flat = plant
    else:
        raise ParameterError("plant", type(plant).__name__, "a ManipulatorParams or a mapping of plant parameters")
    out: dict[str, Any] = {}
    for name, value in flat.items():
        key = str(name) if str(name).startswith("plant.") else f"plant.{name}"
        if params and key in params:
            raise ParameterError("plant", key, f"a plant parameter that params does not set too (params has "
                                 f"{key} = {params[key]!r})")
        out[key] = value
    return out
