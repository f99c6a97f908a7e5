"""``rapm-cosim tune``: the objective stated, training and held-out sets that differ, one
progress bar per batch, the convergence record, and tuned ``.ssv`` files that
``rapm-cosim run --parameter-set`` reproduces."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.study.execute import InProcessBase
from rapm_cosim.study.tune import HELD_OUT, TRAINING, Objective, held_out_study, sets, training_study
from rapm_cosim.study.tune_search import tune

OK = {"status": "ok", "bounded": True, "saturated": False}


def _rec(rms_e: float, contour: float, tv_rate: float, **kw: Any) -> dict[str, Any]:
    return {**OK, "rms_e": rms_e, "rms_contour": contour, "tv_rate_tau": tv_rate, **kw}


def test_the_objective_weighs_its_two_terms_as_it_states() -> None:
    rs = [_rec(1e-3, 1e-3, 2000.0), _rec(3e-3, 1e-3, 4000.0)]  # track mean 3 mm / 1 mm, TV mean 3000 / 1000
    assert Objective().terms(rs) == {"track": pytest.approx(3.0), "tv": pytest.approx(3.0), "bad": 0.0}
    assert Objective(w_track=1.0, w_tv=0.5)(rs) == pytest.approx(3.0 + 1.5)
    assert Objective(w_track=2.0, w_tv=0.0)(rs) == pytest.approx(6.0)
    assert Objective(w_track=0.0, w_tv=2.0)(rs) == pytest.approx(6.0)
    text = Objective(w_tv=0.25).describe()
    assert "1 x mean(RMS tracking + RMS contour) / 1 mm" in text and "0.25 x mean(TV(tau) rate) / (1000 N m/s)" in text


def test_a_saturating_failed_or_unbounded_run_is_penalised_by_count() -> None:
    rs = [_rec(1e-3, 0.0, 1.0), _rec(1e-3, 0.0, 1.0, saturated=True), _rec(1e-3, 0.0, 1.0, bounded=False),
          {"status": "failed"}]
    assert Objective()(rs) == 1e3 + 3
    assert Objective(penalty=10.0)(rs[:2]) == 11.0


@pytest.mark.parametrize("kw", [{"w_tv": -1.0}, {"w_track": math.nan}, {"w_track": 0.0, "w_tv": 0.0},
                                {"tv_scale": 0.0}])
def test_a_bad_weight_is_refused_by_name(kw: dict[str, float]) -> None:
    with pytest.raises(ParameterError, match="objective." + next(iter(kw)) if len(kw) == 1 else "objective.w_tv"):
        Objective(**kw)


def _plants(study: Any) -> set[tuple[Any, ...]]:
    """Each run's plant: its sampled plant parameters (absolute and relative draws)."""
    out = set()
    for v in study.variations():
        plant = {k: x for k, x in {**v.params, **v.relative}.items() if k.startswith("plant.")}
        out.add(tuple(sorted(plant.items())))
    return out


def _noise_seeds(study: Any) -> set[Any]:
    return {v.params["controller.noise_seed"] for v in study.variations() if v.params["controller.noise_pos"] > 0}


def test_training_and_held_out_sets_share_no_plant_and_no_seed_and_one_horizon() -> None:
    train, hold = sets(3, 10)
    tr = training_study("ctc", "ctc", [{}], train)
    ho = held_out_study([tr.controllers[0]], hold)
    assert len(_plants(tr)) == 3 and len(_plants(ho)) == 10
    assert not _plants(tr) & _plants(ho)
    assert train.seed != hold.seed and not _noise_seeds(tr) & _noise_seeds(ho)
    assert _noise_seeds(tr) and _noise_seeds(ho)
    assert tr.stop_time == ho.stop_time == TRAINING.stop_time == HELD_OUT.stop_time
    assert sets(2, 4, 0.5)[0].stop_time == sets(2, 4, 0.5)[1].stop_time == 0.5


def test_tune_shows_one_named_progress_bar_per_batch_and_records_its_convergence(tmp_path: Path) -> None:
    calls: dict[str, list[tuple[int, int, int]]] = {}

    def batches(name: str) -> Any:
        calls[name] = []
        return lambda done, failed, total: calls[name].append((done, failed, total))

    train = sets(1, 1, 0.05)[0]
    r = tune("ctc", InProcessBase(), tmp_path, popsize=5, maxiter=1, training=train, obj=Objective(w_tv=0.5),
             progress=batches, method="de", test="stall")
    # the default gains are the first member of the initial population (J default), the last batch the budget's end
    # (a trial equal to one evaluated before is not run again: the second batch may hold fewer)
    first, second = calls
    assert first == "tune generation 0/1: 1 searches, 5 candidates"
    assert calls[first][-1] == (10, 0, 10)  # 5 x 1 plant x 2 noises
    n = int(second.removeprefix("tune generation 1/1: 1 searches, ").removesuffix(" candidates"))
    assert 1 <= n <= 5 and calls[second][-1] == (2 * n, 0, 2 * n)
    assert [h[0] for h in r.history] == [5, 10] and r.evaluations == 10 and r.per_parameter == 5.0
    assert r.history[1][1] <= r.history[0][1] and r.history[-1][1] == pytest.approx(r.objective)
    assert r.weights.w_tv == 0.5 and r.status == "budget" and not r.converged and r.generations == 1
    assert math.isfinite(r.default_objective) and r.objective <= r.default_objective
    assert r.history[0][1] <= r.default_objective


def test_the_cli_progress_starts_a_bar_per_batch_with_its_name(monkeypatch: pytest.MonkeyPatch,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    from rapm_cosim.app.progress import Progress

    monkeypatch.setenv("RAPM_COSIM_PROGRESS", "1")
    bar = Progress("tune")
    first = bar.batch("tune ctc w_tv 1 generation 0/3")
    first(12, 0, 12)
    second = bar.batch("tune ctc w_tv 1 generation 1/3")
    second(3, 1, 12)
    bar.close()
    err = capsys.readouterr().err
    assert "tune ctc w_tv 1 generation 0/3" in err and "12/12" in err
    assert "tune ctc w_tv 1 generation 1/3" in err and "3/12" in err and "failed=1" in err


#: the paper's condition and one with another h and omega (the run must bind the plant's start velocity)
CONDS = [(1e-3, 1.0), (4e-3, 2.5)]


def _tiny(out: Path) -> Any:
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_tune

    return run_tune(out, Exec(), ["ctc", "ctc-sampled"], 5, 1, 1, 1, 0.05, weights=(1.0, 0.1), conditions=CONDS)


def test_the_report_states_objective_budget_sets_and_writes_fronts_per_condition(tmp_path: Path) -> None:
    from rapm_cosim.study.tune_report import markdown, readme_section
    from rapm_cosim.study.tune_search import StopRule

    rep = _tiny(tmp_path)
    md = rep.markdown
    assert Objective().describe() in md and StopRule(1).describe() in md
    # CMA-ES (the default): the default point, then 2 generations of 5
    assert "at most 11 evaluations per search: ctc 5.5 (2 parameters), ctc-sampled 2.8 (4 parameters)" in md
    assert TRAINING.describe().replace("2 plants", "1 plants").replace("3.14159", "0.05") in md
    assert {p.name for p in rep.figures} == {"tune_convergence.png", "tune_pareto_h1ms-omega1.png",
                                            "tune_pareto_h4ms-omega2.5.png"}
    assert all(p.stat().st_size > 1000 for p in rep.figures)
    doc = json.loads((tmp_path / "tune.json").read_text())
    assert markdown(doc) == md == (tmp_path / "summary.md").read_text()  # the report is its document's
    assert (tmp_path / "readme_section.md").read_text() == readme_section(doc)
    names = {f"tuned-{c}-{t}-w_tv{w}.ssv" for c in ("ctc", "ctc-sampled") for t in ("h1ms-omega1", "h4ms-omega2.5")
             for w in ("1", "0.1")}
    assert {p.name for p in tmp_path.glob("tuned-*.ssv")} == names == {r["file"] for r in doc["reproduce"]}
    assert len(doc["results"]) == 8 and all(r["status"] in ("converged", "budget") for r in doc["results"])
    # one point per set (defaults and 2 weights) x controller x condition x noise level
    assert len(doc["points"]) == 3 * 2 * 2 * 2
    # each point keeps its held-out runs plant by plant: what the paired comparisons read
    for p in doc["points"]:
        assert [r["sample"] for r in p["runs"]] == list(range(p["n"]))
        assert sorted(r["rms_e"] for r in p["runs"] if r["status"] == "ok")[len(p["runs"]) // 2] > 0
    assert "#### Paired on the same held-out plants" in md and "predates the per-plant records" not in md
    assert "no per-plant runs" not in md and "n/a (1 plants paired, fewer than 2)" in md  # 1 held-out plant
    assert [(a["condition"], a["noise"]) for a in doc["answer"]] == [
        ("h1ms-omega1", False), ("h1ms-omega1", True), ("h4ms-omega2.5", False), ("h4ms-omega2.5", True)]
    cmds = {r["file"]: r["command"] for r in doc["reproduce"]}
    assert cmds["tuned-ctc-sampled-h4ms-omega2.5-w_tv1.ssv"] == (
        "rapm-cosim run rose-ctc --fmu controller=CtcSampledController.fmu --parameter-set "
        "tuned-ctc-sampled-h4ms-omega2.5-w_tv1.ssv --stop-time 0.05 --step 0.004 --param controller.h=0.004 "
        "--param trajectory.omega=2.5 --param plant.vx0=0.5 --param plant.vy0=0.0 "
        "--out out/tuned-ctc-sampled-h4ms-omega2.5-w_tv1")
    assert "plant.vx0" not in cmds["tuned-ctc-h1ms-omega1-w_tv1.ssv"]  # the shipped system's rose
    assert "| h4ms-omega2.5 | ctc-sampled | 0.1 |" in md and "#### h = 4 ms, omega = 2.5 rad/s" in md


@pytest.mark.parametrize("kw, field", [({"weights": ()}, "weights"), ({"weights": (1.0, 1.0)}, "weights"),
                                       ({"weights": (-1.0,)}, "objective.w_tv"),
                                       ({"controllers": ["ctc", "pid"]}, "controllers"),
                                       ({"conditions": [(0.0, 1.0)]}, "condition.h"),
                                       ({"conditions": [(1.0, 1.0)]}, "condition.h"),
                                       ({"conditions": [(1e-3, -1.0)]}, "condition.omega"),
                                       ({"conditions": [(1e-3, 1.0), (1e-3, 1.0)]}, "conditions"),
                                       ({"tol": -0.1}, "tol"), ({"patience": 0}, "patience")])
def test_bad_input_is_refused_by_name_before_anything_runs(tmp_path: Path, kw: dict[str, Any], field: str) -> None:
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_tune

    args: dict[str, Any] = {"controllers": ["ctc"], "weights": (1.0,), "conditions": CONDS, **kw}
    with pytest.raises(ParameterError) as err:
        run_tune(tmp_path / "x", Exec(), args.pop("controllers"), 5, 0, 1, 1, 0.05, **args)
    assert err.value.field == field
    assert not (tmp_path / "x").exists()


def test_a_bad_controller_name_is_refused_naming_it_and_the_allowed_ones(capsys: pytest.CaptureFixture[str],
                                                                         tmp_path: Path) -> None:
    from rapm_cosim.app.cli import main
    from rapm_cosim.study.tune import TUNABLE, check_controllers

    with pytest.raises(ParameterError, match="rafsmsc-sampld.*one of ctc, rafsmsc, rafsmsc-sampled, ctc-integral, "
                                             "ctc-sampled.*did you mean"):
        check_controllers(["ctc", "rafsmsc-sampld"])
    assert check_controllers(TUNABLE) == ("ctc", "rafsmsc", "rafsmsc-sampled", "ctc-integral", "ctc-sampled")
    assert main(["tune", "--out", str(tmp_path / "t"), "--controller", "ctc", "pid"]) == 2
    err = capsys.readouterr().err
    assert "'pid'" in err and "ctc-integral" in err and "rafsmsc-sampled" in err
    assert not (tmp_path / "t").exists()


def test_every_tunable_controller_has_knobs_whose_bounds_hold_its_defaults() -> None:
    from rapm_cosim.control.registry import default_gain_parameters, make_controller
    from rapm_cosim.study.tune import KNOBS, TUNABLE, candidate_params, default_params

    assert set(TUNABLE) == {"ctc", "rafsmsc", "rafsmsc-sampled", "ctc-integral", "ctc-sampled"}
    for c in TUNABLE:
        flat = default_gain_parameters(c)
        for k in KNOBS[c]:
            for n in k.names:
                assert n.startswith("controller.") and n.split(".", 1)[1] in flat, (c, n)
                assert k.lo <= float(flat[n.split(".", 1)[1]]) <= k.hi, (c, n)
            assert k.lo < k.hi and (not k.log or k.lo > 0)
        # both corners of the box are gains the controller accepts (at h = 4 ms too)
        for corner in (0, 1):
            x = [k.bounds()[corner] for k in KNOBS[c]]
            make_controller(c, h=4e-3, gains={n.split(".", 1)[1]: v for n, v in candidate_params(c, x).items()})
        assert set(default_params(c)) == {n for k in KNOBS[c] for n in k.names}


@pytest.mark.parametrize("command", ["tune", "tune-check"])
def test_the_python_api_tunes_with_the_cli_defaults(command: str) -> None:
    """``report.run_tune`` and ``run_tune_check`` called without a setting do what the command does
    without its option: the same budget, sets, horizon and weights (one home for each default)."""
    import inspect

    from rapm_cosim.app.cli import build_parser
    from rapm_cosim.study import report
    from rapm_cosim.study.tune import TUNABLE
    from rapm_cosim.study.tune_check import RESTARTS

    args = vars(build_parser().parse_args([command, "--out", "x"]))
    meant = {"controllers": list(TUNABLE), "restarts": RESTARTS}  # what the API's None stands for
    fn = report.run_tune if command == "tune" else report.run_tune_check
    params = inspect.signature(fn).parameters
    option = {"controllers": "controller", "conditions": "condition", "test": "stop"}
    compared = [name for name in params if option.get(name, name) in args and name != "out"]
    assert {"popsize", "maxiter", "plants", "stop_time", "weights", "tol", "patience", "method", "test"} <= set(compared)
    if command == "tune":
        assert "held_out" in compared
    for name in compared:
        cli = args[option.get(name, name)]
        api = params[name].default
        api = meant.get(name, api) if api is None else api
        if cli is None or api is None:
            assert cli is api, (name, cli, api)
        else:
            assert (list(api) if isinstance(api, tuple) else api) == cli, (name, api, cli)


def test_the_stop_rule_is_the_stated_one() -> None:
    from rapm_cosim.study.tune_search import StopRule

    rule = StopRule(maxiter=5, tol=0.01, patience=2, test="stall")
    assert not rule.converged([1.0, 0.999], 1e3)               # not yet 2 generations
    assert rule.converged([1.0, 0.999, 0.995], 1e3)            # 0.5 % over 2 generations
    assert not rule.converged([1.0, 0.999, 0.98], 1e3)         # 2 %
    assert not rule.converged([2.0, 1.0, 0.999, 0.989], 1e3)   # 1.0 -> 0.989: 1.1 %
    assert rule.converged([2.0, 1.0, 0.995, 0.991], 1e3)
    assert not rule.converged([1001.0, 1001.0, 1001.0], 1e3)   # penalised: never converged
    assert "less than 1 % over the last 2 generations" in rule.describe()


def test_the_search_minimises_within_its_bounds_and_stops_by_its_rule() -> None:
    """Differential evolution on a known bowl (no runs): it gets close to the optimum, never
    leaves the bounds, and stops as soon as the rule says (or at the budget)."""
    from rapm_cosim.study.tune import Condition
    from rapm_cosim.study.tune_search import Search, StopRule

    s = Search("ctc-integral", Objective(), Condition(), 10, StopRule(maxiter=60, tol=1e-9, patience=5), seed=3)
    target = np.array([3.5, 2.0, 4.0])  # log10 Kp, Kd, Ki
    seen = []
    while s.running:
        xs = s.trials.copy()
        seen.append(xs)
        assert np.all(xs >= s.lo) and np.all(xs <= s.hi)
        s.tell([float(np.sum((x - target) ** 2)) for x in xs])
    assert s.history[-1][1] < 1e-3 and s.history[0][1] > 1e-2
    best = [h[1] for h in s.history]
    assert all(b <= a for a, b in zip(best, best[1:]))          # deferred updating keeps the best
    r = s.result(1.0)
    assert r.params["controller.kp_x"] == pytest.approx(10 ** 3.5, rel=0.1)
    assert r.status in ("converged", "budget") and r.evaluations == 10 * len(seen)
    # a rule that cannot be met stops at the budget, after maxiter generations
    s2 = Search("ctc", Objective(), Condition(), 5, StopRule(maxiter=3, tol=0.0, patience=1), seed=1)
    n = 0
    while s2.running:
        s2.tell([float(n) - i for i in range(5)])  # every generation better
        n -= 10
    assert s2.status == "budget" and len(s2.history) == 4
    s3 = Search("ctc", Objective(), Condition(), 5, StopRule(maxiter=3), seed=1)
    while s3.running:
        s3.tell([1e3 + 2] * 5)
    assert s3.status == "infeasible"


def test_a_candidate_seen_before_is_not_run_again(tmp_path: Path) -> None:
    """Two weights of one controller share the initial population: its runs happen once."""
    from rapm_cosim.study.tune_search import StopRule, Task, tune_all

    calls: dict[str, list[tuple[int, int, int]]] = {}

    def batches(name: str) -> Any:
        calls[name] = []
        return lambda done, failed, total: calls[name].append((done, failed, total))

    train = sets(1, 1, 0.05)[0]
    rs = tune_all([Task("ctc", Objective(w_tv=1.0)), Task("ctc", Objective(w_tv=0.1))], InProcessBase(), tmp_path,
                  popsize=5, rule=StopRule(0),
                  training=train, progress=batches, method="de")
    assert list(calls) == ["tune generation 0/0: 2 searches, 5 candidates"]
    assert calls["tune generation 0/0: 2 searches, 5 candidates"][-1] == (10, 0, 10)  # 5 (default first) x 2 noises
    assert rs[0].evaluations == rs[1].evaluations == 5
    assert rs[0].objective != rs[1].objective  # the same runs, two weights


def test_the_tuned_ssv_reproduces_its_stated_metric_on_the_shipped_system(tmp_path: Path, fmu_dir: Path,
                                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """The report's command for each ``.ssv`` (co-simulation of the shipped FMUs, the controller
    FMU swapped where the report says, at the set's h and omega) gives the RMS tracking error and
    TV(tau) the report states for that file (in process)."""
    _tiny(tmp_path / "tune")
    stated = json.loads((tmp_path / "tune" / "tune.json").read_text())["reproduce"]
    _reproduce(stated, tmp_path / "tune", tmp_path, fmu_dir, rel=1e-9)
    # the two weights gave different sets: the check is not of one set twice
    assert len({f["rms_e"] for f in stated}) > 1
    capsys.readouterr()


def _reproduce(stated: list[dict[str, Any]], folder: Path, tmp: Path, fmu_dir: Path, rel: float) -> None:
    import shlex

    from rapm_cosim.app.cli import main

    for fact in stated:
        name = fact["file"]
        argv = shlex.split(fact["command"])
        assert argv[:2] == ["rapm-cosim", "run"]
        out = tmp / name
        argv[argv.index("--parameter-set") + 1] = str(folder / name)
        argv[argv.index("--out") + 1] = str(out)
        assert main([*argv[1:], "--fmu-dir", str(fmu_dir)]) == 0, fact["command"]
        got = json.loads((out / "metrics.json").read_text())
        assert got["status"] == "completed"
        assert got["rms_e"] == pytest.approx(fact["rms_e"], rel=rel), name
        assert got["tv_tau"] == pytest.approx(fact["tv_tau"], rel=rel), name


def test_the_shipped_tuned_sets_reproduce_the_metrics_docs_studies_tune_md_states(
        tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every ``docs/studies/tuned-*.ssv`` run with its command of docs/studies/tune.md gives the
    RMS tracking error and TV(tau) of its row (printed to 6 significant digits)."""
    import re

    docs = Path(__file__).resolve().parents[1] / "docs" / "studies"
    rows = re.findall(r"^\| (tuned-\S+\.ssv) \| `(rapm-cosim run [^`]*)` \| ok \| (\S+) \| (\S+) \|$",
                      (docs / "tune.md").read_text(), re.M)
    assert {r[0] for r in rows} == {p.name for p in docs.glob("tuned-*.ssv")} and len(rows) >= 2
    stated = [{"file": name, "command": cmd, "rms_e": float(rms) * 1e-3, "tv_tau": float(tv)}
              for name, cmd, rms, tv in rows]
    _reproduce(stated, docs, tmp_path, fmu_dir, rel=1e-5)
    capsys.readouterr()


def test_the_cli_prints_the_objective_and_the_sets(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rapm_cosim.app.cli import main

    code = main(["tune", "--out", str(tmp_path / "t"), "--controller", "ctc", "--popsize", "5", "--maxiter", "0",
                 "--plants", "1", "--held-out", "1", "--stop-time", "0.05", "--weights", "2",
                 "--condition", "0.002", "1.5"])
    out, err = capsys.readouterr()
    assert code == 0
    assert Objective(w_tv=2.0).describe() in out and "at most 6 evaluations per search: ctc 3.0 (2 parameters)" in out
    assert "tune objective: " + Objective(w_tv=2.0).describe() in err  # before the training starts
    assert "ctc w_tv 2 @ h = 2 ms, omega = 1.5 rad/s: generation 0 (6 candidates)" in err
    assert (tmp_path / "t" / "tuned-ctc-h2ms-omega1.5-w_tv2.ssv").is_file()


def _pt(label: str, c: str, rms: float, tv: float, **kw: Any) -> dict[str, Any]:
    return {"label": label, "controller": c, "rms_e": rms, "tv_tau": tv, "failed": 0, "unbounded": 0,
            "saturated": 0, **kw}


def test_a_front_keeps_the_clean_sets_no_other_set_of_its_controller_beats_in_both() -> None:
    from rapm_cosim.study.tune_answer import front

    pts = [_pt("a", "ctc", 1.0, 1.0), _pt("b", "ctc", 2.0, 2.0), _pt("c", "ctc", 0.5, 3.0),
           _pt("d", "ctc", 0.1, 0.1, saturated=1), _pt("e", "ctc", math.nan, 0.5), _pt("f", "ctc", 1.0, 1.5)]
    assert [p["label"] for p in front(pts)] == ["a", "c"]


def test_fronts_are_read_at_equal_tv_by_log_log_interpolation_and_above_their_range_at_their_end() -> None:
    from rapm_cosim.study.tune_answer import above, at_tv, compare, front, loses_sentence, winners_sentence

    ctc = front([_pt("c1", "ctc", 1e-3, 10.0), _pt("c2", "ctc", 1e-5, 1000.0)])
    assert at_tv(ctc, 100.0) == pytest.approx(1e-4)          # the straight line in log-log
    assert at_tv(ctc, 10.0) == pytest.approx(1e-3) and at_tv(ctc, 1000.0) == pytest.approx(1e-5)
    assert at_tv(ctc, 9.99) is None                          # below the range: not reached
    assert at_tv(ctc, 5000.0) == pytest.approx(1e-5) and above(ctc, 5000.0) and not above(ctc, 1000.0)
    assert at_tv(front([_pt("x", "ctc", 1e-3, 50.0)]), 50.0) == pytest.approx(1e-3)
    assert at_tv([], 50.0) is None
    pts = [_pt("c1", "ctc", 1e-3, 10.0), _pt("c2", "ctc", 1e-5, 1000.0),
           _pt("r1", "rafsmsc", 4e-4, 20.0), _pt("r2", "rafsmsc", 4e-5, 200.0)]
    cmp = compare(pts, ["ctc", "rafsmsc"])
    by = {r["tv"]: r for r in cmp["levels"]}
    # the levels end at the first at or above every front's end (1000 N m)
    assert sorted(by) == [10.0, 15.0, 22.0, 33.0, 47.0, 68.0, 100.0, 150.0, 220.0, 330.0, 470.0, 680.0, 1000.0]
    assert by[10.0]["rms"]["rafsmsc"] is None and by[10.0]["winner"] == "ctc" and by[10.0]["margin"] is None
    # at 100 N m: ctc 1e-4, rafsmsc 4e-4 * (100/20)^-1 = 8e-5: rafsmsc wins by 1.25x
    assert by[100.0]["winner"] == "rafsmsc" and by[100.0]["margin"] == pytest.approx(1.25)
    assert by[100.0]["rms"]["rafsmsc"] == pytest.approx(8e-5) and by[100.0]["below"] == []
    # at 220 N m rafsmsc's front has ended (4e-5 with 200 N m) and still beats ctc's 1e-3 (10/220) = 4.5e-5
    assert by[220.0]["below"] == ["rafsmsc"] and by[220.0]["rms"]["rafsmsc"] == pytest.approx(4e-5)
    assert by[220.0]["winner"] == "rafsmsc" and by[220.0]["margin"] == pytest.approx(1e-3 * 10 / 220 / 4e-5)
    assert by[330.0]["winner"] == "ctc"
    assert winners_sentence(cmp) == ("ctc at 10-15 N m (the only front there); rafsmsc at 22-220 N m by "
                                     "1.14x-1.25x over the next; ctc at 330-1000 N m by 1.32x-4x over the next")
    assert loses_sentence(cmp, "rafsmsc") == ("rafsmsc loses at 330-1000 N m (1.32x-4x the winner's RMS), wins at "
                                             "22-220 N m, does not reach 10-15 N m")
    lost = compare([_pt("c", "ctc", 1e-5, 100.0), _pt("r", "rafsmsc", 3e-5, 100.0)], ["ctc", "rafsmsc"])
    assert loses_sentence(lost, "rafsmsc") == "rafsmsc loses at 100 N m (3x the winner's RMS)"
    tie = compare([_pt("c", "ctc", 1e-5, 100.0), _pt("r", "rafsmsc", 1.001e-5, 100.0)], ["ctc", "rafsmsc"])
    assert loses_sentence(tie, "rafsmsc") == "rafsmsc ties for the lowest at 100 N m"
    assert winners_sentence(tie) == "ctc at 100 N m (a tie: within 0.5 % of the next)"


def test_breaks_name_the_sets_that_are_not_clean() -> None:
    from rapm_cosim.study.tune_answer import breaks_sentence

    pts = [_pt("a", "ctc", 1e-5, 1.0, n=10, w_tv=None), _pt("b", "rafsmsc", 1e-5, 1.0, n=10, w_tv=None, saturated=10),
           _pt("c", "rafsmsc", 1e-5, 1.0, n=10, w_tv=1.0, failed=2)]
    assert breaks_sentence(pts, ["ctc", "rafsmsc"]) == ("rafsmsc 2 of 2 sets (the default gains among them): 10 "
                                                       "saturating and 2 failed or unbounded of their 20 runs")
    assert breaks_sentence(pts[:1], ["ctc"]).startswith("none")


def test_the_sets_judged_again_give_the_same_medians_and_keep_the_runs(tmp_path: Path) -> None:
    """rejudge (scripts/tune_rejudge.py): a document's sets run again on its held-out plants give
    its medians bit for bit, now with each plant's run; more plants extend the same draws."""
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.tune_report import markdown
    from rapm_cosim.study.tune_run import rejudge

    _tiny(tmp_path / "tune")
    doc = json.loads((tmp_path / "tune" / "tune.json").read_text())
    for p in doc["points"]:
        del p["runs"]  # a document written before the runs were kept
    new, diff = rejudge(doc, tmp_path / "again", Exec(), stop_time=0.05)
    assert diff == 0.0 and [p["rms_e"] for p in new["points"]] == [p["rms_e"] for p in doc["points"]]
    assert all(len(p["runs"]) == p["n"] for p in new["points"])
    assert "no per-plant runs" in markdown(doc) and "no per-plant runs" not in markdown(new)
    more, _ = rejudge(doc, tmp_path / "more", Exec(), held_out=2, stop_time=0.05)
    assert more["held_out"].startswith("2 plants") and all(len(p["runs"]) == 2 for p in more["points"])
    first = {(p["label"], p["noise"]): p["runs"][0] for p in new["points"]}
    assert all(p["runs"][0] == first[(p["label"], p["noise"])] for p in more["points"])


def test_the_spread_test_stops_when_the_population_gathered_not_when_the_best_stalls() -> None:
    from rapm_cosim.study.tune_search import StopRule

    rule = StopRule(maxiter=5, tol=0.01, test="spread")
    assert rule.converged([1.0, 1.0], 1e3, [1.0, 1.005, 0.995, 1.0])         # std 0.35 % of the mean
    assert not rule.converged([1.0, 1.0, 1.0, 1.0], 1e3, [1.0, 1.3, 0.9, 2.0])  # stalled, spread wide
    assert not rule.converged([1.0], 1e3, [1.0, 1.0, 1001.0])               # one member penalised
    assert not rule.converged([1001.0], 1e3, [1001.0, 1001.0])              # every member penalised
    assert "standard deviation at most 1 % of the mean" in rule.describe()
    # the stall test on the same numbers: a best J that stopped moving is "converged"
    assert StopRule(maxiter=5, tol=0.01, patience=2, test="stall").converged([1.0, 1.0, 1.0, 1.0], 1e3, [1.0, 1.3, 0.9, 2.0])
    with pytest.raises(ParameterError, match="stop = 'spred' is invalid: expected one of stall, spread.*spread"):
        StopRule(test="spred")


def _bowl(x: np.ndarray) -> float:
    return float(np.sum((x - np.array([3.5, 2.0, 4.0])) ** 2)) + 0.1


def test_cmaes_minimises_within_its_bounds_from_the_default_point_and_keeps_the_best_it_saw() -> None:
    """CMA-ES on a known bowl (no runs): the default point is the first evaluated, every point
    lies inside the bounds, the answer is the best point evaluated, and it stops by the rule."""
    from rapm_cosim.study.tune import Condition
    from rapm_cosim.study.tune_search import CMAESSearch, StopRule

    s = CMAESSearch("ctc-integral", Objective(), Condition(), 8, StopRule(maxiter=80, tol=1e-3, test="spread"), seed=3)
    assert np.array_equal(s.trials[0], s.default_x) and len(s.trials) == 9  # the default, then a generation
    assert s.ask()[0] == s._params(s.default_x)
    seen: list[tuple[float, np.ndarray]] = []
    while s.running:
        xs = s.trials.copy()
        assert np.all(xs >= s.lo) and np.all(xs <= s.hi) and len(xs) in (8, 9)
        js = [_bowl(x) for x in xs]
        seen += list(zip(js, xs))
        s.tell(js)
    assert s.status == "converged" and s.history[0][1] > 0.11
    r = s.result(1.0)
    j_min, x_min = min(seen, key=lambda t: t[0])
    assert r.objective == j_min < 0.1001 and r.evaluations == len(seen)
    assert r.params["controller.kp_x"] == pytest.approx(10 ** x_min[0])
    assert r.params["controller.kp_x"] == pytest.approx(10 ** 3.5, rel=0.05)
    assert [h[1] for h in s.history] == sorted((h[1] for h in s.history), reverse=True)


def test_a_cmaes_search_draws_only_from_its_own_seed() -> None:
    """The same seed gives the same points whatever else runs beside it (numpy's global
    generator is neither read nor reseeded); another seed gives other points."""
    from rapm_cosim.study.tune import Condition
    from rapm_cosim.study.tune_search import CMAESSearch, StopRule

    def points(seed: int, disturb: bool) -> list[np.ndarray]:
        s = CMAESSearch("ctc", Objective(), Condition(), 6, StopRule(maxiter=4, tol=0.0, test="spread"), seed=seed)
        out = []
        while s.running:
            if disturb:
                np.random.seed(99)  # noqa: NPY002 - the legacy global generator is what must not matter
                CMAESSearch("ctc", Objective(), Condition(), 6, StopRule(), seed=seed + 1).tell([1.0] * 7)
            out.append(s.trials.copy())
            s.tell([float(np.sum(x ** 2)) for x in s.trials])
        return out

    state = np.random.get_state()[1].copy()  # noqa: NPY002 - cma would draw from the global generator
    a = points(5, False)
    assert np.array_equal(np.random.get_state()[1], state)  # noqa: NPY002
    b = points(5, True)
    assert len(a) == len(b) == 5 and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(points(6, False)[1], a[1])


def test_a_search_that_cannot_gather_stops_at_the_budget_and_one_never_feasible_is_infeasible() -> None:
    from rapm_cosim.study.tune import Condition
    from rapm_cosim.study.tune_search import METHODS, StopRule

    for kind in METHODS.values():
        s = kind("ctc", Objective(), Condition(), 5, StopRule(maxiter=3, tol=0.0, test="spread"), seed=1)
        k = 0
        while s.running:
            s.tell([float(k + i) for i in range(len(s.trials))])  # the population never gathers
            k -= 10
        assert s.status == "budget" and len(s.history) == 4, kind
        s = kind("ctc", Objective(), Condition(), 5, StopRule(maxiter=3, test="spread"), seed=1)
        while s.running:
            s.tell([1e3 + 2] * len(s.trials))
        assert s.status == "infeasible", kind


def test_a_bad_method_or_stop_test_is_refused_by_name_before_the_folder_is_claimed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rapm_cosim.app.cli import main
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_tune, run_tune_check

    for fn in (run_tune, run_tune_check):
        with pytest.raises(ParameterError, match="method = 'cma' is invalid: expected one of de, cmaes"):
            fn(tmp_path / "x", Exec(), ["ctc"], 5, 0, method="cma")
        with pytest.raises(ParameterError) as err:
            fn(tmp_path / "x", Exec(), ["ctc"], 5, 0, test="gather")
        assert err.value.field == "stop"
    assert not (tmp_path / "x").exists()
    for cmd in ("tune", "tune-check"):
        assert main([cmd, "--out", str(tmp_path / "t"), "--method", "cma"]) == 2
        err_text = capsys.readouterr().err
        assert "--method" in err_text and "'cma'" in err_text and "cmaes" in err_text
    assert not (tmp_path / "t").exists()


def test_an_interrupted_cmaes_tuning_resumes_to_the_same_answer(tmp_path: Path) -> None:
    """A CMA-ES search draws from its seed alone, so a tuning cut short in a generation and
    called again recomputes the same candidates, reads the finished runs back and ends where
    an uninterrupted one ends."""
    import shutil

    from rapm_cosim.study.tune import Condition

    train = sets(1, 1, 0.05)[0]
    kw: dict[str, Any] = {"popsize": 5, "maxiter": 3, "training": train, "condition": Condition(), "method": "cmaes",
                          "test": "spread"}
    whole = tune("ctc", InProcessBase(), tmp_path / "whole", **kw)
    cut = tmp_path / "cut"
    shutil.copytree(tmp_path / "whole", cut)
    shutil.rmtree(cut / "gen003")
    log = cut / "gen002" / "runs.jsonl"
    log.write_text("".join(log.read_text().splitlines(keepends=True)[:3]))
    again = tune("ctc", InProcessBase(), cut, **kw)
    assert (again.params, again.objective, again.history, again.status) == (whole.params, whole.objective,
                                                                            whole.history, whole.status)
    assert whole.generations == 3


def test_a_cmaes_tuning_reports_its_search_its_stop_test_and_its_budget(tmp_path: Path) -> None:
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_tune
    from rapm_cosim.study.tune_report import markdown
    from rapm_cosim.study.tune_search import StopRule

    rep = run_tune(tmp_path, Exec(), ["ctc"], 5, 1, 1, 1, 0.05, weights=(1.0,), conditions=CONDS[:1],
                   method="cmaes", test="spread")
    md = rep.markdown
    assert "Search: CMA-ES (the cma package), 5 points a generation from the default gains" in md
    assert StopRule(1, test="spread").describe() in md and "the population gathered within the tolerance" in md
    assert "at most 11 evaluations per search: ctc 5.5 (2 parameters)" in md  # the default point, 2 x 5
    doc = json.loads((tmp_path / "tune.json").read_text())
    assert (doc["method"], doc["stop"]) == ("cmaes", "spread") and markdown(doc) == md
    [r] = doc["results"]
    assert r["evaluations"] <= 11 and r["status"] in ("converged", "budget")


def test_the_tune_diff_script_lists_each_changed_statement_old_and_new() -> None:
    """scripts/tune_diff.py on the shipped document against a copy with one sentence, one
    search's J and the method changed: exactly those three, each with both values."""
    import copy
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("tune_diff", root / "scripts" / "tune_diff.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    old = json.loads((root / "docs" / "studies" / "tune.json").read_text())
    assert mod.diff(old, old) == []
    new = copy.deepcopy(old)
    new["method"] = "de"
    new["answer"][1]["rafsmsc"][0] = "rafsmsc wins"
    new["results"][2]["objective"] = 0.5
    lines = mod.diff(old, new)
    assert len(lines) == 3 and lines[0] == f"- method: {old['method']} -> de"
    assert f"\"{old['answer'][1]['rafsmsc'][0]}\" -> \"rafsmsc wins\"" in lines[1]
    assert f"J {old['results'][2]['objective']:.4g} (" in lines[2] and "-> 0.5 (" in lines[2]


def test_a_search_takes_a_point_another_weight_of_its_seed_found_when_it_scores_better_there() -> None:
    """The answer of each weight is the best, under that weight's J, of the points the searches
    of its controller and condition from the same seed asked; a point of another seed's search
    is never taken (the restarts stay independent), and an equal J keeps the search's own."""
    from rapm_cosim.study.tune import Condition
    from rapm_cosim.study.tune_search import Search, StopRule, pooled_answers

    rule = StopRule(maxiter=0)
    own, other, foreign = ({"controller.kp_x": v, "controller.kp_y": v, "controller.kd_x": 20.0,
                            "controller.kd_y": 20.0} for v in (900.0, 2000.0, 5000.0))
    # J by (w_tv, kp): the w_tv 0.1 search's point is the best under w_tv 1 too; the other seed's better still
    table = {(1.0, 900.0): 0.5, (1.0, 2000.0): 0.3, (1.0, 5000.0): 0.1, (0.1, 900.0): 0.4, (0.1, 2000.0): 0.2,
             (0.1, 5000.0): 0.1}

    class Store:
        def j(self, obj: Objective, controller: str, condition: Condition, p: Mapping[str, float]) -> float:
            return table[(obj.w_tv, p["controller.kp_x"])]

    searches = [Search("ctc", Objective(w_tv=w), Condition(), 5, rule, seed) for w, seed in ((1.0, 1), (0.1, 1), (1.0, 2))]
    asked = [[own], [own, other], [foreign]]
    results = []
    for s, points in zip(searches, asked):  # each search's own answer: the best of its own points
        j, best = min((table[(s.obj.w_tv, p["controller.kp_x"])], i) for i, p in enumerate(points))
        s.tell([j] * 5)
        results.append(replace(s.result(0.9), params=dict(points[best]), objective=j))
    out = pooled_answers(searches, results, asked, Store())  # type: ignore[arg-type]
    assert out[0].params == other and out[0].objective == 0.3 and out[0].found_by == 0.1
    assert out[1] == results[1] and out[1].found_by is None      # its own point is its best
    assert out[2] == results[2]                                  # another seed: nothing pooled
    # a point of another search that only ties keeps the search's own answer
    table[(1.0, 2000.0)] = 0.5
    assert pooled_answers(searches, results, asked, Store())[0] == results[0]  # type: ignore[arg-type]


def test_a_folder_tuned_another_way_is_refused_naming_each_setting_that_differs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A tuning folder made with differential evolution, called again with the defaults (CMA-ES,
    the spread test): exit 2, the message names the settings of both, nothing is replaced."""
    from rapm_cosim.app.cli import main

    args = ["tune", "--out", str(tmp_path / "t"), "--controller", "ctc", "--popsize", "5", "--maxiter", "0",
            "--plants", "1", "--held-out", "1", "--stop-time", "0.02", "--weights", "1", "--condition", "0.001", "1"]
    assert main([*args, "--method", "de", "--stop", "stall"]) == 0
    before = (tmp_path / "t" / "summary.md").read_text()
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "(it was made with no method, no stop; this one has method = 'cmaes', stop = 'spread')" in err
    assert "--overwrite" in err and (tmp_path / "t" / "summary.md").read_text() == before
    assert main([*args, "--method", "de", "--stop", "stall"]) == 0  # the same call resumes it
