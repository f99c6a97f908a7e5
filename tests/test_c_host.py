"""The Python FMUs in a host without Python: ``tests/c_host/fmu_host.c``, compiled here with the
system C compiler, dlopens an FMU's ``binaries/linux64/<modelIdentifier>.so`` (the loader of
:mod:`rapm_cosim.build.python_loader`), steps a fixed input sequence and writes every output with
``%.17g``; fmpy (``FMU2Slave``, the FMU inside a Python process) drives the same sequence,
and the two outputs are equal to the last bit. Every host run must exit with status 0."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent / "c_host"
PYTHON_FMUS = ("RapmPlant", "RoseTrajectory", "CtcController", "RafsmscController")
STEPS = 40
#: input values around which the sequence moves: the controllers' poses at the rose's centre
BASE = {"x": 0.3, "y": 0.25, "x_d": 0.3, "y_d": 0.25}


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    from rapm_cosim.build.python_loader import fmi_headers

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler (cc or gcc) on PATH")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_host"
    cmd = [cc, "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", str(HERE / "fmu_host.c"),
           "-o", str(exe), "-ldl", "-pthread"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return exe


def unzip(fmu: Path, where: Path) -> Path:
    where.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(where)
    return where


def write_spec(unzipdir: Path, path: Path, *, instances: int = 2, free: bool = True, threads: bool = False,
               state: bool = False, steps: int = STEPS) -> None:
    """Inputs: every Real input at :data:`BASE` (else 0) plus a small deterministic wave."""
    from fmpy import read_model_description

    md = read_model_description(str(unzipdir))
    real = ("Real", "Float64")  # FMI 3.0 FMUs too (tests/test_fmi3_python.py, tests/c_host/fmu_host3.c)
    ins = [v for v in md.modelVariables if v.causality == "input" and v.type in real]
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type in real]
    lines = [f"instances {instances}", f"free {int(free)}", f"threads {int(threads)}", f"state {int(state)}",
             f"steps {steps}", "step 0.001",
             "inputs " + " ".join([str(len(ins))] + [str(v.valueReference) for v in ins]),
             "outputs " + " ".join([str(len(outs))] + [str(v.valueReference) for v in outs])]
    for k in range(steps):
        row = []
        for j, v in enumerate(ins):
            row.append(repr(BASE.get(v.name, 0.0) + 1e-3 * math.sin(0.1 * k + j)))
        lines.append(" ".join(row))
    path.write_text("\n".join(lines) + "\n")


def run_host(host: Path, unzipdir: Path, spec: Path, out: Path, env: dict[str, str] | None = None
             ) -> subprocess.CompletedProcess[str]:
    from fmpy import read_model_description

    md = read_model_description(str(unzipdir))
    binary = unzipdir / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return subprocess.run([str(host), str(binary), (unzipdir / "resources").as_uri(), md.guid, str(spec), str(out)],
                          capture_output=True, text=True, timeout=300, check=False,
                          env={**os.environ, **(env or {})})


def run_fmpy(unzipdir: Path, spec: Path, out: Path) -> None:
    proc = subprocess.run([sys.executable, str(HERE / "fmpy_host.py"), str(unzipdir), str(spec), str(out)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.mark.parametrize("model", PYTHON_FMUS)
@pytest.mark.parametrize("free", [True, False], ids=["free", "nofree"])
def test_c_host_equals_fmpy_bit_for_bit(host, fmu_dir, tmp_path, model, free):
    d = unzip(fmu_dir / f"{model}.fmu", tmp_path / "u")
    spec = tmp_path / "spec.txt"
    # without fmi2FreeInstance: three instances stepped by their own threads
    write_spec(d, spec, instances=2 if free else 3, free=free, threads=not free, state=free)
    proc = run_host(host, d, spec, tmp_path / "c.txt")
    assert proc.returncode == 0, proc.stderr[-3000:]
    run_fmpy(d, spec, tmp_path / "py.txt")
    c_lines = (tmp_path / "c.txt").read_text().splitlines()
    assert len(c_lines) == (2 if free else 3) * STEPS
    assert c_lines == (tmp_path / "py.txt").read_text().splitlines()


def test_c_host_many_instances_exit_cleanly(host, fmu_dir, tmp_path):
    d = unzip(fmu_dir / "RapmPlant.fmu", tmp_path / "u")
    for free in (True, False):
        spec = tmp_path / f"spec{free}.txt"
        write_spec(d, spec, instances=8, free=free, threads=True, steps=5)
        proc = run_host(host, d, spec, tmp_path / "c.txt")
        assert proc.returncode == 0, proc.stderr[-3000:]


def test_missing_override_falls_back_to_the_recorded_python_and_says_so(host, fmu_dir, tmp_path):
    d = unzip(fmu_dir / "RoseTrajectory.fmu", tmp_path / "u")
    spec = tmp_path / "spec.txt"
    write_spec(d, spec, instances=1, steps=2)
    missing = str(tmp_path / "no" / "such" / "python")
    proc = run_host(host, d, spec, tmp_path / "c.txt", env={"RAPM_COSIM_PYTHON": missing})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"runs in the Python {sys.executable} (recorded at build time)" in proc.stderr
    assert f"RAPM_COSIM_PYTHON={missing}: it does not exist" in proc.stderr


def _venv(where: Path, run_process) -> Path:
    """A venv without pip nor numpy (of the Python running the tests); its bin/python."""
    run_process([sys.executable, "-m", "venv", "--without-pip", str(where)], check=True, capture_output=True,
                timeout=120)
    return where / "bin" / "python"


@pytest.fixture
def travelled(fmu_dir, tmp_path, c_compiler, run_process) -> Path:
    """RoseTrajectory.fmu whose loader records a venv that no longer exists (built there, then
    the venv deleted: the FMU copied to another machine), extracted in a folder of its own."""
    from rapm_cosim.build.python_loader import install_python_loader

    builder = _venv(tmp_path / "build_venv", run_process)
    fmu = tmp_path / "copied" / "RoseTrajectory.fmu"
    fmu.parent.mkdir()
    shutil.copy2(fmu_dir / "RoseTrajectory.fmu", fmu)
    install_python_loader(fmu, "RoseTrajectory", executable=str(builder))
    shutil.rmtree(tmp_path / "build_venv")
    assert not builder.exists()
    return unzip(fmu, tmp_path / "elsewhere")


def test_a_travelled_fmu_runs_with_the_python3_on_path_and_says_which(host, fmu_dir, travelled, tmp_path):
    import json

    recorded = json.loads((travelled / "resources" / "python_env.json").read_text())["executable"]
    spec = tmp_path / "spec.txt"
    write_spec(travelled, spec, instances=2, steps=STEPS)
    path_dir = str(Path(sys.executable).parent)  # this venv's bin: python3 with numpy
    proc = run_host(host, travelled, spec, tmp_path / "c.txt", env={"PATH": path_dir, "RAPM_COSIM_PYTHON": ""})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"runs in the Python {path_dir}/python3 (the first python3 on PATH" in proc.stderr
    assert f"the Python recorded at build time, {recorded}: it does not exist" in proc.stderr
    # the same numbers as the FMU as it was built, in fmpy
    d = unzip(fmu_dir / "RoseTrajectory.fmu", tmp_path / "as_built")
    run_fmpy(d, spec, tmp_path / "py.txt")
    lines = (tmp_path / "c.txt").read_text().splitlines()
    assert len(lines) == 2 * STEPS
    assert lines == (tmp_path / "py.txt").read_text().splitlines()


def test_a_travelled_fmu_without_a_fitting_python_names_what_it_tried(host, travelled, tmp_path, run_process):
    import json

    recorded = json.loads((travelled / "resources" / "python_env.json").read_text())["executable"]
    spec = tmp_path / "spec.txt"
    write_spec(travelled, spec, instances=1, steps=2)
    bare = _venv(tmp_path / "bare", run_process)  # a python3 without numpy
    empty = tmp_path / "empty"
    empty.mkdir()
    proc = run_host(host, travelled, spec, tmp_path / "c.txt",
                    env={"PATH": f"{empty}:{bare.parent}", "RAPM_COSIM_PYTHON": ""})
    assert proc.returncode == 3, proc.stderr[-3000:]
    err = proc.stderr
    assert "no Python to run this Python FMU in a process without Python; tried: RAPM_COSIM_PYTHON is not set" in err
    assert f"the Python recorded at build time, {recorded}: it does not exist" in err
    assert f"python3 on PATH {bare.parent}/python3: Python 3." in err and "cannot import numpy" in err
    assert "No module named 'numpy'" in err
    assert "RAPM_COSIM_PYTHON=/path/to/python" in err and "or put such a python3 first on PATH" in err
    proc = run_host(host, travelled, spec, tmp_path / "c.txt", env={"PATH": str(empty), "RAPM_COSIM_PYTHON": ""})
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert "; no python3 on PATH;" in proc.stderr


def test_a_python3_of_an_unsupported_version_is_not_used(host, travelled, tmp_path, run_process):
    from rapm_cosim.build.python_loader import supported_python_words

    fake = tmp_path / "old" / "python3"  # answers the probe as a Python 3.9 would
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\necho /opt/py39/bin/python3\necho 3.9\nexit 3\n")
    fake.chmod(0o755)
    spec = tmp_path / "spec.txt"
    write_spec(travelled, spec, instances=1, steps=2)
    proc = run_host(host, travelled, spec, tmp_path / "c.txt", env={"PATH": str(fake.parent), "RAPM_COSIM_PYTHON": ""})
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert f"python3 on PATH {fake}: Python 3.9, not a supported version ({supported_python_words()})" in proc.stderr


def test_a_hanging_python_is_given_up_after_the_probe_timeout_and_every_candidate_is_a_warning(
        host, travelled, tmp_path):
    """A python3 on PATH (or RAPM_COSIM_PYTHON) that never answers is killed after 10 s
    (PROBE_TIMEOUT_S of fmu_src/loader/pythonfmu_loader.c): the next candidate runs, and the
    FMU log names every candidate tried, as a warning."""
    hang = tmp_path / "hang" / "python3"
    hang.parent.mkdir()
    hang.write_text(f"#!/bin/sh\nexec {shutil.which('sleep')} 600\n")
    hang.chmod(0o755)
    spec = tmp_path / "spec.txt"
    write_spec(travelled, spec, instances=1, steps=2)
    path_dir = str(Path(sys.executable).parent)
    proc = run_host(host, travelled, spec, tmp_path / "c.txt",
                    env={"PATH": f"{hang.parent}:{path_dir}", "RAPM_COSIM_PYTHON": ""})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"python3 on PATH {hang}: {hang} did not answer within 10 s (killed)" in proc.stderr
    assert f"runs in the Python {path_dir}/python3 (the first python3 on PATH" in proc.stderr
    runs = [ln for ln in proc.stderr.splitlines() if "runs in the Python" in ln]
    assert runs and all("status=1 logStatusWarning]" in ln for ln in runs), runs  # fmi2Warning
    proc = run_host(host, travelled, spec, tmp_path / "c.txt", env={"RAPM_COSIM_PYTHON": str(hang)})
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert f"{hang} did not answer within 10 s (killed)" in proc.stderr


def test_a_relative_path_entry_is_never_probed(host, travelled, tmp_path):
    here = tmp_path / "here"
    here.mkdir()
    marker = tmp_path / "probed"
    wrapper = here / "python3"  # a working python3 that leaves a mark when run
    wrapper.write_text(f"#!/bin/sh\ntouch {marker}\nexec {sys.executable} \"$@\"\n")
    wrapper.chmod(0o755)
    relative = os.path.relpath(here)
    spec = tmp_path / "spec.txt"
    write_spec(travelled, spec, instances=1, steps=2)
    path_dir = str(Path(sys.executable).parent)
    proc = run_host(host, travelled, spec, tmp_path / "c.txt",
                    env={"PATH": f"{relative}:{path_dir}", "RAPM_COSIM_PYTHON": ""})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"PATH entry {relative}: ignored (not an absolute path)" in proc.stderr
    assert "status=1 logStatusWarning] RoseTrajectory: runs in the Python" in proc.stderr
    assert not marker.exists()


def test_python_without_numpy_gives_null_and_a_message_naming_numpy(host, fmu_dir, tmp_path):
    bare = tmp_path / "bare"
    subprocess.run([shutil.which("python3") or sys.executable, "-m", "venv", "--without-pip", str(bare)],
                   check=True, capture_output=True, timeout=120)
    d = unzip(fmu_dir / "CtcController.fmu", tmp_path / "u")
    spec = tmp_path / "spec.txt"
    write_spec(d, spec, instances=1, steps=2)
    proc = run_host(host, d, spec, tmp_path / "c.txt", env={"RAPM_COSIM_PYTHON": str(bare / "bin" / "python")})
    assert proc.returncode == 3, proc.stderr
    assert "numpy" in proc.stderr and "RAPM_COSIM_PYTHON" in proc.stderr
    assert "No module named 'numpy'" in proc.stderr


def test_loader_layout_and_record(fmu_dir):
    import json

    for model in PYTHON_FMUS:
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as zf:
            names = set(zf.namelist())
            assert f"binaries/linux64/{model}.so" in names
            assert f"binaries/linux64/{model}.pythonfmu.so" in names
            env = json.loads(zf.read("resources/python_env.json"))
        assert env["executable"] == sys.executable
        assert Path(env["libpython"]).is_file()


def test_install_twice_then_restore(fmu_dir, tmp_path):
    import pythonfmu

    from rapm_cosim.build.python_loader import install_python_loader, restore_pythonfmu_binary

    stock = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
             / "libpythonfmu-export.so").read_bytes()
    fmu = tmp_path / "RoseTrajectory.fmu"
    shutil.copy2(fmu_dir / "RoseTrajectory.fmu", fmu)
    install_python_loader(fmu, "RoseTrajectory")  # again: keeps pythonfmu's original
    with zipfile.ZipFile(fmu) as zf:
        assert zf.read("binaries/linux64/RoseTrajectory.pythonfmu.so") == stock
        assert zf.read("binaries/linux64/RoseTrajectory.so") != stock
    restore_pythonfmu_binary(fmu, "RoseTrajectory")
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        assert zf.read("binaries/linux64/RoseTrajectory.so") == stock
    assert "binaries/linux64/RoseTrajectory.pythonfmu.so" not in names
    assert "resources/python_env.json" not in names


def test_override_with_a_good_python_and_a_bad_libpython(host, fmu_dir, tmp_path):
    d = unzip(fmu_dir / "RapmPlant.fmu", tmp_path / "u")
    spec = tmp_path / "spec.txt"
    write_spec(d, spec, instances=1, steps=5)
    # RAPM_COSIM_PYTHON set: the libpython is asked from that python
    proc = run_host(host, d, spec, tmp_path / "c.txt", env={"RAPM_COSIM_PYTHON": sys.executable})
    assert proc.returncode == 0, proc.stderr[-3000:]
    proc = run_host(host, d, spec, tmp_path / "c.txt",
                    env={"RAPM_COSIM_PYTHON": sys.executable, "RAPM_COSIM_LIBPYTHON": str(tmp_path / "libpython9.so")})
    assert proc.returncode == 3, proc.stderr
    assert "cannot load libpython" in proc.stderr and "libpython9.so" in proc.stderr


def test_two_fmus_instantiated_at_once_from_two_threads(fmu_dir, tmp_path):
    """Each FMU's loader has its own lock; the first start of Python is serialised across them."""
    from fmpy import read_model_description

    from rapm_cosim.build.python_loader import fmi_headers

    exe = tmp_path / "two_fmus"
    subprocess.run([shutil.which("cc") or "gcc", "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror",
                    f"-I{fmi_headers()}", str(HERE / "two_fmus.c"), "-o", str(exe), "-ldl", "-pthread"],
                   check=True, capture_output=True)
    args = []
    for model in ("RapmPlant", "RoseTrajectory"):
        d = unzip(fmu_dir / f"{model}.fmu", tmp_path / model)
        md = read_model_description(str(d))
        args += [str(d / "binaries" / "linux64" / f"{model}.so"), (d / "resources").as_uri(), md.guid]
    for _ in range(5):
        proc = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120, check=False)
        assert proc.returncode == 0, proc.stderr[-3000:]


def test_a_c_host_stepping_the_masters_plan_of_the_all_native_loop_gets_its_values(tmp_path, fmu_dir, c_compiler):
    """benchmarks/c_loop_host.c (the master's Gauss-Seidel loop in C, no Python in the process)
    steps rose-ctc-native.ssd from the master's own plan of it: every value at the stop time
    equals the master's to the last bit, so the per-step figures of bench_c_host.py compare
    the same work."""
    sys.path.insert(0, str(HERE.parents[1] / "benchmarks"))
    try:
        import bench_c_host
    finally:
        sys.path.pop(0)
    from rapm_cosim.app.building import write_systems

    write_systems(fmu_dir)
    exe = bench_c_host.compile_host(tmp_path)
    r = bench_c_host.measure(fmu_dir / "rose-ctc-native.ssd", exe, 1, tmp_path)
    assert r["diff"] == 0.0
    # no timing target: a per-step figure is positive, or nan when the noise hid it (never a negative time)
    assert r["c_us"] > 0 and all(math.isnan(r[k]) or r[k] > 0 for k in ("master_us", "python_us"))
