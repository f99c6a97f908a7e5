"""The ``pool`` executor of a batch: a :class:`concurrent.futures.ProcessPoolExecutor` with the
``spawn`` context; the runs of a pool broken by a dying worker resubmitted to a new one (at
most ``max_retries`` times each), and a signal that cancels the queued runs and ends the
workers at once.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import tempfile
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from rapm_cosim.common import interrupts
from rapm_cosim.study.execute import Base, Bundle
from rapm_cosim.study.run_log import _lost
from rapm_cosim.study.spec import Study, Variation
from rapm_cosim.study.workers import _PACKAGE, StudyError, _pool_task, _spawn_path, _start_failure, _start_pool_worker


def _run_pool(todo: Iterable[tuple[str, Variation]], base: Base, bundle: Bundle | None, study: Study,
              workers: int, keep: bool, reuse: bool, max_retries: int,
              accept: Callable[[dict[str, Any], Variation], None]) -> None:
    """The runs of ``todo`` in a pool of ``workers`` spawned processes.

    The bundle goes to the workers as files (their initializer reads it). A pool whose
    workers could not start raises :class:`StudyError` naming the cause; a pool broken by a
    worker that died in a run is replaced and the runs it had not returned resubmitted. A
    signal (or any exception) cancels the queued runs and ends the workers at once: the
    records accepted so far are kept, the runs in progress are not recorded (a resume runs them).
    """
    ctx = multiprocessing.get_context("spawn")
    pending = list(todo)
    attempts: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="rapm_study_bundle_") as shared:
        bundle_dir = str(bundle.write(Path(shared) / "bundle")) if bundle is not None else None
        digest = bundle.digest if bundle is not None else None
        while pending:
            interrupts.check()
            # the workers' temporary files go into a folder the batch removes, a killed worker's too
            with tempfile.TemporaryDirectory(prefix="rapm_study_pool_") as tmp:
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_start_pool_worker,
                                           initargs=(bundle_dir, digest, reuse, tmp, str(_PACKAGE)))
                try:
                    broken = _pool_round(pool, pending, base, study, keep, max_retries, attempts, accept)
                except BaseException:
                    _end_pool(pool)
                    raise
                if broken:
                    pool.shutdown(wait=True, cancel_futures=True)
                    cause = _start_failure(tmp)
                    if cause is not None:
                        raise StudyError(f"a pool worker could not start: {cause}")
                else:
                    pool.shutdown(wait=True)
            pending.sort(key=lambda kv: kv[1].index)


def _pool_round(pool: ProcessPoolExecutor, pending: list[tuple[str, Variation]], base: Base, study: Study,
                keep: bool, max_retries: int, attempts: dict[str, int],
                accept: Callable[[dict[str, Any], Variation], None]) -> bool:
    """Submit ``pending`` (emptied; the runs to resubmit are put back) and accept the
    results as they come; True if the pool broke."""
    with _spawn_path():  # the workers are spawned by submit
        futures: dict[Future[dict[str, Any]], tuple[str, Variation]] = {
            pool.submit(_pool_task, base, v, key, study.stop_time, keep): (key, v) for key, v in pending}
    pending.clear()
    remaining = set(futures)
    broken = False
    while remaining:
        # a timeout, so that a signal is taken while the runs in progress go on
        done, remaining = wait(remaining, timeout=0.2, return_when=FIRST_COMPLETED)
        interrupts.check()
        for fut in done:
            key, v = futures[fut]
            try:
                rec = fut.result()
            except BrokenProcessPool:
                broken = True
                attempts[key] = attempts.get(key, 0) + 1
                if attempts[key] > max_retries:
                    accept(_lost(v, key, f"its worker process died {attempts[key]} times"), v)
                else:
                    pending.append((key, v))
                continue
            except Exception as exc:  # an unpicklable result or similar: record, go on
                accept(_lost(v, key, f"{type(exc).__name__}: {exc}"), v)
                continue
            accept(rec, v)
    return broken


def _end_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued runs and end the workers now (their runs in progress are lost)."""
    # the executor has no public way to end a running task; its workers are in _processes
    processes = list(getattr(pool, "_processes", None) or {}.values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in processes:
        with contextlib.suppress(Exception):
            p.join(5)
