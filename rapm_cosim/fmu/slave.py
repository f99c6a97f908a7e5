"""The generic pythonfmu adapter: one FMI 2.0 co-simulation slave over a :mod:`rapm_cosim.fmu.components` class.

The FMI-independent part (state machine, checks, FMU state, the workarounds below) is
:class:`rapm_cosim.fmu.slave_core.ComponentSlaveCore`, shared with the FMI 3.0 binding
:mod:`rapm_cosim.fmu.slave3` (pythonfmu3); this module binds it to pythonfmu 0.7.0.

Runs only inside FMUs (it imports pythonfmu; nothing else in the package imports it).
Each slave script in ``fmu_src/`` subclasses :class:`ComponentSlave` with its
component class and the model name as the class name.

What pythonfmu 0.7.0's export library does with the Python side (``PySlaveInstance.cpp``
and ``fmi2.cpp`` at commit 6e6f489, the sources of 0.7.0), and what this adapter does about it:

* **Statuses.** A Python method can only make an FMI call return ``fmi2OK``, or
  ``fmi2Discard`` (``do_step`` returning False), or ``fmi2Fatal`` (any exception escaping
  it). ``fmi2Error`` and ``fmi2Warning`` are unreachable from Python.
* **An exception frees the instance.** Before returning ``fmi2Fatal`` the export library
  releases its references to the slave class, the slave instance and its log queue but
  keeps the dangling pointers: the next call on the instance (even ``fmi2FreeInstance``)
  used freed objects and crashed the host (measured: an ``AttributeError`` on a recycled
  object, then a segmentation fault in ``fmi2Terminate``). Every FMI entry point here is
  wrapped by :func:`_fmi_entry`, which, when an exception escapes, first adds one
  reference to each of those three objects (never released). The
  instance then stays valid: a host that keeps calling it (or frees it) is safe, and a
  host that follows FMI 2.0 and never calls it again leaks one instance.
* **No FMI state machine.** pythonfmu forwards every call whatever the instance's state;
  :class:`ComponentSlave` tracks it (``instantiated`` -> ``initialization`` ->
  ``stepping`` -> ``terminated``) and answers calls out of sequence:
  ``fmi2DoStep`` outside stepping is logged (status error) and returns ``fmi2Discard``;
  ``fmi2SetupExperiment``/``fmi2EnterInitializationMode`` other than first, a second or
  early ``fmi2ExitInitializationMode``, setting a fixed parameter after initialization,
  an output, anything after ``fmi2Terminate``, an unknown value reference or one of the
  wrong type are logged and refused by raising :class:`FmiCallRefused` (the call returns
  ``fmi2Fatal``, nothing is changed, the instance stays usable). ``fmi2Terminate`` is
  always accepted (a warning is logged when it comes before the initialization ended or
  twice): it is the call a master makes while cleaning up after a failure.
* **fmi2Reset** makes a new Python instance of the slave class: every variable,
  parameters included, returns to its default, and the state machine to
  ``instantiated``. A host must set the parameters again after a reset.
* **FMU state.** ``fmi2GetFMUstate`` keeps whatever ``_get_fmu_state`` returns; here that
  is an immutable JSON document (bytes) of the component's complete state (variables,
  integrator state, controller state, noise generator) and of the state machine, so a
  saved state cannot be changed by later steps; serialization (``_fmu_state_to_bytes``,
  ``_fmu_state_from_bytes``, static methods called on the class) passes those bytes through
  and never raises (an exception there would free an instance it cannot compensate);
  ``fmi2SetFMUstate`` checks the document (format, model name) and refuses a foreign or
  corrupt one. Floats round-trip exactly (``repr``; NaN and infinities as JSON
  extensions).
* **One interpreter per process.** pythonfmu imports every Python FMU into the same
  interpreter and ``sys.modules``, so the first ``rapm_cosim`` imported (the host's own,
  or the bundled copy of the first FMU instantiated) is the one every FMU runs. At
  instantiation the slave compares the ``__version__`` of its FMU's bundled copy with
  the running one and refuses to instantiate on a mismatch (``fmi2Instantiate`` returns
  NULL), unless the environment variable ``RAPM_COSIM_ALLOW_MIXED_VERSIONS=1`` is set
  (then it logs a warning); at the same version, a bundled copy whose files differ from
  the running package's is logged as a warning. The FMU's version is written as the
  modelDescription's ``version`` attribute.

Checks of a step (:func:`rapm_cosim.fmu.components.step_problem`): ``fmi2DoStep`` with a
step size that is not finite and > 0, a communication point that is not finite, or one that
differs from the FMU's own time (the start time, then the end of its last step; restored
with an FMU state) by more than ``TIME_TOLERANCE`` (1e-9 relative to max(1 s, |t|)) is
refused: the reason is logged with status error and the call returns fmi2Discard (fmi2Error
is unreachable from Python; discard leaves the instance usable, unlike fatal, and nothing
changed). pythonfmu also reports fmi2Terminated = true after a discard; the project's master
treats a discard with an error message logged as a failure, not a terminate request.

Failure path of a step: a domain error (or any exception) in ``do_step`` is logged with
status error and the step returns False, which pythonfmu reports as fmi2Discard;
the host process is never brought down by it.
"""

from __future__ import annotations

from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from rapm_cosim.fmu.interface import Variable
from rapm_cosim.fmu.slave_core import ComponentSlaveCore, FmiCallRefused, _fmi_entry, keep_module_globals

#: ``keep_module_globals`` is what each FMI 2.0 slave script calls at top level (the FMI 3.0 one,
#: :mod:`rapm_cosim.fmu.slave3`, has its own), so it is imported from here
__all__ = ["ComponentSlave", "FmiCallRefused", "keep_module_globals"]

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {"input": Fmi2Causality.input, "output": Fmi2Causality.output, "parameter": Fmi2Causality.parameter}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete, "tunable": Fmi2Variability.tunable}


class ComponentSlave(ComponentSlaveCore, Fmi2Slave):
    """Declares the component's FMI 2.0 interface and forwards every FMI call to it."""

    FMI = "fmi2"
    STATUS = Fmi2Status

    def __init__(self, **kwargs: Any) -> None:
        Fmi2Slave.__init__(self, **kwargs)
        self._setup_component()

    def _variable(self, v: Variable, getter: Any, setter: Any) -> Any:
        return _TYPES[v.type](v.name, causality=_CAUSALITY[v.causality], variability=_VARIABILITY[v.variability],
                              description=v.description, getter=getter, setter=setter)

    def _experiment(self, start: float, stop: float, step: float) -> Any:
        return DefaultExperiment(start_time=start, stop_time=stop, step_size=step)

    @_fmi_entry
    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._set("Real", vrs, values)

    @_fmi_entry
    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._set("Integer", vrs, values)

    @_fmi_entry
    def get_real(self, vrs: list[int]) -> list[float]:
        return self._get("Real", vrs)

    @_fmi_entry
    def get_integer(self, vrs: list[int]) -> list[int]:
        return self._get("Integer", vrs)

