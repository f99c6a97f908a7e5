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

    def format(self) -> str:
        lines = [f"A: {self.a.path} (model {self.a.model_name}, FMI {self.a.fmi_version})",
                 f"B: {self.b.path} (model {self.b.model_name}, FMI {self.b.fmi_version})",
                 f"component {self.component!r} of {', '.join(self.systems)}; connected ports of A: "
                 f"{', '.join(self.connected) or 'none'}"]
        blocking = self.blocking
        if blocking:
            lines.append(f"B cannot replace A: {len(blocking)} blocking difference"
                         f"{'s' if len(blocking) != 1 else ''}")
        elif not self.differences:
            lines.append("B can replace A: no differences")
        else:
            lines.append("B can replace A; differences that do not block it:")
        grouped: dict[str, list[str]] = {}
        for severity in ("blocking", "warning", "note"):
            for d in self.differences:
                if d.severity != severity:
                    continue
                # unconnected parameters only in A or only in B: one line each
                if severity == "note" and d.kind in ("missing-port", "extra-port") and "parameter" in (d.a, d.b):
                    grouped.setdefault(d.kind, []).append(d.port or "")
                    continue
                lines.append(f"  {severity}: {d}")
        for kind, names in grouped.items():
            who = "A has parameters that B lacks" if kind == "missing-port" else "B has extra parameters"
            lines.append(f"  note: [{kind}] {who} (not bound by the scenarios): {', '.join(names)}")
        shown = [m for m in self.mapping.values() if m.connected and (m.renamed or m.transformation)]
        shown += [m for m in self.mapping.values() if not m.connected and m.causality == "parameter"
                  and m.a_port in self.bound_parameters and (m.renamed or m.transformation)]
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
