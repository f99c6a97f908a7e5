"""The tuner's answer checked (rapm_cosim.study.tune_check): a dense grid for the CTC family,
restarts from other seeds for the others; run on a tiny budget (0.05 s runs, in process)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.study import tune_check as tc
from rapm_cosim.study.tune import KNOBS, TRAINING, Condition
from rapm_cosim.study.tune_search import StopRule

TINY = TRAINING.__class__("training", 1, TRAINING.seed, TRAINING.noise_seed, 0.05)


def test_the_grid_covers_the_search_bounds_in_the_search_coordinates():
    axes = tc.grid_axes("ctc")
    assert [len(a) for a in axes] == [9, 9] and len(tc.grid_candidates("ctc")) == 81
    kp, kd = KNOBS["ctc"]
    values = sorted({p["controller.kp_x"] for p in tc.grid_candidates("ctc")})
    assert values[0] == pytest.approx(kp.lo) and values[-1] == pytest.approx(kp.hi)
    assert np.allclose(np.diff(np.log10(values)), np.log10(kp.hi / kp.lo) / 8)  # log-spaced like the search
    assert len(tc.grid_candidates("ctc-integral")) == 6 ** 3
    assert len(KNOBS["ctc-sampled"]) > tc.GRID_MAX_KNOBS  # restarts, not a grid


def _pt(rms, tv):
    return {"label": "", "n": 4, "failed": 0, "unbounded": 0, "saturated": 0, "rms_e": rms, "tv_tau": tv}


def test_a_tuned_front_worse_than_the_grid_is_not_converged_at_those_levels():
    grid = [_pt(1.0, 1.0), _pt(0.5, 10.0)]
    assert all(ok for *_x, ok in tc.compare_fronts([_pt(1.02, 1.0), _pt(0.51, 10.0)], grid))
    levels = tc.compare_fronts([_pt(1.0, 1.0), _pt(0.8, 10.0)], grid)
    assert levels and not levels[-1][3] and levels[0][3]
    check = tc.GridCheck("ctc", Condition(), grid, [], levels)
    assert check.status.startswith("not converged at ") and "6.8" in check.status


def test_restarts_agree_within_five_percent_or_say_how_far_apart():
    assert tc.RestartCheck("rafsmsc", Condition(), 1.0, (1, 2, 3), (1.0, 1.04, 1.02)).status == "agree"
    far = tc.RestartCheck("rafsmsc", Condition(), 1.0, (1, 2, 3), (1.0, 1.3, 1.02))
    assert far.status == "disagree (30.0% apart)"


def test_the_restart_table_says_how_each_seed_stopped_and_how_far_the_tuners_own_answer_is_from_the_best():
    own_best = tc.RestartCheck("rafsmsc", Condition(), 1.0, (1, 2, 3), (1.0, 1.3, 1.02), ("converged",) * 3)
    beaten = tc.RestartCheck("rafsmsc", Condition(), 0.1, (1, 2, 3), (1.2, 1.0, 1.03), ("budget", "converged", "budget"))
    assert own_best.own_excess == 0.0 and beaten.own_excess == pytest.approx(0.2)
    text = "\n".join(tc.TuneCheck([], [own_best, beaten], 8).markdown())
    assert "| 1, 2, 3 | 1, 1.3, 1.02 | converged, converged, converged | 0 (the best) | disagree (30.0% apart) |" in text
    assert "| 1, 2, 3 | 1.2, 1, 1.03 | budget, converged, budget | 20.0% | disagree (20.0% apart) |" in text
    assert "The seeds agree within 5% in 0 of 2 searches; the tuner's own answer is within 5% of the best seed's J " \
           "in 1 of 2." in text


def test_the_cost_counts_grid_points_and_restarted_searches():
    c = tc.cost(["ctc", "ctc-integral", "rafsmsc"], [Condition()], [0.1, 1.0], popsize=8, maxiter=15)
    assert c["grid_runs"] == (81 + 216) * 4 and c["restart_runs"] == 2 * 2 * 8 * 16 * 4
    assert c["runs"] == c["grid_runs"] + c["restart_runs"]


def test_the_check_runs_on_a_tiny_budget(tmp_path: Path):
    from rapm_cosim.study.execute import InProcessBase

    check = tc.check_tuning(["ctc", "ctc-sampled"], [Condition()], [1.0], InProcessBase(), tmp_path,
                            popsize=5, rule=StopRule(1), training=TINY, grid_points=3)
    [grid] = check.grids
    assert grid.controller == "ctc" and len(grid.grid) == 9 and len(grid.tuned) == 1
    assert all(math.isfinite(p["rms_e"]) for p in grid.grid)
    [restart] = check.restarts
    assert restart.controller == "ctc-sampled" and len(set(restart.seeds)) == 3 and len(restart.objectives) == 3
    assert restart.seeds[0] == TINY.seed  # the first is the tuner's own search
    text = "\n".join(check.markdown())
    assert "| ctc | h = 1 ms, omega = 1 rad/s | 9 |" in text and "| ctc-sampled |" in text
    # every grid point and every candidate of the 1 + 3 searches ran on 1 plant x 2 noise levels, once each
    assert 2 * (9 + 5) <= check.runs <= 2 * (9 + 5 * 2 + 3 * 5 * 2 + 2)


def test_the_command_refuses_a_bad_budget_before_anything_runs(tmp_path: Path, capsys):
    from rapm_cosim.app.cli import main

    assert main(["tune-check", "--out", str(tmp_path / "c"), "--restarts", "1"]) == 2
    assert "restarts = 1 is invalid: expected an integer >= 2" in capsys.readouterr().err
    assert main(["tune-check", "--out", str(tmp_path / "c"), "--controller", "ctc", "--grid-points", "1"]) == 2
    assert "grid_points = 1 is invalid" in capsys.readouterr().err
    assert not (tmp_path / "c" / "check.md").exists()


def test_the_command_writes_its_check(tmp_path: Path, capsys):
    from rapm_cosim.app.cli import main

    out = tmp_path / "c"
    assert main(["tune-check", "--out", str(out), "--controller", "ctc", "--condition", "0.001", "1", "--weights", "1",
                 "--popsize", "5", "--maxiter", "0", "--plants", "1", "--grid-points", "2", "--stop-time", "0.05"]) == 0
    text = (out / "check.md").read_text()
    assert "| ctc | h = 1 ms, omega = 1 rad/s | 4 |" in text and text in capsys.readouterr().out


def test_the_check_states_the_seeds_it_ran_and_leaves_out_an_empty_grid_table():
    r = tc.RestartCheck("rafsmsc", Condition(), 1.0, (4242, 12161), (0.2, 0.3))
    text = "\n".join(tc.TuneCheck([], [r], 8).markdown())
    assert "Restarts (the others: 2 seeds per search, each seed's answer pooled over its own searches" in text
    assert "Grid reference" not in text and "| rafsmsc | h = 1 ms, omega = 1 rad/s | 1 | 4242, 12161 | 0.2, 0.3 |" in text
    g = tc.GridCheck("ctc", Condition(), [{}] * 4, [], [(100.0, 1e-3, 1e-3, True)])
    text = "\n".join(tc.TuneCheck([g], [], 8).markdown())
    assert "Grid reference" in text and "Restarts" not in text


def test_the_command_states_the_search_and_the_stop_test_it_ran(tmp_path: Path, capsys):
    from rapm_cosim.app.cli import main

    out = tmp_path / "c"
    assert main(["tune-check", "--out", str(out), "--controller", "rafsmsc", "--condition", "0.001", "1",
                 "--weights", "1", "--popsize", "5", "--maxiter", "0", "--plants", "1", "--restarts", "2",
                 "--stop-time", "0.02", "--method", "cmaes", "--stop", "spread"]) == 0
    text = (out / "check.md").read_text()
    assert "search: CMA-ES (the cma package), 5 points a generation from the default gains" in text
    assert "the J of its current population lie within 1 %" in text and "2 seeds per search" in text
    # the same folder with another search is another check: refused, nothing replaced
    assert main(["tune-check", "--out", str(out), "--controller", "rafsmsc", "--condition", "0.001", "1",
                 "--weights", "1", "--popsize", "5", "--maxiter", "0", "--plants", "1", "--restarts", "2",
                 "--stop-time", "0.02", "--method", "de", "--stop", "stall"]) == 2
    assert (out / "check.md").read_text() == text


def _lines(folder: Path) -> int:
    return sum(len(p.read_text().splitlines()) for p in folder.rglob("runs.jsonl"))


def test_a_check_reads_the_runs_an_earlier_tuning_holds_and_only_runs_of_its_own_training_set(tmp_path: Path):
    """The check's searches recompute the candidates of an earlier tuning from the same seeds:
    with that tuning's folder to reuse, none is run again and the answer is the same; a check
    on another horizon takes none of them (their resume keys differ)."""
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.execute import InProcessBase
    from rapm_cosim.study.report import run_tune

    run_tune(tmp_path / "tune", Exec(), ["ctc-sampled"], 5, 1, 1, 1, 0.05, weights=(1.0,), conditions=[(1e-3, 1.0)],
             method="cmaes", test="spread")
    kw = {"popsize": 5, "rule": StopRule(1, test="spread"), "method": "cmaes", "restarts": 2}
    alone = tc.check_tuning(["ctc-sampled"], [Condition()], [1.0], InProcessBase(), tmp_path / "alone",
                            training=TINY, **kw)
    again = tc.check_tuning(["ctc-sampled"], [Condition()], [1.0], InProcessBase(), tmp_path / "again",
                            training=TINY, reuse=[tmp_path / "tune", tmp_path / "alone"], **kw)
    assert again.restarts == alone.restarts and again.runs == alone.runs
    assert _lines(tmp_path / "again") == 0 < _lines(tmp_path / "alone")
    # the report tells the runs read from the other folders from the runs the check ran
    assert alone.reused == 0 and again.reused == again.runs
    assert f"Training runs of the check: {alone.runs}." in alone.markdown()[-1]
    assert f"{again.runs}, {again.runs} of them read from earlier folders, not run again" in again.markdown()[-1]
    # the tuning's own folder alone: its seed's search is read, the other seed's is run
    half = tc.check_tuning(["ctc-sampled"], [Condition()], [1.0], InProcessBase(), tmp_path / "half",
                           training=TINY, reuse=[tmp_path / "tune"], **kw)
    assert half.restarts == alone.restarts and 0 < _lines(tmp_path / "half") < _lines(tmp_path / "alone")
    assert half.reused + _lines(tmp_path / "half") == half.runs
    # a folder holding more than the check asks for: only the runs of the check's own candidates count
    one = tc.check_tuning(["ctc-sampled"], [Condition()], [1.0], InProcessBase(), tmp_path / "one",
                          training=TINY, reuse=[tmp_path / "alone"], **{**kw, "restarts": 1})
    assert one.runs == one.reused == _lines(tmp_path / "tune" / "training") < alone.runs
    other = TRAINING.__class__("training", 1, TRAINING.seed, TRAINING.noise_seed, 0.04)
    tc.check_tuning(["ctc-sampled"], [Condition()], [1.0], InProcessBase(), tmp_path / "other", training=other,
                    reuse=[tmp_path / "alone"], **kw)
    assert _lines(tmp_path / "other") == _lines(tmp_path / "alone")
    with pytest.raises(ParameterError, match="reuse = .*nowhere.* is invalid"):
        tc.check_tuning(["ctc-sampled"], [Condition()], [1.0], InProcessBase(), tmp_path / "x", training=TINY,
                        reuse=[tmp_path / "nowhere"], **kw)


def test_the_command_refuses_a_reuse_folder_that_does_not_exist_before_the_folder_is_claimed(tmp_path: Path, capsys):
    from rapm_cosim.app.cli import main

    assert main(["tune-check", "--out", str(tmp_path / "c"), "--reuse", str(tmp_path / "gone")]) == 2
    err = capsys.readouterr().err
    assert "reuse" in err and "gone" in err and "not found" in err
    assert not (tmp_path / "c").exists()
