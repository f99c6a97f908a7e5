"""The longest communication step each native FMU accepts, and how long it takes: how long a
native step can keep a signal from being taken (the C loop polls the stop request after each
step; docs/cosimulation.md, "Signals").

    python benchmarks/bench_longest_step.py --fmu-dir DIR [--repeat 5]

``DIR`` holds the FMUs of ``rapm-cosim build``. The bounds: RapmPlantNative integrates a step
with ``substeps`` RK4 steps whatever its length, at most MAX_SUBSTEPS (10000); a controller
samples its law at most MAX_SAMPLES_PER_STEP (10000) times a step (its ``h`` at least
MIN_SAMPLE_PERIOD, 1e-6 s, so a step of 0.01 s); RoseTrajectoryNative evaluates once a step.
One over each bound is shown refused. Prints the best and the worst of ``--repeat`` steps (fmpy,
``fmi2DoStep`` alone).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any


def _slave(path: Path, params: dict[str, float]) -> Any:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="longest")
    by_name = {v.name: v for v in md.modelVariables}
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    for name, value in params.items():
        v = by_name[name]
        (s.setInteger if v.type == "Integer" else s.setReal)([v.valueReference], [value])
    s.enterInitializationMode()
    s.exitInitializationMode()
    return s


#: (FMU, parameters, communication step [s]): the longest step accepted, then one over the bound
CASES = [("RapmPlantNative", {"substeps": 10000}, 1.0), ("RapmPlantNative", {"substeps": 10001}, 1.0),
         ("CtcControllerNative", {"h": 1e-6}, 0.01), ("RafsmscControllerNative", {"h": 1e-6}, 0.01),
         ("RafsmscControllerNative", {"h": 1e-6}, 0.01 + 1e-6), ("RoseTrajectoryNative", {}, 1.0)]


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, required=True)
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args(argv)
    for name, params, step in CASES:
        shown = f"{name} {params} step {step:g} s"
        try:
            s = _slave(args.fmu_dir / f"{name}.fmu", params)
        except Exception as exc:
            print(f"{shown}: refused before the first step ({exc})")
            continue
        times, t = [], 0.0
        for _ in range(args.repeat):
            begin = time.perf_counter()
            try:
                s.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            except Exception as exc:
                print(f"{shown}: step refused ({exc})")
                break
            times.append(time.perf_counter() - begin)
            t += step
        if times:
            print(f"{shown}: best {min(times) * 1e3:.2f} ms, worst {max(times) * 1e3:.2f} ms of {len(times)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
