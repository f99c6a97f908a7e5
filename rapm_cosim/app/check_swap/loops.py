"""The output dependencies of A and B in the shipped systems, for ``check-swap``: the algebraic
loops a B output's new dependency closes through the shipped connections, and the
Gauss-Seidel step order with A and with B."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from rapm_cosim.app.check_swap.report import Add, SwapReport
from rapm_cosim.app.systems import interface_of, named_system
from rapm_cosim.master.dependencies import gauss_seidel_order, order_edge
from rapm_cosim.master.ssp import SystemDescription


def shipped(system: str) -> SystemDescription:
    """System ``system`` (a shipped, native or variant one) in the nominal scenario (the FMU
    sources are only names here)."""
    return named_system(system, Path("."), "nominal")


def _graphs(report: SwapReport, system: str, use_b: bool) -> tuple[dict, dict[str, dict[str, frozenset[str]]],
                                                                     list[tuple[str, str, str, str]]]:
    """The port graph of ``system`` with A (or B, renamed) as the component: nodes
    ``(component, port)``, edges along connections and from inputs to the outputs that depend
    on them. Also the per-component dependencies and the connections used."""
    sd = shipped(system)
    comp = report.component
    deps: dict[str, dict[str, frozenset[str]]] = {}
    for c in sd.components:
        if c.name == comp:
            info = report.b if use_b else report.a
            deps[c.name] = {o: info.deps(o) for o, p in info.ports.items() if p.causality == "output"}
        else:
            iface = interface_of(Path(c.source).stem)
            deps[c.name] = {o: frozenset(d) for o, d in iface.dependencies.items()}
    rename = {a: m.b_port for a, m in report.mapping.items()} if use_b else {}
    conns = []
    for conn in sd.connections:
        s, e = conn.start_connector, conn.end_connector
        if conn.start_element == comp:
            if use_b and s not in rename:
                continue
            s = rename.get(s, s) if use_b else s
        if conn.end_element == comp:
            if use_b and e not in rename:
                continue
            e = rename.get(e, e) if use_b else e
        conns.append((conn.start_element, s, conn.end_element, e))
    succ: dict[tuple[str, str], set[tuple[str, str]]] = {}
    for se, sc, ee, ec in conns:
        succ.setdefault((se, sc), set()).add((ee, ec))
    for cname, outs in deps.items():
        for o, ins in outs.items():
            for i in ins:
                succ.setdefault((cname, i), set()).add((cname, o))
    return succ, deps, conns


def _path(succ: Mapping, start: tuple[str, str], goal: tuple[str, str]) -> list[tuple[str, str]] | None:
    parent: dict[tuple[str, str], tuple[str, str] | None] = {start: None}
    queue = [start]
    while queue:
        node = queue.pop(0)
        if node == goal:
            out = []
            cur: tuple[str, str] | None = node
            while cur is not None:
                out.append(cur)
                cur = parent[cur]
            return out[::-1]
        for nxt in succ.get(node, ()):
            if nxt not in parent:
                parent[nxt] = node
                queue.append(nxt)
    return None


def check_dependencies(report: SwapReport, add: Add) -> None:
    a, b, comp = report.a, report.b, report.component
    inverse = {m.b_port: an for an, m in report.mapping.items()}
    for an, m in report.mapping.items():
        if m.causality != "output" or b.ports[m.b_port].causality != "output" or an not in a.ports:
            continue
        deps_a = {report.mapping[i].b_port if i in report.mapping else i for i in a.deps(an)}
        deps_b = set(b.deps(m.b_port))
        if deps_a == deps_b:
            continue
        new, gone = sorted(deps_b - deps_a), sorted(deps_a - deps_b)
        label = an if m.b_port == an else f"{an!r} (B: {m.b_port!r})"
        loops = []
        for system in report.systems:
            succ, _, _ = _graphs(report, system, use_b=True)
            for i in new:
                path = _path(succ, (comp, m.b_port), (comp, i))
                if path is not None:
                    loops.append(f"{system}: " + " -> ".join(f"{c}.{p}" for c, p in path + [(comp, m.b_port)]))
        shown_new = [f"{inverse.get(i, i)}" + (f" (B: {i})" if inverse.get(i, i) != i else "") for i in new]
        text = f"output {label}: declared dependencies on inputs differ"
        if new:
            text += f"; B adds {', '.join(shown_new)}"
        if gone:
            text += f"; B drops {', '.join(inverse.get(i, i) for i in gone)}"
        if loops:
            add("dependency", an, sorted(a.deps(an)), sorted(deps_b), "blocking",
                text + "; that closes an algebraic loop in the shipped connections: " + "; ".join(loops))
        else:
            add("dependency", an, sorted(a.deps(an)), sorted(deps_b), "note",
                text + ("; no algebraic loop in the shipped systems" if new else ""))
    for system in report.systems:
        orders = []
        for use_b in (False, True):
            _, deps, conns = _graphs(report, system, use_b)
            edges = set()
            for se, sc, ee, _ in conns:
                if se == ee:
                    continue
                edges.add(order_edge(se, ee, bool(deps.get(se, {}).get(sc))))
            orders.append(gauss_seidel_order(list(shipped(system).component_names), edges)[0])
        if orders[0] != orders[1]:
            add("step-order", None, orders[0], orders[1], "note",
                f"{system}: the Gauss-Seidel step order changes from {', '.join(orders[0])} (A) to "
                f"{', '.join(orders[1])} (B), because B declares other output dependencies: "
                f"the Gauss-Seidel results change (Jacobi steps all components from the same values)")
