"""The search of ``rapm-cosim tune`` (:mod:`rapm_cosim.study.tune` states the problem).

The search (:data:`METHODS`) is CMA-ES (:class:`CMAESSearch`, the ``cma`` package, the
default) from the default gains, or differential evolution (:class:`Search`), best/1/bin with
dither F in [0.5, 1), crossover 0.7 and deferred updating (scipy's default strategy), from a
Latin-hypercube population of ``popsize`` points (the same for every weight of one
controller); both in log10 space for scale parameters (:data:`~rapm_cosim.study.tune.KNOBS`).
It stops by a stated rule (:class:`~rapm_cosim.study.tune_settings.StopRule`; the default
search and its recording are in :mod:`rapm_cosim.study.tune_settings`): by default when the
population's J lie within ``tol`` (1 %, a spread), or, with the stall test, when the best J improved by less than
``tol`` over the last ``patience`` (2) generations (a stall), neither with a penalised
member, else after ``maxiter`` generations; each search
records whether it converged. All searches (controllers x weights x
conditions) step in lockstep (:func:`tune_all`): one batch per generation holds every
candidate of every running search (one progress bar per batch, named), and a candidate
already evaluated (the same controller, gains and condition) is not run again. A search's
answer is the best point, under its own J, of every point that the searches of its
controller and condition from the same seed evaluated (:func:`pooled_answers`): each
evaluation is a point of the trade-off whose J under every weight is known, so a point one
weight's search found is taken for another weight when it scores better there. Every
controller gets the same budget: the same population and the same maximum number of
generations, so the same number of evaluations at most but not the same per parameter (2 to
9 parameters; the report states both).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.study.engine import Progress, run_batch
from rapm_cosim.study.execute import Base, Bundle
from rapm_cosim.study.spec import ControllerSpec, Value
from rapm_cosim.study.tune import (
    KNOBS,
    OBJECTIVE,
    TRAINING,
    Condition,
    Objective,
    RunSet,
    candidate_params,
    check_controllers,
    default_params,
    training_study,
)
from rapm_cosim.study.tune_settings import (
    METHOD,
    POPSIZE,
    STOP_TESTS,
    StopRule,
    search_settings,
)

__all__ = ["CROSSOVER", "DITHER", "METHOD", "METHODS", "POPSIZE", "SIGMA0", "STOP_TESTS", "BatchProgress", "CMAESSearch", "Search",
           "StopRule", "Task", "TuneResult", "check_method", "describe_search", "evaluate", "pooled_answers",
           "search_settings", "tune", "tune_all"]

log = logging.getLogger(__name__)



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
    #: the weight of TV(tau) of the search that evaluated the answer, when another search of the
    #: same controller, condition and seed did (:func:`pooled_answers`); None: this search
    found_by: float | None = None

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
    :meth:`tell` their J. The base of every method of :data:`METHODS`: the bounds (the knobs'
    search coordinates), the default point, the history and the stop rule are shared."""

    def __init__(self, controller: str, obj: Objective, condition: Condition, popsize: int, rule: StopRule,
                 seed: int) -> None:
        if popsize < 5:
            raise ParameterError("popsize", popsize, "an integer >= 5")
        self.controller, self.obj, self.condition, self.rule, self.seed = controller, obj, condition, rule, seed
        knobs = KNOBS[controller]
        b = [k.bounds() for k in knobs]
        self.lo = np.array([x[0] for x in b])
        self.hi = np.array([x[1] for x in b])
        self.rng = np.random.default_rng(seed)
        dflt = default_params(controller)
        self.default_x = np.array([k.coordinate(dflt[k.names[0]]) for k in knobs])
        self.history: list[tuple[int, float]] = []
        self.evaluations = 0
        self.status = "running"
        self.trials = self._first(popsize, seed)

    def _first(self, popsize: int, seed: int) -> np.ndarray:
        """The initial population: a Latin hypercube whose first member is the default point."""
        from scipy.stats import qmc

        trials = qmc.scale(qmc.LatinHypercube(d=len(self.lo), seed=seed).random(popsize), self.lo, self.hi)
        # the default gains are one member of the initial population: a tuned set is never worse on training
        trials[0] = self.default_x
        self.pop = trials.copy()
        self.fit = np.full(popsize, math.inf)
        return trials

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
        population = self._update(j)
        self.evaluations += len(j)
        self.history.append((self.evaluations, self._best()[1]))
        best = [h[1] for h in self.history]
        ended = self._ended()
        if self.rule.converged(best, self.obj.penalty, population) or (ended and best[-1] < self.obj.penalty):
            self.status = "converged"
        elif len(self.history) > self.rule.maxiter or ended:
            self.status = "infeasible" if best[-1] >= self.obj.penalty else "budget"
        else:
            self.trials = self._trials()

    def _update(self, j: np.ndarray) -> np.ndarray:
        """Take the J of :attr:`trials`; returns the J of the current population."""
        better = j <= self.fit
        self.pop[better] = self.trials[better]
        self.fit[better] = j[better]
        return self.fit

    def _ended(self) -> bool:
        """The method's own termination (none for differential evolution)."""
        return False

    def _best(self) -> tuple[np.ndarray, float]:
        i = int(np.argmin(self.fit))
        return self.pop[i], float(self.fit[i])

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
        x, j = self._best()
        return TuneResult(self.controller, self._params(x), j, default_objective, self.evaluations,
                          list(self.history), self.obj, self.condition, self.status)


#: CMA-ES's initial step size, in the box scaled to [0, 1] per knob (a quarter of each range)
SIGMA0 = 0.25


class CMAESSearch(Search):
    """CMA-ES (the ``cma`` package, N. Hansen's) in the search box scaled to [0, 1] per knob
    (cma's boundary transformation keeps every point inside), from the default point with step
    size :data:`SIGMA0`; ``popsize`` points a generation, drawn from the search's own
    generator. The first batch is the default point and the first generation. The answer is
    the best point evaluated; the ``spread`` test reads the J of the last generation. cma's own
    termination criteria end a search too (converged unless penalised)."""

    def _first(self, popsize: int, seed: int) -> np.ndarray:
        import cma

        x0 = (self.default_x - self.lo) / (self.hi - self.lo)
        # randn from the search's generator (cma's own seed option would reseed numpy's global one)
        opts = {"popsize": popsize, "bounds": [0.0, 1.0], "seed": math.nan, "verbose": -9,
                # a generation of equal J (every point penalised alike) widens the step, not ends the search
                "tolflatfitness": 10 ** 6,
                "randn": lambda *shape: self.rng.standard_normal(shape)}
        self.es = cma.CMAEvolutionStrategy(list(x0), SIGMA0, opts)
        self.best_x, self.best_j = self.default_x, math.inf
        return np.vstack([self.default_x, self._ask()])

    def _ask(self) -> np.ndarray:
        self.asked = self.es.ask()
        return self.lo + np.clip(np.asarray(self.asked), 0.0, 1.0) * (self.hi - self.lo)

    def _update(self, j: np.ndarray) -> np.ndarray:
        i = int(np.argmin(j))
        if j[i] < self.best_j:
            self.best_x, self.best_j = self.trials[i].copy(), float(j[i])
        gen = j[-len(self.asked):]  # the first batch holds the default point before the generation
        self.es.tell(self.asked, list(gen))
        return gen

    def _best(self) -> tuple[np.ndarray, float]:
        return self.best_x, self.best_j

    def _ended(self) -> bool:
        """cma's own termination criteria (its tolerances on x and f, a flat or stagnating
        generation, a degenerate covariance): the search cannot go on."""
        return bool(self.es.stop())

    def _trials(self) -> np.ndarray:
        return self._ask()


#: the search methods ``tune`` offers, by name
METHODS: dict[str, type[Search]] = {"de": Search, "cmaes": CMAESSearch}


def check_method(method: str) -> type[Search]:
    """The search class of ``method`` (ParameterError naming the value and the allowed ones)."""
    if method not in METHODS:
        from rapm_cosim.common.validation import did_you_mean

        raise ParameterError("method", method, f"one of {', '.join(METHODS)}{did_you_mean(str(method), METHODS)}")
    return METHODS[method]



def describe_search(method: str, popsize: int) -> str:
    """The search as the ``tune`` report states it."""
    if method == "cmaes":
        how = (f"CMA-ES (the cma package), {popsize} points a generation from the default gains with step size "
               f"{SIGMA0:g} of each range, the same for every controller")
    else:
        how = ("differential evolution (best/1/bin, F dithered in [0.5, 1), crossover 0.7), population "
               f"{popsize} from a Latin hypercube whose first member is the default gains, the same for every "
               "controller")
    return (f"{how}; a search's answer is the best point under its J of all the points that the searches of its "
            "controller and condition evaluated (another weight's point where that scores better)")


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
    #: the candidates some batch asked for (evaluated then, or earlier)
    used: set[tuple[Any, ...]] = field(default_factory=set)

    def run(self, folder: str, name: str, wanted: Sequence[tuple[str, Condition, Mapping[str, float]]]) -> None:
        """Evaluate the candidates not yet evaluated, in one batch (its bar: ``name``, the count of
        those candidates)."""
        todo: dict[tuple[Any, ...], tuple[str, Condition, Mapping[str, float]]] = {}
        for c, cond, p in wanted:
            k = _key(c, cond, p)
            self.used.add(k)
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


def tune_all(tasks: Sequence[Task], base: Base, out_dir: str | Path, *, popsize: int = POPSIZE,
             rule: StopRule | None = None, method: str = METHOD, training: RunSet = TRAINING, bundle: Bundle | None = None,
             executor: str = "serial", workers: int = 1, scheduler: str | None = None, overwrite: bool = False,
             progress: BatchProgress | None = None, runner: _Runner | None = None) -> list[TuneResult]:
    """Every task's search, in lockstep (one batch per generation for all running searches;
    the default gains of each controller and condition in the first), by ``method`` (a name
    of :data:`METHODS`); ``progress(name)``
    gives the progress callback of each batch. ``runner``: the evaluations' store, to share
    them with other batches (:mod:`rapm_cosim.study.tune_check`); None: a new one."""
    rule = StopRule() if rule is None else rule
    for t in tasks:
        check_controllers([t.controller])
    if len(set(tasks)) != len(tasks):
        raise ParameterError("tasks", [f"{t.controller} w_tv {t.obj.w_tv:g} @ {t.condition.describe()}"
                                       for t in tasks], "distinct tasks")
    kind = check_method(method)
    searches = [kind(t.controller, t.obj, t.condition, popsize, rule, training.seed if t.seed is None else t.seed)
                for t in tasks]
    if runner is None:
        runner = _Runner(base, Path(out_dir), training, bundle, executor, workers, scheduler, overwrite, progress)
    defaults = {(t.controller, t.condition): default_params(t.controller) for t in tasks}
    #: per search: the points it asked, in order
    asked_all: dict[int, list[dict[str, float]]] = {id(s): [] for s in searches}
    gen = 0
    while any(s.running for s in searches):
        live = [s for s in searches if s.running]
        asked = {id(s): s.ask() for s in live}
        wanted = [(s.controller, s.condition, p) for s in live for p in asked[id(s)]]
        if gen == 0:
            wanted += [(c, cond, p) for (c, cond), p in defaults.items()]
        runner.run(f"gen{gen:03d}", f"generation {gen}/{rule.maxiter}: {len(live)} searches", wanted)
        for s in live:
            asked_all[id(s)] += asked[id(s)]
            s.tell([runner.j(s.obj, s.controller, s.condition, p) for p in asked[id(s)]])
            log.info("%s: generation %d (%d candidates), best J %.4g%s", s.tag, gen, len(asked[id(s)]),
                     s.history[-1][1], "" if s.running else f", {s.status}")
        gen += 1
    results = [s.result(runner.j(s.obj, s.controller, s.condition, defaults[(s.controller, s.condition)]))
               for s in searches]
    return pooled_answers(searches, results, [asked_all[id(s)] for s in searches], runner)


def pooled_answers(searches: Sequence[Search], results: Sequence[TuneResult],
                   asked: Sequence[Sequence[Mapping[str, float]]], runner: _Runner) -> list[TuneResult]:
    """Each search's result with the best point, under its own J, of every point that the
    searches of its controller and condition from the same seed asked (``asked``, per search),
    where that point scores strictly better than its own answer (``found_by``: the weight of
    the first search that asked it). Searches from other seeds are never pooled, so the
    restarts of :mod:`rapm_cosim.study.tune_check` stay independent. Costs no run: every
    point's training runs are in ``runner``'s store."""
    groups: dict[tuple[Any, ...], dict[tuple[Any, ...], tuple[Mapping[str, float], float]]] = {}
    for s, points in zip(searches, asked):
        group = groups.setdefault((s.controller, s.condition, s.seed), {})
        for p in points:
            group.setdefault(_key(s.controller, s.condition, p), (p, s.obj.w_tv))
    out = []
    for s, r in zip(searches, results):
        best = r
        for p, w in groups[(s.controller, s.condition, s.seed)].values():
            j = runner.j(s.obj, s.controller, s.condition, p)
            if j < best.objective:
                best = replace(r, params=dict(p), objective=j, found_by=None if w == s.obj.w_tv else w)
        out.append(best)
    return out


def tune(controller: str, base: Base, out_dir: str | Path, *, popsize: int = POPSIZE,
         maxiter: int = StopRule.maxiter,
         training: RunSet = TRAINING, obj: Objective = OBJECTIVE, bundle: Bundle | None = None,
         executor: str = "serial", workers: int = 1, scheduler: str | None = None, overwrite: bool = False,
         progress: BatchProgress | None = None, condition: Condition = Condition(), tol: float = StopRule.tol,
         patience: int = StopRule.patience, method: str = METHOD, test: str = StopRule.test) -> TuneResult:
    """One search (:func:`tune_all` of one task)."""
    return tune_all([Task(controller, obj, condition)], base, out_dir, popsize=popsize,
                    rule=StopRule(maxiter, tol, patience, test), method=method, training=training, bundle=bundle, executor=executor,
                    workers=workers, scheduler=scheduler, overwrite=overwrite, progress=progress)[0]
