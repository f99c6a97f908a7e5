"""The folder of one run and its protocol, in one place: what ``run``, ``simulate``,
``paper``, ``compare`` and the studies write.

:class:`RunFolder` is a context manager. On entry it defers SIGINT/SIGTERM
(:mod:`rapm_cosim.common.interrupts`: a signal sets a flag that :meth:`RunFolder.tick`
raises between steps), locks the folder (refusing another process's run and, unless
``overwrite``, an earlier result) and writes ``metrics.json`` with status ``running``.
:meth:`RunFolder.finish` writes the final ``metrics.json`` (``completed``, ``terminated``,
``failed`` or ``interrupted``) and returns its content, which is what the run reports as
its ``info``: the file and the object are one. On exit a run that has no final status yet
gets one (``interrupted`` for a signal, ``failed`` for any other exception), the lock is
released, and a signal that arrived after the last step is raised only then, after the
final status is on disk. Without a folder (``out=None``) nothing is written, and the same
status document is built in memory.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from rapm_cosim.common import interrupts
from rapm_cosim.common.atomic import DISK_FULL, rewrite_in_place
from rapm_cosim.common.errors import Interrupted, RefusedError
from rapm_cosim.common.locks import DirLock
from rapm_cosim.common.output_dir import RESULT_FILES, now_iso, prepare_output_dir
from rapm_cosim.common.units import write_units
from rapm_cosim.sim.metrics import Metrics, metrics_document, write_metrics

__all__ = ["RowsSeen", "RunFolder", "signal_name"]


def signal_name(signum: int) -> str:
    """``SIGINT``, ``SIGTERM`` or ``signal N``."""
    return {2: "SIGINT", 15: "SIGTERM"}.get(signum, f"signal {signum}")


class RowsSeen:
    """The rows a run has handed on so far (those in ``results.csv``): their count and last time."""

    def __init__(self) -> None:
        self.rows = 0
        self.last_time: float | None = None

    def add(self, block: Any) -> None:
        if len(block):
            self.rows += len(block)
            self.last_time = float(block[-1][0])

    def facts(self) -> dict[str, Any]:
        """``rows`` and, once there is a row, ``last_time``, for ``metrics.json``."""
        return {"rows": self.rows, **({"last_time": self.last_time} if self.last_time is not None else {})}


class RunFolder:
    """One run's files: ``results.csv`` (written by the runner), ``results.units.json`` and
    ``metrics.json``, with the lock and the signal deferral around them.

    Parameters
    ----------
    out : Path, str or None
        The folder (None: no files; the status document is still built).
    info : Mapping[str, Any]
        The run's facts, written into every version of ``metrics.json``.
    overwrite : bool
        Replace an earlier result in ``out`` (else :class:`~rapm_cosim.common.errors.RefusedError`).
    purpose : str
        Named in the lock (``run``, ``simulate``, ``study``).
    progress : callable, optional
        Called as ``progress(t, stop)`` by :meth:`tick`.
    files : tuple[str, ...]
        The files of an earlier result, refused unless ``overwrite`` (a study resumes: none).
    status_file : str
        The status document: ``metrics.json`` for a run, ``study.json`` for a study's batch.
    claim : callable, optional
        Called once the folder is locked, before anything is written or removed there: it
        may refuse the folder (raise), remove what the new run replaces, and returns more
        facts for the status document (a study: its runs, those resumed). What is decided
        on the folder's content is decided under the lock, so nothing is removed while
        another process holds it.
    """

    def __init__(self, out: Path | str | None, info: Mapping[str, Any], *, overwrite: bool = False,
                 purpose: str = "run", progress: Callable[[float, float], None] | None = None,
                 files: tuple[str, ...] = RESULT_FILES, status_file: str = "metrics.json",
                 claim: Callable[[], Mapping[str, Any]] | None = None) -> None:
        self.out = Path(out) if out is not None else None
        self.info = dict(info)
        self.overwrite = overwrite
        self.purpose = purpose
        self.progress = progress
        self.files = files
        self.status_file = status_file
        self.claim = claim
        #: the final ``metrics.json`` content, once :meth:`finish` wrote it
        self.document: dict[str, Any] | None = None
        #: for a run that ends without :meth:`finish` (a signal, an exception): what it had,
        #: as ``(metrics or None, facts)``
        self.partial: Callable[[], tuple[Metrics | None, dict[str, Any]]] = lambda: (None, {})
        #: the dead process whose lock was taken over (None: none)
        self.stale: str | None = None
        self._lock: DirLock | None = None
        self._created = False  # the folder did not exist before this run
        self._discarded = False
        self._signals = interrupts.deferred(on_end=self._ended_at_once)
        self._clock = 0.0
        self.start_time = ""

    @property
    def csv_path(self) -> Path | None:
        """``out/results.csv`` (None without a folder)."""
        return self.out / "results.csv" if self.out is not None else None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> RunFolder:
        self._signals.__enter__()
        try:
            if self.out is not None:
                self._created = not os.path.lexists(self.out)
                if self.out.exists() and not self.out.is_dir():
                    raise RefusedError(f"{self.out}: exists and is not a directory")
                self._lock = prepare_output_dir(self.out, overwrite=self.overwrite, purpose=self.purpose,
                                                files=self.files)
                self.stale = self._lock.stale
            if self.claim is not None:
                self.info.update(self.claim())
            self.start_time = now_iso()
            self._clock = time.perf_counter()
            if self.out is not None:
                # atomic, not synced: a "running" lost in a power cut says no less than no file
                write_metrics(self.out / self.status_file, {**self.info, "status": "running", "completed": False,
                                                            "start_time": self.start_time, "pid": os.getpid()},
                              durable=False)
        except BaseException as exc:
            self._release()
            self._signals.__exit__(type(exc), exc, exc.__traceback__)
            raise
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> Literal[False]:
        try:
            if self.document is None and not self._discarded:
                metrics, facts = self.partial()
                if isinstance(exc, Interrupted):
                    self.finish("interrupted", metrics=metrics,
                                error=f"interrupted by {signal_name(exc.signum)}; the rows before it are kept",
                                **facts)
                elif isinstance(exc, KeyboardInterrupt):
                    self.finish("interrupted", metrics=metrics, error="interrupted; the rows before it are kept",
                                **facts)
                elif isinstance(exc, OSError) and exc.errno in DISK_FULL:
                    self.finish("failed", metrics=metrics, error=f"the disk is full: {exc.filename or '?'} "
                                f"({exc.strerror or exc}); the complete rows before it are kept", **facts)
                elif exc is not None:
                    self.finish("failed", metrics=metrics, error=str(exc) or type(exc).__name__, **facts)
                else:
                    self.finish("failed", metrics=metrics, error="the run ended without a final status", **facts)
        finally:
            self._release()
            # raises a signal that arrived after the last step, now that the status is final
            self._signals.__exit__(exc_type, exc, tb)
        return False

    def _ended_at_once(self, signum: int) -> None:
        """A second signal during a call that did not return (a long FMU step): called from
        the signal watcher just before the process ends (:func:`interrupts.deferred`).
        ``results.csv`` is cut back to its last complete row (what was still buffered is
        lost), the final status written, the lock released."""
        if self.document is not None or self._discarded or self.out is None:
            return
        csv = self.csv_path
        if csv is not None and os.path.isfile(csv):
            with contextlib.suppress(OSError):
                fd = os.open(csv, os.O_RDWR | os.O_NOFOLLOW)
                try:
                    size = os.fstat(fd).st_size
                    tail = os.pread(fd, min(size, 1 << 20), max(0, size - (1 << 20)))
                    cut = tail.rfind(b"\n")
                    if cut >= 0 and cut + 1 < len(tail):
                        os.ftruncate(fd, size - len(tail) + cut + 1)
                finally:
                    os.close(fd)
        self.finish("interrupted", error=f"interrupted by {signal_name(signum)} twice during a step that did not "
                    "return: the second signal ended the process at once; the complete rows before it are kept")
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def discard(self) -> None:
        """For a run that never started (an FMU that cannot be loaded or initialised): remove
        what this run wrote (``results.csv``, its units, the status file) and the folder if
        this run created it and it is empty, so a refused run leaves nothing behind."""
        self._discarded = True
        if self.out is None:
            return
        for path in (self.csv_path, self.out / "results.units.json", self.out / self.status_file):
            if path is not None and os.path.lexists(path):
                os.unlink(path)
        self._release()
        if self._created:
            with contextlib.suppress(OSError):
                self.out.rmdir()

    # ------------------------------------------------------------------ during the run
    def write_units(self, units: Mapping[str, str]) -> None:
        """``results.units.json`` beside ``results.csv`` (nothing without a folder)."""
        if self.csv_path is not None:
            write_units(self.csv_path, units)

    def tick(self, t: float, stop: float) -> None:
        """Between steps: raise a deferred signal, report progress."""
        interrupts.check()
        if self.progress is not None:
            self.progress(t, stop)

    @staticmethod
    def check() -> None:
        """Between units of work (the runs of a batch): raise a deferred signal."""
        interrupts.check()

    def finish(self, status: str, *, metrics: Metrics | None = None, error: str | None = None,
               **facts: Any) -> dict[str, Any]:
        """Write the final ``metrics.json`` and return its content.

        Parameters
        ----------
        status : str
            ``completed``, ``terminated``, ``failed`` or ``interrupted``.
        metrics : Metrics, optional
            The run's metrics (None: none could be computed).
        error : str, optional
            Why it failed or was interrupted.
        **facts
            More run facts (``rows``, ``last_time``, ``step``, ...).
        """
        doc: dict[str, Any] = {**self.info, "status": status,
                               "completed": status in ("completed", "terminated")}
        if error is not None:
            doc["error"] = error
        doc.update(start_time=self.start_time, end_time=now_iso(), elapsed=time.perf_counter() - self._clock)
        doc.update(facts)
        if metrics is not None:
            doc.update(metrics.as_dict())
        if self.out is not None:
            try:
                self.document = write_metrics(self.out / self.status_file, doc)
            except OSError as exc:
                # the disk is full: the final status over the "running" one, in the space it holds
                self.document = metrics_document(doc)
                text = json.dumps(self.document, indent=2) + "\n"
                if exc.errno not in DISK_FULL or not rewrite_in_place(self.out / self.status_file, text.encode()):
                    raise
        else:
            self.document = metrics_document(doc)
        return self.document
