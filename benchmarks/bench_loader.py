"""Per-step cost of a Python FMU with and without the loader of rapm_cosim.build.python_loader, in one run.

    python benchmarks/bench_loader.py [--model RapmPlant] [--steps 2000] [--repeat 7]

Builds the FMU once (with the loader, as ``rapm-cosim build`` does), makes a copy with
pythonfmu's original binary restored (:func:`rapm_cosim.build.python_loader.restore_pythonfmu_binary`),
then, in this Python process through fmpy's ``FMU2Slave``, times set inputs + doStep + get
outputs per step for both, alternating A/B ``--repeat`` times, and prints the best and
median per-step cost of each and the ratio loader / original (the loader's cost is one
indirect call per FMI call). The outputs of both are checked to be bit-identical.
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import tempfile
import time
from pathlib import Path

INPUTS = {"RapmPlant": ("tau_a1", "tau_a2", "tau_a3"), "RoseTrajectory": (),
          "CtcController": ("x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d"),
          "RafsmscController": ("x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d")}
BASE = {"x": 0.3, "y": 0.25, "x_d": 0.3, "y_d": 0.25}


class Stepper:
    def __init__(self, fmu: Path, model: str, tmp: Path) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        self.unzip = extract(str(fmu), unzipdir=str(tmp / fmu.stem))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.ins = [vr[n] for n in INPUTS[model]]
        self.outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.names = list(INPUTS[model])
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip, modelIdentifier=model, instanceName="bench")
        self.fresh()

    def fresh(self, instantiate: bool = True) -> None:
        s = self.s
        if instantiate:
            s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        self.t = 0.0
        self.k = 0

    def run(self, steps: int) -> tuple[float, list[float]]:
        """Per-step seconds of ``steps`` steps and the last outputs."""
        s, ins, outs, h = self.s, self.ins, self.outs, 1e-3
        rows = [[BASE.get(n, 0.0) + 1e-3 * math.sin(0.1 * (self.k + k) + j) for j, n in enumerate(self.names)]
                for k in range(steps)]
        y: list[float] = []
        t0 = time.perf_counter()
        for row in rows:
            if ins:
                s.setReal(ins, row)
            s.doStep(self.t, h)
            y = s.getReal(outs)
            self.t += h
        dt = (time.perf_counter() - t0) / steps
        self.k += steps
        return dt, y

    def restart(self) -> None:
        self.s.reset()  # (fmpy's freeInstance also unloads the library)
        self.fresh(instantiate=False)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default="RapmPlant", choices=sorted(INPUTS))
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeat", type=int, default=7)
    args = p.parse_args()

    from rapm_cosim.build.fmus import build_all
    from rapm_cosim.build.python_loader import restore_pythonfmu_binary

    tmp = Path(tempfile.mkdtemp(prefix="bench-loader-"))
    try:
        with_loader = build_all(tmp / "loader", models=(args.model,))[args.model]
        original = tmp / "original" / with_loader.name
        original.parent.mkdir()
        shutil.copy2(with_loader, original)
        restore_pythonfmu_binary(original, args.model)
        a = Stepper(with_loader, args.model, tmp / "ua")
        b = Stepper(original, args.model, tmp / "ub")
        # same sequence from the same start: bit-identical outputs
        ya, yb = a.run(200)[1], b.run(200)[1]
        assert ya == yb, "outputs differ between the loader and pythonfmu's binary"
        ta, tb = [], []
        for _ in range(args.repeat):
            a.restart()
            b.restart()
            ta.append(a.run(args.steps)[0])
            tb.append(b.run(args.steps)[0])
        us = 1e6
        print(f"{args.model}: set inputs + doStep + get outputs through fmpy, {args.steps} steps x {args.repeat}, "
              "alternating")
        print(f"  with the loader   : best {min(ta) * us:8.2f} us/step, median {statistics.median(ta) * us:8.2f}")
        print(f"  pythonfmu's binary: best {min(tb) * us:8.2f} us/step, median {statistics.median(tb) * us:8.2f}")
        print(f"  ratio loader/original: best {min(ta) / min(tb):.3f}, median "
              f"{statistics.median(ta) / statistics.median(tb):.3f}")
        print("  outputs after 200 steps: bit-identical")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
