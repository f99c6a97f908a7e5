"""scripts/fmu_corpus.py's own logic, on made-up outcomes (no FMU is run here): the experiment
every engine runs, the comparison with fmpy (tolerance, NaN gaps, the time points two engines
share), the causes it names for a difference, and the markdown table and summary."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fc():
    spec = importlib.util.spec_from_file_location("fmu_corpus", ROOT / "scripts" / "fmu_corpus.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["fmu_corpus"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def outcome(fc, engine, time, **columns):
    return fc.Outcome(engine, "completed", time=list(time), columns={k: list(v) for k, v in columns.items()})


def info(fc, name="Tool/origin/M.fmu", kind="CS"):
    folder = Path("/corpus")
    return fc.FmuInfo(folder / name, name.split("/")[0], "Tool 1.0", "2.0", (kind,), ("y",),
                      fc.experiment_for((kind,), 0.0, 1.0, 0.25, 2000))


def test_the_experiment_comes_from_the_default_experiment_and_is_cut_at_max_steps(fc):
    e = fc.experiment_for(("CS", "ME"), 1.0, 3.0, 0.5, 2000)
    assert (e.kind, e.start, e.step, e.steps, e.stop, e.truncated_from) == ("CS", 1.0, 0.5, 4, 3.0, None)
    e = fc.experiment_for(("CS",), None, 1000.0, 0.001, 2000)
    assert (e.steps, e.stop, e.truncated_from) == (2000, 2.0, 1000.0)
    e = fc.experiment_for(("ME",), None, None, None, 2000)  # no DefaultExperiment: 1 s, step <= 0.01
    assert (e.kind, e.stop, e.step, e.steps) == ("ME", 1.0, 1.0 / 500, 500)
    assert fc.experiment_for(("CS",), 0.0, 3500.0, None, 2000).step == fc.DEFAULT_STEP


def test_compare_finds_the_output_beyond_the_tolerance_at_the_common_time_points(fc):
    ref = outcome(fc, "fmpy", [0, 0.5, 1.0], y=[1.0, 2.0, 3.0], z=[0.0, 100.0, 0.0])
    # libcosim-like: no row at the stop time; z off by 1e-8 relative to its scale 100
    other = outcome(fc, "master", [0, 0.5], y=[1.0, 2.0], z=[0.0, 100.0 + 1e-6])
    c = fc.compare(ref, other, 1e-12, 1e-9)
    assert (c.points, c.columns, c.exceeded, c.worst) == (2, 2, ("z",), "z")
    assert c.max_abs == pytest.approx(1e-6)
    assert not c.agrees
    assert fc.compare(ref, other, 1e-12, 1e-7).agrees  # 1e-6 <= 1e-7 * 100


def test_a_nan_on_one_side_is_a_gap_and_equal_infinities_agree(fc):
    ref = outcome(fc, "fmpy", [0, 1, 2], y=[1.0, math.inf, 3.0])
    other = outcome(fc, "master", [0, 1, 2], y=[1.0, math.inf, math.nan])
    c = fc.compare(ref, other, 0.0, 0.0)
    assert (c.gaps, c.exceeded, c.max_abs) == (1, (), 0.0)
    assert c.agrees


def test_missing_outputs_are_listed_and_nothing_in_common_does_not_agree(fc):
    ref = outcome(fc, "fmpy", [0, 1], y=[0.0, 1.0], w=[0.0, 0.0])
    c = fc.compare(ref, outcome(fc, "master", [0, 1], y=[0.0, 1.0]), 0.0, 0.0)
    assert c.missing == ("w",) and c.agrees
    assert not fc.compare(ref, outcome(fc, "master", [5, 6], y=[0.0, 1.0]), 0.0, 0.0).agrees


def test_a_result_one_step_early_is_recognised(fc):
    ref = outcome(fc, "fmpy", [0, 1, 2, 3], y=[0.0, 1.0, 2.0, 3.0])
    early = outcome(fc, "master", [0, 1, 2, 3], y=[1.0, 2.0, 3.0, math.nan])
    assert not fc.compare(ref, early, 0.0, 0.0).agrees
    assert fc.compare(fc.one_step_later(ref), early, 0.0, 0.0).agrees
    assert not fc.compare(fc.one_step_later(ref), ref, 0.0, 0.0).agrees


def test_a_difference_within_fmpys_own_spread_is_ill_conditioning(fc):
    ref = outcome(fc, "fmpy", [0, 1], y=[0.0, 1.0])
    wiggled = outcome(fc, "fmpy", [0, 1], y=[0.0, 1.01])
    near = fc.compare(ref, outcome(fc, "master", [0, 1], y=[0.0, 1.05]), 0.0, 1e-9)
    far = fc.compare(ref, outcome(fc, "master", [0, 1], y=[0.0, 1.5]), 0.0, 1e-9)
    spread = fc.compare(ref, wiggled, 0.0, 0.0)
    assert fc.within_spread(near, [spread], 0.0)
    assert not fc.within_spread(far, [spread], 0.0)
    # the engine's own one-ulp spread counts too (the largest of the spreads given)
    own = fc.compare(outcome(fc, "master", [0, 1], y=[0.0, 1.5]), outcome(fc, "master", [0, 1], y=[0.0, 1.45]),
                     0.0, 0.0)
    assert fc.within_spread(far, [spread, own], 0.0)
    assert not fc.within_spread(far, [spread, fc.compare(ref, ref, 0.0, 0.0)], 0.0)


def rows_for_table(fc):
    agree = fc.Row(info(fc, "A/x/Good.fmu"), {"master": outcome(fc, "master", [0, 1], y=[0, 1]),
                                              "fmpy": outcome(fc, "fmpy", [0, 1], y=[0, 1])}, {})
    agree.comparisons["master"] = fc.compare(agree.outcomes["fmpy"], agree.outcomes["master"], 0, 0)
    refused = fc.Row(info(fc, "B/x/Old.fmu"), {"master": fc.Outcome("master", "refused", "FMI 1.0 | not run"),
                                               "fmpy": outcome(fc, "fmpy", [0, 1], y=[0, 1])}, {})
    silent = fc.Row(info(fc, "B/x/Bad.fmu"), {"master": outcome(fc, "master", [0, 1], y=[0, 2]),
                                              "fmpy": outcome(fc, "fmpy", [0, 1], y=[0, 1])}, {})
    silent.comparisons["master"] = fc.compare(silent.outcomes["fmpy"], silent.outcomes["master"], 0, 0)
    shaky = fc.Row(info(fc, "C/x/Shaky.fmu"), dict(silent.outcomes), dict(silent.comparisons),
                   {"master": "ill-conditioned"})
    return [agree, refused, silent, shaky]


def test_the_table_marks_refusals_and_silent_differences_and_counts_them(fc):
    rows = rows_for_table(fc)
    text = fc.report(rows, ["master", "fmpy"], Path("/corpus"), "python scripts/fmu_corpus.py /corpus")
    lines = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| ")}
    assert "ran, ok 0" in lines["| A/x/Good"]
    assert "refused" in lines["| B/x/Old"] and "FMI 1.0 \\| not run" in lines["| B/x/Old"]  # escaped pipe
    assert "**SILENTLY DIFFERENT**" in lines["| B/x/Bad"] and "**differs** 1" in lines["| B/x/Bad"]
    assert "SILENTLY" not in lines["| C/x/Shaky"] and "(ill-conditioned)" in lines["| C/x/Shaky"]
    assert "- 4 FMUs from 3 tools: A 1, B 2, C 1." in text
    assert "- master: completed 3, refused 1; compared with fmpy 3: agree 1, different 2 " \
           "(ill-conditioned 1, unexplained 1)." in text
    assert "not ill-conditioning): 1 (x/Bad)." in text
    assert "\nMade by `python scripts/fmu_corpus.py /corpus` on " in text


def test_the_report_says_it_predates_fmi1_while_the_master_refuses_fmi1(fc):
    rows = rows_for_table(fc)
    assert "Made before the master ran FMI 1.0" not in fc.report(rows, ["master", "fmpy"], Path("/corpus"), "c")
    rows[1].info.fmi_version = "1.0"  # the refused one
    text = fc.report(rows, ["master", "fmpy"], Path("/corpus"), "c")
    assert "Made before the master ran FMI 1.0 and model exchange: it refuses 1 of the 1 FMI 1.0 FMUs." in text


def test_the_master_in_a_system_that_differs_is_silently_different_too(fc):
    """A completed run of the ``system`` engine (the FMU fed by constant sources) that differs
    from fmpy flags the row, as the lone master's does; ill-conditioning does not."""
    ref = outcome(fc, "fmpy", [0, 0.5, 1.0], y=[1.0, 2.0, 3.0])
    alone = outcome(fc, "master", [0, 0.5, 1.0], y=[1.0, 2.0, 3.0])
    fed = outcome(fc, "system", [0, 0.5, 1.0], y=[1.0, 2.0, 3.5])
    row = fc.Row(info(fc), {"fmpy": ref, "master": alone, "system": fed},
                 {e: fc.compare(ref, o, *fc.tolerance(e, "CS")) for e, o in (("master", alone), ("system", fed))})
    assert not row.different("master") and row.different("system")
    assert row.silently_different()
    assert "**SILENTLY DIFFERENT**" in fc.notes_cell(row)
    row.causes["system"] = "ill-conditioned"
    assert not row.silently_different()
