"""Figures like the paper's Fig. 4 (the desired path and desired + k x the tracking error) and Fig. 5 (tracking and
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


def scaled_unit(values: np.ndarray, unit: str = "m") -> tuple[float, str]:
    """(factor, unit) that shows lengths in metres as mm, or as µm when they stay below 0.1 mm,
    so that the tick labels read 0.8 µm rather than 0.0008 mm."""
    finite = np.abs(values[np.isfinite(values)])
    peak = float(finite.max()) if finite.size else 0.0
    if unit != "m":
        return 1.0, unit
    return (1e6, "µm") if peak < 1e-4 else (1e3, "mm")


#: how the figures scale each run's error: ``own`` (the default: each run's k and unit, so
#: every run's shape shows) or ``shared`` (one k and one unit for all, so sizes compare)
SCALES = ("own", "shared")


def _check_scale(scale: str) -> None:
    from rapm_cosim.common.errors import ParameterError

    if scale not in SCALES:
        raise ParameterError("scale", scale, " or ".join(repr(s) for s in SCALES))


def scale_caption(scale: str) -> str:
    """What a figure's caption says of its scale."""
    return ("each run its own scale\n(the default; --scale shared: one for all)" if scale == "own"
            else "all runs on one scale\n(--scale shared; the default: each its own)")


def _panels(n: int, size: float, plt: Any) -> tuple[Any, list[Any]]:
    fig, axes = plt.subplots(1, n, figsize=(size * n, size + 0.6), squeeze=False)
    return fig, list(axes[0])


def paths_figure(runs: Mapping[str, Mapping[str, np.ndarray]], title: str, scale: str = "own") -> Any:
    """The figure of :func:`plot_paths` (open; the caller saves and closes it)."""
    from rapm_cosim.study.plots import controller_colour

    _check_scale(scale)
    plt = _plt()
    fig, axes = _panels(len(runs), 4.6, plt)
    shared = magnification(runs)
    for ax, (label, r) in zip(axes, runs.items()):
        k = magnification({label: r}) if scale == "own" else shared
        xd, yd = r["trajectory.x_d"], r["trajectory.y_d"]
        long_run = float(r["time"][-1]) > 2 * SETTLED
        keep = r["time"] >= SETTLED if long_run else np.ones_like(r["time"], bool)
        x = xd + k * (r["plant.x"] - xd)
        y = yd + k * (r["plant.y"] - yd)
        ax.plot(xd, yd, "k--", lw=0.9, label="desired", zorder=1)
        colour = controller_colour(label)
        ax.plot(x[keep], y[keep], lw=1.1, color=colour, zorder=2,
                label=f"error x {k:g}" + (f", t >= {SETTLED:g} s" if long_run else ""))
        if long_run:  # the start, at its true size (an initial offset, the transient of the offset scenario)
            start = ~keep
            ax.plot(r["plant.x"][start], r["plant.y"][start], lw=1.3, color=colour, ls=":", zorder=3,
                    label=f"t < {SETTLED:g} s, true size")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        ax.set_title(f"{label}: desired + {k:g} x error", fontsize=10)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1, fontsize=8, frameon=False)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}\ndesired + k x tracking error, {scale_caption(scale)}", fontsize=10)
    fig.tight_layout()
    return fig


def plot_paths(runs: Mapping[str, Mapping[str, np.ndarray]], path: Path, title: str, scale: str = "own") -> Path:
    """Fig. 4: the desired rose and, one panel per run, its path with its error magnified by
    k (P_d + k (P - P_d), k from :func:`magnification`, in the panel's title) after the
    first 0.5 s, and the first 0.5 s at true size, so that errors of a fraction of a millimetre
    on a 200 mm rose, and an initial offset, can be seen. ``scale`` (:data:`SCALES`): ``own``,
    each run's k (every shape shows); ``shared``, one k for all (the sizes compare)."""
    fig = paths_figure(runs, title, scale)
    fig.savefig(path, dpi=130, bbox_inches="tight", pad_inches=0.1)
    _plt().close(fig)
    return path


ERROR_ROWS = (("x tracking error", "ex"), ("y tracking error", "ey"),
              ("x synchronisation error", "esx"), ("y synchronisation error", "esy"))


def errors_figure(runs: Mapping[str, Mapping[str, np.ndarray]], title: str, scale: str = "own") -> Any:
    """The figure of :func:`plot_errors` (open; the caller saves and closes it)."""
    from rapm_cosim.sim.metrics import contour_vector_series
    from rapm_cosim.study.plots import controller_colour

    _check_scale(scale)
    plt = _plt()
    n = len(runs)
    fig, axes = plt.subplots(4, n, figsize=(5.2 * n, 8.2), sharex=True, sharey="row" if scale == "shared" else False,
                             squeeze=False)
    all_series = {}
    for label, r in runs.items():
        esx, esy = contour_vector_series(r)
        all_series[label] = {"ex": r["trajectory.x_d"] - r["plant.x"], "ey": r["trajectory.y_d"] - r["plant.y"],
                             "esx": esx, "esy": esy}
    for j, (label, r) in enumerate(runs.items()):
        t = r["time"]
        series = all_series[label]
        for i, (words, key) in enumerate(ERROR_ROWS):
            ax = axes[i][j]
            factor, unit = scaled_unit(series[key] if scale == "own"
                                       else np.concatenate([s[key] for s in all_series.values()]))
            ax.plot(t, series[key] * factor, lw=0.8, color=controller_colour(label))
            ax.axhline(0.0, color="k", lw=0.5)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"[{unit}]", fontsize=9)
            ax.set_title(f"({'abcd'[i]}) {label}: {words}", fontsize=9)
            ax.tick_params(labelsize=8)
        axes[-1][j].set_xlabel("t [s]")
    fig.suptitle(f"{title}\none column per run, {scale_caption(scale)}", fontsize=10)
    fig.tight_layout()
    return fig


def plot_errors(runs: Mapping[str, Mapping[str, np.ndarray]], path: Path, title: str, scale: str = "own") -> Path:
    """Fig. 5: x and y tracking errors and x and y synchronisation (contour) errors e_s = H e
    over time, one column per run, in µm or mm, whichever the values need: each run's own
    (``scale="own"``) or one unit and y range per row for all (``"shared"``)."""
    fig = errors_figure(runs, title, scale)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path
