"""Figures like the paper's Fig. 4 (desired and actual paths, the error magnified) and Fig. 5 (tracking and
synchronisation errors over time), from result columns. Uses matplotlib's Agg backend."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Fig. 4 magnifies the error after this time [s] (runs longer than twice it)
SETTLED = 0.5


def magnification(runs: Mapping[str, Mapping[str, np.ndarray]], target: float = 0.015) -> float:
    """The factor k of Fig. 4's magnified error: a 1-2-5 number making the largest error
    (over every run, after the first 0.5 s) about ``target`` [m] on the figure, at least 1.

    Parameters
    ----------
    runs : Mapping[str, Mapping[str, numpy.ndarray]]
        Label -> result columns.
    target : float
        The magnified error wanted [m].

    Returns
    -------
    float
        k >= 1.
    """
    worst = 0.0
    for r in runs.values():
        settled = r["time"] >= min(SETTLED, float(r["time"][-1]) / 2)
        e = np.hypot(r["trajectory.x_d"] - r["plant.x"], r["trajectory.y_d"] - r["plant.y"])[settled]
        if e.size and np.isfinite(e).all():
            worst = max(worst, float(e.max()))
    if worst <= 0.0 or worst >= target:
        return 1.0
    raw = target / worst
    decade = 10.0 ** np.floor(np.log10(raw))
    k = max(m * decade for m in (1.0, 2.0, 5.0) if m * decade <= raw)
    return float(max(k, 1.0))


def plot_paths(runs: Mapping[str, Mapping[str, np.ndarray]], path: Path, title: str) -> Path:
    """Fig. 4: the desired rose and each controller's path with its error magnified k times
    (P_d + k (P - P_d), k from :func:`magnification`, stated in the legend and the title), so
    that errors of a fraction of a millimetre on a 200 mm rose can be seen."""
    plt = _plt()
    k = magnification(runs)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    first = next(iter(runs.values()))
    xd, yd = first["trajectory.x_d"], first["trajectory.y_d"]
    settled = ""
    for label, r in runs.items():
        # after the start transient (a magnified initial offset would fill the figure)
        keep = r["time"] >= SETTLED if float(r["time"][-1]) > 2 * SETTLED else np.ones_like(r["time"], bool)
        settled = f", t >= {SETTLED:g} s" if not keep.all() else settled
        x = r["trajectory.x_d"] + k * (r["plant.x"] - r["trajectory.x_d"])
        y = r["trajectory.y_d"] + k * (r["plant.y"] - r["trajectory.y_d"])
        ax.plot(x[keep], y[keep], lw=1.0, label=f"{label} (error x {k:g})")
    ax.plot(xd, yd, "k--", lw=1.0, label="desired", zorder=5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(f"{title}\nactual path drawn as desired + {k:g} x error{settled}", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=3, fontsize=8, frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_errors(runs: Mapping[str, Mapping[str, np.ndarray]], path: Path, title: str) -> Path:
    """Fig. 5: x and y tracking errors and x and y synchronisation (contour) errors e_s = H e."""
    from rapm_cosim.sim.metrics import contour_vector_series

    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    panels = (("(a) x tracking error", 0), ("(b) y tracking error", 1),
              ("(c) x synchronisation error", 2), ("(d) y synchronisation error", 3))
    for label, r in runs.items():
        t = r["time"]
        ex = r["trajectory.x_d"] - r["plant.x"]
        ey = r["trajectory.y_d"] - r["plant.y"]
        esx, esy = contour_vector_series(r)
        for (name, k), series in zip(panels, (ex, ey, esx, esy)):
            ax = axes.flat[k]
            ax.plot(t, series * 1e3, lw=0.8, label=label)
            ax.set_title(name, fontsize=10)
    for ax in axes.flat:
        ax.set_ylabel("[mm]")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
