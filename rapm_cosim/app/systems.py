"""The shipped systems ``rose-ctc`` and ``rose-rafsmsc`` and the scenarios as parameter sets;
the variants, all-native and FMI 3.0 systems built on them; every one by name
(:func:`system_names`, :func:`named_system`).

Each system has three components, ``trajectory`` (RoseTrajectory), ``controller``
(CtcController or RafsmscController) and ``plant`` (RapmPlant), wired:

    trajectory.{x_d, y_d, vx_d, vy_d, ax_d, ay_d} -> controller.{same names}
    plant.{x, y, vx, vy}                         -> controller.{x, y, vx, vy}
    controller.{tau_a1, tau_a2, tau_a3}           -> plant.{tau_a1, tau_a2, tau_a3}

(the plant's ``f_ext_x``, ``f_ext_y`` are not connected; they are bound to 0 N, and
the ``disturbance`` scenario uses the plant's built-in force profile). A scenario is a set of
parameter bindings on ``plant`` and ``controller``
(:func:`rapm_cosim.sim.scenarios.scenario_parameters`, also importable from here).
"""

from __future__ import annotations

from pathlib import Path

from rapm_cosim.common.errors import ParameterError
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
from rapm_cosim.sim.scenarios import scenario_parameters

#: system name -> controller model name
SYSTEMS = {"rose-ctc": "CtcController", "rose-rafsmsc": "RafsmscController"}
#: the all-native variants, written by ``rapm-cosim build`` as ``.ssd`` files beside the FMUs:
#: name -> (the shipped system it equals, component -> native model)
NATIVE_SYSTEMS = {"rose-ctc-native": ("rose-ctc", {"trajectory": "RoseTrajectoryNative",
                                                   "controller": "CtcControllerNative",
                                                   "plant": "RapmPlantNative"}),
                  "rose-rafsmsc-native": ("rose-rafsmsc", {"trajectory": "RoseTrajectoryNative",
                                                           "controller": "RafsmscControllerNative",
                                                           "plant": "RapmPlantNative"})}
#: the variants written by ``rapm-cosim build`` as ``.ssd`` files beside the FMUs, in every scenario:
#: name -> (the shipped system it is built on, component -> model of the FMU swapped in)
VARIANT_SYSTEMS = {"rose-rafsmsc-sampled": ("rose-rafsmsc", {"controller": "RafsmscSampledController"}),
                   "rose-ctc-integral": ("rose-ctc", {"controller": "CtcIntegralController"}),
                   "rose-ctc-sampled": ("rose-ctc", {"controller": "CtcSampledController"})}

#: the FMI 3.0 variants, written by ``rapm-cosim build --fmi-version 3`` beside the FMI 3.0 FMUs:
#: name -> the shipped system it equals (each FMU ``<model>-fmi3.fmu`` instead of ``<model>.fmu``)
FMI3_SYSTEMS = {"rose-ctc-fmi3": "rose-ctc", "rose-rafsmsc-fmi3": "rose-rafsmsc"}
#: the scenarios a native system is not written for: the native controller has no
#: measurement noise (it refuses noise_pos, noise_vel other than 0)
NATIVE_UNSUPPORTED_SCENARIOS = ("noise",)
#: the FMI 3.0 native systems (``rapm-cosim build --fmi-version 3``), one per native system:
#: ``<native system>-fmi3`` -> (the FMI 2.0 native system it equals, the components whose FMU is
#: the FMI 3.0 build ``<model>-fmi3.fmu`` of :mod:`rapm_cosim.build.native_fmi3`: all)
NATIVE_FMI3_SYSTEMS = {f"{name}-fmi3": (name, tuple(models)) for name, (_base, models) in NATIVE_SYSTEMS.items()}
#: the run of the paper, t in [0, 2 pi] on a 1 ms grid (the last grid point before 2 pi)
STOP_TIME = STOP
MEASURED = ("x", "y", "vx", "vy")

__all__ = ["FMI3_SYSTEMS", "MEASURED", "NATIVE_SYSTEMS", "NATIVE_UNSUPPORTED_SCENARIOS", "STOP_TIME", "SYSTEMS",
           "VARIANT_SYSTEMS", "fmi3_system", "native_system", "native_scenarios", "scenario_parameters",
           "shipped_system", "variant_system", "write_shipped_ssd"]
__all__ += ["build_command", "named_system", "ssd_name", "system_models", "system_names",
            "unknown_system_error", "interface_of"]


def _connectors(model: str) -> tuple[Connector, ...]:
    iface = INTERFACES[model]
    kinds = {"input": "input", "output": "output", "parameter": "parameter"}
    return tuple(Connector(v.name, kinds[v.causality], v.type, v.unit) for v in iface.variables)


def _binding(values: dict) -> ParameterBinding:
    return ParameterBinding.from_values(values)


def shipped_system(name: str, fmu_dir: Path | str, scenario: str = "nominal") -> SystemDescription:
    """System ``name`` with its FMUs taken from ``fmu_dir`` and the scenario's parameters bound."""
    try:
        ctrl_model = SYSTEMS[name]
    except KeyError:
        from rapm_cosim.common.validation import did_you_mean

        raise ParameterError("system", name, f"one of {', '.join(SYSTEMS)} or a path to an .ssd/.ssp"
                             f"{did_you_mean(name, SYSTEMS)}") from None
    fmu_dir = Path(fmu_dir)
    values = scenario_parameters(scenario)
    per: dict[str, dict[str, float | int | bool]] = {"plant": {}, "controller": {}}
    for key, v in values.items():
        comp, var = key.split(".", 1)
        per[comp][var] = v
    # the external-force inputs are not connected: bound to 0 N (scenarios use the plant's force profile)
    per["plant"].update(f_ext_x=0.0, f_ext_y=0.0)
    comps = (
        Component("trajectory", str(fmu_dir / "RoseTrajectory.fmu"), _connectors("RoseTrajectory")),
        Component("controller", str(fmu_dir / f"{ctrl_model}.fmu"), _connectors(ctrl_model),
                  (_binding(per["controller"]),)),
        Component("plant", str(fmu_dir / "RapmPlant.fmu"), _connectors("RapmPlant"), (_binding(per["plant"]),)),
    )
    conns = ([Connection("trajectory", n, "controller", n) for n in TRAJECTORY_OUTPUTS]
             + [Connection("plant", n, "controller", n) for n in MEASURED]
             + [Connection("controller", n, "plant", n) for n in TORQUES])
    return SystemDescription(name=name, components=comps, connections=tuple(conns),
                             default_experiment=DefaultExperiment(0.0, STOP_TIME, STEP))


def native_scenarios() -> tuple[str, ...]:
    """The scenarios the native systems are written for (every scenario but
    :data:`NATIVE_UNSUPPORTED_SCENARIOS`)."""
    from rapm_cosim.sim.scenarios import SCENARIOS

    return tuple(s for s in SCENARIOS if s not in NATIVE_UNSUPPORTED_SCENARIOS)


def native_system(name: str, fmu_dir: Path | str, scenario: str = "nominal") -> SystemDescription:
    """The all-native system ``name`` (:data:`NATIVE_SYSTEMS`): its shipped system with each
    component's FMU replaced by its native twin (the same ports, parameters and bindings)."""
    base, models = NATIVE_SYSTEMS[name]
    if scenario in NATIVE_UNSUPPORTED_SCENARIOS:
        raise ParameterError("scenario", scenario, f"one of {', '.join(native_scenarios())} for {name} (its "
                             "native controller has no measurement noise)")
    system = shipped_system(base, fmu_dir, scenario)
    fmu_dir = Path(fmu_dir)
    comps = tuple(Component(c.name, str(fmu_dir / f"{models[c.name]}.fmu"), c.connectors, c.parameter_bindings)
                  for c in system.components)
    return SystemDescription(name=name, components=comps, connections=system.connections,
                             default_experiment=system.default_experiment)


def variant_system(name: str, fmu_dir: Path | str, scenario: str = "nominal") -> SystemDescription:
    """The variant ``name`` (:data:`VARIANT_SYSTEMS`): its shipped system with the named
    components' FMUs swapped (their own connectors; the scenario's bindings, which the
    swapped-in FMU has too)."""
    base, models = VARIANT_SYSTEMS[name]
    system = shipped_system(base, fmu_dir, scenario)
    fmu_dir = Path(fmu_dir)
    comps = tuple(c if c.name not in models else Component(c.name, str(fmu_dir / f"{models[c.name]}.fmu"),
                                                           _connectors(models[c.name]), c.parameter_bindings)
                  for c in system.components)
    return SystemDescription(name=name, components=comps, connections=system.connections,
                             default_experiment=system.default_experiment)


def fmi3_system(name: str, fmu_dir: Path | str, scenario: str = "nominal") -> SystemDescription:
    """The FMI 3.0 system ``name`` (:data:`FMI3_SYSTEMS`): its shipped system with each FMU
    replaced by its FMI 3.0 build (the same ports, parameters, bindings and connections)."""
    from rapm_cosim.build.fmus import fmu_file_name

    system = shipped_system(FMI3_SYSTEMS[name], fmu_dir, scenario)
    comps = tuple(Component(c.name, str(Path(c.source).with_name(fmu_file_name(Path(c.source).stem, 3))),
                            c.connectors, c.parameter_bindings) for c in system.components)
    return SystemDescription(name=name, components=comps, connections=system.connections,
                             default_experiment=system.default_experiment)


def write_shipped_ssd(name: str, fmu_dir: Path | str, scenario: str = "nominal") -> Path:
    """Write ``fmu_dir/<name>.ssd`` (FMU sources relative to it) and return its path; ``name``
    is a shipped system, a native one (:data:`NATIVE_SYSTEMS`), a variant (:data:`VARIANT_SYSTEMS`)
    or an FMI 3.0 one (:data:`FMI3_SYSTEMS`)."""
    path = Path(fmu_dir) / ssd_name(name, scenario)
    write_ssd(named_system(name, Path("."), scenario), path)
    return path


def system_names() -> tuple[str, ...]:
    """Every system ``rapm-cosim build`` writes, by name (``<name>[-<scenario>].ssd``): the
    shipped systems, the variants, the all-native ones, then the FMI 3.0 ones."""
    return (*SYSTEMS, *VARIANT_SYSTEMS, *NATIVE_SYSTEMS, *FMI3_SYSTEMS, *NATIVE_FMI3_SYSTEMS)


def ssd_name(name: str, scenario: str = "nominal") -> str:
    """The file name of system ``name`` in ``scenario`` as ``rapm-cosim build`` writes it."""
    return name + ("" if scenario == "nominal" else f"-{scenario}") + ".ssd"


def build_command(name: str) -> str:
    """The command that writes system ``name``'s FMUs and ``.ssd`` files (into ``--out``)."""
    if name in FMI3_SYSTEMS or name in NATIVE_FMI3_SYSTEMS:
        return "rapm-cosim build --fmi-version 3"
    return "rapm-cosim build"


def unknown_system_error(name: str, files: str = "a path to an .ssd/.ssp") -> ParameterError:
    """The refusal of a system name that is none of :func:`system_names`: the names, ``files``
    (what else is taken), a "did you mean", and for ``<system>-<scenario>`` (an ``.ssd``'s stem)
    the scenario to pass instead."""
    from rapm_cosim.common.validation import did_you_mean
    from rapm_cosim.sim.scenarios import SCENARIOS

    names = system_names()
    hint = next((f" (did you mean {base} with scenario={scen!r}?)" for base in names for scen in SCENARIOS
                 if name == f"{base}-{scen}"), "") or did_you_mean(name, names)
    return ParameterError("system", name, f"a shipped system ({', '.join(names)}) or {files}{hint}")


def interface_of(model: str) -> FmuInterface:
    """The interface of ``model``, a Python FMU's or its native twin's (``<model>Native``: the
    same ports, units and dependencies)."""
    return INTERFACES.get(model) or INTERFACES[model.removesuffix("Native")]


def system_models(name: str) -> dict[str, str]:
    """Component -> the model name of its FMU in system ``name`` (the FMI 3.0 builds' models
    are those of the FMI 2.0 ones)."""
    from rapm_cosim.build.fmus import FMI3_SUFFIX

    return {c.name: Path(c.source).stem.removesuffix(FMI3_SUFFIX) for c in named_system(name, ".").components}


def named_system(name: str, fmu_dir: Path | str, scenario: str = "nominal") -> SystemDescription:
    """System ``name`` (any of :func:`system_names`) with its FMUs taken from ``fmu_dir`` and
    the scenario's parameters bound: what ``rapm-cosim build`` writes as ``fmu_dir/<name>[-<scenario>].ssd``.

    Raises
    ------
    ParameterError
        An unknown name (the message lists the known ones), or a scenario the system is not
        written for.
    """
    if name in VARIANT_SYSTEMS:
        return variant_system(name, fmu_dir, scenario)
    if name in NATIVE_SYSTEMS:
        return native_system(name, fmu_dir, scenario)
    if name in FMI3_SYSTEMS:
        return fmi3_system(name, fmu_dir, scenario)
    if name in NATIVE_FMI3_SYSTEMS:
        return native_fmi3_system(name, fmu_dir, scenario)
    if name in SYSTEMS:
        return shipped_system(name, fmu_dir, scenario)
    raise unknown_system_error(name)


# ------------------------------------------------------------------ FMI 3.0 native systems

__all__ += ["NATIVE_FMI3_SYSTEMS", "native_fmi3_system", "write_native_fmi3_systems"]


def native_fmi3_system(name: str, fmu_dir: Path | str, scenario: str = "nominal",
                       fmi3: tuple[str, ...] | None = None) -> SystemDescription:
    """The FMI 3.0 native system ``name`` (:data:`NATIVE_FMI3_SYSTEMS`): its FMI 2.0 native system
    with the FMU of each component of ``fmi3`` (default: the system's, all three) replaced by
    its FMI 3.0 build ``<model>-fmi3.fmu`` (the same ports, parameters and bindings). A subset
    gives a mixed-version system."""
    from rapm_cosim.build.native_fmi3 import fmi3_file_name

    base, default = NATIVE_FMI3_SYSTEMS[name]
    chosen = default if fmi3 is None else tuple(fmi3)
    system = native_system(base, fmu_dir, scenario)
    unknown = sorted(set(chosen) - {c.name for c in system.components})
    if unknown:
        raise ParameterError("fmi3", ", ".join(unknown), f"components of {name}: "
                             f"{', '.join(c.name for c in system.components)}")
    models = NATIVE_SYSTEMS[base][1]
    fmu_dir = Path(fmu_dir)
    comps = tuple(Component(c.name, str(fmu_dir / fmi3_file_name(models[c.name])), c.connectors,
                            c.parameter_bindings) if c.name in chosen else c for c in system.components)
    return SystemDescription(name=name, components=comps, connections=system.connections,
                             default_experiment=system.default_experiment)


def write_native_fmi3_systems(fmu_dir: Path | str) -> list[Path]:
    """Write every FMI 3.0 native system (:data:`NATIVE_FMI3_SYSTEMS`) in every scenario it runs
    as ``fmu_dir/<name>[-<scenario>].ssd`` (FMU sources relative to it); returns the paths."""
    fmu_dir = Path(fmu_dir)
    written = []
    for name in NATIVE_FMI3_SYSTEMS:
        for scenario in native_scenarios():
            path = fmu_dir / ssd_name(name, scenario)
            write_ssd(native_fmi3_system(name, Path("."), scenario), path)
            written.append(path)
    return written
