"""Result tables: ``time`` then ``component.variable`` columns, streamed to CSV at full precision.

Values are written with ``repr(float)``, which round-trips exactly, so two runs
can be compared to 1e-12 or bit for bit. A value that does not exist at a row
(the controller's torques at the stop time, after which nothing is applied) is
an empty field and reads back as NaN. Lines end with ``\\n``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import IO

import numpy as np


def format_rows(rows: Iterable[Sequence[float]]) -> str:
    """CSV lines (each ending in a newline) of rows of numbers: ``repr(float(v))``, the
    shortest text that reads back as the same double; NaN as an empty field."""
    lines = []
    for row in rows:
        floats = list(map(float, row))
        line = ",".join(map(repr, floats))
        if "nan" in line:  # rare: only then pay for the per-value test
            line = ",".join("" if v != v else repr(v) for v in floats)
        lines.append(line + "\n")
    return "".join(lines)


class CsvRecorder:
    """Streams rows to a results CSV: the header, then rows as they come, flushed every
    ``flush_every`` rows, so a run that fails keeps everything up to its last good step.

    The one writer of the format, used by the in-process loop and by the master. Use as a
    context manager, or call :meth:`close`.
    """

    def __init__(self, path: Path | str, columns: Sequence[str], flush_every: int = 200) -> None:
        if not columns or columns[0] != "time":
            raise ValueError(f"the first column must be 'time', not {columns[0] if columns else None!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = tuple(columns)
        self._file: IO[str] | None = self.path.open("w", newline="")
        self._file.write(",".join(self.columns) + "\n")
        self._file.flush()
        self._flush_every = flush_every
        self._pending = 0
        self.rows = 0

    def write(self, values: Sequence[float]) -> None:
        """One row (NaN or None: no value)."""
        if len(values) != len(self.columns):
            raise ValueError(f"row has {len(values)} values, expected {len(self.columns)}")
        self.write_rows([[math.nan if v is None else v for v in values]])

    def write_rows(self, rows: Sequence[Sequence[float]]) -> None:
        """Several rows of numbers (NaN: no value)."""
        if self._file is None:
            raise ValueError(f"{self.path} is closed")
        self._file.write(format_rows(rows))
        self.rows += len(rows)
        self._pending += len(rows)
        if self._pending >= self._flush_every:
            self.flush()

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()
            self._pending = 0

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> CsvRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_results(path: Path | str) -> dict[str, np.ndarray]:
    """Read a results CSV into name -> float array (empty fields -> NaN)."""
    with Path(path).open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        data = [[float(v) if v != "" else math.nan for v in row] for row in reader]
    arr = np.array(data, dtype=float).reshape(len(data), len(header))
    return {name: arr[:, k] for k, name in enumerate(header)}
