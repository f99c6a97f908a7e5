"""FMU state and calling sequences of the four pythonfmu FMUs, through fmpy's FMU2Slave directly.

Every scenario runs in a subprocess (``tests/fmi_drive.py``, which imports no rapm_cosim,
so the FMUs run their bundled copy), so that a crash of an FMU (a segmentation fault in
pythonfmu's export library) fails the test with the signal instead of killing pytest.

- FMU state is complete: save every FMU's state at t = 1 s, run to 2 s, restore and rerun:
  bit-identical; the same through serialize/deserialize, into the same instances and into
  fresh ones; a tampered serialized state changes the results (the state matters).
- Instantiate/free 30 times per FMU; two instances in one process; reset then rerun.
- Calls out of sequence: the status fmpy sees for each, the instance still usable after,
  never a crash (docs/cosimulation.md, "Calling sequences and FMU state").
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

DRIVER = Path(__file__).with_name("fmi_drive.py")
MODELS = ["RapmPlant", "RoseTrajectory", "CtcController", "RafsmscController"]


def drive(command: str, work: Path, timeout: float = 300, **args) -> dict:
    """Run ``fmi_drive.py COMMAND`` in a subprocess; a crash fails the test with its signal."""
    work.mkdir(parents=True, exist_ok=True)
    args_file, out_file = work / f"{command}.args.json", work / f"{command}.out.json"
    args_file.write_text(json.dumps(args))
    proc = subprocess.run([sys.executable, str(DRIVER), command, str(args_file), str(out_file)], cwd=work,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, (f"fmi_drive {command} exited with {proc.returncode} "
                                  f"({'killed by signal ' + str(-proc.returncode) if proc.returncode < 0 else 'error'})"
                                  f"\nstderr (tail):\n{proc.stderr[-3000:]}")
    return json.loads(out_file.read_text())


def split_parameters(scenario: str) -> dict[str, dict]:
    from rapm_cosim.app.systems import scenario_parameters

    per: dict[str, dict] = {"trajectory": {}, "controller": {}, "plant": {}}
    for key, value in scenario_parameters(scenario).items():
        comp, name = key.split(".", 1)
        per[comp][name] = value
    return per


def test_model_description_carries_the_package_version(fmu_dir):
    from fmpy import read_model_description

    import rapm_cosim

    for model in MODELS:
        md = read_model_description(str(fmu_dir / f"{model}.fmu"))
        assert md.version == rapm_cosim.__version__, model
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


# ---------------------------------------------------------------------------- FMU state
@pytest.mark.parametrize("controller", ["ctc", "rafsmsc"])
@pytest.mark.parametrize("scenario", ["noise", "uncertain"])
def test_saved_state_restores_bit_identical_results(tmp_path, fmu_dir, controller, scenario):
    params = split_parameters(scenario)
    r = drive("state", tmp_path, fmu_dir=str(fmu_dir), controller=controller, params=params,
              save_at=1000, n_steps=2000)
    first = r["first"]
    assert len(first) == 1001 and first[0][0] == 1.0 and first[-1][0] == 2.0
    assert all(math.isfinite(v) for row in first for v in row)
    # rows: t, plant x, y, torques; compared as floats from JSON (repr, exact): bit-identical
    assert r["restored"] == first, "fmi2SetFMUstate"
    assert r["deserialized_same"] == first, "fmi2DeSerializeFMUstate into the same instances"
    assert r["deserialized_fresh"] == first, "fmi2DeSerializeFMUstate into fresh instances"
    assert r["reserialized_equal"]

    # the state holds the controller's internal state, and it matters
    trajectory, ctrl, plant = (json.loads(b) for b in r["blobs"])
    assert ctrl["mode"] == plant["mode"] == "stepping" and ctrl["model"] in ("CtcController", "RafsmscController")
    internal = ctrl["component"]["internal"]
    assert set(internal["noise"]) == {"state", "inc", "has_uint32", "uinteger"}
    if controller == "rafsmsc":
        assert {"integral_es", "theta_hat", "s_prev", "sdot", "started"} <= set(internal["controller"])
        internal["controller"]["theta_hat"][0] *= 1.001
    elif scenario == "noise":
        internal["noise"]["state"] += 1
    else:  # the computed-torque law has no state of its own: perturb the plant's instead
        plant["component"]["internal"][0] += 1e-12
    blobs = [json.dumps(d) for d in (trajectory, ctrl, plant)]
    tampered = drive("resume", tmp_path, fmu_dir=str(fmu_dir), controller=controller, params=params,
                     blobs=blobs, save_at=1000, n_steps=2000)["rows"]
    assert tampered != first


# ---------------------------------------------------------------------------- lifecycles
def test_instantiate_and_free_repeatedly(tmp_path, fmu_dir):
    r = drive("repeat", tmp_path, fmu_dir=str(fmu_dir), models=MODELS, times=30, n_steps=5)
    for model, runs in r["runs"].items():
        assert len(runs) == 30
        assert runs[0] != runs[1], model  # the two cases differ
        for i, run in enumerate(runs):
            assert run == runs[i % 2], f"{model}: instance {i} differs from instance {i % 2}"
            assert all(math.isfinite(v) for row in run for v in row)


def test_two_instances_in_one_process_step_independently(tmp_path, fmu_dir):
    r = drive("two", tmp_path, fmu_dir=str(fmu_dir), models=MODELS, n_steps=200)
    for model, e in r.items():
        (a, b), (alone_a, alone_b) = e["together"], e["alone"]
        assert a != b, model
        assert a == alone_a, f"{model}: instance A stepped next to B differs from A alone"
        assert b == alone_b, f"{model}: instance B stepped next to A differs from B alone"


@pytest.mark.parametrize("controller", ["ctc", "rafsmsc"])
def test_reset_then_rerun_is_identical(tmp_path, fmu_dir, controller):
    params = split_parameters("noise")
    r = drive("reset", tmp_path, fmu_dir=str(fmu_dir), controller=controller, params=params, n_steps=300)
    assert r["second"] == r["first"]
    # fmi2Reset makes a new Python instance: the parameters are back at their defaults
    probe = r["probe"]["controller"]
    assert probe["name"] == "noise_pos" and probe["set_before_reset"] == 1e-5 and probe["after_reset"] == 0.0
    assert r["probe"]["plant"]["after_reset"] != r["probe"]["plant"]["set_before_reset"]
    assert r["defaults"] != r["first"]  # run with the defaults (no noise, plant starting at rest)


# ---------------------------------------------------------------------------- calling sequences
#: case -> the statuses fmpy sees, in the driver's order (measured; see docs/cosimulation.md): the
#: C loader returns error where pythonfmu returns fatal (the instance stays intact and can be freed)
OK3, OK4 = ["ok", "ok", "ok"], ["ok", "ok", "ok", "ok"]


def _expected(model: str) -> dict[str, dict]:
    init = OK4 if model != "RoseTrajectory" else OK3  # setup, enter, (inputs), exit
    has_inputs = model != "RoseTrajectory"
    return {
        "doStep before initialization": {"doStep": "discard", "init": init},
        "doStep in initialization mode": {"setup+enter": ["ok", "ok"], "doStep": "discard", "exit": "ok"},
        "doStep after terminate": {
            "init": init, "doStep": "ok", "terminate": "ok", "doStep after terminate": "discard",
            "setReal input after terminate": "error" if has_inputs else None,
            "getFMUstate after terminate": "ok", "terminate again": "ok", "reset": "ok", "init after reset": init},
        "setReal fixed parameter after initialization": {"init": init, "setReal fixed parameter": "error",
                                                         "parameter unchanged": True, "doStep": "ok"},
        "setReal parameter in initialization mode (allowed)": {
            "setup+enter": ["ok", "ok"], "setReal parameter in initialization": "ok", "exit": "ok"},
        "setReal on an output": {"setReal output": "error", "init": init},
        "setInteger on a Real": {"setInteger": "error", "init": init},
        "getReal unknown value reference": {"getReal": "error", "init": init},
        "exitInitializationMode without enter": {"exit": "error", "init": init},
        "enterInitializationMode twice": {"setup+enter": ["ok", "ok"], "enter again": "error", "exit": "ok"},
        "exitInitializationMode twice": {"init": init, "exit again": "error"},
        "setupExperiment after initialization": {"init": init, "setupExperiment": "error"},
        "terminate before initialization": {"terminate": "ok", "doStep": "discard"},
        "FMU state in odd modes": None,  # checked below
        "FMU state in initialization mode": {
            "setup+enter": ["ok", "ok"], "getFMUstate in initialization mode": "ok", "exit": "ok", "doStep": "ok",
            "setFMUstate (initialization state)": "ok", "doStep in the restored initialization mode": "discard",
            "exit again": "ok", "doStep again": "ok"},
        "FMU state of another model": {"init": init, "setFMUstate of another model": "error"},
        "free right after instantiate": {"freeInstance right after instantiate": "ok"},
        "free in initialization mode": {"setup+enter": ["ok", "ok"], "freeInstance in initialization mode": "ok"},
        "free after a refused call": {"exit": "error", "free": "ok"},
    }


def test_calls_out_of_sequence_get_a_non_ok_status_and_never_crash(tmp_path, fmu_dir):
    r = drive("sequences", tmp_path, fmu_dir=str(fmu_dir), models=MODELS)["results"]
    for model in MODELS:
        res, expected = r[model], _expected(model)
        assert set(res) == set(expected), model
        for label, want in expected.items():
            got = res[label]
            if want is not None:
                assert got["calls"] == want, f"{model}: {label}"
            if "after" in got:  # the instance still answers a proper sequence, and is freed
                step = "discard" if label == "terminate before initialization" else "ok"
                assert got["after"] == [step, "ok", "ok"], f"{model}: {label}"
            # every refusal is explained in the log (status error) before the status is returned
            refused = [v for v in _flatten(got["calls"]) if v in ("error", "fatal", "discard")]
            errors = [m for s, m in got["log"] if s == 3]
            assert len(errors) >= len(refused), f"{model}: {label}: {got['log']}"
            assert all("refused" in m or " at t = " in m for m in errors), f"{model}: {label}"
        odd = res["FMU state in odd modes"]["calls"]
        assert odd["getFMUstate after instantiate"] == "ok" and odd["serialize it"] > 100
        assert odd["setFMUstate (instantiated state) while stepping"] == "ok"
        assert odd["doStep after restoring an instantiated state"] == "discard"  # back in instantiated mode
        assert odd["init again"] == _expected(model)["setReal on an output"]["init"]
        assert odd["setFMUstate garbage"] == "error" and odd["doStep after refused state"] == "ok"
    # the fixed-parameter refusal names the parameter and keeps its value
    msgs = [m for _, m in r["RapmPlant"]["setReal fixed parameter after initialization"]["log"]]
    assert any("is a fixed parameter" in m and "refused, the value stays" in m for m in msgs)


def _flatten(calls: dict) -> list:
    out = []
    for v in calls.values():
        out.extend(v if isinstance(v, list) else [v])
    return out
