"""Study files and their expansion into variations.

A study is read from TOML (``tomllib``; ``tomli`` before Python 3.11) or JSON, or built in
Python. Its keys::

    name = "montecarlo"            # free text
    controllers = ["ctc", "rafsmsc", {label = "ctc-fast", controller = "ctc",
                   params = {"controller.kp_x" = 24000.0}}]
    scenarios = ["nominal"]        # rapm_cosim.sim.scenarios names (what the plant is)
    stop_time = 6.283              # [s]; absent: the base's default (2 pi on the 1 ms grid)
    samples = 30                   # draws of the distributions (default 1)
    seed = 2024                    # of the distributions' generator
    [fixed]                        # parameters set in every run
    "run.step" = 0.001
    [grid]                         # a full factorial grid
    "trajectory.omega" = [0.5, 1.0, 2.0]
    cases = [{"controller.noise_pos" = 1e-5, "controller.noise_vel" = 1e-3}, ...]
                                   # coupled settings, each crossed with the grid
    [distributions]                # drawn per sample, the same draws for every controller
    "plant.m_a1" = {kind = "uniform", lo = 0.7, hi = 1.3, relative = true}
    "plant.fv_1" = {kind = "normal", mean = 0.02, std = 0.005}
    "controller.noise_pos" = {kind = "loguniform", lo = 1e-6, hi = 1e-4}

Parameter names are ``component.parameter`` as ``rapm-cosim run --param`` takes them
(``plant.*``, ``controller.*``, ``trajectory.*``) plus ``run.step`` (the control period and
communication step h [s]). ``relative = true`` multiplies the base's value of the
parameter (the scenario's plant, the nominal gains) by the draw.

The variations are the product controllers x scenarios x cases x grid points x samples, in that
order (the sample index varies fastest); every variation records its parameters. The draws
depend only on ``seed``, ``samples`` and the distributions, so every controller meets the
same plants.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.common.validation import non_negative_int
from rapm_cosim.control.registry import CONTROLLERS, controller_law
from rapm_cosim.sim.scenarios import SCENARIOS

Value = float | int | bool

KINDS = ("uniform", "normal", "loguniform")


@dataclass(frozen=True)
class Distribution:
    """A seeded distribution of one parameter.

    Attributes:
        kind: ``uniform`` (on [lo, hi]), ``normal`` (mean, std) or ``loguniform`` (on [lo, hi], lo > 0).
        lo, hi: the interval (uniform, loguniform).
        mean, std: the normal's moments.
        relative: the draw multiplies the base value instead of replacing it.
    """

    kind: str
    lo: float = 0.0
    hi: float = 0.0
    mean: float = 0.0
    std: float = 0.0
    relative: bool = False
    name: str = "distribution"

    def __post_init__(self) -> None:
        n = self.name
        if self.kind not in KINDS:
            raise ParameterError(f"{n}.kind", self.kind, f"one of {', '.join(KINDS)}")
        for attr in ("lo", "hi", "mean", "std"):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{n}.{attr}", v, "a finite number")
        if self.kind in ("uniform", "loguniform") and self.lo > self.hi:
            raise ParameterError(f"{n}.lo", self.lo, f"lo <= hi = {self.hi}")
        if self.kind == "loguniform" and self.lo <= 0:
            raise ParameterError(f"{n}.lo", self.lo, "lo > 0 for a log-uniform distribution")
        if self.kind == "normal" and self.std < 0:
            raise ParameterError(f"{n}.std", self.std, "std >= 0")

    def draw(self, rng: np.random.Generator) -> float:
        """One draw (always consumes exactly one value of ``rng``)."""
        u = float(rng.random())
        if self.kind == "uniform":
            return self.lo + (self.hi - self.lo) * u
        if self.kind == "loguniform":
            return math.exp(math.log(self.lo) + (math.log(self.hi) - math.log(self.lo)) * u)
        from statistics import NormalDist

        u = min(max(u, 1e-300), 1 - 1e-16)
        return self.mean + self.std * NormalDist().inv_cdf(u) if self.std > 0 else self.mean

    def to_dict(self) -> dict[str, Any]:
        if self.kind == "normal":
            return {"kind": self.kind, "mean": self.mean, "std": self.std, "relative": self.relative}
        return {"kind": self.kind, "lo": self.lo, "hi": self.hi, "relative": self.relative}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the study: a registry name, a label and fixed parameter overrides."""

    label: str
    controller: str
    params: Mapping[str, Value] = field(default_factory=dict)

    def __post_init__(self) -> None:
        controller_law(self.controller)  # raises ParameterError for an unknown name

    @property
    def law(self) -> str:
        return controller_law(self.controller)

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "controller": self.controller, "params": dict(self.params)}


@dataclass(frozen=True)
class Variation:
    """One run of a study: its position, controller, scenario, sample and parameters."""

    index: int
    controller: ControllerSpec
    scenario: str
    sample: int
    params: Mapping[str, Value]
    relative: Mapping[str, float] = field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        """What identifies the run (the resume key is a hash of this and the base)."""
        return {"controller": self.controller.to_dict(), "scenario": self.scenario,
                "params": {k: self.params[k] for k in sorted(self.params)},
                "relative": {k: self.relative[k] for k in sorted(self.relative)}}


#: the most runs a study may have: its variations are made at once and held in memory with
#: their records (a variation of two distributions: 0.6 KiB, 0.8 KiB at the peak, tracemalloc
#: over 100000 of them), and at a second a run 1e6 runs are 12 days on one core
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Study:
    """A table of variations (see the module docstring for the file format)."""

    name: str = "study"
    controllers: tuple[ControllerSpec, ...] = (ControllerSpec("rafsmsc", "rafsmsc"),)
    scenarios: tuple[str, ...] = ("nominal",)
    grid: Mapping[str, tuple[Value, ...]] = field(default_factory=dict)
    cases: tuple[Mapping[str, Value], ...] = ()
    distributions: Mapping[str, Distribution] = field(default_factory=dict)
    fixed: Mapping[str, Value] = field(default_factory=dict)
    samples: int = 1
    seed: int = 0
    stop_time: float | None = None

    def __post_init__(self) -> None:
        if not self.controllers:
            raise ParameterError("controllers", list(self.controllers), "at least one controller")
        labels = [c.label for c in self.controllers]
        if len(set(labels)) != len(labels):
            raise ParameterError("controllers", labels, "distinct labels")
        if not self.scenarios:
            raise ParameterError("scenarios", list(self.scenarios), "at least one scenario")
        for s in self.scenarios:
            if s not in SCENARIOS:
                raise ParameterError("scenarios", s, f"one of {', '.join(SCENARIOS)}")
        for name, values in self.grid.items():
            if len(values) == 0:
                raise ParameterError(f"grid.{name}", list(values), "a non-empty list of values")
        if non_negative_int("samples", self.samples) < 1:
            raise ParameterError("samples", self.samples, "an integer >= 1")
        non_negative_int("seed", self.seed)
        if self.stop_time is not None and not (math.isfinite(self.stop_time) and self.stop_time > 0):
            raise ParameterError("stop_time", self.stop_time, "a finite number > 0")
        for i, case in enumerate(self.cases):
            if not isinstance(case, Mapping) or not case:
                raise ParameterError(f"cases[{i}]", case, "a non-empty table of parameter values")
            for n in case:
                check_name(n, f"cases[{i}]")
        for where, names in (("fixed", self.fixed), ("grid", self.grid), ("distributions", self.distributions)):
            for n in names:
                check_name(n, where)
        self._check_size()

    def _check_size(self) -> None:
        runs = self.run_count()
        if runs > MAX_RUNS:
            field_name, value = ("samples", self.samples) if self.samples > MAX_RUNS else ("runs", runs)
            raise ParameterError(field_name, value, f"at most {MAX_RUNS} runs in all (controllers x scenarios x "
                                 f"cases x grid points x samples = {runs}); split the study")

    def run_count(self) -> int:
        """How many runs :meth:`variations` gives (computed without making them)."""
        return (len(self.controllers) * len(self.scenarios) * max(1, len(self.cases))
                * math.prod(len(v) for v in self.grid.values()) * self.samples)

    # ------------------------------------------------------------------ expansion
    def variations(self) -> list[Variation]:
        """Every run of the study, in order (controllers, scenarios, grid points, samples)."""
        rng = np.random.default_rng(self.seed)
        names = sorted(self.distributions)
        draws = [{n: self.distributions[n].draw(rng) for n in names} for _ in range(self.samples)]
        grid_names = list(self.grid)
        points = list(itertools.product(*(self.grid[n] for n in grid_names))) if grid_names else [()]
        out: list[Variation] = []
        cases: list[Mapping[str, Value]] = list(self.cases) or [{}]
        for ctrl, scenario, case, point in itertools.product(self.controllers, self.scenarios, cases, points):
            for i, draw in enumerate(draws):
                params: dict[str, Value] = dict(self.fixed)
                params.update(ctrl.params)
                params.update(case)
                params.update(zip(grid_names, point))
                relative: dict[str, float] = {}
                for n, v in draw.items():
                    if self.distributions[n].relative:
                        relative[n] = v
                    else:
                        params[n] = v
                out.append(Variation(len(out), ctrl, scenario, i, params, relative))
        return out

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "controllers": [c.to_dict() for c in self.controllers],
                             "scenarios": list(self.scenarios), "samples": self.samples, "seed": self.seed,
                             "fixed": dict(self.fixed), "grid": {k: list(v) for k, v in self.grid.items()},
                             "cases": [dict(c) for c in self.cases],
                             "distributions": {k: v.to_dict() for k, v in self.distributions.items()}}
        if self.stop_time is not None:
            d["stop_time"] = self.stop_time
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


# ---------------------------------------------------------------------- names
#: parameters of the in-process loop and of the shipped FMUs, per component
def known_parameters() -> dict[str, set[str]]:
    """component -> parameter names, the shipped FMUs' names (same for the in-process loop)."""
    from rapm_cosim.fmu.interface import INTERFACES

    out: dict[str, set[str]] = {"run": {"step"}}
    comps = {"plant": ("RapmPlant",), "trajectory": ("RoseTrajectory",),
             "controller": ("CtcController", "RafsmscController")}
    for comp, models in comps.items():
        names: set[str] = set()
        for m in models:
            names |= {v.name for v in INTERFACES[m].variables if v.causality == "parameter"}
        out[comp] = names
    return out


_KNOWN: dict[str, set[str]] | None = None


def check_name(name: str, where: str = "parameter") -> None:
    """Raise ParameterError unless ``name`` is ``component.parameter`` of the shipped system."""
    global _KNOWN
    if _KNOWN is None:
        _KNOWN = known_parameters()
    comp, _, var = name.partition(".")
    if comp not in _KNOWN or var not in _KNOWN[comp]:
        allowed = "component.parameter with component in plant, controller, trajectory, run"
        if comp in _KNOWN:
            allowed = f"a parameter of {comp}: one of {', '.join(sorted(_KNOWN[comp]))}"
        raise ParameterError(f"{where}.{name}", name, allowed)


# ---------------------------------------------------------------------- reading
def _controllers(raw: Any) -> tuple[ControllerSpec, ...]:
    if not isinstance(raw, list):
        raise ParameterError("controllers", raw, "a list of controller names or tables")
    out = []
    for i, item in enumerate(raw):
        if isinstance(item, str):
            if item not in CONTROLLERS:
                raise ParameterError(f"controllers[{i}]", item, f"one of {', '.join(CONTROLLERS)}")
            out.append(ControllerSpec(item, item))
        elif isinstance(item, Mapping):
            unknown = set(item) - {"label", "controller", "params"}
            if unknown:
                raise ParameterError(f"controllers[{i}].{sorted(unknown)[0]}", item, "keys label, controller, params")
            ctrl = item.get("controller")
            if ctrl not in CONTROLLERS:
                raise ParameterError(f"controllers[{i}].controller", ctrl, f"one of {', '.join(CONTROLLERS)}")
            params = dict(item.get("params", {}))
            for n in params:
                check_name(n, f"controllers[{i}].params")
            out.append(ControllerSpec(str(item.get("label", ctrl)), ctrl, params))
        else:
            raise ParameterError(f"controllers[{i}]", item, "a controller name or a table")
    return tuple(out)


def study_from_dict(d: Mapping[str, Any]) -> Study:
    """A :class:`Study` from the parsed content of a study file (errors name the field)."""
    if not isinstance(d, Mapping) or not d:
        raise ParameterError("study", d, "a non-empty table (controllers, grid, distributions, ...)")
    known = {"name", "cases", "controllers", "scenarios", "grid", "distributions", "fixed", "samples", "seed", "stop_time"}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ParameterError(unknown[0], d[unknown[0]], f"a study key: one of {', '.join(sorted(known))}")
    dists = {}
    for n, spec in dict(d.get("distributions", {})).items():
        if not isinstance(spec, Mapping):
            raise ParameterError(f"distributions.{n}", spec, "a table with kind and its parameters")
        bad = set(spec) - {"kind", "lo", "hi", "mean", "std", "relative"}
        if bad:
            raise ParameterError(f"distributions.{n}.{sorted(bad)[0]}", spec, "keys kind, lo, hi, mean, std, relative")
        dists[n] = Distribution(name=f"distributions.{n}", **dict(spec))
    grid = {}
    for n, values in dict(d.get("grid", {})).items():
        if not isinstance(values, Sequence) or isinstance(values, str):
            raise ParameterError(f"grid.{n}", values, "a list of values")
        grid[n] = tuple(values)
    controllers = _controllers(d.get("controllers", ["rafsmsc"]))
    scenarios = d.get("scenarios", ["nominal"])
    if not isinstance(scenarios, list):
        raise ParameterError("scenarios", scenarios, "a list of scenario names")
    stop = d.get("stop_time")
    cases = d.get("cases", [])
    if not isinstance(cases, list):
        raise ParameterError("cases", cases, "a list of tables of parameter values")
    return Study(name=str(d.get("name", "study")), controllers=controllers, scenarios=tuple(scenarios),
                 grid=grid, cases=tuple(dict(c) if isinstance(c, Mapping) else c for c in cases), distributions=dists, fixed=dict(d.get("fixed", {})),
                 samples=d.get("samples", 1), seed=d.get("seed", 0),
                 stop_time=None if stop is None else float(stop))


def load_study(path: str | Path) -> Study:
    """Read a study from a ``.toml`` or ``.json`` file."""
    p = Path(path)
    if not p.is_file():
        raise ParameterError("study", str(p), "an existing .toml or .json file")
    text = p.read_text(encoding="utf-8")
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError("study", str(p), f"valid JSON ({exc})") from None
    elif p.suffix.lower() == ".toml":
        if sys.version_info >= (3, 11):
            import tomllib
        else:  # pragma: no cover
            import tomli as tomllib
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError("study", str(p), f"valid TOML ({exc})") from None
    else:
        raise ParameterError("study", str(p), "a .toml or .json file")
    if isinstance(data, Mapping) and "study" in data and isinstance(data["study"], Mapping):
        merged = dict(data["study"])
        merged.update({k: v for k, v in data.items() if k != "study"})
        data = merged
    return study_from_dict(data)
