"""The FMI 3.0 builds of the Python FMUs (``rapm-cosim build --fmi-version 3``, pythonfmu3 behind
the C loader ``fmu_src/loader/pythonfmu3_loader.c``): fmpy's validation (the FMI 3.0 schema),
the same interface as the FMI 2.0 builds, the FMI 3.0 systems and mixed FMI 2.0/3.0 systems
through the master against the FMI 2.0 runs bit for bit, check-swap, a C host without Python
against fmpy bit for bit, the FMI 3.0 slave's refusals, and what the loader corrects."""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rapm_cosim.fmu.interface import INTERFACES

PYTHON_FMUS = ("RapmPlant", "RoseTrajectory", "CtcController", "RafsmscController")
C_HOST = Path(__file__).resolve().parent / "c_host"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="session")
def py_fmi3_dir(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A copy of the FMI 2.0 build with its systems, then ``rapm-cosim build --fmi-version 3``
    into the same folder; the FMI 2.0 files' digests before and after, and the files written."""
    from rapm_cosim.app import api
    from rapm_cosim.app.building import ensure_built

    d = tmp_path_factory.mktemp("fmi2_and_fmi3")
    for f in fmu_dir.glob("*.fmu"):
        shutil.copy2(f, d / f.name)
    ensure_built(d)  # the FMI 2.0 systems (.ssd) beside the FMI 2.0 FMUs
    before = {p.name: _digest(p) for p in sorted([*d.glob("*.fmu"), *d.glob("*.ssd")])}
    written = api.build(d, fmi_version=3)
    after = {p.name: _digest(d / p.name) for p in map(Path, before)}
    return {"dir": d, "before": before, "after": after, "written": written}


@pytest.fixture(scope="module")
def host3(tmp_path_factory) -> Path:
    """``tests/c_host/fmu_host3.c`` compiled: a plain C FMI 3.0 host (no Python in it)."""
    from rapm_cosim.build.python_loader import fmi_headers
    from rapm_cosim.build.sources import c_compiler

    cc = c_compiler()
    if cc is None:
        pytest.fail("no C compiler on PATH")
    exe = tmp_path_factory.mktemp("c_host3") / "fmu_host3"
    cmd = [*cc, "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", str(C_HOST / "fmu_host3.c"),
           "-o", str(exe), "-ldl", "-pthread"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return exe


# ------------------------------------------------------------------------------ the build
def test_build_writes_fmi3_files_beside_the_fmi2_ones_and_leaves_those_alone(py_fmi3_dir):
    d = py_fmi3_dir["dir"]
    names = {p.name for p in py_fmi3_dir["written"]}
    assert {f"{m}-fmi3.fmu" for m in PYTHON_FMUS} <= names
    assert {"rose-ctc-fmi3.ssd", "rose-rafsmsc-fmi3.ssd", "rose-ctc-fmi3-noise.ssd",
            "rose-rafsmsc-fmi3-disturbance.ssd"} <= names
    assert not any(n in py_fmi3_dir["before"] for n in names)  # nothing of the FMI 2.0 build rewritten
    assert py_fmi3_dir["after"] == py_fmi3_dir["before"]
    for m in PYTHON_FMUS:
        with zipfile.ZipFile(d / f"{m}.fmu") as zf:
            assert b'fmiVersion="2.0"' in zf.read("modelDescription.xml")


@pytest.mark.parametrize("model", PYTHON_FMUS)
def test_every_fmi3_build_passes_fmpy_validate(py_fmi3_dir, model):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = py_fmi3_dir["dir"] / f"{model}-fmi3.fmu"
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
    # the loader in front of pythonfmu3's library (kept beside it)
    assert {f"binaries/x86_64-linux/{model}.so", f"binaries/x86_64-linux/{model}.pythonfmu.so"} <= names


_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _ports(md: Any) -> dict[str, tuple]:
    return {v.name: (v.causality, v.variability, v.type, v.start, v.unit, v.description)
            for v in md.modelVariables if v.causality != "independent"}


@pytest.mark.parametrize("model", PYTHON_FMUS)
def test_fmi3_build_has_the_interface_of_the_fmi2_build(py_fmi3_dir, model):
    """Names, causality, variability, start values, units, descriptions, value references and
    output dependencies as in the FMI 2.0 build and :mod:`rapm_cosim.fmu.interface`; types mapped
    (Real -> Float64, Integer -> Int32); time as FMI 3.0's independent variable, after the others."""
    from fmpy import read_model_description

    d = py_fmi3_dir["dir"]
    md2 = read_model_description(str(d / f"{model}.fmu"))
    md3 = read_model_description(str(d / f"{model}-fmi3.fmu"))
    p2, p3 = _ports(md2), _ports(md3)
    assert list(p3) == list(p2) == [v.name for v in INTERFACES[model].variables]
    for name, (caus, var, typ, start, unit, desc) in p2.items():
        assert p3[name] == (caus, var, _FMI3_TYPE[typ], start, unit, desc), name
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    vr3 = {v.name: v.valueReference for v in md3.modelVariables}
    assert {n: vr3[n] for n in vr2} == vr2
    (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
    assert (time.name, time.type, time.unit, time.valueReference) == ("time", "Float64", "s", max(vr3.values()))

    def deps(md: Any) -> dict[str, list[str]]:
        return {u.variable.name: sorted(x.name for x in u.dependencies) for u in md.outputs}

    assert deps(md3) == deps(md2) == {o: sorted(i) for o, i in INTERFACES[model].dependencies.items()}
    assert (md3.defaultExperiment.startTime, md3.defaultExperiment.stopTime, md3.defaultExperiment.stepSize) == (
        md2.defaultExperiment.startTime, md2.defaultExperiment.stopTime, md2.defaultExperiment.stepSize)
    assert md3.description.startswith(INTERFACES[model].description)


# ------------------------------------------------------------------------------ through the master
def _run(system: Any, **options: Any) -> Any:
    from rapm_cosim.master.cosim import run
    from rapm_cosim.master.plan import RunOptions

    result = run(system, RunOptions(**options))
    assert result.status == "completed", result.error
    return result


def _same(a: Any, b: Any) -> dict[str, float]:
    """Max abs difference of every column (NaN where both are NaN counts as equal); asserts
    the same columns, the same time grid and bit-identical values."""
    assert list(a.columns) == list(b.columns)
    assert np.array_equal(a.time, b.time)
    diff = {}
    for name in a.columns:
        x, y = np.asarray(a.columns[name], dtype=float), np.asarray(b.columns[name], dtype=float)
        assert np.array_equal(x, y, equal_nan=True), (name, np.nanmax(np.abs(x - y)))
        diff[name] = float(np.nanmax(np.abs(x - y))) if x.size else 0.0
    return diff


@pytest.mark.parametrize("scenario", ["", "-noise"], ids=["nominal", "noise"])
@pytest.mark.parametrize("system", ["rose-ctc", "rose-rafsmsc"])
def test_fmi3_systems_equal_the_fmi2_ones_bit_for_bit(py_fmi3_dir, system, scenario):
    d = py_fmi3_dir["dir"]
    r2 = _run(d / f"{system}{scenario}.ssd")
    r3 = _run(d / f"{system}-fmi3{scenario}.ssd")
    assert r2.rows == r3.rows == 6284
    assert set(_same(r2, r3).values()) == {0.0}
    assert r3.fmus["plant"].endswith("RapmPlant-fmi3.fmu")


@pytest.mark.parametrize(("system", "swapped"), [
    ("rose-ctc", {"plant": "RapmPlant-fmi3.fmu"}),
    ("rose-rafsmsc", {"controller": "RafsmscController-fmi3.fmu", "trajectory": "RoseTrajectory-fmi3.fmu"}),
], ids=["fmi3-plant", "fmi3-controller-and-trajectory"])
def test_mixed_fmi2_fmi3_systems_equal_the_fmi2_ones(py_fmi3_dir, system, swapped):
    d = py_fmi3_dir["dir"]
    r2 = _run(d / f"{system}.ssd", stop_time=1.0)
    mixed = _run(d / f"{system}.ssd", stop_time=1.0, fmus={c: str(d / f) for c, f in swapped.items()})
    assert set(_same(r2, mixed).values()) == {0.0}


def test_an_fmi3_system_with_an_fmi2_controller_equals_the_fmi2_one(py_fmi3_dir):
    d = py_fmi3_dir["dir"]
    r2 = _run(d / "rose-ctc.ssd", stop_time=1.0)
    mixed = _run(d / "rose-ctc-fmi3.ssd", stop_time=1.0, fmus={"controller": str(d / "CtcController.fmu")})
    assert set(_same(r2, mixed).values()) == {0.0}


@pytest.mark.parametrize("model", PYTHON_FMUS)
def test_check_swap_says_the_fmi3_build_is_a_drop_in(py_fmi3_dir, model):
    from rapm_cosim.app import api

    d = py_fmi3_dir["dir"]
    report = api.check_swap(d / f"{model}.fmu", d / f"{model}-fmi3.fmu")
    text = report.format()
    assert report.ok, text
    assert "a drop-in" in text.splitlines()[0]


# ------------------------------------------------------------------------------ a host without Python
def _unzip(fmu: Path, where: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(where)
    return where


def _run_host3(host3: Path, unzipdir: Path, spec: Path, out: Path, binary: Path | None = None
               ) -> subprocess.CompletedProcess[str]:
    from fmpy import read_model_description

    md = read_model_description(str(unzipdir))
    binary = binary or unzipdir / "binaries" / "x86_64-linux" / f"{md.coSimulation.modelIdentifier}.so"
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}  # no PYTHONPATH, no PYTHONHOME: nothing of this Python
    return subprocess.run([str(host3), str(binary), str(unzipdir / "resources") + "/", md.guid, str(spec), str(out)],
                          capture_output=True, text=True, timeout=300, check=False, env=env)


@pytest.mark.parametrize("model", PYTHON_FMUS)
def test_an_fmi3_build_in_a_c_host_without_python_equals_fmpy_bit_for_bit(py_fmi3_dir, host3, tmp_path,
                                                                          run_process, model):
    from test_c_host import STEPS, write_spec

    d = _unzip(py_fmi3_dir["dir"] / f"{model}-fmi3.fmu", tmp_path / "u")
    spec = tmp_path / "spec.txt"
    write_spec(d, spec, instances=2, free=True, threads=False, state=True)
    proc = _run_host3(host3, d, spec, tmp_path / "c.txt")
    assert proc.returncode == 0, proc.stderr[-3000:]  # every call succeeded and the process exited cleanly
    assert f"{model}: runs in the Python {sys.executable} (recorded at build time)" in proc.stderr
    fm = run_process([sys.executable, str(C_HOST / "fmpy_host.py"), str(d), str(spec), str(tmp_path / "py.txt")],
                     capture_output=True, text=True, timeout=300, check=False)
    assert fm.returncode == 0, fm.stderr[-3000:]
    c_lines = (tmp_path / "c.txt").read_text().splitlines()
    assert len(c_lines) == 2 * STEPS
    assert c_lines == (tmp_path / "py.txt").read_text().splitlines()


def test_pythonfmu3s_own_binary_cannot_load_in_a_host_without_python(py_fmi3_dir, host3, tmp_path):
    """What the loader is for: pythonfmu3's library leaves the Python C API unresolved."""
    from test_c_host import write_spec

    d = _unzip(py_fmi3_dir["dir"] / "RoseTrajectory-fmi3.fmu", tmp_path / "u")
    spec = tmp_path / "spec.txt"
    write_spec(d, spec, instances=1, steps=2)
    raw = d / "binaries" / "x86_64-linux" / "RoseTrajectory.pythonfmu.so"
    proc = _run_host3(host3, d, spec, tmp_path / "c.txt", binary=raw)
    assert proc.returncode == 2 and "undefined symbol: _Py" in proc.stderr, proc.stderr[-2000:]


_FMPY_EXIT = """
import sys, fmpy
fmpy.simulate_fmu(sys.argv[1], stop_time=0.01, step_size=1e-3)
print("simulated", flush=True)
"""


def test_with_the_loader_fmpy_exits_cleanly_every_time(py_fmi3_dir, run_process):
    """pythonfmu3's library has pythonfmu's exit-time double release of its PyState: a process
    that ran it may abort at exit (measured by hand: 8 of 8 runs of fmpy.simulate_fmu with
    pythonfmu3's own binary aborted, "corrupted double-linked list", SIGABRT; at random, so not
    asserted here); with the loader's atexit fix every run exits with 0."""
    fmu = py_fmi3_dir["dir"] / "RoseTrajectory-fmi3.fmu"
    runs = [run_process([sys.executable, "-c", _FMPY_EXIT, str(fmu)], capture_output=True, text=True, timeout=300,
                        check=False) for _ in range(5)]
    assert [(p.returncode, p.stdout.strip()) for p in runs] == [(0, "simulated")] * 5, runs[0].stderr


def test_a_start_time_other_than_0_is_refused_by_the_loader(py_fmi3_dir, tmp_path):
    """pythonfmu3 drops fmi3EnterInitializationMode's startTime: the loader refuses it, naming it."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    unzipdir = extract(str(py_fmi3_dir["dir"] / "RoseTrajectory-fmi3.fmu"), str(tmp_path / "u"))
    md = read_model_description(unzipdir)
    messages: list[str] = []

    def log(env: Any, status: int, category: bytes, message: bytes) -> None:
        messages.append(message.decode())

    s = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="RoseTrajectory", instanceName="t")
    s.instantiate(logMessage=log)
    try:
        with pytest.raises(Exception, match="fmi3EnterInitializationMode"):
            s.enterInitializationMode(startTime=0.5)
        assert any("startTime = 0.5 s refused" in m for m in messages), messages
    finally:
        s.freeInstance()


def test_the_master_reports_the_refused_start_time(py_fmi3_dir):
    from rapm_cosim.master.cosim import run
    from rapm_cosim.master.errors import CosimError
    from rapm_cosim.master.plan import RunOptions

    with pytest.raises(CosimError, match=r"fmi3EnterInitializationMode returned error: RoseTrajectory: "
                                         r"fmi3EnterInitializationMode: startTime = 0.5 s refused") as info:
        run(py_fmi3_dir["dir"] / "rose-ctc-fmi3.ssd", RunOptions(start_time=0.5, stop_time=0.6))
    assert info.value.phase == "initialise"


# ------------------------------------------------------------------------------ the FMI 3.0 slave, in process
def _slave3(model: str) -> Any:
    from rapm_cosim.fmu.components import COMPONENTS
    from rapm_cosim.fmu.slave3 import ComponentSlave

    return type(model, (ComponentSlave,), {"component_class": COMPONENTS[model]})(instance_name="probe")


def _vr(slave: Any, name: str) -> int:
    """The value reference of ``name``: the one the slave registered it under (pythonfmu's
    ``vars``, what its modelDescription.xml declares)."""
    return next(vr for vr, v in slave.vars.items() if v.name == name)


def _ready3(model: str = "RapmPlant") -> Any:
    s = _slave3(model)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def test_the_fmi3_slave_refuses_what_the_fmi2_one_refuses_in_fmi3_words():
    from rapm_cosim.fmu.slave_core import FmiCallRefused

    s = _slave3("RapmPlant")
    with pytest.raises(FmiCallRefused, match="fmi3SetFloat64: x is an output"):
        s.set_float64([_vr(s, "x")], [1.0])
    with pytest.raises(FmiCallRefused, match=r"fmi3SetFloat64: substeps \(value reference \d+\) is a Int32, "
                                             "not a Float64"):
        s.set_float64([_vr(s, "substeps")], [2.0])
    with pytest.raises(FmiCallRefused, match="fmi3SetFloat64: time is an independent"):
        s.set_float64([_vr(s, "time")], [1.0])
    with pytest.raises(FmiCallRefused, match="fmi3ExitInitializationMode called in instantiated mode"):
        s.exit_initialization_mode()
    s = _ready3()
    with pytest.raises(FmiCallRefused, match="substeps is a fixed parameter"):
        s.set_int32([_vr(s, "substeps")], [2])


def test_the_fmi3_slave_steps_reports_time_and_discards_a_bad_step():
    from pythonfmu3 import Fmi3Status

    s = _ready3()
    assert s.get_float64([_vr(s, "time")]) == [0.0]
    s.set_float64([_vr(s, "tau_a1")], [1.0])
    ok = s.do_step(0.0, 1e-3)
    assert (ok.status, ok.terminateSimulation) == (Fmi3Status.ok, False)
    assert s.get_float64([_vr(s, "time")]) == [1e-3]
    bad = s.do_step(0.5, 1e-3)  # not the FMU's time
    assert bad.status == Fmi3Status.discard
    assert "fmi3DoStep(currentCommunicationPoint=0.5" in " ".join(str(m) for m in s.log_queue)
    s.set_float64([_vr(s, "tau_a1")], [math.nan])
    assert s.do_step(1e-3, 1e-3).status == Fmi3Status.discard


def test_fmi2_and_fmi3_slaves_compute_the_same_numbers():
    from rapm_cosim.fmu.components import COMPONENTS
    from rapm_cosim.fmu.slave import ComponentSlave as Slave2

    s2 = type("RapmPlant", (Slave2,), {"component_class": COMPONENTS["RapmPlant"]})(instance_name="p2")
    s2.setup_experiment(0.0, None, None)
    s2.enter_initialization_mode()
    s2.exit_initialization_mode()
    s3 = _ready3()
    outs = list(INTERFACES["RapmPlant"].names("output"))
    for k in range(20):
        for s, setter in ((s2, s2.set_real), (s3, s3.set_float64)):
            setter([_vr(s, "tau_a1"), _vr(s, "tau_a2")], [0.3 * math.sin(k), -0.2])
            s.do_step(k * 1e-3, 1e-3)
        assert s2.get_real([_vr(s2, n) for n in outs]) == s3.get_float64([_vr(s3, n) for n in outs])


def test_the_fmi3_copy_of_a_slave_script_swaps_only_the_binding(tmp_path):
    from rapm_cosim.build.pythonfmu3_build import fmi3_script
    from rapm_cosim.build.pythonfmu_build import FmuBuildError
    from rapm_cosim.build.sources import slave_script

    src = slave_script("CtcController", tmp_path / "fmi2")
    out = fmi3_script(src, tmp_path)
    assert out.name == "ctc_controller_fmu_fmi3.py"
    old, new = src.read_text().splitlines(), out.read_text().splitlines()[1:]
    changed = [(a, b) for a, b in zip(old, new) if a != b]
    assert len(old) == len(new) and changed == [
        ("from rapm_cosim.fmu.slave import ComponentSlave, keep_module_globals  # noqa: E402",
         "from rapm_cosim.fmu.slave3 import ComponentSlave, Fmi3Slave, keep_module_globals  # noqa: E402"),
        ("class CtcController(ComponentSlave):", "class CtcController(ComponentSlave, Fmi3Slave):")]
    odd = tmp_path / "odd.py"
    odd.write_text("from rapm_cosim.fmu.slave import ComponentSlave, keep_module_globals\nclass A(ComponentSlave):\n"
                   "    pass\nclass B(ComponentSlave):\n    pass\n")
    with pytest.raises(FmuBuildError, match="found 1 import"):
        fmi3_script(odd, tmp_path / "x")


def test_fmi_version_other_than_2_or_3_is_refused(tmp_path):
    from rapm_cosim.build.fmus import build_all
    from rapm_cosim.common.errors import ParameterError

    with pytest.raises(ParameterError, match="fmi_version = 4 is invalid: expected 2 or 3"):
        build_all(tmp_path, fmi_version=4)


def test_the_build_command_takes_fmi_version_2_or_3():
    from rapm_cosim.app.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["build"]).fmi_version == 2
    assert parser.parse_args(["build", "--fmi-version", "3", "--out", "x"]).fmi_version == 3
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["build", "--fmi-version", "4"])
    assert info.value.code == 2


def test_the_native_fmi3_hook_calls_the_native_build_and_names_the_file(tmp_path, monkeypatch):
    """[fmi3-native]: once ``rapm_cosim.build.native.build_native_fmu`` exists, an FMI 3.0 build
    includes the native FMUs, built by it with ``fmi_version=3``, as ``<model>-fmi3.fmu``."""
    from rapm_cosim.build import fmus, native
    from rapm_cosim.build.sources import SLAVES

    monkeypatch.delattr(native, "build_native_fmu", raising=False)
    assert fmus.default_models(3) == tuple(SLAVES)
    with pytest.raises(native.NativeBuildError, match="build_native_fmu is missing"):
        fmus._build_native3("RapmPlantNative", tmp_path)
    calls = []

    def fake(name: str, out_dir: Path, fmi_version: int = 2) -> Path:
        calls.append((name, fmi_version))
        (Path(out_dir) / f"{name}.fmu").write_bytes(b"")
        return Path(out_dir) / f"{name}.fmu"

    monkeypatch.setattr(native, "build_native_fmu", fake, raising=False)
    assert fmus.default_models(3) == (*SLAVES, *fmus.NATIVE)
    assert fmus._build_native3("RapmPlantNative", tmp_path) == tmp_path / "RapmPlantNative.fmu"
    assert calls == [("RapmPlantNative", 3)]
    assert fmus.fmu_file_name("RapmPlantNative", 3) == "RapmPlantNative-fmi3.fmu"
    assert fmus.fmu_file_name("RapmPlant") == "RapmPlant.fmu"
