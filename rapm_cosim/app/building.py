"""Build the FMUs and write the systems beside them: what ``rapm-cosim build`` writes, and
what the commands that need FMUs (``run``, ``paper``, ``export``) write when the FMU folder is
incomplete, so the two never differ.

Both follow the one table of systems, :data:`rapm_cosim.app.systems.SYSTEM_TABLE`: ``build``
(FMI version 2, the default) builds every FMU (``<model>.fmu``: the Python FMUs and their
native twins, the models of every FMI 2.0 row among them) and writes each FMI 2.0 row in each of
its scenarios as ``<name>[-<scenario>].ssd`` (``rose-ctc.ssd``,
``rose-ctc-offset.ssd``, ``rose-ctc-native.ssd``, ...); ``rapm-cosim build --fmi-version 3``
(:func:`build` with ``fmi_version=3``) builds the FMI 3.0 builds of every FMU instead, beside
the FMI 2.0 ones and never over them (``RapmPlant-fmi3.fmu``, ``RapmPlantNative-fmi3.fmu``,
...), and writes the FMI 3.0 rows (``rose-ctc-fmi3[-<scenario>].ssd``,
``rose-ctc-native-fmi3[-<scenario>].ssd``, ...). Every one runs by name (:func:`built_system`).
"""

from __future__ import annotations

import logging
from pathlib import Path

from rapm_cosim.app import systems as table
from rapm_cosim.app.systems import build_command, named_system, ssd_name, write_shipped_ssd
from rapm_cosim.common.errors import NotBuiltError
from rapm_cosim.master.ssp import SystemDescription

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
        One per FMI 2.0 system of the table and scenario it is written for.
    """
    d = Path(fmu_dir)
    return [d / ssd_name(name, scen) for name, scen in table.written_systems(2)]


def write_systems(fmu_dir: Path | str, fmi_version: int = 2, kind: str | None = None) -> list[Path]:
    """Write every system of FMI version ``fmi_version`` (and ``kind``, if given) in every
    scenario it is written for (:func:`rapm_cosim.app.systems.written_systems`) as
    ``fmu_dir/<system>[-<scenario>].ssd``.

    Parameters
    ----------
    fmu_dir : Path or str
        The folder holding the FMUs (the ``.ssd`` files name them relative to it).
    fmi_version : int, default 2
        3: the FMI 3.0 systems (``rose-ctc-fmi3[-<scenario>].ssd``, ...) instead.
    kind : str, optional
        Only the rows of this kind (``shipped``, ``variant``, ``native``).

    Returns
    -------
    list[Path]
        The files written.
    """
    return [write_shipped_ssd(name, fmu_dir, scen) for name, scen in table.written_systems(fmi_version, kind)]


def build(fmu_dir: Path | str = "fmus", fmi_version: int = 2) -> list[Path]:
    """Build every FMU into ``fmu_dir`` (the Python FMUs and the native twins, those of the
    table's rows among them) and write every system of the table of that FMI version there
    (each file logged at INFO).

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
    from rapm_cosim.build.fmus import build_all, default_models

    # every FMU this project builds for the version, and the models of the table's rows (a row
    # naming a model it does not build is refused before anything is built)
    models = tuple(dict.fromkeys((*default_models(fmi_version), *table.built_models(fmi_version))))
    built = list(build_all(fmu_dir, models=models, fmi_version=fmi_version).values())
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
    ensure_fmus(d, table.built_models(2))
    if all(p.exists() for p in shipped_ssd_paths(d)):
        return []
    written = write_systems(d)
    log.info("wrote the shipped systems %s into %s (rapm-cosim build)", ", ".join(p.name for p in written), d)
    return written


def build_fmi3_native_fmus_and_systems(fmu_dir: Path | str = "fmus") -> list[Path]:
    """The native part of ``rapm-cosim build --fmi-version 3``: build the FMI 3.0 builds of the
    native FMUs (``<model>-fmi3.fmu``, :func:`rapm_cosim.build.native.build_all_native_fmi3`)
    into ``fmu_dir`` and write the FMI 3.0 native systems beside them
    (the native rows of FMI version 3 of :data:`rapm_cosim.app.systems.SYSTEM_TABLE`,
    ``rose-ctc-native-fmi3[-<scenario>].ssd``, ...), each file logged at INFO.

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
    from rapm_cosim.build.native import TWINS, build_all_native_fmi3

    # every native twin, and the native models of the table's FMI 3.0 rows (one that is no twin is refused)
    native = [m for m in table.built_models(3) if m.endswith("Native")]
    built = build_all_native_fmi3(fmu_dir, tuple(dict.fromkeys((*TWINS, *native))))
    for p in built:
        log.info("built %s (FMI 3.0)", p)
    systems = write_systems(fmu_dir, 3, kind="native")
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
