"""Tuning the five controllers, identically for all (one search, one budget): the problem.

The objective (:class:`Objective`, the one definition; :data:`OBJECTIVE` is the default, and
``describe()`` is the sentence the ``tune`` report prints) of a candidate, over the training
set (:data:`TRAINING`: sampled plants, each in the ``nominal`` setting without and with
measurement noise 10 um / 1 mm/s) at one condition (:class:`Condition`: sample period h and
rose speed omega):

    J = w_track * mean(rms_e + rms_contour) / 1 mm  +  w_tv * mean(TV(tau) rate) / (1000 N m/s)

with a hard constraint: a candidate whose run saturates, fails or leaves the 5 cm bound in
any training run gets J = 1e3 + (number of such runs). Several ``w_tv`` give a Pareto front
(held-out tracking against TV(tau)), one per condition. The parameters searched, with their
bounds, are :data:`KNOBS`. The training and the held-out sets (:class:`RunSet`) differ in
their plants (other seeds) and in their noise seeds, and share the horizon (one stop time).
The search is :mod:`rapm_cosim.study.tune_search`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control.registry import default_gain_parameters
from rapm_cosim.study.catalog import HELD_OUT_SEED, TRAIN_SEED, plant_distributions
from rapm_cosim.study.spec import ControllerSpec, Study, Value

W_TV = 1.0
NOISE_POS = 1e-5
NOISE_VEL = 1e-3
#: the noise seeds of the training and held-out runs (they differ: no noise sequence is seen twice)
TRAIN_NOISE_SEED = 2
HELD_OUT_NOISE_SEED = 1
#: the horizon of every training and held-out run [s] (half the rose)
STOP_TIME = 3.14159
#: the weights of TV(tau) of ``tune`` by default (a front of three points per controller)
WEIGHTS = (0.1, 1.0, 10.0)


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
HELD_OUT = RunSet("held-out", 30, HELD_OUT_SEED, HELD_OUT_NOISE_SEED)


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


def held_out_study(specs: Sequence[ControllerSpec], held_out: RunSet = HELD_OUT) -> Study:
    """The held-out comparison: other plants and another noise seed than the training set's."""
    return held_out.study(specs, "tune-held-out")


def sets(plants: int, held_out: int, stop_time: float | None = STOP_TIME) -> tuple[RunSet, RunSet]:
    """The training and held-out sets of ``tune``, over one horizon."""
    return replace(TRAINING, plants=plants, stop_time=stop_time), replace(HELD_OUT, plants=held_out,
                                                                          stop_time=stop_time)
