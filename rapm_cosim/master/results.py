"""Co-simulation results: streamed CSV and the in-memory result object.

CSV layout (the one of :mod:`rapm_cosim.common.results_csv`, which writes it for the master
and ``rapm-cosim simulate``): a header ``time,component.variable,...`` then one row per
communication point t_k = t0 + k h, k = 0..N. Every value is written as ``repr(float(v))`` (the shortest text that reads back
as the same double; Integer and Boolean values as ``3.0``, ``1.0``). A value that does not
exist is an empty field and reads back as NaN: in a Gauss-Seidel run, the final row (t_N)
has no value for the feedthrough outputs, which are only computed when their component
steps at t_N (see :mod:`rapm_cosim.master.cosim`). A NaN computed by an FMU is written the
same way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rapm_cosim.common.results_csv import CsvRecorder, read_results

__all__ = ["CosimResult", "ResultRecorder", "read_csv"]


@dataclass(frozen=True)
class CosimResult:
    """The time series of a run.

    Attributes:
        time: shape (N + 1,), the communication points t_k [s].
        values: column name (``component.variable``) -> array of shape (N + 1,); NaN where
            the CSV has an empty field.
        csv_path: the CSV written while running (None if none was asked for).
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        step_order: the order the components stepped in.
        step_size: h [s].
    """

    time: np.ndarray
    values: Mapping[str, np.ndarray]
    csv_path: Path | None = None
    algorithm: str = "gauss-seidel"
    step_order: tuple[str, ...] = ()
    step_size: float = math.nan
    warnings: tuple[str, ...] = field(default=())

    @property
    def columns(self) -> list[str]:
        """Column names after ``time``."""
        return list(self.values)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.values[name]
        except KeyError:
            raise KeyError(f"no column {name!r} (columns: {', '.join(self.values)})") from None


def read_csv(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a results CSV back: ``(time, {column: values})``; empty fields become NaN
    (the reader of :mod:`rapm_cosim.common.results_csv`, split into time and the other columns)."""
    cols = read_results(path)
    if next(iter(cols), None) != "time":
        raise ValueError(f"{path}: the first column is {next(iter(cols), None)!r}, expected 'time'")
    time = cols.pop("time")
    return time, cols


class ResultRecorder:
    """Collects rows ``[t, v_0, v_1, ...]`` for the :class:`CosimResult` and streams them to a
    CSV in chunks (through :class:`~rapm_cosim.common.results_csv.CsvRecorder`).

    ``add(row)`` appends a list (kept by reference, not copied); ``flush()`` stores the
    pending rows in the preallocated array, writes them to the CSV and flushes the file.
    ``add(row, missing=positions)`` marks values that do not exist (empty fields, NaN).
    """

    def __init__(self, columns: Sequence[str], n_rows: int, path: Path | None, keep: bool = True,
                 on_block: Callable[[np.ndarray], None] | None = None) -> None:
        # keep=False: rows are not kept in memory (streamed to the CSV and to ``on_block`` only;
        # the result then holds the last row): memory does not grow with the run's length
        self.columns = ["time", *columns]
        self.keep = keep
        self.on_block = on_block
        self.data = np.full((n_rows if keep else 1, len(self.columns)), np.nan)
        self.n_rows = 0
        self.pending: list[list[float]] = []
        self.path = path
        self._csv = CsvRecorder(path, self.columns) if path is not None else None

    def add(self, row: list[float], missing: Sequence[int] = ()) -> None:
        """Append one row; ``missing`` are row positions with no value."""
        if missing:
            row = list(row)
            for j in missing:
                row[j] = math.nan
        self.pending.append(row)

    def flush(self) -> None:
        """Store and write the pending rows, then flush the file."""
        rows = self.pending
        if not rows:
            return
        self.pending = []
        k = self.n_rows
        if self.keep:
            block = self.data[k : k + len(rows)]
            block[:] = rows
        else:
            block = np.array(rows, dtype=float)
            self.data[0] = block[-1]
        self.n_rows = k + len(rows)
        if self.on_block is not None:
            self.on_block(block)
        if self._csv is not None:
            self._csv.write_rows(block.tolist())  # Python floats: repr round-trips
            self._csv.flush()

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        self.flush()
        if self._csv is not None:
            self._csv.close()

    def result(self, **kwargs: object) -> CosimResult:
        """The rows recorded so far as a :class:`CosimResult`."""
        data = self.data[: self.n_rows] if self.keep else self.data[: min(self.n_rows, 1)]
        values = {name: data[:, j] for j, name in enumerate(self.columns) if j}
        return CosimResult(
            time=data[:, 0], values=values, csv_path=self.path, **kwargs  # type: ignore[arg-type]
        )
