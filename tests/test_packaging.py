"""The distribution: a wheel built from the project, installed into a fresh venv, builds and
runs the FMUs with no source checkout around (the slave scripts and the C sources travel in
the wheel as ``rapm_cosim/build/fmu_src``)."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

import rapm_cosim

ROOT = Path(__file__).resolve().parents[1]


def test_the_version_has_one_source():
    text = (ROOT / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in text and 'attr = "rapm_cosim.__version__"' in text
    assert "\nversion = " not in text.split("[tool.setuptools.dynamic]")[0]
    assert rapm_cosim.__version__.count(".") == 2


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                           "-w", str(out), str(ROOT)], capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (found,) = out.glob("rapm_cosim-*.whl")
    return found


def test_the_wheel_carries_the_fmu_sources_and_only_the_package(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for member in ("rapm_cosim/build/fmu_src/component_slave.py.in", "rapm_cosim/build/fmu_src/native/rapm_plant_native.c",
                   "rapm_cosim/build/fmu_src/loader/pythonfmu_loader.c",
                   "rapm_cosim/build/fmu_src/native/native_fmi2.c", "rapm_cosim/build/fmu_src/native/native_fmi2.h",
                   "rapm_cosim/build/fmu_src/native/rapm_model.h",
                   "rapm_cosim/build/fmu_src/native/rafsmsc_controller_native.c", "rapm_cosim/master/c_loop.c",
                   "rapm_cosim/control/fuzzy/fuzzy_surface_129.npz", "rapm_cosim/app/check_swap/__init__.py"):
        assert member in names, member
    tops = {n.split("/")[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"rapm_cosim"}


def test_an_installed_wheel_builds_and_runs_the_fmus(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    # the wheel alone in the new venv; its dependencies come from this environment's site-packages
    # (a .pth line: path only, so this environment's editable rapm_cosim is not importable there)
    new_site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                   capture_output=True, text=True, check=True).stdout.strip())
    (new_site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(new_site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run([str(python), "-c", "import rapm_cosim.build.sources as s; print(s.slave_dir())"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=60, check=True).stdout.strip()
    assert Path(where) == new_site / "rapm_cosim" / "build" / "fmu_src"
    build = subprocess.run([str(python), "-m", "rapm_cosim", "build", "--out", "fmus"], cwd=work, env=env,
                           capture_output=True, text=True, timeout=600, check=False)
    assert build.returncode == 0, build.stderr[-3000:]
    for model in ("RapmPlant", "RoseTrajectory", "CtcController", "RafsmscController", "RapmPlantNative",
                  "RafsmscControllerNative"):
        assert (work / "fmus" / f"{model}.fmu").is_file(), model
    run = subprocess.run([str(python), "-m", "rapm_cosim", "run", "rose-ctc", "--stop-time", "0.05", "--out", "r",
                          "--fmu-dir", "fmus"], cwd=work, env=env, capture_output=True, text=True, timeout=300,
                         check=False)
    assert run.returncode == 0, run.stderr[-3000:]
    assert len((work / "r" / "results.csv").read_text().splitlines()) == 52  # header + 51 rows


def test_every_subpackage_is_declared_for_the_distribution():
    """pyproject.toml lists the packages explicitly (fmu_src/ is mapped into the package):
    a new subpackage left out of the list would be missing from the wheel."""
    import tomllib

    declared = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "rapm_cosim").rglob("__init__.py")
             if "__pycache__" not in p.parts}
    assert found | {"rapm_cosim.build.fmu_src"} == declared
