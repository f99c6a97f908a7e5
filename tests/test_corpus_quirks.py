"""Hand-written C FMUs that behave like FMUs of the corpus (scripts/fmu_corpus.py, docs/fmu_corpus.md),
each checked against ``fmpy.simulate_fmu`` and analytic values.

* NativeLateStart (tests/fixtures/native_late_start), like Hopsan 2.23's stimulus FMUs: a
  DefaultExperiment with startTime = 20 s and no stopTime (fmpy stops at start + 1 s); y = time,
  a step stimulus s = 1 at the start, 100 after it, and t_start, the start time it was given.
* NativeTolerance (tests/fixtures/native_tolerance), like Dymola's co-simulation FMUs: it
  integrates x' = -x with the tolerance fmi2SetupExperiment gives (Euler substeps of at most
  100 tol; one per step without a tolerance), so a host that passes the DefaultExperiment
  tolerance (fmpy, the master) and one that passes none differ.
* NativeDiscreteNoDeps (tests/fixtures/native_discrete_nodeps), like OSP's quarter-truck Wheel:
  a continuous model (x' = u, f = 3 x + u) whose outputs are declared discrete with no
  dependencies attribute; row t_k holds the values of t_k as fmpy records them.
* NativeDuplicateNames (tests/fixtures/native_duplicate_names), like OSP's FMI 1.0 DPController:
  two names declared twice with different value references (e, internal: 10 t and 20 t; p, a
  parameter: 1 and 2); y = k + t, z = t + p + 10 p. It runs with a warning naming them while
  the run neither sets, connects nor records them; a run that does is refused naming them.
* NativeStrictStop (tests/fixtures/native_strict_stop), like 20-sim 4.7.0's FMI 1.0 FMUs: a step
  that ends after the stop time it was given, by any amount, is an error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.master import Component, Connection, RunOptions, SystemDescription, run
from rapm_cosim.master.errors import CosimWarning, SystemValidationError

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="module")
def corpus_quirk_fmus(tmp_path_factory) -> dict[str, Path]:
    """The C fixtures, compiled (rapm_cosim.build.native.build_native_fixture)."""
    from rapm_cosim.build.native import build_native_fixture

    out = tmp_path_factory.mktemp("corpus_quirks")
    fmus = {name: build_native_fixture(out, FIXTURES / folder, "CoSimulation")
            for name, folder in (("late_start", "native_late_start"), ("tolerance", "native_tolerance"),
                                 ("discrete_nodeps", "native_discrete_nodeps"), ("strict_stop", "native_strict_stop"))}
    # fmpy's validation refuses its modelDescription (the duplicate names): built unvalidated
    fmus["duplicates"] = build_native_fixture(out, FIXTURES / "native_duplicate_names", "CoSimulation",
                                              validate=False)
    return fmus


def _alone(fmu: Path) -> SystemDescription:
    return SystemDescription(name="alone", components=(Component(name="c", source=str(fmu)),))


def test_fmpy_runs_the_late_start_fmu_from_its_default_experiment(corpus_quirk_fmus):
    from fmpy import simulate_fmu

    r = simulate_fmu(str(corpus_quirk_fmus["late_start"]), output_interval=0.1)
    np.testing.assert_allclose(r["time"], 20.0 + 0.1 * np.arange(11), rtol=0, atol=1e-12)  # stop = start + 1
    np.testing.assert_array_equal(r["y"], r["time"])
    assert set(r["t_start"]) == {20.0}
    assert r["s"][0] == 1.0 and set(r["s"][1:]) == {100.0}


def test_the_master_started_at_20_s_gives_fmpys_rows(corpus_quirk_fmus):
    from fmpy import simulate_fmu

    fmu = corpus_quirk_fmus["late_start"]
    system = SystemDescription(name="late", components=(Component(name="stim", source=str(fmu)),))
    ours = run(system, RunOptions(start_time=20.0, stop_time=21.0, step_size=0.1))
    assert ours.status == "completed"
    np.testing.assert_allclose(ours.time, 20.0 + 0.1 * np.arange(11), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.columns["stim.y"], ours.time, rtol=0, atol=1e-12)
    assert set(ours.columns["stim.t_start"]) == {20.0}
    theirs = simulate_fmu(str(fmu), start_time=20.0, stop_time=21.0, output_interval=0.1)
    for name in ("y", "s", "t_start"):
        np.testing.assert_allclose(ours.columns[f"stim.{name}"], theirs[name], rtol=0, atol=1e-12)


def _euler_decay(h: float, tolerance: float | None, n_steps: int) -> np.ndarray:
    """NativeTolerance's x(t_k): forward Euler of x' = -x in substeps of at most 100 tol."""
    n = 1 if tolerance is None else int(np.ceil(h / (100 * tolerance) - 1e-9))
    return (1 - h / n) ** (n * np.arange(n_steps + 1))


@pytest.mark.parametrize("tolerance", [None, 1e-6])
def test_the_fmu_gets_the_runs_tolerance_else_its_default_experiments_as_from_fmpy(corpus_quirk_fmus, tolerance):
    from fmpy import simulate_fmu

    fmu = corpus_quirk_fmus["tolerance"]
    ours = run(_alone(fmu), RunOptions(stop_time=1.0, step_size=0.1, tolerance=tolerance))
    assert ours.status == "completed"
    given = 1e-4 if tolerance is None else tolerance  # the DefaultExperiment's, else the run's
    assert set(ours.columns["c.tolerance"]) == {given}
    np.testing.assert_allclose(ours.columns["c.x"], _euler_decay(0.1, given, 10), rtol=1e-11, atol=0)
    theirs = simulate_fmu(str(fmu), output_interval=0.1, relative_tolerance=tolerance)
    np.testing.assert_allclose(ours.columns["c.x"], theirs["x"], rtol=0, atol=1e-14)
    # a host that passes no tolerance (libcosim, Ecos) gets one substep per step: visibly other values
    assert np.max(np.abs(ours.columns["c.x"] - _euler_decay(0.1, None, 10))) > 1e-3


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_discrete_outputs_without_dependencies_are_recorded_at_t_k_as_fmpy_records_them(corpus_quirk_fmus,
                                                                                        algorithm):
    from fmpy import simulate_fmu

    fmu = corpus_quirk_fmus["discrete_nodeps"]
    with pytest.warns(CosimWarning, match="unconnected inputs of 'c' keep their start values: u"):
        ours = run(_alone(fmu), RunOptions(stop_time=1.0, step_size=0.1, algorithm=algorithm))
    assert ours.status == "completed"
    t = 0.1 * np.arange(11)
    np.testing.assert_allclose(ours.time, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.columns["c.x"], 1 + 2 * t, rtol=0, atol=1e-12)  # x(0) = 1, x' = u = 2
    np.testing.assert_allclose(ours.columns["c.f"], 3 * (1 + 2 * t) + 2, rtol=0, atol=1e-12)
    theirs = simulate_fmu(str(fmu), output_interval=0.1)
    for name in ("x", "f"):
        np.testing.assert_allclose(ours.columns[f"c.{name}"], theirs[name], rtol=0, atol=1e-12)


def test_duplicate_names_the_run_does_not_use_run_with_a_warning_naming_them(corpus_quirk_fmus):
    from fmpy import simulate_fmu

    fmu = corpus_quirk_fmus["duplicates"]
    with pytest.warns(CosimWarning) as caught:
        ours = run(_alone(fmu), RunOptions(stop_time=1.0, step_size=0.1))
    messages = [str(w.message) for w in caught]
    for name in ("e", "p"):
        assert any(f'The variable name "{name}"' in m and "is not unique" in m and "--strict" in m
                   for m in messages), messages
    assert ours.status == "completed"
    t = 0.1 * np.arange(11)
    np.testing.assert_allclose(ours.columns["c.y"], 1 + t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.columns["c.z"], t + 1 + 10 * 2, rtol=0, atol=1e-12)
    theirs = simulate_fmu(str(fmu), output_interval=0.1, validate=False)
    for name in ("y", "z"):
        np.testing.assert_allclose(ours.columns[f"c.{name}"], theirs[name], rtol=0, atol=1e-12)


def test_strict_refuses_duplicate_names(corpus_quirk_fmus):
    with pytest.raises(SystemValidationError, match='The variable name "e" .*is not unique'):
        run(_alone(corpus_quirk_fmus["duplicates"]), RunOptions(stop_time=1.0, step_size=0.1, strict=True))


@pytest.mark.parametrize(("options", "what", "name", "refs"), [
    ({"record": ["c.e"]}, "records", "e", "3, 4"),
    ({"parameters": {"c.p": 5.0}}, "sets", "p", "5, 6"),
])
def test_a_duplicate_name_the_run_records_or_sets_is_refused_naming_it(corpus_quirk_fmus, options, what, name, refs):
    with pytest.raises(SystemValidationError) as exc:
        run(_alone(corpus_quirk_fmus["duplicates"]), RunOptions(stop_time=1.0, step_size=0.1, **options))
    assert (f"component 'c': the run {what} {name!r}, which NativeDuplicateNames.fmu declares 2 times "
            f"(value references {refs}): which one is meant is ambiguous") in str(exc.value)


def test_a_duplicate_name_the_run_connects_is_refused_naming_it(corpus_quirk_fmus):
    fmu = str(corpus_quirk_fmus["duplicates"])
    system = SystemDescription(name="two", components=(Component(name="a", source=fmu), Component(name="b", source=fmu)),
                               connections=(Connection("a", "y", "b", "p"),))
    with pytest.raises(SystemValidationError) as exc:
        run(system, RunOptions(stop_time=1.0, step_size=0.1))
    assert exc.value.problems == ["component 'b': the run connects 'p', which NativeDuplicateNames.fmu declares 2 "
                                  "times (value references 5, 6): which one is meant is ambiguous; leave it out of "
                                  "the run or give the FMU unique names"]


def test_run_fmu_without_a_stop_time_is_refused_asking_for_it_and_runs_from_the_start_given_it(
        corpus_quirk_fmus, tmp_path, capsys):
    from rapm_cosim.app.cli import main
    from rapm_cosim.common.results_csv import read_results

    fmu = str(corpus_quirk_fmus["late_start"])  # DefaultExperiment startTime="20", no stopTime, no stepSize
    assert main(["run", fmu, "--out", str(tmp_path / "refused")]) == 2
    err = capsys.readouterr().err
    assert "no stop time: give one (RunOptions.stop_time; the command line: --stop-time)" in err
    assert "(the run starts at 20.0 s)" in err and "fmpy.simulate_fmu stops at start + 1 s" in err
    assert "no step size: give one (RunOptions.step_size; the command line: --step)" in err
    assert not (tmp_path / "refused" / "results.csv").exists()
    # given the stop time and the step: from the DefaultExperiment's start, as fmpy's rows
    assert main(["run", fmu, "--out", str(tmp_path / "ran"), "--stop-time", "21", "--step", "0.1"]) == 0
    cols = read_results(tmp_path / "ran" / "results.csv")
    np.testing.assert_allclose(cols["time"], 20.0 + 0.1 * np.arange(11), rtol=0, atol=1e-12)
    np.testing.assert_allclose(cols["NativeLateStart.y"], cols["time"], rtol=0, atol=1e-12)
    assert set(cols["NativeLateStart.t_start"]) == {20.0}


def test_the_stop_time_given_covers_the_last_step_where_the_grid_rounds_past_it(corpus_quirk_fmus):
    from fmpy import simulate_fmu

    fmu = corpus_quirk_fmus["strict_stop"]
    assert 1999 * 0.01 + 0.01 > 20.0  # the master's last step, t0 + (N-1) h + h, ends past 20 s
    ours = run(_alone(fmu), RunOptions(stop_time=20.0, step_size=0.01))
    assert ours.status == "completed" and len(ours.time) == 2001
    np.testing.assert_allclose(ours.columns["c.y"], 0.01 * np.arange(2001), rtol=0, atol=1e-9)
    theirs = simulate_fmu(str(fmu), output_interval=0.01)
    np.testing.assert_allclose(ours.columns["c.y"], theirs["y"], rtol=0, atol=1e-9)
