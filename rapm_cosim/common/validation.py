"""Validation of scalar parameters, shared by every parameter object of the package.

Each check returns the value as a float or raises
:class:`~rapm_cosim.common.errors.ParameterError` naming the field, the value and what is
allowed. Booleans are rejected; any ``numbers.Real`` (numpy scalars included) is accepted.
"""

from __future__ import annotations

import math
import numbers

from rapm_cosim.common.errors import ParameterError


def positive(name: str, value: float) -> float:
    """``value`` as a float if it is a finite real number > 0, else ParameterError naming ``name``."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise ParameterError(name, value, "a positive real number")
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(name, value, "a finite number > 0")
    return float(value)


def non_negative(name: str, value: float) -> float:
    """``value`` as a float if it is a finite real number >= 0, else ParameterError naming ``name``."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise ParameterError(name, value, "a non-negative real number")
    if not math.isfinite(value) or value < 0.0:
        raise ParameterError(name, value, "a finite number >= 0")
    return float(value)


def finite(name: str, value: float) -> float:
    """``value`` as a float if it is a finite real number, else ParameterError naming ``name``."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise ParameterError(name, value, "a finite real number")
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite real number")
    return float(value)
