"""Ecos (PyPI ``ecospy``: its ``ecos`` command line, a C++ host with no Python) runs each Python
FMU alone and the exported ``rose-ctc`` / ``rose-rafsmsc`` archives to the end with exit status
0, and its CSV equals the project's master run with ``--algorithm jacobi`` to the precision the
CSV carries (Ecos writes 6 decimals, so within 5e-7).

Ecos applies an archive's ParameterBindings only when the parameter set is named
(``--parameterSet parameters``, the name :mod:`rapm_cosim.app.export` gives it); without it the
FMUs keep their defaults. ``ecos`` needs ``libtbb.so.12``, which PyPI's ``tbb`` installs into
the environment's ``lib/`` (found through ``LD_LIBRARY_PATH``)."""

from __future__ import annotations

import csv
import importlib.util
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

PYTHON_FMUS = ("RapmPlant", "RoseTrajectory", "CtcController", "RafsmscController")
CSV_HALF_ULP = 5e-7 + 1e-12  # 6 decimals, plus the rounding of the subtraction


@pytest.fixture(scope="module")
def ecos(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        pytest.fail("ecospy is not installed (pip install -e '.[test]')")
    src = Path(next(iter(spec.submodule_search_locations))) / "binaries" / "ecos"
    assert src.is_file(), f"no {src}"
    libdir = Path(sys.prefix) / "lib"
    if not (libdir / "libtbb.so.12").is_file():
        pytest.fail(f"no libtbb.so.12 in {libdir}: install PyPI's tbb (a test dependency)")
    # the wheel installs the binary without its execute bit: run a copy
    exe = tmp_path_factory.mktemp("ecos") / "ecos"
    shutil.copy2(src, exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    ld = os.pathsep.join(p for p in (str(libdir), os.environ.get("LD_LIBRARY_PATH", "")) if p)
    return exe, {**os.environ, "LD_LIBRARY_PATH": ld}


def run_ecos(ecos: tuple[Path, dict[str, str]], path: Path, cwd: Path, stop: float, *extra: str
             ) -> dict[str, np.ndarray]:
    exe, env = ecos
    cwd.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([str(exe), "simulate", "--path", str(path), "--stopTime", repr(stop), "--stepSize", "0.001",
                           *extra], cwd=cwd, env=env, capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    (found,) = cwd.glob("*.csv")
    with found.open(newline="") as f:
        reader = csv.reader(f, skipinitialspace=True)
        head = [h.split("[")[0] for h in next(reader)]
        # an empty cell (Ecos writes String columns empty) reads as NaN
        rows = np.array([[float(x) if x else np.nan for x in row] for row in reader])
    return {name: rows[:, i] for i, name in enumerate(head)}


@pytest.mark.parametrize("model", PYTHON_FMUS)
def test_ecos_runs_each_python_fmu_alone(ecos, fmu_dir, tmp_path, model):
    data = run_ecos(ecos, fmu_dir / f"{model}.fmu", tmp_path, 0.05)
    assert len(data["time"]) == 50
    np.testing.assert_allclose(data["time"], np.arange(50) * 1e-3, atol=1e-12)
    if model == "RoseTrajectory":  # the rose starts at its centre plus the amplitude
        assert data["instance::x_d"][0] == pytest.approx(0.3)


@pytest.mark.parametrize("system", ["rose-ctc", "rose-rafsmsc"])
def test_ecos_runs_the_exported_ssp_like_our_jacobi_master(ecos, fmu_dir, tmp_path, system):
    from rapm_cosim.app.cli import main
    from rapm_cosim.common.results_csv import read_results

    ssp = tmp_path / f"{system}.ssp"
    assert main(["export", system, "--out", str(ssp), "--fmu-dir", str(fmu_dir)]) == 0
    theirs = run_ecos(ecos, ssp, tmp_path / "ecos", 6.283, "--parameterSet", "parameters")
    proc = subprocess.run([sys.executable, "-c", "import sys; from rapm_cosim.app.cli import main; sys.exit(main())",
                           "run", str(ssp), "--algorithm", "jacobi", "--out", str(tmp_path / "ours")],
                          capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    ours = read_results(tmp_path / "ours" / "results.csv")
    k = len(theirs["time"])
    assert k == 6283  # Ecos writes t_0 .. t_{N-1}
    np.testing.assert_allclose(theirs["time"], ours["time"][:k], rtol=0, atol=1e-9)
    compared = 0
    for name, values in theirs.items():
        ours_name = name.replace("::", ".")
        if ours_name not in ours or name == "time":
            continue
        diff = np.max(np.abs(values - ours[ours_name][:k]))
        assert diff <= CSV_HALF_ULP, (name, diff)
        compared += 1
    assert compared >= 20  # the plant's, the controller's and the trajectory's outputs


ECOS_LIBRARY_SCRIPT = r'''
import json, sys
from ecospy.EcosSimulation import EcosSimulation
ssp, n = sys.argv[1], int(sys.argv[2])
sim = EcosSimulation(step_size=1e-3, ssp_path=ssp)
sim.init(parameter_set="parameters")
sim.step(n)
out = {"time": sim.get_time(), "x": sim.get_real("plant::x"), "y": sim.get_real("plant::y")}
sim.terminate()
sim.free()
print(json.dumps(out))
'''


@pytest.mark.parametrize("system", ["rose-ctc", "rose-rafsmsc"])
def test_ecos_library_in_python_equals_our_jacobi_master_exactly(ecos, fmu_dir, tmp_path, system):
    """The Ecos library (ecospy's libecosc.so through ctypes) in a Python process: the FMUs run in
    that interpreter; after 500 steps the plant's x, y equal our master's (measured: bit-identical
    for rose-ctc, 1 ulp apart for rose-rafsmsc)."""
    import json

    from rapm_cosim.app.cli import main
    from rapm_cosim.common.results_csv import read_results

    ssp = tmp_path / f"{system}.ssp"
    assert main(["export", system, "--out", str(ssp), "--fmu-dir", str(fmu_dir)]) == 0
    proc = subprocess.run([sys.executable, "-c", ECOS_LIBRARY_SCRIPT, str(ssp), "500"], env=ecos[1],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    theirs = json.loads(proc.stdout.strip().splitlines()[-1])
    assert main(["run", str(ssp), "--algorithm", "jacobi", "--stop-time", "0.5", "--out", str(tmp_path / "ours")]) == 0
    ours = read_results(tmp_path / "ours" / "results.csv")
    assert ours["time"][500] == pytest.approx(theirs["time"], abs=1e-12)
    assert theirs["x"] == pytest.approx(ours["plant.x"][500], rel=0, abs=1e-12)
    assert theirs["y"] == pytest.approx(ours["plant.y"][500], rel=0, abs=1e-12)


@pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")  # its inputs are unconnected
def test_ecos_runs_an_fmi3_fmu_like_our_master(ecos, tmp_path):
    """An FMI 3.0 FMU in a host with no Python: Native3Feedthrough (hand-written C,
    tests/fixtures/native3_feedthrough) alone in Ecos, against the master's run."""
    from fmi3_helpers import FIXTURES, build_fmi3_fixture

    from rapm_cosim.master import Component, RunOptions, SystemDescription, run

    fmu = build_fmi3_fixture(tmp_path / "fmu", FIXTURES / "native3_feedthrough")
    data = run_ecos(ecos, fmu, tmp_path / "ecos", 0.05)
    n = len(data["time"])
    assert n >= 50
    ours = run(SystemDescription("f", (Component("instance", str(fmu)),)), RunOptions(step_size=1e-3, stop_time=0.05))
    np.testing.assert_allclose(data["time"], ours.time[:n], atol=1e-12)
    for name in ("y", "z", "p", "steps", "n2"):
        np.testing.assert_allclose(data[f"instance::{name}"], ours[f"instance.{name}"][:n], atol=CSV_HALF_ULP,
                                   err_msg=name)
    assert list(data["instance::steps"]) == list(range(n))  # Ecos stepped it once per row
