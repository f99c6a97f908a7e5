"""One run: its specification, its parameters, its execution on one of two backends, its outcome.

May import: :mod:`rapm_cosim.common`, :mod:`rapm_cosim.model`, :mod:`rapm_cosim.control`,
:mod:`rapm_cosim.fmu`, :mod:`rapm_cosim.sim` and :mod:`rapm_cosim.master`. Imported by
:mod:`rapm_cosim.study` and :mod:`rapm_cosim.app`.
"""

from rapm_cosim.execution.execute import execute
from rapm_cosim.execution.outcome import ErrorRecord, Outcome, Provenance, RunFacts
from rapm_cosim.execution.spec import ResolvedParameters, RunSettings, RunSpec, resolve_parameters

__all__ = ["ErrorRecord", "Outcome", "Provenance", "ResolvedParameters", "RunFacts", "RunSettings", "RunSpec",
           "execute", "resolve_parameters"]
