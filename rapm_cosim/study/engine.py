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
their results are bit-identical (the worker side is :mod:`~rapm_cosim.study.workers`, the
executors :mod:`~rapm_cosim.study.executor_pool` and :mod:`~rapm_cosim.study.executor_dask`,
the records :mod:`~rapm_cosim.study.run_log`):

- ``serial``: in this process.
- ``pool``: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` context;
  the batch writes the FMU bundle to a temporary folder once, each worker reads it there
  (initializer), writes it to its own folder and keeps its FMU instances between runs. The
  workers are spawned with ``sys.path`` cleared of other copies of ``rapm_cosim`` (a Python
  FMU's bundled package) and check that they import this one. A worker that cannot start
  ends the batch with :class:`~rapm_cosim.study.workers.StudyError` naming the cause; a worker that dies in a run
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

import hashlib
import json
import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.fmu.interface import LAW_INTERFACES
from rapm_cosim.sim.run_folder import RunFolder
from rapm_cosim.study.execute import Base, Bundle, FmuBase, missing_controllers, release_worker_state
from rapm_cosim.study.executor_dask import _run_dask
from rapm_cosim.study.executor_pool import _run_pool
from rapm_cosim.study.run_log import _read_log, write_table
from rapm_cosim.study.spec import Study, Variation
from rapm_cosim.study.workers import _check_workers, _setup_worker, _task

EXECUTORS = ("serial", "pool", "dask")

#: the status document of a batch's folder (``running``, then ``completed``, ``interrupted`` or
#: ``failed``), written by :class:`~rapm_cosim.sim.run_folder.RunFolder`
STATUS_FILE = "study.json"

log = logging.getLogger(__name__)

#: progress(done, failed, total): after every finished (or resumed) run
Progress = Callable[[int, int, int], None]


@dataclass(frozen=True)
class BatchResult:
    """What a batch produced.

    Attributes:
        records: one per variation, in study order (see :data:`~rapm_cosim.study.run_log.TABLE_FIXED` for the fields).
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


def run_key(base: Base, study: Study, v: Variation) -> str:
    """The resume key of a run: its variation, the stop time and the base's fingerprint."""
    blob = json.dumps({"base": base.fingerprint(), "stop_time": study.stop_time, "v": v.describe()},
                      sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------- the batch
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
                 status_file: str = STATUS_FILE, settings: Mapping[str, Any] | None = None) -> None:
    """Refuse ``out`` when it holds ``files`` of another study (``status_file`` with another
    fingerprint, or none), unless ``overwrite``: then remove them. The same study's folder
    is left as it is (to be resumed). ``settings``: this study's, compared with the ``spec``
    the status file records, so that the refusal names each setting that differs."""
    import shutil

    from rapm_cosim.common.errors import ANOTHER_OUT, OVERWRITE, Message, RefusedError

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
        raise RefusedError(Message(f"{out} holds the results of another {other}: {', '.join(present)}; {name!r} "
                                   f"(fingerprint {fingerprint}) would replace them{_differs(doc, settings)}: "
                                   "pass ", OVERWRITE, " to replace them, or choose ", ANOTHER_OUT))
    for f in present:
        path = out / f
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _differs(doc: Any, settings: Mapping[str, Any] | None) -> str:
    """`` (it was made with k = old, ...; this one has k = new, ...)`` for the settings that
    differ between the status document's ``spec`` and ``settings``; empty when either is absent."""
    spec = doc.get("spec") if isinstance(doc, dict) else None
    if not isinstance(spec, dict) or settings is None:
        return ""
    keys = [k for k in sorted(set(spec) | set(settings)) if spec.get(k, _UNSET) != settings.get(k, _UNSET)]
    if not keys:
        return ""

    def said(d: Mapping[str, Any], k: str) -> str:
        return f"{k} = {d[k]!r}" if k in d else f"no {k}"

    return (f" (it was made with {', '.join(said(spec, k) for k in keys)}; this one has "
            f"{', '.join(said(settings, k) for k in keys)})")


_UNSET = object()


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
