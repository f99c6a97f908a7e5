"""The in-process runner: loop semantics, row layout, CSV precision, failure handling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rapm_cosim.app.api import simulate
from rapm_cosim.common.results_csv import read_results
from rapm_cosim.common.timegrid import communication_steps
from rapm_cosim.control.base import Controller, ControlOutput
from rapm_cosim.control.registry import make_controller
from rapm_cosim.model.plant import Plant
from rapm_cosim.model.trajectory import RoseCurve
from rapm_cosim.sim.closed_loop import SimulationError, result_columns, run_closed_loop
from rapm_cosim.sim.scenarios import SCENARIOS

ROSE = RoseCurve()
REF = [f"trajectory.{n}" for n in ("x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d")]
MEAS = [f"plant.{n}" for n in ("x", "y", "vx", "vy")]
TAU = [f"controller.tau_a{i}" for i in (1, 2, 3)]


def _loop(name="rafsmsc", algorithm="gauss-seidel", stop=0.2, scenario="offset", csv=None):
    sc = SCENARIOS[scenario]
    ctrl = make_controller(name, noise=sc.noise)
    plant = Plant(sc.plant, sc.initial_state(ROSE), disturbance=sc.disturbance)
    return run_closed_loop(ctrl, plant, ROSE, stop, 1e-3, csv_path=csv, algorithm=algorithm)


def test_step_count_is_round_off_tolerant():
    assert communication_steps(0.0, 0.3, 0.1) == 3
    assert communication_steps(0.0, 2 * math.pi, 1e-3) == 6283
    with pytest.raises(ValueError, match="step size"):
        communication_steps(0.0, 1.0, 0.0)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_rows_replay_exactly(algorithm):
    """Replaying the recorded rows through a fresh controller and plant reproduces them bit
    for bit: row k holds the state and reference at t_k and the torque applied over
    [t_k, t_k+1) -- computed from row k (Gauss-Seidel) or from row k-1 (Jacobi)."""
    r = _loop(algorithm=algorithm).as_dict()
    n = len(r["time"])
    assert n == 201
    np.testing.assert_array_equal(r["time"], np.arange(n) * 1e-3)
    ctrl = make_controller("rafsmsc")
    sc = SCENARIOS["offset"]
    for k in range(n - 1):
        inp = [float(r[c][k]) for c in MEAS + REF]
        tau = ctrl.step(float(r["time"][k]), *inp).tau
        applied = [float(r[c][k]) for c in TAU]
        if algorithm == "gauss-seidel":
            assert list(tau) == applied
        elif k + 1 < n - 1:
            assert list(tau) == [float(r[c][k + 1]) for c in TAU]
        plant = Plant(sc.plant, inp[:4])
        plant.step(float(r["time"][k]), 1e-3, applied)
        assert list(plant.state) == [float(r[c][k + 1]) for c in MEAS]
    if algorithm == "jacobi":
        assert [r[c][0] for c in TAU] == [0.0, 0.0, 0.0]
        assert np.all(np.isfinite([r[c][-1] for c in TAU]))
    else:
        assert np.all(np.isnan([r[c][-1] for c in TAU]))


def test_csv_round_trips_exactly(tmp_path):
    res = _loop(csv=tmp_path / "r.csv", scenario="noise")
    back = read_results(tmp_path / "r.csv")
    assert list(back) == list(res.as_dict())
    for name, col in res.as_dict().items():
        np.testing.assert_array_equal(back[name], col, err_msg=name)


def test_failure_keeps_partial_results(tmp_path):
    class Shove(Controller):
        """Constant large torques that drive the plant out of its workspace."""

        def _reset(self): pass
        def _get_state(self): return {}
        def _set_state(self, state): pass

        def _step(self, t, *args):
            return ControlOutput((5.0, 0.0, 0.0), dict.fromkeys(self.diagnostic_names, 0.0))

    plant = Plant(state=SCENARIOS["nominal"].initial_state(ROSE))
    with pytest.raises(SimulationError, match="plant failed at t = .* chain") as info:
        run_closed_loop(Shove(1e-3), plant, ROSE, 2.0, 1e-3, csv_path=tmp_path / "r.csv")
    partial = info.value.result
    assert not partial.completed and 10 < len(partial.time) < 2000
    back = read_results(tmp_path / "r.csv")
    np.testing.assert_array_equal(back["plant.x"], partial["plant.x"])


def test_header_names_components():
    cols = result_columns(make_controller("ctc"))
    assert cols[0] == "time"
    for name in REF + MEAS + TAU + ["plant.q_a1", "plant.q_b3"]:
        assert name in cols


def test_simulate_writes_its_files_on_success(tmp_path):
    # the failure path: tests/test_simulation_failure.py
    m = simulate("ctc", "nominal", tmp_path / "ok", stop_time=0.05).info
    assert (tmp_path / "ok" / "results.csv").exists() and m["completed"] is True
    assert m["rms_e"] < 1e-5


def test_rafsmsc_recovers_from_an_initial_offset():
    r = _loop(stop=2.0).as_dict()
    e = np.hypot(r["trajectory.x_d"] - r["plant.x"], r["trajectory.y_d"] - r["plant.y"])
    assert e[0] > 7e-3 and e[-1] < 2e-4


def test_a_step_ending_out_of_the_workspace_leaves_the_state_unchanged():
    plant = Plant(state=(0.3, 0.25, 0.0, 0.0))
    # push chain 1 towards full stretch until a step fails; the failed step must not move the state
    with pytest.raises(ValueError, match=r"^chain 1 cannot reach P = .* \(serial singularity\)$"):
        for k in range(5000):
            before = plant.state
            plant.step(k * 1e-3, 1e-3, (-1.0, 0.0, 0.0))
    assert plant.state == before
    plant.joint_angles()  # the kept state is a valid pose


def test_a_long_run_reports_progress_and_checks_signals_every_100_steps_at_most() -> None:
    """The progress callback (RunFolder.tick: where a deferred signal is raised) is called at
    least every 100 steps, not every 1 % of the run (issue 17: SIGINT on a 1e5 s run took
    344 s to act)."""

    class Stop(Exception):
        pass

    seen: list[float] = []

    def progress(t: float, stop: float) -> None:
        seen.append(t)
        if len(seen) == 3:
            raise Stop

    sc = SCENARIOS["nominal"]
    plant = Plant(sc.plant, sc.initial_state(ROSE))
    with pytest.raises(Stop):
        run_closed_loop(make_controller("ctc"), plant, ROSE, 300.0, 1e-3, progress=progress, keep_rows=False)
    assert seen[0] == 0.0
    assert max(b - a for a, b in zip(seen, seen[1:])) <= 100 * 1e-3 + 1e-12, seen
