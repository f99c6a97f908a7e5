"""The ``dask`` executor of a batch: the runs on a scheduler's workers (``tcp://host:port``)
or on a :class:`~distributed.LocalCluster` started for the batch or kept for several
(:func:`local_dask_cluster`), quiet (:data:`QUIET_DASK_CONFIG`); the bundle is scattered to
every worker.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from rapm_cosim.common import interrupts
from rapm_cosim.study.execute import Base, Bundle
from rapm_cosim.study.run_log import _lost
from rapm_cosim.study.spec import Study, Variation
from rapm_cosim.study.workers import StudyError, _check_workers, _dask_task, _spawn_path

__all__ = ["QUIET_DASK_CONFIG", "local_dask_cluster"]


#: Dask settings of the LocalCluster the engine starts (``--workers N --dask``): distributed's
#: monitors at their default rates (the worker's statistical profiler every 10 ms, the
#: event-loop tick every 20 ms, the system and memory monitors every 0.5 and 0.1 s) compete
#: with the runs for the cores. Measured with benchmarks/bench_studies.py on the shipped Monte
#: Carlo study (150 runs, 2 workers, best of 2): 26.5 % over the process pool with the
#: defaults, 3.4 % with these settings (docs/benchmarks.md). A batch of runs of a second or
#: more needs none of them at that rate. For an external cluster (``--scheduler``) the same
#: keys can be given to ``dask scheduler`` and ``dask worker`` as environment variables
#: (docs/studies/README.md).
QUIET_DASK_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "2s",
}


@contextlib.contextmanager
def local_dask_cluster(workers: int) -> Iterator[str]:
    """A Dask LocalCluster of ``workers`` processes (with :data:`QUIET_DASK_CONFIG`) kept for
    several batches: yields its scheduler address, to pass as ``run_batch(scheduler=...)``.

    Each batch of ``executor="dask"`` without a scheduler starts and stops one of these,
    about 1.1 s on this project's 2-core machine (docs/benchmarks.md); a command that runs
    several batches (``study sweep``, ``study fair``, ``tune``) pays it once this way.
    """
    _check_workers(workers)
    import dask

    try:
        # imported before the set below: leaving the set would otherwise remove distributed's
        # defaults with the whole "distributed" section of dask.config
        from distributed import LocalCluster
    except ImportError as exc:  # pragma: no cover
        raise StudyError("the Dask executor needs the 'distributed' package") from exc
    # the nannies hand this configuration to the worker processes they start
    # the workers' temporary files (FMU bundles and extractions) and the cluster's scratch
    # space go into a folder removed after the cluster, a killed worker's too
    with dask.config.set(QUIET_DASK_CONFIG), tempfile.TemporaryDirectory(prefix="rapm_study_dask_") as tmp:
        with _spawn_path():  # the nannies spawn their workers while the cluster starts
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   env={"TMPDIR": tmp}, local_directory=tmp)
        try:
            yield str(cluster.scheduler_address)
        finally:
            cluster.close()


def _dask_client(scheduler: str) -> Any:
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover
        raise StudyError("the Dask executor needs the 'distributed' package") from exc
    try:
        return Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise StudyError(f"Dask scheduler {scheduler} is unreachable: {exc}") from exc


def _run_dask(todo: Sequence[tuple[str, Variation]], base: Base, bundle: Bundle | None, study: Study,
              workers: int, scheduler: str | None, keep: bool, reuse: bool,
              accept: Callable[[dict[str, Any], Variation], None]) -> None:
    """On ``scheduler``'s workers, or on a LocalCluster of ``workers`` started for this batch."""
    if scheduler is None:
        with local_dask_cluster(workers) as address:
            _run_dask_tasks(todo, base, bundle, study, address, keep, reuse, accept)
    else:
        _run_dask_tasks(todo, base, bundle, study, scheduler, keep, reuse, accept)


def _run_dask_tasks(todo: Sequence[tuple[str, Variation]], base: Base, bundle: Bundle | None, study: Study,
                    scheduler: str, keep: bool, reuse: bool,
                    accept: Callable[[dict[str, Any], Variation], None]) -> None:
    from distributed import wait as dask_wait

    client = _dask_client(scheduler)
    futures: dict[Any, tuple[str, Variation]] = {}
    try:
        remote = client.scatter(bundle, broadcast=True) if bundle is not None else None
        for key, v in todo:
            f = client.submit(_dask_task, base, remote, v, key, study.stop_time, keep, reuse,
                              key=f"rapm-run-{key}-{v.index}", pure=False, retries=1)
            futures[f] = (key, v)
        pending = set(futures)
        while pending:
            try:  # a timeout, so that a signal is taken while the runs go on
                done, pending = dask_wait(pending, timeout=0.2, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            interrupts.check()
            for f in sorted(done, key=lambda f: futures[f][1].index):
                key, v = futures[f]
                try:
                    rec = f.result()
                except Exception as exc:  # KilledWorker after the retries, a cancelled task...
                    rec = _lost(v, key, f"{type(exc).__name__}: {exc}")
                accept(rec, v)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(futures))  # the queued runs (a signal, an error): not run
        raise
    finally:
        client.close()
