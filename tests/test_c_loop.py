"""The master's stepping loop in C (rapm_cosim.master.c_loop) against its Python loop: the same
results to the bit and the same failures, on the all-native systems, on a system whose
connection converts units (a hand-written C controller in mm), and on a C FMU that discards
(tests/fixtures/native_cs); which runs it takes, and the Python loop when there is no compiler."""

from __future__ import annotations

import logging
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rapm_cosim.master import Component, CosimError, RunOptions, SystemDescription, c_loop, run

FIXTURES = Path(__file__).parent / "fixtures"
pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


def _fake(name: str, fmi: str = "fmi2", slot_type: str = "Real", input_type: str = "Real",
          at_inputs: bool = False) -> SimpleNamespace:
    slot = SimpleNamespace(type=slot_type, read_at_inputs=at_inputs)
    link = SimpleNamespace(type=input_type)
    return SimpleNamespace(name=name, fmi=fmi, plan=SimpleNamespace(slots=[slot], inputs=[link]))


def test_the_c_loop_takes_fmi2_and_fmi3_components_that_exchange_real_values_only() -> None:
    assert c_loop.unsupported([_fake("a"), _fake("b")]) is None
    assert c_loop.unsupported([_fake("a"), _fake("b", fmi="fmi3")]) is None
    assert c_loop.unsupported([_fake("a"), _fake("b", fmi="fmi1")]) == "component 'b' is an fmi1 FMU"
    assert "other than Real" in str(c_loop.unsupported([_fake("a", slot_type="Integer")]))
    assert "other than Real" in str(c_loop.unsupported([_fake("a", input_type="Boolean")]))
    assert "read at its inputs" in str(c_loop.unsupported([_fake("a", at_inputs=True)]))


def test_rapm_cosim_loop_python_chooses_the_python_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RAPM_COSIM_LOOP", "python")
    assert c_loop.prepare_c_loop([_fake("a")], 1, [], 8) is None


class _Spy:
    """Counts the blocks the C loop steps (so a comparison cannot pass on two Python runs)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.blocks = 0
        steps = c_loop.CLoop.steps

        def counted(loop: c_loop.CLoop, *args: object, **kw: object):
            self.blocks += 1
            return steps(loop, *args, **kw)

        monkeypatch.setattr(c_loop.CLoop, "steps", counted)


def _both(monkeypatch: pytest.MonkeyPatch, fn):
    """(fn() through the C loop, fn() through the Python loop), the C loop checked to have run."""
    spy = _Spy(monkeypatch)
    monkeypatch.delenv("RAPM_COSIM_LOOP", raising=False)
    fast = fn()
    assert spy.blocks > 0, "the C loop did not run"
    monkeypatch.setenv("RAPM_COSIM_LOOP", "python")
    before = spy.blocks
    slow = fn()
    assert spy.blocks == before
    return fast, slow


def _same(a, b) -> None:
    assert a.status == b.status and a.end_time == b.end_time and a.reason == b.reason
    assert list(a.columns) == list(b.columns)
    assert np.array_equal(a.time, b.time)
    for name in a.columns:
        assert np.array_equal(a.columns[name], b.columns[name], equal_nan=True), name


@pytest.fixture(scope="module")
def systems(fmu_dir: Path) -> Path:
    """The FMU folder with the systems ``rapm-cosim build`` writes."""
    from rapm_cosim.app.building import write_systems

    write_systems(fmu_dir)
    return fmu_dir


@pytest.mark.parametrize("system", ["rose-ctc-native.ssd", "rose-rafsmsc-native.ssd",
                                    "rose-rafsmsc-native-uncertain.ssd", "rose-ctc-native-disturbance.ssd"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_c_loop_gives_the_python_loops_results_to_the_bit(systems: Path, monkeypatch: pytest.MonkeyPatch,
                                                              tmp_path: Path, system: str, algorithm: str) -> None:
    opts = RunOptions(stop_time=1.0, algorithm=algorithm)
    csvs: list[Path] = []

    def once():
        csvs.append(tmp_path / f"run{len(csvs)}.csv")
        return run(systems / system, opts, csv_path=csvs[-1])

    fast, slow = _both(monkeypatch, once)
    _same(fast, slow)
    assert fast.completed and len(fast.time) == 1001
    assert csvs[0].read_bytes() == csvs[1].read_bytes()
    # the rows kept in memory only when asked: the last row alone, the same
    lean, _ = _both(monkeypatch, lambda: run(systems / system, opts, keep_rows=False))
    assert lean.rows == 1001 and np.array_equal(lean.columns["plant.x"], slow.columns["plant.x"][-1:])


@pytest.fixture(scope="module")
def fmi3_systems(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of its own (the shared FMU folder holds FMI 2.0 builds only) with the FMI 2.0
    native FMUs and systems and their FMI 3.0 builds and systems."""
    import shutil

    from rapm_cosim.app.building import build_fmi3_native_fmus_and_systems, write_systems

    own = tmp_path_factory.mktemp("c_loop_fmi3")
    for fmu in fmu_dir.glob("*.fmu"):
        shutil.copy2(fmu, own / fmu.name)
    write_systems(own)
    build_fmi3_native_fmus_and_systems(own)
    return own


@pytest.mark.parametrize("system", ["rose-ctc-native", "rose-rafsmsc-native-uncertain"])
def test_fmi3_fmus_in_the_c_loop_give_the_python_loops_and_the_fmi2_builds_results(
        fmi3_systems: Path, monkeypatch: pytest.MonkeyPatch, system: str) -> None:
    name = system.replace("-native", "-native-fmi3")
    fast, slow = _both(monkeypatch, lambda: run(fmi3_systems / f"{name}.ssd", RunOptions(stop_time=1.0)))
    _same(fast, slow)
    fmi2 = run(fmi3_systems / f"{system}.ssd", RunOptions(stop_time=1.0))
    _same(fast, fmi2)


@pytest.fixture(scope="module")
def tool_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from fmi3_helpers import build_fmi3_fixture, build_through_adapter

    from rapm_cosim.build.native import build_native_fixture

    out = tmp_path_factory.mktemp("c_loop_fmus")
    fmus = {k: build_native_fixture(out, FIXTURES / d, "CoSimulation")
            for k, d in {"pd_mm": "native_pd_mm", "discard": "native_cs"}.items()}
    # NativeDiscard as FMI 3.0 (its discard with fmi2Terminated becomes terminateSimulation)
    fmus["discard3"] = build_through_adapter(out / "fmi3", FIXTURES / "native_cs" / "discard_cs.c",
                                             FIXTURES / "native_cs_fmi3" / "modelDescription.xml", 5)
    fmus["clock3"] = build_fmi3_fixture(out / "clock3", FIXTURES / "native3_clock")
    return fmus


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_converted_connection_gives_the_same_values_in_both_loops(
        systems: Path, tool_fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, algorithm: str) -> None:
    # the native loop with its controller swapped for one in mm: the plant's metres arrive
    # as factor * value + offset on the connections, in C as in Python
    def once():
        return run(systems / "rose-ctc-native.ssd",
                   RunOptions(stop_time=0.5, algorithm=algorithm, fmus={"controller": str(tool_fmus["pd_mm"])},
                              skip_unknown_parameters=True))

    fast, slow = _both(monkeypatch, once)
    _same(fast, slow)
    assert float(np.max(np.abs(fast.columns["controller.tau_a1"][:-1]))) > 0.0


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_linear_transformation_with_an_offset_is_factor_times_value_plus_offset_in_both_loops(
        tool_fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, algorithm: str) -> None:
    from rapm_cosim.master import Connection, LinearTransformation

    # a clock d.y = t [s] into the controller's x [mm] as x = 2 y + 0.5 (an SSP LinearTransformation, the
    # unit conversion suppressed)
    system = SystemDescription("t", (Component("d", str(tool_fmus["discard"])), Component("c", str(tool_fmus["pd_mm"]))),
                               (Connection("d", "y", "c", "x", transformation=LinearTransformation(2.0, 0.5),
                                           suppress_unit_conversion=True),))
    opts = RunOptions(step_size=0.25, stop_time=1.0, algorithm=algorithm, parameters={"d.discard_at": 1e9})
    fast, slow = _both(monkeypatch, lambda: run(system, opts))
    _same(fast, slow)
    # the input moves the torque (so the values compared carry the transformation)
    assert len(set(fast.columns["c.tau_a1"][:-1].tolist())) > 1


@pytest.mark.parametrize("params", [
    {"terminated_flag": True},  # a terminate request: the run ends, the row at t = 0.5 kept
    {},  # a discard without fmi2Terminated: a failure
    {"terminated_flag": True, "log_error": True},
    {"terminated_flag": True, "status_fails": True},
])
@pytest.mark.parametrize("fmu", ["discard", "discard3"])
def test_a_failing_step_ends_the_run_as_in_the_python_loop(tool_fmus: dict[str, Path],
                                                           monkeypatch: pytest.MonkeyPatch, params: dict,
                                                           fmu: str) -> None:
    system = SystemDescription("d", (Component("d", str(tool_fmus[fmu])),))
    opts = RunOptions(step_size=0.25, stop_time=1.0,
                      parameters={"d.discard_at": 0.5, **{f"d.{k}": v for k, v in params.items()}})

    def once():
        try:
            return run(system, opts)
        except CosimError as exc:
            return exc

    fast, slow = _both(monkeypatch, once)
    assert type(fast) is type(slow)
    if isinstance(fast, CosimError):
        assert str(fast) == str(slow) and fast.phase == slow.phase == "step"
        assert (fast.component, fast.time, fast.function, fast.status) == (slow.component, slow.time,
                                                                           slow.function, slow.status)
        _same(fast.result, slow.result)
        assert list(fast.result.time) == [0.0, 0.25]
    else:
        _same(fast, slow)
        assert fast.terminated and list(fast.time) == [0.0, 0.25, 0.5]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("stop_at", [0.5, 0.45, 1e300])
def test_an_fmi3_terminate_request_with_fmi3ok_ends_the_run_as_in_the_python_loop(
        tool_fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, algorithm: str, stop_at: float) -> None:
    # Clock3 (tests/fixtures/native3_clock): the step that reaches stop_at completes, returns
    # fmi3OK and sets terminateSimulation, lastSuccessfulTime = its end; two of them, so the
    # first one's values at the end are known too
    system = SystemDescription("c", (Component("a", str(tool_fmus["clock3"])), Component("b", str(tool_fmus["clock3"]))))
    opts = RunOptions(step_size=0.25, stop_time=1.0, algorithm=algorithm, parameters={"b.stop_at": stop_at})
    fast, slow = _both(monkeypatch, lambda: run(system, opts))
    _same(fast, slow)
    if stop_at > 1:
        assert fast.status == "completed" and list(fast.time) == [0.0, 0.25, 0.5, 0.75, 1.0]
    else:
        assert fast.terminated and fast.end_time == 0.5  # the end of the step that reached it
        assert fast.reason is not None and "terminateSimulation = true, lastSuccessfulTime = 0.5 s" in fast.reason


def test_without_a_compiler_the_python_loop_runs(systems: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RAPM_COSIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.delenv("CC", raising=False)
    assert c_loop.library() is None  # a cache folder of its own: nothing loaded from another test's
    spy = _Spy(monkeypatch)
    result = run(systems / "rose-ctc-native.ssd", RunOptions(stop_time=0.1))
    assert result.completed and spy.blocks == 0
    assert not (tmp_path / "cache").exists()


def test_a_loop_that_does_not_compile_is_reported_and_the_python_loop_runs(
        c_compiler: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        caplog: pytest.LogCaptureFixture) -> None:
    broken = tmp_path / "c_loop.c"
    broken.write_text("this is not C\n")
    monkeypatch.setattr(c_loop, "SOURCE", broken)
    monkeypatch.setenv("RAPM_COSIM_CACHE", str(tmp_path / "cache"))  # a folder of its own: compiled afresh
    with caplog.at_level(logging.WARNING, logger="rapm_cosim.master.c_loop"):
        assert c_loop.library() is None
    assert "compiling the master's C loop failed" in caplog.text
    assert list((tmp_path / "cache").iterdir()) == []  # no half-written library left
