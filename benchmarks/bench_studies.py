"""Batch-engine benchmarks: runs/min with 1 and 2 workers (efficiency), pool vs Dask LocalCluster,
per-run setup with and without FMU instance reuse.

    PYTHONPATH=. python benchmarks/bench_studies.py [--runs 20] [--fmu-dir fmus]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from rapm_cosim.study.engine import run_batch
from rapm_cosim.study.execute import InProcessBase, bundle_from_system
from rapm_cosim.study.spec import study_from_dict


def _study(runs: int, stop: float):
    return study_from_dict({"controllers": ["rafsmsc"], "samples": runs, "seed": 1, "stop_time": stop,
                            "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0, "hi": 1}}})


def _time(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--fmu-dir", type=Path, default=Path("fmus"))
    a = ap.parse_args()
    st = _study(a.runs, 2.0)
    with tempfile.TemporaryDirectory() as tmp:
        t1 = _time(lambda: run_batch(st, InProcessBase(), Path(tmp) / "s1", executor="pool", workers=1))
        t2 = _time(lambda: run_batch(st, InProcessBase(), Path(tmp) / "s2", executor="pool", workers=2))
        td = _time(lambda: run_batch(st, InProcessBase(), Path(tmp) / "d2", executor="dask", workers=2))
        print(f"pool 1 worker: {60 * a.runs / t1:.1f} runs/min; 2 workers: {60 * a.runs / t2:.1f} runs/min; "
              f"efficiency {t1 / (2 * t2):.2f}; dask LocalCluster 2: {60 * a.runs / td:.1f} runs/min "
              f"(overhead {100 * (td / t2 - 1):.0f} % over the pool)")
        base, bundle = bundle_from_system(a.fmu_dir / "rose-rafsmsc.ssd")
        fst = _study(a.runs, 0.05)
        on = _time(lambda: run_batch(fst, base, Path(tmp) / "on", bundle=bundle, reuse_instances=True))
        off = _time(lambda: run_batch(fst, base, Path(tmp) / "off", bundle=bundle, reuse_instances=False))
        print(f"FMU base, 0.05 s runs: {1e3 * on / a.runs:.1f} ms/run with reuse, {1e3 * off / a.runs:.1f} ms/run "
              "without")


if __name__ == "__main__":
    main()
