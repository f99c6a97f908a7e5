"""The FMU components driven directly (no pythonfmu): same loop as the in-process runner."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError, WorkspaceError
from rapm_cosim.control.registry import make_controller
from rapm_cosim.fmu.components import (
    CtcComponent,
    PlantComponent,
    RafsmscComponent,
    TrajectoryComponent,
    samples_per_step,
    step_problem,
)
from rapm_cosim.fmu.interface import INTERFACES
from rapm_cosim.model.plant import Plant
from rapm_cosim.model.trajectory import RoseCurve
from rapm_cosim.sim.closed_loop import run_closed_loop
from rapm_cosim.sim.scenarios import SCENARIOS, scenario_parameters

CONTROLLER_INPUTS = ("x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d")


def _components(ctrl_cls, scenario):
    traj, ctrl, plant = TrajectoryComponent(), ctrl_cls(), PlantComponent()
    components = {"plant": plant, "controller": ctrl}
    for key, v in scenario_parameters(scenario).items():
        comp, name = key.split(".", 1)
        components[comp].set(name, v)
    for c in (traj, ctrl, plant):
        c.enter_initialization_mode(0.0)
        c.exit_initialization_mode()
    return traj, ctrl, plant


def _gauss_seidel(traj, ctrl, plant, n, h=1e-3, k0=0):
    xs = []
    for k in range(k0, k0 + n):
        t = k * h
        for name in CONTROLLER_INPUTS:
            ctrl.set(name, (plant if name in ("x", "y", "vx", "vy") else traj).get(name))
        ctrl.step(t, h)
        for i in (1, 2, 3):
            plant.set(f"tau_a{i}", ctrl.get(f"tau_a{i}"))
        plant.step(t, h)
        traj.step(t, h)
        xs.append((plant.get("x"), plant.get("y"), ctrl.get("tau_a1")))
    return xs


@pytest.mark.parametrize("ctrl_cls,name", [(CtcComponent, "ctc"), (RafsmscComponent, "rafsmsc")])
@pytest.mark.parametrize("scenario", ["uncertain", "disturbance", "noise"])
def test_components_reproduce_the_in_process_loop(ctrl_cls, name, scenario):
    # Not bit for bit: the trajectory component evaluates the reference at t_k + h
    # (what doStep(t_k, h) gives it), the runner at (k + 1) h; the two times differ in
    # the last bit now and then, which moves the states by ~1e-15 m.
    n = 300
    comps = _components(ctrl_cls, scenario)
    xs = _gauss_seidel(*comps, n)
    sc = SCENARIOS[scenario]
    path = RoseCurve()
    ref = run_closed_loop(make_controller(name, noise=sc.noise), Plant(sc.plant, sc.initial_state(path),
                          disturbance=sc.disturbance), path, n * 1e-3, 1e-3).as_dict()
    np.testing.assert_allclose([x for x, _, _ in xs], ref["plant.x"][1:], rtol=0, atol=1e-13)
    np.testing.assert_allclose([y for _, y, _ in xs], ref["plant.y"][1:], rtol=0, atol=1e-13)
    np.testing.assert_allclose([t for _, _, t in xs], ref["controller.tau_a1"][:-1], rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("ctrl_cls", [CtcComponent, RafsmscComponent])
def test_component_state_restores_exactly(ctrl_cls):
    comps = _components(ctrl_cls, "noise")
    _gauss_seidel(*comps, 200)
    saved = [json.loads(json.dumps(c.get_state())) for c in comps]
    after = _gauss_seidel(*comps, 200, k0=200)
    for c, s in zip(comps, saved):
        c.set_state(s)
    assert _gauss_seidel(*comps, 200, k0=200) == after


def test_initial_outputs_follow_parameters_set_in_initialization_mode():
    plant = PlantComponent()
    plant.enter_initialization_mode(0.0)
    assert plant.get("x") == 0.3
    plant.set("x0", 0.31)
    assert plant.get("x") == 0.31
    plant.exit_initialization_mode()
    traj = TrajectoryComponent()
    traj.enter_initialization_mode(1.0)
    assert traj.get("x_d") == RoseCurve().evaluate(1.0).x


def test_plant_failures_are_domain_errors():
    plant = PlantComponent()
    plant.enter_initialization_mode()
    plant.exit_initialization_mode()
    plant.set("tau_a1", float("nan"))
    with pytest.raises(ValueError, match="tau_a"):
        plant.step(0.0, 1e-3)
    plant.set("tau_a1", 50.0)
    with pytest.raises(WorkspaceError, match=r"^chain \d cannot reach P = \(.*\) m: distance to the base .* > l_a \+ l_b"):
        for k in range(2000):
            plant.step(k * 1e-3, 1e-3)


@pytest.mark.parametrize("ctrl_cls", [CtcComponent, RafsmscComponent])
def test_controller_runs_n_samples_for_a_step_of_n_periods_and_refuses_other_steps(ctrl_cls):
    inputs = (0.3, 0.25, 0.2, 0.0, 0.3, 0.25, 0.2, 0.0, 0.0, 0.5)

    def fresh():
        ctrl = ctrl_cls()
        ctrl.enter_initialization_mode()
        ctrl.exit_initialization_mode()
        for n, v in zip(CONTROLLER_INPUTS, inputs):
            ctrl.set(n, v)
        return ctrl

    one, many = fresh(), fresh()
    for k in range(4):  # four steps of h on the held inputs ...
        one.step(k * 1e-3, 1e-3)
    many.step(0.0, 4e-3)  # ... are one step of 4 h
    assert many.get_state() == one.get_state()
    for bad in (1.5e-3, 0.5e-3, 2.0000001e-3):
        with pytest.raises(ParameterError, match="an integer multiple of the controller's sample period"):
            fresh().step(0.0, bad)


def test_step_checks():
    assert step_problem(0.0, 1e-3, 0.0) is None
    assert step_problem(0.001 * 3, 1e-3, 0.001 + 0.001 + 0.001) is None  # rounding is tolerated
    for h in (0.0, -1e-3, math.nan, math.inf):
        assert "must be finite and > 0" in step_problem(0.0, h, 0.0)
    assert "is not finite" in step_problem(math.nan, 1e-3, 0.0)
    assert "is not the FMU's time 0.0 s" in step_problem(0.5, 1e-3, 0.0)
    assert step_problem(0.5, 1e-3, None) is None  # before the FMU knows its time
    assert samples_per_step(8e-3, 1e-3) == 8 and samples_per_step(1e-3, 1e-3) == 1
    assert samples_per_step(1.5e-3, 1e-3) is None and samples_per_step(0.4e-3, 1e-3) is None


def test_interfaces_have_units_and_unique_names():
    for iface in INTERFACES.values():
        names = [v.name for v in iface.variables]
        assert len(names) == len(set(names)), iface.model_name
        for v in iface.variables:
            assert v.description, (iface.model_name, v.name)
            if v.type == "Real" and v.causality != "parameter":
                assert v.unit, (iface.model_name, v.name)
        assert set(iface.dependencies) == set(iface.names("output"))


def test_the_port_tables_in_docs_reference_match_the_interfaces():
    from pathlib import Path

    from rapm_cosim.fmu.port_tables import markdown_tables

    doc = (Path(__file__).parent.parent / "docs" / "reference.md").read_text()
    assert markdown_tables() in doc, "docs/reference.md port tables are stale: rapm-cosim port-tables --write docs/reference.md"


def test_fmu_side_modules_import_no_host_tool(run_process):
    import sys

    code = ("import sys, rapm_cosim, rapm_cosim.fmu.components, rapm_cosim.fmu.interface; "
            "bad = [m for m in ('fmpy', 'matplotlib', 'pythonfmu', 'skfuzzy', 'networkx') if m in sys.modules]; "
            "print(', '.join(bad)); sys.exit(1 if bad else 0)")
    proc = run_process([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
