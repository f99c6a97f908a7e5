"""Result tables: ``time`` then ``component.variable`` columns, streamed to CSV at full precision.

Values are written with ``repr(float)``, which round-trips exactly, so two runs
can be compared to 1e-12 or bit for bit. A value that does not exist at a row
(the controller's torques at the stop time, after which nothing is applied) is
an empty field and reads back as NaN. Lines end with ``\\n``.

Column kinds (``CsvRecorder(..., kinds=...)``, one per column; all ``"real"`` by default):

* ``"real"``: ``repr(float(v))``; the only kind of the shipped systems, whose files stay
  byte-identical;
* ``"integer"`` (FMI Integer, Boolean and Enumeration values): ``str(int(v))``, ``3``, ``1``;
* ``"string"``: the text, quoted as RFC 4180 says when it holds a comma, a double quote,
  CR or LF, or leading/trailing blanks (``"a,b"``), a double quote inside doubled; an empty string is written as two
  double quotes.

A missing value (NaN or None) is an empty field whatever the kind. :func:`read_results`
reads numeric columns as float arrays and a column with any non-numeric field as an object
array of strings.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import IO

import numpy as np

from rapm_cosim.common.atomic import open_output

KINDS = ("real", "integer", "string")
_NEEDS_QUOTES = (",", '"', "\r", "\n")


def _missing(v: object) -> bool:
    return v is None or (isinstance(v, float) and v != v)


def format_string(text: str) -> str:
    """One CSV field holding ``text`` (quoted where RFC 4180 needs it; ``""`` if empty)."""
    if text == "" or any(c in text for c in _NEEDS_QUOTES) or text != text.strip():
        return '"' + text.replace('"', '""') + '"'
    return text


def _format_value(v: object, kind: str) -> str:
    if _missing(v):
        return ""
    if kind == "real":
        return repr(float(v))  # type: ignore[arg-type]
    if kind == "integer":
        return str(int(v))  # type: ignore[call-overload]
    return format_string(str(v))


def format_rows(rows: Iterable[Sequence[object]], kinds: Sequence[str] | None = None,
                floats: bool = False) -> str:
    """CSV lines (each ending in a newline) of rows: ``repr(float(v))`` for ``"real"``
    columns (the shortest text that reads back as the same double), see the module for the
    other kinds; NaN or None as an empty field. ``kinds`` None: every column is real.
    ``floats``: every value is a Python float already (rows of ``ndarray.tolist()``), so
    the conversion is skipped (the master's rows: callgrind of ``rapm-cosim run``)."""
    if kinds is not None and any(k != "real" for k in kinds):
        return "".join(",".join(_format_value(v, k) for v, k in zip(row, kinds, strict=True)) + "\n"
                       for row in rows)
    lines = []
    for row in rows:
        values = row if floats else list(map(float, row))  # type: ignore[arg-type]
        line = ",".join(map(repr, values))
        if "nan" in line:  # rare: only then pay for the per-value test
            line = ",".join("" if v != v else repr(v) for v in values)
        lines.append(line + "\n")
    return "".join(lines)


class CsvRecorder:
    """Streams rows to a results CSV: the header, then rows as they come, flushed every
    ``flush_every`` rows, so a run that fails keeps everything up to its last good step.

    The one writer of the format, used by the in-process loop and by the master. Use as a
    context manager, or call :meth:`close`.
    """

    def __init__(self, path: Path | str, columns: Sequence[str], flush_every: int = 200,
                 kinds: Sequence[str] | None = None) -> None:
        if not columns or columns[0] != "time":
            raise ValueError(f"the first column must be 'time', not {columns[0] if columns else None!r}")
        if kinds is not None:
            if len(kinds) != len(columns) or any(k not in KINDS for k in kinds):
                raise ValueError(f"kinds {list(kinds)!r}: expected one of {KINDS} per column")
            if kinds[0] != "real":
                raise ValueError("the time column is real")
        self.kinds = None if kinds is None or all(k == "real" for k in kinds) else tuple(kinds)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = tuple(columns)
        self._file: IO[str] | None = open_output(self.path)  # never through a symbolic link
        try:  # the names quoted as RFC 4180 says, as the strings (a name with a comma or a quote)
            self._file.write(",".join(map(format_string, self.columns)) + "\n")
            self._file.flush()
        except OSError as exc:  # the disk is full already: the file named
            raise self._named(exc) from exc
        self._flush_every = flush_every
        self._pending = 0
        self.rows = 0

    def write(self, values: Sequence[object]) -> None:
        """One row (NaN or None: no value)."""
        if len(values) != len(self.columns):
            raise ValueError(f"row has {len(values)} values, expected {len(self.columns)}")
        self.write_rows([[math.nan if v is None else v for v in values]])

    def write_rows(self, rows: Sequence[Sequence[object]], floats: bool = False) -> None:
        """Several rows (NaN or None: no value; ``floats``: see :func:`format_rows`)."""
        if self._file is None:
            raise ValueError(f"{self.path} is closed")
        try:
            self._file.write(format_rows(rows, self.kinds, floats=floats and self.kinds is None))
        except OSError as exc:
            raise self._named(exc) from exc
        self.rows += len(rows)
        self._pending += len(rows)
        if self._pending >= self._flush_every:
            self.flush()

    def _named(self, exc: OSError) -> OSError:
        """After a failed write (the disk is full, the file-size limit): the file cut back to
        its last complete row (so the rows written stay readable), closed without writing
        more, and ``exc`` naming the file (a failed ``write`` names none)."""
        f, self._file = self._file, None
        if f is not None:
            with contextlib.suppress(OSError, ValueError):
                fd = f.fileno()
                size = os.fstat(fd).st_size
                reader = os.open(self.path, os.O_RDONLY | os.O_NOFOLLOW)  # the write end cannot read
                try:
                    if os.path.samestat(os.fstat(reader), os.fstat(fd)):
                        tail = os.pread(reader, min(size, 1 << 20), max(0, size - (1 << 20)))
                        cut = tail.rfind(b"\n")
                        if cut >= 0:
                            os.ftruncate(fd, size - len(tail) + cut + 1)
                finally:
                    os.close(reader)
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, fd)  # what is still buffered goes nowhere
                os.close(null)
            with contextlib.suppress(OSError, ValueError):
                f.close()
        return exc if exc.filename is not None else OSError(exc.errno, exc.strerror, str(self.path))

    def flush(self) -> None:
        if self._file is not None:
            try:
                self._file.flush()
            except OSError as exc:
                raise self._named(exc) from exc
            self._pending = 0

    def close(self) -> None:
        """Flush and close (idempotent; a close that cannot flush still closes)."""
        if self._file is not None:
            self.flush()  # a failed flush cuts the file to its last row and closes it
            if self._file is not None:
                self._file.close()
                self._file = None

    def __enter__(self) -> CsvRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_results(path: Path | str) -> dict[str, np.ndarray]:
    """Read a results CSV into name -> float array (empty fields -> NaN); a column with a
    field that is not a number (a String column) is an object array of str (an empty field: the empty string)."""
    with Path(path).open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    try:
        data = [[float(v) if v != "" else math.nan for v in row] for row in rows]
    except ValueError:
        return {name: _column([row[k] for row in rows]) for k, name in enumerate(header)}
    arr = np.array(data, dtype=float).reshape(len(data), len(header))
    return {name: arr[:, k] for k, name in enumerate(header)}


def _column(fields: list[str]) -> np.ndarray:
    try:
        return np.array([float(v) if v != "" else math.nan for v in fields], dtype=float)
    except ValueError:
        return np.array(fields, dtype=object)
