"""Tuning the five controllers with differential evolution, identically for all.

The objective (:class:`Objective`, the one definition; :data:`OBJECTIVE` is the default, and
``describe()`` is the sentence the ``tune`` report prints) of a candidate, over the training
set (:data:`TRAINING`: sampled plants, each in the ``nominal`` setting without and with
measurement noise 10 um / 1 mm/s) at one condition (:class:`Condition`: sample period h and
rose speed omega):

    J = w_track * mean(rms_e + rms_contour) / 1 mm  +  w_tv * mean(TV(tau) rate) / (1000 N m/s)

with a hard constraint: a candidate whose run saturates, fails or leaves the 5 cm bound in
any training run gets J = 1e3 + (number of such runs). Several ``w_tv`` give a Pareto front
(held-out tracking against TV(tau)), one per condition.

The search (:class:`Search`) is differential evolution, best/1/bin with dither F in
[0.5, 1), crossover 0.7 and deferred updating (scipy's default strategy), from a
Latin-hypercube population of ``popsize`` points (the same for every weight of one
controller), in log10 space for scale parameters (:data:`KNOBS`). It stops by a stated rule
(:class:`StopRule`): when the best J improved by less than ``tol`` (1 %) over the last
``patience`` (2) generations and is not penalised, else after ``maxiter`` generations; each
search records whether it converged. All searches (controllers x weights x conditions) step
in lockstep: one batch per generation holds every candidate of every running search (one
progress bar per batch, named), and a candidate already evaluated (the same controller,
gains and condition) is not run again. Every controller gets the same budget: the same
population and the same maximum number of generations, so the same number of evaluations
at most but not the same per parameter (2 to 9 parameters; the report states both). The
training and the held-out sets (:class:`RunSet`) differ in their plants (other seeds) and in
their noise seeds, and share the horizon (one stop time).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control.registry import default_gain_parameters
from rapm_cosim.study.catalog import HELD_OUT_SEED, TRAIN_SEED, plant_distributions
from rapm_cosim.study.engine import Progress, run_batch
from rapm_cosim.study.execute import Base, Bundle
from rapm_cosim.study.spec import ControllerSpec, Study, Value

log = logging.getLogger(__name__)

W_TV = 1.0
NOISE_POS = 1e-5
NOISE_VEL = 1e-3
#: the noise seeds of the training and held-out runs (they differ: no noise sequence is seen twice)
TRAIN_NOISE_SEED = 2
HELD_OUT_NOISE_SEED = 1
#: the horizon of every training and held-out run [s] (half the rose)
STOP_TIME = 3.14159


@dataclass(frozen=True)
class Objective:
    """J of a candidate over its training runs (see the module docstring): two weighted terms,
    each scaled, and a hard-constraint penalty."""

    w_track: float = 1.0
    w_tv: float = W_TV
    #: tracking term: mean(rms_e + rms_contour) / track_scale [m]
    track_scale: float = 1e-3
    #: torque-variation term: mean(tv_rate_tau) / tv_scale [N m/s]
    tv_scale: float = 1e3
    #: J of a candidate with a saturating, failed or unbounded run: penalty + the number of such runs
    penalty: float = 1e3

    def __post_init__(self) -> None:
        for name in ("w_track", "w_tv"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"objective.{name}", v, "a finite number >= 0")
        if self.w_track == 0 and self.w_tv == 0:
            raise ParameterError("objective.w_tv", self.w_tv, "> 0 when w_track is 0 (J would be 0 for all)")
        for name in ("track_scale", "tv_scale", "penalty"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"objective.{name}", v, "a finite number > 0")

    def terms(self, records: Iterable[Mapping[str, Any]]) -> dict[str, float]:
        """The unweighted terms of one candidate's runs: ``track``, ``tv`` (NaN when some run
        is bad) and ``bad`` (the runs that fail, saturate or leave the bound)."""
        rs = list(records)
        if not rs:
            raise ParameterError("records", rs, "at least one training run")
        bad = sum(1 for r in rs if r.get("status") != "ok" or not r.get("bounded") or r.get("saturated"))
        if bad:
            return {"track": math.nan, "tv": math.nan, "bad": float(bad)}
        return {"track": float(np.mean([r["rms_e"] + r["rms_contour"] for r in rs])) / self.track_scale,
                "tv": float(np.mean([r["tv_rate_tau"] for r in rs])) / self.tv_scale, "bad": 0.0}

    def __call__(self, records: Iterable[Mapping[str, Any]]) -> float:
        return self.of_terms(self.terms(records))

    def of_terms(self, t: Mapping[str, float]) -> float:
        """J from the terms of :meth:`terms` (the same for any weight: evaluated once)."""
        if t["bad"]:
            return self.penalty + t["bad"]
        return self.w_track * t["track"] + self.w_tv * t["tv"]

    def describe(self) -> str:
        """The objective as one sentence (the ``tune`` report's)."""
        return (f"J = {self.w_track:g} x mean(RMS tracking + RMS contour) / {self.track_scale * 1e3:g} mm + "
                f"{self.w_tv:g} x mean(TV(tau) rate) / ({self.tv_scale:g} N m/s), means over the training runs; "
                f"hard constraint: J = {self.penalty:g} + (runs that saturate, fail or leave the 5 cm bound)")


OBJECTIVE = Objective()


@dataclass(frozen=True)
class RunSet:
    """The plants and noise of a training or held-out set: ``plants`` draws of the Monte
    Carlo distribution from ``seed``, each without noise and with noise of ``noise_seed``,
    over ``stop_time``."""

    name: str
    plants: int
    seed: int
    noise_seed: int
    stop_time: float | None = STOP_TIME

    def cases(self) -> tuple[dict[str, Value], dict[str, Value]]:
        return ({"controller.noise_pos": 0.0},
                {"controller.noise_pos": NOISE_POS, "controller.noise_vel": NOISE_VEL,
                 "controller.noise_seed": self.noise_seed})

    def study(self, specs: Sequence[ControllerSpec], label: str | None = None) -> Study:
        """Every controller x (plant, without / with noise)."""
        return Study(name=label or self.name, controllers=tuple(specs), distributions=plant_distributions(),
                     samples=self.plants, seed=self.seed, cases=self.cases(), stop_time=self.stop_time)

    def describe(self) -> str:
        return (f"{self.plants} plants (seed {self.seed}) x (no noise, noise 10 um / 1 mm/s with noise seed "
                f"{self.noise_seed}), stop time {self.stop_time} s")


TRAINING = RunSet("training", 2, TRAIN_SEED, TRAIN_NOISE_SEED)
HELD_OUT = RunSet("held-out", 10, HELD_OUT_SEED, HELD_OUT_NOISE_SEED)


@dataclass(frozen=True)
class Knob:
    """A tuned parameter: the names it sets (both axes), bounds, log10 search."""

    label: str
    names: tuple[str, ...]
    lo: float
    hi: float
    log: bool = False

    def value(self, u: float) -> float:
        return 10.0 ** u if self.log else u

    def coordinate(self, v: float) -> float:
        """The search coordinate of value ``v`` (the inverse of :meth:`value`)."""
        return math.log10(v) if self.log else v

    def bounds(self) -> tuple[float, float]:
        return (math.log10(self.lo), math.log10(self.hi)) if self.log else (self.lo, self.hi)


_RAFSMSC_KNOBS = (Knob("R", ("controller.R_x", "controller.R_y"), 0.0, 50.0),
                  Knob("A", ("controller.A_x", "controller.A_y"), 5.0, 300.0, True),
                  Knob("gamma", ("controller.gamma",), 0.0, 5.0),
                  Knob("rho", ("controller.rho",), 0.0, 20.0),
                  Knob("delta_r", ("controller.delta_r",), 0.1, 100.0, True),
                  Knob("s_scale", ("controller.s_scale",), 1e-3, 0.1, True),
                  Knob("k_scale", ("controller.k_scale", "controller.eps_scale"), 0.5, 50.0, True))
_KP = Knob("Kp", ("controller.kp_x", "controller.kp_y"), 100.0, 1e5, True)
_KD = Knob("Kd", ("controller.kd_x", "controller.kd_y"), 10.0, 2000.0, True)

#: the tuned parameters of each controller, bounds holding its defaults (docs/studies/tune.md lists them)
KNOBS: dict[str, tuple[Knob, ...]] = {
    "ctc": (_KP, _KD),
    "rafsmsc": _RAFSMSC_KNOBS,
    # the shares of the sampling limit K_lim (defaults 0.5, 0.25); share_k + share_r >= 1 is beyond the limit
    "rafsmsc-sampled": (*_RAFSMSC_KNOBS, Knob("share_k", ("controller.share_k",), 0.05, 1.0, True),
                        Knob("share_r", ("controller.share_r",), 0.02, 1.0, True)),
    # Ki default 9000 1/s^3 (R Kp); the continuous loop needs Ki < Kp Kd
    "ctc-integral": (_KP, _KD, Knob("Ki", ("controller.ki_x", "controller.ki_y"), 10.0, 1e6, True)),
    # targets Kp0, Kd0 (defaults 24000, 530) and the caps Kp h^2 (0.5), Kd h (1.0; the sampled loop needs < 2)
    "ctc-sampled": (_KP, _KD, Knob("kp_h2", ("controller.kp_h2",), 0.05, 1.0, True),
                    Knob("kd_h", ("controller.kd_h",), 0.1, 1.9, True)),
}
#: the controllers ``tune`` accepts
TUNABLE = tuple(KNOBS)


def check_controllers(names: Iterable[str]) -> tuple[str, ...]:
    """``names`` if each is tunable and none repeats (ParameterError naming the value and the allowed ones)."""
    out = tuple(names)
    if not out:
        raise ParameterError("controllers", list(out), f"one or more of {', '.join(TUNABLE)}")
    for n in out:
        if n not in KNOBS:
            from rapm_cosim.common.validation import did_you_mean

            raise ParameterError("controllers", n, f"one of {', '.join(TUNABLE)}{did_you_mean(n, TUNABLE)}")
    if len(set(out)) != len(out):
        raise ParameterError("controllers", list(out), "distinct names")
    return out


@dataclass(frozen=True)
class Condition:
    """Where a controller is tuned and judged: sample period ``h`` [s] and rose speed ``omega`` [rad/s]."""

    h: float = 1e-3
    omega: float = 1.0

    def __post_init__(self) -> None:
        for name, v in (("h", self.h), ("omega", self.omega)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"condition.{name}", v, "a finite number > 0")
        if self.h > 0.1:
            raise ParameterError("condition.h", self.h, "a sample period in seconds, at most 0.1 (1e-3 is 1 ms)")

    def params(self) -> dict[str, Value]:
        return {"run.step": float(self.h), "trajectory.omega": float(self.omega)}

    @property
    def tag(self) -> str:
        """A name for files: ``h1ms-omega2.5``."""
        return f"h{self.h * 1e3:g}ms-omega{self.omega:g}"

    def describe(self) -> str:
        return f"h = {self.h * 1e3:g} ms, omega = {self.omega:g} rad/s"


#: the conditions of ``tune`` (issue 19): the paper's, a slow sample rate, a fast rose
CONDITIONS = (Condition(1e-3, 1.0), Condition(4e-3, 1.0), Condition(1e-3, 2.5))


@dataclass(frozen=True)
class StopRule:
    """Stop a search when its best J improved by less than ``tol`` (relative) over the last
    ``patience`` generations and is not penalised (converged); else after ``maxiter``
    generations after the initial population (the budget)."""

    maxiter: int = 15
    tol: float = 0.01
    patience: int = 2

    def __post_init__(self) -> None:
        if not (isinstance(self.maxiter, int) and self.maxiter >= 0):
            raise ParameterError("maxiter", self.maxiter, "an integer >= 0")
        if not (isinstance(self.patience, int) and self.patience >= 1):
            raise ParameterError("patience", self.patience, "an integer >= 1")
        if not (math.isfinite(self.tol) and self.tol >= 0):
            raise ParameterError("tol", self.tol, "a finite number >= 0")

    def converged(self, best: Sequence[float], penalty: float) -> bool:
        """``best``: the best J after each batch (the initial population first)."""
        if len(best) <= self.patience or best[-1] >= penalty:
            return False
        old = best[-1 - self.patience]
        return old - best[-1] <= self.tol * abs(old)

    def describe(self) -> str:
        return (f"a search stops when its best J improved by less than {100 * self.tol:g} % over the last "
                f"{self.patience} generations and is not penalised (converged), else after {self.maxiter} "
                "generations after the initial population (not converged: the budget)")


@dataclass
class TuneResult:
    controller: str
    params: dict[str, float]
    objective: float
    default_objective: float
    evaluations: int
    #: (evaluations so far, best J so far) after each batch: the convergence curve
    history: list[tuple[int, float]] = field(default_factory=list)
    weights: Objective = OBJECTIVE
    condition: Condition = Condition()
    #: converged (the stop rule), budget (maxiter reached first) or infeasible (every candidate penalised)
    status: str = "budget"

    @property
    def per_parameter(self) -> float:
        """Evaluations per tuned parameter (knob)."""
        return self.evaluations / len(KNOBS[self.controller])

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def generations(self) -> int:
        """Generations after the initial population."""
        return max(len(self.history) - 1, 0)


#: a factory of one progress callback per batch, given the batch's name
BatchProgress = Callable[[str], "Progress | None"]


def training_study(label: str, controller: str, candidates: Sequence[Mapping[str, Value]],
                   training: RunSet = TRAINING, condition: Condition | None = None) -> Study:
    """Every candidate x (plant, without / with noise) of ``training`` (at ``condition``)."""
    extra = condition.params() if condition is not None else {}
    cands = [ControllerSpec(f"{label}#{i}", controller, {**dict(c), **extra}) for i, c in enumerate(candidates)]
    return training.study(cands, f"tune-{label}")


def objective(records: Iterable[Mapping[str, Any]], obj: Objective = OBJECTIVE) -> float:
    """J of one candidate's training runs (:class:`Objective`)."""
    return obj(records)


def candidate_params(controller: str, x: Sequence[float]) -> dict[str, float]:
    """The gains of search point ``x`` (one value per knob of ``controller``)."""
    out: dict[str, float] = {}
    for knob, u in zip(KNOBS[controller], x):
        for n in knob.names:
            out[n] = knob.value(float(u))
    return out


def default_params(controller: str) -> dict[str, float]:
    """The default values of ``controller``'s knobs (as ``controller.<name>``)."""
    names = {n for kn in KNOBS[controller] for n in kn.names}
    return {f"controller.{k}": float(v) for k, v in default_gain_parameters(controller).items()
            if f"controller.{k}" in names}


def evaluate(controller: str, candidates: Sequence[Mapping[str, Value]], base: Base, out_dir: Path, *,
             training: RunSet = TRAINING, obj: Objective = OBJECTIVE, bundle: Bundle | None = None,
             executor: str = "serial", workers: int = 1, scheduler: str | None = None,
             overwrite: bool = False, progress: Progress | None = None,
             condition: Condition | None = None) -> list[float]:
    """J of each candidate (one batch for all of them)."""
    study = training_study(controller, controller, candidates, training, condition)
    res = run_batch(study, base, out_dir, bundle=bundle, executor=executor, workers=workers,
                    scheduler=scheduler, table_name="table.csv", overwrite=overwrite, progress=progress)
    per: dict[str, list[dict[str, Any]]] = {}
    for r in res.records:
        per.setdefault(r["controller"], []).append(r)
    return [obj(per[c.label]) for c in study.controllers]


#: differential evolution's crossover probability and dither range of F (scipy's defaults)
CROSSOVER = 0.7
DITHER = (0.5, 1.0)


class Search:
    """Differential evolution (best/1/bin, dither, deferred updating) of one controller under
    one objective at one condition, driven from outside: :meth:`ask` the points to evaluate,
    :meth:`tell` their J."""

    def __init__(self, controller: str, obj: Objective, condition: Condition, popsize: int, rule: StopRule,
                 seed: int) -> None:
        from scipy.stats import qmc

        if popsize < 5:
            raise ParameterError("popsize", popsize, "an integer >= 5")
        self.controller, self.obj, self.condition, self.rule = controller, obj, condition, rule
        knobs = KNOBS[controller]
        b = [k.bounds() for k in knobs]
        self.lo = np.array([x[0] for x in b])
        self.hi = np.array([x[1] for x in b])
        self.rng = np.random.default_rng(seed)
        self.trials = qmc.scale(qmc.LatinHypercube(d=len(knobs), seed=seed).random(popsize), self.lo, self.hi)
        # the default gains are one member of the initial population: a tuned set is never worse on training
        dflt = default_params(controller)
        self.default_x = np.array([k.coordinate(dflt[k.names[0]]) for k in knobs])
        self.trials[0] = self.default_x
        self.pop = self.trials.copy()
        self.fit = np.full(popsize, math.inf)
        self.history: list[tuple[int, float]] = []
        self.evaluations = 0
        self.status = "running"

    @property
    def tag(self) -> str:
        return f"{self.controller} w_tv {self.obj.w_tv:g} @ {self.condition.describe()}"

    @property
    def running(self) -> bool:
        return self.status == "running"

    def _params(self, x: np.ndarray) -> dict[str, float]:
        """The gains of point ``x`` (the default point: exactly the registry's defaults)."""
        if np.array_equal(x, self.default_x):
            return default_params(self.controller)
        return candidate_params(self.controller, list(x))

    def ask(self) -> list[dict[str, float]]:
        return [self._params(x) for x in self.trials]

    def tell(self, js: Sequence[float]) -> None:
        j = np.asarray(js, dtype=float)
        better = j <= self.fit
        self.pop[better] = self.trials[better]
        self.fit[better] = j[better]
        self.evaluations += len(j)
        self.history.append((self.evaluations, float(self.fit.min())))
        best = [h[1] for h in self.history]
        if self.rule.converged(best, self.obj.penalty):
            self.status = "converged"
        elif len(self.history) > self.rule.maxiter:
            self.status = "infeasible" if best[-1] >= self.obj.penalty else "budget"
        else:
            self.trials = self._trials()

    def _trials(self) -> np.ndarray:
        n, d = self.pop.shape
        best = self.pop[int(np.argmin(self.fit))]
        f = self.rng.uniform(*DITHER)
        out = np.empty_like(self.pop)
        for i in range(n):
            r1, r2 = self.rng.choice([k for k in range(n) if k != i], 2, replace=False)
            mutant = best + f * (self.pop[r1] - self.pop[r2])
            cross = self.rng.random(d) < CROSSOVER
            cross[self.rng.integers(d)] = True
            trial = np.where(cross, mutant, self.pop[i])
            out_of = (trial < self.lo) | (trial > self.hi)   # scipy's rule: redrawn inside the bounds
            trial[out_of] = self.lo[out_of] + self.rng.random(int(out_of.sum())) * (self.hi - self.lo)[out_of]
            out[i] = trial
        return out

    def result(self, default_objective: float) -> TuneResult:
        i = int(np.argmin(self.fit))
        return TuneResult(self.controller, self._params(self.pop[i]), float(self.fit[i]),
                          default_objective, self.evaluations, list(self.history), self.obj, self.condition,
                          self.status)


@dataclass(frozen=True)
class Task:
    """One search of :func:`tune_all`: a controller, a weight of TV(tau), a condition."""

    controller: str
    obj: Objective = OBJECTIVE
    condition: Condition = Condition()
    #: the search's seed (its initial population and its draws); None: the training set's seed
    seed: int | None = None


def _key(controller: str, condition: Condition, params: Mapping[str, float]) -> tuple[Any, ...]:
    return (controller, condition.h, condition.omega, tuple(sorted(params.items())))


@dataclass
class _Runner:
    base: Base
    out: Path
    training: RunSet
    bundle: Bundle | None
    executor: str
    workers: int
    scheduler: str | None
    overwrite: bool
    progress: BatchProgress | None
    #: the training runs of every candidate evaluated (weight-independent: each is run once)
    records: dict[tuple[Any, ...], list[dict[str, Any]]] = field(default_factory=dict)

    def run(self, folder: str, name: str, wanted: Sequence[tuple[str, Condition, Mapping[str, float]]]) -> None:
        """Evaluate the candidates not yet evaluated, in one batch (its bar: ``name``, the count of
        those candidates)."""
        todo: dict[tuple[Any, ...], tuple[str, Condition, Mapping[str, float]]] = {}
        for c, cond, p in wanted:
            k = _key(c, cond, p)
            if k not in self.records:
                todo.setdefault(k, (c, cond, p))
        if not todo:
            return
        keys = list(todo)
        specs = [ControllerSpec(f"{c}@{cond.tag}#{i}", c, {**p, **cond.params()})
                 for i, (c, cond, p) in enumerate(todo.values())]
        study = self.training.study(specs, f"tune-{folder}")
        bar = None if self.progress is None else self.progress(f"tune {name}, {len(todo)} candidates")
        res = run_batch(study, self.base, self.out / folder, bundle=self.bundle, executor=self.executor,
                        workers=self.workers, scheduler=self.scheduler, table_name="table.csv",
                        overwrite=self.overwrite, progress=bar)
        per: dict[str, list[dict[str, Any]]] = {}
        for r in res.records:
            per.setdefault(r["controller"], []).append(r)
        for k, spec in zip(keys, specs):
            self.records[k] = per[spec.label]

    def j(self, task_obj: Objective, controller: str, condition: Condition, params: Mapping[str, float]) -> float:
        return task_obj(self.records[_key(controller, condition, params)])


def tune_all(tasks: Sequence[Task], base: Base, out_dir: str | Path, *, popsize: int = 8,
             rule: StopRule = StopRule(), training: RunSet = TRAINING, bundle: Bundle | None = None,
             executor: str = "serial", workers: int = 1, scheduler: str | None = None, overwrite: bool = False,
             progress: BatchProgress | None = None, runner: _Runner | None = None) -> list[TuneResult]:
    """Every task's search, in lockstep (one batch per generation for all running searches;
    the default gains of each controller and condition in the first); ``progress(name)``
    gives the progress callback of each batch. ``runner``: the evaluations' store, to share
    them with other batches (:mod:`rapm_cosim.study.tune_check`); None: a new one."""
    for t in tasks:
        check_controllers([t.controller])
    if len(set(tasks)) != len(tasks):
        raise ParameterError("tasks", [f"{t.controller} w_tv {t.obj.w_tv:g} @ {t.condition.describe()}"
                                       for t in tasks], "distinct tasks")
    searches = [Search(t.controller, t.obj, t.condition, popsize, rule, training.seed if t.seed is None else t.seed)
                for t in tasks]
    if runner is None:
        runner = _Runner(base, Path(out_dir), training, bundle, executor, workers, scheduler, overwrite, progress)
    defaults = {(t.controller, t.condition): default_params(t.controller) for t in tasks}
    gen = 0
    while any(s.running for s in searches):
        live = [s for s in searches if s.running]
        asked = {id(s): s.ask() for s in live}
        wanted = [(s.controller, s.condition, p) for s in live for p in asked[id(s)]]
        if gen == 0:
            wanted += [(c, cond, p) for (c, cond), p in defaults.items()]
        runner.run(f"gen{gen:03d}", f"generation {gen}/{rule.maxiter}: {len(live)} searches", wanted)
        for s in live:
            s.tell([runner.j(s.obj, s.controller, s.condition, p) for p in asked[id(s)]])
            log.info("%s: generation %d (%d candidates), best J %.4g%s", s.tag, gen, len(asked[id(s)]),
                     s.history[-1][1], "" if s.running else f", {s.status}")
        gen += 1
    return [s.result(runner.j(s.obj, s.controller, s.condition, defaults[(s.controller, s.condition)]))
            for s in searches]


def tune(controller: str, base: Base, out_dir: str | Path, *, popsize: int = 8, maxiter: int = 15,
         training: RunSet = TRAINING, obj: Objective = OBJECTIVE, bundle: Bundle | None = None,
         executor: str = "serial", workers: int = 1, scheduler: str | None = None, overwrite: bool = False,
         progress: BatchProgress | None = None, condition: Condition = Condition(), tol: float = 0.01,
         patience: int = 2) -> TuneResult:
    """One search (:func:`tune_all` of one task)."""
    return tune_all([Task(controller, obj, condition)], base, out_dir, popsize=popsize,
                    rule=StopRule(maxiter, tol, patience), training=training, bundle=bundle, executor=executor,
                    workers=workers, scheduler=scheduler, overwrite=overwrite, progress=progress)[0]


def held_out_study(specs: Sequence[ControllerSpec], held_out: RunSet = HELD_OUT) -> Study:
    """The held-out comparison: other plants and another noise seed than the training set's."""
    return held_out.study(specs, "tune-held-out")


def sets(plants: int, held_out: int, stop_time: float | None = STOP_TIME) -> tuple[RunSet, RunSet]:
    """The training and held-out sets of ``tune``, over one horizon."""
    return replace(TRAINING, plants=plants, stop_time=stop_time), replace(HELD_OUT, plants=held_out,
                                                                          stop_time=stop_time)
