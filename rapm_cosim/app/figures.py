"""Every figure the package writes, beyond Fig. 4 and Fig. 5 of :mod:`rapm_cosim.app.plot`:
torques over time, RAFSMSC's sliding terms (eps theta(s), K s) over time, the fuzzy
membership functions (the paper's Fig. 3) and the eps and K control surfaces.
:func:`run_figures` and :func:`fuzzy_figures` write them all; ``rapm-cosim paper`` and
:func:`rapm_cosim.app.api.paper` call both. matplotlib's Agg backend.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from rapm_cosim.app.plot import _plt, plot_errors, plot_paths
from rapm_cosim.study.plots import controller_colour

Columns = Mapping[str, np.ndarray]
SLIDING_TERMS = (("eps_term_x", "(a) eps theta(s), x"), ("eps_term_y", "(b) eps theta(s), y"),
                 ("k_term_x", "(c) K s, x"), ("k_term_y", "(d) K s, y"))


def _suffix(scenario: str) -> str:
    return f"_{scenario}" if scenario else ""


def _title(what: str, scenario: str) -> str:
    return f"{what} ({scenario})" if scenario else what


#: the left column of the time figures: the start of the run [s]
TRANSIENT = 0.2
#: the right column's y range is that of t >= SETTLED [s] (the transient would flatten it)
SETTLED = 0.5


def _settled_limits(series: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float] | None:
    vals = [v[(t >= SETTLED) & np.isfinite(v)] for t, v in series]
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    lo, hi = min(float(v.min()) for v in vals), max(float(v.max()) for v in vals)
    pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1e-9) * 0.1
    return lo - pad, hi + pad


def _variation(v: np.ndarray) -> float:
    """The total variation of a trace (its finite values)."""
    d = np.abs(np.diff(v[np.isfinite(v)]))
    return float(d.sum()) if d.size else 0.0


def _time_figure(runs: Mapping[str, Columns], rows: list[tuple[str, str]], unit: str, path: Path,
                 title: str) -> Path:
    """One row per signal (column name, label); left: the first TRANSIENT s, right: the whole
    run with the y range of t >= SETTLED s, so a start transient does not flatten the rest."""
    plt = _plt()
    fig, axes = plt.subplots(len(rows), 2, figsize=(11, 2.3 * len(rows) + 0.9), sharex="col",
                             gridspec_kw={"width_ratios": [1, 2.4]}, squeeze=False)
    styles = {label: (controller_colour(label), ("-", "--", "-.", ":")[i % 4]) for i, label in enumerate(runs)}
    for k, (name, words) in enumerate(rows):
        left, right = axes[k]
        series = []
        # the most varying trace first, so that a quieter one is drawn over it, not hidden under it
        for label, r in sorted(runs.items(), key=lambda kv: -_variation(kv[1][name])):
            t, v = r["time"], r[name]
            early = t <= TRANSIENT
            colour, ls = styles[label]
            left.plot(t[early], v[early], lw=0.9, color=colour, ls=ls, label=label)
            right.plot(t, v, lw=0.8, color=colour, ls=ls, alpha=0.85, label=label)
            series.append((t, v))
        lim = _settled_limits(series)
        if lim is not None:
            right.set_ylim(*lim)
        left.set_ylabel(f"{words}\n[{unit}]", fontsize=9)
        for ax in (left, right):
            ax.axhline(0.0, color="k", lw=0.5)
            ax.grid(alpha=0.3)
    axes[0][0].set_title(f"t = 0 .. {TRANSIENT:g} s", fontsize=10)
    axes[0][1].set_title(f"whole run (y range of t >= {SETTLED:g} s)", fontsize=10)
    axes[-1][0].set_xlabel("t [s]")
    axes[-1][1].set_xlabel("t [s]")
    handles, labels = axes[0][1].get_legend_handles_labels()
    order = [labels.index(label) for label in runs]
    axes[0][1].legend([handles[i] for i in order], list(runs), fontsize=8, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_torques(runs: Mapping[str, Columns], path: Path, title: str) -> Path:
    """The three actuator torques over time, one line per controller (left: the start of the
    run, right: the whole run).

    Parameters
    ----------
    runs : Mapping[str, Mapping[str, numpy.ndarray]]
        Label -> result columns (``time``, ``controller.tau_a1`` ...).
    path : Path
        The PNG to write.
    title : str
        The figure title.

    Returns
    -------
    Path
        ``path``.
    """
    rows = [(f"controller.tau_a{i}", f"tau_a{i}") for i in (1, 2, 3)]
    return _time_figure(runs, rows, "N m", path, title)


def plot_sliding_terms(runs: Mapping[str, Columns], path: Path, title: str) -> Path | None:
    """RAFSMSC's sliding-mode terms eps theta(s) and K s [N] over time (its outputs
    ``eps_term_x/y``, ``k_term_x/y``), one line per run that has them.

    Returns
    -------
    Path or None
        ``path``, or None (nothing written) when no run has the terms.
    """
    having = {k: r for k, r in runs.items() if all(f"controller.{n}" in r for n, _ in SLIDING_TERMS)}
    if not having:
        return None
    rows = [(f"controller.{n}", words[4:]) for n, words in SLIDING_TERMS]
    return _time_figure(having, rows, "N", path, title)


def plot_membership(path: Path) -> Path:
    """The membership functions of s, sdot and the outputs eps and K on the normalised universe
    (triangles of :func:`rapm_cosim.control.fuzzy.rules.membership_params`).

    Returns
    -------
    Path
        ``path``.
    """
    from rapm_cosim.control.fuzzy.rules import OUTPUT_TERMS, S_TERMS, SDOT_TERMS, membership_params

    plt = _plt()
    x = np.linspace(-1.0, 1.0, 801)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for ax, terms, name in zip(axes, (S_TERMS, SDOT_TERMS, OUTPUT_TERMS),
                               ("input s / s_scale", "input sdot / sdot_scale",
                                "outputs eps / eps_scale and K / k_scale")):
        for term, (a, b, c) in zip(terms, membership_params(len(terms))):
            mu = np.clip(np.minimum((x - a) / (b - a), (c - x) / (c - b)), 0.0, 1.0)
            ax.plot(x, mu, lw=1.4)
            ax.text(b, 1.04, term, ha="center", va="bottom", fontsize=9)
        ax.set_ylim(0, 1.22)
        ax.set_ylabel("membership")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("normalised value")
    fig.suptitle("Fuzzy membership functions (section IV)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_surfaces(path: Path) -> Path:
    """The eps and K control surfaces (the shipped tables, Tables 2 and 3 with min-max
    inference and centroid defuzzification) over the normalised (s, sdot) plane.

    Returns
    -------
    Path
        ``path``.
    """
    from rapm_cosim.control.fuzzy.surface import FuzzySurface

    surf = FuzzySurface.default()
    axis = surf.axis
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, table, name in zip(axes, (surf.eps_table, surf.k_table), ("eps_n (Table 2)", "K_n (Table 3)")):
        # tables are indexed [s node, sdot node]: s on x, sdot on y
        cs = ax.contourf(axis, axis, np.asarray(table).T, levels=21, cmap="RdBu_r", vmin=-0.9, vmax=0.9)
        ax.contour(axis, axis, np.asarray(table).T, levels=[0.0], colors="k", linewidths=0.8)
        fig.colorbar(cs, ax=ax, label="normalised output")
        ax.set_xticks([-1.0, -0.5, 0.0, 0.5, 1.0])
        ax.set_yticks([-1.0, -0.5, 0.0, 0.5, 1.0])
        ax.tick_params(labelsize=9)
        ax.set_xlabel("s / s_scale")
        ax.set_ylabel("sdot / sdot_scale")
        ax.set_title(name, fontsize=10)
        ax.set_aspect("equal")
    fig.suptitle("Fuzzy control surfaces (black: output 0)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def run_figures(runs: Mapping[str, Columns], out_dir: Path, scenario: str = "", scale: str = "own") -> list[Path]:
    """Fig. 4, Fig. 5, the torques and (for runs that have them) the sliding terms.

    Parameters
    ----------
    runs : Mapping[str, Mapping[str, numpy.ndarray]]
        Label -> result columns.
    out_dir : Path
        Folder of the PNGs (created).
    scenario : str
        In the titles and file names (``fig4_<scenario>.png``...).
    scale : str
        Fig. 4's magnification and Fig. 5's unit: ``own`` (each run's) or ``shared`` (one
        for all runs); :data:`rapm_cosim.app.plot.SCALES`.

    Returns
    -------
    list[Path]
        The PNGs written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    sfx = _suffix(scenario)
    files = [plot_paths(runs, out_dir / f"fig4{sfx}.png", _title("Desired paths and tracking errors", scenario), scale),
             plot_errors(runs, out_dir / f"fig5{sfx}.png", _title("Tracking and synchronisation errors", scenario),
                         scale),
             plot_torques(runs, out_dir / f"torques{sfx}.png", _title("Actuator torques", scenario))]
    sliding = plot_sliding_terms(runs, out_dir / f"sliding_terms{sfx}.png",
                                 _title("RAFSMSC sliding-mode terms", scenario))
    if sliding is not None:
        files.append(sliding)
    return files


def fuzzy_figures(out_dir: Path) -> list[Path]:
    """``fuzzy_membership.png`` and ``fuzzy_surfaces.png`` in ``out_dir`` (created).

    Returns
    -------
    list[Path]
        The PNGs written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    return [plot_membership(out_dir / "fuzzy_membership.png"), plot_surfaces(out_dir / "fuzzy_surfaces.png")]
