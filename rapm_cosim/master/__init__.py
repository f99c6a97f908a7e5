"""The co-simulation master: SSP system descriptions run on fmpy's FMU2Slave.

Modules, one concept each:

* :mod:`~rapm_cosim.master.ssp` — SSP 1.0 object model, ``.ssd``/``.ssp``/``.ssv`` reader and
  writer, the coercion and type inference of parameter values;
* :mod:`~rapm_cosim.master.plan` — a system resolved against its FMUs: validation (with the
  component checks a run passes), data flow, Gauss-Seidel step order, :class:`RunOptions`;
  its phases in ``plan_fmus``, ``plan_connections``, ``plan_parameters``, ``plan_experiment``,
  its types in ``plan_types``;
* :mod:`~rapm_cosim.master.cosim` — a run (:func:`run`) of the fixed-step loop (Gauss-Seidel
  or Jacobi), and :func:`planned`: a run's plan, made once; its parts:
  :mod:`~rapm_cosim.master.initialization` and :mod:`~rapm_cosim.master.stepping` (the loop);
* :mod:`~rapm_cosim.master.instances` — the FMU instances: loading, per-step calls;
  :mod:`~rapm_cosim.master.calls` the lifecycle calls, :mod:`~rapm_cosim.master.failures`
  a failed call,
  :mod:`~rapm_cosim.master.log_dispatch` the FMUs' log messages,
  :mod:`~rapm_cosim.master.instance_cache` the instances kept between runs;
* :mod:`~rapm_cosim.master.results` — the rows streamed to the CSV and kept as the run's
  :class:`~rapm_cosim.common.results.Results`;
* :mod:`~rapm_cosim.master.errors` — exceptions and :class:`CosimWarning`.

This package imports fmpy lazily (when FMUs are read or run); ``import rapm_cosim`` does
not import it at all.
"""

from rapm_cosim.master.cosim import check_system, fmu_alone, load_system, planned, run
from rapm_cosim.master.dependencies import gauss_seidel_order
from rapm_cosim.master.errors import (
    PHASES,
    CosimError,
    CosimWarning,
    InvalidParameterError,
    SspError,
    SystemValidationError,
)
from rapm_cosim.master.plan import Algorithm, Plan, RunOptions
from rapm_cosim.master.ssp import (
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    Enumeration,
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
    "PHASES",
    "CosimError",
    "CosimWarning",
    "DefaultExperiment",
    "InvalidParameterError",
    "LinearTransformation",
    "Parameter",
    "ParameterBinding",
    "Plan",
    "RunOptions",
    "SspError",
    "SystemDescription",
    "SystemValidationError",
    "Enumeration",
    "Unit",
    "check_system",
    "fmu_alone",
    "gauss_seidel_order",
    "load_system",
    "planned",
    "read_ssd",
    "read_ssp",
    "read_system",
    "run",
    "write_ssd",
    "write_ssp",
]
