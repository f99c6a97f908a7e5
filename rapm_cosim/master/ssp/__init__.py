"""SSP 1.0 system descriptions and parameter values: the object model, the reader, the writer.

* :mod:`~rapm_cosim.master.ssp.model` — the frozen dataclasses of a flat, fixed-step system
  (:class:`SystemDescription`, :class:`Component`, :class:`Connector`, :class:`Connection`,
  :class:`ParameterBinding`, :class:`Parameter`, :class:`Unit`, :class:`DefaultExperiment`);
* :mod:`~rapm_cosim.master.ssp.values` — the one coercion of a value to an FMI/SSP type
  (:func:`coerce_value`) and the one inference of a Python value's SSP type
  (:func:`ssp_type`);
* :mod:`~rapm_cosim.master.ssp.reader` — ``.ssd``, ``.ssp`` and ``.ssv`` reading
  (:func:`read_system`, :func:`read_ssd`, :func:`read_ssp`, :func:`read_parameter_values`):
  the systems and components of a description, with the parts it reads through
  :mod:`~rapm_cosim.master.ssp.documents` (XML through the bounded reader, every problem in
  one report, :class:`SspProblems`), :mod:`~rapm_cosim.master.ssp.connections` (connectors,
  connections, units), :mod:`~rapm_cosim.master.ssp.parameter_bindings` (parameter bindings,
  ``.ssv`` sets, ``.ssm`` mappings) and :mod:`~rapm_cosim.master.ssp.sources` (the files a
  description names, the FMU of a component: :func:`materialize_fmu`);
* :mod:`~rapm_cosim.master.ssp.hierarchy` — nested systems and system connectors flattened
  into one :class:`SystemDescription` (components named by path);
* :mod:`~rapm_cosim.master.ssp.writer` — ``.ssd``, ``.ssp`` and ``.ssv`` writing, atomic
  (:func:`write_ssd`, :func:`write_ssp`, :func:`write_parameter_values`).
"""

from rapm_cosim.master.ssp.documents import SspProblems, raise_problems
from rapm_cosim.master.ssp.model import (
    KINDS,
    SSC,
    SSD,
    SSV,
    TYPES,
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    Enumeration,
    Parameter,
    ParameterBinding,
    SystemDescription,
    Unit,
    ValueMapping,
)
from rapm_cosim.master.ssp.reader import read_parameter_values, read_ssd, read_ssp, read_system
from rapm_cosim.master.ssp.sources import (
    check_fmu,
    component_origin,
    contained_source,
    fmu_file,
    fmu_where,
    materialize_fmu,
    relative_source,
)
from rapm_cosim.master.ssp.values import Value, ValueCoercionError, coerce_value, ssp_type
from rapm_cosim.master.ssp.writer import (
    connectors_from_fmus,
    write_parameter_values,
    write_ssd,
    write_ssp,
)
from rapm_cosim.master.units import LinearTransformation

__all__ = [
    "KINDS",
    "SSC",
    "SSD",
    "SSV",
    "TYPES",
    "Component",
    "Connection",
    "Connector",
    "DefaultExperiment",
    "Enumeration",
    "LinearTransformation",
    "Parameter",
    "ParameterBinding",
    "SystemDescription",
    "Unit",
    "Value",
    "ValueCoercionError",
    "ValueMapping",
    "SspProblems",
    "check_fmu",
    "coerce_value",
    "component_origin",
    "connectors_from_fmus",
    "contained_source",
    "fmu_file",
    "fmu_where",
    "materialize_fmu",
    "raise_problems",
    "read_parameter_values",
    "read_ssd",
    "read_ssp",
    "read_system",
    "relative_source",
    "ssp_type",
    "write_parameter_values",
    "write_ssd",
    "write_ssp",
]
