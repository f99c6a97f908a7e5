"""Build the FMUs, co-simulate the shipped systems with the fmpy master, compare with the
in-process runner; failures of the plant and of a swapped-in controller."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from run_helpers import run_code

from rapm_cosim.app.api import simulate

FIXTURES = Path(__file__).parent / "fixtures"





def test_every_fmu_validates(fmu_dir):
    from fmpy.validation import validate_fmu

    for fmu in sorted(fmu_dir.glob("*.fmu")):
        assert validate_fmu(str(fmu)) == [], fmu.name


def test_model_description_declares_units_dependencies_and_experiment(fmu_dir):
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / "RapmPlant.fmu"))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["tau_a1"].unit == "N.m" and by_name["vx"].unit == "m/s" and by_name["I_a1"].unit == "kg.m2"
    assert all(u.dependencies == [] for u in md.outputs)  # the plant's outputs are its state
    assert md.coSimulation.canGetAndSetFMUstate and not md.coSimulation.needsExecutionTool
    assert md.defaultExperiment.stepSize == "0.001" or float(md.defaultExperiment.stepSize) == 1e-3
    ctrl = read_model_description(str(fmu_dir / "RafsmscController.fmu"))
    names = {v.name for v in ctrl.modelVariables}
    for out in ctrl.outputs:
        assert {d.name for d in out.dependencies} == {"x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d",
                                                      "ax_d", "ay_d"}
    assert {"R_x", "A_x", "rho", "delta_r", "gamma", "m_a1", "h", "noise_seed"} <= names


@pytest.mark.parametrize("system,controller", [("rose-ctc", "ctc"), ("rose-rafsmsc", "rafsmsc")])
@pytest.mark.parametrize("scenario", ["uncertain", "offset", "noise", "disturbance"])
def test_cosimulation_equals_the_in_process_loop(tmp_path, fmu_dir, system, controller, scenario):
    code, cosim = run_code(system, tmp_path / "cosim", fmu_dir, scenario=scenario)
    assert code == 0
    inproc = simulate(controller, scenario, tmp_path / "inproc")
    ref = inproc.results
    assert len(cosim["time"]) == len(ref["time"]) == 6284
    np.testing.assert_array_equal(cosim["time"], ref["time"])
    for name in ("plant.x", "plant.y"):
        assert np.max(np.abs(cosim[name] - ref[name])) <= 1e-9, name
    err = np.abs(cosim["controller.tau_a1"][:-1] - ref["controller.tau_a1"][:-1])
    assert np.max(err) <= 1e-6
    metrics = json.loads((tmp_path / "cosim" / "metrics.json").read_text())
    assert metrics["completed"] is True and metrics["rms_e"] == pytest.approx(inproc.info["rms_e"], rel=1e-6)


def test_jacobi_delays_the_torques_by_one_step(tmp_path, fmu_dir):
    code, jac = run_code("rose-ctc", tmp_path / "j", fmu_dir, scenario="uncertain", algorithm="jacobi",
                     stop_time=0.5)
    assert code == 0
    result = simulate("ctc", "uncertain", stop_time=0.5, algorithm="jacobi").results
    for name in ("plant.x", "plant.y"):
        assert np.max(np.abs(jac[name] - result[name])) <= 1e-9
    assert [jac[f"controller.tau_a{i}"][0] for i in (1, 2, 3)] == [0.0, 0.0, 0.0]


def test_plant_leaving_its_workspace_stops_the_run_with_the_reason(tmp_path, fmu_dir, rogue_fmu):
    out = tmp_path / "ws"
    code, partial = run_code("rose-ctc", out, fmu_dir, fmus={"controller": str(rogue_fmu)},
                         params={"controller.tau": "5.0"})
    assert code == 1
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False
    assert "plant" in metrics["error"] and "cannot reach" in metrics["error"]
    assert 10 < len(partial["time"]) < 6284
    assert np.all(np.isfinite(partial["plant.x"]))


def test_swapped_controller_emitting_nan_is_reported(tmp_path, fmu_dir, rogue_fmu):
    out = tmp_path / "nan"
    code, partial = run_code("rose-ctc", out, fmu_dir, fmus={"controller": str(rogue_fmu)},
                         params={"controller.nan_at": "0.05"})
    assert code == 1
    err = json.loads((out / "metrics.json").read_text())["error"]
    assert "plant" in err and "tau_a" in err and "not finite" in err
    assert "0.05" in err
    # every row before the failing step is kept, at full precision
    assert len(partial["time"]) == 50
    assert partial["time"][-1] == pytest.approx(0.049)


def test_run_validates_before_starting(tmp_path, fmu_dir):
    code, res = run_code("rose-ctc", tmp_path / "bad", fmu_dir, params={"plant.no_such": "1", "controller.kp_x": "x"})
    assert code == 2 and res is None


def test_master_runs_the_written_ssd(tmp_path, fmu_dir):
    from rapm_cosim.app.systems import write_shipped_ssd

    ssd = write_shipped_ssd("rose-rafsmsc", fmu_dir)
    code, res = run_code(str(ssd), tmp_path / "ssd", fmu_dir, stop_time=0.2, scenario="offset")
    assert code == 0
    ref = simulate("rafsmsc", "offset", stop_time=0.2).results
    assert np.max(np.abs(res["plant.x"] - ref["plant.x"])) <= 1e-9
    assert math.isnan(res["controller.tau_a1"][-1])


def test_an_unconnected_input_warns_unless_it_is_bound(fmu_dir):
    import warnings

    from rapm_cosim.app.systems import named_system
    from rapm_cosim.master import CosimWarning, RunOptions, check_system

    system = named_system("rose-ctc", fmu_dir)  # binds plant.f_ext_x, f_ext_y to 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CosimWarning)
        check_system(system, RunOptions())
    assert not [w for w in caught if "unconnected" in str(w.message)]
    import dataclasses

    plant = system.component("plant")
    bindings = tuple(dataclasses.replace(b, parameters=tuple(p for p in b.parameters if not p.name.startswith("f_ext")))
                     for b in plant.parameter_bindings)
    bare = dataclasses.replace(system, components=tuple(
        dataclasses.replace(c, parameter_bindings=bindings) if c.name == "plant" else c for c in system.components))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CosimWarning)
        check_system(bare, RunOptions())
    assert any("unconnected inputs of 'plant'" in str(w.message) and "f_ext_x" in str(w.message) for w in caught)
