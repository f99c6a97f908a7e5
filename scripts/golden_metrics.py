"""Regenerate tests/data/golden_metrics.json, the regression guard of tests/test_golden_metrics.py.

For each controller (ctc, rafsmsc) and scenario (nominal, uncertain, disturbance,
offset, noise), one in-process run (``rapm_cosim.simulate``, 1 ms,
RK4 with 1 substep, Gauss-Seidel) over the full rose, t in [0, 2 pi] (each run
takes well under a second), and three of its metrics: RMS tracking error
``rms_e`` [m], RMS contour error ``rms_contour`` [m] and the largest actuator
torque ``max_tau`` [N m] (max over the three actuators of ``max_tau1..3``).

These values are NOT independent checks: they record what the code computed
when the file was generated, so that any change of the numbers shows up. A
deliberate change of a law, a gain or the plant must regenerate the file (and
say so in its commit):

    python scripts/golden_metrics.py            # writes tests/data/golden_metrics.json
    python scripts/golden_metrics.py --check    # compares instead, exit status 1 on a difference
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
from pathlib import Path

from rapm_cosim.app.api import simulate

CONTROLLERS = ("ctc", "rafsmsc")
SCENARIOS = ("nominal", "uncertain", "disturbance", "offset", "noise")
STOP_TIME = 2 * math.pi
STEP = 1e-3
#: relative tolerance of the comparison: far above round-off differences between
#: platforms (about 1e-12 here), far below any real change of a law or a gain
RTOL = 1e-6
OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "golden_metrics.json"


def golden_run(controller: str, scenario: str) -> dict[str, float]:
    """The three recorded metrics of one run."""
    m = simulate(controller, scenario, stop_time=STOP_TIME, step=STEP, check=False).info
    if not m["completed"]:
        raise RuntimeError(f"{controller} / {scenario} did not complete: {m.get('error')}")
    return {"rms_e": m["rms_e"], "rms_contour": m["rms_contour"],
            "max_tau": max(m[f"max_tau{i}"] for i in (1, 2, 3))}


def compute_all() -> dict[str, dict[str, dict[str, float]]]:
    return {c: {s: golden_run(c, s) for s in SCENARIOS} for c in CONTROLLERS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the file instead of writing it")
    args = parser.parse_args(argv)
    runs = compute_all()
    if args.check:
        stored = json.loads(OUT.read_text())["runs"]
        bad = [f"{c}/{s}/{k}: stored {stored[c][s][k]!r}, now {v!r}"
               for c, per in runs.items() for s, ms in per.items() for k, v in ms.items()
               if not math.isclose(v, stored[c][s][k], rel_tol=RTOL)]
        print("\n".join(bad) or "golden metrics unchanged")
        return 1 if bad else 0
    doc = {"regenerate": "python scripts/golden_metrics.py",
           "what": "regression guard, not an independent check: metrics of in-process runs as "
                   "computed when this file was generated",
           "stop_time": STOP_TIME, "step": STEP, "substeps": 1, "algorithm": "gauss-seidel", "rtol": RTOL,
           "generated_on": f"python {platform.python_version()} {platform.machine()}",
           "runs": runs}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"written {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
