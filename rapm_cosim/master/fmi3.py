"""FMI 3.0 FMUs in the master's terms: the type names, arrays, and the values of the types
SSP 1.0 does not have.

The master plans with the FMI 2.0 type names, which are also SSP 1.0's connector types
(``Real``, ``Integer``, ``Boolean``, ``String``, ``Enumeration``), and with the FMI 3.0 names
for the FMI 3.0 types that have no FMI 2.0 counterpart (:data:`FMI3_ONLY`: ``Float32``, the 8-,
16- and 64-bit and the unsigned integers, ``Binary``). An FMI 3.0 model description is taken as
a copy whose variables carry those names (:data:`TYPE_NAMES`: ``Float64`` as ``Real``,
``Int32`` as ``Integer``); the instance (:mod:`rapm_cosim.master.instances3`) calls the FMI 3.0
function of the variable's own type (``fmi3SetFloat64``, ``fmi3GetInt8``, ``fmi3GetInt64`` for
an Enumeration...).

Arrays (variables with ``Dimension`` elements: a ``start``, or a structural parameter's start
value, which the master never changes) are one value per element,
row-major as FMI 3.0 passes them: a connection joins two arrays of the same shape element by
element, a binding gives every element (a sequence, or a text of values separated by blanks),
and the results have one column per element, ``component.variable[i][j]`` with 1-based indices
(:func:`element_names`).

What the master does not run is refused where a connection, a binding or a recorded variable
uses it, naming it, never for an unconnected port: clocks and clocked variables (they need
event mode, which the master does not use: it instantiates with ``eventModeUsed = false`` and
``earlyReturnAllowed = false`` and no intermediate update; :data:`UNSUPPORTED_MARK`) and arrays
with a dimension of no known size (:func:`fixed_shape`).
"""

from __future__ import annotations

import copy
import math
import re
from typing import Any

__all__ = ["FMI3_ONLY", "INTEGER_RANGES", "TYPE_NAMES", "coerce_fmi3", "element_names", "fixed_shape",
           "fmi3_type", "interface_problems", "is_fmi3", "master_view", "unsupported_reason"]

#: the FMI 3.0 types with no FMI 2.0 counterpart: the master names them as FMI 3.0 does
FMI3_ONLY = ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64", "Binary")
#: FMI 3.0 type -> the master's type name
TYPE_NAMES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
              "Enumeration": "Enumeration", **{t: t for t in FMI3_ONLY}}
_FMI3_OF = {v: k for k, v in TYPE_NAMES.items()}
#: the range of each integer type (the master's names)
INTEGER_RANGES = {"Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
                  "UInt16": (0, 2**16 - 1), "Integer": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
                  "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
#: the type name given in the master's view to a variable it does not run (a clock or a
#: clocked variable): no check accepts it, every message names it
UNSUPPORTED_MARK = " (not supported by the master)"
_FLOAT32_MAX = 3.4028234663852886e38


def is_fmi3(md: Any) -> bool:
    """An FMI 3.0 model description (fmiVersion 3.x)."""
    return str(getattr(md, "fmiVersion", "")).startswith("3.")


def fmi3_type(master_type: str) -> str:
    """The FMI 3.0 type of one of the master's type names (``Real`` -> ``Float64``)."""
    return _FMI3_OF.get(master_type, master_type)


def unsupported_reason(v: Any) -> str | None:
    """Why the master cannot run the variable ``v`` (of an FMI 3.0 model description, or of
    the master's view of it), or None."""
    if v.type.startswith("Clock") or getattr(v, "clocks", None):
        what = "a clock" if v.type.startswith("Clock") else "a clocked variable"
        return f"{v.name!r} is {what}: this master runs no clocks (no event mode, no scheduled execution)"
    if getattr(v, "dimensions", None) and fixed_shape(v) is None:
        return (f"{v.name!r} is an array with a dimension of no known size: this master runs arrays whose "
                "dimensions are fixed (a start, or a structural parameter's start value)")
    return None


def fixed_shape(v: Any) -> tuple[int, ...] | None:
    """The shape of an array variable (``()``: a scalar): each dimension its ``start``, or the
    start value of the structural parameter it names (the master never sets one: it uses no
    configuration mode, and a binding on a structural parameter is refused); None: a
    dimension whose size is not known before the run."""
    shape = []
    for d in getattr(v, "dimensions", None) or []:
        size = d.start
        if size is None and d.valueReference is not None:
            par = getattr(d, "variable", None)
            if par is None or par.causality != "structuralParameter" or par.start is None:
                return None
            size = par.start
        try:
            shape.append(int(size))
        except (TypeError, ValueError):
            return None
    return tuple(shape)


def element_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """The names of an array's elements in row-major order: ``name[1][1]``, ``name[1][2]``, ...
    (1-based, one bracket per dimension, no comma: a CSV header field needs no quoting; a
    scalar: ``[name]``)."""
    names = [name]
    for n in shape:
        names = [f"{p}[{i}]" for p in names for i in range(1, n + 1)]
    return names


def coerce_fmi3(value: Any, vtype: str) -> Any:
    """``value`` as a value of the FMI 3.0-only type ``vtype`` (:data:`FMI3_ONLY`): a float for
    Float32 (within its range), an int within the integer type's range (an integral float or
    an integer text accepted), lowercase hexadecimal text for Binary (from bytes or hex text).
    Raises ValueError saying why not."""
    if isinstance(value, bool):
        raise ValueError(f"a Boolean is not a {vtype}")
    if vtype == "Float32":
        number = float(value)
        if math.isfinite(number) and abs(number) > _FLOAT32_MAX:
            raise ValueError(f"out of range: a Float32 is at most {_FLOAT32_MAX!r} in magnitude")
        return number
    if vtype in INTEGER_RANGES:
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"{value!r} is not an integer")
        if isinstance(value, str) and "_" in value:
            raise ValueError("'_' is not allowed in a number")
        number = int(value)
        lo, hi = INTEGER_RANGES[vtype]
        if not lo <= number <= hi:
            raise ValueError(f"out of range: {vtype} is from {lo} to {hi}")
        return number
    if vtype == "Binary":
        if isinstance(value, (bytes, bytearray)):
            return bytes(value).hex()
        text = str(value).strip()
        if len(text) % 2 or not re.fullmatch(r"[0-9A-Fa-f]*", text):
            raise ValueError(f"{value!r} is not hexadecimal text (two digits per byte)")
        return text.lower()
    raise ValueError(f"type {vtype} is not an FMI 3.0-only type")


def interface_problems(name: str, path: Any, md: Any) -> list[str]:
    """What in the FMI 3.0 model description ``md`` the master cannot run, each naming the
    variable (empty: none). The master refuses these only where a connection, a binding or a
    recorded variable uses them (``rapm-cosim check-swap`` lists them)."""
    where = f"component {name!r}: {getattr(path, 'name', path)}"
    return [f"{where}: variable {why}" for v in md.modelVariables if (why := unsupported_reason(v))]


def master_view(md: Any) -> Any:
    """A copy of the FMI 3.0 model description ``md`` whose variables carry the master's type
    names (``md`` itself is not modified: it is shared, see
    :mod:`rapm_cosim.master.model_descriptions`); a variable the master cannot run has its
    type marked (:data:`UNSUPPORTED_MARK`). The mapping is one to one (:func:`fmi3_type`
    gives the FMI 3.0 type back)."""
    view = copy.copy(md)
    copies: dict[int, Any] = {}
    for v in md.modelVariables:
        c = copy.copy(v)
        c.type = v.type + UNSUPPORTED_MARK if unsupported_reason(v) or v.type not in TYPE_NAMES else TYPE_NAMES[v.type]
        copies[id(v)] = c
    view.modelVariables = [copies[id(v)] for v in md.modelVariables]

    def unknown(u: Any) -> Any:
        c = copy.copy(u)
        c.variable = copies.get(id(u.variable), u.variable)
        if u.dependencies is not None:
            c.dependencies = [copies.get(id(d), d) for d in u.dependencies]
        return c

    view.outputs = [unknown(u) for u in md.outputs]
    return view
