"""Paired comparisons on the same plants (rapm_cosim.study.paired) and the tune answer they
give (rapm_cosim.study.tune_answer.paired_answer): wins, median ratio, bootstrap interval,
a tie when it includes 1, saturation counts with their interval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rapm_cosim.study import tune_answer as ta
from rapm_cosim.study.paired import count_interval, count_text, paired, tv_spread


def _runs(rms, saturated=()):
    return [{"sample": i, "rms_e": float(v), "status": "saturated" if i in saturated else "ok",
             "saturated": i in saturated} for i, v in enumerate(rms)]


def test_a_clear_win_is_paired_plant_by_plant():
    rng = np.random.default_rng(3)
    a = rng.uniform(1.0, 2.0, 30)
    b = a * rng.uniform(1.2, 1.4, 30)  # B worse by 20-40 % on every plant
    pr = paired(_runs(a), _runs(b), "A", "B")
    assert pr.n == 30 and pr.wins_a == 30 and pr.verdict == "a"
    assert 1.2 < pr.ci[0] <= pr.ratio <= pr.ci[1] < 1.4
    assert "better on 30 of 30 plants" in pr.margin()
    swapped = paired(_runs(b), _runs(a), "B", "A")
    assert swapped.verdict == "b" and swapped.wins_a == 0 and swapped.ratio < 1


def test_an_interval_including_one_is_a_tie_even_with_a_better_median():
    rng = np.random.default_rng(5)
    a = rng.uniform(1.0, 2.0, 30)
    b = a * rng.uniform(0.8, 1.3, 30)  # median ratio above 1, but plants go both ways
    pr = paired(_runs(a), _runs(b))
    assert pr.ratio > 1 and pr.ci[0] < 1 < pr.ci[1] and pr.verdict == "tie"


def test_pairs_are_by_plant_not_by_position():
    a = _runs([1.0, 2.0, 3.0])
    b = list(reversed(_runs([2.0, 4.0, 6.0])))  # the same plants, listed the other way round
    pr = paired(a, b)
    assert pr.ratio == 2.0 and pr.wins_a == 3


def test_a_plant_with_a_saturating_run_is_left_out_and_counted():
    pr = paired(_runs([1.0, 1.0, 1.0, 1.0], saturated={2}), _runs([2.0, 2.0, 0.5, 2.0]))
    assert pr.n == 3 and pr.left_out == 1 and pr.wins_a == 3 and pr.ratio == 2.0


def test_no_sample_is_not_a_verdict():
    pr = paired(_runs([1.0]), _runs([2.0]))
    assert pr.verdict == "n/a" and pr.margin() == "n/a"
    assert paired([], []).verdict == "n/a"


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [(24, 30, 18, 28), (0, 30, 0, 4), (30, 30, 26, 30), (15, 30, 9, 21)])
def test_saturation_counts_carry_their_exact_interval(k, n, lo, hi):
    assert count_interval(k, n) == (lo, hi)
    assert count_text(k, n) == f"{k} of {n} (95% interval {lo}-{hi})"


def test_tv_spread():
    assert tv_spread([52.0, 55.0]) == pytest.approx(55 / 52 - 1)
    assert math.isnan(tv_spread([]))


def _point(controller, label, rms, tv, runs, w=1.0):
    return {"controller": controller, "label": label, "w_tv": w, "n": len(runs), "failed": 0, "unbounded": 0,
            "saturated": sum(r["saturated"] for r in runs), "rms_e": float(np.median([r["rms_e"] for r in runs])),
            "tv_tau": tv, "runs": runs}


def test_the_answer_compares_the_winner_with_each_controller_at_no_more_tv():
    base = np.linspace(1.0, 2.0, 30)
    points = [_point("ctc", "ctc-w1", 0, 100.0, _runs(base)),
              _point("rafsmsc", "rafsmsc-w1", 0, 105.0, _runs(base * 1.5)),
              _point("rafsmsc", "rafsmsc-w0.1", 0, 300.0, _runs(base * 0.5)),  # better, but 3x the TV
              _point("ctc-integral", "ci-w1", 0, 98.0, _runs(base * 1.02))]
    pa = ta.paired_answer(points, ["ctc", "rafsmsc", "ctc-integral"])
    assert pa["winner"]["label"] == "rafsmsc-w0.1"
    # ctc and ctc-integral need more than 10 % more TV than the winner: they are not compared below it
    assert pa["others"]["ctc"]["label"] == "ctc-w1" and pa["others"]["ctc"]["verdict"] == "loses"
    points = points[:2] + points[3:]  # without the high-TV set
    pa = ta.paired_answer(points, ["ctc", "rafsmsc", "ctc-integral"])
    assert pa["winner"]["label"] == "ctc-w1"
    assert pa["others"]["rafsmsc"]["verdict"] == "loses" and pa["others"]["rafsmsc"]["ratio"] == pytest.approx(1.5)
    assert pa["runner_up"] == "ctc-integral" and pa["others"]["ctc-integral"]["wins"] == 30
    assert pa["fixed_tv"] and "RMS at fixed TV" in ta.paired_sentence(pa)


def test_without_per_plant_runs_every_margin_is_na():
    base = np.linspace(1.0, 2.0, 10)
    points = [_point("ctc", "ctc-w1", 0, 100.0, _runs(base)), _point("rafsmsc", "r-w1", 0, 100.0, _runs(base * 2))]
    for p in points:
        del p["runs"]
    pa = ta.paired_answer(points, ["ctc", "rafsmsc"])
    assert not pa["paired"] and pa["others"]["rafsmsc"]["verdict"] == "n/a"
    assert pa["others"]["rafsmsc"]["margin"].startswith("n/a")
