"""Build or check the shipped control surface of the section IV fuzzy system.

    python -m rapm_cosim.app.fuzzy_table --check        # fingerprint and values
    python -m rapm_cosim.app.fuzzy_table --regenerate   # after changing rapm_cosim.control.fuzzy.rules
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rapm_cosim.control.fuzzy.builder import build_tables
from rapm_cosim.control.fuzzy.rules import DEFAULT_GRID_SIZE, UNIVERSE_POINTS, surface_fingerprint
from rapm_cosim.control.fuzzy.surface import FuzzySurface, shipped_surface_path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m rapm_cosim.app.fuzzy_table --regenerate | --check`` (see --help)."""
    parser = argparse.ArgumentParser(
        prog="python -m rapm_cosim.app.fuzzy_table",
        description="Build or check the precomputed control surface of the section IV "
                    "fuzzy system.")
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument("--regenerate", action="store_true",
                        help="compute the table and write it (default: the shipped data file)")
    action.add_argument("--check", action="store_true",
                        help="load the table (fingerprint check) and compare it with a fresh "
                             "vectorised build")
    parser.add_argument("--grid-size", type=int, default=DEFAULT_GRID_SIZE)
    parser.add_argument("--method", choices=("vectorised", "simulation"), default="vectorised",
                        help="vectorised: ~1 s; simulation: ControlSystemSimulation.compute() "
                             "at every node, ~2.5 min for 129 x 129 (same values to ~1e-16)")
    parser.add_argument("--output", type=Path, default=None, help="path of the .npz")
    args = parser.parse_args(argv)
    path = args.output or shipped_surface_path(args.grid_size)

    if args.check:
        surf = FuzzySurface.from_file(path)
        eps, k = build_tables(surf.grid_size, "vectorised")
        err = max(float(np.abs(eps - surf.eps_table).max()), float(np.abs(k - surf.k_table).max()))
        print(f"{path}: fingerprint ok, max |table - vectorised build| = {err:.3e}")
        return 0 if err <= 1e-12 else 1

    def progress(done: int, total: int) -> None:
        if done % 16 == 0 or done == total:
            print(f"  row {done}/{total}", file=sys.stderr)

    t0 = time.perf_counter()
    eps, k = build_tables(args.grid_size, args.method, progress)
    seconds = time.perf_counter() - t0
    surf = FuzzySurface(eps, k, surface_fingerprint(args.grid_size))
    path.parent.mkdir(parents=True, exist_ok=True)
    builder = ("skfuzzy.control.ControlSystemSimulation.compute" if args.method == "simulation"
               else "rapm_cosim.control.fuzzy.builder.vectorised_inference")
    surf.save(path, {"builder": builder, "build_seconds": round(seconds, 3),
                     "universe_points": UNIVERSE_POINTS})
    print(f"wrote {path} ({args.grid_size} x {args.grid_size}, {args.method}, {seconds:.1f} s, "
          f"max |eps_n| {np.abs(eps).max():.6f}, max |k_n| {np.abs(k).max():.6f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
