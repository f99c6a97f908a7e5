"""The rapm-cosim command line.

Subcommands:

- ``simulate``: one in-process closed-loop run (no FMI).
- ``compare``: every controller in every scenario, in process; writes the metrics table.
- ``build``: build the FMUs (same as ``python build_fmus.py``).
- ``run``: co-simulate a shipped system or an ``.ssd``/``.ssp`` with the fmpy master.
- ``paper``: the paper's comparison by co-simulation, with figures.
- ``export``: write a self-contained ``.ssp`` of a shipped system and scenario.
- ``check-swap``: can one FMU replace another in the shipped systems (and the SSP mapping).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rapm_cosim.common.errors import ParameterError, RapmError

if TYPE_CHECKING:
    from rapm_cosim.app.runs import RunReport


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


def _progress(t: float, stop: float) -> None:
    if sys.stderr.isatty():
        print(f"\r  t = {t:7.3f} / {stop:.3f} s ({100 * t / stop:5.1f} %)", end="", file=sys.stderr, flush=True)


def _end_progress() -> None:
    if sys.stderr.isatty():
        print(file=sys.stderr)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from rapm_cosim.sim.closed_loop import SimulationError
    from rapm_cosim.sim.runner import simulate

    try:
        _, metrics = simulate(args.controller, args.scenario, args.stop_time, args.step, args.substeps,
                              args.out, progress=_progress, overwrite=args.overwrite)
    except SimulationError as exc:
        _end_progress()
        print(f"error: {exc}\npartial results kept in {args.out}/results.csv", file=sys.stderr)
        return 1
    _end_progress()
    print(f"{args.controller} / {args.scenario}: RMS tracking error {metrics['rms_e']:.4g} m, "
          f"RMS contour error {metrics['rms_contour']:.4g} m -> {args.out}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from rapm_cosim.app.compare import run_comparison

    run_comparison(args.out, stop_time=args.stop_time, h=args.step, substeps=args.substeps,
                   log=lambda m: print(m, file=sys.stderr), overwrite=args.overwrite)
    print(f"table written to {Path(args.out) / 'comparison.md'}")
    return 0


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def _cmd_build(args: argparse.Namespace) -> int:
    from rapm_cosim.app.systems import SYSTEMS, write_shipped_ssd
    from rapm_cosim.build.fmus import build_all
    from rapm_cosim.sim.scenarios import SCENARIOS

    build_all(args.out, log=print)
    for name in SYSTEMS:
        for scenario in SCENARIOS:
            print(f"wrote {write_shipped_ssd(name, args.out, scenario)}")
    return 0


def _parse_assignments(items: Sequence[str], what: str) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise ParameterError(f"--{what}", item, "NAME=VALUE")
        out[key.strip()] = value.strip()
    return out


def _print_run(report: RunReport) -> int:
    """Print a run's warnings and outcome; the exit code (0 done, 1 failed)."""
    for w in report.warnings:
        _say(f"warning: {w}")
    if not report.completed:
        _say(f"error: {report.error}\npartial results kept in {report.csv_path}")
        return 1
    m = report.metrics
    if "rms_e" in m:
        print(f"{report.system}: RMS tracking error {m['rms_e']:.4g} m, RMS contour error "
              f"{m['rms_contour']:.4g} m -> {report.out_dir}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from rapm_cosim.app.runs import run_system

    params = _parse_assignments(args.param, "param")
    fmus = _parse_assignments(args.fmu, "fmu")
    try:
        report = run_system(args.system, args.out, scenario=args.scenario, stop_time=args.stop_time,
                            step=args.step, algorithm=args.algorithm, params=params, fmus=fmus,
                            fmu_dir=args.fmu_dir, progress=_progress, log=_say,
                            overwrite=args.overwrite)
    finally:
        _end_progress()
    return _print_run(report)


def _cmd_paper(args: argparse.Namespace) -> int:
    from rapm_cosim.app.paper import run_paper

    def log(msg: str) -> None:
        _end_progress()
        print(msg, file=sys.stderr, flush=True)

    try:
        report = run_paper(args.out, fmu_dir=args.fmu_dir, stop_time=args.stop_time, progress=_progress, log=log,
                           overwrite=args.overwrite)
    finally:
        _end_progress()
    worst = 0
    for run in report.runs:
        for w in run.warnings:
            _say(f"warning ({run.system}, {run.out_dir}): {w}")
        if not run.completed:
            _say(f"error: {run.system} in {run.out_dir}: {run.error}")
            worst = 1
    print(report.markdown)
    return worst


def _cmd_export(args: argparse.Namespace) -> int:
    from rapm_cosim.app.export import export_system

    path = export_system(args.system, args.out, args.fmu_dir, args.scenario, log=_say)
    print(f"wrote {path}")
    return 0


def _cmd_check_swap(args: argparse.Namespace) -> int:
    from rapm_cosim.app.check_swap import check_swap, parse_renames, write_mapping

    report = check_swap(args.a, args.b, component=args.component, renames=parse_renames(args.rename))
    print(report.format())
    if not report.ok:
        if args.write_mapping is not None:
            print(f"{args.write_mapping} not written: B cannot replace A", file=sys.stderr)
        return 1
    if args.write_mapping is not None:
        path = write_mapping(report, args.write_mapping, system=args.system, scenario=args.scenario,
                             fmu_dir=args.fmu_dir)
        print(f"wrote {path} (system {args.system or report.systems[0]}, scenario {args.scenario}, "
              f"{report.component} = {args.b})")
    return 0


def _cmd_fuzzy_table(args: argparse.Namespace) -> int:
    from rapm_cosim.control.fuzzy.builder import check_table, regenerate_table

    if args.check:
        path, err = check_table(args.output, args.grid_size)
        print(f"{path}: fingerprint ok, max |table - vectorised build| = {err:.3e}")
        return 0 if err <= 1e-12 else 1

    def progress(done: int, total: int) -> None:
        if done % 16 == 0 or done == total:
            _say(f"  row {done}/{total}")

    path, seconds, surf = regenerate_table(args.grid_size, args.method, args.output, progress)
    print(f"wrote {path} ({args.grid_size} x {args.grid_size}, {args.method}, {seconds:.1f} s, "
          f"max |eps_n| {abs(surf.eps_table).max():.6f}, max |k_n| {abs(surf.k_table).max():.6f})")
    return 0


def _cmd_port_tables(args: argparse.Namespace) -> int:
    from rapm_cosim.fmu.port_tables import markdown_tables, replace_tables

    if args.write is None:
        print(markdown_tables())
        return 0
    args.write.write_text(replace_tables(args.write.read_text()))
    print(f"wrote the port tables into {args.write}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from rapm_cosim.control.registry import CONTROLLERS
    from rapm_cosim.sim.scenarios import SCENARIOS

    p = argparse.ArgumentParser(prog="rapm-cosim", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="one in-process closed-loop run (no FMI)")
    s.add_argument("--controller", choices=list(CONTROLLERS), default="rafsmsc")
    s.add_argument("--scenario", choices=list(SCENARIOS), default="nominal")
    s.add_argument("--out", required=True, type=Path, help="output directory (results.csv, metrics.json)")
    s.add_argument("--stop-time", type=_positive_float, default=2 * math.pi, help="[s], default 2 pi")
    s.add_argument("--step", type=_positive_float, default=1e-3, help="control period h [s], default 1e-3")
    s.add_argument("--substeps", type=int, default=1, help="RK4 steps of the plant per control period")
    s.set_defaults(func=_cmd_simulate)

    c = sub.add_parser("compare", help="every controller in every scenario (in process), metrics table")
    c.add_argument("--out", required=True, type=Path)
    c.add_argument("--stop-time", type=_positive_float, default=2 * math.pi)
    c.add_argument("--step", type=_positive_float, default=1e-3)
    c.add_argument("--substeps", type=int, default=1)
    c.set_defaults(func=_cmd_compare)

    b = sub.add_parser("build", help="build the FMUs and the shipped .ssd systems into one folder")
    b.add_argument("--out", type=Path, default=Path("fmus"), help="output folder (default ./fmus)")
    b.set_defaults(func=_cmd_build)

    r = sub.add_parser("run", help="co-simulate a shipped system or an .ssd/.ssp with the fmpy master")
    r.add_argument("system", help="rose-ctc, rose-rafsmsc, or a path to an .ssd/.ssp file")
    r.add_argument("--out", required=True, type=Path, help="output directory (results.csv, metrics.json)")
    r.add_argument("--scenario", choices=list(SCENARIOS), default=None,
                   help="bind the scenario's parameters (plant.*, controller.*); default nominal for shipped systems")
    r.add_argument("--stop-time", type=_positive_float, default=None, help="[s] (default: the system's)")
    r.add_argument("--step", type=_positive_float, default=None, help="communication step [s] (default: the system's)")
    r.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    r.add_argument("--param", action="append", default=[], metavar="COMPONENT.NAME=VALUE",
                   help="override a parameter (repeatable)")
    r.add_argument("--fmu", action="append", default=[], metavar="COMPONENT=PATH",
                   help="replace a component's FMU by any FMI 2.0 co-simulation FMU (repeatable)")
    r.add_argument("--fmu-dir", type=Path, default=Path("fmus"),
                   help="where the shipped systems' FMUs are (built there if missing; default ./fmus)")
    r.set_defaults(func=_cmd_run)

    pp = sub.add_parser("paper", help="the paper's comparison by co-simulation: results, table, figures")
    pp.add_argument("--out", required=True, type=Path)
    pp.add_argument("--fmu-dir", type=Path, default=Path("fmus"))
    pp.add_argument("--stop-time", type=_positive_float, default=None)
    pp.set_defaults(func=_cmd_paper)

    e = sub.add_parser("export", help="write a self-contained .ssp (system, scenario parameters, FMUs)")
    e.add_argument("system", help="rose-ctc or rose-rafsmsc")
    e.add_argument("--scenario", choices=list(SCENARIOS), default="nominal")
    e.add_argument("--out", required=True, type=Path, help="the .ssp file to write")
    e.add_argument("--fmu-dir", type=Path, default=Path("fmus"), help="where the FMUs are (built if missing)")
    e.set_defaults(func=_cmd_export)

    cs = sub.add_parser("check-swap", help="can B.fmu replace A.fmu in the shipped systems? "
                        "(exit 0 yes, 1 no: every blocking difference listed, 2 bad arguments)")
    cs.add_argument("a", metavar="A.fmu", help="the FMU in the shipped systems")
    cs.add_argument("b", metavar="B.fmu", help="the candidate replacement")
    cs.add_argument("--component", choices=["trajectory", "controller", "plant"], default=None,
                    help="which component A is (default: from the model names, else from the ports)")
    cs.add_argument("--rename", action="append", default=[], metavar="A_PORT=B_PORT",
                    help="A's port is B's port under this name (repeatable; taken before the name heuristic)")
    cs.add_argument("--write-mapping", type=Path, default=None, metavar="FILE.ssd",
                    help="write the shipped system with B in place of A, connections renamed and unit-converted")
    cs.add_argument("--system", choices=["rose-ctc", "rose-rafsmsc"], default=None,
                    help="the system --write-mapping writes (default: the first holding A)")
    cs.add_argument("--scenario", choices=list(SCENARIOS), default="nominal",
                    help="the parameters --write-mapping binds (default nominal)")
    cs.add_argument("--fmu-dir", type=Path, default=None,
                    help="the other components' FMUs for --write-mapping (default: A's folder)")
    cs.set_defaults(func=_cmd_check_swap)

    ft = sub.add_parser("fuzzy-table", help="(development) build or check the shipped fuzzy control surface")
    act = ft.add_mutually_exclusive_group(required=True)
    act.add_argument("--regenerate", action="store_true",
                     help="compute the table and write it (default: the shipped data file)")
    act.add_argument("--check", action="store_true",
                     help="load the table (fingerprint check) and compare it with a fresh vectorised build")
    ft.add_argument("--grid-size", type=int, default=129, help="nodes per axis (default 129)")
    ft.add_argument("--method", choices=("vectorised", "simulation"), default="vectorised",
                    help="vectorised: ~1 s; simulation: ControlSystemSimulation.compute() at every node, "
                         "~2.5 min for 129 x 129 (same values to ~1e-16)")
    ft.add_argument("--output", type=Path, default=None, help="path of the .npz (default: the shipped table)")
    ft.set_defaults(func=_cmd_fuzzy_table)

    pt = sub.add_parser("port-tables", help="(development) the README's FMU port tables, from the interfaces")
    pt.add_argument("--write", type=Path, default=None, metavar="README.md",
                    help="replace the tables in this file instead of printing them")
    pt.set_defaults(func=_cmd_port_tables)
    _add_overwrite(s, c, r, pp)
    return p


def _add_overwrite(*parsers: argparse.ArgumentParser) -> None:
    for q in parsers:
        q.add_argument("--overwrite", action="store_true",
                       help="replace an earlier result in --out (default: refuse, exit 2)")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code: 0 done, 1 run failed, 2 invalid input or
    refused, 130 interrupted (SIGINT), 143 terminated (SIGTERM). Every failure is a message."""
    from rapm_cosim.common import interrupts
    from rapm_cosim.common.errors import Interrupted

    interrupts.install()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args))
    except SystemExit as exc:  # argparse: 0 for --help, 2 for bad arguments
        if exc.code is None or isinstance(exc.code, int):
            return int(exc.code or 0)
        _end_progress()
        _say(str(exc.code))
        return 2
    except Interrupted as exc:
        _end_progress()
        _say(f"interrupted ({'SIGTERM' if exc.signum == 15 else 'SIGINT'}); the rows so far are kept")
        return 128 + exc.signum
    except KeyboardInterrupt:
        _end_progress()
        _say("interrupted (SIGINT)")
        return 130
    except RapmError as exc:
        _end_progress()
        _say(f"error: {exc}")
        return 2
    except OSError as exc:
        _end_progress()
        _say(f"error: {_os_error_text(exc)}")
        return 2
    except MemoryError:
        _end_progress()
        _say("error: out of memory")
        return 1
    except Exception as exc:  # a bug: still no traceback, but say what it was
        _end_progress()
        _say(f"error: internal error ({type(exc).__name__}: {exc}); please report it")
        return 1


def _os_error_text(exc: OSError) -> str:
    """``path: reason`` (both paths of a rename) of an OSError."""
    reason = exc.strerror or str(exc)
    if exc.filename is not None and exc.filename2 is not None:
        return f"{exc.filename} -> {exc.filename2}: {reason}"
    if exc.filename is not None:
        return f"{exc.filename}: {reason}"
    return reason


if __name__ == "__main__":
    sys.exit(main())
