"""benchmarks/bench_studies.py still runs and prints every figure docs/benchmarks.md quotes
(a tiny setting: the figures themselves are measured by hand, never asserted)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_studies_prints_each_figure(fmu_dir: Path) -> None:
    from rapm_cosim.app.systems import write_shipped_ssd

    write_shipped_ssd("rose-rafsmsc", fmu_dir)
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_studies.py"), "--runs", "2",
                           "--stop-time", "0.05", "--setup-runs", "3", "--fmu-dir", str(fmu_dir)],
                          capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    for line in ("pool, 1 worker", "pool, 2 workers", "dask LocalCluster(2), started in batch",
                 "dask, cluster started before (address)", "dask LocalCluster(2), default monitors",
                 "parallel efficiency on 2 workers:", "over the 2-worker pool, dask LocalCluster(2), started in batch",
                 "one-step run (0.001 s), instances reused", "one-step run (0.001 s), fresh instances",
                 "full run (6.283 s, 6283 steps), reused", "setup share of a full run with reuse:"):
        assert line in out, line
