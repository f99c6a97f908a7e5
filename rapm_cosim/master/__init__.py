"""The co-simulation master: SSP system descriptions run on fmpy's FMU2Slave.

Modules, one concept each:

* :mod:`~rapm_cosim.master.ssp` — SSP 1.0 object model, ``.ssd``/``.ssp``/``.ssv`` reader and
  writer, the coercion and type inference of parameter values;
* :mod:`~rapm_cosim.master.plan` — a system resolved against its FMUs: validation, data
  flow, Gauss-Seidel step order, :class:`RunOptions`;
* :mod:`~rapm_cosim.master.cosim` — the fixed-step loop (Gauss-Seidel or Jacobi);
* :mod:`~rapm_cosim.master.results` — the streamed CSV and :class:`CosimResult`;
* :mod:`~rapm_cosim.master.errors` — exceptions and :class:`CosimWarning`.

This package imports fmpy lazily (when FMUs are read or run); ``import rapm_cosim`` does
not import it at all.
"""

from rapm_cosim.master.cosim import check_system, run
from rapm_cosim.master.dependencies import gauss_seidel_order
from rapm_cosim.master.errors import CosimError, CosimWarning, SspError, SystemValidationError
from rapm_cosim.master.plan import Algorithm, Plan, RunOptions
from rapm_cosim.master.results import CosimResult, read_csv
from rapm_cosim.master.ssp import (
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    LinearTransformation,
    Parameter,
    ParameterBinding,
    SystemDescription,
    Unit,
    read_ssd,
    read_ssp,
    read_system,
    write_ssd,
    write_ssp,
)

__all__ = [
    "Algorithm",
    "Component",
    "Connection",
    "Connector",
    "CosimError",
    "CosimResult",
    "CosimWarning",
    "DefaultExperiment",
    "LinearTransformation",
    "Parameter",
    "ParameterBinding",
    "Plan",
    "RunOptions",
    "SspError",
    "SystemDescription",
    "SystemValidationError",
    "Unit",
    "check_system",
    "gauss_seidel_order",
    "read_csv",
    "read_ssd",
    "read_ssp",
    "read_system",
    "run",
    "write_ssd",
    "write_ssp",
]
