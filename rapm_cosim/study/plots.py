"""Figures of the studies (matplotlib, Agg): box plots of a Monte Carlo, median / p95 bands of a sweep."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.study.tables import METRICS, break_points, outcome


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: matplotlib's default cycle, one colour per controller name (index into it)
_CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
          "#17becf")


def controller_colour(name: str) -> str:
    """The one colour of controller ``name`` in every figure (case-insensitive: ``CTC`` is
    ``ctc``): its place in the registry, so that ``rafsmsc`` has the same colour in a figure
    where it is drawn alone; another name gets the colours after the registry's."""
    import zlib

    from rapm_cosim.control.registry import CONTROLLERS

    names = [n.lower() for n in CONTROLLERS]
    key = str(name).lower()
    if key in names:
        return _CYCLE[names.index(key) % len(_CYCLE)]
    spare = _CYCLE[len(names) % len(_CYCLE):] or _CYCLE
    return spare[zlib.crc32(key.encode()) % len(spare)]


def montecarlo_figure(records: Sequence[Mapping[str, Any]], path: Path, title: str = "Monte Carlo") -> Path:
    """Box plots of the four metrics per controller (completed runs); failed / saturating counts in the labels."""
    plt = _plt()
    labels = list(dict.fromkeys(str(r["controller"]) for r in records))
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 4.2))
    for ax, (m, scale, label) in zip(axes, METRICS):
        data = []
        for c in labels:
            vals = [r[m] * scale for r in records if r["controller"] == c and r.get("status") == "ok"
                    and r.get(m) is not None and math.isfinite(r[m])]
            data.append(vals or [math.nan])
        ax.boxplot(data)
        ax.set_xticks(range(1, len(labels) + 1))
        ticks = []
        for c in labels:
            rs = [r for r in records if r["controller"] == c]
            nf = sum(1 for r in rs if outcome(r) == "failed")
            ns = sum(1 for r in rs if r.get("saturated"))
            ticks.append(f"{c}\n(f {nf}, s {ns})")
        ax.set_xticklabels(ticks, rotation=30, fontsize=7)
        ax.set_title(label, fontsize=9)
        if m in ("rms_e", "rms_contour", "tv_tau"):
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{title} (f: failed runs, s: saturating runs)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep_figure(rows: Sequence[Mapping[str, Any]], path: Path, label: str, title: str = "sweep") -> Path:
    """Median and p95 of the RMS tracking error per controller vs the swept value; a vertical
    line (annotated) where each controller breaks."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    breaks = break_points(rows)
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    for i, c in enumerate(controllers):
        rs = [r for r in rows if r["controller"] == c]
        x = [r["value"] for r in rs]
        med = [r["rms_e_median"] * 1e3 for r in rs]
        p95 = [r["rms_e_p95"] * 1e3 for r in rs]
        color = controller_colour(c)
        ax.plot(x, med, "-o", color=color, label=f"{c} median")
        ax.fill_between(x, med, p95, color=color, alpha=0.2, label=f"{c} median..p95")
        sat = [(r["value"], r["rms_e_median"] * 1e3) for r in rs if r["saturated"] > 0 and math.isfinite(r["rms_e_median"])]
        if sat:
            ax.plot(*zip(*sat), "s", mfc="none", color=color, ms=10)
        b = breaks.get(c)
        if b is not None:
            ax.axvline(b[0], color=color, ls="--", lw=1)
            ax.annotate(f"{c}: {b[1]}", (b[0], 0.98 - 0.07 * i), xycoords=("data", "axes fraction"),
                        color=color, fontsize=7, ha="left", va="top")
    ax.set_yscale("log")
    ax.set_xlabel(label)
    ax.set_ylabel("RMS tracking error [mm] (clean runs: no saturation)")
    ax.set_title(f"{title} (squares: some runs saturate; dashed: where it breaks)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
