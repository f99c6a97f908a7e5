"""Memory of many runs in one process, half of them failing (issue 10, item 9).

    python benchmarks/bench_memory.py [--runs 1000] [--fmu-dir DIR] [--stop-time 0.02]

Runs ``rose-ctc`` through :func:`rapm_cosim.app.runs.run_system` ``--runs`` times in one
process, every other run failing inside the plant FMU (a 1e7 N pulse at t = 0.01 s drives
the end-effector out of the workspace: the run fails with exit status 1 semantics), after
``--warmup`` runs that are not counted. Prints the resident set size (VmRSS) after the
warm-up and at the end, and the growth; exits 1 if the growth exceeds ``--limit-mb``.
"""

from __future__ import annotations

import argparse
import gc
import shutil
import sys
import tempfile
import time
from pathlib import Path

FAILING = {"plant.dist_pulse_fx": "1e7", "plant.dist_pulse_duration": "1", "plant.dist_pulse_start": "0.01"}


def rss_mb() -> float:
    """The process's resident set size [MB] (Linux /proc)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def one_run(fmu_dir: Path, work: Path, k: int, stop_time: float) -> bool:
    from rapm_cosim.app.runs import run_system

    out = work / f"run{k}"
    report = run_system("rose-ctc", out, stop_time=stop_time, fmu_dir=fmu_dir,
                        params=FAILING if k % 2 else None)
    shutil.rmtree(out, ignore_errors=True)
    return report.completed


def measure(runs: int, fmu_dir: Path, stop_time: float = 0.02, warmup: int = 20) -> dict[str, float]:
    """{"start_mb", "end_mb", "growth_mb", "failed", "seconds"} of ``runs`` runs after ``warmup``."""
    with tempfile.TemporaryDirectory(prefix="rapm_bench_memory_") as tmp:
        work = Path(tmp)
        for k in range(warmup):
            one_run(fmu_dir, work, k, stop_time)
        gc.collect()
        start = rss_mb()
        t0 = time.perf_counter()
        failed = 0
        for k in range(runs):
            failed += not one_run(fmu_dir, work, k, stop_time)
        gc.collect()
        end = rss_mb()
    return {"start_mb": start, "end_mb": end, "growth_mb": end - start, "failed": failed,
            "seconds": time.perf_counter() - t0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--stop-time", type=float, default=0.02)
    ap.add_argument("--fmu-dir", type=Path, default=None, help="built FMUs (default: build into a temp dir)")
    ap.add_argument("--limit-mb", type=float, default=10.0)
    args = ap.parse_args()
    tmp = None
    fmu_dir = args.fmu_dir
    if fmu_dir is None:
        from rapm_cosim.build.fmus import build_all

        tmp = tempfile.mkdtemp(prefix="rapm_bench_fmus_")
        fmu_dir = Path(tmp)
        build_all(fmu_dir)
    try:
        m = measure(args.runs, fmu_dir, args.stop_time, args.warmup)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"{args.runs} runs ({m['failed']:.0f} failed) in {m['seconds']:.1f} s: RSS {m['start_mb']:.1f} MB "
          f"after {args.warmup} warm-up runs -> {m['end_mb']:.1f} MB, growth {m['growth_mb']:+.1f} MB "
          f"(limit {args.limit_mb} MB)")
    return 0 if m["growth_mb"] <= args.limit_mb else 1


if __name__ == "__main__":
    sys.exit(main())
