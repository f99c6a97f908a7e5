"""The figures of ``rapm-cosim tune``: the convergence of each search (best J so far against
the evaluations) and, per condition, the held-out fronts (RMS tracking against TV(tau))
without and with noise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.study import tune_answer as ta
from rapm_cosim.study.tune import Condition
from rapm_cosim.study.tune_report import NOISE
from rapm_cosim.study.tune_search import TuneResult

__all__ = ["convergence_figure", "pareto_figure"]


def convergence_figure(results: Sequence[TuneResult], path: Path) -> Path:
    """Best J so far against evaluations, one panel per condition, per controller and weight."""
    from rapm_cosim.study.plots import _plt

    plt = _plt()
    conds = list(dict.fromkeys(r.condition for r in results))
    ctrls = list(dict.fromkeys(r.controller for r in results))
    ws = list(dict.fromkeys(r.weights.w_tv for r in results))
    fig, axes = plt.subplots(1, len(conds), figsize=(5.5 * len(conds), 4.5), squeeze=False)
    for ax, cond in zip(axes[0], conds):
        for r in (r for r in results if r.condition == cond):
            ax.plot([h[0] for h in r.history], [h[1] for h in r.history], ["-o", "--s", ":^", "-.v"][ws.index(
                r.weights.w_tv) % 4], color=f"C{ctrls.index(r.controller)}", ms=3,
                label=f"{r.controller} w_tv {r.weights.w_tv:g}{'' if r.converged else ' (not converged)'}")
        ax.set_yscale("log")
        ax.set_xlabel("evaluations (candidates)")
        ax.set_ylabel("best J so far (training set)")
        ax.set_title(cond.describe(), fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=5.5)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def pareto_figure(points: Sequence[Mapping[str, Any]], condition: Condition, path: Path) -> Path:
    """One condition: per noise level, each controller's held-out points (tuned: o, default: x,
    not clean: grey) and its front (line)."""
    from rapm_cosim.study.plots import _plt

    plt = _plt()
    ctrls = list(dict.fromkeys(p["controller"] for p in points))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, noise in zip(axes, (False, True)):
        ps = [p for p in points if p["condition"] == condition.tag and p["noise"] == noise]
        for i, c in enumerate(ctrls):
            mine = [p for p in ps if p["controller"] == c]
            fr = ta.front(mine)
            ax.plot([p["tv_tau"] for p in fr], [p["rms_e"] * 1e3 for p in fr], "-", color=f"C{i}", label=c)
            for p in mine:
                ok = ta.clean(p)
                if not (math.isfinite(p["rms_e"]) and math.isfinite(p["tv_tau"])):
                    continue
                ax.plot([p["tv_tau"]], [p["rms_e"] * 1e3], "x" if p["w_tv"] is None else "o",
                        color=f"C{i}" if ok else "0.6", ms=7 if p["w_tv"] is None else 4)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("held-out median TV(tau) [N m]")
        ax.set_ylabel("held-out median RMS tracking [mm]")
        ax.set_title(f"{condition.describe()}, {NOISE[noise]} (x: default gains, grey: not clean)", fontsize=8)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
