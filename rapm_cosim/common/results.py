"""The result of one run: the one type the master, the in-process loop, the app and the
studies return.

:class:`Results` holds the time series (``time`` and ``component.variable`` columns, NaN
where a value does not exist), the unit of every column, and how the run ended: its
status, the error or termination reason, the master's warnings, the FMU each component
ran, the algorithm, step size and step order. The co-simulation master
(:func:`rapm_cosim.master.run`) and the in-process loop
(:func:`rapm_cosim.sim.closed_loop.run_closed_loop`) build it in memory while they stream
``results.csv``; nothing is read back. A run asked to keep no rows (``keep_rows=False``)
holds its last row only, so its memory does not grow with its length.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rapm_cosim.common.errors import MissingDependencyError

if TYPE_CHECKING:
    import pandas

__all__ = ["STATUSES", "Results"]

#: how a run can end: it reached its stop time; an FMU asked to end it early (a complete
#: run, shorter); an FMU, the plant or the controller failed; a signal stopped it
STATUSES = ("completed", "terminated", "failed", "interrupted")


@dataclass(frozen=True)
class Results:
    """The time series of one run with units, and how the run ended.

    Attributes
    ----------
    time : numpy.ndarray
        The communication points t_k [s], shape (N + 1,) (the rows kept: the last one only
        for a run that kept no rows).
    columns : Mapping[str, numpy.ndarray]
        ``component.variable`` -> values at each time (NaN where a value does not exist);
        String columns are object arrays of str.
    units : Mapping[str, str]
        Column (``time`` included) -> unit in FMI notation (``""``: none).
    status : str
        One of :data:`STATUSES`.
    error : str or None
        Why the run failed or was interrupted (None otherwise).
    reason : str or None
        Why an FMU ended the run early (status ``terminated``).
    end_time : float
        The last communication point reached [s].
    rows : int
        The rows the run produced (also those not kept in memory).
    warnings : tuple[str, ...]
        The master's warnings, each once.
    fmus : Mapping[str, str]
        Component -> the FMU file it ran (empty for the in-process loop).
    algorithm : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    step_size : float
        The communication step h [s].
    step_order : tuple[str, ...]
        The order the components stepped in.
    csv_path : Path or None
        The CSV streamed while running (None: none was written).
    """

    time: np.ndarray
    columns: Mapping[str, np.ndarray]
    units: Mapping[str, str] = field(default_factory=dict)
    status: str = "completed"
    error: str | None = None
    reason: str | None = None
    end_time: float = math.nan
    rows: int = -1
    warnings: tuple[str, ...] = ()
    fmus: Mapping[str, str] = field(default_factory=dict)
    algorithm: str = "gauss-seidel"
    step_size: float = math.nan
    step_order: tuple[str, ...] = ()
    csv_path: Path | None = None

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status {self.status!r}: expected one of {', '.join(STATUSES)}")
        if self.rows < 0:
            object.__setattr__(self, "rows", len(self.time))

    # ------------------------------------------------------------------ the table
    def __getitem__(self, name: str) -> np.ndarray:
        """The column ``name`` (``"time"`` included).

        Raises
        ------
        KeyError
            No such column (the message lists them).
        """
        if name == "time":
            return self.time
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column {name!r} (columns: {', '.join(self.columns)})") from None

    def __contains__(self, name: object) -> bool:
        return name == "time" or name in self.columns

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.time)

    @property
    def names(self) -> list[str]:
        """Every column name, ``time`` first."""
        return ["time", *self.columns]

    def unit(self, name: str) -> str:
        """The unit of column ``name`` (``""``: none or unknown).

        Raises
        ------
        KeyError
            No such column.
        """
        self[name]
        return self.units.get(name, "")

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{"time": ..., "component.variable": ...}``: the mapping the metrics and plots take."""
        return {"time": self.time, **self.columns}

    def to_pandas(self) -> pandas.DataFrame:
        """A DataFrame, one column per result column (``time`` included), the units in
        ``DataFrame.attrs["units"]``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (``pip install 'rapm-cosim[pandas]'``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise MissingDependencyError(
                "Results.to_pandas needs pandas: pip install 'rapm-cosim[pandas]'") from None
        df = pd.DataFrame(self.as_dict())
        df.attrs["units"] = {n: self.units.get(n, "") for n in self.names}
        return df

    # ------------------------------------------------------------------ the outcome
    @property
    def completed(self) -> bool:
        """The run ended as it should: it reached its stop time, or an FMU ended it early
        (status ``terminated``)."""
        return self.status in ("completed", "terminated")

    @property
    def terminated(self) -> bool:
        """An FMU asked to end the run before the stop time (``fmi2Terminated``)."""
        return self.status == "terminated"

    def with_outcome(self, **changes: Any) -> Results:
        """A copy with other outcome fields (``status``, ``error``, ``fmus``, ...)."""
        return replace(self, **changes)

    @classmethod
    def read(cls, csv_path: Path | str) -> Results:
        """Read a ``results.csv`` written earlier, with its units sidecar (``results.units.json``).

        Parameters
        ----------
        csv_path : Path or str
            The results table.

        Returns
        -------
        Results
            The columns and their units (the outcome fields are the defaults: read them
            from the run's ``metrics.json``).
        """
        from rapm_cosim.common.results_csv import read_results
        from rapm_cosim.common.units import read_units

        cols = read_results(csv_path)
        if next(iter(cols), None) != "time":
            raise ValueError(f"{csv_path}: the first column is {next(iter(cols), None)!r}, expected 'time'")
        time = cols.pop("time")
        return cls(time, cols, read_units(csv_path), csv_path=Path(csv_path))
