"""Fuzzy inference of the switching terms eps theta(s) and K s (paper section IV, Tables 2 and 3).

The paper tunes the two gains of control law (24) with a Mamdani fuzzy system
whose inputs are the sliding variable s and its derivative sdot and whose
outputs are eps and K (section IV). Its text reads: "If S is negative big and
its derivative is negative, then the control input eps and K need to be
negative big to move the representative point of the system closer the sliding
line." As in model-notes.md section 3, the two outputs are therefore read as
SIGNED control contributions: the fuzzy system produces the terms
``eps * theta(s)`` and ``K * s`` themselves, and their sum is a fuzzy PD on s.

The system itself (terms, membership functions, rules) is data in
:mod:`rapm_cosim.control.fuzzy.rules`; the scikit-fuzzy evaluators that build the table
are in :mod:`rapm_cosim.control.fuzzy.builder`. This module is the run time:

- :class:`FuzzySurface`: the control surface precomputed on a grid whose nodes
  include every input membership peak, interpolated bilinearly in plain scalar
  Python (under 1 us per call). The 129 x 129 table ships with the package
  (``rapm_cosim/control/fuzzy/fuzzy_surface_129.npz``) with a fingerprint of the fuzzy
  system it was built from; loading checks the fingerprint, so a table left
  stale by a change of rules or membership functions is refused. Regenerate
  it with ``rapm-cosim fuzzy-table --regenerate``.

Why ship the table although the vectorised builder is fast: loading it takes a
few ms and imports neither scikit-fuzzy nor networkx (0.3-0.6 s of imports),
which matters for every FMU instantiation; building costs about 1 s plus those
imports.

:class:`FuzzyGains` turns the normalised surface into the two signed terms in
physical units with the scale factors of :class:`FuzzyScaling`.

Only numpy and the standard library are imported (this module runs inside FMUs).
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.errors import InputError, ParameterError
from rapm_cosim.common.validation import positive
from rapm_cosim.control.fuzzy.rules import DEFAULT_GRID_SIZE, check_grid_size, grid_axis, surface_fingerprint

_SHIPPED_NAME = "fuzzy_surface_{n}.npz"


def clip_unit(x: float, name: str) -> float:
    """x clipped to [-1, 1]; NaN raises InputError naming ``name``."""
    if -1.0 <= x <= 1.0:
        return x
    if x > 1.0:
        return 1.0
    if x < -1.0:
        return -1.0
    raise InputError(f"{name} = {x!r} is not a number")


class StaleSurfaceError(ParameterError):
    """A control-surface table does not match the fuzzy system defined in this module.

    Its stored fingerprint differs from :func:`surface_fingerprint` (rules,
    membership functions, universe or grid changed since it was built), or its
    content is malformed. Regenerate with ``rapm-cosim fuzzy-table --regenerate``.
    """


def shipped_surface_path(grid_size: int = DEFAULT_GRID_SIZE) -> Path:
    """Path of the table shipped in the package (``rapm_cosim/control/fuzzy``)."""
    name = _SHIPPED_NAME.format(n=check_grid_size(grid_size))
    return Path(str(resources.files(__package__ or "rapm_cosim").joinpath(name)))


class FuzzySurface:
    """Control surface of the section IV fuzzy system on a grid, bilinearly interpolated.

    ``eps_table[i, j]`` and ``k_table[i, j]`` are the normalised outputs at
    s_n = axis[i], sdot_n = axis[j], axis = :func:`grid_axis` (n nodes on [-1, 1]
    including every input membership peak). :meth:`evaluate` interpolates them
    with scalar Python arithmetic; it is exact at the nodes. Immutable: one object
    can serve any number of controllers and axes.

    Get one with :meth:`default` (the shipped 129 x 129 table, cached per
    process), :meth:`from_file`, or build one with :func:`rapm_cosim.control.fuzzy.builder.build_surface`.
    """

    __slots__ = ("_n", "_inv_h", "_eps", "_k", "_eps_table", "_k_table", "fingerprint")

    def __init__(self, eps_table: Any, k_table: Any, fingerprint: str | None = None) -> None:
        eps = np.array(eps_table, dtype=float)
        k = np.array(k_table, dtype=float)
        if eps.ndim != 2 or eps.shape[0] != eps.shape[1]:
            raise ParameterError("eps_table", eps.shape, "a square (n, n) array")
        n = check_grid_size(eps.shape[0])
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
                f"{expected} (the fuzzy system of rapm_cosim.control.fuzzy.rules for grid size {n}); "
                f"{path} is stale: regenerate with rapm-cosim fuzzy-table --regenerate")
        if eps.shape != (n, n) or k.shape != (n, n):
            raise StaleSurfaceError("table shape", (eps.shape, k.shape), f"({n}, {n})")
        if not np.array_equal(axis, grid_axis(n)):
            raise StaleSurfaceError("axis", "different nodes", f"grid_axis({n})")
        return cls(eps, k, stored)

    @classmethod
    def default(cls, grid_size: int = DEFAULT_GRID_SIZE) -> FuzzySurface:
        """The shipped table (next to this module), loaded once per process, fingerprint checked."""
        return _shipped_surface(check_grid_size(grid_size))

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
            s_n = clip_unit(s_n, "s_n")
        if not -1.0 <= sdot_n <= 1.0:
            sdot_n = clip_unit(sdot_n, "sdot_n")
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


@functools.cache
def _shipped_surface(grid_size: int) -> FuzzySurface:
    path = shipped_surface_path(grid_size)
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped fuzzy control surface {path}; create it with "
            f"rapm-cosim fuzzy-table --regenerate --grid-size {grid_size}, or use "
            f"rapm_cosim.control.fuzzy.builder.build_surface({grid_size})")
    return FuzzySurface.from_file(path)


# ---------------------------------------------------------------- physical units

@dataclass(frozen=True)
class FuzzyScaling:
    """Scale factors between physical and normalised units of the section IV fuzzy system.

    s_n = clip(s / s_scale, -1, 1), sdot_n = clip(sdot / sdot_scale, -1, 1);
    eps_term = eps_scale * eps_n, k_term = k_scale * k_n. Since |eps_n|, |k_n| <=
    :data:`OUTPUT_LIMIT` = 8/9, the largest contributions are 8/9 of the scales.

    s_scale [m/s], sdot_scale [m/s^2], eps_scale [N], k_scale [N]; all positive
    and finite. The paper's membership figures (Fig. 3) are not in its text, so the
    scales are design parameters: the defaults are the ones the RAFSMSC uses, chosen
    and measured in docs/controllers.md (one output scale for both terms, so that the
    terms cancel at s = sdot = 0).
    """

    s_scale: float = 0.01
    sdot_scale: float = 10.0
    eps_scale: float = 5.0
    k_scale: float = 5.0

    def __post_init__(self) -> None:
        for name in ("s_scale", "sdot_scale", "eps_scale", "k_scale"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))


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
      only if eps_scale == k_scale (0 with the defaults);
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
