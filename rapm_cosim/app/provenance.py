"""What a co-simulation run is made of, read from the system and its FMUs before it runs:
the unit of each result column (from the FMUs' model descriptions) and the FMU file each
component uses (``metrics.json``'s ``fmus``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.master import RunOptions, SystemDescription, check_system, read_system


@dataclass(frozen=True)
class SystemFacts:
    """The units of the result columns and the FMUs of a system.

    Attributes
    ----------
    units : dict[str, str]
        ``time`` and every ``component.variable`` column -> its unit (``""``: none), in the
        order of the results table.
    fmus : dict[str, str]
        Component name -> the FMU file it runs (``archive.ssp!/resources/X.fmu`` for an FMU
        inside an ``.ssp``).
    default_stop_time : float or None
        The stop time of the system's default experiment [s].
    """

    units: dict[str, str]
    fmus: dict[str, str]
    default_stop_time: float | None = None


def _unit(variable: Any) -> str:
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or ""


def system_facts(system: SystemDescription | Path | str, options: RunOptions) -> SystemFacts:
    """Validate ``system`` with ``options`` and read its column units and FMU files.

    Parameters
    ----------
    system : SystemDescription, Path or str
        The system, or an ``.ssd``/``.ssp`` path.
    options : RunOptions
        The run's options (FMU swaps and recorded variables change the columns).

    Returns
    -------
    SystemFacts
        The units and the FMUs.

    Raises
    ------
    SystemValidationError
        The system does not validate (every problem listed).
    """
    desc = system if isinstance(system, SystemDescription) else read_system(system)
    plan = check_system(desc, options)
    units = {"time": "s"}
    for cp in plan.components:
        variables = {v.name: v for v in cp.model_description.modelVariables}
        for slot in cp.slots:
            units[slot.column] = _unit(variables.get(slot.name))
    ordered = {"time": "s", **{c: units.get(c, "") for c in plan.columns}}
    fmus: dict[str, str] = {}
    for comp in desc.components:
        if comp.name in options.fmus:
            fmus[comp.name] = str(Path(options.fmus[comp.name]).resolve())
        elif desc.archive_dir is not None and desc.origin is not None and "://" not in comp.source:
            fmus[comp.name] = f"{desc.origin}!/{comp.source}"
        else:
            src = comp.source
            if src.startswith("file:"):
                from urllib.parse import unquote, urlsplit

                src = unquote(urlsplit(src).path)
            base = desc.origin.parent if desc.origin is not None else Path.cwd()
            fmus[comp.name] = str((base / src).resolve())
    de = desc.default_experiment
    return SystemFacts(ordered, fmus, de.stop_time if de is not None else None)
