"""Co-simulation results: the rows streamed to the CSV and kept in memory as the run's
:class:`~rapm_cosim.common.results.Results`.

CSV layout (the one of :mod:`rapm_cosim.common.results_csv`, which writes it for the master
and ``rapm-cosim simulate``): a header ``time,component.variable,...`` then one row per
communication point t_k = t0 + k h, k = 0..N. Real values are written as ``repr(float(v))``
(the shortest text that reads back as the same double); Integer, Boolean and Enumeration
values as integers (``3``, ``1``); String values as text, CSV-quoted where needed
(``"a,b"``). FMI 3.0's: Float32 as Real, the integers of up to 32 bits as integers, Int64 and
UInt64 as their digits (kept as Python ints in a text column: exact, where a double would
round above 2^53), Binary as hexadecimal text. An FMI 3.0 array has one column per element,
``component.variable[i][j]`` (1-based, row-major). In :class:`~rapm_cosim.common.results.Results` numeric columns are float
arrays and String columns object arrays of str. A value that does not exist is an empty
field and reads back as NaN: in a Gauss-Seidel run, the final row (t_N) has no value for
the discrete feedthrough outputs, which are only computed when their component steps from
t_N (see :mod:`rapm_cosim.master.cosim`). A NaN computed by an FMU is written the same way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.results import Results
from rapm_cosim.common.results_csv import CsvRecorder

__all__ = ["ResultRecorder"]

#: CSV column kind of each type (FMI 3.0's: Float32 real, the integers of up to 32 bits
#: integer; the 64-bit integers text, which keeps every digit, where a double would round
#: above 2^53; Binary its bytes as hexadecimal text)
_KIND = {"Real": "real", "Integer": "integer", "Boolean": "integer", "Enumeration": "integer",
         "String": "string", "Float32": "real", "Int8": "integer", "UInt8": "integer", "Int16": "integer",
         "UInt16": "integer", "UInt32": "integer", "Int64": "string", "UInt64": "string", "Binary": "string"}


class ResultRecorder:
    """Collects rows ``[t, v_0, v_1, ...]`` for the run's :class:`Results` and streams them to a
    CSV in chunks (through :class:`~rapm_cosim.common.results_csv.CsvRecorder`).

    ``add(row)`` appends a list (kept by reference, not copied); ``flush()`` stores the
    pending rows in the preallocated array, writes them to the CSV and flushes the file.
    ``add(row, missing=positions)`` marks values that do not exist (empty fields, NaN).
    """

    def __init__(self, columns: Sequence[str], n_rows: int, path: Path | None,
                 types: Sequence[str] | None = None, keep: bool = True,
                 on_block: Callable[[np.ndarray], None] | None = None) -> None:
        # keep=False: rows are not kept in memory (streamed to the CSV and to ``on_block`` only;
        # the result then holds the last row): memory does not grow with the run's length
        self.columns = ["time", *columns]
        self.keep = keep
        self.on_block = on_block
        self.data = np.full((n_rows if keep else 1, len(self.columns)), np.nan)
        self.n_rows = 0
        self.pending: list[list[Any]] = []
        self.path = path
        kinds = ["real", *(_KIND.get(t, "real") for t in (types or ["Real"] * len(columns)))]
        #: row positions of String columns: their values are kept in ``text``, not in ``data``
        self.strings = [j for j, k in enumerate(kinds) if k == "string"]
        self.text: dict[int, list[str | None]] = {j: [] for j in self.strings}
        self._csv = CsvRecorder(path, self.columns, kinds=kinds) if path is not None else None

    def add(self, row: list[Any], missing: Sequence[int] = ()) -> None:
        """Append one row; ``missing`` are row positions with no value."""
        if missing:
            row = list(row)
            for j in missing:
                row[j] = None if j in self.text else math.nan
        self.pending.append(row)

    def add_block(self, block: np.ndarray) -> None:
        """Store and write a block of numeric rows (an array of rows of floats, no String
        column), after the pending rows, then flush the file. ``block`` is copied (its buffer
        may be reused)."""
        if self.strings:
            raise ValueError("add_block takes numeric rows only: this run has String columns")
        self.flush()
        n = len(block)
        if not n:
            return
        k = self.n_rows
        if self.keep:
            self.data[k : k + n] = block
            stored = self.data[k : k + n]
        else:
            stored = np.array(block, dtype=float)
            self.data[0] = stored[-1]
        self.n_rows = k + n
        self._stored(stored, None)

    def _stored(self, block: np.ndarray, rows: list[list[Any]] | None) -> None:
        """Pass a block just stored on (``on_block``, the CSV; ``rows``: its rows as added, when
        they hold String values)."""
        if self.on_block is not None:
            self.on_block(block)
        if self._csv is not None:
            if rows is not None:
                self._csv.write_rows(rows)
            else:
                self._csv.write_rows(block.tolist(), floats=True)  # Python floats: repr round-trips
            self._csv.flush()

    def flush(self) -> None:
        """Store and write the pending rows, then flush the file."""
        rows = self.pending
        if not rows:
            return
        self.pending = []
        k = self.n_rows
        numeric: list[list[Any]] = rows
        if self.strings:
            for j in self.strings:
                if self.keep:
                    self.text[j].extend(row[j] for row in rows)
                else:
                    self.text[j][:] = [rows[-1][j]]
            numeric = [list(row) for row in rows]
            for row in numeric:
                for j in self.strings:
                    row[j] = math.nan
        if self.keep:
            block = self.data[k : k + len(rows)]
            block[:] = numeric
        else:
            block = np.array(numeric, dtype=float)
            self.data[0] = block[-1]
        self.n_rows = k + len(rows)
        self._stored(block, rows if self.strings else None)

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        self.flush()
        if self._csv is not None:
            self._csv.close()

    def result(self, units: Mapping[str, str], **outcome: Any) -> Results:
        """The rows recorded so far as :class:`Results` (``units``: column -> unit; ``outcome``:
        the other fields of :class:`Results`)."""
        data = self.data[: self.n_rows] if self.keep else self.data[: min(self.n_rows, 1)]
        values = {name: (np.array(self.text[j], dtype=object) if j in self.text else data[:, j])
                  for j, name in enumerate(self.columns) if j}
        return Results(time=data[:, 0], columns=values, units=dict(units), rows=self.n_rows,
                       csv_path=self.path, **outcome)
