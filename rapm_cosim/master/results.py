"""Co-simulation results: streamed CSV and the in-memory result object.

CSV layout: a header ``time,component.variable,...`` then one row per communication point
t_k = t0 + k h, k = 0..N. Values are written with ``repr(float)`` (shortest text that
round-trips to the same double), integers as integers. A missing value is an empty field:
in a Gauss-Seidel run the final row (t_N) has no value for feedthrough outputs, which are
only computed when their component steps at t_N (see :mod:`rapm_cosim.master.cosim`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

__all__ = ["CosimResult", "CsvRecorder", "read_csv"]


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
    """Read a results CSV back: ``(time, {column: values})``; empty fields become NaN."""
    with Path(path).open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = [[float(x) if x else math.nan for x in row] for row in reader]
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    if header[0] != "time":
        raise ValueError(f"{path}: the first column is {header[0]!r}, expected 'time'")
    return data[:, 0].copy(), {name: data[:, j].copy() for j, name in enumerate(header) if j}


class CsvRecorder:
    """Collects rows ``[t, v_0, v_1, ...]`` and streams them to a CSV in chunks.

    ``add(row)`` appends a list (kept by reference, not copied); ``flush()`` writes the
    pending rows, flushes the file and stores them in the preallocated array. A value that
    does not exist (the feedthrough outputs of the last Gauss-Seidel row) is marked with
    ``add(row, missing=indices)``: an empty field in the CSV, NaN in the arrays. A NaN
    computed by an FMU is written as ``nan``.
    """

    def __init__(self, columns: Sequence[str], n_rows: int, path: Path | None) -> None:
        self.columns = ["time", *columns]
        self.data = np.full((n_rows, len(self.columns)), np.nan)
        self.n_rows = 0
        self.pending: list[list[float]] = []
        self._missing: dict[int, frozenset[int]] = {}
        self.path = path
        self._file: IO[str] | None = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = path.open("w", newline="")
            self._file.write(",".join(self.columns) + "\n")
            self._file.flush()

    def add(self, row: list[float], missing: Sequence[int] = ()) -> None:
        """Append one row; ``missing`` are row positions with no value."""
        if missing:
            self._missing[len(self.pending)] = frozenset(missing)
            row = [math.nan if j in missing else v for j, v in enumerate(row)]
        self.pending.append(row)

    def flush(self) -> None:
        """Write the pending rows and flush the file."""
        rows = self.pending
        if not rows:
            return
        missing, self._missing = self._missing, {}
        self.pending = []
        k = self.n_rows
        self.data[k : k + len(rows)] = rows
        self.n_rows = k + len(rows)
        if self._file is None:
            return
        lines = [",".join(map(repr, row)) for row in rows]
        for i, gone in missing.items():
            lines[i] = ",".join("" if j in gone else repr(v) for j, v in enumerate(rows[i]))
        self._file.write("\n".join(lines) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        self.flush()
        if self._file is not None:
            self._file.close()
            self._file = None

    def result(self, **kwargs: object) -> CosimResult:
        """The rows recorded so far as a :class:`CosimResult`."""
        data = self.data[: self.n_rows]
        values = {name: data[:, j] for j, name in enumerate(self.columns) if j}
        return CosimResult(
            time=data[:, 0], values=values, csv_path=self.path, **kwargs  # type: ignore[arg-type]
        )
