"""The native plant FMU RapmPlantNative (C, fmu_src/native/) against the Python plant RapmPlant.

Builds every FMU once per module (``build_all``, which includes RapmPlantNative) and the
model-exchange fixture of tests/fixtures/native_me, then checks: the modelDescription
(same ports, parameters, defaults as RapmPlant, one source of truth with the C header);
the same outputs as RapmPlant to 1e-10 m under the same inputs, alone and swapped into
the shipped systems; failures (workspace, NaN input, invalid parameters) reported with
fmi2Error and a message; FMU state save/restore and (de)serialization bit-identical;
instances, reset and calls out of sequence (in a subprocess: a crash fails the test);
and that the master checks a swapped-in model-exchange FMU as any other.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from run_helpers import run_code

from rapm_cosim.common.python_modules import forget_fmu_modules

FIXTURES = Path(__file__).parent / "fixtures"
OUTPUTS = ("x", "y", "vx", "vy", "q_a1", "q_a2", "q_a3", "q_b1", "q_b2", "q_b3")
INPUTS = ("tau_a1", "tau_a2", "tau_a3", "f_ext_x", "f_ext_y")
TOL = 1e-10  # m


# ------------------------------------------------------------------------------ helpers

class Slave:
    """One FMU instance through fmpy's FMU2Slave, with its variables by name and its log."""

    def __init__(self, fmu_path: Path, name: str = "plant") -> None:
        from fmpy import calloc, extract, free, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        md = read_model_description(str(fmu_path))
        self.md = md
        self.dir = extract(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.messages: list[tuple[int, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        cb = fmi2CallbackFunctions()
        cb.logger = self._logger
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb
        self.fmu.instantiate(callbacks=cb, loggingOn=True)

    def _log(self, env, instance, status, category, message) -> None:
        self.messages.append((status, message.decode("utf-8", "replace") if message else ""))

    def errors(self) -> str:
        return " | ".join(m for s, m in self.messages if s >= 2)

    def set(self, values: dict) -> None:
        for name, value in values.items():
            if self.type[name] == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(value)])
            elif self.type[name] == "Boolean":
                self.fmu.setBoolean([self.vr[name]], [bool(value)])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])

    def outputs(self) -> list[float]:
        return self.fmu.getReal([self.vr[o] for o in OUTPUTS])

    def initialize(self, params: dict | None = None) -> list[float]:
        """Parameters, setupExperiment, initialization mode; returns the outputs read in it."""
        self.set(params or {})
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        out = self.outputs()
        self.fmu.exitInitializationMode()
        return out

    def run(self, inputs, t0: float, n: int, h: float = 1e-3) -> np.ndarray:
        """n steps from t0 with inputs(t) -> 5 values; returns the outputs after each step."""
        ins = [self.vr[n_] for n_ in INPUTS]
        outs = [self.vr[o] for o in OUTPUTS]
        rows = []
        for k in range(n):
            t = t0 + k * h
            self.fmu.setReal(ins, inputs(t))
            self.fmu.doStep(t, h)
            rows.append(self.fmu.getReal(outs))
        return np.array(rows)

    def close(self) -> None:
        from fmpy.fmi1 import FMICallException

        with contextlib.suppress(FMICallException):
            self.fmu.terminate()
        self.fmu.freeInstance()
        forget_fmu_modules(Path(self.dir))
        shutil.rmtree(self.dir, ignore_errors=True)




def torques(amp: float, force: float):
    """Sinusoidal torques on the three actuators plus an external force, as functions of t."""
    def inputs(t: float) -> list[float]:
        return [amp * math.sin(2 * math.pi * t), amp * math.sin(2 * math.pi * 1.3 * t + 1.0),
                amp * math.cos(2 * math.pi * 0.7 * t), force * math.sin(3 * t), -force * math.cos(2 * t)]
    return inputs


def plant_values(scenario: str) -> dict:
    from rapm_cosim.app.systems import scenario_parameters

    return {k.split(".", 1)[1]: v for k, v in scenario_parameters(scenario).items() if k.startswith("plant.")}


#: the uncertain plant (masses and inertias x1.3, payload, friction), the disturbance
#: scenario's force profile, 3 RK4 substeps
UNCERTAIN_DISTURBED = {**plant_values("uncertain"),
                       **{k: v for k, v in plant_values("disturbance").items() if k.startswith("dist_")},
                       "substeps": 3}


# ------------------------------------------------------------------------------ fixtures

@pytest.fixture(scope="module")
def fmus(fmu_dir):
    return fmu_dir  # built once per session (tests/conftest.py)


@pytest.fixture(scope="module")
def native(fmus):
    return fmus / "RapmPlantNative.fmu"


@pytest.fixture(scope="module")
def me_fmu(tmp_path_factory):
    from rapm_cosim.build.native import build_model_exchange_fixture

    return build_model_exchange_fixture(tmp_path_factory.mktemp("me"), Path(__file__).parent / "fixtures" / "native_me")





# ------------------------------------------------------------------------ generated files

def test_generated_header_is_the_interface():
    from rapm_cosim.build.native import generate_header
    from rapm_cosim.fmu.interface import PLANT

    header = generate_header(PLANT, "{guid}")
    vrs = dict(re.findall(r"#define VR_(\w+) (\d+)", header))
    assert list(vrs) == [v.name for v in PLANT.variables]
    assert [int(x) for x in vrs.values()] == list(range(len(PLANT.variables)))
    starts = re.search(r"RAPM_REAL_START\[RAPM_NVARS\] = \{(.*?)\};", header, re.S).group(1)
    hexes = re.findall(r"(-?0x[0-9a-f.p+-]+|-?0x0\.0p\+0)", starts)
    reals = [float.fromhex(x) for x in hexes]
    assert reals == [float(v.start) if v.type == "Real" else 0.0 for v in PLANT.variables]


def test_native_fmu_validates_and_declares_the_plant_interface(fmus, native):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(native)) == []
    nat = read_model_description(str(native))
    py = read_model_description(str(fmus / "RapmPlant.fmu"))
    assert nat.modelName == nat.coSimulation.modelIdentifier == "RapmPlantNative"
    assert nat.guid != py.guid
    assert nat.modelExchange is None
    key = lambda v: (v.name, v.valueReference, v.causality, v.variability, v.type, v.unit,  # noqa: E731
                     None if v.start is None else float(v.start))
    assert [key(v) for v in nat.modelVariables] == [key(v) for v in py.modelVariables]
    assert [(u.variable.name, u.dependencies) for u in nat.outputs] == [(u.variable.name, []) for u in py.outputs]
    assert ([(u.variable.name, sorted(d.name for d in u.dependencies)) for u in nat.initialUnknowns]
            == [(u.variable.name, sorted(d.name for d in u.dependencies)) for u in py.initialUnknowns])
    assert {u.name for u in nat.unitDefinitions} == {u.name for u in py.unitDefinitions}
    de_n, de_p = nat.defaultExperiment, py.defaultExperiment
    assert (float(de_n.startTime), float(de_n.stopTime), float(de_n.stepSize)) == (
        float(de_p.startTime), float(de_p.stopTime), float(de_p.stepSize))
    cs = nat.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and not cs.needsExecutionTool
    with zipfile.ZipFile(native) as zf:
        names = set(zf.namelist())
        header = zf.read("sources/rapm_plant_native_vars.h").decode()
    assert "binaries/linux64/RapmPlantNative.so" in names
    # the value references compiled in are those of the modelDescription
    assert dict(re.findall(r"#define VR_(\w+) (\d+)", header)) == {
        v.name: str(v.valueReference) for v in nat.modelVariables}
    assert f'#define RAPM_GUID "{nat.guid}"' in header


def test_build_errors_name_the_compiler_command(tmp_path, monkeypatch, c_compiler):
    from rapm_cosim.build.native import NativeBuildError, build_native_plant

    bad = tmp_path / "broken.c"
    bad.write_text("int main(void) { return this_is_not_c }\n")
    with pytest.raises(NativeBuildError, match=r"^RapmPlantNative\.so: 2 problem\(s\):\n  - compilation failed \(exit 1\)") as err:
        build_native_plant(tmp_path / "out", source=bad)
    text = str(err.value)
    assert "compilation failed" in text and "-std=c99" in text and "broken.c" in text
    assert "this_is_not_c" in text  # the compiler's stderr
    assert not (tmp_path / "out" / "RapmPlantNative.fmu").exists()
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(NativeBuildError, match="cannot run the C compiler.*no-such-cc"):
        build_native_plant(tmp_path / "out")


# --------------------------------------------------------------- equality with RapmPlant

@pytest.mark.parametrize("params,amp,force,steps", [
    (UNCERTAIN_DISTURBED, 0.3, 0.2, 3000),
    ({}, 0.05, 0.05, 2000),
    ({"mode_1": -1, "mode_2": -1, "mode_3": -1, "vx0": 0.05}, 0.05, 0.05, 2000),
    ({"mode_2": -1, "fc_1": 0.05, "fv_2": 0.03, "m_payload": 0.3, "substeps": 2}, 0.1, 0.05, 2000),
], ids=["uncertain+disturbance+substeps3", "nominal", "modes-1", "mixed"])
def test_native_equals_python_plant_under_the_same_inputs(fmus, native, params, amp, force, steps):
    results, initial = {}, {}
    for model, path in (("python", fmus / "RapmPlant.fmu"), ("native", native)):
        s = Slave(path)
        try:
            initial[model] = s.initialize(params)
            results[model] = s.run(torques(amp, force), 0.0, steps)
        finally:
            s.close()
    assert initial["native"] == initial["python"]
    diff = np.abs(results["native"] - results["python"])
    print(f"max |native - python| over {steps} steps: x, y {diff[:, :2].max():.3g} m, "
          f"v {diff[:, 2:4].max():.3g} m/s, q {diff[:, 4:].max():.3g} rad; "
          f"bit-identical: {np.array_equal(results['native'], results['python'])}")
    assert diff[:, :2].max() <= TOL
    assert diff[:, 2:4].max() <= TOL and diff[:, 4:].max() <= 1e-9
    moved = np.ptp(results["python"][:, 0]) + np.ptp(results["python"][:, 1])
    assert moved > 1e-3  # the inputs did move the plant


@pytest.mark.parametrize("system", ["rose-ctc", "rose-rafsmsc"])
@pytest.mark.parametrize("scenario", ["uncertain", "disturbance"])
def test_native_plant_swapped_into_the_shipped_systems(tmp_path, fmus, native, system, scenario):
    code_p, py = run_code(system, tmp_path / "py", fmus, scenario=scenario)
    code_n, nat = run_code(system, tmp_path / "nat", fmus, scenario=scenario, fmus={"plant": str(native)})
    assert code_p == code_n == 0
    assert len(nat["time"]) == len(py["time"]) == 6284
    worst = {n: float(np.max(np.abs(nat[n] - py[n]))) for n in ("plant.x", "plant.y", "plant.vx", "plant.vy")}
    print(system, scenario, worst)
    assert worst["plant.x"] <= TOL and worst["plant.y"] <= TOL
    metrics = json.loads((tmp_path / "nat" / "metrics.json").read_text())
    # every FMU the run used, the swapped one included (not only the swaps)
    assert metrics["completed"] is True and metrics["fmus"] == {
        "trajectory": str((fmus / "RoseTrajectory.fmu").resolve()),
        "controller": str((fmus / f"{SYSTEM_CONTROLLERS[system]}.fmu").resolve()),
        "plant": str(native.resolve())}


SYSTEM_CONTROLLERS = {"rose-ctc": "CtcController", "rose-rafsmsc": "RafsmscController"}


# ---------------------------------------------------------------------------- failures

@pytest.mark.parametrize("tau,step,reason", [
    (5.0, 231, "distance to the base 0.48801 m > l_a + l_b = 0.488 m"),  # an RK4 stage leaves the workspace
    (1.0, 517, "(serial singularity)"),  # only the pose at the end of the step is singular
])
def test_leaving_the_workspace_is_an_error_with_the_chain_and_pose(native, tau, step, reason):
    from fmpy.fmi1 import FMICallException

    s = Slave(native)
    try:
        s.initialize()
        before, k = None, 0
        with pytest.raises(FMICallException, match=r"^fmi2DoStep failed with status 3 \(error\)\.$") as exc:
            for k in range(5000):
                before = s.outputs()
                s.fmu.setReal([s.vr["tau_a1"]], [tau])
                s.fmu.doStep(k * 1e-3, 1e-3)
        assert exc.value.status == 3  # fmi2Error
        assert k == step
        msg = s.errors()
        assert re.search(r"RapmPlantNative at t = [0-9.]+ s: chain 2 cannot reach P = \(", msg), msg
        assert reason in msg
        # the state (all outputs) stays at the start of the failed step, also when only the
        # end pose is bad (the Python plant commits the new x, y, vx, vy in that case)
        assert s.outputs() == before
        assert s.fmu.getRealStatus(2) == pytest.approx(step * 1e-3)  # fmi2LastSuccessfulTime
        with pytest.raises(FMICallException, match=r"^fmi2DoStep failed with status 3 \(error\)\.$"):  # no further step in the error state
            s.fmu.doStep(1.0, 1e-3)
        assert "not allowed in state 'error'" in s.messages[-1][1]
    finally:
        s.close()


def test_master_reports_the_native_plant_leaving_its_workspace(tmp_path, fmus, native, rogue_fmu):
    code_n, nat = run_code("rose-ctc", tmp_path / "n", fmus, fmus={"controller": str(rogue_fmu), "plant": str(native)},
                       params={"controller.tau": "5.0"})
    assert code_n == 1
    metrics = json.loads((tmp_path / "n" / "metrics.json").read_text())
    assert metrics["completed"] is False
    err = metrics["error"]
    assert "plant" in err and "cannot reach" in err and "RapmPlantNative" in err and "fmi2DoStep" in err
    assert 10 < len(nat["time"]) < 6284 and np.all(np.isfinite(nat["plant.x"]))
    code_p, py = run_code("rose-ctc", tmp_path / "p", fmus, fmus={"controller": str(rogue_fmu)},
                      params={"controller.tau": "5.0"})
    assert code_p == 1
    assert len(py["time"]) == len(nat["time"])  # the same failing step
    assert np.max(np.abs(py["plant.x"] - nat["plant.x"])) <= TOL


def test_nan_torque_is_an_error_naming_the_input(tmp_path, fmus, native, rogue_fmu):
    out = tmp_path / "nan"
    code, partial = run_code("rose-ctc", out, fmus, fmus={"controller": str(rogue_fmu), "plant": str(native)},
                         params={"controller.nan_at": "0.05"})
    assert code == 1
    err = json.loads((out / "metrics.json").read_text())["error"]
    assert "plant" in err and "input tau_a1 = nan is not finite" in err and "t = 0.05 s" in err
    assert len(partial["time"]) == 50 and partial["time"][-1] == pytest.approx(0.049)
    # directly: f_ext too, and the step is refused with fmi2Error
    from fmpy.fmi1 import FMICallException

    s = Slave(native)
    try:
        s.initialize()
        s.set({"f_ext_y": math.inf})
        with pytest.raises(FMICallException, match=r"^fmi2DoStep failed with status 3 \(error\)\.$") as exc:
            s.fmu.doStep(0.0, 1e-3)
        assert exc.value.status == 3 and "input f_ext_y = inf is not finite" in s.errors()
    finally:
        s.close()


@pytest.mark.parametrize("name,value,words", [
    ("mode_1", 0, "mode_1 = 0 is invalid: expected +1 or -1"),
    ("mode_3", 2, "mode_3 = 2"),
    ("m_a1", 0.0, "m_a1 = 0 is invalid: expected a finite number > 0"),
    ("l_b2", -0.1, "l_b2 = -0.1"),
    ("I_a3", 0.0, "I_a3 = 0"),
    ("lc_a1", 0.3, "lc_a1 = 0.3 is invalid: expected a distance within the link, 0 <= lc <= l = 0.244"),
    ("lc_b1", -0.01, "lc_b1 = -0.01"),
    ("substeps", 0, "substeps = 0 is invalid: expected an integer from 1 to MAX_SUBSTEPS"),
    ("substeps", 10_001, "substeps = 10001 is invalid: expected an integer from 1 to MAX_SUBSTEPS = 10000"),
    ("substeps", 2_000_000_000, "MAX_SUBSTEPS = 10000"),
    ("fc_2", -0.1, "fc_2 = -0.1 is invalid: expected a finite number >= 0"),
    ("fv_3", -1.0, "fv_3 = -1"),
    ("m_payload", -1.0, "m_payload = -1"),
    ("base_x1", math.nan, "base_x1 = nan"),
    ("dist_sine_freq", -1.0, "dist_sine_freq = -1 is invalid: expected a number >= 0"),
    ("x0", math.nan, "x0 = nan"),
    ("x0", 5.0, "x0, y0: the initial pose is not reachable: chain 1 cannot reach"),
])
def test_invalid_parameters_fail_at_exit_initialization_naming_the_parameter(native, name, value, words):
    from fmpy.fmi1 import FMICallException

    s = Slave(native)
    try:
        s.set({name: value})
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()  # a warning, not an error: parameters may still change
        with pytest.raises(FMICallException, match=r"^fmi2ExitInitializationMode failed with status 3 \(error\)\.$") as exc:
            s.fmu.exitInitializationMode()
        assert exc.value.status == 3
        assert words in s.errors(), s.errors()
    finally:
        s.close()


def test_initial_outputs_follow_the_parameters_in_initialization_mode(fmus, native):
    outs = {}
    for model, path in (("python", fmus / "RapmPlant.fmu"), ("native", native)):
        s = Slave(path)
        try:
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
            first = s.outputs()
            s.set({"x0": 0.31, "y0": 0.24, "vx0": 0.1, "mode_2": -1})
            outs[model] = (first, s.outputs())
            s.fmu.exitInitializationMode()
        finally:
            s.close()
    assert outs["native"] == outs["python"]
    assert outs["native"][1][:3] == [0.31, 0.24, 0.1]


# ------------------------------------------------------------------------------ FMU state

def test_fmu_state_restore_and_serialization_are_bit_identical(native):
    inputs = torques(0.3, 0.2)
    s = Slave(native, "a")
    other = Slave(native, "b")
    try:
        s.initialize(UNCERTAIN_DISTURBED)
        s.run(inputs, 0.0, 1000)  # to t = 1 s
        state = s.fmu.getFMUstate()
        blob = s.fmu.serializeFMUstate(state)
        first = s.run(inputs, 1.0, 1000)  # to t = 2 s
        s.fmu.setFMUstate(state)
        again = s.run(inputs, 1.0, 1000)
        assert np.array_equal(first, again)
        # serialized: restored in another, freshly instantiated instance
        restored = other.fmu.deSerializeFMUstate(blob)
        assert other.fmu.serializeFMUstate(restored) == blob
        other.fmu.setFMUstate(restored)
        assert other.fmu.getRealStatus(2) == pytest.approx(1.0)  # fmi2LastSuccessfulTime
        third = other.run(inputs, 1.0, 1000)
        assert np.array_equal(first, third)
        # the parameters travel with the state
        assert other.fmu.getInteger([other.vr["substeps"]]) == [3]
        other.fmu.freeFMUstate(restored)
        s.fmu.freeFMUstate(state)
        # a state saved in the error state restores the error, and a good one recovers
        good = s.fmu.getFMUstate()
        from fmpy.fmi1 import FMICallException

        s.set({"tau_a1": math.nan})
        with pytest.raises(FMICallException, match=r"^fmi2DoStep failed with status 3 \(error\)\.$"):
            s.fmu.doStep(2.0, 1e-3)
        s.fmu.setFMUstate(good)
        s.set({"tau_a1": 0.0})
        s.fmu.doStep(2.0, 1e-3)
        s.fmu.freeFMUstate(good)
    finally:
        s.close()
        other.close()


# ---------------------------------------------------- instances and calls out of sequence

def test_instances_reset_and_calls_out_of_sequence_in_a_subprocess(native):
    proc = subprocess.run([sys.executable, str(FIXTURES / "native_calls.py"), str(native)],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, f"the driver died (crash?): rc {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    msgs = r.pop("messages")
    for key in ("instantiate_free_50_same_result", "two_instances_equal_alone", "two_instances_differ",
                "defaults_after_reset", "rerun_after_reset_identical", "m_a1_unchanged",
                "instantiate_wrong_guid_is_null", "instantiate_model_exchange_is_null",
                "instantiate_null_name_is_null", "instantiate_null_callbacks_is_null"):
        assert r.pop(key) is True, key
    ok = ("reset", "setupExperiment", "enterInit", "setReal_parameter_in_init", "exitInit", "setReal_input",
          "doStep_after_bad_calls", "freeFMUstate_of_null_state", "terminate", "getReal_after_terminate",
          "reset_after_terminate", "enterInit_invalid_parameter", "getReal_in_error", "reset_in_error",
          "doStep_after_error_reset")
    for key in ok:
        assert r.pop(key) == 0, key
    assert r.pop("getStatus_doStep") == 2  # discard: no asynchronous step
    assert r.pop("lastSuccessfulTime") == pytest.approx(1e-3)
    assert r.pop("terminated_flag") is False
    # every other call was out of sequence or invalid: fmi2Error
    assert r and all(v == 3 for v in r.values()), {k: v for k, v in r.items() if v != 3}
    assert "fmi2DoStep is not allowed in state 'instantiated'" in msgs["doStep_before_init"]
    assert "not allowed in state 'step complete'" in msgs["exitInit_twice"]
    assert "parameter m_a1 is fixed" in msgs["setReal_parameter_after_init"]
    assert "not allowed in state 'terminated'" in msgs["doStep_after_terminate"]
    assert "mode_2 = 0 is invalid" in msgs["exitInit_invalid_parameter"]
    assert "GUID {wrong} does not match" in msgs["instantiate_wrong_guid"]
    assert "co-simulation only" in msgs["instantiate_model_exchange"]


# ------------------------------------------------------------------ model-exchange FMUs

def test_model_exchange_fixture_is_a_working_me_fmu(me_fmu):
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(me_fmu)) == []
    md = read_model_description(str(me_fmu))
    assert md.modelExchange is not None and md.coSimulation is None
    res = simulate_fmu(str(me_fmu), stop_time=1.0, output_interval=0.1)  # fmpy integrates it
    assert res["x"][-1] == pytest.approx(math.exp(-1.0), rel=1e-3)


def test_master_takes_a_model_exchange_fmu_and_checks_it_as_any_other(tmp_path, fmus, me_fmu):
    """A model-exchange FMU is integrated by the master (tests/test_fmu_kinds.py): swapped in
    for the plant, it is refused for the variables it lacks, before starting, not for its kind."""
    from rapm_cosim.app.runs import run_system
    from rapm_cosim.master import SystemValidationError

    out = tmp_path / "me"
    with pytest.raises(SystemValidationError) as refused:
        run_system("rose-ctc", out, fmu_dir=fmus, fmus={"plant": str(me_fmu)})
    assert "model-exchange" not in str(refused.value)
    assert "plant has no variable" in str(refused.value)
    assert not (out / "results.csv").exists()  # refused before starting
