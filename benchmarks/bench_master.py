"""Overhead of the co-simulation master over a bare loop of fmpy calls.

The same three trivial pythonfmu FMUs (the test fixtures ``FxSource``, ``FxGain``,
``FxIntegrator``, wired as reference -> controller <- plant, controller -> plant) run for
the same number of steps by

(a) the master (``rapm_cosim.master.run``, Gauss-Seidel), with and without streaming the
    results to a CSV; "stepping loop only" is timed between progress callbacks (setup,
    instantiation and initialization excluded, as for the bare loop), "whole run" includes
    them,
(b) a bare loop of fmpy calls in the same order: per FMU ``setReal`` (inputs, as a list),
    ``doStep``, ``getReal``/``getInteger`` (all its outputs, as lists),
(c) libcosim (libcosimpy, the same FMUs in a written ``.ssp``, fixed step, no observer),

in one process, alternating, best of ``--repeat`` runs each. Prints µs per step and the
ratio master / bare loop (goal: at most 1.10).

Run:  python benchmarks/bench_master.py [--steps 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"


def build(out: Path) -> dict[str, Path]:
    from rapm_cosim.build.pythonfmu_build import build_fmu

    return {
        "trajectory": build_fmu(
            FIXTURES / "fx_source.py", out, dependencies={"y": [], "count": []}
        ),
        "controller": build_fmu(FIXTURES / "fx_gain.py", out, dependencies={"y": ["u1", "u2"]}),
        "plant": build_fmu(
            FIXTURES / "fx_integrator.py", out, [FIXTURES / "fx_helpers"], dependencies={"x": []}
        ),
    }


def system(fmus: dict[str, Path], step: float, stop: float):
    from rapm_cosim.master import (
        Component,
        Connection,
        DefaultExperiment,
        Parameter,
        ParameterBinding,
        SystemDescription,
    )

    return SystemDescription(
        name="bench",
        components=tuple(Component(n, str(p)) for n, p in fmus.items()),
        connections=(
            Connection("trajectory", "y", "controller", "u1"),
            Connection("plant", "x", "controller", "u2"),
            Connection("controller", "y", "plant", "u"),
        ),
        parameter_bindings=(ParameterBinding((Parameter("controller.k2", "Real", -1.0),)),),
        default_experiment=DefaultExperiment(0.0, stop, step),
    )


def bench_master(sysd, n_steps: int, step: float, csv: Path | None) -> float:
    from rapm_cosim.master import RunOptions, run

    opts = RunOptions(step_size=step, stop_time=n_steps * step, report_every=1000)
    start = time.perf_counter()
    run(sysd, opts, csv_path=csv)
    return time.perf_counter() - start


def bench_bare(fmus: dict[str, Path], n_steps: int, step: float) -> float:
    """A bare fmpy loop, timed over the stepping only (instantiation excluded)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves = {}
    vrs = {}
    for name, path in fmus.items():
        md = read_model_description(str(path))
        d = extract(str(path))
        s = FMU2Slave(
            guid=md.guid,
            unzipDirectory=d,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        s.instantiate()
        slaves[name] = s
        vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
    src, ctl, plt = slaves["trajectory"], slaves["controller"], slaves["plant"]
    ctl.setReal([vrs["controller"]["k2"]], [-1.0])
    for s in slaves.values():
        s.setupExperiment(startTime=0.0, stopTime=n_steps * step)
        s.enterInitializationMode()
    for s in slaves.values():
        s.exitInitializationMode()
    src_out = [vrs["trajectory"]["y"]]
    src_int = [vrs["trajectory"]["count"]]
    ctl_in = [vrs["controller"]["u1"], vrs["controller"]["u2"]]
    ctl_out = [vrs["controller"]["y"]]
    plt_in = [vrs["plant"]["u"]]
    plt_out = [vrs["plant"]["x"]]
    r = src.getReal(src_out)[0]
    x = plt.getReal(plt_out)[0]
    start = time.perf_counter()
    for k in range(n_steps):
        t = k * step
        ctl.setReal(ctl_in, [r, x])
        ctl.doStep(t, step)
        u = ctl.getReal(ctl_out)[0]
        src.doStep(t, step)
        r = src.getReal(src_out)[0]
        src.getInteger(src_int)
        plt.setReal(plt_in, [u])
        plt.doStep(t, step)
        x = plt.getReal(plt_out)[0]
    elapsed = time.perf_counter() - start
    for s in slaves.values():
        s.terminate()
        s.freeInstance()
    return elapsed


def bench_master_loop_only(sysd, n_steps: int, step: float, csv: Path | None) -> float:
    """The master's stepping loop alone (instantiation and initialization excluded)."""
    from rapm_cosim.master import RunOptions, run

    marks: list[float] = []

    def progress(t: float, stop: float) -> None:
        marks.append(time.perf_counter())

    opts = RunOptions(step_size=step, stop_time=n_steps * step, report_every=n_steps // 10)
    run(sysd, opts, progress=progress, csv_path=csv)
    # from the first progress report (10 % of the steps done) to the last
    return (marks[-1] - marks[0]) * 10 / 9


def bench_libcosim(ssp: Path, n_steps: int, step: float) -> float:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    ex.step(1)  # initialization happens on the first step
    start = time.perf_counter()
    ex.step(n_steps - 1)
    elapsed = time.perf_counter() - start
    del ex
    return elapsed * n_steps / (n_steps - 1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    n, step = args.steps, 1e-3
    warnings.simplefilter("ignore", DeprecationWarning)
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from rapm_cosim.master import write_ssp

    log_output_level(CosimLogLevel.ERROR)

    with tempfile.TemporaryDirectory(prefix="bench_master_") as tmp:
        tmp_path = Path(tmp)
        fmus = build(tmp_path / "fmus")
        sysd = system(fmus, step, n * step)
        ssp = write_ssp(sysd, fmus, tmp_path / "bench.ssp")
        csv = tmp_path / "results.csv"
        times: dict[str, list[float]] = {
            k: []
            for k in ("bare", "master_loop", "master_loop_csv", "master_csv", "master_nocsv",
                      "libcosim")
        }
        for _ in range(args.repeat):
            times["bare"].append(bench_bare(fmus, n, step))
            times["master_loop"].append(bench_master_loop_only(sysd, n, step, None))
            times["master_loop_csv"].append(bench_master_loop_only(sysd, n, step, csv))
            times["master_csv"].append(bench_master(sysd, n, step, csv))
            times["master_nocsv"].append(bench_master(sysd, n, step, None))
            times["libcosim"].append(bench_libcosim(ssp, n, step))
    us = {k: min(v) / n * 1e6 for k, v in times.items()}
    print(f"three trivial pythonfmu FMUs, {n} steps of {step} s, best of {args.repeat}")
    print(f"python {sys.version.split()[0]}")
    print(f"  bare fmpy loop (set, doStep, get per FMU)     {us['bare']:8.2f} us/step")
    print(f"  master, stepping loop only (CSV off)          {us['master_loop']:8.2f} us/step")
    print(f"  master, stepping loop only (CSV on)           {us['master_loop_csv']:8.2f} us/step")
    print(f"  master, whole run incl. setup, CSV on         {us['master_csv']:8.2f} us/step")
    print(f"  master, whole run incl. setup, CSV off        {us['master_nocsv']:8.2f} us/step")
    print(f"  libcosim (fixed step, no observer)            {us['libcosim']:8.2f} us/step")
    print(f"  ratio master loop / bare loop                 {us['master_loop'] / us['bare']:8.3f}")
    print(f"  ratio master loop with CSV / bare loop        "
          f"{us['master_loop_csv'] / us['bare']:8.3f}")
    print(f"  ratio master run with CSV / bare loop         {us['master_csv'] / us['bare']:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
