"""Output dependencies and the Gauss-Seidel step order derived from them.

An output *feeds through* if it depends on an input of its component: its
``ModelStructure/Outputs/Unknown/@dependencies`` names an input, or the attribute is
absent (FMI 2.0: depends on every input) and the component has inputs. For a connection
``A.y -> B.u`` between two components:

* ``A.y`` feeds through: A steps before B (B needs the value A computes at t_k);
* otherwise: B steps before A (B must read A's value at t_k before A advances).

The constraints are sorted topologically, ties broken by the order of the components in
the system description; a cycle is reported naming its components and broken by that
order. The master (:mod:`rapm_cosim.master.plan`) and ``rapm-cosim check-swap`` both use
these functions.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = ["declared_dependencies", "feedthrough", "gauss_seidel_order", "order_edge"]


def declared_dependencies(md: Any) -> dict[str, tuple[str, ...] | None]:
    """output name -> the inputs it is declared to depend on (None: no ``dependencies``
    attribute, so every input), from an fmpy model description."""
    declared = {u.variable.name: u.dependencies for u in md.outputs}
    out: dict[str, tuple[str, ...] | None] = {}
    for v in md.modelVariables:
        if v.causality == "output":
            deps = declared.get(v.name)
            out[v.name] = None if deps is None else tuple(d.name for d in deps if d.causality == "input")
    return out


def feedthrough(md: Any) -> dict[str, bool]:
    """output name -> depends on an input of its FMU (FMI 2.0 rules)."""
    has_inputs = any(v.causality == "input" for v in md.modelVariables)
    return {name: has_inputs if deps is None else bool(deps) for name, deps in declared_dependencies(md).items()}


def order_edge(start: str, end: str, start_feeds_through: bool) -> tuple[str, str]:
    """``(before, after)`` for a connection from component ``start`` to ``end``."""
    return (start, end) if start_feeds_through else (end, start)


def gauss_seidel_order(
    names: Sequence[str], edges: Iterable[tuple[str, str]]
) -> tuple[list[str], str | None]:
    """Topological order of ``names`` under ``edges`` (``(a, b)``: a steps before b).

    Ties and cycles are resolved by the order of ``names``. Returns the order and, if there
    was a cycle, a message naming the components on it.
    """
    rank = {n: i for i, n in enumerate(names)}
    succ: dict[str, set[str]] = {n: set() for n in names}
    indeg = dict.fromkeys(names, 0)
    for a, b in edges:
        if b not in succ[a]:
            succ[a].add(b)
            indeg[b] += 1
    ready = [rank[n] for n in names if indeg[n] == 0]
    heapq.heapify(ready)
    order: list[str] = []
    done: set[str] = set()
    cycles: list[list[str]] = []
    while len(order) < len(names):
        if not ready:
            remaining = [n for n in names if n not in done]
            cycles.extend(_cycles(remaining, succ))
            forced = min(remaining, key=rank.__getitem__)
            indeg[forced] = 0
            heapq.heappush(ready, rank[forced])
        n = names[heapq.heappop(ready)]
        if n in done:
            continue
        done.add(n)
        order.append(n)
        for m in succ[n]:
            if m in done:
                continue
            indeg[m] -= 1
            if indeg[m] == 0:
                heapq.heappush(ready, rank[m])
    if not cycles:
        return order, None
    loops = "; ".join(" <-> ".join(c) for c in cycles)
    return order, (
        f"algebraic loop between components {loops}: feedthrough connections form a cycle; "
        f"broken by the order in the system description, stepping {', '.join(order)}"
    )


def _cycles(nodes: Sequence[str], succ: Mapping[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node among ``nodes`` (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    result: list[list[str]] = []
    allowed = set(nodes)
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in allowed:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                order = {n: i for i, n in enumerate(nodes)}
                result.append(sorted(comp, key=order.__getitem__))

    for v in nodes:
        if v not in index:
            visit(v)
    return result
