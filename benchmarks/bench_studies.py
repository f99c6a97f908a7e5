"""Batch-engine benchmarks (issue 11), each figure measured in this one run of the script:

1. runs per minute with 1 and 2 pool workers, and the parallel efficiency (target >= 0.9);
2. a Dask LocalCluster against the pool on the same study (target: overhead <= 10 %), once
   with the cluster started inside the batch (``--workers 2 --executor dask``) and once
   with a cluster started beforehand (what ``--scheduler`` gives), the start-up timed apart;
3. the per-run setup of an FMU run, with and without instance reuse: the wall time of a
   one-step run (setup, one communication step and the batch's bookkeeping) against a
   full-length run (target with reuse: <= 5 % of a run).

    PYTHONPATH=. python benchmarks/bench_studies.py [--study synthetic|montecarlo] [--runs 20]
        [--stop-time 6.283] [--repeat 1] [--fmu-dir fmus]

``--fmu-dir`` is a folder written by ``rapm-cosim build`` (FMUs and the shipped ``.ssd`` files).
Sections 1-2 run the in-process loop (the base the shipped studies use), section 3 the FMUs.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rapm_cosim.study.engine import run_batch
from rapm_cosim.study.execute import InProcessBase, bundle_from_system
from rapm_cosim.study.spec import Study, study_from_dict


def _study(runs: int, stop: float, seed: int = 1) -> Study:
    return study_from_dict({"controllers": ["rafsmsc"], "samples": runs, "seed": seed, "stop_time": stop,
                            "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0, "hi": 1}}})


_FAILED: dict[str, int] = {}


def _time(*args: Any, **kwargs: Any) -> float:
    """The wall time of ``run_batch(*args, **kwargs)``; its failed runs are kept in _FAILED (by
    output folder name) and must be the same count for every executor."""
    t = time.perf_counter()
    result = run_batch(*args, **kwargs)
    elapsed = time.perf_counter() - t
    _FAILED[Path(args[2]).name] = result.failed
    if len(set(_FAILED.values())) > 1:
        raise SystemExit(f"the executors disagree on the failed runs: {_FAILED}")
    return elapsed


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _dask_started_before(st: Study, base: InProcessBase, out: Path, startups: list[float]) -> float:
    """A LocalCluster started (the engine's, :func:`~rapm_cosim.study.executor_dask.local_dask_cluster`)
    before the timed batch, which runs on it through its address, as ``--scheduler`` does."""
    from rapm_cosim.study.executor_dask import local_dask_cluster

    t_start = time.perf_counter()
    with local_dask_cluster(2) as address:
        startups.append(time.perf_counter() - t_start)
        return _time(st, base, out, scheduler=address)


def _dask_default_monitors(st: Study, base: InProcessBase, out: Path) -> float:
    """The engine's LocalCluster with distributed's monitors at their default rates."""
    from rapm_cosim.study import executor_dask

    quiet = executor_dask.QUIET_DASK_CONFIG
    executor_dask.QUIET_DASK_CONFIG = {}
    try:
        return _time(st, base, out, executor="dask", workers=2)
    finally:
        executor_dask.QUIET_DASK_CONFIG = quiet


def _throughput(runs: int, stop: float, repeat: int, which: str, single: bool, tmp: Path) -> None:
    if which == "montecarlo":  # the shipped study: `runs` plants x 5 controllers
        from rapm_cosim.study.catalog import montecarlo

        st = montecarlo(runs=runs)
        what = f"the shipped Monte Carlo study ({runs} plants x 5 controllers = {len(st.variations())} runs of 2 pi s)"
    else:
        st = _study(runs, stop)
        what = f"{runs} runs of {stop:g} s (rafsmsc, sampled payload)"
    base = InProcessBase()
    startups: list[float] = []
    settings: list[tuple[str, str, Callable[[Path], float]]] = [
        ("pool1", "pool, 1 worker", lambda out: _time(st, base, out, executor="pool", workers=1)),
        ("pool2", "pool, 2 workers", lambda out: _time(st, base, out, executor="pool", workers=2)),
        ("dask", "dask LocalCluster(2), started in batch", lambda out: _time(st, base, out, executor="dask",
                                                                             workers=2)),
        ("dask_before", "dask, cluster started before (address)", lambda out: _dask_started_before(st, base, out,
                                                                                                    startups)),
        ("dask_default", "dask LocalCluster(2), default monitors", lambda out: _dask_default_monitors(st, base, out)),
    ]
    if not single:
        settings = settings[1:]
    times: dict[str, list[float]] = {key: [] for key, _, _ in settings}
    for i in range(repeat):  # interleaved, so that a slow spell of the machine hits every setting
        for key, _, fn in settings:
            times[key].append(fn(tmp / f"{key}_{i}"))
    best = {k: min(v) for k, v in times.items()}
    n = len(st.variations())
    print(f"in-process base, {what}; wall time of each batch, best of {repeat} (then each repeat):")
    for key, label, _ in settings:
        print(f"  {label:40s} {best[key]:7.2f} s  {60 * n / best[key]:6.1f} runs/min   "
              + " ".join(f"{x:.2f}" for x in times[key]))
    print(f"  (cluster start-up before the batch: {min(startups):.2f} s, not counted in its row; "
          f"failed runs in every batch: {next(iter(_FAILED.values()))})")
    if single:
        eff = best["pool1"] / (2 * best["pool2"])
        print(f"  parallel efficiency on 2 workers: {eff:.3f} (target >= 0.9: {_verdict(eff >= 0.9)})")
    for key, label, _ in settings:
        if key.startswith("dask"):
            over = best[key] / best["pool2"] - 1
            verdict = f" (target <= 10 %: {_verdict(over <= 0.10)})" if key == "dask" else ""
            print(f"  over the 2-worker pool, {label}: {100 * over:+.1f} %{verdict}")


def _setup(fmu_dir: Path, runs: int, tmp: Path) -> None:
    base, bundle = bundle_from_system(fmu_dir / "rose-rafsmsc.ssd")
    one = _study(runs, 0.001, seed=2)
    full = _study(max(3, runs // 3), 6.283, seed=3)
    per: dict[str, float] = {}
    for reuse in (True, False):
        label = "reuse" if reuse else "fresh"
        # one batch per setting, serial, in this process: the first run loads the FMUs
        # (kept with reuse), the median of the others is the per-run figure
        t0 = time.perf_counter()
        res = run_batch(one, base, tmp / f"one_{label}", bundle=bundle, reuse_instances=reuse)
        assert res.failed == 0, res.records
        batch = time.perf_counter() - t0
        # the batch's wall time less its first run, per run: the runs' own setup and the
        # engine's bookkeeping (records, the fsync'ed resume log, the table)
        per[label] = (batch - float(res.records[0]["wall_s"])) / (len(res.records) - 1)
        per[label + "_run"] = statistics.median(float(r["wall_s"]) for r in res.records[1:])
    res = run_batch(full, base, tmp / "full", bundle=bundle, reuse_instances=True)
    t_full = statistics.median(float(r["wall_s"]) for r in res.records[1:])
    share = per["reuse"] / t_full
    print("FMU base (rose-rafsmsc.ssd), serial batches in this process; per run, the first run of each batch "
          "(which loads the FMUs) left out:")
    print("                                              batch/run   run alone (median)")
    for label, what in (("reuse", "instances reused"), ("fresh", "fresh instances ")):
        print(f"  one-step run (0.001 s), {what}   {1e3 * per[label]:8.1f} ms  {1e3 * per[label + '_run']:8.1f} ms"
              f"  ({runs - 1} runs)")
    print(f"  full run (6.283 s, 6283 steps), reused              {1e3 * t_full:8.1f} ms  ({len(res.records) - 1} runs)")
    print(f"  setup share of a full run with reuse: {100 * share:.1f} % (target <= 5 %: {_verdict(share <= 0.05)}); "
          f"without reuse: {100 * per['fresh'] / t_full:.1f} %")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--study", choices=("synthetic", "montecarlo"), default="synthetic",
                    help="synthetic: --runs RAFSMSC runs of --stop-time; montecarlo: the shipped study, --runs plants")
    ap.add_argument("--runs", type=int, default=20, help="runs of the pool/Dask study (default 20)")
    ap.add_argument("--stop-time", type=float, default=6.283, help="length of those runs, s (default 6.283)")
    ap.add_argument("--repeat", type=int, default=1, help="batches per setting, interleaved; best kept (default 1)")
    ap.add_argument("--setup-runs", type=int, default=12, help="one-step FMU runs per setting (default 12)")
    ap.add_argument("--fmu-dir", type=Path, default=Path("fmus"))
    ap.add_argument("--no-single", action="store_true", help="leave out the 1-worker pool (no efficiency)")
    ap.add_argument("--skip-setup", action="store_true", help="leave out the FMU setup section")
    ap.add_argument("--skip-throughput", action="store_true", help="only the FMU setup section")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if not a.skip_throughput:
            _throughput(a.runs, a.stop_time, a.repeat, a.study, not a.no_single, Path(tmp))
        if not a.skip_setup:
            _setup(a.fmu_dir, a.setup_runs, Path(tmp))


if __name__ == "__main__":
    main()
