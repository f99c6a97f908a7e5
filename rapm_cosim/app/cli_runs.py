"""The run commands of the command line: ``simulate``, ``compare``, ``run`` and ``paper``
(parsers in :mod:`rapm_cosim.app.cli`): each calls the API and prints the run's summary,
warnings and outcome."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rapm_cosim.app.cli_errors import _say
from rapm_cosim.app.progress import Progress
from rapm_cosim.common.errors import ParameterError

if TYPE_CHECKING:
    from rapm_cosim.app.api import Run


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
