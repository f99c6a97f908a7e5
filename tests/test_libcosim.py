"""An independent engine: libcosim (libcosimpy) runs the exported .ssp of each shipped loop, and
its trajectories equal the project's master run with --algorithm jacobi (libcosim's fixed-step
algorithm steps every FMU, then transfers outputs)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

LIBCOSIM_SCRIPT = r'''
import json, sys
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

ssp, stop_ns, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(ssp)
obs = CosimObserver.create_time_series()
assert ex.add_observer(obs)
plant = ex.slave_index_from_instance_name("plant")
refs = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
for name in ("x", "y"):
    assert obs.start_time_series(plant, refs[name], CosimVariableType.REAL)
assert ex.simulate_until(stop_ns)
out = {}
for name in ("x", "y"):
    t, _, v = obs.time_series_real_samples(plant, refs[name], 0, n)
    out["time"] = [s / 1e9 for s in t]
    out[name] = list(v)
# free the FMUs while the interpreter is fully alive: left to interpreter shutdown, the
# teardown of libcosim's execution (which frees pythonfmu instances from its own threads)
# aborted once in CI with "corrupted double-linked list" after the results were complete
del obs, ex
import gc
gc.collect()
print(json.dumps(out))
'''


@pytest.mark.parametrize("system", ["rose-ctc", "rose-rafsmsc"])
def test_libcosim_runs_the_exported_ssp_like_our_jacobi_master(tmp_path, fmu_dir, system):
    import json

    from rapm_cosim.app.export import export_system
    from rapm_cosim.app.runs import run_system
    from rapm_cosim.common.results_csv import read_results

    ssp = export_system(system, tmp_path / f"{system}.ssp", fmu_dir, "uncertain")
    stop = 6.283
    n = 6284
    # libcosim in its own process: the FMUs share the interpreter with their host
    proc = subprocess.run([sys.executable, "-c", LIBCOSIM_SCRIPT, str(ssp), str(round(stop * 1e9)), str(n)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lib = json.loads(proc.stdout.strip().splitlines()[-1])
    # our master runs the same archive
    assert run_system(str(ssp), tmp_path / "ours", algorithm="jacobi").completed
    ours = read_results(tmp_path / "ours" / "results.csv")
    k = len(lib["time"])
    assert k >= 6283  # libcosim's observer gives t_0 .. t_{N-1}
    np.testing.assert_allclose(lib["time"], ours["time"][:k], rtol=0, atol=1e-12)
    for name in ("x", "y"):
        diff = np.max(np.abs(np.array(lib[name]) - ours[f"plant.{name}"][:k]))
        assert diff <= 1e-9, (name, diff)


def test_exported_archive_is_self_contained(tmp_path, fmu_dir):
    import zipfile

    from rapm_cosim.app.export import export_system
    from rapm_cosim.master import read_system

    ssp = export_system("rose-ctc", tmp_path / "a.ssp", fmu_dir, "offset")
    names = zipfile.ZipFile(ssp).namelist()
    assert names[0] == "SystemStructure.ssd"
    assert {"resources/RapmPlant.fmu", "resources/CtcController.fmu", "resources/RoseTrajectory.fmu"} <= set(names)
    system = read_system(ssp)
    values = {k: p.value for k, p in system.parameter_values().items()}
    assert values[("plant", "x0")] == pytest.approx(0.305)
    assert values[("plant", "vx0")] == 0.0
    with pytest.raises(ValueError, match=".ssp"):
        export_system("rose-ctc", tmp_path / "a.zip", fmu_dir)
