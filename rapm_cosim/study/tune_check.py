"""Is the tuner's answer the best there is? Two checks of :mod:`rapm_cosim.study.tune`.

- **A grid reference** for every controller with at most :data:`GRID_MAX_KNOBS` tuned
  parameters (the CTC family: ``ctc``, ``ctc-integral``): a dense grid over the search's own
  bounds (each knob's search coordinate, log10 where the search is), every point run on the
  training set. Both the grid and the tuned sets (one per weight of TV(tau)) are read as
  (mean RMS tracking, mean TV(tau)) over their training runs, the grid's front and the tuned
  front compared at the E6 TV(tau) levels both cover (:mod:`rapm_cosim.study.tune_answer`'s
  log-log reading): the tuned front must lie within :data:`AGREE` of the grid's best RMS at
  each level, else that level is *not converged*.
- **Restarts** for the others: each search is run again with :data:`RESTARTS` - 1 other
  seeds (its initial population and its draws); the best J of the restarts must agree within
  :data:`AGREE` (max / min - 1), else the search *disagrees* with itself. Each seed's answer
  is the tuner's: pooled over the weights' searches of that seed
  (:func:`rapm_cosim.study.tune_search.pooled_answers`), never over other seeds.

Every evaluation goes through one store (the tuner's own, :class:`rapm_cosim.study.tune_search._Runner`):
a candidate already run is not run again. :func:`cost` counts the runs a check needs.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.study import tune_answer as ta
from rapm_cosim.study.spec import ControllerSpec
from rapm_cosim.study.tables import outcome
from rapm_cosim.study.tune import KNOBS, TRAINING, Condition, Objective, RunSet, candidate_params
from rapm_cosim.study.tune_search import METHOD, POPSIZE, BatchProgress, StopRule, Task, _key, _Runner, tune_all

log = logging.getLogger(__name__)

#: controllers with at most this many knobs get the grid reference; the others restarts
GRID_MAX_KNOBS = 3
#: grid points per knob, by the number of knobs (2 knobs: 9 x 9 = 81 points; 3: 6^3 = 216)
GRID_POINTS = {1: 33, 2: 9, 3: 6}
#: searches run per task for the restart check (the tuner's seed and RESTARTS - 1 others)
RESTARTS = 3
#: the agreement asked of both checks (5 %)
AGREE = 0.05
#: the seeds of the restarts after the first: training seed + k * SEED_STEP
SEED_STEP = 7919


def grid_axes(controller: str, per_knob: int | None = None) -> list[np.ndarray]:
    """The grid's coordinates per knob of ``controller`` (its search bounds, ends included)."""
    knobs = KNOBS[controller]
    n = per_knob or GRID_POINTS[len(knobs)]
    return [np.linspace(*k.bounds(), n) for k in knobs]


def grid_candidates(controller: str, per_knob: int | None = None) -> list[dict[str, float]]:
    """Every grid point's gains."""
    return [candidate_params(controller, list(x)) for x in itertools.product(*grid_axes(controller, per_knob))]


def training_point(records: Sequence[Mapping[str, Any]], label: str = "") -> dict[str, Any]:
    """A candidate's training runs as a point of :mod:`rapm_cosim.study.tune_answer`: mean RMS
    tracking and mean TV(tau) over its runs (the objective's means), its counts of failed,
    unbounded and saturating runs."""
    oc = [outcome(r) for r in records]
    ok = [r for r, o in zip(records, oc) if o == "ok"]
    def mean(m: str) -> float:
        return float(np.mean([float(r[m]) for r in ok])) if ok else math.nan

    return {"label": label, "n": len(records), "failed": oc.count("failed"), "unbounded": oc.count("unbounded"),
            "saturated": oc.count("saturated"), "rms_e": mean("rms_e"), "tv_tau": mean("tv_tau")}


@dataclass
class GridCheck:
    """The tuned front of one controller at one condition against the grid's."""

    controller: str
    condition: Condition
    grid: list[dict[str, Any]]
    tuned: list[dict[str, Any]]
    #: per TV(tau) level both fronts cover: (level, tuned RMS, grid RMS, within AGREE)
    levels: list[tuple[float, float, float, bool]] = field(default_factory=list)

    @property
    def status(self) -> str:
        """``converged`` (within :data:`AGREE` at every level), ``not converged at L1, L2 N m``,
        or ``no common TV(tau) level``."""
        if not self.levels:
            return "no common TV(tau) level"
        bad = [f"{lv:g}" for lv, _t, _g, ok in self.levels if not ok]
        return "converged" if not bad else f"not converged at {', '.join(bad)} N m"


def compare_fronts(tuned: Sequence[Mapping[str, Any]], grid: Sequence[Mapping[str, Any]]
                   ) -> list[tuple[float, float, float, bool]]:
    """(level, tuned RMS, grid RMS, tuned <= (1 + AGREE) grid) at each E6 level inside both
    fronts' TV(tau) ranges."""
    tf, gf = ta.front(tuned), ta.front(grid)
    if not tf or not gf:
        return []
    lo = max(tf[0]["tv_tau"], gf[0]["tv_tau"])
    hi = min(tf[-1]["tv_tau"], gf[-1]["tv_tau"])
    out = []
    for level in ta.LEVELS:
        if lo <= level <= hi:
            t, g = ta.at_tv(tf, level), ta.at_tv(gf, level)
            if t is not None and g is not None:
                out.append((level, t, g, t <= (1 + AGREE) * g))
    if not out and tf and gf:  # both fronts inside one E6 interval: compare at the shared TV range's ends
        for level in sorted({lo, hi}):
            t, g = ta.at_tv(tf, level), ta.at_tv(gf, level)
            if t is not None and g is not None:
                out.append((level, t, g, t <= (1 + AGREE) * g))
    return out


@dataclass(frozen=True)
class RestartCheck:
    """One task's searches from different seeds."""

    controller: str
    condition: Condition
    w_tv: float
    seeds: tuple[int, ...]
    objectives: tuple[float, ...]
    #: how each seed's search ended (its status: "converged" by the stop rule, "budget" or
    #: "infeasible"), in seed order
    stops: tuple[str, ...] = ()

    @property
    def best(self) -> float:
        """The lowest finite J of the seeds (nan when none is finite and positive)."""
        js = [j for j in self.objectives if math.isfinite(j)]
        return min(js) if js and min(js) > 0 else math.nan

    @property
    def spread(self) -> float:
        """max / min - 1 of the seeds' finite J (inf when there is no best)."""
        js = [j for j in self.objectives if math.isfinite(j)]
        return max(js) / self.best - 1.0 if math.isfinite(self.best) else math.inf

    @property
    def own_excess(self) -> float:
        """How far the first seed's J (the tuner's own search: the answer the tuning ships) lies
        above the best seed's, as a fraction (0 when the tuner's own is the best; inf when
        either is not finite)."""
        own = self.objectives[0] / self.best - 1.0
        return own if math.isfinite(own) else math.inf

    @property
    def agrees(self) -> bool:
        return self.spread <= AGREE

    @property
    def status(self) -> str:
        return "agree" if self.agrees else f"disagree ({self.spread:.1%} apart)"


@dataclass
class TuneCheck:
    grids: list[GridCheck]
    restarts: list[RestartCheck]
    #: the training runs the checks rest on
    runs: int
    #: of those, the runs read from the folders given to reuse (not run by this check)
    reused: int = 0

    def markdown(self) -> list[str]:
        """The check's tables: the grid reference (when some controller has one) and the
        restarts (when some search was restarted)."""
        lines: list[str] = []
        if self.grids:
            lines += [f"Grid reference (controllers with at most {GRID_MAX_KNOBS} tuned parameters; a dense grid "
                      "over the search bounds, every point on the training set; mean RMS tracking against mean "
                      f"TV(tau) over the training runs; the tuned front within {AGREE:.0%} of the grid's at each "
                      "TV(tau) level):", "", "| controller | condition | grid points | TV(tau) [N m] | tuned RMS [mm] | "
                      "grid RMS [mm] | within 5 % |", "|---|---|---|---|---|---|---|"]
        for g in self.grids:
            if not g.levels:
                lines.append(f"| {g.controller} | {g.condition.describe()} | {len(g.grid)} | - | - | - | "
                             f"{g.status} |")
            for lv, t, gr, ok in g.levels:
                lines.append(f"| {g.controller} | {g.condition.describe()} | {len(g.grid)} | {lv:.3g} | "
                             f"{t * 1e3:.4g} | {gr * 1e3:.4g} | {'yes' if ok else 'not converged'} |")
        if self.restarts:
            seeds, n = max(len(r.seeds) for r in self.restarts), len(self.restarts)
            lines += [""] if lines else []
            lines += [f"Restarts (the others: {seeds} seeds per search, each seed's answer pooled over its own "
                      f"searches of the weights as the tuner's; best J within {AGREE:.0%}; the first seed is the "
                      "tuner's own, whose answer the tuning ships):", "",
                      "| controller | condition | w_tv | seeds | best J | stopped by | the tuner's J above the best "
                      "| verdict |", "|---|---|---|---|---|---|---|---|"]
            lines += [f"| {r.controller} | {r.condition.describe()} | {r.w_tv:g} | "
                      f"{', '.join(str(s) for s in r.seeds)} | {', '.join(f'{j:.4g}' for j in r.objectives)} | "
                      f"{', '.join(r.stops) or '-'} | {_percent(r.own_excess)} | {r.status} |" for r in self.restarts]
            lines += ["", f"The seeds agree within {AGREE:.0%} in {sum(r.agrees for r in self.restarts)} of {n} "
                          f"searches; the tuner's own answer is within {AGREE:.0%} of the best seed's J in "
                          f"{sum(r.own_excess <= AGREE for r in self.restarts)} of {n}."]
        read = f", {self.reused} of them read from earlier folders, not run again" if self.reused else ""
        lines += ["", f"Training runs of the check: {self.runs}{read}."]
        return lines


def _percent(x: float) -> str:
    return "-" if not math.isfinite(x) else "0 (the best)" if x == 0 else f"{x:.1%}"


def cost(controllers: Sequence[str], conditions: Sequence[Condition], weights: Sequence[float], *, popsize: int,
         maxiter: int, training: RunSet = TRAINING, restarts: int = RESTARTS) -> dict[str, int]:
    """The most training runs the check needs (each search at its full budget; the store
    makes the real count lower): grid points and restarted searches, times the runs per
    candidate (the training set's plants x 2 noise levels)."""
    per = training.plants * 2
    grid = sum(len(grid_candidates(c)) for c in controllers if len(KNOBS[c]) <= GRID_MAX_KNOBS) * len(conditions)
    searches = sum(1 for c in controllers if len(KNOBS[c]) > GRID_MAX_KNOBS) * len(conditions) * len(weights)
    extra = searches * (restarts - 1) * popsize * (maxiter + 1)
    return {"grid_runs": grid * per, "restart_runs": extra * per, "runs": (grid + extra) * per}


def check_reuse(folders: Sequence[str | Path]) -> list[Path]:
    """``folders`` as paths, each an existing folder (ParameterError naming the first that is not)."""
    out = [Path(f) for f in folders]
    for f in out:
        if not f.is_dir():
            raise ParameterError("reuse", str(f), "a folder of an earlier tune or tune-check (not found)")
    return out


def reuse_runs(runner: _Runner, folders: Sequence[str | Path]) -> int:
    """Put in ``runner``'s store the training runs that ``folders`` (a ``tune``'s or a
    check's out folder, searched for ``runs.jsonl`` resume logs) hold for a candidate: its
    controller, gains and condition read from each run, its runs on ``runner``'s training set
    recomputed, and the candidate taken only when each of those runs' resume keys (the run,
    the stop time and the base's fingerprint, :func:`rapm_cosim.study.engine.run_key`) is in
    a log. So a run of another training set, horizon or base, or of other code, is never
    taken. Returns the number of candidates taken."""
    from rapm_cosim.study.engine import run_key
    from rapm_cosim.study.run_log import _read_log

    logs: dict[str, dict[str, Any]] = {}
    for folder in check_reuse(folders):
        for path in sorted(folder.rglob("runs.jsonl")):
            logs.update(_read_log(path))
    # a candidate by its key, with every label its runs carry (one per batch that ran it)
    candidates: dict[tuple[Any, ...], tuple[str, Condition, dict[str, float], set[str]]] = {}
    for rec in logs.values():
        label = str(rec.get("controller"))
        name = label.split("@", 1)[0]
        params = rec.get("params") or {}
        try:
            gains = {n: float(params[n]) for k in KNOBS[name] for n in k.names}
            cond = Condition(float(params["run.step"]), float(params["trajectory.omega"]))
        except (KeyError, TypeError, ValueError, ParameterError):
            continue  # not a tuning's training run
        candidates.setdefault(_key(name, cond, gains), (name, cond, gains, set()))[3].add(label)
    taken = 0
    for key, (name, cond, gains, labels) in candidates.items():
        if key in runner.records:
            continue
        for label in sorted(labels):
            study = runner.training.study([ControllerSpec(label, name, {**gains, **cond.params()})])
            keys = [run_key(runner.base, study, v) for v in study.variations()]
            if all(k in logs for k in keys):
                runner.records[key] = [logs[k] for k in keys]
                taken += 1
                break
    return taken


def check_tuning(controllers: Sequence[str], conditions: Sequence[Condition], weights: Sequence[float], base: Any,
                 out_dir: str | Path, *, popsize: int = POPSIZE, rule: StopRule | None = None, method: str = METHOD,
                 training: RunSet = TRAINING,
                 grid_points: int | None = None, restarts: int = RESTARTS, bundle: Any = None,
                 executor: str = "serial", workers: int = 1, scheduler: str | None = None, overwrite: bool = False,
                 progress: BatchProgress | None = None, reuse: Sequence[str | Path] = ()) -> TuneCheck:
    """Both checks for ``controllers`` at ``conditions`` and ``weights`` (the tuner's searches
    are run again through one store: the first seed's are the tuner's own). ``reuse``:
    folders whose training runs are read instead of run again (:func:`reuse_runs`)."""
    rule = StopRule() if rule is None else rule
    runner = _Runner(base, Path(out_dir), training, bundle, executor, workers, scheduler, overwrite, progress)
    read: set[tuple[Any, ...]] = set()
    if reuse:
        taken = reuse_runs(runner, reuse)
        read = set(runner.records)
        log.info("tune check: %d candidates' training runs (%d runs) read from %s", taken,
                 sum(len(v) for v in runner.records.values()), ", ".join(map(str, reuse)))
    tasks = [Task(c, Objective(w_tv=w), cond, training.seed + k * SEED_STEP) for cond in conditions
             for c in controllers for w in weights
             for k in range(1 if len(KNOBS[c]) <= GRID_MAX_KNOBS else restarts)]
    results = tune_all(tasks, base, out_dir, popsize=popsize, rule=rule, method=method, training=training,
                       runner=runner)
    grids: list[GridCheck] = []
    for cond in conditions:
        for c in controllers:
            if len(KNOBS[c]) > GRID_MAX_KNOBS:
                continue
            cands = grid_candidates(c, grid_points)
            runner.run(f"grid-{c}-{cond.tag}", f"grid {c} @ {cond.describe()}: {len(cands)} points",
                       [(c, cond, p) for p in cands])
            grid = [training_point(runner.records[_key(c, cond, p)], f"grid#{i}") for i, p in enumerate(cands)]
            tuned = [training_point(runner.records[_key(c, cond, r.params)], f"w_tv {r.weights.w_tv:g}")
                     for r in results if r.controller == c and r.condition == cond]
            grids.append(GridCheck(c, cond, grid, tuned, compare_fronts(tuned, grid)))
    restarts_out: list[RestartCheck] = []
    for cond in conditions:
        for c in controllers:
            if len(KNOBS[c]) <= GRID_MAX_KNOBS:
                continue
            for w in weights:
                mine = [(t, r) for t, r in zip(tasks, results)
                        if t.controller == c and t.condition == cond and t.obj.w_tv == w]
                restarts_out.append(RestartCheck(c, cond, w, tuple(int(t.seed or 0) for t, _ in mine),
                                                 tuple(r.objective for _, r in mine),
                                                 tuple(r.status for _, r in mine)))
    # the runs of the candidates the checks asked for (a reused folder may hold others)
    runs = sum(len(runner.records[k]) for k in runner.used)
    reused = sum(len(runner.records[k]) for k in runner.used & read)
    return TuneCheck(grids, restarts_out, runs, reused)
