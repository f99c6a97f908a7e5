"""The FMI 3.0 builds of the native FMUs (rapm_cosim.build.native_fmi3: the unchanged FMI 2.0 C
sources in one translation unit with fmu_src/native/fmi3_over_fmi2.c) against their FMI 2.0
builds, and the adapter against FMUs we did not write.

Checks: every FMI 3.0 build passes ``fmpy.validation.validate_fmu`` and the FMI 3.0 schemas
(modelDescription, buildDescription); it declares the FMI 2.0 build's interface in FMI 3.0
types and exports the FMI 3.0 API only; ``fmpy.simulate_fmu`` gives the FMI 2.0 build's
results bit for bit; through the master, rose-ctc-native with all or one of its FMUs FMI 3.0
(mixed versions) gives the FMI 2.0 system's columns bit for bit, and so does the written
``rose-ctc-native-fmi3.ssd``; with ``binaries/`` deleted ``fmpy compile`` rebuilds it from its
sources with the same results. The adapter: the independent variable time, FMU states and
their serialization, the FMU's log messages through the FMI 3.0 callback, the functions it does
not implement refused with a message; the hand-written FMI 2.0 fixture NativeFeedthrough built
through it gives the hand-written FMI 3.0 twin Native3Feedthrough's runs, terminate request
(fmi2Discard + fmi2Terminated -> terminateSimulation, lastSuccessfulTime) included.
"""

from __future__ import annotations

import ctypes
import shutil
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmi3_helpers import FIXTURES, build_fmi3_fixture, build_through_adapter
from test_ecos import ecos  # noqa: F401 (the Ecos host fixture)

from rapm_cosim.build.native import TWINS
from rapm_cosim.common.python_modules import forget_fmu_modules
from rapm_cosim.master import Component, RunOptions, SystemDescription, run

MODELS = tuple(TWINS)
#: the plant's torques for the runs of the plant alone
_T = np.arange(0.0, 2.0, 1e-3)
PLANT_INPUT = np.array(list(zip(_T, 0.3 * np.sin(2 * np.pi * _T), 0.2 * np.cos(3 * _T), 0.1 * np.sin(_T))),
                       dtype=[("time", float), ("tau_a1", float), ("tau_a2", float), ("tau_a3", float)])
pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


@pytest.fixture(scope="module")
def native_fmi3_fmus(tmp_path_factory) -> Path:
    """The FMI 2.0 (``<model>.fmu``) and FMI 3.0 (``<model>-fmi3.fmu``) builds of every native twin."""
    from rapm_cosim.build.native import build_all_native_fmi3, build_native

    out = tmp_path_factory.mktemp("native_fmi3")
    for model in MODELS:
        build_native(model, out)
    paths = build_all_native_fmi3(out)
    assert [p.name for p in paths] == [f"{m}-fmi3.fmu" for m in MODELS]
    return out


def _fmi3(out: Path, model: str) -> Path:
    return out / f"{model}-fmi3.fmu"


def _kwargs(model: str) -> dict:
    return {"input": PLANT_INPUT, "stop_time": 2.0} if model == "RapmPlantNative" else {}


# ---------------------------------------------------------------------- the builds


@pytest.mark.parametrize("model", MODELS)
def test_every_fmi3_build_passes_fmpy_validate_and_the_fmi3_schemas(native_fmi3_fmus: Path, model: str) -> None:
    import fmpy
    from fmpy.validation import validate_fmu
    from lxml import etree

    fmu = _fmi3(native_fmi3_fmus, model)
    assert validate_fmu(str(fmu)) == []
    # and fmpy's ModelStructure rules (Outputs and InitialUnknowns complete), which validate_fmu leaves out
    from fmpy import read_model_description
    from fmpy.validation import _validate_model_structure

    assert _validate_model_structure(read_model_description(str(fmu))) == []
    schemas = Path(fmpy.__file__).parent / "schema" / "fmi3"
    with zipfile.ZipFile(fmu) as zf:
        for member, xsd in (("modelDescription.xml", "fmi3ModelDescription.xsd"),
                            ("sources/buildDescription.xml", "fmi3BuildDescription.xsd")):
            schema = etree.XMLSchema(file=str(schemas / xsd))
            doc = etree.fromstring(zf.read(member))
            assert schema.validate(doc), (member, str(schema.error_log))


def _start(v) -> object:
    if v.start is None:
        return None
    return str(v.start).lower() in ("true", "1") if v.type == "Boolean" else float(v.start)


def _variables(md, drop_time: bool = False) -> list[tuple]:
    types = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}
    return [(v.name, v.valueReference, v.causality, v.variability, types.get(v.type, v.type), v.unit,
             v.description, _start(v))
            for v in md.modelVariables if not (drop_time and v.causality == "independent")]


@pytest.mark.parametrize("model", MODELS)
def test_the_fmi3_build_declares_the_fmi2_builds_interface(native_fmi3_fmus: Path, model: str) -> None:
    from fmpy import read_model_description

    f3 = read_model_description(str(_fmi3(native_fmi3_fmus, model)))
    f2 = read_model_description(str(native_fmi3_fmus / f"{model}.fmu"))
    assert f3.fmiVersion == "3.0" and f3.coSimulation.modelIdentifier == f2.coSimulation.modelIdentifier == model
    assert f3.modelExchange is None and f3.instantiationToken == f3.guid
    assert _variables(f3, drop_time=True) == _variables(f2)
    (time,) = [v for v in f3.modelVariables if v.causality == "independent"]
    assert (time.name, time.type, time.valueReference) == ("time", "Float64", len(f2.modelVariables))

    def deps(unknowns) -> list[tuple]:
        return [(u.variable.name, sorted(d.name for d in u.dependencies) if u.dependencies is not None else None)
                for u in unknowns]

    assert deps(f3.outputs) == deps(f2.outputs)
    assert deps(f3.initialUnknowns) == deps(f2.initialUnknowns)
    d3, d2 = f3.defaultExperiment, f2.defaultExperiment
    assert (d3.startTime, d3.stopTime, d3.stepSize) == (d2.startTime, d2.stopTime, d2.stepSize)
    assert {u.name for u in f3.unitDefinitions} == {u.name for u in f2.unitDefinitions} | {"s"}
    with zipfile.ZipFile(_fmi3(native_fmi3_fmus, model)) as zf:
        cs = ET.fromstring(zf.read("modelDescription.xml")).find("CoSimulation")
    assert cs is not None and (cs.get("canGetAndSetFMUState"), cs.get("canSerializeFMUState"),
                               cs.get("hasEventMode")) == ("true", "true", "false")
    # the sources: one translation unit declared, the FMI 2.0 source inside unchanged
    (bc,) = f3.buildConfigurations
    assert bc.modelIdentifier == model and bc.sourceFileSets[0].sourceFiles == [f"{model}_fmi3.c"]
    source = TWINS[model].source
    with zipfile.ZipFile(_fmi3(native_fmi3_fmus, model)) as zf, \
            zipfile.ZipFile(native_fmi3_fmus / f"{model}.fmu") as z2:
        unit = zf.read(f"sources/{model}_fmi3.c").decode()
        assert '#include "fmi3_over_fmi2.c"' in unit and f'#include "{source}"' in unit
        assert zf.read(f"sources/{source}") == z2.read(f"sources/{source}")
        # every source of the FMI 2.0 build (the C source, the generated headers) byte for byte
        two = [n for n in z2.namelist() if n.startswith("sources/")]
        assert TWINS[model].header in {n.split("/", 1)[1] for n in two}
        assert all(zf.read(n) == z2.read(n) for n in two)
    assert f3.instantiationToken == f2.guid


@pytest.mark.parametrize("model", MODELS)
def test_the_library_exports_the_fmi3_api_and_no_fmi2_function(native_fmi3_fmus: Path, model: str,
                                                                tmp_path: Path) -> None:
    import fmpy

    with zipfile.ZipFile(_fmi3(native_fmi3_fmus, model)) as zf:
        lib = Path(zf.extract(f"binaries/{fmpy.platform_tuple}/{model}{fmpy.sharedLibraryExtension}", tmp_path))
    dll = ctypes.CDLL(str(lib))
    for name in ("fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3GetFloat64", "fmi3SerializeFMUState",
                 "fmi3InstantiateModelExchange", "fmi3GetClock", "fmi3ActivateModelPartition"):
        assert hasattr(dll, name), name
    for name in ("fmi2Instantiate", "fmi2DoStep", "f3o2_fmi2DoStep", "fmi2GetReal"):
        assert not hasattr(dll, name), name


# -------------------------------------------------------------- results against FMI 2.0


#: parameters set through fmi3SetFloat64 / fmi3SetInt32 (and fmi2SetReal / fmi2SetInteger)
OTHER_PARAMETERS = {"RapmPlantNative": {"substeps": 3, "m_payload": 0.7},
                    "RoseTrajectoryNative": {"amplitude": 0.05, "omega": 2.5},
                    "CtcControllerNative": {"kp_x": 120.0, "m_payload": 0.7},
                    # [native]'s RafsmscControllerNative: Boolean parameters (fmi3SetBoolean -> fmi2SetBoolean)
                    "RafsmscControllerNative": {"fuzzy": False, "adapt": False}}


def _other_parameters(model: str) -> dict:
    """:data:`OTHER_PARAMETERS`, else (a twin added later) its first nonzero Real parameter x 1.1."""
    if model in OTHER_PARAMETERS:
        return OTHER_PARAMETERS[model]
    v = next(v for v in TWINS[model].interface.variables if v.causality == "parameter" and v.type == "Real" and v.start)
    return {v.name: 1.1 * float(v.start)}


@pytest.mark.parametrize("other", [False, True], ids=["defaults", "other-parameters"])
@pytest.mark.parametrize("model", MODELS)
def test_fmpy_simulate_fmu_gives_the_fmi2_builds_results_bit_for_bit(native_fmi3_fmus: Path, model: str,
                                                                      other: bool) -> None:
    from fmpy import simulate_fmu

    kw = {**_kwargs(model), "start_values": _other_parameters(model) if other else {}}
    f2 = simulate_fmu(str(native_fmi3_fmus / f"{model}.fmu"), **kw)
    f3 = simulate_fmu(str(_fmi3(native_fmi3_fmus, model)), **kw)
    assert f2.dtype.names == f3.dtype.names and len(f2) == len(f3) > 100
    for name in f2.dtype.names:
        assert np.array_equal(f2[name], f3[name]), name
    assert np.ptp(f3[f3.dtype.names[1]]) > 0  # something moves
    if other:  # the parameters were set: not the default run
        default = simulate_fmu(str(_fmi3(native_fmi3_fmus, model)), **_kwargs(model))
        assert any(not np.array_equal(default[n], f3[n]) for n in f3.dtype.names[1:])


def _same_columns(a, b) -> None:
    assert a.status == b.status == "completed"
    assert list(a.columns) == list(b.columns) and len(a.columns) > 20
    assert np.array_equal(a.time, b.time)
    for name in a.columns:
        assert np.array_equal(np.asarray(a[name], float), np.asarray(b[name], float), equal_nan=True), name


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("fmi3", [("trajectory", "controller", "plant"), ("plant",), ("trajectory", "controller")],
                         ids=["all-fmi3", "fmi3-plant", "fmi3-trajectory-controller"])
def test_the_fmi3_native_system_and_mixed_ones_give_the_fmi2_columns_bit_for_bit(
        native_fmi3_fmus: Path, fmi3: tuple[str, ...], algorithm: str) -> None:
    from rapm_cosim.app.systems import named_system

    options = RunOptions(stop_time=0.5, algorithm=algorithm)
    ref = run(named_system("rose-ctc-native", native_fmi3_fmus, "uncertain"), options)
    res = run(named_system("rose-ctc-native-fmi3", native_fmi3_fmus, "uncertain", fmi3), options)
    _same_columns(res, ref)
    assert {c for c, path in res.fmus.items() if path.endswith("-fmi3.fmu")} == set(fmi3)
    assert np.ptp(res["plant.x"]) > 1e-3  # the loop moves the plant


def test_kept_fmi3_native_instances_are_reset_and_rerun_with_other_parameters(native_fmi3_fmus: Path) -> None:
    from rapm_cosim.app.systems import named_system
    from rapm_cosim.master.instance_cache import InstanceCache

    system = named_system("rose-ctc-native-fmi3", native_fmi3_fmus, "nominal")
    cache = InstanceCache()
    options = RunOptions(stop_time=0.2)
    other = RunOptions(stop_time=0.2, parameters={"plant.m_payload": 0.5})
    try:
        first = run(system, options, keep=cache)
        second = run(system, other, keep=cache)  # fmi3Reset, then other parameters
        third = run(system, options, keep=cache)
    finally:
        cache.close()
    assert cache.loads == 3 and cache.resets == 6
    _same_columns(first, third)
    _same_columns(first, run(named_system("rose-ctc-native", native_fmi3_fmus, "nominal"), options))
    _same_columns(second, run(named_system("rose-ctc-native", native_fmi3_fmus, "nominal"), other))
    assert not np.array_equal(first["plant.x"], second["plant.x"])


def test_the_written_fmi3_native_systems_run_and_equal_the_fmi2_ones(native_fmi3_fmus: Path) -> None:
    from rapm_cosim.app.building import write_systems
    from rapm_cosim.app.systems import named_system, native_scenarios

    written = write_systems(native_fmi3_fmus, 3, kind="native")
    names = ("rose-ctc-native-fmi3", "rose-rafsmsc-native-fmi3")
    assert [p.name for p in written] == [name + ("" if s == "nominal" else f"-{s}") + ".ssd"
                                         for name in names for s in native_scenarios()]
    path = native_fmi3_fmus / "rose-ctc-native-fmi3-disturbance.ssd"
    text = path.read_text()
    for model in ("RoseTrajectoryNative", "CtcControllerNative", "RapmPlantNative"):
        assert f'source="{model}-fmi3.fmu"' in text
    options = RunOptions(stop_time=0.3)
    _same_columns(run(path, options), run(named_system("rose-ctc-native", native_fmi3_fmus, "disturbance"), options))


def test_the_build_entry_point_writes_the_fmi3_fmus_and_systems_beside_the_fmi2_ones(
        tmp_path: Path, c_compiler, caplog: pytest.LogCaptureFixture) -> None:
    import logging

    from rapm_cosim.app.building import build_fmi3_native_fmus_and_systems

    (tmp_path / "RapmPlantNative.fmu").write_bytes(b"an FMI 2.0 build")
    with caplog.at_level(logging.INFO, logger="rapm_cosim.app.building"):
        written = build_fmi3_native_fmus_and_systems(tmp_path)
    names = [p.name for p in written]
    assert names[:len(MODELS)] == [f"{m}-fmi3.fmu" for m in MODELS]
    assert "rose-ctc-native-fmi3.ssd" in names and "rose-ctc-native-fmi3-offset.ssd" in names
    assert all(p.is_file() for p in written) and (tmp_path / "RapmPlantNative.fmu").read_bytes() == b"an FMI 2.0 build"
    assert all(p.name in caplog.text for p in written)


def test_build_native_fmu_builds_either_version_and_refuses_others(tmp_path: Path, c_compiler) -> None:
    from fmpy import read_model_description

    from rapm_cosim.build.native import NativeBuildError, build_native_fmu

    two = build_native_fmu("RoseTrajectoryNative", tmp_path, fmi_version=2)
    three = build_native_fmu("RoseTrajectoryNative", tmp_path, fmi_version=3)
    assert (two.name, three.name) == ("RoseTrajectoryNative.fmu", "RoseTrajectoryNative-fmi3.fmu")
    assert (read_model_description(str(two)).fmiVersion, read_model_description(str(three)).fmiVersion) == (
        "2.0", "3.0")
    with pytest.raises(NativeBuildError, match="fmi_version 1: the native FMUs are built for FMI 2 or 3"):
        build_native_fmu("RoseTrajectoryNative", tmp_path, fmi_version=1)


@pytest.mark.parametrize("model", MODELS)
def test_check_swap_says_the_fmi3_build_is_a_drop_in_for_the_fmi2_one(native_fmi3_fmus: Path, model: str,
                                                                       run_process) -> None:
    from rapm_cosim.app.systems import SYSTEM_TABLE

    native = [r for r in SYSTEM_TABLE if r.kind == "native" and r.fmi_version == 2]
    role = {m: c for r in native for c, m in r.models.items()}
    # no --component: A's model name is a native twin's, whose systems are the all-native ones
    holding = ", ".join(r.name for r in native if model in r.models.values())
    proc = run_process([sys.executable, "-m", "rapm_cosim", "check-swap",
                        str(native_fmi3_fmus / f"{model}.fmu"), str(_fmi3(native_fmi3_fmus, model))],
                       capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith(f"verdict: B can replace A as the {role[model]} of {holding}: ")
    assert "a drop-in" in proc.stdout.splitlines()[0] and "FMI version 2.0 (A) vs 3.0 (B)" in proc.stdout


@pytest.mark.parametrize("model", MODELS)
def test_with_binaries_removed_fmpy_compiles_the_fmi3_build_and_gets_the_same_results(
        native_fmi3_fmus: Path, tmp_path: Path, model: str, c_compiler, run_process) -> None:
    from fmpy import simulate_fmu

    if shutil.which("cmake") is None:
        pytest.fail("cmake is needed by fmpy compile")
    src = tmp_path / f"{model}-fmi3.fmu"
    with zipfile.ZipFile(_fmi3(native_fmi3_fmus, model)) as zin, \
            zipfile.ZipFile(src, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if not info.filename.startswith("binaries/"):
                zout.writestr(info, zin.read(info.filename))
    proc = run_process([sys.executable, "-m", "fmpy.cli", "compile", str(src)], capture_output=True, text=True,
                       timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    with zipfile.ZipFile(src) as zf:
        assert f"binaries/x86_64-linux/{model}.so" in zf.namelist()
    ours = simulate_fmu(str(_fmi3(native_fmi3_fmus, model)), **_kwargs(model))
    theirs = simulate_fmu(str(src), **_kwargs(model))
    forget_fmu_modules(Path(tmp_path))
    assert ours.dtype.names == theirs.dtype.names and len(ours) == len(theirs)
    for name in ours.dtype.names:
        assert np.array_equal(ours[name], theirs[name]), name


# ----------------------------------------------------------------------- the adapter


class _Plant:
    """The FMI 3.0 plant through fmpy's FMU3Slave, with its log messages collected."""

    def __init__(self, fmu: Path, unzip: Path, **instantiate) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self.slave = FMU3Slave(guid=instantiate.pop("token", self.md.guid), unzipDirectory=extract(fmu, unzip),
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="p")

        def log(env, status, category, message) -> None:
            self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

        self.slave.instantiate(logMessage=log, **instantiate)

    def get(self, *names: str) -> list[float]:
        return list(self.slave.getFloat64([self.vr[n] for n in names]))

    def start(self, t0: float = 0.0) -> None:
        self.slave.enterInitializationMode(startTime=t0, stopTime=10.0)
        self.slave.exitInitializationMode()

    def steps(self, t: float, n: int, h: float = 1e-3) -> float:
        self.slave.setFloat64([self.vr["tau_a1"], self.vr["tau_a2"]], [0.3, -0.2])
        for _ in range(n):
            self.slave.doStep(t, h)
            t += h
        return t


def test_the_independent_variable_time_is_the_fmus_time_and_cannot_be_set(native_fmi3_fmus: Path,
                                                                         tmp_path: Path) -> None:
    from fmpy.fmi1 import FMICallException

    p = _Plant(_fmi3(native_fmi3_fmus, "RapmPlantNative"), tmp_path)
    p.slave.enterInitializationMode(startTime=0.25, stopTime=1.0)
    assert p.get("time") == [0.25]
    p.slave.exitInitializationMode()
    event, terminate, early, last = p.slave.doStep(0.25, 0.125)
    assert (event, terminate, early, last) == (False, False, False, 0.375)
    x, t, vx = p.get("x", "time", "vx")  # time among other variables
    assert t == 0.375 and [x, vx] == p.get("x", "vx")
    with pytest.raises(FMICallException):
        p.slave.setFloat64([p.vr["time"]], [1.0])
    assert p.messages[-1][0] == 3 and "independent variable time: it cannot be set" in p.messages[-1][2]
    p.slave.terminate()
    p.slave.freeInstance()


def test_fmu_states_and_their_serialization_restore_the_run(native_fmi3_fmus: Path, tmp_path: Path) -> None:
    p = _Plant(_fmi3(native_fmi3_fmus, "RapmPlantNative"), tmp_path)
    p.start()
    t = p.steps(0.0, 20)
    state = p.slave.getFMUState()
    blob = p.slave.serializeFMUState(state)
    t_end = p.steps(t, 30)
    after = p.get("x", "y", "vx", "vy", "q_a1", "time")
    assert after[-1] == t_end
    p.slave.setFMUState(state)
    assert p.get("time") == [t]
    p.steps(t, 30)
    assert p.get("x", "y", "vx", "vy", "q_a1", "time") == after
    p.steps(t_end, 5)  # somewhere else, then back through the serialized state
    restored = p.slave.deserializeFMUState(blob)
    p.slave.setFMUState(restored)
    p.steps(t, 30)
    assert p.get("x", "y", "vx", "vy", "q_a1", "time") == after
    p.slave.freeFMUState(restored)
    p.slave.freeFMUState(state)
    p.slave.terminate()
    p.slave.freeInstance()


def test_the_fmus_messages_reach_the_fmi3_logger_formatted(native_fmi3_fmus: Path, tmp_path: Path) -> None:
    from fmpy.fmi1 import FMICallException

    p = _Plant(_fmi3(native_fmi3_fmus, "RapmPlantNative"), tmp_path)
    with pytest.raises(FMICallException):
        p.slave.setFloat64([p.vr["x"]], [1.0])
    assert p.messages == [(3, "logStatusError", "RapmPlantNative: fmi2SetReal: x is an output and cannot be set")]
    p.slave.setFloat64([p.vr["m_a1"]], [-1.0])
    with pytest.raises(FMICallException):
        p.start()  # a bad parameter: refused, with the FMU's words (its printf arguments formatted)
    status, category, text = p.messages[-1]
    assert (status, category) == (3, "logStatusError") and "m_a1" in text and "-1" in text, text
    assert "%" not in text
    p.slave.freeInstance()


def test_a_percent_sign_in_a_message_survives_the_printf_like_fmi2_logger(native_fmi3_fmus: Path,
                                                                         tmp_path: Path) -> None:
    from fmpy.fmi1 import FMICallException

    # the FMU doubles '%' for the FMI 2.0 logger, which formats its message: the adapter formats
    # it (vsnprintf) before logMessage, so the text arrives as the FMU wrote it
    p = _Plant(_fmi3(native_fmi3_fmus, "RapmPlantNative"), tmp_path)
    with pytest.raises(FMICallException):
        p.slave.setDebugLogging(True, ["odd%sname%d%%"])
    assert p.messages[-1][0] == 3 and "unknown log category 'odd%sname%d%%'" in p.messages[-1][2]
    p.slave.setDebugLogging(True, ["logCalls"])  # fmi3SetDebugLogging -> fmi2SetDebugLogging: call tracing on
    p.start()
    assert any(cat == "logCalls" for _s, cat, _m in p.messages)
    p.slave.freeInstance()


def test_what_the_adapter_does_not_implement_is_refused_with_a_message(native_fmi3_fmus: Path,
                                                                       tmp_path: Path) -> None:
    from fmpy.fmi1 import FMICallException

    fmu = _fmi3(native_fmi3_fmus, "RapmPlantNative")
    p = _Plant(fmu, tmp_path / "a")
    p.start()
    for call, words in ((lambda: p.slave.enterEventMode(), "fmi3EnterEventMode: not supported"),
                        (lambda: p.slave.getFloat32([p.vr["x"]]), "fmi3GetFloat32: value reference 5: this FMU has "
                                                                  "no Float32 variables"),
                        (lambda: p.slave.getInt64([0]), "no Int64 variables"),
                        (lambda: p.slave.getFloat64([p.vr["x"]], nValues=2), "nValues = 2 but nValueReferences = 1"),
                        (lambda: p.slave.getInt32([p.vr["x"]]), "x (value reference 5) is not an Integer variable")):
        with pytest.raises(FMICallException):
            call()
        assert words in p.messages[-1][2] and p.messages[-1][0] == 3
    p.slave.terminate()
    p.slave.freeInstance()
    # instantiation refused: event mode, a wrong token (the FMU's own check)
    with pytest.raises(Exception):
        _Plant(fmu, tmp_path / "b", eventModeUsed=True)
    with pytest.raises(Exception):
        _Plant(fmu, tmp_path / "c", token="{00000000-0000-0000-0000-000000000000}")


def test_instantiation_refusals_are_logged(native_fmi3_fmus: Path, tmp_path: Path) -> None:
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

    fmu = _fmi3(native_fmi3_fmus, "RapmPlantNative")
    md = read_model_description(str(fmu))
    slave = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmu, tmp_path), modelIdentifier="RapmPlantNative",
                      instanceName="p")
    seen: list[str] = []
    cb = fmi3LogMessageCallback(lambda env, status, cat, msg: seen.append(msg.decode()))
    none = (ctypes.c_uint32 * 0)()
    for token, event_mode, words in ((md.guid, True, "eventModeUsed = true, but this FMU has no event mode"),
                                     ("{wrong}", False, "GUID {wrong} does not match this binary's")):
        inst = slave.fmi3InstantiateCoSimulation(b"p", token.encode(), b"/tmp/", False, False, event_mode, False,
                                                 none, 0, None, cb, fmi3IntermediateUpdateCallback())
        assert not inst and words in seen[-1]
    inst = slave.fmi3InstantiateModelExchange(b"p", md.guid.encode(), b"/tmp/", False, False, None, cb)
    assert not inst and "fmi3InstantiateModelExchange: this FMU implements co-simulation only" in seen[-1]


# ------------------------------------------- the adapter over an FMU we did not write


@pytest.fixture(scope="module")
def feedthrough3(tmp_path_factory) -> dict[str, Path]:
    """FMI 2.0 C fixtures we did not write for the adapter, built as FMI 3.0 through it, and
    their own builds: NativeFeedthrough (``adapted``; its FMI 2.0 build ``f2``, its hand-written
    FMI 3.0 twin Native3Feedthrough ``f3``) and NativeDiscard (``discard3``; ``discard2``)."""
    from rapm_cosim.build.native import build_native_fixture

    out = tmp_path_factory.mktemp("feedthrough3")
    return {"adapted": build_through_adapter(out, FIXTURES / "native_feedthrough" / "feedthrough_cs.c",
                                        FIXTURES / "native_feedthrough_fmi3" / "modelDescription.xml", 8),
            "f3": build_fmi3_fixture(out / "f3", FIXTURES / "native3_feedthrough"),
            "f2": build_native_fixture(out / "f2", FIXTURES / "native_feedthrough", "CoSimulation"),
            "discard3": build_through_adapter(out, FIXTURES / "native_cs" / "discard_cs.c",
                                         FIXTURES / "native_cs_fmi3" / "modelDescription.xml", 5),
            "discard2": build_native_fixture(out / "d2", FIXTURES / "native_cs", "CoSimulation")}


def _alone(fmu: Path, algorithm: str, **params: float):
    return run(SystemDescription("f", (Component("f", str(fmu)),)),
               RunOptions(step_size=0.1, stop_time=1.0, algorithm=algorithm, parameters={"f.u": 0.5, **params}))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("stop_at", [1e300, 0.5, 0.45])
def test_an_fmi2_fmu_we_did_not_write_through_the_adapter_runs_as_its_fmi3_twin(
        feedthrough3: dict[str, Path], algorithm: str, stop_at: float) -> None:
    ours = _alone(feedthrough3["adapted"], algorithm, **{"f.stop_at": stop_at})
    for other in ("f3", "f2"):
        twin = _alone(feedthrough3[other], algorithm, **{"f.stop_at": stop_at})
        assert (ours.status, ours.end_time) == (twin.status, twin.end_time)
        for col in ("time", "f.y", "f.z", "f.p", "f.q"):
            assert np.array_equal(np.asarray(ours[col]), np.asarray(twin[col]), equal_nan=True), (other, col)
    if stop_at < 1:
        # the FMI 2.0 terminate request (fmi2Discard, fmi2Terminated) as FMI 3.0's terminateSimulation
        assert ours.terminated and ours.end_time == stop_at and ours.time[-1] == stop_at
        assert ours.reason is not None and f"terminateSimulation = true, lastSuccessfulTime = {stop_at!r} s" in \
            ours.reason
    else:
        assert ours.status == "completed" and ours["f.z"][-1] == pytest.approx(0.5)


def test_a_terminate_request_at_the_end_of_a_step_is_fmi3ok_and_fmpy_runs_it(feedthrough3: dict[str, Path]) -> None:
    import fmpy

    kw = {"step_size": 0.1, "stop_time": 1.0, "start_values": {"u": 0.5, "stop_at": 0.5}, "output": ["y", "z", "p"]}
    ours = fmpy.simulate_fmu(str(feedthrough3["adapted"]), **kw)
    theirs = fmpy.simulate_fmu(str(feedthrough3["f3"]), **kw)
    assert ours["time"][-1] == pytest.approx(0.5) and len(ours) == len(theirs)
    for name in ("time", "y", "z", "p"):
        assert np.array_equal(ours[name], theirs[name]), name


# ----------------------------------------------------------------- a host with no Python


@pytest.mark.parametrize("model", ["RoseTrajectoryNative", "RapmPlantNative"])
def test_ecos_runs_the_fmi3_builds_like_our_master(native_fmi3_fmus: Path, ecos, tmp_path: Path,  # noqa: F811
                                                   model: str) -> None:
    """Ecos (a C++ host with no Python) runs the FMI 3.0 build alone as the master does (its CSV
    has 6 decimals), and reads the adapter's independent variable time as its own time."""
    from test_ecos import CSV_HALF_ULP, run_ecos

    fmu = _fmi3(native_fmi3_fmus, model)
    data = run_ecos(ecos, fmu, tmp_path / "ecos", 0.05)
    n = len(data["time"])
    assert n >= 50
    ours = run(SystemDescription("f", (Component("instance", str(fmu)),)), RunOptions(step_size=1e-3, stop_time=0.05))
    np.testing.assert_allclose(data["time"], ours.time[:n], atol=1e-12)
    np.testing.assert_allclose(data["instance::time"], data["time"], atol=CSV_HALF_ULP)
    outputs = [c.split(".", 1)[1] for c in ours.columns]
    assert len(outputs) >= 6
    for name in outputs:
        np.testing.assert_allclose(data[f"instance::{name}"], ours[f"instance.{name}"][:n], atol=CSV_HALF_ULP,
                                   err_msg=name)


def _discard_run(fmu: Path, **params: object):
    system = SystemDescription("d", (Component("d", str(fmu)),))
    return run(system, RunOptions(step_size=0.25, stop_time=1.0,
                                  parameters={"d.discard_at": 0.5, **{f"d.{k}": v for k, v in params.items()}}))


@pytest.mark.parametrize("params", [{"terminated_flag": True}, {}, {"terminated_flag": True, "log_error": True},
                                    {"terminated_flag": True, "status_fails": True}],
                         ids=["terminate-request", "no-fmi2terminated", "error-logged", "status-inquiry-fails"])
def test_an_fmi2_discard_through_the_adapter_ends_the_run_as_the_fmi2_build_does(
        feedthrough3: dict[str, Path], params: dict) -> None:
    from rapm_cosim.master import CosimError

    def outcome(fmu: Path) -> tuple:
        try:
            r = _discard_run(fmu, **params)
        except CosimError as exc:
            r = exc.result  # type: ignore[attr-defined]
            return ("failed", exc.component, exc.time, list(r.time), list(r["d.y"]))
        return (r.status, r.end_time, list(r.time), list(r["d.y"]))

    ours, theirs = outcome(feedthrough3["discard3"]), outcome(feedthrough3["discard2"])
    assert ours == theirs
    if params == {"terminated_flag": True}:
        assert ours == ("terminated", 0.5, [0.0, 0.25, 0.5], [0.0, 0.25, 0.5])
    else:
        assert ours[:4] == ("failed", "d", 0.5, [0.0, 0.25])


def test_boolean_values_convert_and_the_discard_reaches_fmi3dostep(feedthrough3: dict[str, Path],
                                                                   tmp_path: Path) -> None:
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    for flag, status_fails in ((False, False), (True, False), (True, True)):
        slave = FMU3Slave(guid="{0b7c2e51-93d4-4f0a-a6e2-7d1c5b9e3f28}", modelIdentifier="NativeDiscard",
                          unzipDirectory=extract(feedthrough3["discard3"], tmp_path / f"{flag}{status_fails}"),
                          instanceName="d")
        slave.instantiate(logMessage=lambda *args: None)
        slave.setBoolean([2, 4], [flag, status_fails])
        slave.setFloat64([1], [0.5])
        assert slave.getBoolean([2, 3, 4]) == [flag, False, status_fails]  # bool <-> fmi2Boolean, both ways
        slave.enterInitializationMode(startTime=0.0, stopTime=1.0)
        slave.exitInitializationMode()
        slave.doStep(0.0, 0.25)
        assert slave.doStep(0.25, 0.25) == (False, False, False, 0.5)
        event, terminate, early, last = (ctypes.c_bool(True), ctypes.c_bool(not flag), ctypes.c_bool(True),
                                         ctypes.c_double(-1.0))
        with pytest.raises(FMICallException, match="status 2"):  # fmi3Discard
            slave.fmi3DoStep(slave.component, 0.5, 0.25, True, ctypes.byref(event), ctypes.byref(terminate),
                             ctypes.byref(early), ctypes.byref(last))
        assert (event.value, early.value, last.value) == (False, False, 0.5)
        assert terminate.value == (flag and not status_fails)
        assert slave.getFloat64([5]) == [0.5]  # time: the last successful one
        slave.terminate()
        slave.freeInstance()
