"""What ``check-swap`` reads of an FMU: its ports, capability flags, default experiment and units."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import RapmError
from rapm_cosim.master.dependencies import declared_dependencies
from rapm_cosim.master.fmi3 import interface_problems, is_fmi3, master_view
from rapm_cosim.master.units import Dims, unit_definitions

#: the CoSimulation flags compared (FMI 2.0)
CAPABILITIES = (
    "needsExecutionTool", "canHandleVariableCommunicationStepSize", "canInterpolateInputs",
    "maxOutputDerivativeOrder", "canRunAsynchronuously", "canBeInstantiatedOnlyOncePerProcess",
    "canNotUseMemoryManagementFunctions", "canGetAndSetFMUstate", "canSerializeFMUstate",
    "providesDirectionalDerivative",
)

class SwapArgumentError(RapmError, ValueError):
    """A bad argument or an unreadable FMU (the CLI exits with 2)."""


@dataclass(frozen=True)
class Port:
    """One variable of an FMU. ``depends``: for an output, the inputs it depends on (None:
    the attribute is absent, so every input)."""

    name: str
    causality: str
    type: str
    variability: str | None
    unit: str | None
    start: str | None
    depends: tuple[str, ...] | None = None


@dataclass(frozen=True)
class FmuInfo:
    """What the check needs of one FMU's model description."""

    path: Path
    fmi_version: str
    model_name: str
    co_simulation: dict[str, Any] | None  # capability flags; None: no CoSimulation element
    model_exchange: bool
    default_experiment: dict[str, str | None]
    ports: dict[str, Port]
    units: dict[str, tuple[float, float, Dims]]
    validation_error: str | None = None
    #: what the master cannot run in an FMI 3.0 FMU (clocks, arrays, other types), each naming the variable
    unsupported: tuple[str, ...] = ()

    def inputs(self) -> tuple[str, ...]:
        return tuple(n for n, p in self.ports.items() if p.causality == "input")

    def deps(self, output: str) -> frozenset[str]:
        """The inputs ``output`` depends on (every input if undeclared)."""
        d = self.ports[output].depends
        return frozenset(self.inputs() if d is None else d)


def read_fmu(path: str | Path) -> FmuInfo:
    """Read an FMU's model description (SwapArgumentError naming the file if it cannot)."""
    from fmpy import read_model_description

    from rapm_cosim.common.archives import check_zip_file
    from rapm_cosim.common.errors import LimitError
    from rapm_cosim.master.model_descriptions import identity_problem

    path = Path(path)
    if not path.exists():
        raise SwapArgumentError(f"{path}: no such file")
    if not path.is_file():  # a device (/dev/zero), a FIFO or a folder: never opened
        raise SwapArgumentError(f"{path}: not a regular file (an .fmu archive is expected)")
    try:
        check_zip_file(path, "FMU")  # bounded: member count, sizes, ratio, the model description
    except LimitError as exc:
        raise SwapArgumentError(str(exc)) from None
    problem = identity_problem(path)  # an unknown fmiVersion, an FMI 3.0 valueReference held twice
    if problem is not None:
        raise SwapArgumentError(f"{path}: {problem}")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:
        raise SwapArgumentError(f"{path}: cannot read an FMI model description from it: {exc}") from None
    error = None
    try:
        read_model_description(str(path), validate=True)
    except Exception as exc:
        error = str(exc)
    unsupported: tuple[str, ...] = ()
    if is_fmi3(md):
        # the ports in the master's types (Float64 as Real, Int32 as Integer...), as it runs them
        unsupported = tuple(interface_problems(str(md.modelName), path, md))
        md = master_view(md)
    cs = None
    if md.coSimulation is not None:
        cs = {k: getattr(md.coSimulation, k, None) for k in CAPABILITIES}
    de = md.defaultExperiment
    experiment = {k: (None if de is None else getattr(de, k, None))
                  for k in ("startTime", "stopTime", "tolerance", "stepSize")}
    declared = declared_dependencies(md)
    ports: dict[str, Port] = {}
    for v in md.modelVariables:
        start = None if v.start is None else str(v.start)
        ports[v.name] = Port(v.name, v.causality, v.type, v.variability, v.unit, start, declared.get(v.name))
    units = unit_definitions(md)
    return FmuInfo(path=path, fmi_version=str(md.fmiVersion), model_name=str(md.modelName), co_simulation=cs,
                   model_exchange=md.modelExchange is not None, default_experiment=experiment, ports=ports,
                   units=units, validation_error=error, unsupported=unsupported)
