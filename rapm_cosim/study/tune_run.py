"""The run of ``rapm-cosim tune`` (:func:`run_tune`): each controller tuned under the same
budget at each condition, once per weight of TV(tau); the tuned sets judged on held-out plants
and on the shipped system; the files it writes (``.ssv`` sets, ``tune.json``, the figures,
the write-up of :mod:`rapm_cosim.study.tune_report`); :func:`rejudge` judges a document's
sets again.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.common.atomic import atomic_write_text
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.fmu.interface import LAW_INTERFACES
from rapm_cosim.study import tune_answer as ta
from rapm_cosim.study.engine import Progress, run_batch
from rapm_cosim.study.spec import ControllerSpec, Study
from rapm_cosim.study.tables import summarize
from rapm_cosim.study.tune import (
    CONDITIONS,
    HELD_OUT,
    KNOBS,
    STOP_TIME,
    TUNABLE,
    WEIGHTS,
    Condition,
    Objective,
    check_controllers,
    held_out_study,
    sets,
)
from rapm_cosim.study.tune_figures import convergence_figure, pareto_figure
from rapm_cosim.study.tune_report import README_SECTION, markdown, readme_section
from rapm_cosim.study.tune_search import (
    METHOD,
    POPSIZE,
    StopRule,
    Task,
    TuneResult,
    describe_search,
    search_settings,
    tune_all,
)

__all__ = ["TUNE_JSON", "answers", "check_conditions", "check_weights", "held_out_specs", "initial_velocity", "label", "rejudge", "reproduce_command", "run_tune", "ssv_name"]


log = logging.getLogger(__name__)

#: the metrics record of every tune write-up (full precision: what the tests compare with)
TUNE_JSON = "tune.json"


def ssv_name(controller: str, condition: Condition, w_tv: float) -> str:
    """The file of a tuned set: ``tuned-<controller>-<condition tag>-w_tv<w>.ssv``."""
    return f"tuned-{controller}-{condition.tag}-w_tv{w_tv:g}.ssv"


def label(controller: str, condition: Condition, w_tv: float | None) -> str:
    """The held-out label of a set: ``<controller>-w<w>@<tag>``, ``<controller>@<tag>`` for the defaults."""
    return f"{controller}@{condition.tag}" if w_tv is None else f"{controller}-w{w_tv:g}@{condition.tag}"


def check_weights(weights: Sequence[float]) -> list[float]:
    """The weights of TV(tau), checked (ParameterError naming ``weights`` or the objective's field)."""
    ws = [float(w) for w in weights]
    if not ws or len(set(ws)) != len(ws):
        raise ParameterError("weights", list(weights), "one or more distinct weights of TV(tau)")
    for w in ws:
        Objective(w_tv=w)  # refuses a negative or non-finite weight, by name
    return ws


def check_conditions(conditions: Sequence[Condition | tuple[float, float]]) -> list[Condition]:
    """The conditions as :class:`Condition` (pairs (h [s], omega [rad/s]) accepted), distinct."""
    out = [c if isinstance(c, Condition) else Condition(float(c[0]), float(c[1])) for c in conditions]
    if not out or len(set(out)) != len(out):
        raise ParameterError("conditions", [c.describe() for c in out], "one or more distinct (h, omega)")
    return out


def _named(ex: Any, name: str) -> Progress | None:
    """The progress callback of the batch ``name`` (one bar per batch when the runner has them)."""
    batches = getattr(ex, "batches", None)
    return batches(name) if batches is not None else ex.progress


# ---------------------------------------------------------------------- the run
def _write(out: Path, name: str, text: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / name, text)
    return out / name


def initial_velocity(condition: Condition) -> dict[str, float]:
    """The plant's initial velocity (``plant.vx0``, ``plant.vy0``) the study gives a run at
    ``condition`` (on the rose of its omega, as :func:`rapm_cosim.study.execute` does), when it
    differs from the shipped system's (omega = 1): a ``run`` at that omega must bind it too."""
    from rapm_cosim.fmu import objects
    from rapm_cosim.fmu.interface import TRAJECTORY
    from rapm_cosim.sim.scenarios import scenario_parameters

    def velocity(omega: float) -> dict[str, float]:
        path = objects.trajectory({**TRAJECTORY.defaults(), "omega": omega})
        sc = scenario_parameters("nominal", path)
        return {k: float(sc[k]) for k in ("plant.vx0", "plant.vy0")}

    here, shipped = velocity(condition.omega), velocity(float(TRAJECTORY.defaults()["omega"]))
    return {} if here == shipped else here


def reproduce_command(controller: str, condition: Condition, file: str, stop_time: float | None, out: str) -> str:
    """The ``rapm-cosim run`` command of a tuned set on the shipped system at its condition: the
    controller FMU swapped in for a baseline, the step and the controller's h, the rose's omega
    and the plant's initial velocity on that rose."""
    system = "rose-ctc" if controller.startswith("ctc") else "rose-rafsmsc"
    model = LAW_INTERFACES[controller].model_name
    swap = "" if model in ("CtcController", "RafsmscController") else f" --fmu controller={model}.fmu"
    stop = "" if stop_time is None else f" --stop-time {stop_time:g}"
    v0 = "".join(f" --param {k}={v!r}" for k, v in initial_velocity(condition).items())
    return (f"rapm-cosim run {system}{swap} --parameter-set {file}{stop} --step {condition.h:g} "
            f"--param controller.h={condition.h:g} --param trajectory.omega={condition.omega:g}{v0} --out {out}")


def _points(records: Sequence[Mapping[str, Any]], specs: Mapping[str, tuple[str, Condition, float | None]]
            ) -> list[dict[str, Any]]:
    """The held-out point of every set and noise level (median over its clean runs), with its
    runs plant by plant (``runs``: ``sample``, ``rms_e``, ``tv_tau``, ``status`` ok / failed /
    unbounded, ``saturated``), what the paired comparisons read."""
    from rapm_cosim.study.tables import outcome

    out = []
    for noise in (False, True):
        rs = [r for r in records if (float(r["params"].get("controller.noise_pos", 0.0)) > 0) == noise]
        for row in summarize(rs):
            c, cond, w = specs[row["controller"]]
            mine = sorted((r for r in rs if r["controller"] == row["controller"]), key=lambda r: int(r["sample"]))
            runs = [{"sample": int(r["sample"]), "rms_e": r.get("rms_e"), "tv_tau": r.get("tv_tau"),
                     "status": outcome(r), "saturated": bool(r.get("saturated"))} for r in mine]
            out.append({"label": row["controller"], "controller": c, "condition": cond.tag, "w_tv": w,
                        "noise": noise, "n": row["n"], "failed": row["failed"], "unbounded": row["unbounded"],
                        "saturated": row["saturated"], "rms_e": row["rms_e_median"], "rms_e_p95": row["rms_e_p95"],
                        "tv_tau": row["tv_tau_median"], "runs": runs})
    return out


def held_out_specs(ctrls: Sequence[str], conds: Sequence[Condition],
                   tuned: Sequence[tuple[str, Condition, float, Mapping[str, float]]]
                   ) -> tuple[list[ControllerSpec], dict[str, tuple[str, Condition, float | None]]]:
    """The sets the held-out runs judge: each controller's default gains at each condition,
    then each tuned set (controller, condition, w_tv, gains); and what each label means."""
    specs: list[ControllerSpec] = []
    meaning: dict[str, tuple[str, Condition, float | None]] = {}
    for cond in conds:
        for c in ctrls:
            specs.append(ControllerSpec(label(c, cond, None), c, cond.params()))
            meaning[label(c, cond, None)] = (c, cond, None)
    for c, cond, w, params in tuned:
        lab = label(c, cond, w)
        specs.append(ControllerSpec(lab, c, {**params, **cond.params()}))
        meaning[lab] = (c, cond, w)
    return specs, meaning


def rejudge(doc: Mapping[str, Any], out: Path, ex: Any, held_out: int | None = None,
            stop_time: float | None = STOP_TIME) -> tuple[dict[str, Any], float]:
    """``doc``'s sets (its default gains and tuned sets, unchanged) judged again on held-out
    plants, each point with its runs plant by plant: the document with the new points and
    answer, and the largest relative difference of a median (RMS tracking, TV(tau)) from the
    document's own points on the plants both hold (0.0: the same runs, bit for bit). With
    ``held_out`` plants other than the document's, the new set is the first ``held_out``
    draws of the same seed. ``ex``: a :class:`rapm_cosim.study.report.Runner`."""
    ctrls = list(doc["controllers"])
    conds = [Condition(c["h"], c["omega"]) for c in doc["conditions"]]
    by_tag = {c.tag: c for c in conds}
    n = int(doc["held_out"].split(" plants")[0]) if held_out is None else held_out
    _train, hold = sets(1, n, stop_time)
    if held_out is None and hold.describe() != doc["held_out"]:
        raise ParameterError("held-out set", hold.describe(), f"the document's: {doc['held_out']}")
    specs, meaning = held_out_specs(ctrls, conds, [(r["controller"], by_tag[r["condition"]], r["w_tv"], r["params"])
                                                   for r in doc["results"]])
    base, bundle = ex.resolve()
    res = run_batch(held_out_study(specs, hold), base, out / "held-out", bundle=bundle, executor=ex.executor(),
                    workers=ex.workers, scheduler=ex.scheduler, progress=_named(ex, "tune held-out"),
                    overwrite=ex.overwrite)
    points = _points(res.records, meaning)
    old = {(p["label"], p["noise"]): p for p in doc["points"]}
    diff = 0.0
    if n == int(doc["held_out"].split(" plants")[0]):
        for p in points:
            q = old.get((p["label"], p["noise"]))
            for m in ("rms_e", "tv_tau"):
                if q is not None and math.isfinite(q[m]) and q[m] != 0:
                    diff = max(diff, abs(p[m] / q[m] - 1.0))
    new = {**doc, "points": points, "held_out": hold.describe(),
           "answer": answers(points, [(c.tag, c.describe()) for c in conds], ctrls)}
    return new, diff


def run_tune(out: Path, ex: Any, controllers: Sequence[str] = TUNABLE, popsize: int = POPSIZE,
             maxiter: int = StopRule.maxiter, plants: int = 2, held_out: int = HELD_OUT.plants, stop_time: float | None = STOP_TIME,
             weights: Sequence[float] = WEIGHTS, conditions: Sequence[Condition | tuple[float, float]] = CONDITIONS,
             tol: float = StopRule.tol, patience: int = StopRule.patience, method: str = METHOD,
             test: str = StopRule.test
             ) -> tuple[str, list[Path], list[Path], int]:
    """Tune each controller under the same budget at each condition, once per weight of TV(tau);
    ``.ssv`` per set; held-out comparison per condition and noise, convergence, fronts, the
    answer. ``ex``: a :class:`rapm_cosim.study.report.Runner`. Returns (markdown, figures,
    tables, failed runs); :func:`rapm_cosim.study.report.run_tune` claims the folder first."""
    from rapm_cosim.master.ssp import write_parameter_values

    ctrls = check_controllers(controllers)
    ws = check_weights(weights)
    conds = check_conditions(conditions)
    rule = StopRule(maxiter, tol, patience, test)
    train, hold = sets(plants, held_out, stop_time)
    log.info("tune objective: %s; weights of TV(tau): %s", Objective(w_tv=ws[0]).describe(),
             ", ".join(f"{w:g}" for w in ws))
    log.info("tune search: %s", describe_search(method, popsize))
    log.info("tune stop rule: %s; conditions: %s", rule.describe(), "; ".join(c.describe() for c in conds))
    log.info("tune training set: %s; held-out set: %s", train.describe(), hold.describe())
    base, bundle = ex.resolve()
    tasks = [Task(c, Objective(w_tv=w), cond) for cond in conds for c in ctrls for w in ws]
    results = tune_all(tasks, base, out / "training", popsize=popsize, rule=rule, method=method, training=train,
                       bundle=bundle,
                       executor=ex.executor(), workers=ex.workers, scheduler=ex.scheduler, overwrite=ex.overwrite,
                       progress=lambda n: _named(ex, n))
    specs, meaning = held_out_specs(ctrls, conds, [(r.controller, r.condition, r.weights.w_tv, r.params)
                                                   for r in results])
    files: dict[str, str] = {}
    tables: list[Path] = []
    for r in results:
        lab, name = label(r.controller, r.condition, r.weights.w_tv), ssv_name(r.controller, r.condition,
                                                                              r.weights.w_tv)
        tables.append(write_parameter_values(dict(sorted(r.params.items())), out / name, name=name.removesuffix(".ssv")))
        files[lab] = name
    res = run_batch(held_out_study(specs, hold), base, out / "held-out", bundle=bundle, executor=ex.executor(),
                    workers=ex.workers, scheduler=ex.scheduler, progress=_named(ex, "tune held-out"),
                    overwrite=ex.overwrite)
    # each tuned set on the shipped system (nominal plant, no noise) at its condition, over the horizon
    shipped = Study(name="tune-shipped", controllers=tuple(s for s in specs if s.label in files), stop_time=stop_time)
    sh = run_batch(shipped, base, out / "shipped", bundle=bundle, executor=ex.executor(), workers=ex.workers,
                   scheduler=ex.scheduler, progress=_named(ex, "tune shipped"), overwrite=ex.overwrite)
    points = _points(res.records, meaning)
    doc = _document(results, ws, popsize, rule, train, hold, conds, ctrls, points, sh.records, files, meaning,
                    ex.base, method)
    md = markdown(doc)
    figs = [convergence_figure(results, out / "tune_convergence.png")]
    figs += [pareto_figure(points, cond, out / f"tune_pareto_{cond.tag}.png") for cond in conds]
    tables += [res.table, _write(out, TUNE_JSON, json.dumps(doc, indent=2, sort_keys=True) + "\n"),
               _write(out, README_SECTION, readme_section(doc)), _write(out, "summary.md", md)]
    return md, figs, tables, res.failed + sh.failed


def answers(points: Sequence[Mapping[str, Any]], conds: Sequence[tuple[str, str]],
            ctrls: Sequence[str]) -> list[dict[str, Any]]:
    """Per condition (tag, description) and noise level: the fronts compared, who wins, where
    the RAFSMSC variants lose, where each breaks (:mod:`rapm_cosim.study.tune_answer`)."""
    out = []
    for tag, describe in conds:
        for noise in (False, True):
            here = [p for p in points if p["condition"] == tag and p["noise"] == noise]
            cmp = ta.compare(here, ctrls)
            out.append({"condition": tag, "describe": describe, "noise": noise, **cmp,
                        "winners": ta.winners_sentence(cmp), "breaks": ta.breaks_sentence(here, ctrls),
                        "rafsmsc": [ta.loses_sentence(cmp, n) for n in ta.RAFSMSC_NAMES if n in ctrls]})
    return out


def _document(results: Sequence[TuneResult], ws: Sequence[float], popsize: int, rule: StopRule, train: Any,
              hold: Any, conds: Sequence[Condition], ctrls: Sequence[str], points: Sequence[Mapping[str, Any]],
              shipped: Sequence[Mapping[str, Any]], files: Mapping[str, str],
              meaning: Mapping[str, tuple[str, Condition, float | None]], base: str, method: str = METHOD
              ) -> dict[str, Any]:
    """Everything the report states, as data (``tune.json``)."""
    answer = answers(points, [(c.tag, c.describe()) for c in conds], ctrls)
    ship = {r["controller"]: r for r in shipped}
    reproduce = []
    for lab, f in files.items():
        c, cond, _w = meaning[lab]
        run = ship[lab]
        ok = run.get("status") == "ok"
        reproduce.append({"file": f, "controller": c, "condition": cond.tag, "status": run.get("status"),
                        "command": reproduce_command(c, cond, f, train.stop_time, f"out/{f.removesuffix('.ssv')}"),
                          "rms_e": run.get("rms_e") if ok else None, "tv_tau": run.get("tv_tau") if ok else None})
    return {"objective": Objective(w_tv=ws[0]).describe(), "weights": list(ws), "stop_rule": rule.describe(),
            "popsize": popsize, "maxiter": rule.maxiter, **search_settings(method, rule.test),
            "training": train.describe(), "held_out": hold.describe(),
            "base": base, "controllers": list(ctrls), "knobs": {c: [[k.label, k.lo, k.hi, k.log] for k in KNOBS[c]]
                                                               for c in ctrls},
            "conditions": [{"tag": c.tag, "h": c.h, "omega": c.omega, "describe": c.describe()} for c in conds],
            "points": list(points), "answer": answer, "reproduce": reproduce,
            "results": [{"controller": r.controller, "condition": r.condition.tag, "w_tv": r.weights.w_tv,
                         "params": r.params, "objective": r.objective, "default_objective": r.default_objective,
                         "evaluations": r.evaluations, "per_parameter": r.per_parameter, "status": r.status,
                         "found_by": r.found_by,
                         "generations": r.generations, "history": [list(h) for h in r.history]} for r in results]}
