"""Paired comparisons a reviewer accepts: two controllers on the same plants.

"A beats B" is stated only from the runs of both on the same plants (the same draws, the
same noise seed), plant by plant: how many plants A tracks better on (the win count), the
median over the plants of RMS_B / RMS_A (the margin: above 1, A tracks better) and its 95 %
percentile-bootstrap interval (:func:`rapm_cosim.study.tables.median_ci`). A margin whose
interval includes 1 is a tie. A plant on which either run is not clean (saturated, failed,
left the bound) is left out of the ratio and counted apart. Saturation counts come with
their exact (Clopper-Pearson) 95 % interval out of the plants run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rapm_cosim.study.tables import CONFIDENCE, median_ci


@dataclass(frozen=True)
class Paired:
    """A against B on the same plants.

    Attributes
    ----------
    a, b : str
        The two sets compared (labels).
    n : int
        Plants on which both runs are clean (the ratio's sample).
    wins_a : int
        Plants of those on which A's RMS tracking error is lower than B's.
    ratio : float
        Median over the plants of RMS_B / RMS_A (nan when n = 0).
    ci : tuple[float, float]
        Its 95 % bootstrap interval.
    left_out : int
        Plants where either run is not clean.
    """

    a: str
    b: str
    n: int
    wins_a: int
    ratio: float
    ci: tuple[float, float]
    left_out: int = 0

    @property
    def verdict(self) -> str:
        """``"a"`` (A tracks better: the interval lies above 1), ``"b"`` (below 1), ``"tie"``
        (the interval includes 1) or ``"n/a"`` (fewer than two plants)."""
        lo, hi = self.ci
        if self.n < 2 or not (math.isfinite(lo) and math.isfinite(hi)):
            return "n/a"
        if lo > 1.0:
            return "a"
        if hi < 1.0:
            return "b"
        return "tie"

    def margin(self) -> str:
        """``1.270x [1.100, 1.450], better on 27 of 30 plants`` (``n/a`` without a sample)."""
        if self.verdict == "n/a":
            return "n/a"
        left = f", {self.left_out} left out" if self.left_out else ""
        def x(r: float) -> str:
            return f"{r:.3f}" if abs(r) < 10 else f"{r:.3g}"

        return f"{x(self.ratio)}x [{x(self.ci[0])}, {x(self.ci[1])}], better on {self.wins_a} of {self.n} plants{left}"


def _clean(run: Mapping[str, Any]) -> bool:
    rms = run.get("rms_e")
    return (run.get("status") == "ok" and not run.get("saturated") and isinstance(rms, (int, float))
            and math.isfinite(rms) and rms > 0)


def paired(a_runs: Sequence[Mapping[str, Any]], b_runs: Sequence[Mapping[str, Any]], a: str = "A",
           b: str = "B") -> Paired:
    """A's runs against B's, matched by plant (``sample``); each run a mapping with
    ``sample``, ``rms_e``, ``status`` (``ok`` when it completed inside the bound) and
    ``saturated``."""
    by_b = {r["sample"]: r for r in b_runs}
    ratios, wins, left = [], 0, 0
    for ra in a_runs:
        rb = by_b.get(ra["sample"])
        if rb is None:
            continue
        if not (_clean(ra) and _clean(rb)):
            left += 1
            continue
        ratios.append(float(rb["rms_e"]) / float(ra["rms_e"]))
        wins += float(ra["rms_e"]) < float(rb["rms_e"])
    if not ratios:
        return Paired(a, b, 0, 0, math.nan, (math.nan, math.nan), left)
    import numpy as np

    return Paired(a, b, len(ratios), int(wins), float(np.median(ratios)), median_ci(ratios), left)


def count_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[int, int]:
    """The exact (Clopper-Pearson) interval of a count of ``k`` out of ``n``, as counts
    (rounded outwards): ``24 of 30`` -> (18, 28)."""
    from scipy import stats

    if n <= 0:
        return 0, 0
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="exact")
    return int(math.floor(ci.low * n + 1e-9)), int(math.ceil(ci.high * n - 1e-9))


def count_text(k: int, n: int) -> str:
    """``24 of 30 (95% interval 18-28)``."""
    lo, hi = count_interval(k, n)
    return f"{k} of {n} ({CONFIDENCE:.0%} interval {lo}-{hi})"


def tv_spread(values: Sequence[float]) -> float:
    """max / min - 1 of the finite positive ``values`` (0.04: they lie within 4 %)."""
    xs = [float(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v) and v > 0]
    return max(xs) / min(xs) - 1.0 if xs else math.nan
