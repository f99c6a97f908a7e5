"""Can FMU B replace FMU A in the shipped systems? What ``rapm-cosim check-swap`` runs.

:func:`check_swap` reads both model descriptions with ``fmpy.read_model_description``
(no FMU is instantiated), finds which component of the shipped systems A is
(:mod:`rapm_cosim.app.systems`: by A's model name, else B's, else the one component whose
connected ports A all has, or ``component=``), and compares:

* **ports** (inputs, outputs, parameters): name, causality, type, variability, unit,
  start value, and for outputs the declared dependencies on inputs
  (``ModelStructure/Outputs``; no ``dependencies`` attribute means every input);
* **capability flags** of the ``CoSimulation`` element (``canGetAndSetFMUstate``,
  ``canSerializeFMUstate``, ``canHandleVariableCommunicationStepSize``,
  ``needsExecutionTool``, ``canBeInstantiatedOnlyOncePerProcess``, ...), whether there is
  a ``CoSimulation`` / ``ModelExchange`` interface, the FMI version, the model name;
* the **default experiment**.

Every difference is a :class:`Difference` with a ``severity``:

* ``blocking``: B cannot replace A in the shipped systems as they are. A port of A that a
  shipped system connects is missing from B (and no rename is found), has another
  causality or type, or a unit that does not convert linearly (or that the unit table does
  not know, so nothing can be proven); a B output declares a dependency on an input that
  A's does not, and that dependency closes an algebraic loop through the shipped
  connections; B has no co-simulation interface, is not FMI 2.0, or its model description
  does not validate (the master reads it with validation on); a parameter that the
  scenarios bind exists in B with another type or a causality that cannot be set.
* ``warning``: a parameter bound by the scenarios is missing from B: the master skips it
  with a warning when B is swapped in (``rapm-cosim run --fmu``), and
  :func:`write_mapping` leaves it out, so B runs with its own value.
* ``note``: everything else (an unconnected port missing or added, a renamed port, a unit
  converted by a factor, another start value, variability, dependencies that close no
  loop, a changed Gauss-Seidel step order, capability flags, default experiment, model
  name).

**Renamed ports.** The mapping from A's ports to B's is built in this order:

1. ``renames={"a": "b"}`` (``--rename a=b``) given by the user;
2. the same name in B;
3. the one B port, not already taken and not named like a port of A, with the same
   causality, the same type, a unit of the same dimension (or no unit on one side), whose
   *normalised* name equals A's: lower case, a trailing ``_<unit>`` suffix equal to the
   port's own unit dropped (``x_mm`` with unit ``mm``), and every character other than a
   letter or digit removed (``v_x``, ``VX``, ``Vx`` and ``vx`` are the same). Two or more such
   candidates are ambiguous: no mapping, the candidates are listed.

A B port that is only *similar* (difflib ratio >= 0.8 of the normalised names, a unique best)
is shown as a suggestion ("did you mean ...? confirm with --rename") but never taken
automatically, so a missing connected port stays blocking until the user confirms it.

**Units** are parsed and converted by :mod:`rapm_cosim.master.units` (the notation and the
unit table are described there). The conversion along a connection is the SSP
``LinearTransformation`` ``end = factor * start + offset`` from the start connector's unit
to the end connector's: a B output ``x`` in ``mm`` feeding an input in ``m`` gets factor
0.001, an input ``tau`` in ``N.mm`` fed from ``N.m`` gets factor 1000.

:func:`write_mapping` writes a shipped system with B in place of A: B's connectors, the
connections renamed and carrying the transformations, and the scenario's parameter bindings
renamed (values converted) or left out where B lacks them. The master applies a
connection's ``LinearTransformation`` to the value it sets
(:mod:`rapm_cosim.master.plan` builds ``Link.factor``/``offset``,
:mod:`rapm_cosim.master.cosim` sets ``factor * value + offset``).

Modules: :mod:`~rapm_cosim.app.check_swap.fmu_info` (reading an FMU),
:mod:`~rapm_cosim.app.check_swap.report` (the report, its differences and its text),
:mod:`~rapm_cosim.app.check_swap.ports` (which B port each A port is),
:mod:`~rapm_cosim.app.check_swap.loops` (output dependencies, algebraic loops, step order),
:mod:`~rapm_cosim.app.check_swap.comparison` (the check, :func:`check_swap`) and
:mod:`~rapm_cosim.app.check_swap.mapping` (the mapped system).
"""

from rapm_cosim.app.check_swap.comparison import check_swap
from rapm_cosim.app.check_swap.fmu_info import FmuInfo, Port, SwapArgumentError, read_fmu
from rapm_cosim.app.check_swap.mapping import write_mapping
from rapm_cosim.app.check_swap.ports import parse_renames
from rapm_cosim.app.check_swap.report import Difference, PortMapping, SwapReport
from rapm_cosim.master.units import parse_unit, unit_transformation

__all__ = [
    "Difference",
    "FmuInfo",
    "Port",
    "PortMapping",
    "SwapArgumentError",
    "SwapReport",
    "check_swap",
    "parse_renames",
    "parse_unit",
    "read_fmu",
    "unit_transformation",
    "write_mapping",
]
