"""FMI 3.0 co-simulation FMUs in the master's terms.

The master plans with the FMI 2.0 type names, which are also SSP 1.0's connector types
(``Real``, ``Integer``, ``Boolean``, ``String``, ``Enumeration``). An FMI 3.0 model
description is taken as a copy whose scalar variables of the FMI 3.0 types the master
handles carry those names (:data:`TYPE_NAMES`: ``Float64`` as ``Real``, ``Int32`` as
``Integer``); the instance (:mod:`rapm_cosim.master.instances3`) calls the FMI 3.0 function
of the variable's own type (``fmi3SetFloat64``, ``fmi3GetInt32``, ``fmi3GetInt64`` for an
Enumeration...).

What the master does not run is refused before the run, naming the variable
(:func:`interface_problems`): clocks and clocked variables (they need event mode, which the
master does not use: it instantiates with ``eventModeUsed = false`` and
``earlyReturnAllowed = false`` and no intermediate update), arrays (variables with
dimensions), and the types other than those of :data:`TYPE_NAMES` (Float32, the 8-, 16- and
64-bit and unsigned integers, Binary) as inputs or outputs; a parameter of such a type or
an array parameter is refused when a binding sets it (:data:`UNSUPPORTED_MARK`).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

__all__ = ["TYPE_NAMES", "fmi3_type", "interface_problems", "is_fmi3", "master_view"]

#: FMI 3.0 type -> the master's (FMI 2.0 and SSP 1.0) type name
TYPE_NAMES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
              "Enumeration": "Enumeration"}
_FMI3_OF = {v: k for k, v in TYPE_NAMES.items()}
#: the type name given in the master's view to a variable it does not handle (an array, or
#: a type outside :data:`TYPE_NAMES`): no check accepts it, every message names it
UNSUPPORTED_MARK = " (not supported by the master)"
SUPPORTED = "Float64, Int32, Boolean, String and Enumeration scalars"


def is_fmi3(md: Any) -> bool:
    """An FMI 3.0 model description (fmiVersion 3.x)."""
    return str(getattr(md, "fmiVersion", "")).startswith("3.")


def fmi3_type(master_type: str) -> str:
    """The FMI 3.0 type of one of the master's type names (``Real`` -> ``Float64``)."""
    return _FMI3_OF.get(master_type, master_type)


def _unsupported(v: Any) -> str | None:
    """Why the master cannot handle the variable ``v`` as a value, or None."""
    if v.dimensions:
        return f"an array of {v.type} ({len(v.dimensions)} dimension(s))"
    if v.type not in TYPE_NAMES:
        return f"of type {v.type}"
    return None


def interface_problems(name: str, path: Path, md: Any) -> list[str]:
    """What in the FMI 3.0 model description ``md`` the master cannot run, each naming the
    variable (empty: none)."""
    where = f"component {name!r}: {path.name}"
    problems = []
    for v in md.modelVariables:
        if v.type == "Clock" or v.clocks:
            what = "a clock" if v.type == "Clock" else "a clocked variable"
            problems.append(f"{where}: variable {v.name!r} is {what}: this master runs no clocks "
                            "(no event mode, no scheduled execution)")
            continue
        why = _unsupported(v)
        if why and v.causality in ("input", "output"):
            problems.append(f"{where}: {v.causality} {v.name!r} is {why}: this master connects and "
                            f"records {SUPPORTED} only")
    return problems


def master_view(md: Any) -> Any:
    """A copy of the FMI 3.0 model description ``md`` whose variables carry the master's type
    names (``md`` itself is not modified: it is shared, see
    :mod:`rapm_cosim.master.model_descriptions`). The mapping is one to one
    (:func:`fmi3_type` gives the FMI 3.0 type back)."""
    view = copy.copy(md)
    copies: dict[int, Any] = {}
    for v in md.modelVariables:
        c = copy.copy(v)
        why = _unsupported(v)
        c.type = v.type + UNSUPPORTED_MARK if why else TYPE_NAMES[v.type]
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
