"""The units sidecar of a results table: ``results.units.json`` next to ``results.csv``.

``results.csv`` keeps a plain header (``time,plant.x,...``) so that ``pandas.read_csv``,
``numpy.genfromtxt`` and the csv module read it as they are, and every value round-trips
exactly. The unit of each column is written beside it, in ``<stem>.units.json``::

    {"format": "rapm-cosim units 1", "csv": "results.csv",
     "units": {"time": "s", "plant.x": "m", "controller.tau_a1": "N.m", ...}}

Units are FMI 2.0 unit notation (``N.m``, ``m/s2``); a column without a unit (a
dimensionless or an Integer/Boolean value) maps to ``""``. A units header row inside the
CSV (``x [m]``) was not chosen: it changes the column names every reader sees and breaks
``component.variable`` look-ups; a W3C CSVW metadata file was not chosen either: it needs a
CSVW reader to be useful, where this file is one ``json.load``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from rapm_cosim.common.atomic import atomic_write_text

FORMAT = "rapm-cosim units 1"


def units_path(csv_path: Path | str) -> Path:
    """The sidecar of ``csv_path``: ``results.csv`` -> ``results.units.json``.

    Parameters
    ----------
    csv_path : Path or str
        The results table.

    Returns
    -------
    Path
        The sidecar's path, in the same folder.
    """
    p = Path(csv_path)
    return p.with_name(p.stem + ".units.json")


def write_units(csv_path: Path | str, units: Mapping[str, str | None]) -> Path:
    """Write the sidecar of ``csv_path``.

    Parameters
    ----------
    csv_path : Path or str
        The results table the units describe.
    units : Mapping[str, str or None]
        Column name -> unit (None or ``""``: no unit), in column order.

    Returns
    -------
    Path
        The sidecar written.
    """
    path = units_path(csv_path)
    body = {"format": FORMAT, "csv": Path(csv_path).name, "units": {k: (v or "") for k, v in units.items()}}
    atomic_write_text(path, json.dumps(body, indent=1) + "\n", durable=False)  # never through a link
    return path


def read_units(csv_path: Path | str) -> dict[str, str]:
    """The units of ``csv_path``'s columns, from its sidecar (empty if there is none).

    Parameters
    ----------
    csv_path : Path or str
        The results table.

    Returns
    -------
    dict[str, str]
        Column name -> unit (``""``: none).
    """
    path = units_path(csv_path)
    if not path.exists():
        return {}
    return dict(json.loads(path.read_text())["units"])
