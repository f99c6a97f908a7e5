"""The one rule for the names of components and connectors, checked where a name enters:
the SSP reader, a system built in Python (:func:`~rapm_cosim.master.cosim.planned`, what
``run`` and ``check`` do first) and :func:`~rapm_cosim.master.ssp.write_ssd` /
:func:`~rapm_cosim.master.ssp.write_ssp`.

A result column, a parameter and a metric name a variable as ``component.variable`` (split
at the first dot), and the CLI takes ``component=FILE`` and ``component.variable=VALUE``. So a
component name is refused (:data:`COMPONENT_RULE`) when it is empty, has blanks at its ends,
or holds a dot, a comma, a quote, ``=`` or a control character (a newline, a tab...). In a
flattened system the dot separates the parts of a nested component's path (``Sub.g``,
:func:`path_name_problem`): the master splits ``Sub.g.y`` at the component it names.

A connector is named after an FMU variable, and FMI allows nearly any variable name
(``der(x)``, ``a.b[1]``, Modelica's quoted ``'a,b'``): only an empty name and control
characters are refused (:data:`CONNECTOR_RULE`); the CSV header quotes a column name with a
comma or a quote, as RFC 4180 says, and reads it back (:mod:`rapm_cosim.common.results_csv`).
"""

from __future__ import annotations

import unicodedata
from collections.abc import Sequence
from typing import TypeVar

from rapm_cosim.master.errors import SspError, SystemValidationError

_Named = TypeVar("_Named")

__all__ = ["COMPONENT_RULE", "CONNECTOR_RULE", "check_component_name", "check_connector_name",
           "check_parameter_names", "check_system_names", "component_name_problem", "connector_name_problem",
           "path_name_problem", "system_name_problems"]

#: the characters a component name cannot hold besides control characters
_COMPONENT_FORBIDDEN = ".,\"'="
COMPONENT_RULE = ("a component name is not empty, has no blanks at its ends and holds no '.', ',', '\"', \"'\", "
                  "'=' nor control character (results, parameters and metrics name 'component.variable')")
CONNECTOR_RULE = "a connector name is not empty and holds no control character (a newline, a tab...)"


def _control(name: str) -> str | None:
    for ch in name:
        if unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp"):
            return ch
    return None


def component_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a component (None: it can)."""
    bad = _control(name)
    if bad is None:
        bad = next((ch for ch in name if ch in _COMPONENT_FORBIDDEN), None)
    if name == "" or name != name.strip() or bad is not None:
        found = f" ({bad!r})" if bad is not None else ""
        return f"component name {name!r}{found}: {COMPONENT_RULE}"
    return None


def path_name_problem(name: str) -> str | None:
    """Why ``name``, a component's name in a flattened system, cannot name it (None: it can):
    a nested system's component is named by its path, ``Sub.Inner.g``
    (:mod:`~rapm_cosim.master.ssp.hierarchy`), each part of which follows the component rule."""
    for part in name.split("."):
        problem = component_name_problem(part)
        if problem is not None:
            return problem if part == name else f"component {name!r}, the part {part!r} of its path: {COMPONENT_RULE}"
    return None


def connector_name_problem(name: str, component: str | None = None) -> str | None:
    """Why ``name`` cannot name a connector (of ``component``; None: the system's own)."""
    bad = _control(name)
    if name == "" or bad is not None:
        owner = f" of component {component!r}" if component is not None else ""
        return f"connector name {name!r}{owner}{f' ({bad!r})' if bad else ''}: {CONNECTOR_RULE}"
    return None


def check_component_name(name: str, file: str, element: str) -> str:
    """``name`` if it can name a component, else :class:`SspError` (``file``, ``element``): a
    dotted name is a path (:func:`path_name_problem`), as a flattened system written flat has."""
    problem = path_name_problem(name)
    if problem is not None:
        raise SspError(file, element, problem)
    return name


def check_connector_name(name: str, file: str, element: str) -> str:
    """``name`` if it can name a connector, else :class:`SspError` (``file``, ``element``)."""
    problem = connector_name_problem(name)
    if problem is not None:
        raise SspError(file, element, problem)
    return name


def system_name_problems(system: object) -> list[str]:
    """The name problems of a :class:`~rapm_cosim.master.ssp.SystemDescription`: its
    components' names (paths of nested systems: :func:`path_name_problem`) and their
    connectors' names, and the system's own connectors."""
    problems = []
    for comp in getattr(system, "components", ()):
        problem = path_name_problem(comp.name)
        if problem is not None:
            problems.append(problem)
        problems.extend(p for c in comp.connectors if (p := connector_name_problem(c.name, comp.name)))
    problems.extend(p for c in getattr(system, "connectors", ()) if (p := connector_name_problem(c.name)))
    names = {comp.name for comp in getattr(system, "components", ())}
    for name in sorted(names):
        parts = name.split(".")
        for k in range(1, len(parts)):
            if ".".join(parts[:k]) in names:
                problems.append(f"component {name!r}: {'.'.join(parts[:k])!r} names another component, so "
                                f"'{name}.variable' would name two variables; rename one of them")
                break
    return problems


def check_system_names(system: object) -> None:
    """:class:`SystemValidationError` listing :func:`system_name_problems`, if any."""
    problems = system_name_problems(system)
    if problems:
        raise SystemValidationError(str(getattr(system, "name", "?")), problems)


def check_parameter_names(parameters: Sequence[_Named], file: str, element: str) -> Sequence[_Named]:
    """``parameters`` (each with a ``name``) if no name is given twice, else :class:`SspError`
    (``file``, ``element``, the name): one parameter set (an ``.ssv`` file, an inline
    ``ssd:ParameterValues``) sets each parameter once; which of two values would win is
    nowhere said."""
    seen: set[str] = set()
    for p in parameters:
        name = str(getattr(p, "name", p))
        if name in seen:
            raise SspError(file, element, f"parameter {name!r} is set twice; a parameter set names each "
                           "parameter once")
        seen.add(name)
    return parameters
