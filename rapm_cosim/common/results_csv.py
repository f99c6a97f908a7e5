"""Result tables: ``time`` then ``component.variable`` columns, streamed to CSV at full precision.

Values are written with ``repr(float)``, which round-trips exactly, so two runs
can be compared to 1e-12 or bit for bit. A value that does not exist at a row
(the controller's torques at the stop time, after which nothing is applied) is
an empty field and reads back as NaN.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np


class CsvRecorder:
    """Writes rows as they come and flushes every ``flush_every`` rows, so a run that
    fails keeps everything up to its last good step. Use as a context manager."""

    def __init__(self, path: Path | str, columns: Sequence[str], flush_every: int = 200) -> None:
        if not columns or columns[0] != "time":
            raise ValueError("the first column must be 'time'")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = tuple(columns)
        self._file = self.path.open("w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(self.columns)
        self._flush_every = flush_every
        self._pending = 0
        self.rows = 0

    def write(self, values: Iterable[float | None]) -> None:
        row = ["" if v is None or (isinstance(v, float) and math.isnan(v)) else repr(float(v)) for v in values]
        if len(row) != len(self.columns):
            raise ValueError(f"row has {len(row)} values, expected {len(self.columns)}")
        self._writer.writerow(row)
        self.rows += 1
        self._pending += 1
        if self._pending >= self._flush_every:
            self._file.flush()
            self._pending = 0

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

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
