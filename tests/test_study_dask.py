"""The FMU base: instance reuse, and identical results serially, in the pool and on Dask
(a LocalCluster of processes, and a ``dask scheduler`` / ``dask worker`` pair started here)."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from study_helpers import WorkerKiller, table_rows

from rapm_cosim.study.engine import run_batch
from rapm_cosim.study.execute import bundle_from_system
from rapm_cosim.study.spec import study_from_dict

ROOT = Path(__file__).resolve().parents[1]


def _study():
    return study_from_dict({"controllers": ["ctc", "rafsmsc"], "samples": 2, "seed": 7, "stop_time": 0.2,
                            "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0, "hi": 1}}})




@pytest.fixture(scope="module")
def fmu_base(fmu_dir: Path):
    from rapm_cosim.app.systems import write_shipped_ssd

    return bundle_from_system(write_shipped_ssd("rose-rafsmsc", fmu_dir))


def test_reused_instance_is_bit_identical_to_a_fresh_one(fmu_dir: Path) -> None:
    from rapm_cosim.app.systems import write_shipped_ssd
    from rapm_cosim.master import RunOptions
    from rapm_cosim.master.cosim import run
    from rapm_cosim.master.instance_cache import InstanceCache

    ssd = write_shipped_ssd("rose-rafsmsc", fmu_dir, "uncertain")
    opts = RunOptions(stop_time=0.3, parameters={"plant.m_payload": 0.7, "controller.rho": 2.0})
    fresh = run(ssd, opts)
    cache = InstanceCache()
    try:
        run(ssd, RunOptions(stop_time=0.2), keep=cache)  # another run first, with other parameters
        reused = run(ssd, opts, keep=cache)
        assert cache.resets >= 3
    finally:
        cache.close()
    for k, v in fresh.columns.items():
        assert np.array_equal(v, reused.columns[k], equal_nan=True), k


def test_serial_pool_dask_localcluster_identical(tmp_path: Path, fmu_base) -> None:
    base, bundle = fmu_base
    st = _study()
    serial = run_batch(st, base, tmp_path / "serial", bundle=bundle)
    assert serial.failed == 0
    pool = run_batch(st, base, tmp_path / "pool", bundle=bundle, executor="pool", workers=2)
    dask = run_batch(st, base, tmp_path / "dask", bundle=bundle, executor="dask", workers=2)
    assert table_rows(serial.table) == table_rows(pool.table) == table_rows(dask.table)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_dask_scheduler_and_worker_subprocesses(tmp_path: Path, fmu_base) -> None:
    base, bundle = fmu_base
    port = _free_port()
    dask = str(Path(sys.executable).with_name("dask"))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    work = tmp_path / "worker_cwd"  # the worker has no access to the FMU folder: it gets bytes
    work.mkdir()
    sched = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                              "--no-dashboard"], env=env, cwd=work, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([dask, "worker", f"tcp://127.0.0.1:{port}", "--nworkers", "1", "--nthreads", "1",
                               "--no-dashboard", "--local-directory", str(work)], env=env, cwd=work,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from distributed import Client

        deadline = time.time() + 60
        while True:
            try:
                with Client(f"tcp://127.0.0.1:{port}", timeout="5s") as c:
                    c.wait_for_workers(1, timeout=30)
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.5)
        st = _study()
        remote = run_batch(st, base, tmp_path / "remote", bundle=bundle, scheduler=f"tcp://127.0.0.1:{port}")
        serial = run_batch(st, base, tmp_path / "serial", bundle=bundle)
        assert remote.failed == 0
        assert table_rows(remote.table) == table_rows(serial.table)
    finally:
        for p in (worker, sched):
            p.terminate()
        for p in (worker, sched):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _dask_settings() -> dict:
    import dask

    from rapm_cosim.study.executor_dask import QUIET_DASK_CONFIG

    return {k: dask.config.get(k) for k in QUIET_DASK_CONFIG}


def test_the_engines_localcluster_runs_with_quiet_monitors(tmp_path: Path, monkeypatch, worker_processes) -> None:
    """The LocalCluster the engine starts hands QUIET_DASK_CONFIG to its worker processes and
    its scheduler, and the caller's Dask configuration is left as it was (the whole
    ``distributed`` section included)."""
    import dask

    from rapm_cosim.study import executor_dask
    from rapm_cosim.study.execute import InProcessBase

    seen: dict[str, object] = {}
    real = executor_dask.local_dask_cluster

    @contextlib.contextmanager
    def spying(workers: int):
        """The batch's own LocalCluster, asked for its settings before the batch uses it."""
        from distributed import Client

        with real(workers) as address:
            with Client(address, timeout="10s") as client:
                seen["workers"] = list(client.run(_dask_settings).values())
                seen["scheduler"] = client.run_on_scheduler(_dask_settings)
            yield address

    monkeypatch.setattr(executor_dask, "local_dask_cluster", spying)
    import distributed  # noqa: F401  (its defaults loaded, as in any caller that used Dask before)

    before = dask.config.get("distributed")
    st = study_from_dict({"controllers": ["ctc"], "samples": 1, "seed": 1, "stop_time": 0.05})
    res = run_batch(st, InProcessBase(), tmp_path / "d", executor="dask", workers=1)
    assert res.failed == 0
    assert seen["workers"] == [executor_dask.QUIET_DASK_CONFIG]
    assert seen["scheduler"] == executor_dask.QUIET_DASK_CONFIG
    assert dask.config.get("distributed") == before
    assert dask.config.get("distributed.worker.profile.enabled") is True


def test_a_dask_worker_killed_mid_batch_loses_no_run(tmp_path: Path, worker_processes, private_tmp: Path) -> None:
    """SIGKILL one worker process of the engine's LocalCluster after the first run is in: its
    nanny starts another, the scheduler reschedules the lost tasks, every run completes and
    the table is the serial one; no worker's temporary folder outlives the batch."""
    from rapm_cosim.study.execute import InProcessBase

    st = study_from_dict({"controllers": ["ctc", "rafsmsc"], "samples": 4, "seed": 5, "stop_time": 1.0,
                          "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0, "hi": 1}}})
    killer = WorkerKiller()
    res = run_batch(st, InProcessBase(), tmp_path / "dask", executor="dask", workers=worker_processes, progress=killer)
    assert killer.killed, "no worker was killed"
    assert res.failed == 0 and len(res.records) == 8
    ref = run_batch(st, InProcessBase(), tmp_path / "serial")
    assert table_rows(res.table) == table_rows(ref.table)
    # dask-scratch-space: the scheduler's (this process's) scratch folder, which Dask keeps
    # for every cluster of the machine; the workers' are inside the engine's folder
    assert sorted(p.name for p in private_tmp.iterdir() if p.name != "dask-scratch-space") == []
    assert [p.name for p in (private_tmp / "dask-scratch-space").iterdir() if p.is_dir()] == []


def test_a_session_keeps_one_localcluster_for_every_batch(tmp_path: Path, monkeypatch, worker_processes) -> None:
    """``Exec.session()`` (what ``rapm-cosim study sweep|fair|tune --dask`` use): the batches
    run inside share one LocalCluster, started with the engine's settings; the results are
    the serial ones."""
    import distributed

    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study import executor_dask

    started: list[object] = []
    real = distributed.LocalCluster

    class Counting(real):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            started.append(_dask_settings())
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(distributed, "LocalCluster", Counting)
    st = study_from_dict({"controllers": ["ctc"], "samples": 2, "seed": 1, "stop_time": 0.05})
    ex = Exec(workers=worker_processes, dask=True)
    with ex.session():
        assert ex.scheduler is not None and ex.executor() == "dask"
        first = ex.run(st, tmp_path / "a")
        second = ex.run(st, tmp_path / "b")
    assert ex.scheduler is None
    assert started == [executor_dask.QUIET_DASK_CONFIG]
    serial = Exec().run(st, tmp_path / "serial")
    assert table_rows(first.table) == table_rows(second.table) == table_rows(serial.table)
