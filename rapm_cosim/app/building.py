"""Build the FMUs and write the shipped systems beside them: what ``rapm-cosim build`` writes,
and what the commands that need FMUs (``run``, ``paper``, ``export``) write when the FMU folder
is incomplete, so the two never differ.

Into one folder: ``RapmPlant.fmu``, ``RoseTrajectory.fmu``, ``CtcController.fmu``,
``RafsmscController.fmu``, the native twins ``RapmPlantNative.fmu``, ``RoseTrajectoryNative.fmu``,
``CtcControllerNative.fmu``, ``RafsmscControllerNative.fmu`` (when a C compiler is at hand), the
shipped systems ``rose-ctc.ssd``, ``rose-rafsmsc.ssd`` (nominal parameters) and
``rose-ctc-<scenario>.ssd``, ``rose-rafsmsc-<scenario>.ssd`` for the other scenarios, and the
all-native ``rose-ctc-native.ssd``, ``rose-rafsmsc-native.ssd`` and
``rose-ctc-native-<scenario>.ssd``, ``rose-rafsmsc-native-<scenario>.ssd`` (every scenario but ``noise``),
and the controller variants ``rose-rafsmsc-sampled``, ``rose-ctc-integral``, ``rose-ctc-sampled``
(``[-<scenario>].ssd``, every scenario). Every one runs by name (:func:`built_system`).

``rapm-cosim build --fmi-version 3`` (:func:`build` with ``fmi_version=3``) writes the FMI 3.0
builds instead, beside the FMI 2.0 ones and never over them: ``RapmPlant-fmi3.fmu``,
``RoseTrajectory-fmi3.fmu``, ``CtcController-fmi3.fmu``, ``RafsmscController-fmi3.fmu`` (every
Python FMU), the native ones from the same C sources (``<model>Native-fmi3.fmu``), and the
systems that use them, ``rose-ctc-fmi3.ssd``, ``rose-rafsmsc-fmi3.ssd``,
``rose-ctc-fmi3-<scenario>.ssd``, ``rose-rafsmsc-fmi3-<scenario>.ssd`` and the all-native
``rose-ctc-native-fmi3[-<scenario>].ssd``, ``rose-rafsmsc-native-fmi3[-<scenario>].ssd``.
"""

from __future__ import annotations

import logging
from pathlib import Path

from rapm_cosim.app.systems import (
    FMI3_SYSTEMS,
    NATIVE_FMI3_SYSTEMS,
    NATIVE_SYSTEMS,
    SYSTEMS,
    VARIANT_SYSTEMS,
    build_command,
    named_system,
    native_scenarios,
    ssd_name,
    write_shipped_ssd,
)
from rapm_cosim.common.errors import NotBuiltError
from rapm_cosim.master.ssp import SystemDescription
from rapm_cosim.sim.scenarios import SCENARIOS

log = logging.getLogger(__name__)


def shipped_ssd_paths(fmu_dir: Path | str) -> list[Path]:
    """The ``.ssd`` files :func:`build` writes into ``fmu_dir``.

    Parameters
    ----------
    fmu_dir : Path or str
        The FMU folder.

    Returns
    -------
    list[Path]
        One per shipped system and scenario.
    """
    d = Path(fmu_dir)
    return [d / ssd_name(name, scen) for name, scen in _systems()]


def _systems() -> list[tuple[str, str]]:
    """(system, scenario) of every ``.ssd`` written: the shipped systems in every scenario, the
    native ones in every scenario they run (:func:`rapm_cosim.app.systems.native_scenarios`)."""
    return ([(name, scen) for name in SYSTEMS for scen in SCENARIOS]
            + [(name, scen) for name in NATIVE_SYSTEMS for scen in native_scenarios()]
            + [(name, scen) for name in VARIANT_SYSTEMS for scen in SCENARIOS])


def _systems3() -> list[tuple[str, str]]:
    """(system, scenario) of every ``.ssd`` of the FMI 3.0 build: the FMI 3.0 systems in every scenario."""
    return ([(name, scen) for name in FMI3_SYSTEMS for scen in SCENARIOS]
            + [(name, scen) for name in NATIVE_FMI3_SYSTEMS for scen in native_scenarios()])


def write_systems(fmu_dir: Path | str, fmi_version: int = 2) -> list[Path]:
    """Write every shipped system in every scenario as ``fmu_dir/<system>[-<scenario>].ssd``.

    Parameters
    ----------
    fmu_dir : Path or str
        The folder holding the FMUs (the ``.ssd`` files name them relative to it).
    fmi_version : int, default 2
        3: the FMI 3.0 systems (``rose-ctc-fmi3[-<scenario>].ssd``) instead.

    Returns
    -------
    list[Path]
        The files written.
    """
    return [write_shipped_ssd(name, fmu_dir, scen) for name, scen in (_systems3() if fmi_version == 3 else _systems())]


def build(fmu_dir: Path | str = "fmus", fmi_version: int = 2) -> list[Path]:
    """Build every FMU into ``fmu_dir`` and write the shipped systems there (each file logged
    at INFO).

    Parameters
    ----------
    fmu_dir : Path or str, default "fmus"
        The output folder (created).
    fmi_version : int, default 2
        3: the FMI 3.0 builds (``<model>-fmi3.fmu``) and their systems (see the module
        docstring); the FMI 2.0 files in ``fmu_dir`` are left as they are.

    Returns
    -------
    list[Path]
        Every file written: the FMUs, then the ``.ssd`` files.

    Raises
    ------
    FmuBuildError, NativeBuildError
        A build failed.
    """
    from rapm_cosim.build.fmus import build_all

    built = list(build_all(fmu_dir, fmi_version=fmi_version).values())
    systems = write_systems(fmu_dir, fmi_version)
    for p in systems:
        log.info("wrote %s", p)
    return built + systems


def ensure_built(fmu_dir: Path | str) -> list[Path]:
    """Build what is missing of what :func:`build` writes (the FMUs, the ``.ssd`` files),
    logging what is built.

    The native plant is skipped with a logged warning when no C compiler is at hand (the
    shipped systems do not need it).

    Parameters
    ----------
    fmu_dir : Path or str
        The FMU folder.

    Returns
    -------
    list[Path]
        The ``.ssd`` files written (empty when they were all there).
    """
    from rapm_cosim.build.fmus import ensure_fmus

    d = Path(fmu_dir)
    ensure_fmus(d)
    if all(p.exists() for p in shipped_ssd_paths(d)):
        return []
    written = write_systems(d)
    log.info("wrote the shipped systems %s into %s (rapm-cosim build)", ", ".join(p.name for p in written), d)
    return written


def build_fmi3_native_fmus_and_systems(fmu_dir: Path | str = "fmus") -> list[Path]:
    """The native part of ``rapm-cosim build --fmi-version 3``: build the FMI 3.0 builds of the
    native FMUs (``<model>-fmi3.fmu``, :func:`rapm_cosim.build.native.build_all_native_fmi3`)
    into ``fmu_dir`` and write the FMI 3.0 native systems beside them
    (``rose-ctc-native-fmi3[-<scenario>].ssd``,
    :func:`rapm_cosim.app.systems.write_native_fmi3_systems`), each file logged at INFO.

    Parameters
    ----------
    fmu_dir : Path or str, default "fmus"
        The output folder (created). The FMI 2.0 files there are left alone (other names).

    Returns
    -------
    list[Path]
        Every file written: the FMUs, then the ``.ssd`` files.

    Raises
    ------
    NativeBuildError
        A build failed (no C compiler: the message says how to get one).
    """
    from rapm_cosim.app.systems import write_native_fmi3_systems
    from rapm_cosim.build.native import build_all_native_fmi3

    built = build_all_native_fmi3(fmu_dir)
    for p in built:
        log.info("built %s (FMI 3.0)", p)
    systems = write_native_fmi3_systems(fmu_dir)
    for p in systems:
        log.info("wrote %s", p)
    return built + systems


def built_system(name: str, fmu_dir: Path | str, scenario: str | None = None) -> SystemDescription:
    """System ``name`` (any of :func:`rapm_cosim.app.systems.system_names`) in ``scenario``
    (default nominal) with its FMUs in ``fmu_dir``: what ``run``, ``export`` and a study's
    ``--base NAME`` take by name. The FMI 2.0 systems' missing FMUs are built first, as
    :func:`ensure_built` does (the native ones when a C compiler is at hand); the FMI 3.0 ones
    are not built (``rapm-cosim build --fmi-version 3`` does).

    Raises
    ------
    ParameterError
        An unknown name (the known ones listed, with a "did you mean") or a scenario the
        system is not written for; nothing is built.
    NotBuiltError
        An FMU of the system is not in ``fmu_dir``: the message names the files and the
        build command that writes them.
    """
    scenario = scenario or "nominal"
    named_system(name, Path("."), scenario)  # the name and the scenario, before anything is built
    d = Path(fmu_dir)
    command = build_command(name)
    if command == "rapm-cosim build":
        ensure_built(d)
    system = named_system(name, d.resolve(), scenario)
    missing = tuple(Path(c.source).name for c in system.components if not Path(c.source).is_file())
    if missing:
        why = ""
        if any(m.removesuffix("-fmi3.fmu").removesuffix(".fmu").endswith("Native") for m in missing):
            from rapm_cosim.build.sources import c_compiler

            why = (" (the native FMUs are compiled with the system C compiler: none found, set CC or put cc, "
                   "gcc or clang on PATH)" if c_compiler() is None else
                   " (the native FMUs need a C compiler; the build log says why they were not built)")
        raise NotBuiltError(name, missing, command,
                            f"system {name!r} needs {', '.join(missing)} in {d}, which {'is' if len(missing) == 1 else 'are'} "
                            f"not there: `{command} --out {d}` writes {'it' if len(missing) == 1 else 'them'}{why}")
    return system
