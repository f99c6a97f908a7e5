"""``rapm-cosim export``: a self-contained ``.ssp`` of a shipped system and scenario, or of an ``.ssd``.

The archive holds ``SystemStructure.ssd`` (the system with the scenario's
parameters bound inline on the components, the flat subset libcosim reads, and
the fixed-step annotations) and the FMUs under ``resources/``. libcosim loads
it with ``CosimExecution.from_ssp_file``; the project's master runs it as well.
An ``.ssd`` file is packed with every FMU its components name (relative to it, ``../``
included; a file that is not an FMU is refused), the sources rewritten to the archive's
``resources/``, with its own parameters (``scenario`` is then not applied). The step size is
written for libcosim and Ecos (the OSP annotation) and for OMSimulator (the OpenModelica
annotation on the root system, which its SSP importer requires).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rapm_cosim.app.systems import system_names, unknown_system_error
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.master.ssp import read_ssd, write_ssp


def export_system(name: str, out: Path | str, fmu_dir: Path | str = "fmus", scenario: str = "nominal",
                  parameters: Mapping[str, Any] | None = None) -> Path:
    """Write ``out`` (an ``.ssp``) for shipped system ``name`` in ``scenario``, or for the ``.ssd`` file ``name``.

    Parameters
    ----------
    name : str
        A system ``rapm-cosim build`` writes, by name (``rose-ctc``, ``rose-rafsmsc``, the
        variants, the native and FMI 3.0 ones: :func:`rapm_cosim.app.systems.system_names`;
        FMUs from ``fmu_dir``, the FMI 2.0 ones built there if missing) or a path to an ``.ssd`` file.
    out : Path or str
        The ``.ssp`` to write.
    fmu_dir : Path or str, default "fmus"
        The FMUs of the shipped systems.
    scenario : str, default "nominal"
        The scenario bound on a shipped system.
    parameters : mapping, optional
        ``component.variable`` -> value (e.g. an .ssv's), bound after the scenario's.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ParameterError
        ``out`` does not end in ``.ssp``, or ``name`` is neither a system name nor an ``.ssd``.
    NotBuiltError
        A system named whose FMUs are not in ``fmu_dir`` (the message says which build writes them).
    """
    out = Path(out)
    if out.suffix != ".ssp":
        raise ParameterError("out", str(out), "a file name ending in .ssp")
    if name not in system_names():
        src = Path(name)
        if src.suffix != ".ssd" or not src.is_file():
            raise unknown_system_error(name, "an existing .ssd file (an .ssp is already self-contained)")
        system = read_ssd(src)
        fmus = _system_fmus(system, src)
        out.parent.mkdir(parents=True, exist_ok=True)
        return write_ssp(system, fmus, out)
    from rapm_cosim.app.building import built_system

    system = built_system(name, fmu_dir, scenario)
    if parameters:
        system = _bind(system, parameters)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_ssp(system, {c.name: c.source for c in system.components}, out)


def _system_fmus(system: Any, ssd: Path) -> dict[str, Path]:
    """The FMU file of each of ``system``'s components: its source as written, relative to the
    ``.ssd``'s folder (``../`` and absolute paths included, links followed), for the archive to
    pack under ``resources/``. A URI, a missing file and a file that is not an FMU archive (no
    ``modelDescription.xml`` in a zip, or over the reading limits) raise :class:`SspError`
    naming the component: an archive packs FMUs, never another file (``../../etc/passwd``)."""
    import urllib.parse
    import zipfile

    from rapm_cosim.master.errors import SspError
    from rapm_cosim.master.ssp import check_fmu, fmu_file
    from rapm_cosim.master.ssp.sources import component_origin

    folder = ssd.resolve().parent  # as the reader takes it: an .ssd that is a link names files beside its target
    out: dict[str, Path] = {}
    for comp in system.components:
        where = f'<ssd:Component name="{comp.name}" source="{comp.source}">'
        scheme = urllib.parse.urlsplit(comp.source).scheme
        if len(scheme) > 1:  # one letter: a Windows drive
            raise SspError(str(ssd), where, f"a URI (scheme {scheme!r}) is not supported: give the FMU's path "
                           "relative to the .ssd")
        path = fmu_file(system, comp)  # where its own .ssd names it, ../ and links included
        if path is None:
            if component_origin(system, comp)[1] is not None:
                continue  # inside a nested .ssp: write_ssp takes it from there
            path = (folder / comp.source).resolve()  # an absolute path: packed as well
        if not path.is_file():
            raise SspError(str(ssd), where, f"FMU {path} does not exist or is not a regular file")
        try:
            with zipfile.ZipFile(path) as zf:
                zf.getinfo("modelDescription.xml")
        except (OSError, zipfile.BadZipFile, KeyError):
            raise SspError(str(ssd), where, f"{path} is not an FMU (no modelDescription.xml in a zip "
                           "archive): only FMUs are packed") from None
        check_fmu(path)  # the reading limits, as for every FMU
        out[comp.name] = path
    return out


def _bind(system: Any, parameters: Mapping[str, Any]) -> Any:
    """The system with one more parameter binding per component named in ``parameters``."""
    from dataclasses import replace

    from rapm_cosim.master.ssp import ParameterBinding

    comps = []
    names = {c.name for c in system.components}
    for key in parameters:
        if key.split(".", 1)[0] not in names:
            raise ParameterError("parameter set", key, f"component.variable with component in {', '.join(names)}")
    for c in system.components:
        mine = {k.split(".", 1)[1]: v for k, v in parameters.items() if k.split(".", 1)[0] == c.name}
        if mine:
            binding = ParameterBinding.from_values(mine, name="parameter-set")
            c = replace(c, parameter_bindings=(*c.parameter_bindings, binding))
        comps.append(c)
    return replace(system, components=tuple(comps))
