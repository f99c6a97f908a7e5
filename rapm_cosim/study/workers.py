"""The worker side of a batch (:mod:`rapm_cosim.study.engine`): the entry points a pool or Dask
worker runs (one run of :func:`rapm_cosim.study.execute.execute` each, the FMU bundle set up
once per worker), the spawned workers' ``sys.path`` cleared of other copies of
``rapm_cosim`` (:func:`_spawn_path`), and :class:`StudyError`: a batch whose workers cannot
start or be reached.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.common import interrupts
from rapm_cosim.common.errors import ParameterError, RapmError
from rapm_cosim.study.execute import Base, Bundle, execute, set_instance_reuse
from rapm_cosim.study.spec import Variation

__all__ = ["StudyError"]

#: the batch engine's logger (:mod:`rapm_cosim.study.engine`): a batch's records under one name
log = logging.getLogger("rapm_cosim.study.engine")


class StudyError(RapmError, RuntimeError):
    """A batch that cannot run (e.g. an unreachable Dask scheduler)."""


# ---------------------------------------------------------------------- worker entry points
_BUNDLE: Bundle | None = None

#: the package this process runs (a spawned worker must import the same one)
_PACKAGE = Path(__file__).resolve().parents[1]


def _foreign_entries(path: Sequence[str]) -> list[str]:
    """The entries of ``path`` (a ``sys.path``) that shadow the ``rapm_cosim`` this process
    runs: those before the entry that holds it which hold another copy (e.g. the
    ``resources/`` folder of a Python FMU run in this process, with its bundled lean package).
    Entries after it are never reached for ``rapm_cosim`` (and may hold what a worker needs:
    a checkout run with a wheel installed too); none when no entry holds it (a meta path
    finder, as an editable install's, provides it first)."""
    shadowing: list[str] = []
    for entry in path:
        init = Path(entry or ".") / "rapm_cosim" / "__init__.py"
        try:
            if not init.is_file():
                continue
            if init.resolve().parent == _PACKAGE:
                return shadowing
        except OSError:
            continue
        shadowing.append(entry)
    return []


@contextlib.contextmanager
def _spawn_path() -> Iterator[None]:
    """For the processes spawned in the block: ``sys.path`` without :func:`_foreign_entries`.
    A ``spawn`` child starts with its parent's ``sys.path`` and imports this module (the
    pool's initializer) before any code of ours runs in it, so a lean copy in front would
    end it with ``No module named 'rapm_cosim.study'``."""
    saved = sys.path[:]
    foreign = set(_foreign_entries(saved))
    if foreign:
        log.info("workers started without %d sys.path entries that hold another rapm_cosim first: %s",
                    len(foreign), ", ".join(sorted(foreign)[:3]) + (" ..." if len(foreign) > 3 else ""))
        # a new list, not an edit in place: an import in another thread may be iterating the old one
        sys.path = [e for e in saved if e not in foreign]
    try:
        yield
    finally:
        if foreign:
            sys.path = saved


#: the marker files a pool worker writes in its temporary folder (``<name>-<pid>``)
_STARTED, _FAILED = "worker-started", "worker-failed"


def _setup_worker(bundle: Bundle | None, reuse: bool, tmp: str | None = None) -> None:
    """A worker's setup; ``tmp``: its temporary folder (all of this process's temporary
    files: the FMUs' extraction), which the batch removes after the worker."""
    global _BUNDLE
    if tmp is not None:
        tempfile.tempdir = tmp
    _BUNDLE = bundle
    set_instance_reuse(reuse)


def _start_pool_worker(bundle_dir: str | None, digest: str | None, reuse: bool, tmp: str, package: str) -> None:
    """A pool worker's initializer: this package (never an FMU's copy), the bundle read from
    ``bundle_dir``, SIGINT left to the batch (which ends its workers). Writes
    ``<tmp>/worker-started-<pid>``, or ``<tmp>/worker-failed-<pid>`` with the cause (then
    raises: the pool breaks and the batch names the cause)."""
    try:
        interrupts.worker()
        sys.path[:] = [e for e in sys.path if e not in set(_foreign_entries(sys.path))]
        if str(_PACKAGE) != package:
            raise StudyError(f"the worker imported rapm_cosim from {_PACKAGE}, not {package} as the batch")
        bundle = Bundle.read(bundle_dir, digest or "") if bundle_dir is not None else None
        _setup_worker(bundle, reuse, tmp)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            Path(tmp, f"{_FAILED}-{os.getpid()}").write_text(f"{type(exc).__name__}: {exc}", encoding="utf-8")
        raise
    Path(tmp, f"{_STARTED}-{os.getpid()}").touch()


def _start_failure(tmp: str) -> str | None:
    """Why the workers of the pool whose temporary folder is ``tmp`` could not start (None:
    one started, so the pool broke in a run)."""
    folder = Path(tmp)
    failed = sorted(folder.glob(f"{_FAILED}-*"))
    if failed:
        return failed[0].read_text(encoding="utf-8", errors="replace")
    if not any(folder.glob(f"{_STARTED}-*")):
        return ("the worker process exited before it ran any code of rapm_cosim (an import at its start "
                "failed: its error is printed above)")
    return None


def _task(base: Base, bundle: Bundle | None, v: Variation, key: str, stop_time: float | None,
          keep_csv: bool) -> dict[str, Any]:
    """Run one variation; with keep_csv the record carries ``_csv`` (the results.csv bytes)."""
    if not keep_csv:
        return execute(base, bundle, v, key, stop_time)
    with tempfile.TemporaryDirectory(prefix="rapm_study_csv_") as tmp:
        rec = execute(base, bundle, v, key, stop_time, results_dir=tmp)
        files = list(Path(tmp).rglob("results.csv"))
        if files:
            rec["_csv"] = files[0].read_bytes()
        return rec


def _pool_task(base: Base, v: Variation, key: str, stop_time: float | None, keep_csv: bool) -> dict[str, Any]:
    return _task(base, _BUNDLE, v, key, stop_time, keep_csv)


def _dask_task(base: Base, bundle: Bundle | None, v: Variation, key: str, stop_time: float | None,
               keep_csv: bool, reuse: bool) -> dict[str, Any]:
    set_instance_reuse(reuse)
    return _task(base, bundle, v, key, stop_time, keep_csv)


def _check_workers(workers: int) -> None:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("workers", workers, "an integer >= 1")
