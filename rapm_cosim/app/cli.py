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

Every command is a thin layer over the Python API, :mod:`rapm_cosim.app.api`. Here: the
parsers, the entry point and the log lines; the handlers of the run commands in
:mod:`~rapm_cosim.app.cli_runs`, of the file commands in :mod:`~rapm_cosim.app.cli_build`, of
``study`` and ``tune`` in :mod:`~rapm_cosim.app.study_cli`; a failure's message and exit code in
:mod:`~rapm_cosim.app.cli_errors`.
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import NoReturn

from rapm_cosim.app.cli_build import (
    _cmd_build,
    _cmd_check_swap,
    _cmd_describe,
    _cmd_export,
    _cmd_fuzzy_table,
    _cmd_port_tables,
)
from rapm_cosim.app.cli_errors import _failure, _refuse_empty_paths, _refuse_unwritable, _say, cli_terms
from rapm_cosim.app.cli_help import MAIN_DESCRIPTION, MAIN_EPILOG, HelpFormatter, subcommand
from rapm_cosim.app.cli_runs import _cmd_compare, _cmd_paper, _cmd_run, _cmd_simulate, _end_progress
from rapm_cosim.app.progress import Progress

__all__ = ["build_parser", "cli_terms", "entry", "main"]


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


#: the commands that write rows as they go (an interrupted one keeps those written)
_ROW_COMMANDS = frozenset({"simulate", "run", "paper", "compare", "study", "tune"})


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
