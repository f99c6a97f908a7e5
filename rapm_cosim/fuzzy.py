"""Fuzzy inference of the switching terms eps theta(s) and K s (paper section IV, Tables 2 and 3).

The paper tunes the two gains of control law (24) with a Mamdani fuzzy system
whose inputs are the sliding variable s and its derivative sdot and whose
outputs are eps and K (section IV). Its text reads: "If S is negative big and
its derivative is negative, then the control input eps and K need to be
negative big to move the representative point of the system closer the sliding
line." As in model-notes.md section 3, the two outputs are therefore read as
SIGNED control contributions: the fuzzy system produces the terms
``eps * theta(s)`` and ``K * s`` themselves, and their sum is a fuzzy PD on s.

The system (all on a normalised universe [-1, 1], discretised with
``UNIVERSE_POINTS`` nodes):

- s: 5 terms NB NS Z PS PB; sdot: 3 terms N Z P; eps and K: 7 terms
  NB NM NS Z PS PM PB. Evenly spaced triangles (see :func:`membership_params`).
- Rules: Table 2 (eps) and Table 3 (K), 15 rules with two consequents each
  (rows sdot in N Z P, columns s in NB NS Z PS PB)::

      eps:  N: NB NS Z  PS PB     K:  N: NB NM NS Z  PS
            Z: NS Z  PS PB PB         Z: NB NM NS Z  PM
            P: NS Z  PS PB PB         P: NM NS Z  PS PB

- AND = min, implication = min, aggregation = max, centroid defuzzification.

Three evaluators of the same system:

- :class:`ExactFuzzySystem`: scikit-fuzzy's ``ControlSystemSimulation``, the
  reference. About 7 ms per call with scikit-fuzzy 0.5.0: far too slow for a
  1 kHz loop that needs two evaluations per step.
- :func:`vectorised_inference`: the same Mamdani steps written with
  scikit-fuzzy's membership functions (``trimf``, ``interp_membership``) over
  whole arrays, with the centroid of ``skfuzzy.defuzzify.centroid`` on the same
  upsampled universe that ``ControlSystemSimulation`` uses. It equals
  ``compute()`` to about 1e-16 (tested to 1e-9) and builds a 129 x 129 surface
  in about 1 s instead of about 2.5 minutes.
- :class:`FuzzySurface`: the control surface precomputed on a grid whose nodes
  include every input membership peak, interpolated bilinearly in plain scalar
  Python (under 1 us per call). The 129 x 129 table ships with the package
  (``rapm_cosim/data/fuzzy_surface_129.npz``) with a fingerprint of the fuzzy
  system it was built from; loading checks the fingerprint, so a table left
  stale by a change of rules or membership functions is refused. Regenerate
  it with ``python -m rapm_cosim.fuzzy --regenerate``.

Why ship the table although the vectorised builder is fast: loading it takes a
few ms and imports neither scikit-fuzzy nor networkx (0.3-0.6 s of imports),
which matters for every FMU instantiation; building costs about 1 s plus those
imports.

:class:`FuzzyGains` turns the normalised surface into the two signed terms in
physical units with the scale factors of :class:`FuzzyScaling`.

Only numpy, scipy, scikit-fuzzy and the standard library are imported (this
module runs inside FMUs); scikit-fuzzy is imported lazily, only by the builders.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .errors import InputError, ParameterError

# ---------------------------------------------------------------- definitions

#: Terms of the input s (columns of Tables 2 and 3).
S_TERMS: tuple[str, ...] = ("NB", "NS", "Z", "PS", "PB")
#: Terms of the input sdot (rows of Tables 2 and 3).
SDOT_TERMS: tuple[str, ...] = ("N", "Z", "P")
#: Terms of the outputs eps and K.
OUTPUT_TERMS: tuple[str, ...] = ("NB", "NM", "NS", "Z", "PS", "PM", "PB")

#: Table 2 of the paper, rules for eps: EPS_RULES[i][j] for sdot = SDOT_TERMS[i], s = S_TERMS[j].
EPS_RULES: tuple[tuple[str, ...], ...] = (
    ("NB", "NS", "Z", "PS", "PB"),  # sdot N
    ("NS", "Z", "PS", "PB", "PB"),  # sdot Z
    ("NS", "Z", "PS", "PB", "PB"),  # sdot P
)
#: Table 3 of the paper, rules for K: K_RULES[i][j] for sdot = SDOT_TERMS[i], s = S_TERMS[j].
K_RULES: tuple[tuple[str, ...], ...] = (
    ("NB", "NM", "NS", "Z", "PS"),  # sdot N
    ("NB", "NM", "NS", "Z", "PM"),  # sdot Z
    ("NM", "NS", "Z", "PS", "PB"),  # sdot P
)

#: Nodes of the discretised universe [-1, 1] of every variable. 241 = 12 * 20 + 1: the step
#: 1/120 puts every peak and foot of the 3-, 5- and 7-term partitions, and the midpoints
#: between output peaks, on nodes, so the discretised triangles are exact. Against a
#: 4801-node universe the result differs by < 1e-4; the cost per compute() is the same.
UNIVERSE_POINTS = 241
#: Grid size of the shipped control surface (nodes per axis, including every input peak).
DEFAULT_GRID_SIZE = 129

#: Largest |output| of the normalised system: the centroid of an extreme output term
#: (a triangle cut in half by the universe end) fired alone, 1 - (1/3)/3 = 8/9. Measured
#: max |eps_n| and |k_n| of the 129 x 129 table: 0.8888888888888891, at the corners
#: (s, sdot) = +-(1, 1). The centroid never reaches +-1: scale the outputs with that in mind.
OUTPUT_LIMIT = 8.0 / 9.0

_INFERENCE = {"and": "min", "implication": "min", "aggregation": "max",
              "defuzzification": "centroid"}
_FORMAT_VERSION = 1
_SHIPPED_NAME = "fuzzy_surface_{n}.npz"


def membership_params(n_terms: int) -> tuple[tuple[float, float, float], ...]:
    """Triangles (a, b, c) of ``n_terms`` evenly spaced terms on [-1, 1], in term order.

    Peaks b_k = -1 + k w with w = 2 / (n_terms - 1); feet a = b - w, c = b + w. The
    extreme terms are triangles whose peak sits on the universe end (as
    ``FuzzyVariable.automf`` builds them), so half of them lies outside [-1, 1].
    Within the universe this is the same function as a shoulder with its corner at
    the end; for the inputs, which are clipped to [-1, 1], the choice is therefore
    immaterial. For the outputs it is what makes the system symmetric: a full
    shoulder would need a flat part inside the universe and would move the extreme
    term's centroid away from the evenly spaced pattern. The price is that the
    centroid of an extreme term is 8/9, not 1 (:data:`OUTPUT_LIMIT`).

    Values are correctly rounded rationals (2k - (n - 1)) / (n - 1), so they coincide
    with the universe nodes exactly and the partition is exactly odd-symmetric.
    """
    m = n_terms - 1
    return tuple(((2 * k - 2 - m) / m, (2 * k - m) / m, (2 * k + 2 - m) / m)
                 for k in range(n_terms))


def term_centroids() -> dict[str, float]:
    """Centroid of each output term alone at full activation (its value at a membership peak).

    Z: 0, NS/PS: -+1/3, NM/PM: -+2/3, NB/PB: -+8/9 (the extreme half triangles).
    """
    out = {}
    for name, (a, b, c) in zip(OUTPUT_TERMS, membership_params(len(OUTPUT_TERMS))):
        lo, hi = max(a, -1.0), min(c, 1.0)
        if lo == b:  # half triangle b..c
            out[name] = b + (hi - b) / 3.0
        elif hi == b:  # half triangle a..b
            out[name] = b - (b - lo) / 3.0
        else:
            out[name] = b
    return out


def universe() -> np.ndarray:
    """The discretised universe [-1, 1] (``UNIVERSE_POINTS`` nodes, exactly odd-symmetric)."""
    m = UNIVERSE_POINTS - 1
    return np.array([(2 * i - m) / m for i in range(UNIVERSE_POINTS)])


def grid_axis(grid_size: int) -> np.ndarray:
    """Nodes of the control-surface grid on [-1, 1] for both inputs (validated size)."""
    n = _grid_size(grid_size)
    m = n - 1
    return np.array([(2 * i - m) / m for i in range(n)])


def _grid_size(grid_size: object) -> int:
    if (not isinstance(grid_size, (int, np.integer)) or isinstance(grid_size, bool)
            or grid_size < 5 or (int(grid_size) - 1) % 4 != 0):
        raise ParameterError(
            "grid_size", grid_size,
            "an integer n >= 5 with (n - 1) divisible by 4, so that the grid contains "
            "every membership peak of s (step 0.5) and sdot (step 1)")
    return int(grid_size)


def _check_rules(name: str, rules: Sequence[Sequence[str]]) -> tuple[tuple[str, ...], ...]:
    rows = tuple(tuple(r) for r in rules)
    if len(rows) != len(SDOT_TERMS) or any(len(r) != len(S_TERMS) for r in rows):
        raise ParameterError(name, rules, f"{len(SDOT_TERMS)} rows of {len(S_TERMS)} terms")
    for r in rows:
        for t in r:
            if t not in OUTPUT_TERMS:
                raise ParameterError(name, t, f"one of {' '.join(OUTPUT_TERMS)}")
    return rows


def surface_fingerprint(grid_size: int = DEFAULT_GRID_SIZE, *,
                        eps_rules: Sequence[Sequence[str]] = EPS_RULES,
                        k_rules: Sequence[Sequence[str]] = K_RULES) -> str:
    """SHA-256 of everything a control-surface table depends on.

    Hashes the rule tables, the term names and membership triangles of the four
    variables, the universe discretisation, the inference operators and the grid
    size (a canonical JSON text). The scikit-fuzzy version is not included: it is
    pinned by the project and the inference it implements is fixed here.
    """
    n = _grid_size(grid_size)
    desc = {
        "format": _FORMAT_VERSION,
        "variables": {
            name: {"terms": list(terms), "trimf": [list(p) for p in membership_params(len(terms))]}
            for name, terms in (("s", S_TERMS), ("sdot", SDOT_TERMS),
                                ("eps", OUTPUT_TERMS), ("K", OUTPUT_TERMS))
        },
        "universe": {"low": -1.0, "high": 1.0, "points": UNIVERSE_POINTS},
        "rules": {"rows": "sdot", "columns": "s",
                  "eps": [list(r) for r in _check_rules("eps_rules", eps_rules)],
                  "K": [list(r) for r in _check_rules("k_rules", k_rules)]},
        "inference": _INFERENCE,
        "grid": {"low": -1.0, "high": 1.0, "points": n},
    }
    text = json.dumps(desc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ---------------------------------------------------------------- exact system

def build_control_system(eps_rules: Sequence[Sequence[str]] = EPS_RULES,
                         k_rules: Sequence[Sequence[str]] = K_RULES) -> Any:
    """The Mamdani system of section IV as a new ``skfuzzy.control.ControlSystem``.

    Antecedents ``s`` and ``sdot``, consequents ``eps`` and ``K`` (centroid), 15
    rules ``IF sdot is <row> AND s is <column> THEN eps is <Table 2>, K is <Table 3>``
    (AND = min; scikit-fuzzy implies with min and aggregates with max). Every call
    builds new variable objects: scikit-fuzzy keeps simulation state on them.
    """
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    eps_rows = _check_rules("eps_rules", eps_rules)
    k_rows = _check_rules("k_rules", k_rules)
    u = universe()

    def variable(cls: Any, label: str, terms: Sequence[str], **kw: Any) -> Any:
        var = cls(u, label, **kw)
        for name, abc in zip(terms, membership_params(len(terms))):
            var[name] = fuzz.trimf(u, list(abc))
        return var

    s = variable(ctrl.Antecedent, "s", S_TERMS)
    sdot = variable(ctrl.Antecedent, "sdot", SDOT_TERMS)
    eps = variable(ctrl.Consequent, "eps", OUTPUT_TERMS, defuzzify_method="centroid")
    k = variable(ctrl.Consequent, "K", OUTPUT_TERMS, defuzzify_method="centroid")
    rules = [
        ctrl.Rule(sdot[row] & s[col], (eps[eps_rows[i][j]], k[k_rows[i][j]]),
                  label=f"sdot {row} & s {col}")
        for i, row in enumerate(SDOT_TERMS) for j, col in enumerate(S_TERMS)
    ]
    return ctrl.ControlSystem(rules)


def _clip_unit(x: float, name: str) -> float:
    if -1.0 <= x <= 1.0:
        return x
    if x > 1.0:
        return 1.0
    if x < -1.0:
        return -1.0
    raise InputError(f"{name} = {x!r} is not a number")


class ExactFuzzySystem:
    """The exact inference of section IV: scikit-fuzzy's ``ControlSystemSimulation``.

    Each object owns its own ``ControlSystem`` and one simulation on it (two
    simulations built on one ControlSystem share state and can return each
    other's results, model-notes section 3). About 7 ms per evaluation with
    scikit-fuzzy 0.5.0: the reference for tests and table generation, not for the
    control loop.
    """

    def __init__(self, eps_rules: Sequence[Sequence[str]] = EPS_RULES,
                 k_rules: Sequence[Sequence[str]] = K_RULES) -> None:
        from skfuzzy import control as ctrl

        self.system = build_control_system(eps_rules, k_rules)
        self._sim = ctrl.ControlSystemSimulation(self.system)

    def exact_inference(self, s_n: float, sdot_n: float) -> tuple[float, float]:
        """(eps_n, k_n) for normalised inputs, each clipped to [-1, 1] first."""
        sim = self._sim
        sim.input["s"] = _clip_unit(float(s_n), "s_n")
        sim.input["sdot"] = _clip_unit(float(sdot_n), "sdot_n")
        sim.compute()
        return float(sim.output["eps"]), float(sim.output["K"])


# ---------------------------------------------------------------- vectorised

def vectorised_inference(s_n: Any, sdot_n: Any, *,
                         eps_rules: Sequence[Sequence[str]] = EPS_RULES,
                         k_rules: Sequence[Sequence[str]] = K_RULES,
                         chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """(eps_n, k_n) arrays for arrays of normalised inputs (broadcast, clipped to [-1, 1]).

    The steps of ``ControlSystemSimulation.compute()`` done on whole arrays:
    fuzzify with ``skfuzzy.interp_membership`` on the ``trimf`` terms; fire each
    rule with min; accumulate each output term's cut with max; upsample the output
    universe with the points where each fired term crosses its cut (what
    ``_interp_universe_fast`` adds); aggregate ``max_t min(cut_t, mf_t)`` there;
    defuzzify with the trapezoid centroid formula of ``skfuzzy.defuzzify.centroid``.
    Terms no rule names (NM and PM for eps) are left out, as compute() does. Equal
    to compute() to about 1e-16.
    """
    import skfuzzy as fuzz

    eps_rows = _check_rules("eps_rules", eps_rules)
    k_rows = _check_rules("k_rules", k_rules)
    s_arr, d_arr = np.broadcast_arrays(np.asarray(s_n, dtype=float),
                                       np.asarray(sdot_n, dtype=float))
    shape = s_arr.shape
    if np.isnan(s_arr).any() or np.isnan(d_arr).any():
        raise InputError("vectorised_inference: inputs contain NaN")
    s_flat = np.clip(s_arr.ravel(), -1.0, 1.0)
    d_flat = np.clip(d_arr.ravel(), -1.0, 1.0)

    u = universe()
    s_mfs = [fuzz.trimf(u, list(p)) for p in membership_params(len(S_TERMS))]
    d_mfs = [fuzz.trimf(u, list(p)) for p in membership_params(len(SDOT_TERMS))]
    o_params = membership_params(len(OUTPUT_TERMS))
    o_mfs = [fuzz.trimf(u, list(p)) for p in o_params]

    eps_out = np.empty(s_flat.size)
    k_out = np.empty(s_flat.size)
    for lo in range(0, s_flat.size, chunk):
        sl = slice(lo, lo + chunk)
        mu_s = [fuzz.interp_membership(u, mf, s_flat[sl]) for mf in s_mfs]
        mu_d = [fuzz.interp_membership(u, mf, d_flat[sl]) for mf in d_mfs]
        for rows, out in ((eps_rows, eps_out), (k_rows, k_out)):
            cuts: dict[int, np.ndarray] = {}
            for i in range(len(SDOT_TERMS)):
                for j in range(len(S_TERMS)):
                    t = OUTPUT_TERMS.index(rows[i][j])
                    firing = np.fmin(mu_d[i], mu_s[j])
                    cuts[t] = firing if t not in cuts else np.fmax(firing, cuts[t])
            out[sl] = _centroid_of_cuts(u, o_params, o_mfs, cuts)
    return eps_out.reshape(shape), k_out.reshape(shape)


def _centroid_of_cuts(u: np.ndarray, params: Sequence[tuple[float, float, float]],
                      mfs: Sequence[np.ndarray], cuts: dict[int, np.ndarray]) -> np.ndarray:
    import skfuzzy as fuzz

    npts = next(iter(cuts.values())).size
    pieces = [np.broadcast_to(u, (npts, u.size))]
    for t, cut in cuts.items():
        a, b, c = params[t]
        y = cut[:, None]
        # Where term t crosses its cut: rising and falling edge (outside [-1, 1] for the
        # outer edge of an extreme term; clipped onto the universe end, a node already).
        pieces.append(np.clip(a + y * (b - a), -1.0, 1.0))
        pieces.append(np.clip(c - y * (c - b), -1.0, 1.0))
    x = np.sort(np.concatenate(pieces, axis=1), axis=1)
    mf = np.zeros_like(x)
    for t, cut in cuts.items():
        np.maximum(mf, np.minimum(cut[:, None], fuzz.interp_membership(u, mfs[t], x)), out=mf)
    x1, x2, y1, y2 = x[:, :-1], x[:, 1:], mf[:, :-1], mf[:, 1:]
    h = x2 - x1  # duplicate points give h = 0: no area, as skfuzzy skips them
    area = (0.5 * h * (y1 + y2)).sum(axis=1)
    moment = (h / 6.0 * (y1 * (2.0 * x1 + x2) + y2 * (x1 + 2.0 * x2))).sum(axis=1)
    return moment / np.fmax(area, np.finfo(float).eps)


def build_tables(grid_size: int = DEFAULT_GRID_SIZE, method: str = "vectorised",
                 progress: Callable[[int, int], None] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(eps_table, k_table), shape (n, n), ``table[i, j]`` at s = axis[i], sdot = axis[j].

    ``method`` "vectorised" (:func:`vectorised_inference`, about 1 s for 129 x 129)
    or "simulation" (``ControlSystemSimulation.compute()`` at every node, about 2.5
    minutes for 129 x 129; ``progress(done_rows, n)`` is called after each row).
    """
    axis = grid_axis(grid_size)
    n = axis.size
    if method == "vectorised":
        s, d = np.meshgrid(axis, axis, indexing="ij")
        return vectorised_inference(s, d)
    if method == "simulation":
        exact = ExactFuzzySystem()
        eps = np.empty((n, n))
        k = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                eps[i, j], k[i, j] = exact.exact_inference(axis[i], axis[j])
            if progress is not None:
                progress(i + 1, n)
        return eps, k
    raise ParameterError("method", method, "'vectorised' or 'simulation'")


# ---------------------------------------------------------------- surface

class StaleSurfaceError(ParameterError):
    """A control-surface table does not match the fuzzy system defined in this module.

    Its stored fingerprint differs from :func:`surface_fingerprint` (rules,
    membership functions, universe or grid changed since it was built), or its
    content is malformed. Regenerate with ``python -m rapm_cosim.fuzzy --regenerate``.
    """


def shipped_surface_path(grid_size: int = DEFAULT_GRID_SIZE) -> Path:
    """Path of the table shipped in the package data (``rapm_cosim/data``)."""
    name = _SHIPPED_NAME.format(n=_grid_size(grid_size))
    return Path(str(resources.files(__package__ or "rapm_cosim").joinpath("data", name)))


class FuzzySurface:
    """Control surface of the section IV fuzzy system on a grid, bilinearly interpolated.

    ``eps_table[i, j]`` and ``k_table[i, j]`` are the normalised outputs at
    s_n = axis[i], sdot_n = axis[j], axis = :func:`grid_axis` (n nodes on [-1, 1]
    including every input membership peak). :meth:`evaluate` interpolates them
    with scalar Python arithmetic; it is exact at the nodes. Immutable: one object
    can serve any number of controllers and axes.

    Get one with :meth:`default` (the shipped 129 x 129 table, cached per
    process), :meth:`from_file` or :meth:`build`.
    """

    __slots__ = ("_n", "_inv_h", "_eps", "_k", "_eps_table", "_k_table", "fingerprint")

    def __init__(self, eps_table: Any, k_table: Any, fingerprint: str | None = None) -> None:
        eps = np.array(eps_table, dtype=float)
        k = np.array(k_table, dtype=float)
        if eps.ndim != 2 or eps.shape[0] != eps.shape[1]:
            raise ParameterError("eps_table", eps.shape, "a square (n, n) array")
        n = _grid_size(eps.shape[0])
        if k.shape != eps.shape:
            raise ParameterError("k_table", k.shape, f"shape {eps.shape} like eps_table")
        for name, t in (("eps_table", eps), ("k_table", k)):
            if not np.isfinite(t).all():
                raise ParameterError(name, "non-finite entries", "finite values")
        eps.setflags(write=False)
        k.setflags(write=False)
        self._eps_table = eps
        self._k_table = k
        self._n = n
        self._inv_h = (n - 1) / 2.0
        # Row-major lists padded with one extra row and column (copies of the last), so
        # that s_n = 1 or sdot_n = 1 lands on index n - 1 with weight 0 on the padding:
        # no clamping branch, and exact values at every node including the upper edges.
        self._eps = _padded_list(eps)
        self._k = _padded_list(k)
        self.fingerprint = surface_fingerprint(n) if fingerprint is None else fingerprint

    # -- construction
    @classmethod
    def build(cls, grid_size: int = DEFAULT_GRID_SIZE, method: str = "vectorised") -> FuzzySurface:
        """Build the table now from the definitions in this module (see :func:`build_tables`)."""
        eps, k = build_tables(grid_size, method)
        return cls(eps, k, surface_fingerprint(grid_size))

    @classmethod
    def from_file(cls, path: str | Path) -> FuzzySurface:
        """Load a table saved by :meth:`save`; refuse it if its fingerprint is stale.

        Raises StaleSurfaceError (a ParameterError, field ``fingerprint`` or the
        malformed entry) if the file does not match the current definitions.
        """
        with np.load(path, allow_pickle=False) as data:
            try:
                n = int(data["grid_size"])
                stored = str(data["fingerprint"])
                eps = np.array(data["eps"])
                k = np.array(data["k"])
                axis = np.array(data["axis"])
            except KeyError as exc:
                raise StaleSurfaceError(f"{path}: entry", exc.args[0], "present") from None
        expected = surface_fingerprint(n)
        if stored != expected:
            raise StaleSurfaceError(
                "fingerprint", stored,
                f"{expected} (the fuzzy system of rapm_cosim.fuzzy for grid size {n}); "
                f"{path} is stale: regenerate with python -m rapm_cosim.fuzzy --regenerate")
        if eps.shape != (n, n) or k.shape != (n, n):
            raise StaleSurfaceError("table shape", (eps.shape, k.shape), f"({n}, {n})")
        if not np.array_equal(axis, grid_axis(n)):
            raise StaleSurfaceError("axis", "different nodes", f"grid_axis({n})")
        return cls(eps, k, stored)

    @classmethod
    def default(cls, grid_size: int = DEFAULT_GRID_SIZE) -> FuzzySurface:
        """The shipped table (rapm_cosim/data), loaded once per process, fingerprint checked."""
        return _shipped_surface(_grid_size(grid_size))

    def save(self, path: str | Path, meta: dict[str, object] | None = None) -> None:
        """Write the table, its axis, grid size and fingerprint as a compressed .npz."""
        info = json.dumps(meta or {}, sort_keys=True)
        with open(path, "wb") as fh:
            np.savez_compressed(fh, eps=self._eps_table, k=self._k_table,
                                axis=grid_axis(self._n), grid_size=np.array(self._n),
                                fingerprint=np.array(self.fingerprint), meta=np.array(info))

    # -- views
    @property
    def grid_size(self) -> int:
        return self._n

    @property
    def axis(self) -> np.ndarray:
        return grid_axis(self._n)

    @property
    def eps_table(self) -> np.ndarray:
        """Read-only (n, n) table of eps_n, indexed [s node, sdot node]."""
        return self._eps_table

    @property
    def k_table(self) -> np.ndarray:
        """Read-only (n, n) table of k_n, indexed [s node, sdot node]."""
        return self._k_table

    # -- hot path
    def evaluate(self, s_n: float, sdot_n: float) -> tuple[float, float]:
        """(eps_n, k_n) at normalised inputs, each clipped to [-1, 1]; bilinear interpolation.

        Scalar Python (no numpy), about 0.6 us. NaN input raises InputError.
        """
        if not -1.0 <= s_n <= 1.0:
            s_n = _clip_unit(s_n, "s_n")
        if not -1.0 <= sdot_n <= 1.0:
            sdot_n = _clip_unit(sdot_n, "sdot_n")
        x = (s_n + 1.0) * self._inv_h
        y = (sdot_n + 1.0) * self._inv_h
        i = int(x)
        j = int(y)
        fx = x - i
        fy = y - j
        stride = self._n + 1
        b0 = i * stride + j
        b1 = b0 + stride
        t = self._eps
        e0 = t[b0] + fy * (t[b0 + 1] - t[b0])
        e1 = t[b1] + fy * (t[b1 + 1] - t[b1])
        t = self._k
        k0 = t[b0] + fy * (t[b0 + 1] - t[b0])
        k1 = t[b1] + fy * (t[b1 + 1] - t[b1])
        return e0 + fx * (e1 - e0), k0 + fx * (k1 - k0)


def _padded_list(table: np.ndarray) -> list[float]:
    padded = np.pad(table, ((0, 1), (0, 1)), mode="edge")
    return [float(v) for v in padded.ravel()]


@functools.lru_cache(maxsize=None)
def _shipped_surface(grid_size: int) -> FuzzySurface:
    path = shipped_surface_path(grid_size)
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped fuzzy control surface {path}; create it with "
            f"python -m rapm_cosim.fuzzy --regenerate --grid-size {grid_size}, or use "
            f"FuzzySurface.build({grid_size})")
    return FuzzySurface.from_file(path)


# ---------------------------------------------------------------- physical units

def _positive_finite(name: str, value: object) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ParameterError(name, value, "a positive real number")
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(name, value, "a finite number > 0")
    return float(value)


@dataclass(frozen=True)
class FuzzyScaling:
    """Scale factors between physical and normalised units of the section IV fuzzy system.

    s_n = clip(s / s_scale, -1, 1), sdot_n = clip(sdot / sdot_scale, -1, 1);
    eps_term = eps_scale * eps_n, k_term = k_scale * k_n. Since |eps_n|, |k_n| <=
    :data:`OUTPUT_LIMIT` = 8/9, the largest contributions are 8/9 of the scales.

    s_scale [m/s], sdot_scale [m/s^2], eps_scale [N], k_scale [N]; all positive
    and finite. The defaults are PLACEHOLDERS (the paper's membership figures,
    Fig. 3, are not in its text); the controller is where they get tuned and
    documented.
    """

    s_scale: float = 0.05
    sdot_scale: float = 1.0
    eps_scale: float = 5.0
    k_scale: float = 20.0

    def __post_init__(self) -> None:
        for name in ("s_scale", "sdot_scale", "eps_scale", "k_scale"):
            object.__setattr__(self, name, _positive_finite(name, getattr(self, name)))


class FuzzyGains:
    """The fuzzy switching terms of section IV in physical units, for one or both axes.

    ``evaluate(s, sdot) -> (eps_term, k_term)`` gives the SIGNED control
    contributions that replace ``eps * theta(s)`` and ``K * s`` in law (24),
    tau_j = [Y (Theta_hat + r)]_j + eps_term + k_term. This is the reading of
    model-notes section 3, from the paper's section IV: "If S is negative big and
    its derivative is negative, then the control input eps and K need to be
    negative big to move the representative point of the system closer the
    sliding line." (Tables 2 and 3 with output terms down to NB only make sense
    for signed contributions: a gain K or eps must be positive for (22) to hold.)
    In normalised units their sum is non-decreasing in s at every sdot (a fuzzy
    PD on the sliding variable) and 0 at s = sdot = 0; eps_term alone is not
    monotone in s, k_term is. Two consequences of Tables 2 and 3 as printed for
    the scaled terms (measured, see tests/test_fuzzy.py):

    - at s = sdot = 0 the rules give eps PS and K NS, i.e. eps_n = 1/3 and
      k_n = -1/3, so eps_term + k_term = (eps_scale - k_scale) / 3 there: zero
      only if eps_scale == k_scale (-5 N with the placeholder defaults);
    - eps_term + k_term stays non-decreasing in s only while
      eps_scale / k_scale <= about 2.1;
    - in sdot the sum is not monotone: it dips by up to 0.009 (normalised) for
      sdot_n in [0, 0.75].

    Stateless (no memory): one object serves both axes, call it once per axis
    with that axis's s_j and sdot_j. ``surface`` defaults to the shipped table.
    """

    __slots__ = ("scaling", "surface", "_inv_s", "_inv_sdot", "_eps_scale", "_k_scale")

    def __init__(self, scaling: FuzzyScaling | None = None,
                 surface: FuzzySurface | None = None) -> None:
        scaling = FuzzyScaling() if scaling is None else scaling
        if not isinstance(scaling, FuzzyScaling):
            raise ParameterError("scaling", scaling, "a FuzzyScaling")
        surface = FuzzySurface.default() if surface is None else surface
        if not isinstance(surface, FuzzySurface):
            raise ParameterError("surface", surface, "a FuzzySurface")
        self.scaling = scaling
        self.surface = surface
        self._inv_s = 1.0 / scaling.s_scale
        self._inv_sdot = 1.0 / scaling.sdot_scale
        self._eps_scale = scaling.eps_scale
        self._k_scale = scaling.k_scale

    def evaluate(self, s: float, sdot: float) -> tuple[float, float]:
        """(eps_term, k_term) [N] for sliding variable s [m/s] and its rate sdot [m/s^2]."""
        eps_n, k_n = self.surface.evaluate(s * self._inv_s, sdot * self._inv_sdot)
        return self._eps_scale * eps_n, self._k_scale * k_n


# ---------------------------------------------------------------- command line

def main(argv: Sequence[str] | None = None) -> int:
    """``python -m rapm_cosim.fuzzy --regenerate | --check`` (see --help)."""
    parser = argparse.ArgumentParser(
        prog="python -m rapm_cosim.fuzzy",
        description="Build or check the precomputed control surface of the section IV "
                    "fuzzy system.")
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument("--regenerate", action="store_true",
                        help="compute the table and write it (default: the shipped data file)")
    action.add_argument("--check", action="store_true",
                        help="load the table (fingerprint check) and compare it with a fresh "
                             "vectorised build")
    parser.add_argument("--grid-size", type=int, default=DEFAULT_GRID_SIZE)
    parser.add_argument("--method", choices=("vectorised", "simulation"), default="vectorised",
                        help="vectorised: ~1 s; simulation: ControlSystemSimulation.compute() "
                             "at every node, ~2.5 min for 129 x 129 (same values to ~1e-16)")
    parser.add_argument("--output", type=Path, default=None, help="path of the .npz")
    args = parser.parse_args(argv)
    path = args.output or shipped_surface_path(args.grid_size)

    if args.check:
        surf = FuzzySurface.from_file(path)
        eps, k = build_tables(surf.grid_size, "vectorised")
        err = max(float(np.abs(eps - surf.eps_table).max()), float(np.abs(k - surf.k_table).max()))
        print(f"{path}: fingerprint ok, max |table - vectorised build| = {err:.3e}")
        return 0 if err <= 1e-12 else 1

    def progress(done: int, total: int) -> None:
        if done % 16 == 0 or done == total:
            print(f"  row {done}/{total}", file=sys.stderr)

    t0 = time.perf_counter()
    eps, k = build_tables(args.grid_size, args.method, progress)
    seconds = time.perf_counter() - t0
    surf = FuzzySurface(eps, k, surface_fingerprint(args.grid_size))
    path.parent.mkdir(parents=True, exist_ok=True)
    builder = ("skfuzzy.control.ControlSystemSimulation.compute" if args.method == "simulation"
               else "rapm_cosim.fuzzy.vectorised_inference")
    surf.save(path, {"builder": builder, "build_seconds": round(seconds, 3),
                     "universe_points": UNIVERSE_POINTS})
    print(f"wrote {path} ({args.grid_size} x {args.grid_size}, {args.method}, {seconds:.1f} s, "
          f"max |eps_n| {np.abs(eps).max():.6f}, max |k_n| {np.abs(k).max():.6f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
