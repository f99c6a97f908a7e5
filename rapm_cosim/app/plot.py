"""Figures like the paper's Fig. 4 (desired and actual paths) and Fig. 5 (tracking and
synchronisation errors over time), from result columns. Uses matplotlib's Agg backend."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(runs: Mapping[str, Mapping[str, np.ndarray]], path: Path, title: str) -> Path:
    """Fig. 4: the desired rose and each controller's actual path."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    first = next(iter(runs.values()))
    ax.plot(first["trajectory.x_d"], first["trajectory.y_d"], "k-", lw=2.5, alpha=0.35, label="desired")
    for label, r in runs.items():
        ax.plot(r["plant.x"], r["plant.y"], lw=0.9, label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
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
