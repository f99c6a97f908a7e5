"""Wall time of the shipped loops by co-simulation (fmpy master) and by the in-process runner,
measured in the same run, and the cost of one doStep per FMU.

    python benchmarks/bench_cosim.py [--scenario uncertain] [--repeat 3]

Prints, per system: the in-process run, the co-simulation run (setup included and
the stepping loop alone), their ratio, and the real-time factor (simulated time /
wall time) at a 1 ms step; then the per-FMU cost of set inputs + doStep + get
outputs in a bare fmpy loop over the same three FMUs.
"""

from __future__ import annotations

import argparse
import platform
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times))


def per_fmu_costs(fmu_dir: Path, controller: str, steps: int) -> dict[str, float]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from rapm_cosim.systems import scenario_parameters

    names = {"trajectory": "RoseTrajectory", "controller": controller, "plant": "RapmPlant"}
    inst, vr, tmp = {}, {}, []
    for comp, model in names.items():
        path = str(fmu_dir / f"{model}.fmu")
        md = read_model_description(path)
        d = extract(path)
        tmp.append(d)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=comp)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        vr[comp] = {v.name: v.valueReference for v in md.modelVariables}
        inst[comp] = fmu
    for key, value in scenario_parameters("uncertain").items():
        comp, var = key.split(".", 1)
        if isinstance(value, bool):
            inst[comp].setBoolean([vr[comp][var]], [value])
        elif isinstance(value, int):
            inst[comp].setInteger([vr[comp][var]], [value])
        else:
            inst[comp].setReal([vr[comp][var]], [float(value)])
    for f in inst.values():
        f.enterInitializationMode()
        f.exitInitializationMode()
    ctrl_in = ["x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d"]
    traj_out = [vr["trajectory"][n] for n in ctrl_in[4:]]
    plant_out = [vr["plant"][n] for n in ctrl_in[:4]]
    ctrl_vr = [vr["controller"][n] for n in ctrl_in]
    tau_c = [vr["controller"][f"tau_a{i}"] for i in (1, 2, 3)]
    tau_p = [vr["plant"][f"tau_a{i}"] for i in (1, 2, 3)]
    cost = {k: 0.0 for k in names}
    h = 1e-3
    for k in range(steps):
        t = k * h
        ref = inst["trajectory"].getReal(traj_out)
        meas = inst["plant"].getReal(plant_out)
        t0 = time.perf_counter()
        inst["controller"].setReal(ctrl_vr, meas + ref)
        inst["controller"].doStep(t, h)
        tau = inst["controller"].getReal(tau_c)
        t1 = time.perf_counter()
        inst["plant"].setReal(tau_p, tau)
        inst["plant"].doStep(t, h)
        inst["plant"].getReal(plant_out)
        t2 = time.perf_counter()
        inst["trajectory"].doStep(t, h)
        inst["trajectory"].getReal(traj_out)
        t3 = time.perf_counter()
        cost["controller"] += t1 - t0
        cost["plant"] += t2 - t1
        cost["trajectory"] += t3 - t2
    for f in inst.values():
        f.terminate()
        f.freeInstance()
    for d in tmp:
        shutil.rmtree(d, ignore_errors=True)
    return {k: v / steps * 1e6 for k, v in cost.items()}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="uncertain")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from rapm_cosim.build import build_all
    from rapm_cosim.master import CosimWarning, RunOptions, run
    from rapm_cosim.simulation import simulate
    from rapm_cosim.systems import STOP_TIME, shipped_system

    warnings.simplefilter("ignore", CosimWarning)
    print(f"python {platform.python_version()}, {platform.machine()}; scenario {args.scenario}, "
          f"t in [0, {STOP_TIME}] s, h = 1 ms ({round(STOP_TIME / 1e-3)} steps), best of {args.repeat}\n")
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        build_all(fmu_dir)
        print(f"{'system':14s} {'in-process':>11s} {'co-sim':>9s} {'ratio':>6s} {'x real time':>12s}"
              f" {'in-proc us/step':>16s} {'co-sim us/step':>15s}")
        for system, ctrl in (("rose-ctc", "ctc"), ("rose-rafsmsc", "rafsmsc")):
            inproc, _ = best(lambda c=ctrl: simulate(c, args.scenario, stop_time=STOP_TIME), args.repeat)
            desc = shipped_system(system, fmu_dir, args.scenario)
            cosim, _ = best(lambda d=desc: run(d, RunOptions()), args.repeat)
            n = round(STOP_TIME / 1e-3)
            print(f"{system:14s} {inproc:10.3f}s {cosim:8.3f}s {cosim / inproc:6.2f} {STOP_TIME / cosim:11.1f}x"
                  f" {inproc / n * 1e6:16.1f} {cosim / n * 1e6:15.1f}")
        print("\nbare fmpy loop over the same FMUs, set inputs + doStep + get outputs, us per step:")
        for ctrl in ("CtcController", "RafsmscController"):
            c = per_fmu_costs(fmu_dir, ctrl, 3000)
            print(f"  with {ctrl:18s} " + "  ".join(f"{k} {v:6.1f}" for k, v in c.items())
                  + f"  total {sum(c.values()):6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
