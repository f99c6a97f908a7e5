"""Tuning either controller with differential evolution, identically for both.

Objective of a candidate (the same for CTC and RAFSMSC), over the training set (sampled
plants, each in the ``nominal`` setting and with measurement noise 10 um / 1 mm/s):

    J = mean(rms_e + rms_contour) / 1 mm  +  W_TV * mean(TV(tau) rate) / (1000 N m/s)

with a hard constraint: a candidate whose run saturates, fails or leaves the 5 cm bound in
any training run gets J = 1e3 + (number of such runs). Every generation's candidates are
evaluated together through the batch engine (``scipy.optimize.differential_evolution`` with
``workers`` = the engine and ``updating = "deferred"``). Both controllers get the same
budget: the same population size (an explicit Latin-hypercube initial population of
``popsize`` points) and ``maxiter`` generations. The search is in log10 space for scale
parameters. Reports compare default and tuned gains on held-out plants (another seed),
never the training ones.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control.registry import default_gain_parameters
from rapm_cosim.study.catalog import HELD_OUT_SEED, TRAIN_SEED, plant_distributions
from rapm_cosim.study.engine import run_batch
from rapm_cosim.study.execute import Base, Bundle
from rapm_cosim.study.spec import ControllerSpec, Study, Value

log = logging.getLogger(__name__)

W_TV = 1.0
NOISE = {"controller.noise_pos": 1e-5, "controller.noise_vel": 1e-3, "controller.noise_seed": 1}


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

    def bounds(self) -> tuple[float, float]:
        return (math.log10(self.lo), math.log10(self.hi)) if self.log else (self.lo, self.hi)


KNOBS: dict[str, tuple[Knob, ...]] = {
    "ctc": (Knob("Kp", ("controller.kp_x", "controller.kp_y"), 100.0, 1e5, True),
            Knob("Kd", ("controller.kd_x", "controller.kd_y"), 10.0, 2000.0, True)),
    "rafsmsc": (Knob("R", ("controller.R_x", "controller.R_y"), 0.0, 50.0),
                Knob("A", ("controller.A_x", "controller.A_y"), 5.0, 300.0, True),
                Knob("gamma", ("controller.gamma",), 0.0, 5.0),
                Knob("rho", ("controller.rho",), 0.0, 20.0),
                Knob("delta_r", ("controller.delta_r",), 0.1, 100.0, True),
                Knob("s_scale", ("controller.s_scale",), 1e-3, 0.1, True),
                Knob("k_scale", ("controller.k_scale", "controller.eps_scale"), 0.5, 50.0, True)),
}


@dataclass
class TuneResult:
    controller: str
    params: dict[str, float]
    objective: float
    default_objective: float
    evaluations: int
    history: list[float] = field(default_factory=list)


def training_study(label: str, controller: str, candidates: Sequence[Mapping[str, Value]], plants: int,
                   seed: int, stop_time: float | None) -> Study:
    """Every candidate x (plant, without / with noise)."""
    cands = [ControllerSpec(f"{label}#{i}", controller, dict(c)) for i, c in enumerate(candidates)]
    cases = ({"controller.noise_pos": 0.0}, NOISE)
    return Study(name=f"tune-{label}", controllers=tuple(cands), distributions=plant_distributions(),
                 samples=plants, seed=seed, cases=cases, stop_time=stop_time)


def objective(records: Iterable[Mapping[str, Any]]) -> float:
    """J of one candidate's training runs (see the module docstring)."""
    rs = list(records)
    bad = sum(1 for r in rs if r.get("status") != "ok" or not r.get("bounded") or r.get("saturated"))
    if bad:
        return 1e3 + bad
    err = float(np.mean([r["rms_e"] + r["rms_contour"] for r in rs])) / 1e-3
    tv = float(np.mean([r["tv_rate_tau"] for r in rs])) / 1e3
    return err + W_TV * tv


def candidate_params(controller: str, x: Sequence[float]) -> dict[str, float]:
    law = "ctc" if controller == "ctc" else "rafsmsc"
    out: dict[str, float] = {}
    for knob, u in zip(KNOBS[law], x):
        for n in knob.names:
            out[n] = knob.value(float(u))
    return out


def evaluate(controller: str, candidates: Sequence[Mapping[str, Value]], base: Base, out_dir: Path, *,
             plants: int, seed: int, stop_time: float | None, bundle: Bundle | None = None,
             executor: str = "serial", workers: int = 1, scheduler: str | None = None,
             overwrite: bool = False) -> list[float]:
    """J of each candidate (one batch for all of them)."""
    study = training_study(controller, controller, candidates, plants, seed, stop_time)
    res = run_batch(study, base, out_dir, bundle=bundle, executor=executor, workers=workers,
                    scheduler=scheduler, table_name="table.csv", overwrite=overwrite)
    per: dict[str, list[dict[str, Any]]] = {}
    for r in res.records:
        per.setdefault(r["controller"], []).append(r)
    return [objective(per[c.label]) for c in study.controllers]


def tune(controller: str, base: Base, out_dir: str | Path, *, popsize: int = 12, maxiter: int = 3,
         plants: int = 3, seed: int = TRAIN_SEED, stop_time: float | None = math.pi,
         bundle: Bundle | None = None, executor: str = "serial", workers: int = 1,
         scheduler: str | None = None, overwrite: bool = False) -> TuneResult:
    """Differential evolution of ``controller``'s gains over the training set."""
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    if controller not in ("ctc", "rafsmsc"):
        raise ParameterError("controller", controller, "ctc or rafsmsc")
    if popsize < 5:
        raise ParameterError("popsize", popsize, "an integer >= 5")
    knobs = KNOBS[controller]
    bounds = [k.bounds() for k in knobs]
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    init = qmc.scale(qmc.LatinHypercube(d=len(knobs), seed=seed).random(popsize), lo, hi)
    out = Path(out_dir)
    gen = [0]
    history: list[float] = []
    evals = [0]

    def batch_map(_func: Callable[..., float], xs: Iterable[Any]) -> list[float]:
        xs = [np.asarray(x) for x in xs]
        cands = [candidate_params(controller, x) for x in xs]
        js = evaluate(controller, cands, base, out / controller / f"gen{gen[0]:03d}", plants=plants, seed=seed,
                      stop_time=stop_time, bundle=bundle, executor=executor, workers=workers, scheduler=scheduler,
                      overwrite=overwrite)
        gen[0] += 1
        evals[0] += len(xs)
        history.append(min(js))
        log.info("%s: batch %d (%d candidates), best J %.4g", controller, gen[0], len(xs), min(js))
        return js

    def never(_x: Any) -> float:  # pragma: no cover - evaluation goes through batch_map
        raise RuntimeError("evaluated through the batch map")

    res = differential_evolution(never, bounds, init=init, maxiter=maxiter, seed=seed, polish=False,
                                 updating="deferred", workers=batch_map, tol=0.0)
    best = candidate_params(controller, res.x)
    default = {k: float(v) for k, v in default_gain_parameters(controller).items() if not isinstance(v, bool)}
    dflt = {f"controller.{k}": v for k, v in default.items() if f"controller.{k}" in
            {n for kn in knobs for n in kn.names}}
    d_j = evaluate(controller, [dflt], base, out / controller / "default", plants=plants, seed=seed,
                   stop_time=stop_time, bundle=bundle, executor=executor, workers=workers, scheduler=scheduler,
                   overwrite=overwrite)[0]
    return TuneResult(controller, best, float(res.fun), d_j, evals[0], history)


def held_out_study(specs: Sequence[ControllerSpec], plants: int, stop_time: float | None = None) -> Study:
    """The held-out comparison: other plants (seed :data:`HELD_OUT_SEED`), without and with noise."""
    return Study(name="tune-held-out", controllers=tuple(specs), distributions=plant_distributions(),
                 samples=plants, seed=HELD_OUT_SEED, cases=({"controller.noise_pos": 0.0}, NOISE),
                 stop_time=stop_time)
