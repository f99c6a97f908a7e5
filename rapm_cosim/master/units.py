"""Unit algebra of FMI unit strings: parse a unit, and convert between two units.

(FMI notation: ``.`` multiplies, one ``/``, integer exponents after the symbol:
``N.m.s/rad``, ``m/s2``, ``kg.m2``, ``1/s``). A unit's factor and offset to SI come from the
FMU's own ``UnitDefinitions/Unit/BaseUnit`` when it declares one, else from a small table:
the symbols ``m g s A K mol cd rad N Hz J W Pa C V Ohm F H Wb T``, with the prefixes ``n u µ m c d k M G``, plus
``deg`` (°), ``rev``, ``rpm``, ``min``, ``h``, ``in``, ``ft``, ``lb``, ``lbf`` and the affine
temperatures ``degC`` (°C) and ``degF``. The angle (rad) is a dimension of its own, as in
FMI's BaseUnit, so ``rad/s`` does not convert to ``Hz``. Two units convert when their
dimensions are equal; the conversion along a connection is the SSP
``LinearTransformation`` ``end = factor * start + offset`` from the start connector's unit
to the end connector's: a B output ``x`` in ``mm`` feeding an input in ``m`` gets factor
0.001, an input ``tau`` in ``N.mm`` fed from ``N.m`` gets factor 1000.

Used by the master (connections between ports of different units) and by
``rapm-cosim check-swap``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["DIMENSIONS", "LinearTransformation", "UnitCheck", "UnitDefs", "parse_unit", "unit_definitions", "unit_transformation"]

@dataclass(frozen=True)
class LinearTransformation:
    """``end = factor * start + offset`` on a connection (SSP's ``ssc:LinearTransformation``)."""

    factor: float = 1.0
    offset: float = 0.0


#: exponents of (kg, m, s, A, K, mol, cd, rad), the order of FMI 2.0's BaseUnit
DIMENSIONS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
Dims = tuple[int, ...]


def _d(**exps: int) -> Dims:
    return tuple(exps.get(k, 0) for k in DIMENSIONS)


_SYMBOLS: dict[str, tuple[float, Dims]] = {
    "m": (1.0, _d(m=1)), "g": (1e-3, _d(kg=1)), "s": (1.0, _d(s=1)), "A": (1.0, _d(A=1)),
    "K": (1.0, _d(K=1)), "mol": (1.0, _d(mol=1)), "cd": (1.0, _d(cd=1)), "rad": (1.0, _d(rad=1)),
    "N": (1.0, _d(kg=1, m=1, s=-2)), "Hz": (1.0, _d(s=-1)), "J": (1.0, _d(kg=1, m=2, s=-2)),
    "W": (1.0, _d(kg=1, m=2, s=-3)), "Pa": (1.0, _d(kg=1, m=-1, s=-2)),
    "C": (1.0, _d(A=1, s=1)), "V": (1.0, _d(kg=1, m=2, s=-3, A=-1)), "Ohm": (1.0, _d(kg=1, m=2, s=-3, A=-2)),
    "F": (1.0, _d(kg=-1, m=-2, s=4, A=2)), "H": (1.0, _d(kg=1, m=2, s=-2, A=-2)),
    "Wb": (1.0, _d(kg=1, m=2, s=-2, A=-1)), "T": (1.0, _d(kg=1, s=-2, A=-1)),
    "deg": (math.pi / 180, _d(rad=1)), "°": (math.pi / 180, _d(rad=1)), "rev": (2 * math.pi, _d(rad=1)),
    "rpm": (2 * math.pi / 60, _d(rad=1, s=-1)), "min": (60.0, _d(s=1)), "h": (3600.0, _d(s=1)),
    "in": (0.0254, _d(m=1)), "ft": (0.3048, _d(m=1)), "lb": (0.45359237, _d(kg=1)),
    "lbf": (4.4482216152605, _d(kg=1, m=1, s=-2)),
}
_PREFIXES = {"n": 1e-9, "u": 1e-6, "µ": 1e-6, "m": 1e-3, "c": 1e-2, "d": 1e-1, "k": 1e3, "M": 1e6, "G": 1e9}
_PREFIXABLE = ("m", "g", "s", "A", "K", "mol", "rad", "N", "Hz", "J", "W", "Pa", "C", "V", "Ohm", "F", "H", "Wb", "T")
#: units with an offset (value_SI = factor * value + offset), only on their own
_AFFINE = {"degC": (1.0, 273.15), "°C": (1.0, 273.15), "degF": (5 / 9, 273.15 - 32 * 5 / 9)}
_TOKEN = re.compile(r"([^\d^\-+]+)\^?([-+]?\d+)?")


def _symbol(sym: str) -> tuple[float, Dims] | None:
    if sym in _SYMBOLS:
        return _SYMBOLS[sym]
    for prefix, scale in _PREFIXES.items():
        base = sym[len(prefix):]
        if sym.startswith(prefix) and base in _PREFIXABLE:
            f, d = _SYMBOLS[base]
            return scale * f, d
    return None


UnitDefs = Mapping[str, tuple[float, float, Dims]]


def parse_unit(unit: str | None, definitions: UnitDefs | None = None) -> tuple[float, float, Dims] | None:
    """``(factor, offset, dimensions)`` with ``value_SI = factor * value + offset``, or None if
    the unit is not understood. ``definitions`` (an FMU's BaseUnits) take precedence."""
    if unit is None:
        return None
    text = unit.strip()
    if definitions and text in definitions:
        return definitions[text]
    if text in ("", "1", "-"):
        return 1.0, 0.0, _d()
    if text in _AFFINE:
        f, o = _AFFINE[text]
        return f, o, _d(K=1)
    num, slash, den = text.partition("/")
    if "/" in den or (slash and not den):
        return None
    factor, dims = 1.0, [0] * len(DIMENSIONS)
    for part, sign in ((num, 1), (den, -1)):
        if not part or part == "1":
            continue
        for tok in re.split(r"[.*·]", part):
            m = _TOKEN.fullmatch(tok)
            if m is None:
                return None
            found = _symbol(m.group(1))
            if found is None:
                return None
            exp = sign * int(m.group(2) or 1)
            factor *= found[0] ** exp
            dims = [a + exp * b for a, b in zip(dims, found[1])]
    return factor, 0.0, tuple(dims)


def clean_factor(x: float) -> float:
    """Round away the last-bit noise of products of decimal factors (1000/0.001 ->
    1000.0), leaving other values (180/pi) as they are."""
    r = float(f"{x:.12g}")
    return r if abs(r - x) <= 4 * math.ulp(x) else x


@dataclass(frozen=True)
class UnitCheck:
    """How a value in ``source`` converts to ``target``: ``status`` is ``same`` (equal
    strings), ``unspecified`` (a side declares no unit), ``equivalent`` (factor 1, offset 0),
    ``linear`` (``transformation``), ``incompatible`` (other dimensions) or ``unknown``."""

    status: str
    transformation: LinearTransformation | None = None


def unit_transformation(source: str | None, target: str | None, source_defs: UnitDefs | None = None,
                        target_defs: UnitDefs | None = None) -> UnitCheck:
    """The conversion of a value in unit ``source`` to unit ``target``
    (``target_value = factor * source_value + offset``)."""
    if source == target:
        return UnitCheck("same")
    if not source or not target:
        return UnitCheck("unspecified")
    s, t = parse_unit(source, source_defs), parse_unit(target, target_defs)
    if s is None or t is None:
        return UnitCheck("unknown")
    if s[2] != t[2]:
        return UnitCheck("incompatible")
    factor = clean_factor(s[0] / t[0])
    offset = clean_factor((s[1] - t[1]) / t[0])
    if factor == 1.0 and offset == 0.0:
        return UnitCheck("equivalent")
    return UnitCheck("linear", LinearTransformation(factor, offset))




def unit_definitions(md: Any) -> dict[str, tuple[float, float, Dims]]:
    """The ``UnitDefinitions`` of an fmpy model description with a BaseUnit, as
    ``name -> (factor, offset, dimensions)``."""
    units = {}
    for u in md.unitDefinitions or ():
        b = u.baseUnit
        if b is not None:
            units[u.name] = (float(b.factor), float(b.offset), tuple(int(getattr(b, k)) for k in DIMENSIONS))
    return units
