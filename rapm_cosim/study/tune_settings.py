"""The settings of ``rapm-cosim tune``'s search (:mod:`rapm_cosim.study.tune_search` runs it):
the stop rule (:class:`StopRule`), the default method and population, and how a tuning's
folder claim and ``tune.json`` record the method and the stop test (:func:`search_settings`,
read back by :func:`recorded_search`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError

__all__ = ["METHOD", "POPSIZE", "STOP_TESTS", "UNRECORDED", "StopRule", "recorded_search", "search_settings"]


#: the stop tests a :class:`StopRule` can apply
STOP_TESTS = ("stall", "spread")
#: the default search and points per generation (with :class:`StopRule`'s defaults: the budget
#: docs/studies/tune.md was tuned with; tune_check_budget.md measures it against the others)
METHOD = "cmaes"
POPSIZE = 10


@dataclass(frozen=True)
class StopRule:
    """When a search stops. ``test`` ``stall``: its best J improved by less than ``tol``
    (relative) over the last ``patience`` generations and is not penalised (converged);
    ``spread``: the J of its current population lie within ``tol`` (standard deviation at most
    ``tol`` x |mean|, the test of scipy's ``differential_evolution``) and none is penalised
    (converged). Else it stops after ``maxiter`` generations after the initial population
    (the budget). A stall says the best J stopped moving; a small spread says the whole
    population gathered where it is."""

    maxiter: int = 50
    tol: float = 0.01
    patience: int = 2
    test: str = "spread"

    def __post_init__(self) -> None:
        if not (isinstance(self.maxiter, int) and self.maxiter >= 0):
            raise ParameterError("maxiter", self.maxiter, "an integer >= 0")
        if not (isinstance(self.patience, int) and self.patience >= 1):
            raise ParameterError("patience", self.patience, "an integer >= 1")
        if not (math.isfinite(self.tol) and self.tol >= 0):
            raise ParameterError("tol", self.tol, "a finite number >= 0")
        if self.test not in STOP_TESTS:
            from rapm_cosim.common.validation import did_you_mean

            raise ParameterError("stop", self.test, f"one of {', '.join(STOP_TESTS)}"
                                 f"{did_you_mean(str(self.test), STOP_TESTS)}")

    def converged(self, best: Sequence[float], penalty: float,
                  population: Sequence[float] | np.ndarray = ()) -> bool:
        """``best``: the best J after each batch (the initial population first);
        ``population``: the J of the current population (the ``spread`` test's)."""
        if not best or best[-1] >= penalty:
            return False
        if self.test == "spread":
            pop = np.asarray(population, dtype=float)
            if pop.size < 2 or not np.all(pop < penalty):
                return False
            return bool(np.std(pop) <= self.tol * abs(float(np.mean(pop))))
        if len(best) <= self.patience:
            return False
        old = best[-1 - self.patience]
        return old - best[-1] <= self.tol * abs(old)

    def describe(self) -> str:
        if self.test == "spread":
            when = (f"the J of its current population lie within {100 * self.tol:g} % (standard deviation at most "
                    f"{100 * self.tol:g} % of the mean, scipy's test) and none is penalised (converged)")
        else:
            when = (f"its best J improved by less than {100 * self.tol:g} % over the last {self.patience} "
                    "generations and is not penalised (converged)")
        return (f"a search stops when {when}, else after {self.maxiter} generations after the initial population "
                "(not converged: the budget)")


#: the search of a folder or document that records no method or stop test (made before they existed)
UNRECORDED = {"method": "de", "stop": "stall"}


def search_settings(method: str, test: str) -> dict[str, str]:
    """The search settings a tuning records (its folder's claim, ``tune.json``): the method
    and the stop test where they are not :data:`UNRECORDED`'s, so that a folder or document
    made before the settings existed reads the same (:func:`recorded_search`)."""
    return {k: v for k, v in (("method", method), ("stop", test)) if v != UNRECORDED[k]}


def recorded_search(doc: Mapping[str, Any]) -> tuple[str, str]:
    """The (method, stop test) a claim or ``tune.json`` records (:func:`search_settings`'s inverse)."""
    return str(doc.get("method", UNRECORDED["method"])), str(doc.get("stop", UNRECORDED["stop"]))
