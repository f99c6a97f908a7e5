"""The ``rapm-cosim`` command line.

Subcommands:

- ``simulate``: one in-process closed-loop run (no FMI).
- ``compare``: every controller in every scenario, in process; writes the metrics table.
- ``build``: build the FMUs (same as ``python build_fmus.py``).
- ``run``: co-simulate a shipped system or an ``.ssd``/``.ssp`` with the fmpy master.
- ``paper``: the paper's comparison by co-simulation, with figures.
- ``export``: write a self-contained ``.ssp`` of a shipped system and scenario.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Sequence

from .errors import RapmError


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
    from .closed_loop import SimulationError
    from .simulation import simulate

    try:
        _, metrics = simulate(args.controller, args.scenario, args.stop_time, args.step, args.substeps,
                              args.out, progress=_progress)
    except SimulationError as exc:
        _end_progress()
        print(f"error: {exc}\npartial results kept in {args.out}/results.csv", file=sys.stderr)
        return 1
    _end_progress()
    print(f"{args.controller} / {args.scenario}: RMS tracking error {metrics['rms_e']:.4g} m, "
          f"RMS contour error {metrics['rms_contour']:.4g} m -> {args.out}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from .compare import run_comparison

    run_comparison(args.out, stop_time=args.stop_time, h=args.step, substeps=args.substeps,
                   log=lambda m: print(m, file=sys.stderr))
    print(f"table written to {Path(args.out) / 'comparison.md'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .controllers import CONTROLLERS
    from .scenarios import SCENARIOS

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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RapmError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
