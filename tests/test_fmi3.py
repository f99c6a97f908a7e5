"""The master with FMI 3.0 co-simulation FMUs, alone and mixed with FMI 2.0 ones.

Native3Feedthrough (tests/fixtures/native3_feedthrough, hand-written C against fmpy's FMI
3.0 headers, an FMU "from another tool") is the FMI 3.0 twin of NativeFeedthrough
(tests/fixtures/native_feedthrough, FMI 2.0): the same arithmetic, so a system with one gives
the same columns, bit for bit, as with the other. Each run is also checked against an
analytic result or ``fmpy.simulate_fmu``. Float64, Int32, Boolean, String and Enumeration are
connected, set and recorded here (the other FMI 3.0 types and arrays: tests/test_fmi3_types.py);
a clock is refused where a binding uses it, never where nothing does.
"""

from __future__ import annotations

import logging
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmi3_helpers import FIXTURES, build_fmi3_fixture

from rapm_cosim.master import (
    Component,
    Connection,
    CosimError,
    RunOptions,
    SystemDescription,
    SystemValidationError,
    run,
)
from rapm_cosim.master.instance_cache import InstanceCache

H = 0.1
KP, KI = 2.0, 0.5
ALGORITHMS = ("gauss-seidel", "jacobi")
pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


@pytest.fixture(scope="module")
def fmi3_fmus(tmp_path_factory) -> dict[str, Path]:
    """Native3Feedthrough (FMI 3.0) and the FMI 2.0 C fixtures NativeFeedthrough and
    NativeDiscard (a clock y = t)."""
    from rapm_cosim.build.native import build_native_fixture

    out = tmp_path_factory.mktemp("fmi3_fmus")
    return {"f3": build_fmi3_fixture(out, FIXTURES / "native3_feedthrough"),
            "f2": build_native_fixture(out, FIXTURES / "native_feedthrough", "CoSimulation"),
            "clock": build_native_fixture(out, FIXTURES / "native_cs", "CoSimulation")}


def _alone(fmu: Path, algorithm: str = "gauss-seidel", **params: object):
    return run(SystemDescription("f", (Component("f", str(fmu)),)),
               RunOptions(step_size=H, stop_time=1.0, algorithm=algorithm, parameters={"f.u": 0.5, **params}))


def _clocked(fmu: Path, clock: Path, algorithm: str, **params: object):
    """f with u fed by a clock d.y = t (NativeDiscard, FMI 2.0)."""
    system = SystemDescription("clocked", (Component("f", str(fmu)), Component("d", str(clock))),
                               (Connection("d", "y", "f", "u"),))
    return run(system, RunOptions(step_size=H, stop_time=1.0, algorithm=algorithm,
                                  parameters={"d.discard_at": 1e9, **params}))


# ------------------------------------------------------------------ against fmpy


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_fmi3_fmu_alone_agrees_with_fmpy_simulate_fmu(fmi3_fmus: dict[str, Path], algorithm: str) -> None:
    import fmpy

    fmu = fmi3_fmus["f3"]
    ours = _alone(fmu, algorithm, **{"f.n": 3, "f.v": 0.5})
    assert ours.status == "completed" and ours.fmus["f"] == str(fmu.resolve())
    theirs = fmpy.simulate_fmu(str(fmu), step_size=H, stop_time=1.0, start_values={"u": 0.5, "n": 3, "v": 0.5},
                               output=["y", "z", "p", "w", "n2", "steps", "mode_out"])
    assert list(ours.time) == pytest.approx(list(theirs["time"]), abs=1e-12)
    for name in ("y", "z", "p", "w"):
        assert ours[f"f.{name}"] == pytest.approx(theirs[name], rel=1e-12, abs=1e-15), name
    assert ours["f.y"][:2] == pytest.approx([0.5, 0.6]) and ours["f.y"][-1] == pytest.approx(1.5)
    assert ours["f.w"] == pytest.approx(np.full(11, 500.0))  # v = 0.5 m in mm
    # discrete outputs: Gauss-Seidel reads a discrete feedthrough output after the step (none at t_N)
    assert list(ours["f.n2"][:-1]) == [6.0] * 10 and list(theirs["n2"][:-1]) == [6] * 10
    assert list(ours["f.steps"]) == list(range(11)) == list(theirs["steps"])
    assert list(ours["f.mode_out"]) == [1.0] * 11


# ------------------------------------------------------------------ FMI 3.0 against FMI 2.0


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_the_fmi3_twin_gives_the_fmi2_columns_bit_for_bit_in_a_mixed_system(
        fmi3_fmus: dict[str, Path], algorithm: str) -> None:
    # mixed versions: the FMI 2.0 clock d feeds the FMI 3.0 f; the same system with the FMI 2.0 f
    r3 = _clocked(fmi3_fmus["f3"], fmi3_fmus["clock"], algorithm)
    r2 = _clocked(fmi3_fmus["f2"], fmi3_fmus["clock"], algorithm)
    assert r3.status == r2.status == "completed"
    for col in ("time", "f.y", "f.z", "f.p", "f.q", "d.y"):
        a, b = np.asarray(r3[col]), np.asarray(r2[col])
        assert np.array_equal(a, b, equal_nan=True), col
    t = r3.time
    # analytic: u = t, y = u + time = 2 t, z = sum of u h, p = kp u + ki z
    assert r3["f.y"] == pytest.approx(2 * t, rel=1e-12, abs=1e-15)
    z = np.concatenate(([0.0], np.cumsum(t[:-1] * H)))
    assert r3["f.z"] == pytest.approx(z, rel=1e-12, abs=1e-15)
    assert r3["f.p"] == pytest.approx(KP * t + KI * z, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_fmi3_fmu_feeds_an_fmi2_one(fmi3_fmus: dict[str, Path], algorithm: str) -> None:
    # a.y = 0.5 + time (FMI 3.0) -> b.u (FMI 2.0), b.y = b.u + time. Row t_k holds b.y of a.y at
    # t_k in both algorithms (0.5 + 2 t_k); what b integrates: Gauss-Seidel, a steps first (a.y
    # feeds through), so b's input in its step from t_k is a.y after a's step, 0.5 + t_k + h;
    # Jacobi: a.y at t_k. The same as with the FMI 2.0 twin as a, bit for bit.
    def mixed(a: Path):
        system = SystemDescription("mixed", (Component("a", str(a)), Component("b", str(fmi3_fmus["f2"]))),
                                   (Connection("a", "y", "b", "u"),))
        return run(system, RunOptions(step_size=H, stop_time=1.0, algorithm=algorithm, parameters={"a.u": 0.5}))

    r, twin = mixed(fmi3_fmus["f3"]), mixed(fmi3_fmus["f2"])
    t = r.time
    lead = H if algorithm == "gauss-seidel" else 0.0
    assert r.step_order == ("a", "b")
    assert r["b.y"] == pytest.approx(0.5 + 2 * t, rel=1e-12, abs=1e-15)  # the last row too (2.5)
    assert r["b.z"] == pytest.approx(np.concatenate(([0.0], np.cumsum((0.5 + lead + t[:-1]) * H))), rel=1e-12)
    for col in ("time", "a.y", "a.z", "b.y", "b.z", "b.p", "b.q"):
        assert np.array_equal(np.asarray(r[col]), np.asarray(twin[col]), equal_nan=True), col


# ------------------------------------------------------------------ types, units, parameters


def test_int32_boolean_string_and_enumeration_are_set_connected_and_recorded(fmi3_fmus: dict[str, Path]) -> None:
    f3 = str(fmi3_fmus["f3"])
    system = SystemDescription("types", (Component("a", f3), Component("b", f3)),
                               (Connection("a", "n2", "b", "n"), Connection("a", "nb", "b", "b")))
    r = run(system, RunOptions(step_size=H, stop_time=0.3, algorithm="jacobi",
                               parameters={"a.n": 7, "a.b": True, "a.label": "héllo wörld", "a.mode": "Fast",
                                           "b.mode": 1}))
    assert list(r["a.n2"]) == [14.0] * 4 and list(r["b.n2"]) == [28.0] * 4
    assert list(r["a.nb"]) == [0.0] * 4 and list(r["b.nb"]) == [1.0] * 4  # b.b = not True
    assert list(r["a.label_out"]) == ["héllo wörld"] * 4 and list(r["b.label_out"]) == ["abc"] * 4
    assert list(r["a.mode_out"]) == [2.0] * 4 and list(r["b.mode_out"]) == [1.0] * 4


def test_an_enumeration_value_must_be_an_item_and_types_are_checked(fmi3_fmus: dict[str, Path]) -> None:
    with pytest.raises(SystemValidationError) as refused:
        _alone(fmi3_fmus["f3"], **{"f.mode": "Medium", "f.n": 2.5, "f.label": 3})
    text = str(refused.value)
    assert "not an item of the enumeration 'Mode' (items: Slow=1, Fast=2)" in text
    assert "parameter override f.n: 2.5 is not a valid Integer value" in text
    assert "parameter override f.label: 3 is not a valid String value" in text


def test_units_convert_between_fmi3_variables(fmi3_fmus: dict[str, Path]) -> None:
    # a.w is a.v in mm, b.v is in m: the connection divides by 1000 (b.w = 1000 b.v = a.w)
    f3 = str(fmi3_fmus["f3"])
    system = SystemDescription("units", (Component("a", f3), Component("b", f3)), (Connection("a", "w", "b", "v"),))
    r = run(system, RunOptions(step_size=H, stop_time=1.0, parameters={"a.v": 0.25}))
    assert r.units["a.w"] == "mm" and r.units["b.w"] == "mm"
    assert r["a.w"] == pytest.approx(np.full(11, 250.0), rel=1e-12)
    assert r["b.w"] == pytest.approx(np.full(11, 250.0), rel=1e-12)  # not 250000: converted


def test_an_fmu_error_at_initialisation_is_reported_with_the_fmi3_function_and_the_fmus_log(
        fmi3_fmus: dict[str, Path]) -> None:
    with pytest.raises(CosimError) as failed:
        _alone(fmi3_fmus["f3"], **{"f.mode": 3})  # an integer the FMU refuses
    err = failed.value
    assert err.phase == "initialise" and err.component == "f" and err.status == "error"
    assert err.function == "fmi3SetInt64"
    assert "mode must be 1 (Slow) or 2 (Fast)" in err.message


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize(("param", "status", "logged"), [
    ("f.fail_at", "error", "fail_at passed: the step fails"),
    ("f.discard_at", "discard", "discard_at passed: the step is discarded"),  # no terminate request: a failure
])
def test_a_failed_step_is_reported_with_fmi3dostep_the_time_and_the_rows_before(
        fmi3_fmus: dict[str, Path], algorithm: str, param: str, status: str, logged: str) -> None:
    with pytest.raises(CosimError) as failed:
        _alone(fmi3_fmus["f3"], algorithm, **{param: 0.35})
    err = failed.value
    assert (err.phase, err.component, err.function, err.status) == ("step", "f", "fmi3DoStep", status)
    assert err.time == pytest.approx(0.3) and logged in err.message
    assert err.result is not None and err.result.status == "failed"
    assert list(err.result.time) == pytest.approx([0.0, 0.1, 0.2])  # the rows of the steps that completed
    assert err.result["f.z"] == pytest.approx([0.0, 0.05, 0.1])


# ------------------------------------------------------------------ termination, kept instances


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("stop_at", [0.5, 0.45])
def test_terminate_simulation_ends_the_run_at_the_last_successful_time(
        fmi3_fmus: dict[str, Path], algorithm: str, stop_at: float, caplog: pytest.LogCaptureFixture) -> None:
    import fmpy

    fmu = fmi3_fmus["f3"]
    with caplog.at_level(logging.WARNING, logger="rapm_cosim.master.fmu"):
        ours = _alone(fmu, algorithm, **{"f.stop_at": stop_at})
    assert ours.terminated and ours.end_time == stop_at
    assert ours.time[-1] == stop_at and ours.time[-2] == pytest.approx(0.4)
    assert ours.reason is not None and f"asked to end the run at t = {stop_at!r} s" in ours.reason
    assert f"terminateSimulation = true, lastSuccessfulTime = {stop_at!r} s" in ours.reason
    assert "stop_at reached" in caplog.text  # the FMU's log message, through the master's logger
    assert ours["f.y"][-1] == pytest.approx(0.5 + stop_at) and ours["f.z"][-1] == pytest.approx(0.5 * stop_at)
    # the same as the FMI 2.0 twin's run
    twin = _alone(fmi3_fmus["f2"], algorithm, **{"f.stop_at": stop_at})
    for col in ("time", "f.y", "f.z", "f.p", "f.q"):
        assert np.array_equal(np.asarray(ours[col]), np.asarray(twin[col]), equal_nan=True), col
    if stop_at != 0.5:
        return  # inside a step: fmi3Discard, which fmpy.simulate_fmu raises as a failure (FMI 3.0)
    theirs = fmpy.simulate_fmu(str(fmu), step_size=H, stop_time=1.0, start_values={"u": 0.5, "stop_at": stop_at},
                               output=["y", "z", "p"])
    assert theirs["time"][-1] == pytest.approx(stop_at)
    for name in ("y", "z", "p"):
        assert ours[f"f.{name}"][-1] == pytest.approx(theirs[name][-1], rel=1e-12), name


def test_kept_fmi3_instances_are_reset_and_give_the_same_results(fmi3_fmus: dict[str, Path]) -> None:
    system = SystemDescription("f", (Component("f", str(fmi3_fmus["f3"])),))
    cache = InstanceCache()
    try:
        first = run(system, RunOptions(step_size=H, stop_time=1.0, parameters={"f.u": 0.5}), keep=cache)
        second = run(system, RunOptions(step_size=H, stop_time=1.0, parameters={"f.u": 0.5}), keep=cache)
    finally:
        cache.close()
    assert cache.loads == 1 and cache.resets == 1
    for col in ("f.y", "f.z", "f.steps"):
        assert np.array_equal(np.asarray(first[col]), np.asarray(second[col])), col
    assert list(second["f.steps"]) == list(range(11))


# ------------------------------------------------------------------ refused before the run

_EXTRA_VARIABLES = {
    "clock": ('<Clock name="tick" valueReference="100" causality="input" intervalVariability="triggered"/>', ""),
    "array": ('<Float64 name="vec" valueReference="101" causality="output"><Dimension start="3"/></Float64>',
              '<Output valueReference="101"/>'),
    "float32": ('<Float32 name="f32" valueReference="102" causality="output"/>', '<Output valueReference="102"/>'),
    "binary": ('<Binary name="blob" valueReference="103" causality="input"><Start value="00"/></Binary>', ""),
    "parameter": ('<Float32 name="g32" valueReference="104" causality="parameter" variability="fixed" start="1"/>', ""),
}


def _variant(fmu: Path, out: Path, kind: str) -> Path:
    """``fmu`` with one extra variable in its modelDescription.xml (the binary unchanged)."""
    variable, output = _EXTRA_VARIABLES[kind]
    target = out / f"{kind}.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                text = text.replace("</ModelVariables>", f"  {variable}\n  </ModelVariables>")
                text = text.replace('    <InitialUnknown valueReference="2"', f'    {output}\n    <InitialUnknown valueReference="2"'
                                    if output else '    <InitialUnknown valueReference="2"', 1)
                data = text.encode()
            dst.writestr(item, data)
    return target


def test_an_unconnected_port_the_master_does_not_run_does_not_refuse_the_fmu(
        fmi3_fmus: dict[str, Path], tmp_path: Path) -> None:
    """An input clock and a Float32 parameter nothing uses: the FMU runs (its other ports as
    without them); a binding on the clock is refused before the run, naming it."""
    for kind in ("clock", "parameter"):
        fmu = _variant(fmi3_fmus["f3"], tmp_path, kind)
        system = SystemDescription("f", (Component("f", str(fmu)),))
        r = run(system, RunOptions(step_size=H, stop_time=1.0, parameters={"f.u": 0.5}))
        assert r.status == "completed" and r["f.z"][-1] == pytest.approx(0.5)
    fmu = _variant(fmi3_fmus["f3"], tmp_path, "clock")
    csv = tmp_path / "out.csv"
    with pytest.raises(SystemValidationError) as refused:
        run(SystemDescription("f", (Component("f", str(fmu)),)),
            RunOptions(step_size=H, stop_time=1.0, parameters={"f.tick": True}), csv_path=csv)
    assert "parameter override f.tick: 'tick' is a clock: this master runs no clocks" in str(refused.value)
    assert not csv.exists()


def test_an_fmi3_fmu_without_a_binary_for_this_platform_is_refused(fmi3_fmus: dict[str, Path], tmp_path: Path) -> None:
    target = tmp_path / "nobinary.fmu"
    with zipfile.ZipFile(fmi3_fmus["f3"]) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(SystemValidationError) as refused:
        run(SystemDescription("f", (Component("f", str(target)),)), RunOptions(step_size=H, stop_time=1.0))
    assert "has no binary for this platform (binaries/x86_64-linux/Native3Feedthrough.so" in str(refused.value)
    shutil.rmtree(tmp_path / "unused", ignore_errors=True)
