"""Which of B's ports each of A's ports is, for ``check-swap`` (the rules are in the package docstring).

In this order: the user's renames (``--rename a=b``), the same name, the one unused B port
with the same causality, type and unit dimension whose normalised name (:func:`_normalise`)
equals A's. A B port that is only similar (difflib ratio >= :data:`SIMILARITY`) is a
suggestion, never a mapping.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from rapm_cosim.app.check_swap.fmu_info import FmuInfo, Port, SwapArgumentError
from rapm_cosim.app.check_swap.report import SwapReport
from rapm_cosim.common.errors import Arg, Message
from rapm_cosim.master.units import unit_transformation

#: the difflib ratio of normalised names from which a B port is suggested as a rename
SIMILARITY = 0.8


def parse_renames(items: Iterable[str]) -> dict[str, str]:
    """``["a=b", ...]`` (``--rename``) as ``{"a": "b"}``."""
    out: dict[str, str] = {}
    for item in items:
        a, sep, b = item.partition("=")
        a, b = a.strip(), b.strip()
        if not sep or not a or not b:
            raise SwapArgumentError(f"--rename {item!r}: expected A_PORT=B_PORT")
        if a in out:
            raise SwapArgumentError(f"--rename {item!r}: {a!r} is renamed twice")
        out[a] = b
    return out


def _normalise(name: str, unit: str | None) -> str:
    """``name`` in lower case, a trailing ``_<unit>`` (``-``, ``.``) equal to ``unit`` dropped, and
    only its letters and digits kept: ``v_x``, ``VX`` and ``vx`` are the same."""
    n = name.lower()
    if unit:
        token = re.sub(r"[^0-9a-zµ]", "", unit.lower())
        for sep in ("_", "-", "."):
            if token and n.endswith(sep + token) and len(n) > len(token) + 1:
                n = n[: -len(token) - 1]
                break
    return re.sub(r"[^0-9a-zµ]", "", n)


def _same_dimension(pa: Port, pb: Port, a: FmuInfo, b: FmuInfo) -> bool:
    return unit_transformation(pa.unit, pb.unit, a.units, b.units).status in (
        "same", "unspecified", "equivalent", "linear")


@dataclass
class PortChoice:
    """The mapping of A's ports to B's: the order to report them in, the chosen B port and
    why, the ambiguous candidates and the suggestions that need a --rename."""

    order: list[str]
    chosen: dict[str, tuple[str, str]]
    ambiguous: dict[str, list[str]]
    suggested: dict[str, str]


def map_ports(report: SwapReport, ref: Mapping[str, Port], renames: dict[str, str]) -> PortChoice:
    """Which B port each of A's ports is (see the module docstring: renames, same name, normalised name)."""
    a, b, connected, bound = report.a, report.b, report.connected, report.bound_parameters
    for an, bn in renames.items():
        if an not in ref:
            raise SwapArgumentError(Message(Arg("renames", {an: bn}), f": A ({a.path}) has no port {an!r}"))
        if bn not in b.ports:
            raise SwapArgumentError(Message(Arg("renames", {an: bn}), f": B ({b.path}) has no port {bn!r}"))
    targets = list(renames.values())
    for bn in set(targets):
        if targets.count(bn) > 1:
            raise SwapArgumentError(Message(Arg("renames", how="name"),
                                            f": B's port {bn!r} is the target of several renames"))
    order = (list(connected) + [n for n in bound if n not in connected]
             + [n for n in ref if n not in connected and n not in bound])
    order = [n for n in order if n in ref]
    chosen: dict[str, tuple[str, str]] = {an: (bn, "renamed by the user") for an, bn in renames.items()}
    taken = set(renames.values())
    for n in order:
        if n not in chosen and n in b.ports and n not in taken:
            chosen[n] = (n, "same name")
            taken.add(n)
    ambiguous: dict[str, list[str]] = {}
    suggested: dict[str, str] = {}
    for n in order:
        if n in chosen:
            continue
        pa = ref[n]
        cands = [pb for bn, pb in b.ports.items() if bn not in taken and bn not in ref
                 and pb.causality == pa.causality and pb.type == pa.type and _same_dimension(pa, pb, a, b)]
        key = _normalise(n, pa.unit)
        exact = [pb.name for pb in cands if _normalise(pb.name, pb.unit) == key]
        if len(exact) == 1:
            chosen[n] = (exact[0], "names equal after normalising case, separators and a unit suffix")
            taken.add(exact[0])
        elif exact:
            ambiguous[n] = exact
        else:
            scored = sorted(((difflib.SequenceMatcher(None, key, _normalise(pb.name, pb.unit)).ratio(), pb.name)
                             for pb in cands), reverse=True)
            if scored and scored[0][0] >= SIMILARITY and (len(scored) == 1 or scored[1][0] < scored[0][0]):
                suggested[n] = scored[0][1]
    return PortChoice(order, chosen, ambiguous, suggested)
