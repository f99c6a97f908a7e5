"""The parsers of ``rapm-cosim study {montecarlo, sweep, fair, file}`` and ``rapm-cosim tune``.

Each handler returns ``(exit code, text)``; :mod:`rapm_cosim.app.cli` prints the text (only
the CLI prints). The progress bar (tqdm, on stderr) shows runs done, failed, remaining and
the ETA.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rapm_cosim.app.progress import Progress
from rapm_cosim.study import catalog
from rapm_cosim.study.tune import HELD_OUT, STOP_TIME, TRAINING, WEIGHTS

Handler = Callable[[argparse.Namespace], tuple[int, str]]


def _exec(args: argparse.Namespace, desc: str) -> tuple[Any, Progress]:
    from rapm_cosim.app.studies import Exec

    bar = Progress(desc)
    return Exec(base=args.base, fmu_dir=args.fmu_dir, workers=args.workers, scheduler=args.scheduler,
                dask=args.dask, keep_results=getattr(args, "keep_results", False), progress=bar.runs,
                overwrite=args.overwrite), bar


def _finish(report: Any, bar: Progress) -> tuple[int, str]:
    bar.close()
    files = "\n".join(f"wrote {p}" for p in [*report.tables, *report.figures])
    return (1 if report.failed else 0), f"{report.markdown}\n{files}"


def _shipped(args: argparse.Namespace, name: str, run: Callable[[Any], Any]) -> tuple[int, str]:
    """A shipped study: ``run(executor)`` in the executor's session, its bar closed whatever happens."""
    ex, bar = _exec(args, name)
    try:
        with ex.session():
            rep = run(ex)
    finally:
        bar.close()
    return _finish(rep, bar)


def _montecarlo(args: argparse.Namespace) -> tuple[int, str]:
    from rapm_cosim.study.report import run_montecarlo

    return _shipped(args, "montecarlo", lambda ex: run_montecarlo(args.out, ex, args.runs, args.seed,
                                                                   args.controllers, args.stop_time))


def _sweep(args: argparse.Namespace) -> tuple[int, str]:
    from rapm_cosim.study.report import run_sweep

    return _shipped(args, "sweep", lambda ex: run_sweep(args.out, ex, args.kind or list(catalog.SWEEPS), args.plants,
                                                         args.seed, args.controllers, args.stop_time))


def _fair(args: argparse.Namespace) -> tuple[int, str]:
    from rapm_cosim.study.report import run_fair

    return _shipped(args, "fair", lambda ex: run_fair(args.out, ex, args.runs, args.plants, args.stop_time))


def _grid(args: argparse.Namespace) -> tuple[int, str]:
    from rapm_cosim.study.report import run_grid

    return _shipped(args, "grid", lambda ex: run_grid(args.out, ex, args.plants, args.seed, args.controllers,
                                                       args.stop_time))


def _file(args: argparse.Namespace) -> tuple[int, str]:
    from rapm_cosim.study.report import run_file

    ex, bar = _exec(args, "study")
    try:
        with ex.session():
            rep = run_file(args.study, args.out, ex)
    finally:
        bar.close()
    return _finish(rep, bar)


def _tune(args: argparse.Namespace) -> tuple[int, str]:
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_tune

    bar = Progress("tune")
    ex = Exec(base=args.base, fmu_dir=args.fmu_dir, workers=args.workers, scheduler=args.scheduler,
              dask=args.dask, progress=bar.runs, overwrite=args.overwrite, batches=bar.batch)
    try:
        with ex.session():
            rep = run_tune(args.out, ex, args.controller, args.popsize, args.maxiter, args.plants, args.held_out,
                           args.stop_time, args.weights, args.condition, args.tol, args.patience, args.method,
                           args.stop)
    finally:
        bar.close()
    return _finish(rep, bar)


def _tune_check(args: argparse.Namespace) -> tuple[int, str]:
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_tune_check

    bar = Progress("tune check")
    ex = Exec(base=args.base, fmu_dir=args.fmu_dir, workers=args.workers, scheduler=args.scheduler,
              dask=args.dask, progress=bar.runs, overwrite=args.overwrite, batches=bar.batch)
    try:
        with ex.session():
            rep = run_tune_check(args.out, ex, args.controller, args.popsize, args.maxiter, args.plants,
                                 args.stop_time, args.weights, args.condition, args.tol, args.patience,
                                 args.grid_points, args.restarts, args.method, args.stop, args.reuse)
    finally:
        bar.close()
    return _finish(rep, bar)


def _common(p: argparse.ArgumentParser, out_default: str | None = None,
            stop_help: str = "[s] of every run; default: the study's (the shipped systems' 6.283 s)") -> None:
    p.add_argument("--out", type=Path, required=out_default is None,
                   default=None if out_default is None else Path(out_default),
                   help="output folder: table.csv, runs.jsonl (resume log), summary.md, figures")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1,
                       help="local processes (a spawn process pool; with --dask a Dask LocalCluster)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="run on this Dask scheduler's workers (FMUs are shipped as bytes); default: local "
                            "processes")
    p.add_argument("--dask", action="store_true", help="with --workers N: a Dask LocalCluster instead of the pool")
    p.add_argument("--base", default="inprocess",
                   help="inprocess (the closed loop, no FMI), fmu (the shipped FMUs, co-simulated), a system "
                        "'build' writes, by name (e.g. rose-ctc-native; its .ssd written into --fmu-dir), "
                        "or a path to an .ssd/.ssp")
    p.add_argument("--fmu-dir", type=Path, default=Path("fmus"), help="the shipped FMUs (built if missing)")
    p.add_argument("--stop-time", type=float, default=None, help=stop_help)
    p.add_argument("--overwrite", action="store_true",
                   help="replace another study's results in --out (else refused, exit 2; the same study resumes)")


def add_study_commands(sub: Any, wrap: Callable[[Handler], Callable[[argparse.Namespace], int]]) -> None:
    """Append ``study`` and ``tune`` to the CLI's subparsers; ``wrap`` prints a handler's text."""
    from rapm_cosim.app.cli_help import subcommand

    st = sub.add_parser("study", **subcommand("study"))
    ss = st.add_subparsers(dest="study_command", required=True)

    mc = ss.add_parser("montecarlo", **subcommand("study montecarlo"))
    _common(mc)
    mc.add_argument("--runs", type=int, default=30, help="sampled plants")
    mc.add_argument("--seed", type=int, default=catalog.MC_SEED, help="seed of the plant draws")
    mc.add_argument("--controllers", nargs="+", default=list(catalog.MC_CONTROLLERS), metavar="NAME",
                    help="the controllers compared on the same plants")
    mc.add_argument("--keep-results", action="store_true", help="keep each run's results.csv")
    mc.set_defaults(func=wrap(_montecarlo))

    sw = ss.add_parser("sweep", **subcommand("study sweep"))
    _common(sw)
    sw.add_argument("--kind", nargs="+", choices=list(catalog.SWEEPS), default=None,
                    help="the swept quantities; default: all four")
    sw.add_argument("--plants", type=int, default=catalog.SWEEP_PLANTS, help="sampled plants per swept value")
    sw.add_argument("--seed", type=int, default=catalog.MC_SEED, help="seed of the plant draws")
    sw.add_argument("--controllers", nargs="+", default=list(catalog.registered(catalog.SWEEP_CONTROLLERS)),
                    metavar="NAME", help="the controllers compared on the same plants (default: those of "
                    f"{', '.join(catalog.SWEEP_CONTROLLERS)} that are registered)")
    sw.set_defaults(func=wrap(_sweep))

    fa = ss.add_parser("fair", **subcommand("study fair"))
    _common(fa)
    fa.add_argument("--runs", type=int, default=30, help="Monte Carlo plants")
    fa.add_argument("--plants", type=int, default=catalog.SWEEP_PLANTS,
                    help="plants per value in the omega and h sweeps")
    fa.set_defaults(func=wrap(_fair))

    gr = ss.add_parser("grid", **subcommand("study grid"))
    _common(gr)
    gr.add_argument("--plants", type=int, default=catalog.SWEEP_PLANTS, help="sampled plants per grid point")
    gr.add_argument("--seed", type=int, default=catalog.MC_SEED, help="seed of the plant draws")
    gr.add_argument("--controllers", nargs="+", default=list(catalog.GRID_CONTROLLERS), metavar="NAME",
                    help=f"registry names and {catalog.MATCHED} (the matched CTC); names not registered in this "
                         "checkout are left out (said in the summary)")
    gr.set_defaults(func=wrap(_grid))

    fi = ss.add_parser("run", **subcommand("study run"))
    fi.add_argument("study", type=Path, help="the study file")
    _common(fi)
    fi.add_argument("--keep-results", action="store_true", help="keep each run's results.csv")
    fi.set_defaults(func=wrap(_file))

    tu = sub.add_parser("tune", **subcommand("tune"))
    _common(tu, stop_help=f"[s] of every training and held-out run (default: {STOP_TIME}, half the rose)")
    from rapm_cosim.study.tune import CONDITIONS, TUNABLE
    from rapm_cosim.study.tune_check import RESTARTS

    tu.add_argument("--controller", nargs="+", choices=list(TUNABLE), default=list(TUNABLE), metavar="NAME",
                    help=f"the controllers tuned, each under the same budget: some of {', '.join(TUNABLE)} (default: all)")
    tu.add_argument("--condition", nargs=2, type=float, action="append", default=None, metavar=("H", "OMEGA"),
                    help="a condition tuned and judged at: sample period H [s] and rose speed OMEGA [rad/s] "
                         "(repeatable; default: " + ", ".join(f"{c.h:g} {c.omega:g}" for c in CONDITIONS) + ")")
    from rapm_cosim.study.tune_search import METHOD, METHODS, POPSIZE, STOP_TESTS, StopRule

    tu.add_argument("--popsize", type=int, default=POPSIZE, help="candidates per generation (every controller)")
    tu.add_argument("--maxiter", type=int, default=StopRule.maxiter, help="the most generations after the initial one")
    tu.add_argument("--tol", type=float, default=StopRule.tol,
                    help="stop rule's tolerance (relative): of the population's J about their mean (spread), or of "
                         "the best J's improvement over the last --patience generations (stall)")
    tu.add_argument("--patience", type=int, default=StopRule.patience,
                    help="generations the stall test looks back")
    tu.add_argument("--method", choices=list(METHODS), default=METHOD,
                    help="the search: de (differential evolution) or cmaes (CMA-ES, the cma package, from the "
                         "registry's gains)")
    tu.add_argument("--stop", choices=list(STOP_TESTS), default=StopRule.test,
                    help="the stop rule's test: stall (the best J improved by less than --tol over --patience "
                         "generations) or spread (the population's J within --tol of their mean)")
    tu.add_argument("--plants", type=int, default=TRAINING.plants, help="training plants (x no noise / noise)")
    tu.add_argument("--held-out", type=int, default=HELD_OUT.plants, help="held-out plants of the report")
    tu.add_argument("--weights", type=float, nargs="+", default=list(WEIGHTS), metavar="W_TV",
                    help="weights of TV(tau) in the objective, one tuning per weight and condition (a Pareto front); "
                         "each gives tuned-<controller>-h<H>ms-omega<OMEGA>-w_tv<W>.ssv")
    tu.set_defaults(func=wrap(_tune), stop_time=STOP_TIME)

    tc = sub.add_parser("tune-check", **subcommand("tune-check"))
    _common(tc, stop_help=f"[s] of every training run (default: {STOP_TIME}, as tune)")
    for action in tu._actions:  # the tuner's own budget options, with its defaults
        if action.dest in ("controller", "condition", "popsize", "maxiter", "tol", "patience", "method", "stop",
                           "plants", "weights"):
            tc._add_action(action)
    tc.add_argument("--grid-points", type=int, default=None,
                    help="grid points per tuned parameter of the CTC family (default: 9 for 2 parameters, 6 for 3)")
    tc.add_argument("--restarts", type=int, default=RESTARTS, help="seeds per search of the other controllers")
    tc.add_argument("--reuse", type=Path, nargs="+", default=[], metavar="DIR",
                    help="out folders of earlier tune or tune-check runs: the training runs they hold that this "
                         "check needs are read, not run again (only runs whose resume key, the run, the horizon "
                         "and the base's fingerprint, is the one this check computes)")
    tc.set_defaults(func=wrap(_tune_check), stop_time=STOP_TIME)
