"""One run: RunSpec, the one parameter chain, execute on both backends, the one Outcome type.

The chain's layers are checked against the values the three former chains gave
(sim/runner's ``_components``, study/execute's ``_component_parameters`` and the overrides
of its FMU runs): interface defaults, scenario, controller variant, user values, and in
process the settings ``step`` and ``substeps``.
"""

from __future__ import annotations

import json

import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control.registry import CONTROLLERS, default_gain_parameters
from rapm_cosim.execution import ErrorRecord, Outcome, RunSettings, RunSpec, execute, resolve_parameters
from rapm_cosim.fmu import objects
from rapm_cosim.fmu.interface import PLANT, RAFSMSC, TRAJECTORY
from rapm_cosim.master import CosimError
from rapm_cosim.model.disturbance import ForceProfile
from rapm_cosim.sim.scenarios import SCENARIOS, Scenario, scenario_parameters

#: a user value over a scenario value (m_payload), over a variant gain (R_x of rafsmsc-nosync),
#: and over a default (the trajectory's omega, which moves the scenario's initial state)
USER = {"plant.m_payload": 0.7, "controller.R_x": 3.0, "trajectory.omega": 0.9}


def _spec(backend: str, **settings):
    return RunSpec("rafsmsc-nosync", "noise", USER, RunSettings(controller="rafsmsc-nosync", **settings),
                   backend=backend)


def _former_chain(step: float, substeps: int) -> dict[str, dict]:
    """What sim/runner._components and study/execute._component_parameters built."""
    trajectory = {**TRAJECTORY.defaults(), "omega": 0.9}
    sc: dict[str, dict] = {"plant": {}, "controller": {}}
    for key, value in scenario_parameters("noise", objects.trajectory(trajectory)).items():
        comp, _, var = key.partition(".")
        sc[comp][var] = value
    plant = {**PLANT.defaults(), **sc["plant"], "substeps": substeps, "m_payload": 0.7}
    controller = {**RAFSMSC.defaults(), **default_gain_parameters("rafsmsc-nosync"), **sc["controller"],
                  "R_x": 3.0, "h": step}
    return {"plant": plant, "controller": controller, "trajectory": trajectory}


def test_the_in_process_parameters_are_those_of_the_former_chains():
    resolved = resolve_parameters(_spec("inprocess", step=2e-3, substeps=3))
    want = _former_chain(2e-3, 3)
    for comp in ("plant", "controller", "trajectory"):
        assert resolved.component(comp) == want[comp], comp
    ctrl = resolved.component("controller")
    assert ctrl["R_x"] == 3.0 and ctrl["R_y"] == 0.0           # user over variant; the variant over the default
    assert ctrl["noise_pos"] == SCENARIOS["noise"].noise.std_pos > 0  # the scenario over the default
    assert resolved.component("plant")["m_payload"] == 0.7       # user over the scenario


def test_both_backends_resolve_the_same_overrides():
    """The co-simulation passes layers 2-4 to the master: the in-process overrides less its settings."""
    inproc = resolve_parameters(_spec("inprocess", step=1e-3, substeps=1))
    cosim = resolve_parameters(_spec("cosim", step=1e-3))
    assert cosim.defaults == {}
    assert {k: v for k, v in inproc.overrides.items() if k not in ("controller.h", "plant.substeps")} \
        == dict(cosim.overrides)
    # and what the former study FMU runs passed as overrides
    former = scenario_parameters("noise", objects.trajectory({**TRAJECTORY.defaults(), "omega": 0.9}))
    former.update({f"controller.{k}": v for k, v in CONTROLLERS["rafsmsc-nosync"][1].items()})
    former.update(USER)
    assert dict(cosim.overrides) == former


def test_a_system_that_binds_its_scenario_gets_only_the_users_values():
    spec = RunSpec("system.ssd", "noise", {"plant.m_payload": 0.2}, RunSettings(bind_scenario=False))
    assert dict(resolve_parameters(spec).overrides) == {"plant.m_payload": 0.2}


def test_in_process_names_and_text_values_are_checked():
    with pytest.raises(ParameterError, match="a parameter of plant"):
        resolve_parameters(RunSpec("ctc", "nominal", {"plant.m_paylod": 1.0}, backend="inprocess"))
    with pytest.raises(ParameterError, match="pass step=<value> instead"):
        resolve_parameters(RunSpec("ctc", "nominal", {"controller.h": 1e-3}, backend="inprocess"))
    resolved = resolve_parameters(RunSpec("ctc", "nominal", {"controller.tau_max": "80"}, backend="inprocess"))
    assert resolved.component("controller")["tau_max"] == 80.0
    with pytest.raises(ParameterError, match="backend"):
        RunSpec("ctc", backend="fmu")  # type: ignore[arg-type]


# ----------------------------------------------------------------------- the outcome


@pytest.fixture
def shove(monkeypatch):
    """A scenario whose push drives the plant out of its workspace (the run fails at ~0.2 s)."""
    monkeypatch.setitem(SCENARIOS, "shove", Scenario("shove", "a 300 N push", disturbance=ForceProfile(
        pulse_fx=300.0, pulse_start=0.1, pulse_duration=1.0)))
    return "shove"


def test_a_failing_in_process_run_has_an_error_record_from_the_loop(tmp_path, shove):
    out = tmp_path / "run"
    outcome = execute(RunSpec("ctc", shove, {}, RunSettings(stop_time=1.0, step=1e-3, out=out), backend="inprocess"))
    assert outcome.status == "failed" and not outcome.completed
    err = outcome.error
    assert err is not None and (err.phase, err.component, err.function) == ("step", "plant", None)
    assert err.time == pytest.approx(float(outcome.results.time[-1]))   # the failing step's time
    assert "cannot reach" in err.message
    doc = json.loads((out / "metrics.json").read_text())
    assert doc == outcome.to_json()                                      # metrics.json is the outcome
    assert doc["error"] == str(err) and doc["error_component"] == "plant" and doc["error_time"] == err.time
    assert Outcome.from_json(doc).to_json() == doc
    assert Outcome.from_json(doc).error == err


def test_metrics_json_of_a_completed_run_round_trips(tmp_path):
    out = tmp_path / "ok"
    outcome = execute(RunSpec("rafsmsc", "uncertain", {"trajectory.omega": 1.1},
                              RunSettings(stop_time=0.05, step=1e-3, substeps=1, out=out), backend="inprocess"))
    doc = json.loads((out / "metrics.json").read_text())
    assert outcome.completed and outcome.error is None and "error" not in doc
    assert doc == outcome.to_json() == Outcome.from_json(doc).to_json()
    assert doc["controller"] == "rafsmsc" and doc["runner"] == "in-process" and doc["params"] == {
        "trajectory.omega": 1.1}
    assert doc["units"]["rms_e"] == "m" and outcome.metrics is not None and doc["rms_e"] == outcome.metrics.rms_e


def test_a_study_row_and_its_runs_jsonl_line_carry_the_error_record(shove):
    from rapm_cosim.study.execute import InProcessBase
    from rapm_cosim.study.execute import execute as run_variation
    from rapm_cosim.study.spec import ControllerSpec, Variation

    v = Variation(0, ControllerSpec("ctc", "ctc"), shove, 0, {})
    row = run_variation(InProcessBase(), None, v, "key", 1.0)
    line = json.loads(json.dumps(row))                # the row as runs.jsonl holds it
    record = ErrorRecord.from_json(line)
    assert row["status"] == "failed" and record is not None
    assert (record.phase, record.component) == ("step", "plant") and record.time == row["error_time"] > 0.1
    assert row["error"] == str(record) and row["error"].startswith("plant failed at t = ")
    ok = run_variation(InProcessBase(), None, Variation(1, ControllerSpec("ctc", "ctc"), "nominal", 0, {}), "k", 0.05)
    assert ok["status"] == "ok" and ErrorRecord.from_json(ok) is None


def test_an_fmu_error_record_is_made_of_the_cosim_errors_fields():
    exc = CosimError("plant", 0.25, "fmi2DoStep", "error", "Fatal py exception encountered: [doStep]\n"
                     "WorkspaceError('chain 2 cannot reach P')", phase="step")
    record = ErrorRecord.from_cosim(exc)
    assert (record.phase, record.component, record.time, record.function, record.status) == (
        "step", "plant", 0.25, "fmi2DoStep", "error")
    assert record.message == "WorkspaceError('chain 2 cannot reach P')"
    assert str(record) == ("component 'plant' failed at t = 0.25 s: fmi2DoStep returned error: "
                           "WorkspaceError('chain 2 cannot reach P')")
    assert ErrorRecord.from_json(record.to_json()) == record
    # a message that is not an FMU's (a signal): a record of phase "run" holding it
    assert ErrorRecord.from_json({"error": "interrupted by SIGINT"}) == ErrorRecord(
        "run", None, None, None, None, "interrupted by SIGINT")


def test_the_layer_does_not_shadow_the_api():
    """``rapm_cosim.run`` and ``rapm_cosim.simulate`` stay the API's functions once the layer is imported."""
    import rapm_cosim as rc
    import rapm_cosim.execution
    from rapm_cosim.app import api

    assert rc.run is api.run and rc.simulate is api.simulate
