"""The per-step cost of a system's FMUs stepped by our master against the same FMUs stepped by
a host written in C (``benchmarks/c_loop_host.c``: the master's Gauss-Seidel loop with no
Python in the process), in one run, and the whole ``rapm-cosim run`` command beside them.

    python benchmarks/bench_c_host.py [--fmu-dir DIR] [--system rose-ctc-native.ssd ...] [--repeat 5]

Without ``--fmu-dir`` every FMU is built into a temporary folder first (``rapm-cosim build``).
For each system (default: every ``*-native.ssd`` of the folder, the all-native loops), from
the master's own plan of it (so both hosts step the same FMUs, in the same order, with the
same parameters and connections; Real connections only, anything else is refused):

- C host: the loop of K steps timed inside the C program (best of ``--repeat`` runs);
- master, loop only: ``rapm_cosim.master.run`` in this process without a CSV, the time of a
  run of K steps minus that of a run of K/10 steps, per step (setup and teardown cancel), with
  the master's C loop (``rapm_cosim.master.c_loop``, its default for these systems) and with
  its Python loop (``RAPM_COSIM_LOOP=python``);
- the whole command ``python -m rapm_cosim run SYSTEM --out TMP`` (interpreter start, imports,
  CSV and metrics written), best of ``--repeat``, as a real-time factor;
- the largest difference between the two hosts' values at the stop time (0: the same
  arithmetic in the same order).
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def compile_host(folder: Path) -> Path:
    from rapm_cosim.build.native import fmi_headers

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("bench_c_host: no C compiler (cc or gcc) on PATH")
    exe = folder / "c_loop_host"
    subprocess.run([cc, "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}",
                    str(HERE / "c_loop_host.c"), "-o", str(exe), "-ldl"], check=True)
    return exe


def write_spec(plan, folder: Path, repeat: int) -> Path:
    """The C host's spec of ``plan`` (its components extracted into ``folder``)."""
    from fmpy import extract

    kinds = {"Real": "r", "Integer": "i", "Enumeration": "i", "Boolean": "b"}
    by_name = {c.name: c for c in plan.components}
    lines = [f"values {len(plan.slots)} steps {plan.n_steps} step {plan.step_size!r} start {plan.start_time!r} "
             f"stop {plan.stop_time!r} repeat {repeat} components {len(plan.order)}"]
    for name in plan.order:
        cp = by_name[name]
        if cp.init_links or any(ln.type != "Real" for ln in cp.inputs) or any(s.type != "Real" for s in cp.slots):
            raise SystemExit(f"bench_c_host: component {name}: only Real connections and outputs are supported")
        md = cp.model_description
        unzip = Path(extract(str(cp.fmu), str(folder / name)))
        binary = unzip / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
        params = []
        for vr, vtype, value in cp.parameters:
            if vtype not in kinds:
                raise SystemExit(f"bench_c_host: component {name}: a {vtype} parameter is not supported")
            params.append(f"{vr} {kinds[vtype]} {float(value)!r}")
        lines.append(f"component {binary} {(unzip / 'resources').as_uri()}/ {md.guid} {name}")
        lines.append(f"params {len(params)} " + " ".join(params))
        lines.append(f"inputs {len(cp.inputs)} " + " ".join(
            f"{ln.value_reference} {ln.source} {ln.factor!r} {ln.offset!r}" for ln in cp.inputs))
        lines.append(f"outputs {len(cp.slots)} " + " ".join(f"{s.value_reference} {s.index}" for s in cp.slots))
    spec = folder / "spec.txt"
    spec.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return spec


def master_per_step(system: Path, repeat: int, loop: str = "c") -> tuple[float, float, object]:
    """(us per step of the master's loop, the best full run's wall time, its Results);
    ``loop``: the master's C loop (rapm_cosim.master.c_loop) or its Python loop."""
    import os

    from rapm_cosim.master import RunOptions, planned, run

    os.environ["RAPM_COSIM_LOOP"] = loop

    with planned(system, RunOptions()) as plan:
        n, t_stop = plan.n_steps, plan.stop_time
        short_stop = plan.start_time + (n // 10) * plan.step_size
    full, short = [], []
    result = None
    for _ in range(repeat):
        for stop, times in ((t_stop, full), (short_stop, short)):
            t = time.perf_counter()
            res = run(system, RunOptions(stop_time=stop), keep_rows=False)
            times.append(time.perf_counter() - t)
            if stop == t_stop:
                result = res
    per_step = (min(full) - min(short)) / (n - n // 10)
    # the full run no slower than the tenth: timing noise above the loop's cost, no figure (raise --repeat)
    return (per_step * 1e6 if per_step > 0 else math.nan), min(full), result


def whole_command(system: Path, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="rapm_bench_c_host_") as out:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "rapm_cosim", "run", str(system), "--out", out], check=True,
                           capture_output=True)
            best = min(best, time.perf_counter() - t)
    return best


def measure(system: Path, exe: Path, repeat: int, work: Path) -> dict[str, float]:
    from rapm_cosim.master import RunOptions, planned

    folder = work / system.stem
    folder.mkdir()
    with planned(system, RunOptions()) as plan:
        spec = write_spec(plan, folder, repeat)
        simulated = plan.stop_time - plan.start_time
        n_steps = plan.n_steps
        slots = [s for s in plan.slots if not s.read_at_inputs]
    out = folder / "out.txt"
    subprocess.run([str(exe), str(spec), str(out)], check=True)
    first, *vals = out.read_text(encoding="utf-8").split("\n")
    c_ns = float(first.split()[1])
    c_values = [float(v) for v in vals if v]
    p_us, _p_wall, p_res = master_per_step(system, repeat, "python")
    m_us, m_wall, res = master_per_step(system, repeat, "c")
    diff = max(max(abs(float(r.columns[s.column][-1]) - c_values[s.index]) for s in slots)  # type: ignore[attr-defined]
               for r in (res, p_res))
    cmd = whole_command(system, repeat)
    return {"c_us": c_ns / 1e3, "master_us": m_us, "python_us": p_us, "ratio": m_us / (c_ns / 1e3),
            "python_ratio": p_us / (c_ns / 1e3), "master_wall": m_wall,
            "loop_rt": simulated / m_wall, "cmd": cmd, "cmd_rt": simulated / cmd,
            "c_rt": simulated / (c_ns * 1e-9 * n_steps), "diff": diff}


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path)
    p.add_argument("--system", action="append", default=[], help="a system file of the FMU folder (repeatable)")
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rapm_bench_c_host_") as tmp:
        work = Path(tmp)
        fmus = args.fmu_dir
        if fmus is None:
            from rapm_cosim.app.building import build

            fmus = work / "fmus"
            build(fmus)
        systems = [fmus / s for s in args.system] or sorted(fmus.glob("*-native.ssd"))
        exe = compile_host(work)
        print(f"{'system':28} {'C host us/step':>14} {'master us/step':>14} {'ratio':>6} "
              f"{'py loop us/step':>15} {'ratio':>6} {'C x rt':>8} "
              f"{'loop x rt':>9} {'command':>8} {'cmd x rt':>8} {'max|diff|':>9}")
        rows = []
        for system in systems:
            r = measure(system, exe, args.repeat, work)
            rows.append(r)
            print(f"{system.name:28} {r['c_us']:14.1f} {r['master_us']:14.1f} {r['ratio']:5.2f}x "
                  f"{r['python_us']:15.1f} {r['python_ratio']:5.2f}x {r['c_rt']:7.0f}x "
                  f"{r['loop_rt']:8.1f}x {r['cmd']:7.3f}s {r['cmd_rt']:7.1f}x {r['diff']:9.3g}")
        if any(math.isnan(r["master_us"]) or math.isnan(r["python_us"]) for r in rows):
            print("nan: a full run was no slower than its first tenth (noise above the loop's cost): "
                  "measure again with a larger --repeat")
        ratios = [r["ratio"] for r in rows if not math.isnan(r["ratio"])]
        if ratios:
            print(f"median master/C per-step ratio {statistics.median(ratios):.2f}x "
                  f"(best of {args.repeat}; master: its C loop, py loop: RAPM_COSIM_LOOP=python; "
              "loop x rt: the master's whole in-process run with its C loop, setup included)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
