"""Hand-written C FMUs that behave like FMUs of the corpus (scripts/fmu_corpus.py, docs/fmu_corpus.md),
each checked against ``fmpy.simulate_fmu`` and analytic values.

* NativeLateStart (tests/fixtures/native_late_start), like Hopsan 2.23's stimulus FMUs: a
  DefaultExperiment with startTime = 20 s and no stopTime (fmpy stops at start + 1 s); y = time,
  a step stimulus s = 1 at the start, 100 after it, and t_start, the start time it was given.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.master import Component, RunOptions, SystemDescription, run

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="module")
def corpus_quirk_fmus(tmp_path_factory) -> dict[str, Path]:
    """The C fixtures, compiled (rapm_cosim.build.native.build_native_fixture)."""
    from rapm_cosim.build.native import build_native_fixture

    out = tmp_path_factory.mktemp("corpus_quirks")
    return {"late_start": build_native_fixture(out, FIXTURES / "native_late_start", "CoSimulation")}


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
