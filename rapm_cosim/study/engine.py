"""The batch engine: one run per variation, serially, in a process pool or on Dask.

:func:`run_batch` expands a :class:`~rapm_cosim.study.spec.Study`, skips the runs already
recorded in ``out_dir/runs.jsonl`` (resume: a run is keyed by a hash of its variation, the
stop time and the base's fingerprint, i.e. the FMUs' bytes or the in-process sources),
runs the others and appends each record as it arrives, then writes ``out_dir/table.csv``
(one row per run, in study order: its parameters, outcome and metrics). The folder is held
as a run's is (:class:`~rapm_cosim.sim.run_folder.RunFolder`): locked for the batch, its
status in ``out_dir/study.json`` (``running``, then ``completed``, ``interrupted`` or
``failed``), and a SIGINT/SIGTERM stops the batch between runs, the records so far kept.

Executors, all running :func:`rapm_cosim.study.execute.execute` on the same inputs, so
their results are bit-identical:

- ``serial``: in this process.
- ``pool``: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` context;
  the batch writes the FMU bundle to a temporary folder once, each worker reads it there
  (initializer), writes it to its own folder and keeps its FMU instances between runs. The
  workers are spawned with ``sys.path`` cleared of other copies of ``rapm_cosim`` (a Python
  FMU's bundled package) and check that they import this one. A worker that cannot start
  ends the batch with :class:`StudyError` naming the cause; a worker that dies in a run
  breaks the pool: the runs that had not returned are resubmitted to a new pool (at most
  ``max_retries`` times each, then recorded as failed). A signal cancels the queued runs
  and ends the workers at once (the records so far are kept).
- ``dask``: ``distributed``: a scheduler address (``tcp://host:port``) or a
  :class:`~distributed.LocalCluster` of ``workers`` processes; the bundle is scattered to
  every worker (bytes, no shared disk). Dask reschedules the tasks of a worker that dies.

Identical variations (the same key: e.g. ``samples`` > 1 without distributions) run once
and each gets its row. Runs that fail are records with ``status = "failed"`` (component, time, message); the
batch goes on. A run's ``results.csv`` travels back as bytes and is kept only with
``keep_results`` (``out_dir/runs/<index>_<key>/results.csv``).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import logging
import math
import multiprocessing
import os
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common import interrupts
from rapm_cosim.common.errors import ParameterError, RapmError
from rapm_cosim.common.files import atomic_output
from rapm_cosim.fmu.interface import LAW_INTERFACES
from rapm_cosim.sim.run_folder import RunFolder
from rapm_cosim.study.execute import (
    SUMMARY,
    Base,
    Bundle,
    FmuBase,
    execute,
    missing_controllers,
    release_worker_state,
    set_instance_reuse,
)
from rapm_cosim.study.spec import Study, Variation

EXECUTORS = ("serial", "pool", "dask")

#: the status document of a batch's folder (``running``, then ``completed``, ``interrupted`` or
#: ``failed``), written by :class:`~rapm_cosim.sim.run_folder.RunFolder`
STATUS_FILE = "study.json"

log = logging.getLogger(__name__)

#: progress(done, failed, total): after every finished (or resumed) run
Progress = Callable[[int, int, int], None]


class StudyError(RapmError, RuntimeError):
    """A batch that cannot run (e.g. an unreachable Dask scheduler)."""


@dataclass(frozen=True)
class BatchResult:
    """What a batch produced.

    Attributes:
        records: one per variation, in study order (see :data:`TABLE_FIXED` for the fields).
        table: the CSV written.
        resumed: how many runs were taken from a previous (interrupted) batch.
        executed: how many ran in this batch.
    """

    records: list[dict[str, Any]]
    table: Path
    resumed: int
    executed: int

    @property
    def failed(self) -> int:
        return sum(1 for r in self.records if r.get("status") != "ok")


TABLE_FIXED = ("index", "key", "controller", "law", "scenario", "sample", "status")
TABLE_TAIL = ("bounded", "saturated", "error_component", "error_time", "error", "wall_s")


def run_key(base: Base, study: Study, v: Variation) -> str:
    """The resume key of a run: its variation, the stop time and the base's fingerprint."""
    blob = json.dumps({"base": base.fingerprint(), "stop_time": study.stop_time, "v": v.describe()},
                      sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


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
        sys.path[:] = [e for e in saved if e not in foreign]
    try:
        yield
    finally:
        if foreign:
            sys.path[:] = saved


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


# ---------------------------------------------------------------------- records
def _read_log(path: Path) -> dict[str, dict[str, Any]]:
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line torn by a kill
        if isinstance(rec, dict) and "key" in rec:
            done[rec["key"]] = rec
    return done


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else repr(v))
    return str(v)


def write_table(records: Sequence[dict[str, Any]], path: Path) -> Path:
    """The study table: fixed columns, the parameters (sorted), the metrics, the outcome."""
    params = sorted({k for r in records for k in r.get("params", {})})
    header = [*TABLE_FIXED, *params, *SUMMARY, *TABLE_TAIL]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in records:
            p = r.get("params", {})
            w.writerow([_fmt(r.get(c)) for c in TABLE_FIXED] + [_fmt(p.get(c)) for c in params]
                       + [_fmt(r.get(c)) for c in SUMMARY] + [_fmt(r.get(c)) for c in TABLE_TAIL])
    return path


def read_table(path: str | Path) -> list[dict[str, str]]:
    """The rows of a study table (strings)."""
    with Path(path).open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------- the batch
def _check_workers(workers: int) -> None:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("workers", workers, "an integer >= 1")


def _check_batch_arguments(base: Base, bundle: Bundle | None, executor: str, workers: int) -> None:
    if executor not in EXECUTORS:
        raise ParameterError("executor", executor, f"one of {', '.join(EXECUTORS)}")
    _check_workers(workers)
    if isinstance(base, FmuBase) and (bundle is None or bundle.digest != base.digest):
        raise ParameterError("bundle", None if bundle is None else bundle.digest, f"the bundle {base.digest}")


def run_batch(study: Study, base: Base, out_dir: str | Path, *, bundle: Bundle | None = None,
              executor: str = "serial", workers: int = 1, scheduler: str | None = None,
              keep_results: bool = False, reuse_instances: bool = True, max_retries: int = 2,
              progress: Progress | None = None, table_name: str = "table.csv",
              overwrite: bool = False) -> BatchResult:
    """Run every variation of ``study`` on ``base`` (see the module docstring).

    Parameters:
        study: the variations.
        base: :class:`~rapm_cosim.study.execute.InProcessBase` or
            :class:`~rapm_cosim.study.execute.FmuBase` (with its ``bundle``).
        out_dir: where ``runs.jsonl`` (the resume log) and the table go.
        executor: ``serial``, ``pool`` or ``dask`` (``dask`` with ``scheduler`` or ``workers``).
        workers: processes of the pool or of the Dask LocalCluster.
        scheduler: a Dask scheduler address; implies ``executor = "dask"``.
        keep_results: keep each run's ``results.csv``.
        reuse_instances: keep FMU instances between runs in each worker (fmi2Reset).
        max_retries: resubmissions of a run whose pool worker died.
        progress: ``progress(done, failed, total)``.
        overwrite: replace the results of another study in ``out_dir`` (else refused).

    The folder follows the rules of a run's: ``study.json`` records the study's fingerprint
    (:func:`study_fingerprint`: its specification and the base); a batch resumes (takes the
    finished runs from ``runs.jsonl``) only into a folder of the same fingerprint. A folder
    holding another study's results, or results without a ``study.json``, is refused unless
    ``overwrite``, which removes them first.

    Raises:
        ParameterError: a bad executor, worker count or empty study.
        RefusedError: ``out_dir`` holds another study's results and not ``overwrite``.
        StudyError: the Dask scheduler cannot be reached.
    """
    if scheduler is not None:
        executor = "dask"
    _check_batch_arguments(base, bundle, executor, workers)
    variations = study.variations()
    if not variations:
        raise ParameterError("study", study.name, "at least one variation")
    if isinstance(base, FmuBase):
        missing = missing_controllers(base, {v.controller.law for v in variations})
        if missing:
            # else the system's own controller would run under another law's name
            files = ", ".join(f"{LAW_INTERFACES[law].model_name}.fmu" for law in missing)
            raise ParameterError("study controllers", ", ".join(missing),
                                 f"laws whose controller FMU lies beside {base.system_file} ({files} missing; "
                                 "rapm-cosim build writes them) or the law of the system's own controller")
    out = Path(out_dir)
    fingerprint = study_fingerprint(study, base)
    log_path = out / "runs.jsonl"
    keyed = [(run_key(base, study, v), v) for v in variations]
    by_key: dict[str, dict[str, Any]] = {}
    todo: list[tuple[str, Variation]] = []

    def claim() -> dict[str, Any]:
        """Under the folder's lock: refuse or clear another study's results, then take this
        study's finished runs from the resume log."""
        claim_folder(out, fingerprint, study.name, overwrite, (STATUS_FILE, "runs.jsonl", table_name, "runs"))
        previous = _read_log(log_path)
        queued: set[str] = set()
        for key, v in keyed:
            if key in by_key or key in queued:
                continue  # identical to an earlier variation (e.g. samples without distributions): run once
            rec = previous.get(key)
            if rec is not None and (not keep_results or (out / "runs" / f"{v.index:05d}_{key}").exists()):
                by_key[key] = rec
            else:
                todo.append((key, v))
                queued.add(key)
        if by_key:
            log.info("%s: %d of %d runs resumed from %s", study.name, len(by_key), len(by_key) + len(todo),
                     log_path)
        return {"runs": len(by_key) + len(todo), "resumed": len(by_key)}

    info = {"study": study.name, "fingerprint": fingerprint, "executor": executor}
    with RunFolder(out, info, purpose="study", files=(), status_file=STATUS_FILE, claim=claim) as folder:
        resumed = len(by_key)
        total = len(by_key) + len(todo)
        failed = sum(1 for r in by_key.values() if r.get("status") != "ok")
        folder.partial = lambda: (None, {"done": len(by_key),
                                         "failed": sum(1 for r in by_key.values() if r.get("status") != "ok")})
        if progress is not None:
            progress(len(by_key), failed, total)
        _run_todo(todo, log_path, out, base, bundle, study, executor, workers, scheduler, keep_results,
                  reuse_instances, max_retries, by_key, total, progress, folder)
        failed = sum(1 for r in by_key.values() if r.get("status") != "ok")
        # one row per variation, in study order; identical variations share their run's record
        records = [{**by_key[k], "index": v.index, "sample": v.sample} for k, v in keyed]
        table = write_table(records, out / table_name)
        folder.finish("completed", done=len(by_key), failed=failed)
    return BatchResult(records, table, resumed, len(todo))


def study_fingerprint(study: Study, base: Base) -> str:
    """What makes two batches "the same study": the specification and the base."""
    blob = json.dumps({"study": study.fingerprint(), "base": base.fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def claim_folder(out: Path, fingerprint: str, name: str, overwrite: bool, files: Sequence[str],
                 status_file: str = STATUS_FILE) -> None:
    """Refuse ``out`` when it holds ``files`` of another study (``status_file`` with another
    fingerprint, or none), unless ``overwrite``: then remove them. The same study's folder
    is left as it is (to be resumed)."""
    import shutil

    from rapm_cosim.common.errors import RefusedError

    present = [f for f in files if os.path.lexists(out / f)]
    if not present:
        return
    try:
        doc = json.loads((out / status_file).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        doc = {}
    if isinstance(doc, dict) and doc.get("fingerprint") == fingerprint:
        return
    if not overwrite:
        other = (f"study {doc.get('study') or doc.get('report')!r} (fingerprint {doc.get('fingerprint')})"
                 if isinstance(doc, dict) and doc.get("fingerprint") else f"results without {status_file}")
        raise RefusedError(f"{out} holds the results of another {other}: {', '.join(present)}; {name!r} "
                           f"(fingerprint {fingerprint}) would replace them: pass overwrite=True to replace "
                           "them, or choose another output folder")
    for f in present:
        path = out / f
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _run_todo(todo: list[tuple[str, Variation]], log_path: Path, out: Path, base: Base, bundle: Bundle | None,
              study: Study, executor: str, workers: int, scheduler: str | None, keep_results: bool,
              reuse_instances: bool, max_retries: int, by_key: dict[str, dict[str, Any]], total: int,
              progress: Progress | None, folder: RunFolder) -> None:
    """Run ``todo`` with ``executor``, appending each record to the resume log as it arrives."""
    failed = sum(1 for r in by_key.values() if r.get("status") != "ok")
    with log_path.open("a", encoding="utf-8") as log:

        def accept(rec: dict[str, Any], v: Variation) -> None:
            nonlocal failed
            data = rec.pop("_csv", None)
            if keep_results and data is not None:
                d = out / "runs" / f"{v.index:05d}_{rec['key']}"
                d.mkdir(parents=True, exist_ok=True)
                (d / "results.csv").write_bytes(data)
            log.write(json.dumps(rec, sort_keys=True, default=repr) + "\n")
            log.flush()
            os.fsync(log.fileno())
            by_key[rec["key"]] = rec
            if rec.get("status") != "ok":
                failed += 1
            if progress is not None:
                progress(len(by_key), failed, total)
            folder.check()  # a signal stops the batch between runs; the records so far are kept

        if todo:
            if executor == "serial":
                _setup_worker(bundle, reuse_instances)
                try:
                    for key, v in todo:
                        accept(_task(base, bundle, v, key, study.stop_time, keep_results), v)
                finally:
                    release_worker_state()
            elif executor == "pool":
                _run_pool(todo, base, bundle, study, workers, keep_results, reuse_instances, max_retries, accept)
            else:
                _run_dask(todo, base, bundle, study, workers, scheduler, keep_results, reuse_instances, accept)


def _lost(v: Variation, key: str, why: str) -> dict[str, Any]:
    return {"key": key, "index": v.index, "controller": v.controller.label, "law": v.controller.law,
            "scenario": v.scenario, "sample": v.sample, "params": dict(v.params), "status": "failed",
            "error_component": "worker", "error_time": None, "error": why}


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
