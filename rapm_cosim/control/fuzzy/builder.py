"""Offline evaluators of the section IV fuzzy system, with scikit-fuzzy (never on the hot path).

- :class:`ExactFuzzySystem`: scikit-fuzzy's ``ControlSystemSimulation``, the
  reference. About 7 ms per call with scikit-fuzzy 0.5.0: far too slow for a
  1 kHz loop that needs two evaluations per step.
- :func:`vectorised_inference`: the same Mamdani steps written with
  scikit-fuzzy's membership functions (``trimf``, ``interp_membership``) over
  whole arrays, with the centroid of ``skfuzzy.defuzzify.centroid`` on the same
  upsampled universe that ``ControlSystemSimulation`` uses. It equals
  ``compute()`` to about 1e-16 (tested to 1e-9) and builds a 129 x 129 surface
  in about 1 s instead of about 2.5 minutes.
- :func:`build_tables`: the control-surface tables that
  :class:`~rapm_cosim.control.fuzzy.surface.FuzzySurface` interpolates;
  :func:`regenerate_table` writes one (the shipped one by default) and :func:`check_table`
  compares a saved one with a fresh build: ``rapm-cosim fuzzy-table --regenerate | --check``.

scikit-fuzzy (and networkx, 0.3-0.6 s of imports) is imported lazily, inside the
functions.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import InputError, ParameterError
from rapm_cosim.control.fuzzy.rules import (
    DEFAULT_GRID_SIZE,
    EPS_RULES,
    K_RULES,
    OUTPUT_TERMS,
    S_TERMS,
    SDOT_TERMS,
    UNIVERSE_POINTS,
    check_rules,
    grid_axis,
    membership_params,
    surface_fingerprint,
    universe,
)
from rapm_cosim.control.fuzzy.surface import FuzzySurface, clip_unit, shipped_surface_path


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

    eps_rows = check_rules("eps_rules", eps_rules)
    k_rows = check_rules("k_rules", k_rules)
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
        sim.input["s"] = clip_unit(float(s_n), "s_n")
        sim.input["sdot"] = clip_unit(float(sdot_n), "sdot_n")
        sim.compute()
        return float(sim.output["eps"]), float(sim.output["K"])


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

    eps_rows = check_rules("eps_rules", eps_rules)
    k_rows = check_rules("k_rules", k_rules)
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


def build_surface(grid_size: int = DEFAULT_GRID_SIZE, method: str = "vectorised") -> FuzzySurface:
    """A :class:`FuzzySurface` built now from the definitions of :mod:`rapm_cosim.control.fuzzy.rules`."""
    eps, k = build_tables(grid_size, method)
    return FuzzySurface(eps, k, surface_fingerprint(grid_size))


def regenerate_table(grid_size: int = DEFAULT_GRID_SIZE, method: str = "vectorised", output: Path | None = None,
                     progress: Callable[[int, int], None] | None = None) -> tuple[Path, float, FuzzySurface]:
    """Build the table and save it at ``output`` (default: the shipped file); returns
    (path, build seconds, surface)."""
    path = output or shipped_surface_path(grid_size)
    t0 = time.perf_counter()
    eps, k = build_tables(grid_size, method, progress)
    seconds = time.perf_counter() - t0
    surf = FuzzySurface(eps, k, surface_fingerprint(grid_size))
    path.parent.mkdir(parents=True, exist_ok=True)
    builder = ("skfuzzy.control.ControlSystemSimulation.compute" if method == "simulation"
               else "rapm_cosim.control.fuzzy.builder.vectorised_inference")
    surf.save(path, {"builder": builder, "build_seconds": round(seconds, 3), "universe_points": UNIVERSE_POINTS})
    return path, seconds, surf


def check_table(path: Path | None = None, grid_size: int = DEFAULT_GRID_SIZE) -> tuple[Path, float]:
    """Load a saved table (fingerprint checked, StaleSurfaceError if stale) and return
    (path, max |table - fresh vectorised build|)."""
    path = path or shipped_surface_path(grid_size)
    surf = FuzzySurface.from_file(path)
    eps, k = build_tables(surf.grid_size, "vectorised")
    return path, max(float(np.abs(eps - surf.eps_table).max()), float(np.abs(k - surf.k_table).max()))
