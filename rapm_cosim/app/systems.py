"""Every system ``rapm-cosim build`` writes, as one table (:data:`SYSTEM_TABLE`, one
:class:`SystemRow` per system, every family and every FMI version), and every one by name
(:func:`system_names`, :func:`named_system`); the scenarios as parameter sets.

Each system has three components, ``trajectory`` (RoseTrajectory), ``controller``
(CtcController, RafsmscController or a variant) and ``plant`` (RapmPlant), or their native
twins or FMI 3.0 builds, wired:

    trajectory.{x_d, y_d, vx_d, vy_d, ax_d, ay_d} -> controller.{same names}
    plant.{x, y, vx, vy}                         -> controller.{x, y, vx, vy}
    controller.{tau_a1, tau_a2, tau_a3}           -> plant.{tau_a1, tau_a2, tau_a3}

(the plant's ``f_ext_x``, ``f_ext_y`` are not connected; they are bound to 0 N, and
the ``disturbance`` scenario uses the plant's built-in force profile). A scenario is a set of
parameter bindings on ``plant`` and ``controller``
(:func:`rapm_cosim.sim.scenarios.scenario_parameters`, also importable from here). A row
names the model of each component's FMU and the FMI version it is built for; the table
drives what ``rapm-cosim build`` builds and writes (:mod:`rapm_cosim.app.building`), the
names, and the table of docs/reference.md (:func:`markdown_table`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from rapm_cosim.common.errors import Arg, Message, ParameterError
from rapm_cosim.fmu.interface import INTERFACES, STEP, FmuInterface
from rapm_cosim.fmu.interface import STOP_TIME as STOP
from rapm_cosim.fmu.ports import TORQUES, TRAJECTORY_OUTPUTS
from rapm_cosim.master.ssp import (
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    ParameterBinding,
    SystemDescription,
    write_ssd,
)
from rapm_cosim.sim.scenarios import SCENARIOS, scenario_parameters

#: the run of the paper, t in [0, 2 pi] on a 1 ms grid (the last grid point before 2 pi)
STOP_TIME = STOP
MEASURED = ("x", "y", "vx", "vy")
#: the components of every system, in the order of the ``.ssd``
COMPONENTS = ("trajectory", "controller", "plant")
#: the FMI versions a system is built for (``rapm-cosim build --fmi-version``)
FMI_VERSIONS = (2, 3)
#: the scenarios a native system is not written for: the native controller has no
#: measurement noise (it refuses noise_pos, noise_vel other than 0)
NATIVE_UNSUPPORTED_SCENARIOS = ("noise",)
_NATIVE_WHY = "its native controller has no measurement noise"

__all__ = ["COMPONENTS", "MEASURED", "NATIVE_UNSUPPORTED_SCENARIOS", "STOP_TIME", "SYSTEM_TABLE", "SystemRow",
           "build_command", "built_models", "interface_of", "markdown_table", "named_system", "native_scenarios", "row",
           "scenario_parameters", "ssd_name", "system_models", "system_names", "unknown_system_error",
           "write_shipped_ssd", "written_systems"]


@dataclass(frozen=True)
class SystemRow:
    """One system ``rapm-cosim build`` writes: ``<name>[-<scenario>].ssd`` for each of its
    ``scenarios``, beside its FMUs ``<model>.fmu`` (``<model>-fmi3.fmu`` for ``fmi_version`` 3).

    ``base`` is the shipped system it is built on (its connections and parameter bindings; the
    shipped systems name themselves); ``kind`` says what is swapped in: ``shipped`` (the Python
    FMUs), ``variant`` (another Python controller), ``native`` (the C twins); ``why``: why the
    scenarios left out are (the refusal of one says so)."""

    name: str
    base: str
    kind: Literal["shipped", "variant", "native"]
    #: component -> the model of its FMU (:data:`COMPONENTS`; the FMI 3.0 builds have the FMI 2.0 models' names)
    models: Mapping[str, str]
    fmi_version: int = 2
    scenarios: tuple[str, ...] = field(default_factory=lambda: tuple(SCENARIOS))
    why: str = ""

    def __post_init__(self) -> None:
        if tuple(self.models) != COMPONENTS:
            raise ParameterError(f"{self.name}.models", ", ".join(self.models), ", ".join(COMPONENTS))
        if self.fmi_version not in FMI_VERSIONS:
            raise ParameterError(f"{self.name}.fmi_version", self.fmi_version, " or ".join(map(str, FMI_VERSIONS)))
        unknown = [s for s in self.scenarios if s not in SCENARIOS]
        if unknown or not self.scenarios:
            raise ParameterError(f"{self.name}.scenarios", ", ".join(unknown) or "(none)",
                                 f"some of {', '.join(SCENARIOS)}")

    def fmu_file(self, component: str, fmi_version: int | None = None) -> str:
        """The file name of ``component``'s FMU (``fmi_version``: the row's by default)."""
        version = self.fmi_version if fmi_version is None else fmi_version
        return f"{self.models[component]}{'-fmi3' if version == 3 else ''}.fmu"


def _models(controller: str, native: bool = False) -> dict[str, str]:
    suffix = "Native" if native else ""
    return {"trajectory": f"RoseTrajectory{suffix}", "controller": f"{controller}{suffix}",
            "plant": f"RapmPlant{suffix}"}


_NATIVE = tuple(s for s in SCENARIOS if s not in NATIVE_UNSUPPORTED_SCENARIOS)

#: every system ``rapm-cosim build`` writes, in the order of :func:`system_names`
SYSTEM_TABLE: tuple[SystemRow, ...] = (
    SystemRow("rose-ctc", "rose-ctc", "shipped", _models("CtcController")),
    SystemRow("rose-rafsmsc", "rose-rafsmsc", "shipped", _models("RafsmscController")),
    SystemRow("rose-rafsmsc-sampled", "rose-rafsmsc", "variant", _models("RafsmscSampledController")),
    SystemRow("rose-ctc-integral", "rose-ctc", "variant", _models("CtcIntegralController")),
    SystemRow("rose-ctc-sampled", "rose-ctc", "variant", _models("CtcSampledController")),
    SystemRow("rose-ctc-native", "rose-ctc", "native", _models("CtcController", native=True),
              scenarios=_NATIVE, why=_NATIVE_WHY),
    SystemRow("rose-rafsmsc-native", "rose-rafsmsc", "native", _models("RafsmscController", native=True),
              scenarios=_NATIVE, why=_NATIVE_WHY),
    SystemRow("rose-ctc-fmi3", "rose-ctc", "shipped", _models("CtcController"), fmi_version=3),
    SystemRow("rose-rafsmsc-fmi3", "rose-rafsmsc", "shipped", _models("RafsmscController"), fmi_version=3),
    SystemRow("rose-ctc-native-fmi3", "rose-ctc", "native", _models("CtcController", native=True), fmi_version=3,
              scenarios=_NATIVE, why=_NATIVE_WHY),
    SystemRow("rose-rafsmsc-native-fmi3", "rose-rafsmsc", "native", _models("RafsmscController", native=True),
              fmi_version=3, scenarios=_NATIVE, why=_NATIVE_WHY),
)


def system_names() -> tuple[str, ...]:
    """Every system ``rapm-cosim build`` writes, by name (``<name>[-<scenario>].ssd``), in the
    order of :data:`SYSTEM_TABLE`: the shipped systems, the variants, the all-native ones, then
    the FMI 3.0 ones."""
    return tuple(r.name for r in SYSTEM_TABLE)


def row(name: str) -> SystemRow:
    """The row of system ``name``; an unknown name is refused (:func:`unknown_system_error`)."""
    for r in SYSTEM_TABLE:
        if r.name == name:
            return r
    raise unknown_system_error(name)


def native_scenarios() -> tuple[str, ...]:
    """The scenarios the native systems are written for (every scenario but
    :data:`NATIVE_UNSUPPORTED_SCENARIOS`)."""
    return _NATIVE


def interface_of(model: str) -> FmuInterface:
    """The interface of ``model``, a Python FMU's or its native twin's (``<model>Native``: the
    same ports, units and dependencies)."""
    return INTERFACES.get(model) or INTERFACES[model.removesuffix("Native")]


def _connectors(model: str) -> tuple[Connector, ...]:
    kinds = {"input": "input", "output": "output", "parameter": "parameter"}
    return tuple(Connector(v.name, kinds[v.causality], v.type, v.unit) for v in interface_of(model).variables)


def _bindings(scenario: str) -> dict[str, tuple[ParameterBinding, ...]]:
    """Component -> the parameter bindings of ``scenario`` (the plant's external forces bound to 0 N)."""
    per: dict[str, dict[str, float | int | bool]] = {"plant": {}, "controller": {}}
    for key, v in scenario_parameters(scenario).items():
        comp, var = key.split(".", 1)
        per[comp][var] = v
    # the external-force inputs are not connected: bound to 0 N (scenarios use the plant's force profile)
    per["plant"].update(f_ext_x=0.0, f_ext_y=0.0)
    return {"trajectory": (), **{c: (ParameterBinding.from_values(values),) for c, values in per.items()}}


def named_system(name: str, fmu_dir: Path | str, scenario: str = "nominal",
                 fmi3: Iterable[str] | None = None) -> SystemDescription:
    """System ``name`` (any of :func:`system_names`) with its FMUs taken from ``fmu_dir`` and
    the scenario's parameters bound: what ``rapm-cosim build`` writes as ``fmu_dir/<name>[-<scenario>].ssd``.

    ``fmi3``: the components whose FMU is the FMI 3.0 build (``<model>-fmi3.fmu``); default:
    every one for a row of FMI version 3, none for one of FMI version 2. Another choice gives a
    mixed-version system (the same ports, bindings and connections).

    Raises
    ------
    ParameterError
        An unknown name (the message lists the known ones), a scenario the system is not
        written for, or an ``fmi3`` that names no component.
    """
    r = row(name)
    if scenario in SCENARIOS and scenario not in r.scenarios:
        raise ParameterError("scenario", scenario, f"one of {', '.join(r.scenarios)} for {name} ({r.why})")
    bindings = _bindings(scenario)
    chosen = set(COMPONENTS if r.fmi_version == 3 else ()) if fmi3 is None else set(fmi3)
    unknown = sorted(chosen - set(COMPONENTS))
    if unknown:
        raise ParameterError("fmi3", ", ".join(unknown), f"components of {name}: {', '.join(COMPONENTS)}")
    fmu_dir = Path(fmu_dir)
    comps = tuple(Component(c, str(fmu_dir / r.fmu_file(c, 3 if c in chosen else 2)), _connectors(r.models[c]),
                            bindings[c]) for c in COMPONENTS)
    conns = ([Connection("trajectory", n, "controller", n) for n in TRAJECTORY_OUTPUTS]
             + [Connection("plant", n, "controller", n) for n in MEASURED]
             + [Connection("controller", n, "plant", n) for n in TORQUES])
    return SystemDescription(name=name, components=comps, connections=tuple(conns),
                             default_experiment=DefaultExperiment(0.0, STOP_TIME, STEP))


def ssd_name(name: str, scenario: str = "nominal") -> str:
    """The file name of system ``name`` in ``scenario`` as ``rapm-cosim build`` writes it."""
    return name + ("" if scenario == "nominal" else f"-{scenario}") + ".ssd"


def write_shipped_ssd(name: str, fmu_dir: Path | str, scenario: str = "nominal") -> Path:
    """Write ``fmu_dir/<name>[-<scenario>].ssd`` of system ``name`` (any of :func:`system_names`;
    FMU sources relative to it) and return its path."""
    path = Path(fmu_dir) / ssd_name(name, scenario)
    write_ssd(named_system(name, Path("."), scenario), path)
    return path


def written_systems(fmi_version: int = 2, kind: str | None = None) -> list[tuple[str, str]]:
    """(system, scenario) of every ``.ssd`` ``rapm-cosim build --fmi-version N`` writes: each
    row of :data:`SYSTEM_TABLE` of that FMI version (and ``kind``, if given) in each of its scenarios."""
    return [(r.name, s) for r in SYSTEM_TABLE if r.fmi_version == fmi_version and kind in (None, r.kind)
            for s in r.scenarios]


def built_models(fmi_version: int = 2) -> tuple[str, ...]:
    """The models of the FMUs the systems of FMI version ``fmi_version`` use, each once, in
    the order of :data:`SYSTEM_TABLE` (Python FMUs first, then the native ones)."""
    models = dict.fromkeys(m for r in SYSTEM_TABLE if r.fmi_version == fmi_version for m in r.models.values())
    return (*(m for m in models if not m.endswith("Native")), *(m for m in models if m.endswith("Native")))


def build_command(name: str) -> str:
    """The command that writes system ``name``'s FMUs and ``.ssd`` files (into ``--out``)."""
    return "rapm-cosim build --fmi-version 3" if row(name).fmi_version == 3 else "rapm-cosim build"


def unknown_system_error(name: str, files: str = "a path to an .ssd/.ssp") -> ParameterError:
    """The refusal of a system name that is none of :func:`system_names`: the names, ``files``
    (what else is taken), a "did you mean", and for ``<system>-<scenario>`` (an ``.ssd``'s stem)
    the scenario to pass instead."""
    from rapm_cosim.common.validation import did_you_mean

    names = system_names()
    hint = next((Message(f" (did you mean {base} with ", Arg("scenario", scen), "?)") for base in names
                 for scen in SCENARIOS if name == f"{base}-{scen}"), None) or did_you_mean(name, names)
    return ParameterError("system", name, Message(f"a shipped system ({', '.join(names)}) or {files}", hint))


def system_models(name: str) -> dict[str, str]:
    """Component -> the model name of its FMU in system ``name`` (the FMI 3.0 builds' models
    are those of the FMI 2.0 ones)."""
    return dict(row(name).models)


#: what the docs' table says of a kind of system
_KIND_WORDS = {"shipped": "the Python FMUs", "variant": "the shipped system with another controller",
               "native": "the native (C) twins"}


def markdown_table() -> str:
    """The table of docs/reference.md ("Systems by name"), one line per row of
    :data:`SYSTEM_TABLE` (tests/test_system_table.py keeps the two equal)."""
    lines = ["| name | FMUs | trajectory, controller, plant | built on | scenarios | written by |",
             "|---|---|---|---|---|---|"]
    for r in SYSTEM_TABLE:
        models = ", ".join(f"`{r.fmu_file(c)}`" for c in COMPONENTS)
        left_out = [s for s in SCENARIOS if s not in r.scenarios]
        scenarios = "every one" + (f" but {', '.join(left_out)} ({r.why})" if left_out else "")
        compiler = " (needs a C compiler)" if r.kind == "native" else ""
        lines.append(f"| `{r.name}` | {_KIND_WORDS[r.kind]}, FMI {r.fmi_version}.0 | {models} | `{r.base}` "
                     f"| {scenarios} | `{build_command(r.name)}`{compiler} |")
    return "\n".join(lines)
