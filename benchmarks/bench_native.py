"""The shipped loops by co-simulation with the Python FMUs and with the native twins swapped in
(RapmPlantNative; RapmPlantNative and RoseTrajectoryNative; all three), in one run, as a whole command and as
the loop only, and the per-step cost of each plant alone.

    python benchmarks/bench_native.py [--scenario uncertain] [--repeat 3]

Builds every FMU (``build_all``, the native twins included) into a temporary folder, then:

1. per system (rose-ctc, rose-rafsmsc): the co-simulation loop only (fmpy master in this
   process, setup and teardown included, no CSV) with the twins swapped in by
   ``RunOptions(fmus={...})``: best and median wall time, real-time factor (6.283 s simulated /
   best wall time), cost per communication step, and the largest difference of any column
   from the all-Python run;
2. each plant alone in a bare fmpy loop (fmi2SetReal of the 3 torques + fmi2DoStep +
   fmi2GetReal of the 10 outputs, ctypes buffers prepared once, as the master does),
   replaying the torques the controller applied in that system's RapmPlant run;
3. the whole command ``python -m rapm_cosim run <system> --fmu ...`` (interpreter start,
   imports, CSV and metrics written), best of ``--repeat``.

The same all-native loops stepped by a host in C: ``benchmarks/bench_c_host.py``.

Both controllers have a native twin (CtcControllerNative, RafsmscControllerNative): each
system also runs all native (the three native FMUs).
"""

from __future__ import annotations

import argparse
import ctypes
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from rapm_cosim.common.python_modules import forget_fmu_modules

OUTPUTS = ("x", "y", "vx", "vy", "q_a1", "q_a2", "q_a3", "q_b1", "q_b2", "q_b3")


def timed(fn, repeat):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), result


def bare_plant_loop(fmu_path: Path, params: dict, tau: np.ndarray, h: float, repeat: int) -> tuple[float, np.ndarray]:
    """Best per-step cost [s] of set torques + doStep + get outputs, and the outputs."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    unzip = extract(str(fmu_path))
    best, out = float("inf"), None
    try:
        for _ in range(repeat):
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName="plant")
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            for k, v in params.items():
                (fmu.setInteger if types[k] == "Integer" else fmu.setReal)([vr[k]], [v])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            set_real, do_step, get_real, comp = fmu.fmi2SetReal, fmu.fmi2DoStep, fmu.fmi2GetReal, fmu.component
            vin = (ctypes.c_uint * 3)(*[vr[f"tau_a{i}"] for i in (1, 2, 3)])
            vout = (ctypes.c_uint * len(OUTPUTS))(*[vr[o] for o in OUTPUTS])
            bin_ = (ctypes.c_double * 3)()
            bout = (ctypes.c_double * len(OUTPUTS))()
            rows = np.empty((len(tau), len(OUTPUTS)))
            taus = tau.tolist()
            t0 = time.perf_counter()
            for k, u in enumerate(taus):
                bin_[:] = u
                set_real(comp, vin, 3, bin_)
                do_step(comp, k * h, h, 1)
                get_real(comp, vout, len(OUTPUTS), bout)
                rows[k] = bout
            elapsed = time.perf_counter() - t0
            fmu.terminate()
            fmu.freeInstance()
            if elapsed < best:
                best, out = elapsed, rows
    finally:
        forget_fmu_modules(Path(unzip))
        shutil.rmtree(unzip, ignore_errors=True)
    return best / len(tau), out




def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="uncertain")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from rapm_cosim.app.systems import STOP_TIME, named_system, scenario_parameters
    from rapm_cosim.build.fmus import build_all
    from rapm_cosim.master import CosimWarning, RunOptions, run

    warnings.simplefilter("ignore", CosimWarning)
    h = 1e-3
    n = round(STOP_TIME / h)
    print(f"python {platform.python_version()}, {platform.machine()}; scenario {args.scenario}, "
          f"t in [0, {STOP_TIME}] s, h = 1 ms ({n} steps), best of {args.repeat}\n")
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        built = build_all(fmu_dir)
        plants = {"RapmPlant": built["RapmPlant"], "RapmPlantNative": built["RapmPlantNative"]}
        configs = {"python": {}, "native plant": {"plant": str(built["RapmPlantNative"])},
                   "native plant+traj": {"plant": str(built["RapmPlantNative"]),
                                         "trajectory": str(built["RoseTrajectoryNative"])}}
        #: the all-native loops: the native plant, trajectory and controller
        controllers = {"rose-ctc": "CtcControllerNative", "rose-rafsmsc": "RafsmscControllerNative"}

        def configs_of(system: str) -> dict[str, dict[str, str]]:
            all_native = {**configs["native plant+traj"], "controller": str(built[controllers[system]])}
            return {**configs, "all native": all_native}

        params = {k.split(".", 1)[1]: v for k, v in scenario_parameters(args.scenario).items()
                  if k.startswith("plant.")}
        print("1. co-simulation of the shipped loop, loop only (fmpy master, whole run incl. setup, CSV off)")
        print(f"{'system':14s} {'FMUs':18s} {'best':>8s} {'median':>8s} {'x real time':>12s} {'us/step':>9s}"
              f" {'speed-up':>9s} {'max|diff| vs python':>20s}")
        replay = {}
        for system in ("rose-ctc", "rose-rafsmsc"):
            desc = named_system(system, fmu_dir, args.scenario)
            ref, ref_best = None, None
            for label, swaps in configs_of(system).items():
                opts = RunOptions(fmus=swaps, skip_unknown_parameters=True)
                best, med, res = timed(lambda o=opts, d=desc: run(d, o), args.repeat)
                if ref is None:
                    ref, ref_best = res, best
                    replay[system] = np.column_stack([res.columns[f"controller.tau_a{i}"][:-1] for i in (1, 2, 3)])
                    gap = "(reference)"
                else:
                    d = max(float(np.nanmax(np.abs(res.columns[c] - ref.columns[c]))) for c in ref.columns)
                    gap = f"{d:.3g}"
                print(f"{system:14s} {label:18s} {best:7.3f}s {med:7.3f}s {STOP_TIME / best:11.1f}x"
                      f" {best / n * 1e6:9.1f} {ref_best / best:8.2f}x {gap:>20s}")
        print("\n2. each plant alone, bare fmpy loop: set 3 torques + doStep + get 10 outputs, us per step"
              "\n   (replaying the torques of the system's RapmPlant run)")
        print(f"{'torques of':14s} {'RapmPlant':>10s} {'RapmPlantNative':>16s} {'ratio':>7s} {'max|dx|,|dy|':>13s}")
        for system, tau in replay.items():
            cost, outs = {}, {}
            for plant, path in plants.items():
                cost[plant], outs[plant] = bare_plant_loop(path, params, tau, h, args.repeat)
            d = float(np.max(np.abs(outs["RapmPlantNative"][:, :2] - outs["RapmPlant"][:, :2])))
            print(f"{system:14s} {cost['RapmPlant'] * 1e6:10.2f} {cost['RapmPlantNative'] * 1e6:16.2f}"
                  f" {cost['RapmPlant'] / cost['RapmPlantNative']:6.1f}x {d:12.3g}m")
        print("\n3. the whole command: python -m rapm_cosim run <system> --scenario ... --fmu ... (CSV written)")
        print(f"{'system':14s} {'FMUs':18s} {'best':>8s} {'x real time':>12s}")
        for system in ("rose-ctc", "rose-rafsmsc"):
            for label, swaps in configs_of(system).items():
                cmd = [sys.executable, "-m", "rapm_cosim", "run", system, "--scenario", args.scenario,
                       "--fmu-dir", str(fmu_dir), "--out", str(Path(tmp) / "out"), "--overwrite"]
                for comp, path in swaps.items():
                    cmd += ["--fmu", f"{comp}={path}"]
                best = whole_command(cmd, args.repeat)
                print(f"{system:14s} {label:18s} {best:7.3f}s {STOP_TIME / best:11.1f}x")
    return 0


def whole_command(cmd: list[str], repeat: int) -> float:
    """Best wall time [s] of ``cmd`` (which must succeed)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        elapsed = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
        best = min(best, elapsed)
    return best


if __name__ == "__main__":
    raise SystemExit(main())
