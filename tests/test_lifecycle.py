"""The master and the CLI with FMUs as other tools export them (issue 27): the mainstream hosts'
call order (fmi2SetupExperiment before the parameters and start values), the read-back
guard (a value the run set that an FMU reports otherwise after its initialization is named
in a warning, or refuses the run with ``--refuse-ignored-values``), ``run X.fmu`` (one FMU
alone), the ``controller.h`` step rule for swapped-in controllers without ``h``, and the rows
at t_k of an algebraic loop (NativeLoopMass and NativeLoopSpring: F = k (xs - x) - d v feeds a
mass whose outputs are declared to depend on F), and lenient reading (NativeEnumInput: an
Enumeration input without variability, which fails fmpy's strict validation; ``--strict``
refuses it).

Two hand-written C fixtures stand for the quirks (tests/fixtures):

* NativeSetupResets resets every variable in fmi2SetupExperiment (as 20-sim's FMUs do);
  x = x0 + k t.
* NativeIgnoresSet keeps k's start value 1 when k is set (fmi2OK); y = c + k t.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.common.results_csv import read_results
from rapm_cosim.master import Component, Connection, CosimError, RunOptions, SystemDescription, run, write_ssd
from rapm_cosim.master.initialization import same_value

FIXTURES = Path(__file__).parent / "fixtures"
H = 0.1
T = np.arange(11) * H
pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


@pytest.fixture(scope="module")
def lifecycle_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The C fixtures, compiled (rapm_cosim.build.native.build_native_fixture)."""
    from rapm_cosim.build.native import build_native_fixture

    out = tmp_path_factory.mktemp("lifecycle_fmus")
    names = {"resets": "native_setup_resets", "ignores": "native_ignores_set", "feedthrough": "native_feedthrough",
             "pd": "native_pd_si", "mass": "native_loop_mass", "spring": "native_loop_spring"}
    fmus = {k: build_native_fixture(out, FIXTURES / d, "CoSimulation") for k, d in names.items()}
    # a Simulink export's quirk: fmpy's strict validation fails (built without validating)
    fmus["enum"] = build_native_fixture(out, FIXTURES / "native_enum_input", "CoSimulation", validate=False)
    return fmus


def _alone(fmu: Path, name: str = "a") -> SystemDescription:
    return SystemDescription(name, (Component(name, str(fmu)),))


# ---------------------------------------------------------------------------- the order


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_values_set_after_setup_experiment_survive_an_fmu_that_resets_there(
        lifecycle_fmus: dict[str, Path], algorithm: str) -> None:
    import fmpy

    fmu = lifecycle_fmus["resets"]
    ours = run(_alone(fmu), RunOptions(step_size=H, stop_time=1.0, algorithm=algorithm,
                                       parameters={"a.k": 3.0, "a.x0": 2.0}))
    # x = x0 + k t with the values set (the old order, set then fmi2SetupExperiment, gave x = t)
    assert ours["a.x"] == pytest.approx(2.0 + 3.0 * T, rel=1e-12, abs=1e-15)
    assert not [w for w in ours.warnings if "a.k" in w or "a.x0" in w]
    theirs = fmpy.simulate_fmu(str(fmu), step_size=H, stop_time=1.0, start_values={"k": 3.0, "x0": 2.0},
                               output=["x"])
    assert list(ours.time) == pytest.approx(list(theirs["time"]), abs=1e-12)
    assert ours["a.x"] == pytest.approx(theirs["x"], rel=1e-12, abs=1e-15)


# ---------------------------------------------------------------------------- read-back


def test_a_value_the_fmu_ignores_is_named_in_a_warning(lifecycle_fmus: dict[str, Path]) -> None:
    import fmpy

    fmu = lifecycle_fmus["ignores"]
    with pytest.warns(UserWarning, match=r"a\.k: the run set 3\.0, the FMU reports 1\.0"):
        ours = run(_alone(fmu), RunOptions(step_size=H, stop_time=1.0, parameters={"a.k": 3.0, "a.c": 2.0}))
    ignored = [w for w in ours.warnings if "the FMU reports" in w]
    assert ignored == ["a.k: the run set 3.0, the FMU reports 1.0 after its initialization "
                       "(it ignored or reset the value)"]  # c was kept: not named
    # what the FMU computes with its own k: y = c + 1 t, as fmpy gives it
    assert ours["a.y"] == pytest.approx(2.0 + T, rel=1e-12, abs=1e-15)
    theirs = fmpy.simulate_fmu(str(fmu), step_size=H, stop_time=1.0, start_values={"k": 3.0, "c": 2.0},
                               output=["y"])
    assert ours["a.y"] == pytest.approx(theirs["y"], rel=1e-12, abs=1e-15)


def test_refuse_ignored_values_refuses_before_the_first_step(lifecycle_fmus: dict[str, Path]) -> None:
    with pytest.raises(CosimError) as info:
        run(_alone(lifecycle_fmus["ignores"]),
            RunOptions(step_size=H, stop_time=1.0, parameters={"a.k": 3.0}, refuse_ignored_values=True))
    err = info.value
    assert err.status == "refused" and err.phase == "initialise" and err.component == "a"
    assert "a.k: the run set 3.0, the FMU reports 1.0" in str(err)
    assert err.result is not None and err.result.rows == 0
    # a value the FMU keeps is not refused
    kept = run(_alone(lifecycle_fmus["ignores"]),
               RunOptions(step_size=H, stop_time=1.0, parameters={"a.c": 2.0}, refuse_ignored_values=True))
    assert kept.status == "completed" and kept["a.y"] == pytest.approx(2.0 + T)


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rapm_cosim", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def test_the_cli_warns_and_writes_the_warning_into_metrics_json(
        lifecycle_fmus: dict[str, Path], tmp_path: Path, run_process: object) -> None:
    ssd = write_ssd(_alone(lifecycle_fmus["ignores"]), tmp_path / "alone.ssd", link_fmus=True)
    proc = _cli(["run", str(ssd), "--out", str(tmp_path / "out"), "--step", "0.1", "--stop-time", "1",
                 "--param", "a.k=3", "--param", "a.c=2"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "warning: a.k: the run set 3.0, the FMU reports 1.0" in proc.stderr
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert doc["status"] == "completed"
    assert any(w.startswith("a.k: the run set 3.0, the FMU reports 1.0") for w in doc["warnings"])


def test_the_cli_refuses_with_refuse_ignored_values(
        lifecycle_fmus: dict[str, Path], tmp_path: Path, run_process: object) -> None:
    ssd = write_ssd(_alone(lifecycle_fmus["ignores"]), tmp_path / "alone.ssd", link_fmus=True)
    out = tmp_path / "out"
    proc = _cli(["run", str(ssd), "--out", str(out), "--step", "0.1", "--stop-time", "1",
                 "--param", "a.k=3", "--refuse-ignored-values"], tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "a.k: the run set 3.0, the FMU reports 1.0" in proc.stderr and "refused" in proc.stderr
    assert "partial results" not in proc.stderr
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["status"] == "failed" and doc["rows"] == 0 and "a.k: the run set 3.0" in doc["error"]
    assert len(read_results(out / "results.csv")["time"]) == 0  # no first step


# ------------------------------------------------------------------- the comparison rule


def test_same_value_rules() -> None:
    assert same_value("Real", 0.1, 0.1)
    assert same_value("Real", 0.1, float(np.float32(0.1)))  # stored in single precision
    assert not same_value("Real", 0.1, 0.1 + 2**-56)  # any other difference, however small
    assert not same_value("Real", 3.0, 1.0)
    assert same_value("Real", float("nan"), float("nan"))
    assert same_value("Real", 1e300, 1e300) and not same_value("Real", 1e300, float("inf"))
    assert same_value("Integer", 3, 3) and not same_value("Integer", 3, 4)
    assert same_value("Enumeration", 2, 2) and not same_value("Enumeration", 2, 1)
    assert same_value("Boolean", True, 1) and not same_value("Boolean", True, 0)
    assert same_value("String", "a", "a") and not same_value("String", "a", "b")


# ------------------------------------------------------------------------------ the CLI


def test_run_one_fmu_alone_with_its_default_experiment(
        lifecycle_fmus: dict[str, Path], tmp_path: Path, run_process: object) -> None:
    fmu = lifecycle_fmus["feedthrough"]  # NativeFeedthrough: DefaultExperiment 0..1 s, 0.1 s
    proc = _cli(["run", str(fmu), "--out", str(tmp_path / "out")], tmp_path)
    assert proc.returncode == 0, proc.stderr
    r = read_results(tmp_path / "out" / "results.csv")
    assert list(r["time"]) == pytest.approx(list(T), abs=1e-12)
    # every output recorded; the input u at its start value 0: y = u + time = t, z = 0
    assert {"NativeFeedthrough.y", "NativeFeedthrough.z", "NativeFeedthrough.p", "NativeFeedthrough.q"} <= set(r)
    assert r["NativeFeedthrough.y"] == pytest.approx(T, abs=1e-15)
    assert r["NativeFeedthrough.z"] == pytest.approx(np.zeros(11), abs=0)
    # --param on the component named after the file
    proc = _cli(["run", str(fmu), "--out", str(tmp_path / "half"), "--param", "NativeFeedthrough.u=0.5"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    r = read_results(tmp_path / "half" / "results.csv")
    assert r["NativeFeedthrough.y"] == pytest.approx(0.5 + T, rel=1e-12)


def test_run_of_a_file_that_is_no_fmu_says_so(tmp_path: Path, run_process: object) -> None:
    bad = tmp_path / "broken.fmu"
    bad.write_text("not a zip")
    proc = _cli(["run", str(bad), "--out", str(tmp_path / "out")], tmp_path)
    assert proc.returncode == 2
    assert "component 'broken': cannot read the FMU" in proc.stderr
    assert "XML" not in proc.stderr and "Traceback" not in proc.stderr


def test_the_step_rule_applies_only_to_a_controller_that_declares_h(
        fmu_dir: Path, lifecycle_fmus: dict[str, Path], tmp_path: Path) -> None:
    common = ["--fmu-dir", str(fmu_dir), "--stop-time", "0.02", "--step", "0.002"]
    # the shipped controller has h = 1 ms: another step is refused, naming controller.h
    proc = _cli(["run", "rose-ctc", "--out", str(tmp_path / "shipped"), *common], tmp_path)
    assert proc.returncode == 2 and "controller.h" in proc.stderr
    # a swapped-in controller without h (PdSi) runs at any step
    proc = _cli(["run", "rose-ctc", "--out", str(tmp_path / "pd"), "--fmu", f"controller={lifecycle_fmus['pd']}",
                 *common], tmp_path)
    assert proc.returncode == 0, proc.stderr
    r = read_results(tmp_path / "pd" / "results.csv")
    assert r["time"][1] == pytest.approx(0.002) and len(r["time"]) == 11


def test_the_fmu_option_names_fmi_3(run_process: object, tmp_path: Path) -> None:
    proc = _cli(["run", "--help"], tmp_path)
    assert proc.returncode == 0 and "FMI 2.0 or FMI 3.0" in " ".join(proc.stdout.split())


# ------------------------------------------------------------------ rows at t_k in a loop


def _oscillator(fmus: dict[str, Path]) -> SystemDescription:
    """The mass a first: the loop a -> b -> a is broken at a (it steps first in Gauss-Seidel)."""
    return SystemDescription("oscillator", (Component("a", str(fmus["mass"])), Component("b", str(fmus["spring"]))),
                             (Connection("a", "x", "b", "x"), Connection("a", "v", "b", "v"),
                              Connection("b", "F", "a", "F")))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_every_row_of_an_algebraic_loop_holds_values_of_t_k(lifecycle_fmus: dict[str, Path], algorithm: str) -> None:
    r = run(_oscillator(lifecycle_fmus), RunOptions(step_size=0.01, stop_time=0.5, algorithm=algorithm,
                                                    parameters={"b.d": 0.5, "a.v0": 0.2}))
    # the first row is the initial value: x0 = -1, v0 = 0.2, F = 5 (0 + 1) - 0.5 0.2 = 4.9
    assert r["a.x"][0] == -1.0 and r["a.v"][0] == 0.2 and r["b.F"][0] == 5.0 * (0.0 - -1.0) - 0.5 * 0.2
    # every row: the force from the mass's x and v of the same row (not of the row after)
    assert r["b.F"] == pytest.approx(5.0 * (0.0 - r["a.x"]) - 0.5 * r["a.v"], rel=1e-15, abs=1e-15)
    assert np.ptp(r["a.x"]) > 0.1  # it moves


def test_gauss_seidel_and_jacobi_give_the_same_first_row_of_a_loop(lifecycle_fmus: dict[str, Path]) -> None:
    rows = [run(_oscillator(lifecycle_fmus), RunOptions(step_size=0.01, stop_time=0.1, algorithm=a))
            for a in ("gauss-seidel", "jacobi")]
    for name in ("a.x", "a.v", "b.F"):
        assert rows[0][name][0] == rows[1][name][0], name
    assert rows[0]["b.F"][0] == 5.0


# -------------------------------------------------------------------------- lenient reading


def test_a_harmless_validation_problem_runs_with_a_warning(lifecycle_fmus: dict[str, Path]) -> None:
    import fmpy

    fmu = lifecycle_fmus["enum"]
    with pytest.raises(Exception, match="must have variability"):
        fmpy.read_model_description(str(fmu), validate=True)  # the quirk
    with pytest.warns(UserWarning, match=r'fails strict validation, run anyway: The variable "mode" .* is of type '
                                         r'Enumeration and must have variability != "continuous"'):
        ours = run(_alone(fmu), RunOptions(parameters={"a.mode": "high"}))
    # y = k mode + time with mode = high (2), k = 1.5; the DefaultExperiment's 0.1 s steps
    assert ours["a.y"] == pytest.approx(3.0 + T, rel=1e-12)
    theirs = fmpy.simulate_fmu(str(fmu), validate=False, step_size=H, stop_time=1.0, start_values={"mode": 2},
                               output=["y"])
    assert ours["a.y"] == pytest.approx(theirs["y"], rel=1e-12)


def test_strict_refuses_a_harmless_validation_problem(lifecycle_fmus: dict[str, Path]) -> None:
    from rapm_cosim.master import SystemValidationError

    with pytest.raises(SystemValidationError, match="must have variability"):
        run(_alone(lifecycle_fmus["enum"]), RunOptions(strict=True))


def test_a_harmful_validation_problem_is_refused_without_strict(tmp_path: Path, lifecycle_fmus: dict[str, Path]) -> None:
    import zipfile

    from rapm_cosim.master import SystemValidationError

    # the same FMU with an output in a unit it does not define (the master converts by units):
    # refused in any case
    bad = tmp_path / "Dup.fmu"
    with zipfile.ZipFile(lifecycle_fmus["enum"]) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'<Real/>', b'<Real unit="mm"/>', 1)
            dst.writestr(item, data)
    with pytest.raises(SystemValidationError, match='The unit "mm" of variable "y"') as info:
        run(_alone(bad), RunOptions())
    assert "must have variability" in str(info.value)  # every problem named


def test_the_cli_runs_the_quirk_and_refuses_it_with_strict(
        lifecycle_fmus: dict[str, Path], tmp_path: Path, run_process: object) -> None:
    fmu = str(lifecycle_fmus["enum"])
    proc = _cli(["run", fmu, "--out", str(tmp_path / "lenient")], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "fails strict validation, run anyway" in proc.stderr and "--strict" in proc.stderr
    proc = _cli(["run", fmu, "--out", str(tmp_path / "strict"), "--strict"], tmp_path)
    assert proc.returncode == 2
    assert 'The variable "mode"' in proc.stderr and "must have variability" in proc.stderr
    assert not (tmp_path / "strict").exists()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_feedthrough_value_after_a_sampled_source_agrees_with_the_row(
        lifecycle_fmus: dict[str, Path], algorithm: str) -> None:
    # a.q samples a.u = 0.5 in its step (discrete, start 0), b.y = b.u + time with b.u = a.q: in
    # every row b.y is the row's a.q plus t (Gauss-Seidel: a.q held from t_k, 0.5 from row 0)
    fmu = str(lifecycle_fmus["feedthrough"])
    system = SystemDescription("sampled", (Component("a", fmu), Component("b", fmu)), (Connection("a", "q", "b", "u"),))
    r = run(system, RunOptions(step_size=H, stop_time=1.0, algorithm=algorithm, parameters={"a.u": 0.5}))
    q, y = r["a.q"], r["b.y"]
    if algorithm == "gauss-seidel":
        assert q[0] == 0.5 and np.isnan(q[-1])
        q, y, t = q[:-1], y[:-1], T[:-1]
    else:
        assert q[0] == 0.0 and q[1] == 0.5
        t = T
    assert y == pytest.approx(q + t, rel=1e-12, abs=1e-15)
