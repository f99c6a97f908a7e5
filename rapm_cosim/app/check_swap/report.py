"""The outcome of ``check-swap``: the differences found, the port mapping, the report and its text."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rapm_cosim.app.check_swap.fmu_info import FmuInfo
from rapm_cosim.master.ssp import LinearTransformation

#: records one difference: ``add(kind, port, a_value, b_value, severity, message)``
Add = Callable[[str, "str | None", Any, Any, str, str], None]


def describe_transformation(tr: LinearTransformation | None) -> str:
    """``factor f[, offset o]`` of a unit conversion (``factor 1`` for none)."""
    if tr is None:
        return "factor 1"
    text = f"factor {tr.factor!r}"
    return text + (f", offset {tr.offset!r}" if tr.offset else "")


@dataclass(frozen=True)
class Difference:
    """One difference between A and B. ``severity``: ``blocking``, ``warning`` or ``note``."""

    kind: str
    port: str | None
    a: Any
    b: Any
    severity: str
    message: str

    @property
    def blocking(self) -> bool:
        return self.severity == "blocking"

    def __str__(self) -> str:
        return f"[{self.kind}] {self.message}"


@dataclass(frozen=True)
class PortMapping:
    """A's port ``a_port`` is B's ``b_port``. ``transformation`` converts along the data flow,
    ``end = factor * start + offset``: for an input or a parameter from A's unit to B's (what
    the connection or the scenario gives, in A's unit, becomes B's value); for an output from
    B's unit to A's (what the consumers expect). None when the units agree."""

    a_port: str
    b_port: str
    causality: str
    a_unit: str | None
    b_unit: str | None
    transformation: LinearTransformation | None
    reason: str
    connected: bool = False

    @property
    def renamed(self) -> bool:
        return self.a_port != self.b_port


@dataclass
class SwapReport:
    """The outcome of :func:`check_swap`."""

    a: FmuInfo
    b: FmuInfo
    component: str
    systems: tuple[str, ...]
    #: A's ports connected in the shipped systems -> ["-> controller.x", ...]
    connected: dict[str, list[str]]
    bound_parameters: tuple[str, ...]
    differences: list[Difference] = field(default_factory=list)
    #: A port name -> its B port, for every A port found in B
    mapping: dict[str, PortMapping] = field(default_factory=dict)

    @property
    def blocking(self) -> list[Difference]:
        return [d for d in self.differences if d.blocking]

    @property
    def ok(self) -> bool:
        """B can replace A in the shipped systems."""
        return not self.blocking

    def lost_scenarios(self) -> dict[str, list[str]]:
        """Scenario -> the parameters of A it sets (to a value other than the nominal
        scenario's) that B lacks: with B, that scenario is not what its name says."""
        from rapm_cosim.sim.scenarios import SCENARIOS, scenario_parameters

        missing = {d.port for d in self.differences if d.kind == "missing-parameter"}
        nominal = scenario_parameters("nominal")
        out: dict[str, list[str]] = {}
        for name in SCENARIOS:
            lost = [key.partition(".")[2] for key, value in scenario_parameters(name).items()
                    if key.startswith(self.component + ".") and key.partition(".")[2] in missing
                    and value != nominal.get(key)]
            if lost:
                out[name] = lost
        return out

    def verdict(self) -> str:
        """One line: drop-in, usable with the mapping, or what blocks."""
        where = f"the {self.component} of {', '.join(self.systems)}"
        blocking = self.blocking
        if blocking:
            what = sorted({f"{d.kind} {d.port}" if d.port else d.kind for d in blocking})
            return (f"verdict: B cannot replace A as {where}: {len(blocking)} blocking difference"
                    f"{'s' if len(blocking) != 1 else ''} ({', '.join(what)})")
        if self._mapped():
            return (f"verdict: B can replace A as {where} with the port mapping below "
                    "(--write-mapping FILE.ssd writes the system)")
        unitless = [d.port for d in self.differences if d.kind == "unit" and d.b is None and d.port in self.connected]
        same = "same connected ports" + ("; B declares no units, A's are assumed" if unitless else " and units")
        return f"verdict: B can replace A as {where}: a drop-in ({same})"

    def _mapped(self) -> list[PortMapping]:
        """The mappings a run needs (renamed or unit-converted, connected or bound)."""
        shown = [m for m in self.mapping.values() if m.connected and (m.renamed or m.transformation)]
        shown += [m for m in self.mapping.values() if not m.connected and m.causality == "parameter"
                  and m.a_port in self.bound_parameters and (m.renamed or m.transformation)]
        return shown

    def format(self) -> str:
        """The report: the verdict first, the scenarios B loses, then A and B, the blocking
        differences and warnings one per line, the notes one line per kind."""
        lines = [self.verdict()]
        lost = self.lost_scenarios()
        lost_names = {n for names in lost.values() for n in names}
        for scenario, names in lost.items():
            lines.append(f"lost: scenario {scenario!r}: it is set through A's parameters {', '.join(names)}, which "
                         f"B lacks; with B, --scenario {scenario} runs without them")
        lines += [f"A: {self.a.path} (model {self.a.model_name}, FMI {self.a.fmi_version})",
                  f"B: {self.b.path} (model {self.b.model_name}, FMI {self.b.fmi_version})",
                  f"component {self.component!r} of {', '.join(self.systems)}; connected ports of A: "
                  f"{', '.join(self.connected) or 'none'}"]
        if not self.differences:
            lines.append("no differences")
        notes: dict[str, list[Difference]] = {}
        for severity in ("blocking", "warning"):
            for d in self.differences:
                if d.severity == severity and not (d.kind == "missing-parameter" and d.port in lost_names):
                    lines.append(f"  {severity}: {d}")
        for d in self.differences:
            if d.severity == "note":
                notes.setdefault(d.kind, []).append(d)
        for kind, found in notes.items():
            params = [d for d in found if kind in ("missing-port", "extra-port") and "parameter" in (d.a, d.b)]
            others = [d for d in found if d not in params]
            if others:
                more = [d.port or d.message.split(":")[0] for d in others[1:]]
                tail = f" (and {len(more)} more of this kind: {', '.join(more)})" if more else ""
                lines.append(f"  note: {others[0]}{tail}")
            if params:
                who = "A has parameters that B lacks" if kind == "missing-port" else "B has extra parameters"
                lines.append(f"  note: [{kind}] {who} (not bound by the scenarios): "
                             f"{', '.join(d.port or '' for d in params)}")
        shown = self._mapped()
        if shown:
            lines.append("mapping (A port -> B port):")
            for m in shown:
                extra = "" if m.transformation is None else (
                    f", {describe_transformation(m.transformation)} ({m.a_unit} -> {m.b_unit})" if m.causality != "output"
                    else f", {describe_transformation(m.transformation)} ({m.b_unit} -> {m.a_unit})")
                lines.append(f"  {self.component}.{m.a_port} -> {self.component}.{m.b_port} "
                             f"({m.causality}{extra}; {m.reason})")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "a": str(self.a.path), "b": str(self.b.path), "component": self.component,
            "systems": list(self.systems), "ok": self.ok,
            "differences": [{**dataclasses.asdict(d), "blocking": d.blocking} for d in self.differences],
            "mapping": {k: dataclasses.asdict(m) for k, m in self.mapping.items()},
        }
