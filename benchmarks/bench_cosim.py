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


class _Direct:
    """A slave class of fmu_src/ called from Python, with the method names of fmpy's FMU2Slave:
    the same work as the FMU minus pythonfmu's C++ layer and ctypes."""

    def __init__(self, slave):
        self.s = slave
        self.setReal, self.getReal = slave.set_real, slave.get_real
        self.setInteger, self.setBoolean = slave.set_integer, slave.set_boolean
        self.doStep = slave.do_step

    def setupExperiment(self, startTime):
        self.s.setup_experiment(startTime, None, None)

    def enterInitializationMode(self):
        self.s.enter_initialization_mode()

    def exitInitializationMode(self):
        self.s.exit_initialization_mode()

    def terminate(self):
        self.s.terminate()

    def freeInstance(self):
        pass


def _open_fmu(fmu_dir: Path, comp: str, model: str, tmp: list):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = str(fmu_dir / f"{model}.fmu")
    md = read_model_description(path)
    d = extract(path)
    tmp.append(d)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=comp)
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def _open_direct(fmu_dir: Path, comp: str, model: str, tmp: list):
    import importlib
    import sys

    from rapm_cosim.build.sources import SLAVES, slave_dir

    sys.path.insert(0, str(slave_dir()))
    module = importlib.import_module(SLAVES[model][:-3])
    slave = getattr(module, model)(instance_name=comp)
    return _Direct(slave), {v.name: v.value_reference for v in slave.vars.values()}


def per_fmu_costs(fmu_dir: Path, controller: str, steps: int, direct: bool = False) -> dict[str, float]:
    """us per step of set inputs + doStep + get outputs for each component, in a Gauss-Seidel
    loop through fmpy (the FMUs) or, with ``direct``, calling the slave classes from Python."""
    from rapm_cosim.app.systems import scenario_parameters

    names = {"trajectory": "RoseTrajectory", "controller": controller, "plant": "RapmPlant"}
    inst, vr, tmp = {}, {}, []
    for comp, model in names.items():
        inst[comp], vr[comp] = (_open_direct if direct else _open_fmu)(fmu_dir, comp, model, tmp)
        inst[comp].setupExperiment(startTime=0.0)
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
    cost = dict.fromkeys(names, 0.0)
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

    from rapm_cosim.app.api import simulate
    from rapm_cosim.app.systems import STOP_TIME, named_system
    from rapm_cosim.build.fmus import build_all
    from rapm_cosim.master import CosimWarning, RunOptions, run

    warnings.simplefilter("ignore", CosimWarning)
    print(f"python {platform.python_version()}, {platform.machine()}; scenario {args.scenario}, "
          f"t in [0, {STOP_TIME}] s, h = 1 ms ({round(STOP_TIME / 1e-3)} steps), best of {args.repeat}\n")
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        build_all(fmu_dir)
        print(f"{'system':14s} {'in-process':>11s} {'co-sim':>9s} {'ratio':>6s} {'x real time':>12s}"
              f" {'in-proc us/step':>16s} {'co-sim us/step':>15s}")
        for system, ctrl in (("rose-ctc", "ctc"), ("rose-rafsmsc", "rafsmsc")):
            inproc, _ = best(lambda c=ctrl: simulate(c, args.scenario, stop_time=STOP_TIME, check=False), args.repeat)
            desc = named_system(system, fmu_dir, args.scenario)
            cosim, _ = best(lambda d=desc: run(d, RunOptions()), args.repeat)
            n = round(STOP_TIME / 1e-3)
            print(f"{system:14s} {inproc:10.3f}s {cosim:8.3f}s {cosim / inproc:6.2f} {STOP_TIME / cosim:11.1f}x"
                  f" {inproc / n * 1e6:16.1f} {cosim / n * 1e6:15.1f}")
        print("\nset inputs + doStep + get outputs per component, us per step, the same loop through")
        print("fmpy and the FMUs ('fmu'), and calling the slave classes from Python ('python': no pythonfmu")
        print("C++ layer, no ctypes); the difference is what pythonfmu's export layer and fmpy add:")
        for ctrl in ("CtcController", "RafsmscController"):
            for label, direct in (("fmu", False), ("python", True)):
                c = per_fmu_costs(fmu_dir, ctrl, 3000, direct=direct)
                print(f"  {ctrl:18s} {label:7s} " + "  ".join(f"{k} {v:6.1f}" for k, v in c.items())
                      + f"  total {sum(c.values()):6.1f}")
        from rapm_cosim.control.registry import make_controller
        from rapm_cosim.model.trajectory import RoseCurve

        r = RoseCurve().evaluate(0.5)
        inp = (r.x + 1e-4, r.y - 1e-4, r.vx, r.vy, *r)
        print("\ncontroller law alone, in process (Controller.step), us per call:")
        for name in ("ctc", "rafsmsc"):
            ctrl_obj = make_controller(name)
            t, _ = best(lambda c=ctrl_obj: [c.step(0.5, *inp) for _ in range(2000)], args.repeat)
            print(f"  {name:8s} {t / 2000 * 1e6:6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
