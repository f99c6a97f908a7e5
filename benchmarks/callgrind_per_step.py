"""Instructions per step (callgrind, deterministic: no load can move them) of the all-native
systems stepped by the C host (``benchmarks/c_loop_host.c``) and by the master with its C loop
and with its Python loop, in one run.

    python benchmarks/callgrind_per_step.py --fmu-dir DIR [--system rose-ctc-native.ssd ...]

Per step = (count of a run of all the steps - count of a run of a tenth of them) / the steps
between, so the start of the process and the set-up of the run cancel. The master runs as
``rapm_cosim.master.run(system, RunOptions(stop_time=T), keep_rows=False)`` in a Python process
(``RAPM_COSIM_LOOP=c`` or ``python``). Needs valgrind and a C compiler; takes a few minutes.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
MASTER = """
import sys
from pathlib import Path
from rapm_cosim.master import RunOptions, run
assert run(Path(sys.argv[1]), RunOptions(stop_time=float(sys.argv[2])), keep_rows=False).completed
"""


def count(cmd: list[str], out: Path, env: dict[str, str] | None = None) -> int:
    done = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *cmd], env=env,
                          capture_output=True, text=True, check=True)
    return int(re.findall(r"Collected : (\d+)", done.stderr)[-1])


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(HERE))
    import bench_c_host

    from rapm_cosim.master import RunOptions, planned

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, required=True)
    p.add_argument("--system", action="append", default=[])
    args = p.parse_args(argv)
    systems = [args.fmu_dir / s for s in args.system] or sorted(args.fmu_dir.glob("*-native.ssd"))
    with tempfile.TemporaryDirectory(prefix="rapm_callgrind_") as tmp:
        work = Path(tmp)
        exe = bench_c_host.compile_host(work)
        script = work / "master.py"
        script.write_text(MASTER, encoding="utf-8")
        print(f"{'system':28} {'C host':>10} {'C loop':>10} {'ratio':>6} {'Python loop':>12} {'ratio':>6}")
        for system in systems:
            folder = work / system.stem
            folder.mkdir()
            with planned(system, RunOptions()) as plan:
                spec = bench_c_host.write_spec(plan, folder, 1)
                n, t0, h = plan.n_steps, plan.start_time, plan.step_size
            short = n // 10
            text = spec.read_text(encoding="utf-8")
            spec_short = folder / "short.txt"
            spec_short.write_text(text.replace(f" steps {n} ", f" steps {short} ", 1), encoding="utf-8")
            host = (count([str(exe), str(spec), str(folder / "o")], folder / "h1")
                    - count([str(exe), str(spec_short), str(folder / "o")], folder / "h2")) / (n - short)
            per = {}
            for loop in ("c", "python"):
                env = {**os.environ, "RAPM_COSIM_LOOP": loop}
                runs = [count([sys.executable, str(script), str(system), repr(t0 + k * h)], folder / f"{loop}{k}", env)
                        for k in (n, short)]
                per[loop] = (runs[0] - runs[1]) / (n - short)
            print(f"{system.name:28} {host:10.0f} {per['c']:10.0f} {per['c'] / host:5.2f}x {per['python']:12.0f} "
                  f"{per['python'] / host:5.2f}x")
    print("instructions per step (callgrind)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
