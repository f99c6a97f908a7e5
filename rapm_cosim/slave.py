"""The generic pythonfmu adapter: one FMI 2.0 co-simulation slave over a :mod:`rapm_cosim.components` class.

Runs only inside FMUs (it imports pythonfmu; nothing else in the package imports it).
Each slave script in ``fmu_src/`` subclasses :class:`ComponentSlave` with its
component class and the model name as the class name.

Failure path: a domain error (or any exception) in ``do_step`` is logged with
status error and the step returns False, which pythonfmu reports as fmi2Discard;
the host process is never brought down by it.
"""

from __future__ import annotations

import traceback
from typing import Any, ClassVar

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status
from pythonfmu.default_experiment import DefaultExperiment

from .components import Component
from .errors import RapmError

#: references that compensate a reference-count bug of pythonfmu's export library (see
#: :func:`keep_module_globals`)
_GLOBALS_KEPT: list[dict] = []


def keep_module_globals(module_globals: dict) -> None:
    """Work around pythonfmu's over-release of the slave module's namespace.

    pythonfmu's ``findClass`` (``PySlaveInstance.cpp``, read at commit 6e6f489, the
    sources of 0.6.9+/0.7.0) takes the slave module's ``__dict__`` with
    ``PyModule_GetDict`` (a borrowed reference) and then ``Py_DECREF``s it: every
    ``fmi2Instantiate`` releases one reference too many. It also re-executes the
    slave script in that namespace at every instantiation. A slave module whose
    functions are defined elsewhere holds few references to its namespace, so after
    an instantiation or two the namespace is freed while the module still points at
    it; the next access to the module (``module.__file__``) crashes the process
    (measured: a segmentation fault in the master after the first run).
    Each slave script calls this at top level, so each execution adds back exactly
    the one reference that the instantiation takes away.
    """
    _GLOBALS_KEPT.append(module_globals)


_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {"input": Fmi2Causality.input, "output": Fmi2Causality.output, "parameter": Fmi2Causality.parameter}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete, "tunable": Fmi2Variability.tunable}
_CAST = {"Real": float, "Integer": int, "Boolean": bool}


class ComponentSlave(Fmi2Slave):
    """Declares the component's FMI interface and forwards every FMI call to it."""

    component_class: ClassVar[type[Component]]

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        comp = self.component = self.component_class()
        iface = comp.interface
        self.modelName = iface.model_name
        self.description = iface.description
        start, stop, step = iface.default_experiment
        self.default_experiment = DefaultExperiment(start_time=start, stop_time=stop, step_size=step)
        for v in iface.variables:
            cast = _CAST[v.type]
            self.register_variable(_TYPES[v.type](
                v.name, causality=_CAUSALITY[v.causality], variability=_VARIABILITY[v.variability],
                description=v.description,
                getter=(lambda n=v.name, c=cast, get=comp.get: c(get(n))),
                setter=(lambda value, n=v.name, c=cast: comp.set(n, c(value)))))

    # ---------------------------------------------------------------- FMI calls
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self.component.start_time = float(start_time)

    def enter_initialization_mode(self) -> None:
        self._guard(self.component.enter_initialization_mode, self.component.start_time)

    def exit_initialization_mode(self) -> None:
        self._guard(self.component.exit_initialization_mode)

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            self.component.step(current_time, step_size)
        except RapmError as exc:
            self.log(f"{self.modelName} at t = {current_time!r} s: {exc}", Fmi2Status.error)
            return False
        except Exception:  # noqa: BLE001 - report, never bring the host down
            self.log(f"{self.modelName} at t = {current_time!r} s: internal error\n{traceback.format_exc()}",
                     Fmi2Status.error)
            return False
        return True

    def _guard(self, fn: Any, *args: Any) -> None:
        try:
            fn(*args)
        except Exception as exc:
            self.log(f"{self.modelName}: {exc}", Fmi2Status.error)
            raise

    # ---------------------------------------------------------------- FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        return self.component.get_state()

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.component.set_state(state)
