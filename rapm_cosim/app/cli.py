"""The rapm-cosim command line.

Subcommands:

- ``simulate``: one in-process closed-loop run (no FMI).
- ``compare``: every controller in every scenario, in process; writes the metrics table.
- ``build``: build the FMUs and the shipped ``.ssd`` systems (same as ``python build_fmus.py``).
- ``run``: co-simulate a shipped system or an ``.ssd``/``.ssp`` with the fmpy master.
- ``paper``: the paper's comparison by co-simulation, with figures.
- ``export``: write a self-contained ``.ssp`` of a shipped system and scenario, or of an ``.ssd``.
- ``check-swap``: can one FMU replace another in the shipped systems (and the SSP mapping).
- ``describe``: a component's (or any FMU's) ports and parameters with units, defaults, ranges.

Every command is a thin layer over the Python API, :mod:`rapm_cosim.app.api`.
"""

from __future__ import annotations

import argparse
import errno
import logging
import math
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from rapm_cosim.app.cli_help import MAIN_DESCRIPTION, MAIN_EPILOG, HelpFormatter, subcommand
from rapm_cosim.app.progress import Progress
from rapm_cosim.common.errors import ParameterError, RapmError

if TYPE_CHECKING:
    from rapm_cosim.app.api import Run


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


class _Names:
    """An argparse type: one of ``names``; another name is refused with a "did you mean"."""

    def __init__(self, names: Iterable[str]) -> None:
        self.names = tuple(names)

    def __call__(self, text: str) -> str:
        from rapm_cosim.common.validation import did_you_mean

        if text in self.names:
            return text
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(self.names)})"
                                         f"{did_you_mean(text, self.names)}")


class _Parser(argparse.ArgumentParser):
    """argparse's parser with a "did you mean" for a misspelt option or subcommand; every
    subcommand's parser is one of these (``add_subparsers`` makes them of the parent's class)."""

    def error(self, message: str) -> NoReturn:
        from rapm_cosim.common.validation import did_you_mean

        unknown = re.fullmatch(r"unrecognized arguments: (.*)", message, re.S)
        if unknown is not None:
            options = [o for a in self._actions for o in a.option_strings if o.startswith("--")]
            hints = [f"{word}{did_you_mean(word.partition('=')[0], options)}"
                     for word in unknown.group(1).split() if word.startswith("--")]
            message += "".join(f"; {h}" for h in hints if "did you mean" in h)
        choice = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)$", message, re.S)
        if choice is not None and "did you mean" not in message:
            message += did_you_mean(choice.group(1), re.findall(r"'([^']*)'", choice.group(2)))
        super().error(message)


#: what --param says of its values
PARAM_VALUES = ("values are SI, or a number and a unit, converted to the parameter's "
                "('plant.m_payload=500 g'; 'rapm-cosim describe plant' lists the units)")


#: the progress bar of the run commands (run, simulate, paper)
_BAR = Progress()


def _end_progress() -> None:
    _BAR.close()


def _cmd_simulate(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    try:
        run = api.simulate(args.controller, args.scenario, args.out, stop_time=args.stop_time, step=args.step,
                           substeps=args.substeps, params=_parse_assignments(args.param, "param"), check=False,
                           progress=_BAR, overwrite=args.overwrite, keep_rows=False)
    finally:
        _end_progress()
    if not run.completed:
        print(f"error: {run.outcome.error}\npartial results kept in {args.out}/results.csv", file=sys.stderr)
        return 1
    print(run.summary())
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    api.compare(args.out, stop_time=args.stop_time, step=args.step, substeps=args.substeps,
                overwrite=args.overwrite, params=_parse_assignments(args.param, "param"))
    print(f"table written to {Path(args.out) / 'comparison.md'}")
    return 0


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def _cmd_build(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    written = api.build(args.out, fmi_version=args.fmi_version)
    print(f"wrote {len(written)} files into {args.out}")
    return 0


def _parse_assignments(items: Sequence[str], what: str) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise ParameterError(f"--{what}", item, "NAME=VALUE")
        out[key.strip()] = value.strip()
    return out


def _print_run(report: Run) -> int:
    """Print a run's warnings and outcome; the exit code (0 done, 1 failed)."""
    for w in report.warnings:
        _say(f"warning: {w}")
    outcome = report.outcome
    if not outcome.completed:
        kept = f"\npartial results kept in {report.out_dir}/results.csv" if outcome.facts.rows else ""
        _say(f"error: {outcome.error}{kept}")
        return 1
    if outcome.status == "terminated":
        _say(f"note: the run ended early at t = {outcome.facts.terminated_at!r} s: "
             f"{outcome.facts.termination_reason}")
    print(report.summary())
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    params: dict = {}
    if getattr(args, "parameter_set", None) is not None:
        from rapm_cosim.master.ssp import read_parameter_values

        params.update(read_parameter_values(args.parameter_set))
    params.update(_parse_assignments(args.param, "param"))
    fmus = _parse_assignments(args.fmu, "fmu")
    try:
        report = api.run(args.system, args.out, scenario=args.scenario, stop_time=args.stop_time,
                         step=args.step, algorithm=args.algorithm, params=params, fmus=fmus,
                         fmu_dir=args.fmu_dir, check=False, progress=_BAR, overwrite=args.overwrite,
                         keep_rows=False, refuse_ignored_values=args.refuse_ignored_values,
                         strict=args.strict, solver=args.solver, tolerance=args.tolerance)
    finally:
        _end_progress()
    return _print_run(report)


def _cmd_paper(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    try:
        report = api.paper(args.out, fmu_dir=args.fmu_dir, stop_time=args.stop_time, progress=_BAR,
                           overwrite=args.overwrite, params=_parse_assignments(args.param, "param"),
                           scale=args.scale)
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
    print(f"wrote {len(report.files)} files:")
    for path in report.files:
        print(f"  {path}")
    return worst


def _cmd_export(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    extra = None
    if getattr(args, "parameter_set", None) is not None:
        from rapm_cosim.master.ssp import read_parameter_values

        extra = read_parameter_values(args.parameter_set)
    path = api.export(args.system, args.out, scenario=args.scenario, fmu_dir=args.fmu_dir, parameters=extra)
    print(f"wrote {path}")
    return 0


def _cmd_check_swap(args: argparse.Namespace) -> int:
    from rapm_cosim.app.check_swap import check_swap, parse_renames, write_mapping
    from rapm_cosim.master.ssp.writer import linked_fmu_dir

    report = check_swap(args.a, args.b, component=args.component, renames=parse_renames(args.rename))
    print(report.format())
    if not report.ok:
        if args.write_mapping is not None:
            print(f"{args.write_mapping} not written: B cannot replace A", file=sys.stderr)
        return 1
    if args.write_mapping is not None:
        path = write_mapping(report, args.write_mapping, system=args.system, scenario=args.scenario,
                             fmu_dir=args.fmu_dir)
        linked = linked_fmu_dir(path)
        print(f"wrote {path} (system {args.system or report.systems[0]}, scenario {args.scenario}, "
              f"{report.component} = {args.b})"
              + (f"; FMUs from outside its folder linked into {linked}/" if path.suffix.lower() == ".ssd"
                 and f'source="{linked.name}/' in path.read_text() else ""))
    return 0


def _cmd_describe(args: argparse.Namespace) -> int:
    from rapm_cosim.app.describe import describe_text

    print(describe_text(args.target))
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


def _printing(handler: Callable[[argparse.Namespace], tuple[int, str]]) -> Callable[[argparse.Namespace], int]:
    """A study handler's text printed on stdout; its exit code returned."""

    def run(args: argparse.Namespace) -> int:
        code, text = handler(args)
        print(text)
        return code

    return run


def build_parser() -> argparse.ArgumentParser:
    from rapm_cosim import __version__
    from rapm_cosim.app.plot import SCALES
    from rapm_cosim.app.systems import system_names
    from rapm_cosim.control.registry import CONTROLLERS
    from rapm_cosim.fmu.interface import STOP_TIME
    from rapm_cosim.sim.scenarios import SCENARIOS

    #: the systems ``build`` writes, by name (``run``, ``export``, ``check-swap --system``)
    named = (f"a system 'build' writes, by name ({', '.join(system_names())}; FMUs from --fmu-dir, the FMI 2.0 "
             "ones built there if missing, the -fmi3 ones by 'build --fmi-version 3')")

    p = _Parser(prog="rapm-cosim", description=MAIN_DESCRIPTION, formatter_class=HelpFormatter,
                                epilog=MAIN_EPILOG)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("simulate", **subcommand("simulate"))
    s.add_argument("--controller", choices=list(CONTROLLERS), type=_Names(CONTROLLERS), default="rafsmsc", help="the control law")
    s.add_argument("--scenario", choices=list(SCENARIOS), type=_Names(SCENARIOS), default="nominal", help="the scenario")
    s.add_argument("--out", required=True, type=Path, help="output folder (results.csv, results.units.json, "
                   "metrics.json)")
    s.add_argument("--stop-time", type=_positive_float, default=STOP_TIME, help="[s], as 'run'")
    s.add_argument("--step", type=_positive_float, default=1e-3, help="control period h [s]")
    s.add_argument("--substeps", type=int, default=1, help="RK4 steps of the plant per control period")
    s.set_defaults(func=_cmd_simulate)

    c = sub.add_parser("compare", **subcommand("compare"))
    c.add_argument("--out", required=True, type=Path,
                   help="output folder (comparison.md, comparison.json, one folder per scenario and controller)")
    c.add_argument("--stop-time", type=_positive_float, default=STOP_TIME, help="[s] of every run, as 'run'")
    c.add_argument("--step", type=_positive_float, default=1e-3, help="control period h [s]")
    c.add_argument("--substeps", type=int, default=1, help="RK4 steps of the plant per control period")
    c.set_defaults(func=_cmd_compare)

    b = sub.add_parser("build", **subcommand("build"))
    b.add_argument("--out", type=Path, default=Path("fmus"), help="output folder")
    b.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                   help="2 (default): the FMI 2.0 FMUs and systems; 3: the FMI 3.0 builds instead, written beside "
                        "them as <model>-fmi3.fmu with the systems rose-ctc-fmi3.ssd, rose-rafsmsc-fmi3.ssd, ...")
    b.set_defaults(func=_cmd_build)

    r = sub.add_parser("run", **subcommand("run"))
    r.add_argument("system", help=f"{named}, a path to an .ssd/.ssp file, or an .fmu run alone (its "
                                  "DefaultExperiment, its inputs at their start values, every output recorded; the "
                                  "component is named after the file's stem)")
    r.add_argument("--out", required=True, type=Path, help="output folder (results.csv, results.units.json, "
                   "metrics.json)")
    r.add_argument("--scenario", choices=list(SCENARIOS), type=_Names(SCENARIOS), default=None,
                   help="bind the scenario's parameters (plant.*, controller.*); default: nominal for shipped "
                        "systems, the file's own parameters for a file")
    r.add_argument("--stop-time", type=_positive_float, default=None, help="[s]; default: the system's (6.283 s)")
    r.add_argument("--step", type=_positive_float, default=None,
                   help="communication step [s]; default: the system's (1 ms)")
    r.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel",
                   help="the master algorithm")
    r.add_argument("--solver", choices=["cvode", "euler"], default="cvode",
                   help="how the master integrates a model-exchange FMU inside each communication step: "
                        "CVode (variable step, state events located) or forward Euler (one step per "
                        "communication step)")
    r.add_argument("--tolerance", type=_positive_float, default=None,
                   help="the relative tolerance given to every FMU (fmi2SetupExperiment, "
                        "fmi3EnterInitializationMode; as fmpy) and CVode's for model-exchange FMUs; "
                        "default: each FMU's DefaultExperiment tolerance, else none (CVode: 1e-6)")
    r.add_argument("--param", action="append", default=[], metavar="COMPONENT.NAME=VALUE",
                   help=f"override a parameter (repeatable); {PARAM_VALUES}")
    r.add_argument("--fmu", action="append", default=[], metavar="COMPONENT=PATH",
                   help="replace a component's FMU by any FMI 2.0 or FMI 3.0 co-simulation FMU (repeatable); a "
                        "PATH that does not exist is looked up in --fmu-dir")
    r.add_argument("--fmu-dir", type=Path, default=Path("fmus"),
                   help="where the shipped systems' FMUs are (built there if missing, as 'build' does)")
    r.add_argument("--parameter-set", type=Path, default=None, metavar="FILE.ssv",
                   help="bind an SSP parameter set (component.variable names, e.g. from 'tune'); --param wins (default: none)")
    r.add_argument("--refuse-ignored-values", action="store_true",
                   help="refuse the run (exit 1 before the first step) when an FMU reports, after its "
                        "initialization, another value than one the run set (a binding, --param, --parameter-set); "
                        "default: a warning naming component.variable, the value set and the value read")
    r.add_argument("--strict", action="store_true",
                   help="refuse an FMU whose modelDescription fails strict validation (fmpy's) even for a problem "
                        "that does not affect the run (default: it runs, with a warning naming the problem)")
    r.set_defaults(func=_cmd_run)

    pp = sub.add_parser("paper", **subcommand("paper"))
    pp.add_argument("--out", required=True, type=Path,
                    help="output folder (comparison.md, figures, one folder per scenario and system)")
    pp.add_argument("--fmu-dir", type=Path, default=Path("fmus"),
                    help="where the FMUs are (built there if missing, as 'build' does)")
    pp.add_argument("--stop-time", type=_positive_float, default=None,
                    help="[s] of every run; default: the systems' (6.283 s)")
    pp.add_argument("--scale", choices=SCALES, type=_Names(SCALES), default="own",
                    help="the figures' error scale: own (each run's magnification k and unit, so every shape "
                         "shows) or shared (one for all runs, so the sizes compare); the captions say which")
    pp.set_defaults(func=_cmd_paper)

    e = sub.add_parser("export", **subcommand("export"))
    e.add_argument("system", help=f"{named}, or a path to an .ssd file (every FMU it names is packed)")
    e.add_argument("--scenario", choices=list(SCENARIOS), type=_Names(SCENARIOS), default="nominal",
                   help="the parameters bound on a shipped system (an .ssd keeps its own)")
    e.add_argument("--out", required=True, type=Path, help="the .ssp file to write")
    e.add_argument("--fmu-dir", type=Path, default=Path("fmus"),
                   help="where the shipped systems' FMUs are (built there if missing)")
    e.add_argument("--parameter-set", type=Path, default=None, metavar="FILE.ssv",
                   help="bind an SSP parameter set (component.variable names, e.g. from 'tune') in the archive (default: none)")
    e.set_defaults(func=_cmd_export)

    cs = sub.add_parser("check-swap", **subcommand("check-swap"))
    cs.add_argument("a", metavar="A.fmu", help="the FMU in the shipped systems")
    cs.add_argument("b", metavar="B.fmu", help="the candidate replacement")
    cs.add_argument("--component", choices=["trajectory", "controller", "plant"],
                    type=_Names(["trajectory", "controller", "plant"]), default=None,
                    help="which component A is; default: from the model names, else from the ports")
    cs.add_argument("--rename", action="append", default=[], metavar="A_PORT=B_PORT",
                    help="A's port is B's port under this name (repeatable; taken before the name heuristic)")
    cs.add_argument("--write-mapping", type=Path, default=None, metavar="FILE.ssd",
                    help="write the shipped system with B in place of A, connections renamed and unit-converted "
                         "(default: nothing written); FMUs outside the file's folder are linked into "
                         "<stem>_fmus/ beside it; a FILE.ssp packs them")
    fmi2 = [n for n in system_names() if not n.endswith("-fmi3")]
    cs.add_argument("--system", choices=fmi2, type=_Names(fmi2), default=None, metavar="SYSTEM",
                    help=f"the system --write-mapping writes ({', '.join(fmi2)}: one holding A's model); default: "
                         "the first holding A")
    cs.add_argument("--scenario", choices=list(SCENARIOS), type=_Names(SCENARIOS), default="nominal",
                    help="the parameters --write-mapping binds")
    cs.add_argument("--fmu-dir", type=Path, default=None,
                    help="the other components' FMUs for --write-mapping; default: A's folder")
    cs.set_defaults(func=_cmd_check_swap)

    d = sub.add_parser("describe", **subcommand("describe"))
    d.add_argument("target", metavar="COMPONENT|FMU",
                   help="plant, trajectory, a controller's name (ctc, rafsmsc, rafsmsc-sampled, ...) or an .fmu file")
    d.set_defaults(func=_cmd_describe)

    ft = sub.add_parser("fuzzy-table", **subcommand("fuzzy-table"))
    act = ft.add_mutually_exclusive_group(required=True)
    act.add_argument("--regenerate", action="store_true",
                     help="compute the table and write it (to --output, else the shipped data file)")
    act.add_argument("--check", action="store_true",
                     help="load the table (fingerprint check) and compare it with a fresh vectorised build")
    ft.add_argument("--grid-size", type=int, default=129, help="nodes per axis")
    ft.add_argument("--method", choices=("vectorised", "simulation"), default="vectorised",
                    help="vectorised: ~1 s; simulation: ControlSystemSimulation.compute() at every node, "
                         "~2.5 min for 129 x 129 (same values to ~1e-16)")
    ft.add_argument("--output", type=Path, default=None, help="path of the .npz; default: the shipped table")
    ft.set_defaults(func=_cmd_fuzzy_table)

    pt = sub.add_parser("port-tables", **subcommand("port-tables"))
    pt.add_argument("--write", type=Path, default=None, metavar="FILE.md",
                    help="replace the tables in this file (default: print them)")
    pt.set_defaults(func=_cmd_port_tables)
    _add_param(s, c, pp)
    _add_overwrite(s, c, r, pp)
    from rapm_cosim.app.study_cli import add_study_commands

    add_study_commands(sub, _printing)
    return p


def _subparser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The parser of the subcommand that parsed ``args`` (``study montecarlo``: the inner one)."""
    found = parser
    for name in (getattr(args, "command", None), getattr(args, "study_command", None)):
        subs = [a for a in found._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs or name not in subs[0].choices:
            break
        found = subs[0].choices[name]
    return found


def _add_param(*parsers: argparse.ArgumentParser) -> None:
    for q in parsers:
        runs = "the run" if q.prog.endswith(" simulate") else "every run"
        q.add_argument("--param", action="append", default=[], metavar="COMPONENT.NAME=VALUE",
                       help=f"override a parameter in {runs}, named as in 'run' (controller.A_x, "
                            f"plant.m_payload, trajectory.omega; repeatable); {PARAM_VALUES}")


def _add_overwrite(*parsers: argparse.ArgumentParser) -> None:
    for q in parsers:
        resumes = ("; an unfinished comparison in --out resumes without it: the runs it finished are read back"
                   if q.prog.endswith(" paper") else "")
        q.add_argument("--overwrite", action="store_true",
                       help=f"replace an earlier result in --out (else refused, exit 2){resumes}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code: 0 done, 1 run failed, 2 invalid input or
    refused, 130 interrupted (SIGINT), 143 terminated (SIGTERM). Every failure is a message."""
    from rapm_cosim.common import interrupts

    interrupts.install()
    try:
        return _main(argv)
    finally:
        interrupts.forget()  # the signal of this command is not the next one's (in one process)


def _main(argv: Sequence[str] | None) -> int:
    from rapm_cosim.common import interrupts
    from rapm_cosim.common.errors import Interrupted

    _show_logs()
    command = None
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if extra:  # the subcommand's usage, not the top-level one
            _subparser(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
        command = getattr(args, "command", None)
        _refuse_empty_paths(sys.argv[1:] if argv is None else argv)
        if isinstance(getattr(args, "out", None), Path):
            _refuse_unwritable(args.out)
        return int(args.func(args))
    except SystemExit as exc:  # argparse: 0 for --help, 2 for bad arguments
        if exc.code is None or isinstance(exc.code, int):
            return int(exc.code or 0)
        _end_progress()
        _say(str(exc.code))
        return 2
    except Interrupted as exc:
        return _interrupted(exc.signum, command)
    except KeyboardInterrupt:
        return _interrupted(2, command)
    except Exception as exc:
        _end_progress()
        if interrupts.received():  # a signal that surfaced as another error: a C extension being
            # imported (numpy) turns the KeyboardInterrupt into an ImportError
            return _interrupted(interrupts.received(), command)
        return _failure(exc)


def _interrupted(signum: int, command: str | None) -> int:
    _end_progress()
    kept = "; the rows so far are kept" if command in _ROW_COMMANDS else ""
    _say(f"interrupted ({'SIGTERM' if signum == 15 else 'SIGINT'}){kept}")
    return 128 + signum


def _failure(exc: Exception) -> int:
    """The message and exit code of a command that ended with ``exc``."""
    if isinstance(exc, RapmError):
        _say(f"error: {cli_terms(exc)}")
        return 2
    if isinstance(exc, OSError):
        if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):  # the run failed, the input was fine
            _say(f"error: the disk is full: {exc.filename or '?'} ({exc.strerror or exc})")
            return 1
        _say(f"error: {_os_error_text(exc)}")
        return 2
    if isinstance(exc, MemoryError):
        _say("error: out of memory")
        return 1
    # a bug: still no traceback, but say what it was
    _say(f"error: internal error ({type(exc).__name__}: {exc}); please report it")
    return 1


class _StderrLog(logging.Handler):
    """The package's log records on stderr, one line each (above a progress bar that shows):
    INFO as the message, WARNING and above prefixed with the level. The FMUs' own log
    messages (``rapm_cosim.master.fmu``) are left out."""

    def emit(self, record: logging.LogRecord) -> None:
        if record.name.startswith("rapm_cosim.master.fmu"):
            return
        text = record.getMessage()
        Progress.write(text if record.levelno < logging.WARNING else f"{record.levelname.lower()}: {text}")


def _show_logs() -> None:
    """Route the ``rapm_cosim`` logger's INFO records to stderr (once per process)."""
    root = logging.getLogger("rapm_cosim")
    if not any(isinstance(h, _StderrLog) for h in root.handlers):
        root.addHandler(_StderrLog(logging.INFO))
    root.setLevel(logging.INFO)


#: the API's words in a message -> the command line's (the API speaks of its keyword arguments)
_CLI_WORDS = ((re.compile(r"params=\{'([\w.]+)': ([^}]+)\}"), r"--param \1=\2"),
              (re.compile(r"\boverwrite=True\b"), "--overwrite"),
              (re.compile(r"\brenames=\{'([^']*)': '([^']*)'\}"), r"--rename \1=\2"),
              (re.compile(r"\brenames:"), "--rename:"),
              (re.compile(r"\b(component|system|scenario)=NAME\b"), r"--\1 NAME"),
              (re.compile(r"\b(component|system|scenario)='([^']*)'"), r"--\1 \2"),
              (re.compile(r"\bstep=(\S+)"), r"--step \1"),
              (re.compile(r"\bdo not pass step\b"), "leave --step out"),
              (re.compile(r"\banother output folder\b"), "another --out"))
#: ParameterError fields that are API keyword arguments -> their options
_CLI_FIELDS = {"stop_time": "--stop-time", "step": "--step", "substeps": "--substeps", "out": "--out",
               "params": "--param"}


def cli_terms(exc: BaseException) -> str:
    """The message of ``exc`` in the command line's terms: an API keyword argument named as
    its option (``overwrite=True`` -> ``--overwrite``, field ``stop_time`` -> ``--stop-time``)."""
    if isinstance(exc, ParameterError) and exc.field in _CLI_FIELDS:
        text = str(ParameterError(_CLI_FIELDS[exc.field], exc.value, exc.allowed))
    else:
        text = str(exc)
    for pattern, repl in _CLI_WORDS:
        text = pattern.sub(repl, text)
    return text


#: the commands that write rows as they go (an interrupted one keeps those written)
_ROW_COMMANDS = frozenset({"simulate", "run", "paper", "compare", "study", "tune"})


def _refuse_empty_paths(argv: Sequence[str]) -> None:
    """``--out ''`` is refused (``Path('')`` would be the current folder)."""
    from rapm_cosim.common.errors import RefusedError

    items = list(argv)
    for i, item in enumerate(items):
        if (item == "--out" and i + 1 < len(items) and not items[i + 1].strip()) or item.strip() == "--out=":
            raise RefusedError("--out '': an empty path; name a folder or file (. for the current folder)")


def _refuse_unwritable(out: Path) -> None:
    """``--out`` where nothing can be written is refused before any work, naming the folder
    that refuses and why (``--out /proc/x``: /proc takes no new folder)."""
    import os
    import tempfile

    from rapm_cosim.common.errors import RefusedError

    probe = out.absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        if probe != out.absolute():  # a file on the way: out cannot be made under it
            raise RefusedError(f"--out {out}: {probe} is a file, not a folder; choose another --out")
        probe = probe.parent  # a file the command replaces (export's .ssp)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".rapm-write-test-", dir=probe))
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise RefusedError(f"--out {out}: cannot write there: creating a folder in {probe} fails ({reason}); "
                           "choose a writable place") from None


def _os_error_text(exc: OSError) -> str:
    """``path: reason`` (both paths of a rename) of an OSError."""
    reason = exc.strerror or str(exc)
    if exc.filename is not None and exc.filename2 is not None:
        return f"{exc.filename} -> {exc.filename2}: {reason}"
    if exc.filename is not None:
        return f"{exc.filename}: {reason}"
    return reason


def entry() -> None:
    """The ``rapm-cosim`` console script: :func:`main`, then exit with its code; signals that
    arrive once the command is done are ignored, so the interpreter's clean-up (the
    temporary FMU folders) runs to the end and the exit code is the command's."""
    from rapm_cosim.common import interrupts

    code: int | None = None
    try:
        code = main()
        interrupts.ignore()
    except KeyboardInterrupt as exc:  # between the command's end and ignore(): its code stands
        interrupts.ignore()
        if code is None:
            code = 128 + int(getattr(exc, "signum", 2))
    sys.exit(code)


if __name__ == "__main__":
    entry()
