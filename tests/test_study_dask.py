"""The FMU base: instance reuse, and identical results serially, in the pool and on Dask
(a LocalCluster of processes, and a ``dask scheduler`` / ``dask worker`` pair started here)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.study.engine import read_table, run_batch
from rapm_cosim.study.execute import bundle_from_system
from rapm_cosim.study.spec import study_from_dict

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _study():
    return study_from_dict({"controllers": ["ctc", "rafsmsc"], "samples": 2, "seed": 7, "stop_time": 0.2,
                            "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0, "hi": 1}}})


def _rows(path: Path) -> list[dict[str, str]]:
    rows = read_table(path)
    for r in rows:
        r.pop("wall_s")
    return rows


@pytest.fixture(scope="module")
def fmu_base(fmu_dir: Path):
    from rapm_cosim.app.systems import write_shipped_ssd

    return bundle_from_system(write_shipped_ssd("rose-rafsmsc", fmu_dir))


def test_reused_instance_is_bit_identical_to_a_fresh_one(fmu_dir: Path) -> None:
    from rapm_cosim.app.systems import write_shipped_ssd
    from rapm_cosim.master import RunOptions
    from rapm_cosim.master.cosim import InstanceCache, run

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
    for k, v in fresh.values.items():
        assert np.array_equal(v, reused.values[k], equal_nan=True), k


def test_serial_pool_dask_localcluster_identical(tmp_path: Path, fmu_base) -> None:
    base, bundle = fmu_base
    st = _study()
    serial = run_batch(st, base, tmp_path / "serial", bundle=bundle)
    assert serial.failed == 0
    pool = run_batch(st, base, tmp_path / "pool", bundle=bundle, executor="pool", workers=2)
    dask = run_batch(st, base, tmp_path / "dask", bundle=bundle, executor="dask", workers=2)
    assert _rows(serial.table) == _rows(pool.table) == _rows(dask.table)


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
        assert _rows(remote.table) == _rows(serial.table)
    finally:
        for p in (worker, sched):
            p.terminate()
        for p in (worker, sched):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
