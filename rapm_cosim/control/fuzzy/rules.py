"""The fuzzy system of paper section IV as data: terms, membership functions, Tables 2 and 3.

Everything a control-surface table depends on is defined here, and
:func:`surface_fingerprint` hashes it. The reading of the tables (outputs are
SIGNED control contributions, model-notes.md section 3), the evaluators and the
shipped table are described in :mod:`rapm_cosim.control.fuzzy.surface` (run time)
and :mod:`rapm_cosim.control.fuzzy.builder` (offline, scikit-fuzzy).

- s: 5 terms NB NS Z PS PB; sdot: 3 terms N Z P; eps and K: 7 terms
  NB NM NS Z PS PM PB, evenly spaced triangles on the normalised universe [-1, 1].
- Rules: Table 2 (eps) and Table 3 (K), 15 rules with two consequents each
  (rows sdot in N Z P, columns s in NB NS Z PS PB)::

      eps:  N: NB NS Z  PS PB     K:  N: NB NM NS Z  PS
            Z: NS Z  PS PB PB         Z: NB NM NS Z  PM
            P: NS Z  PS PB PB         P: NM NS Z  PS PB

- AND = min, implication = min, aggregation = max, centroid defuzzification.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence

import numpy as np

from rapm_cosim.common.errors import ParameterError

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

INFERENCE = {"and": "min", "implication": "min", "aggregation": "max",
              "defuzzification": "centroid"}
FORMAT_VERSION = 1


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
    n = check_grid_size(grid_size)
    m = n - 1
    return np.array([(2 * i - m) / m for i in range(n)])


def check_grid_size(grid_size: object) -> int:
    if (not isinstance(grid_size, (int, np.integer)) or isinstance(grid_size, bool)
            or grid_size < 5 or (int(grid_size) - 1) % 4 != 0):
        raise ParameterError(
            "grid_size", grid_size,
            "an integer n >= 5 with (n - 1) divisible by 4, so that the grid contains "
            "every membership peak of s (step 0.5) and sdot (step 1)")
    return int(grid_size)


def check_rules(name: str, rules: Sequence[Sequence[str]]) -> tuple[tuple[str, ...], ...]:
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
    n = check_grid_size(grid_size)
    desc = {
        "format": FORMAT_VERSION,
        "variables": {
            name: {"terms": list(terms), "trimf": [list(p) for p in membership_params(len(terms))]}
            for name, terms in (("s", S_TERMS), ("sdot", SDOT_TERMS),
                                ("eps", OUTPUT_TERMS), ("K", OUTPUT_TERMS))
        },
        "universe": {"low": -1.0, "high": 1.0, "points": UNIVERSE_POINTS},
        "rules": {"rows": "sdot", "columns": "s",
                  "eps": [list(r) for r in check_rules("eps_rules", eps_rules)],
                  "K": [list(r) for r in check_rules("k_rules", k_rules)]},
        "inference": INFERENCE,
        "grid": {"low": -1.0, "high": 1.0, "points": n},
    }
    text = json.dumps(desc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
