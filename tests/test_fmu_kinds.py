"""FMI 1.0 co-simulation and model-exchange FMUs through the master, each a hand-written C
fixture that behaves like another tool's export, checked against analytic values and
``fmpy.simulate_fmu``:

* Fmi1Integrator (tests/fixtures/native1_cs, FMI 1.0 co-simulation): y' = k u, exact over each
  step with u held; n counts the steps (Integer), active = (u != 0) (Boolean, FMI 1.0's char).
* NativeSawtooth (tests/fixtures/native_me_events, FMI 2.0 model exchange only; its FMI 3.0 twin
  Native3Sawtooth, tests/fixtures/native3_me_events): x' = rate,
  x' = rate (1 + late), reset to 0 where x reaches the threshold 0.37 (a state event), late = 1
  from t = 0.5 on (a time event, which doubles the slope). The reference (:func:`_sawtooth`)
  integrates it exactly, event by event.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
from fmi1_helpers import build_fmi1_fixture

from rapm_cosim.master import (
    Component,
    Connection,
    RunOptions,
    SystemDescription,
    SystemValidationError,
    check_system,
    run,
)
from rapm_cosim.master.instance_cache import InstanceCache

FIXTURES = Path(__file__).parent / "fixtures"
H = 0.1
THRESHOLD = 0.37
pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


@pytest.fixture(scope="module")
def fmi1_fmus(tmp_path_factory) -> dict[str, Path]:
    """Fmi1Integrator and Fmi1Sawtooth (the FMI 1.0 model-exchange twin of NativeSawtooth,
    tests/fixtures/native1_me) compiled (tests/fmi1_helpers.py)."""
    out = tmp_path_factory.mktemp("fmi1")
    return {"integrator": build_fmi1_fixture(out, FIXTURES / "native1_cs"),
            "sawtooth": build_fmi1_fixture(out, FIXTURES / "native1_me")}


@pytest.fixture(scope="module")
def me_event_fmus(tmp_path_factory) -> dict[str, Path]:
    """NativeSawtooth, its FMI 3.0 twin Native3Sawtooth (tests/fixtures/native3_me_events) and
    NativeDecay (x' = -x, tests/fixtures/native_me) compiled
    (rapm_cosim.build.native.build_native_fixture, tests/fmi3_helpers.py)."""
    from fmi3_helpers import build_fmi3_fixture

    from rapm_cosim.build.native import build_model_exchange_fixture, build_native_fixture

    out = tmp_path_factory.mktemp("me_events")
    return {"sawtooth": build_native_fixture(out, FIXTURES / "native_me_events", "ModelExchange"),
            "sawtooth3": build_fmi3_fixture(out, FIXTURES / "native3_me_events"),
            "decay": build_model_exchange_fixture(out, FIXTURES / "native_me")}


def _alone(fmu: Path, name: str = "c", implementation: str = "any") -> SystemDescription:
    return SystemDescription("alone", (Component(name, str(fmu), implementation=implementation),))


def _fmpy_at(fmu: Path, times: np.ndarray, **kwargs):
    """fmpy's result at ``times``: the last row at each time (after the events there)."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(fmu), stop_time=float(times[-1]), output_interval=H, **kwargs)
    rows = [res[np.flatnonzero(np.isclose(res["time"], t, rtol=0, atol=1e-9))[-1]] for t in times]
    return np.array(rows, dtype=res.dtype)


# ------------------------------------------------------------------ FMI 1.0 co-simulation


def test_an_fmi1_co_simulation_fmu_runs_as_fmpy_runs_it(fmi1_fmus: dict[str, Path]) -> None:
    fmu = fmi1_fmus["integrator"]
    r = run(_alone(fmu), RunOptions(step_size=H, stop_time=1.0))
    assert r.status == "completed"
    t = r.time
    assert r["c.y"] == pytest.approx(0.5 * 2.0 * t, rel=1e-12, abs=1e-15)  # k u t
    ref = _fmpy_at(fmu, t)
    assert r["c.y"] == pytest.approx(ref["y"], rel=1e-12, abs=1e-15)
    # n and active are discrete outputs without declared dependencies (FMI 1.0 has none): row
    # t_k holds them as read before the step from t_k (docs/cosimulation.md, "What row t_k
    # holds"), the steps done by t_k, as fmpy records them
    assert r["c.n"] == pytest.approx(np.arange(11)) and r["c.n"] == pytest.approx(ref["n"])
    np.testing.assert_array_equal(r["c.active"], ref["active"].astype(float))


def test_an_fmi1_parameter_is_set_before_fmiinitializeslave(fmi1_fmus: dict[str, Path]) -> None:
    r = run(_alone(fmi1_fmus["integrator"]), RunOptions(step_size=H, stop_time=1.0,
                                                        parameters={"c.k": 0.25, "c.u": -4.0}))
    assert r["c.y"] == pytest.approx(0.25 * -4.0 * r.time, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize(("algorithm", "first"), [("gauss-seidel", 1), ("jacobi", 0)])
def test_fmi1_connections_in_both_algorithms(fmi1_fmus: dict[str, Path], algorithm: str, first: int) -> None:
    """a.y = k_a u_a t feeds b.u: b.y(t_n) = k_b h sum of a.y over the steps, a.y of t_k+1 in
    Gauss-Seidel (FMI 1.0: y may depend on u, so a steps first), of t_k in Jacobi."""
    fmu = str(fmi1_fmus["integrator"])
    system = SystemDescription("chain", (Component("a", fmu), Component("b", fmu)), (Connection("a", "y", "b", "u"),))
    r = run(system, RunOptions(step_size=H, stop_time=1.0, algorithm=algorithm, parameters={"a.k": 0.25}))
    ya = 0.25 * 2.0 * H * np.arange(11)
    sums = np.concatenate(([0.0], np.cumsum(ya[first:first + 10])))
    assert r["a.y"] == pytest.approx(ya, rel=1e-12, abs=1e-15)
    assert r["b.y"] == pytest.approx(0.5 * H * sums, rel=1e-12, abs=1e-15)


def test_an_fmi1_instance_logs_into_the_instance_log_and_is_kept_with_fmiresetslave(
        fmi1_fmus: dict[str, Path], caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="rapm_cosim.master.fmu")
    cache = InstanceCache()
    try:
        first = run(_alone(fmi1_fmus["integrator"], "fmi1c"), RunOptions(step_size=H, stop_time=1.0), keep=cache)
        second = run(_alone(fmi1_fmus["integrator"], "fmi1c"), RunOptions(step_size=H, stop_time=1.0), keep=cache)
    finally:
        cache.close()
    assert cache.resets == 1
    assert second["fmi1c.y"] == pytest.approx(first["fmi1c.y"], rel=0, abs=0)
    assert any("fmi1c [info]: Fmi1Integrator initialized" in m for m in caplog.messages)


# ------------------------------------------------------------------ model exchange


def _sawtooth(h: float, n: int, rates: list[float] | None = None) -> tuple[list[float], list[int]]:
    """NativeSawtooth's x and count at t_k = k h, k = 0..n, integrated exactly with the rate
    ``rates[k]`` over [t_k, t_k+1) (default 1): piecewise linear, reset where x reaches the
    threshold, the slope doubled from t = 0.5 on."""
    x, count, xs, counts = 0.0, 0, [0.0], [0]
    for k in range(n):
        t, t_end = k * h, (k + 1) * h
        rate = 1.0 if rates is None else rates[k]
        while t < t_end - 1e-15:
            slope = rate * (2.0 if t >= 0.5 - 1e-15 else 1.0)
            until = min(t_end, 0.5) if t < 0.5 - 1e-15 else t_end
            if x + slope * (until - t) >= THRESHOLD:
                t += (THRESHOLD - x) / slope
                x, count = 0.0, count + 1
            else:
                x, t = x + slope * (until - t), until
        xs.append(x)
        counts.append(count)
    return xs, counts


@pytest.mark.parametrize("sawtooth", ["sawtooth", "sawtooth3"])
def test_a_model_exchange_fmu_is_integrated_with_its_state_and_time_events(me_event_fmus: dict[str, Path],
                                                                           sawtooth: str) -> None:
    fmu = me_event_fmus[sawtooth]
    r = run(_alone(fmu), RunOptions(step_size=H, stop_time=1.0))  # CVode, the FMU's tolerance 1e-8
    t = r.time
    x, count = _sawtooth(H, 10)
    assert r["c.count"] == pytest.approx(count)
    assert r["c.x"] == pytest.approx(x, abs=1e-7)
    assert r["c.late"] == pytest.approx((t >= 0.5 - 1e-12).astype(float))  # post-event value at t = 0.5
    ref = _fmpy_at(fmu, t, relative_tolerance=1e-8)
    assert r["c.x"] == pytest.approx(ref["x"], abs=1e-7)
    assert r["c.count"] == pytest.approx(ref["count"]) and r["c.late"] == pytest.approx(ref["late"])


@pytest.mark.parametrize("sawtooth", ["sawtooth", "sawtooth3"])
def test_a_time_event_between_communication_points(me_event_fmus: dict[str, Path], sawtooth: str) -> None:
    """With h = 0.15 the time event t = 0.5 falls inside a step: integrated up to it exactly."""
    r = run(_alone(me_event_fmus[sawtooth]), RunOptions(step_size=0.15, stop_time=1.5))
    x, count = _sawtooth(0.15, 10)
    assert r["c.count"] == pytest.approx(count)
    assert r["c.x"] == pytest.approx(x, abs=1e-7)


def test_the_tolerance_reaches_cvode(me_event_fmus: dict[str, Path]) -> None:
    """NativeDecay, x' = -x: the error against exp(-t) follows the tolerance."""
    errors = []
    for tolerance in (1e-3, 1e-10):
        r = run(_alone(me_event_fmus["decay"]), RunOptions(step_size=H, stop_time=1.0, tolerance=tolerance))
        errors.append(float(np.max(np.abs(r["c.x"] - np.exp(-r.time)))))
    assert errors[1] < 1e-8 and errors[0] > 100 * errors[1]


@pytest.mark.parametrize("sawtooth", ["sawtooth", "sawtooth3"])
def test_euler_sees_a_state_event_at_the_end_of_its_step(me_event_fmus: dict[str, Path], sawtooth: str) -> None:
    r = run(_alone(me_event_fmus[sawtooth]), RunOptions(step_size=H, stop_time=1.0, solver="euler",
                                                         solver_step=0.001))
    x, count = _sawtooth(H, 10)
    assert r["c.count"] == pytest.approx(count)
    # a constant slope is integrated exactly; each event is seen up to one Euler step late,
    # which loses up to slope (at most 2) times the step per event
    late = (np.array(count) + 1) * 2 * 0.001
    assert np.all(r["c.x"] <= np.array(x) + 1e-9) and np.all(r["c.x"] >= np.array(x) - late - 1e-9)
    assert np.max(np.array(x) - r["c.x"]) > 1e-4  # it is Euler's event detection, not CVode's


@pytest.mark.parametrize("sawtooth", ["sawtooth", "sawtooth3"])
def test_a_model_exchange_fmu_with_a_connected_input(fmi1_fmus: dict[str, Path], me_event_fmus: dict[str, Path],
                                                      sawtooth: str) -> None:
    """The FMI 1.0 integrator (y = t) drives the rate: held over each step at y(t_k+1)
    (Gauss-Seidel, the integrator steps first), reset where x reaches the threshold inside a step."""
    system = SystemDescription("driven", (Component("i", str(fmi1_fmus["integrator"])),
                                          Component("s", str(me_event_fmus[sawtooth]))),
                               (Connection("i", "y", "s", "rate"),))
    r = run(system, RunOptions(step_size=H, stop_time=2.0, tolerance=1e-10))
    xs, counts = _sawtooth(H, 20, [(k + 1) * H for k in range(20)])
    assert r["s.count"] == pytest.approx(counts)
    assert r["s.x"] == pytest.approx(xs, abs=1e-8)


def test_an_fmi1_model_exchange_fmu_is_integrated_with_its_events(
        fmi1_fmus: dict[str, Path], caplog: pytest.LogCaptureFixture) -> None:
    """FMI 1.0 declares no output dependencies: count and late, discrete, are recorded at t_k
    as read before the step from t_k (docs/cosimulation.md, "What row t_k holds"), as fmpy."""
    caplog.set_level(logging.DEBUG, logger="rapm_cosim.master.fmu")
    fmu = fmi1_fmus["sawtooth"]
    r = run(_alone(fmu), RunOptions(step_size=H, stop_time=1.0))
    x, count = _sawtooth(H, 10)
    assert r["c.x"] == pytest.approx(x, abs=1e-7)
    assert r["c.count"] == pytest.approx(count)
    ref = _fmpy_at(fmu, r.time, relative_tolerance=1e-8)
    assert r["c.x"] == pytest.approx(ref["x"], abs=1e-7)
    assert r["c.count"] == pytest.approx(ref["count"])
    # FMI 1.0 has no flag for it: fmiCompletedIntegratorStep after every integration step
    calls = [m for m in caplog.messages if "fmiCompletedIntegratorStep called" in m]
    assert calls and int(calls[-1].split("called ")[1].split()[0]) >= 10


def test_the_implementation_attribute_is_honoured(fmi1_fmus: dict[str, Path], me_event_fmus: dict[str, Path]) -> None:
    with pytest.raises(SystemValidationError) as refused:
        check_system(_alone(me_event_fmus["sawtooth"], implementation="CoSimulation"),
                     RunOptions(step_size=H, stop_time=1.0))
    assert 'asks for implementation="CoSimulation" but NativeSawtooth.fmu (FMI 2.0) offers ModelExchange' in str(
        refused.value)
    with pytest.raises(SystemValidationError, match="offers CoSimulation"):
        check_system(_alone(fmi1_fmus["integrator"], implementation="ModelExchange"),
                     RunOptions(step_size=H, stop_time=1.0))
    plan = check_system(_alone(me_event_fmus["sawtooth"], implementation="ModelExchange"),
                        RunOptions(step_size=H, stop_time=1.0))
    assert plan.components[0].kind == "ModelExchange"


def test_solver_options_are_checked(me_event_fmus: dict[str, Path]) -> None:
    with pytest.raises(SystemValidationError) as refused:
        check_system(_alone(me_event_fmus["sawtooth"]),
                     RunOptions(step_size=H, stop_time=1.0, solver="rk4", tolerance=-1.0))
    text = str(refused.value)
    assert "solver 'rk4' is not one of cvode, euler" in text and "tolerance -1.0 must be a finite number > 0" in text
    with pytest.raises(SystemValidationError, match="Euler's step must divide the communication step"):
        check_system(_alone(me_event_fmus["sawtooth"]),
                     RunOptions(step_size=H, stop_time=1.0, solver="euler", solver_step=0.03))
    assert math.isfinite(H)


def test_the_command_line_chooses_the_solver_and_the_tolerance(me_event_fmus: dict[str, Path],
                                                               tmp_path: Path) -> None:
    from rapm_cosim.app.cli import main
    from rapm_cosim.common.results_csv import read_results
    from rapm_cosim.master import write_ssd

    ssd = write_ssd(_alone(me_event_fmus["decay"]), tmp_path / "decay.ssd", link_fmus=True)
    errors = {}
    for name, options in (("cvode", ["--tolerance", "1e-10"]), ("loose", ["--tolerance", "1e-3"]),
                          ("euler", ["--solver", "euler"])):
        out = tmp_path / name
        assert main(["run", str(ssd), "--out", str(out), "--stop-time", "1", "--step", "0.1", *options]) == 0
        cols = read_results(out / "results.csv")
        errors[name] = float(np.max(np.abs(cols["c.x"] - np.exp(-cols["time"]))))
    # Euler with one step of 0.1 per communication step: x_k = 0.9^k
    assert errors["cvode"] < 1e-8 < errors["loose"] and errors["euler"] == pytest.approx(math.exp(-1) - 0.9**10, rel=1e-9)
    assert main(["run", str(ssd), "--out", str(tmp_path / "bad"), "--solver", "rk4"]) == 2


@pytest.mark.parametrize("sawtooth", ["sawtooth", "sawtooth3"])
def test_a_kept_model_exchange_instance_runs_again_from_its_reset(me_event_fmus: dict[str, Path],
                                                                  sawtooth: str) -> None:
    cache = InstanceCache()
    options = RunOptions(step_size=H, stop_time=1.0, parameters={"c.rate": 1.3})
    try:
        first = run(_alone(me_event_fmus[sawtooth]), options, keep=cache)
        second = run(_alone(me_event_fmus[sawtooth]), options, keep=cache)
    finally:
        cache.close()
    assert cache.resets == 1
    for col in first.columns:
        assert np.array_equal(first[col], second[col]), col
    x, _ = _sawtooth(H, 10, [1.3] * 10)
    assert second["c.x"] == pytest.approx(x, abs=1e-7)


def test_an_fmi1_failure_names_the_fmi1_function_and_the_fmus_message(fmi1_fmus: dict[str, Path]) -> None:
    """FMI 1.0 has no initialization mode: a parameter connection is set in the initial
    exchange, after fmiInitializeSlave, which Fmi1Integrator refuses (loudly, not silently)."""
    from rapm_cosim.master import CosimError

    fmu = str(fmi1_fmus["integrator"])
    system = SystemDescription("p", (Component("a", fmu), Component("b", fmu)), (Connection("a", "y", "b", "k"),))
    with pytest.raises(CosimError) as failed:
        run(system, RunOptions(step_size=H, stop_time=1.0))
    text = str(failed.value)
    assert "fmiSetReal" in text and "Fmi1Integrator_" not in text
    assert "only u, and k before fmiInitializeSlave" in text
