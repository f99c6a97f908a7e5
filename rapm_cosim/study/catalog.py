"""The shipped studies: the Monte Carlo of the paper's claim and the sensitivity sweeps (the fair
comparison runs both), the seeds of the tuning's plants; their tables are made by
:mod:`rapm_cosim.study.tables`.

Plant distribution of the Monte Carlo: every link mass and inertia times U[0.7, 1.3]
(independently), payload U[0, 1] kg, Coulomb friction U[0, 0.1] N m and viscous friction
U[0, 0.05] N m s/rad at each actuated joint; the controllers keep the nominal model.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.model.parameters import LINK_NAMES
from rapm_cosim.study.spec import ControllerSpec, Distribution, Study, Value

MC_CONTROLLERS = ("ctc", "rafsmsc", "rafsmsc-const", "rafsmsc-noadapt", "rafsmsc-nosync")
MC_SEED = 11
#: held-out plants (tuning reports) come from another seed than the training plants
HELD_OUT_SEED = 9001
TRAIN_SEED = 4242


def plant_distributions(payload: bool = True) -> dict[str, Distribution]:
    """The Monte Carlo's plant distribution (see the module docstring)."""
    d: dict[str, Distribution] = {}
    for link in LINK_NAMES:
        for what in ("m", "I"):
            d[f"plant.{what}_{link}"] = Distribution("uniform", 0.7, 1.3, relative=True, name=f"plant.{what}_{link}")
    if payload:
        d["plant.m_payload"] = Distribution("uniform", 0.0, 1.0, name="plant.m_payload")
    for i in (1, 2, 3):
        d[f"plant.fc_{i}"] = Distribution("uniform", 0.0, 0.1, name=f"plant.fc_{i}")
        d[f"plant.fv_{i}"] = Distribution("uniform", 0.0, 0.05, name=f"plant.fv_{i}")
    return d


def controllers(names: Iterable[str | ControllerSpec]) -> tuple[ControllerSpec, ...]:
    return tuple(n if isinstance(n, ControllerSpec) else ControllerSpec(n, n) for n in names)


def montecarlo(runs: int = 30, seed: int = MC_SEED, names: Iterable[str | ControllerSpec] = MC_CONTROLLERS,
               stop_time: float | None = None, fixed: Mapping[str, Value] | None = None) -> Study:
    """``runs`` sampled plants x the controllers."""
    return Study(name="montecarlo", controllers=controllers(names), distributions=plant_distributions(),
                 samples=runs, seed=seed, stop_time=stop_time, fixed=dict(fixed or {}))


#: sweep name -> (parameter or None for cases, values, unit/label)
SWEEPS: dict[str, tuple[str, tuple[Any, ...], str]] = {
    "h": ("run.step", (0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.008, 0.010), "sample time h [s]"),
    "omega": ("trajectory.omega", (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0), "trajectory speed omega [rad/s]"),
    "noise": ("controller.noise_pos", (0.0, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4),
              "position noise std [m] (velocity noise std = 100/s x it)"),
    "payload": ("plant.m_payload", (0.0, 0.5, 1.0, 2.0, 3.0, 4.0), "payload [kg]"),
}


def sweep(kind: str, plants: int = 5, seed: int = MC_SEED, names: Iterable[str | ControllerSpec] = ("ctc", "rafsmsc"),
          values: Sequence[Any] | None = None, stop_time: float | None = None) -> Study:
    """A one-parameter sweep over ``plants`` sampled plants per value."""
    if kind not in SWEEPS:
        raise ParameterError("sweep", kind, f"one of {', '.join(SWEEPS)}")
    param, default, _ = SWEEPS[kind]
    vals = tuple(values if values is not None else default)
    dists = plant_distributions(payload=kind != "payload")
    if kind == "noise":
        cases = tuple({"controller.noise_pos": float(v), "controller.noise_vel": 100.0 * float(v),
                       "controller.noise_seed": 1} for v in vals)
        return Study(name="sweep-noise", controllers=controllers(names), distributions=dists, samples=plants,
                     seed=seed, cases=cases, stop_time=stop_time)
    return Study(name=f"sweep-{kind}", controllers=controllers(names), distributions=dists, samples=plants,
                 seed=seed, grid={param: vals}, stop_time=stop_time)
