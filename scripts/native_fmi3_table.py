"""The FMI 3.0 builds of the native FMUs against their FMI 2.0 builds, through the master: max
abs difference of every column (docs/cosimulation.md, "FMI 3.0").

    python scripts/native_fmi3_table.py [--fmus DIR] [--stop-time T] [--scenario S ...]

Builds the FMI 2.0 and FMI 3.0 native FMUs into DIR (a temporary folder by default), runs
each native system (rose-ctc-native, FMI 2.0) and, in each scenario (default: every one it
runs), with both algorithms, its FMI 3.0 variant (rose-ctc-native-fmi3: all three FMUs FMI 3.0)
and the mixed systems (one component FMI 3.0, the others FMI 2.0), and prints one row per run: rows, columns and the
largest |FMI 3.0 run - FMI 2.0 run| over every column, with the column where it is reached. Exit 1 if any difference is not 0.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from rapm_cosim.app.systems import SYSTEM_TABLE, named_system, native_scenarios
from rapm_cosim.build.native import TWINS, build_all_native_fmi3, build_native
from rapm_cosim.master.cosim import run
from rapm_cosim.master.plan import RunOptions

VARIANTS = {"all FMI 3.0": ("trajectory", "controller", "plant"), "FMI 3.0 plant": ("plant",),
            "FMI 3.0 controller": ("controller",), "FMI 3.0 trajectory": ("trajectory",)}


def max_difference(a, b) -> tuple[float, str]:
    """The largest |a - b| over every column (time included) and where (NaN in both at the same
    row counts as equal, NaN in one only as inf); inf if the columns, the row counts or the
    statuses differ."""
    if list(a.columns) != list(b.columns) or len(a.time) != len(b.time) or a.status != b.status:
        return float("inf"), "(columns, rows or status differ)"
    worst, where = float(np.max(np.abs(a.time - b.time))), "time"
    for name in a.columns:
        x, y = np.asarray(a.columns[name], float), np.asarray(b.columns[name], float)
        both = np.isnan(x) & np.isnan(y)
        d = float(np.max(np.where(both, 0.0, np.abs(x - y)), initial=0.0))
        if np.isnan(d):
            d = float("inf")
        if d > worst:
            worst, where = d, name
    return worst, where


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=Path, default=None)
    parser.add_argument("--stop-time", type=float, default=None)
    parser.add_argument("--scenario", action="append", default=None)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="native_fmi3_") as tmp:
        fmus = args.fmus or Path(tmp)
        for name in TWINS:
            build_native(name, fmus)
        build_all_native_fmi3(fmus)
        failed = False
        print("| system | scenario | algorithm | FMI 3.0 | rows | columns | max abs difference (column) |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for row in SYSTEM_TABLE:
            if row.kind != "native" or row.fmi_version != 3:
                continue
            base = row.name.removesuffix("-fmi3")  # the FMI 2.0 native system it equals
            for scenario in args.scenario or native_scenarios():
                for algorithm in ("gauss-seidel", "jacobi"):
                    failed |= _compare(fmus, row.name, base, scenario, algorithm, args.stop_time)
    return 1 if failed else 0


def _compare(fmus: Path, name: str, base: str, scenario: str, algorithm: str, stop_time: float | None) -> bool:
    """Print the rows of ``name``'s variants against ``base`` (FMI 2.0); True if one differs."""
    failed = False
    options = RunOptions(stop_time=stop_time, algorithm=algorithm)
    ref = run(named_system(base, fmus, scenario), options)
    for label, comps in VARIANTS.items():
        res = run(named_system(name, fmus, scenario, comps), options)
        diff, where = max_difference(res, ref)
        failed |= diff != 0.0
        shown = "0.0 (every column)" if diff == 0.0 else f"{diff!r} ({where})"
        print(f"| {base} | {scenario} | {algorithm} | {label} | {len(res.time)} | {len(res.columns)} | {shown} |",
              flush=True)
    return failed


if __name__ == "__main__":
    sys.exit(main())
