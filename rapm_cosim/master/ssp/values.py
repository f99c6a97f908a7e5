"""SSP/FMI parameter values: the one coercion, the one type inference, the text form.

* :func:`coerce_value` — a value (a Python value or the text of a file or command line)
  as a value of an FMI 2.0 / SSP 1.0 type, or :class:`ValueCoercionError` naming the
  value, the type and why;
* :func:`ssp_type` — the SSP type of a Python value (``bool`` Boolean, ``int`` Integer,
  ``float`` Real, ``str`` String);
* :func:`format_value` — the text of a value in an ``.ssd``/``.ssv`` attribute.
"""

from __future__ import annotations

import numbers
from typing import Any

from rapm_cosim.common.errors import RapmError

__all__ = ["INT32_MAX", "INT32_MIN", "Value", "ValueCoercionError", "coerce_value", "format_value", "ssp_type"]

Value = float | int | bool | str

#: the range of an FMI 2.0 Integer (``fmi2Integer`` is a C ``int``: 32 bits)
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1

#: the texts of a Boolean (compared after stripping and lower-casing)
_BOOLEAN_TEXT = {"true": True, "1": True, "false": False, "0": False}


class ValueCoercionError(RapmError, ValueError):
    """``value`` is not a valid value of the type ``vtype`` (attribute ``type``); ``reason`` says why."""

    def __init__(self, value: object, vtype: str, reason: str) -> None:
        self.value = value
        self.type = vtype
        self.reason = reason
        super().__init__(f"{value!r} is not a valid {vtype} value ({reason})")


def coerce_value(value: Any, vtype: str) -> Value:
    """``value`` as a value of the FMI/SSP type ``vtype``.

    * ``Real``: ``float(value)`` — a number or a numeric text (``"1.5"``, ``" 2 "``,
      ``"1e-3"``, ``"inf"``, ``"nan"``); a ``bool`` and a text with ``_`` (``"1_0"``,
      which Python reads as 10) are refused;
    * ``Integer`` and ``Enumeration`` (an item's integer value): an ``int``, a ``float``
      with an integral value (``2.0``), or an integer text (``"3"``, ``" -1 "``), within
      the 32 bits of ``fmi2Integer`` (:data:`INT32_MIN` to :data:`INT32_MAX`: a larger one
      would wrap silently in the FMU); a ``bool``, ``2.5``, ``"2.0"`` and ``"1_0"`` are
      refused (give an Enumeration item by name through the FMU's declared type, which the
      master resolves first);
    * ``Boolean``: a ``bool``, the ``int`` 0 or 1, or the text ``true``/``false``/``1``/``0``
      (case and surrounding blanks ignored);
    * ``String``: a ``str`` only.

    Raises :class:`ValueCoercionError` (a ``ValueError`` and a
    :class:`~rapm_cosim.common.errors.RapmError`) naming the value and the type.
    """
    try:
        if isinstance(value, (str, bytes)) and ("_" in str(value)):
            raise ValueError("'_' is not allowed in a number")
        if vtype == "Real":
            if isinstance(value, bool):
                raise ValueError("a Boolean is not a Real")
            return float(value)
        if vtype in ("Integer", "Enumeration"):
            return _integer(value)
        if vtype == "Boolean":
            if isinstance(value, bool):
                return value
            if isinstance(value, int) and value in (0, 1):
                return bool(value)
            if isinstance(value, str) and value.strip().lower() in _BOOLEAN_TEXT:
                return _BOOLEAN_TEXT[value.strip().lower()]
            raise ValueError(f"{value!r} is not a Boolean")
        if vtype == "String":
            if not isinstance(value, str):
                raise ValueError(f"{value!r} is not a String")
            return value
    except ValueCoercionError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:
        raise ValueCoercionError(value, vtype, str(exc)) from None
    raise ValueCoercionError(value, vtype, f"type {vtype} is not supported")


def _integer(value: Any) -> int:
    """``value`` as an ``fmi2Integer`` (ValueError if it is not one or outside 32 bits)."""
    if isinstance(value, bool):
        raise ValueError("a Boolean is not an Integer")
    if isinstance(value, float) and not value.is_integer():
        raise ValueError(f"{value!r} is not an integer")
    number = int(value)
    if not INT32_MIN <= number <= INT32_MAX:
        raise ValueError(f"out of range: an FMI Integer is 32 bits, from {INT32_MIN} to {INT32_MAX}")
    return number


def ssp_type(value: object) -> str:
    """The SSP type of a Python value: ``bool`` Boolean, an integer (``int``, a NumPy
    integer) Integer, another real number (``float``, a NumPy float) Real, ``str`` String.

    Raises :class:`ValueCoercionError` for anything else (None, a list, a complex number).
    """
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, numbers.Integral):
        return "Integer"
    if isinstance(value, numbers.Real):
        return "Real"
    if isinstance(value, str):
        return "String"
    raise ValueCoercionError(value, "Real, Integer, Boolean or String",
                             f"a {type(value).__name__} has no SSP type")


def format_value(value: Value) -> str:
    """The attribute text of ``value``: ``true``/``false``, ``repr`` of a float (round
    trip exact), ``str`` of an int or a string."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)
