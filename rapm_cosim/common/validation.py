"""Validation of scalar parameters, shared by every parameter object of the package.

Each check returns the value as a float or raises
:class:`~rapm_cosim.common.errors.ParameterError` naming the field, the value and what is
allowed. Booleans are rejected; any ``numbers.Real`` (numpy scalars included) is accepted.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Sequence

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


def check_vector(name: str, value: Sequence[float], n: int, *, positive: bool = False,
                 non_negative: bool = False) -> tuple[float, ...]:
    """Validate a gain vector: length ``n`` of finite numbers (> 0 / >= 0 as asked)."""
    try:
        vals = tuple(value)
    except TypeError:
        raise ParameterError(name, value, f"a sequence of {n} numbers") from None
    if len(vals) != n:
        raise ParameterError(name, value, f"shape ({n},) but found ({len(vals)},)")
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise ParameterError(name, value, f"{n} finite numbers")
        if positive and v <= 0:
            raise ParameterError(name, value, f"{n} numbers > 0")
        if non_negative and v < 0:
            raise ParameterError(name, value, f"{n} numbers >= 0")
    return tuple(float(v) for v in vals)


def check_scalar(name: str, value: float, *, positive: bool = False, non_negative: bool = False,
                 allow_inf: bool = False) -> float:
    """Validate a scalar gain: a real number (finite unless ``allow_inf`` allows +inf; > 0 / >= 0 as asked)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value):
        raise ParameterError(name, value, "a real number")
    if math.isinf(value) and not (allow_inf and value > 0):
        raise ParameterError(name, value, "a finite number")
    if positive and value <= 0:
        raise ParameterError(name, value, "a number > 0")
    if non_negative and value < 0:
        raise ParameterError(name, value, "a number >= 0")
    return float(value)


def non_negative_int(name: str, value: int) -> int:
    """``value`` as an int if it is an integer >= 0 (numpy integers included), else ParameterError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ParameterError(name, value, "an integer >= 0")
    return int(value)


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """`` (did you mean a, b?)`` with the candidates close to ``name``, or ``""``."""
    close = difflib.get_close_matches(str(name), list(candidates), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(close)}?)" if close else ""


def finite_or_none(text: object) -> float | None:
    """``text`` as a finite float (a declared bound such as a variable's ``min``/``max``
    attribute), else None (absent, not a number, or infinite)."""
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None
