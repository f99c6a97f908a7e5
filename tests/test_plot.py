"""The figures (rapm_cosim.plot): each function writes a real, non-blank PNG of the expected size."""

# one `from rapm_cosim.X import Y` per name, so the imports can be re-pointed with sed
# ruff: noqa: I001

from __future__ import annotations

import struct

import numpy as np
import pytest

from rapm_cosim.app.plot import plot_errors
from rapm_cosim.app.plot import plot_paths
from rapm_cosim.app.api import simulate

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs():
    return {"CTC": simulate("ctc", "offset", stop_time=0.3).results.as_dict(),
            "RAFSMSC": simulate("rafsmsc", "offset", stop_time=0.3).results.as_dict()}


def _png_size(path):
    """(width, height) from the IHDR chunk, the first chunk of every PNG."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    return struct.unpack(">II", data[16:24])


def _distinct_colours(path):
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    return len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)), img.shape


@pytest.mark.parametrize(("func", "size"), [(plot_paths, None), (plot_errors, (1144, 902))])
def test_plot_writes_a_png_of_the_figure_size(tmp_path, runs, func, size):
    """Fig. 5 is 5.2 in per run x 8.2 in at 110 dpi; Fig. 4 (4.6 in per run, cropped to what is
    drawn, at 130 dpi) is about twice as wide as high for two runs."""
    out = tmp_path / f"{func.__name__}.png"
    assert func(runs, out, "a title") == out
    width, height = _png_size(out)
    if size is not None:
        assert (width, height) == size
    else:
        assert 1000 < width < 1300 and 500 < height < 800, (width, height)
    n, shape = _distinct_colours(out)
    assert shape[:2] == (height, width)
    assert n > 10                     # axes, text and one line per run: not a blank canvas


def test_each_run_adds_its_own_panel(tmp_path, runs):
    one, two = tmp_path / "one.png", tmp_path / "two.png"
    plot_paths({"CTC": runs["CTC"]}, one, "t")
    plot_paths(runs, two, "t")
    import matplotlib.image as mpimg

    a, b = mpimg.imread(one), mpimg.imread(two)
    assert b.shape[1] > 1.6 * a.shape[1]  # a second panel beside the first


# one `from rapm_cosim.X import Y` per name (see the top of the file)
from rapm_cosim.app.figures import fuzzy_figures  # noqa: E402
from rapm_cosim.app.figures import run_figures  # noqa: E402
from rapm_cosim.app.plot import magnification  # noqa: E402


def _not_blank(path):
    n, shape = _distinct_colours(path)
    assert n > 10, path            # axes, text and lines: not a blank canvas
    return shape


def test_every_run_figure_is_written_and_not_blank(tmp_path, runs):
    """Fig. 4, Fig. 5, the torques and the sliding terms (the RAFSMSC run has them)."""
    files = run_figures(runs, tmp_path, "offset")
    assert [p.name for p in files] == ["fig4_offset.png", "fig5_offset.png", "torques_offset.png",
                                       "sliding_terms_offset.png"]
    for p in files:
        _not_blank(p)


def test_the_sliding_terms_figure_needs_a_run_that_has_them(tmp_path, runs):
    files = run_figures({"CTC": runs["CTC"]}, tmp_path, "")
    assert [p.name for p in files] == ["fig4.png", "fig5.png", "torques.png"]


def test_fuzzy_figures_are_written_and_not_blank(tmp_path):
    files = fuzzy_figures(tmp_path)
    assert [p.name for p in files] == ["fuzzy_membership.png", "fuzzy_surfaces.png"]
    for p in files:
        _not_blank(p)


def test_fig4_magnifies_a_small_error_and_states_k():
    t = np.linspace(0, 2, 201)
    r = {"time": t, "trajectory.x_d": np.cos(t), "trajectory.y_d": np.sin(t),
         "plant.x": np.cos(t) + 2.9e-4, "plant.y": np.sin(t)}
    assert magnification({"A": r}) == 50.0          # 1-2-5 factor bringing 0.29 mm to <= 15 mm
    big = dict(r, **{"plant.x": np.cos(t) + 0.02})
    assert magnification({"A": big}) == 1.0


def test_the_api_writes_the_figures(tmp_path, runs):
    import rapm_cosim as rc

    files = rc.plot_runs({k: rc.Results(v["time"], {n: a for n, a in v.items() if n != "time"}) for k, v in runs.items()},
                         tmp_path, "x")
    assert len(files) == 4 and all(p.exists() for p in files)
    assert [p.name for p in rc.plot_fuzzy(tmp_path)] == ["fuzzy_membership.png", "fuzzy_surfaces.png"]


# ----------------------------------------------------------------------- every error visible

from rapm_cosim.app.plot import errors_figure  # noqa: E402
from rapm_cosim.app.plot import paths_figure  # noqa: E402
from rapm_cosim.app.plot import scaled_unit  # noqa: E402

#: the least an error may span on the figure to be seen [px]
MIN_PX = 12


@pytest.fixture(scope="module")
def uncertain():
    """CTC's error is about 20 times RAFSMSC's in this scenario: one scale for both hides one."""
    return {"CTC": simulate("ctc", "uncertain", stop_time=2.0).results.as_dict(),
            "RAFSMSC": simulate("rafsmsc", "uncertain", stop_time=2.0).results.as_dict()}


def _px(ax, x, y):
    return ax.transData.transform(np.column_stack([x, y]))


def test_fig4_shows_every_runs_error_over_a_dozen_pixels(uncertain):
    """On the rendered figure (Agg), the magnified path of each run departs from the desired
    path by at least MIN_PX pixels somewhere, with the k its panel states."""
    plt = pytest.importorskip("matplotlib.pyplot")
    fig = paths_figure(uncertain, "t")
    fig.canvas.draw()
    try:
        for ax, (label, r) in zip(fig.axes, uncertain.items()):
            [line] = [ln for ln in ax.get_lines() if ln.get_label().startswith("error x ")]
            k = float(line.get_label().split()[2].rstrip(","))
            assert f"{label}: desired + {k:g} x error" == ax.get_title()
            keep = r["time"] >= 0.5
            drawn = _px(ax, *line.get_data())
            desired = _px(ax, r["trajectory.x_d"][keep], r["trajectory.y_d"][keep])
            gap = np.hypot(*(drawn - desired).T)
            assert gap.max() >= MIN_PX, (label, k, gap.max())
            assert np.allclose(line.get_data()[0], r["trajectory.x_d"][keep] + k * (r["plant.x"] - r["trajectory.x_d"])[keep])
    finally:
        plt.close(fig)


def test_fig5_shows_every_runs_errors_over_a_third_of_their_panel(uncertain):
    plt = pytest.importorskip("matplotlib.pyplot")
    fig = errors_figure(uncertain, "t")
    fig.canvas.draw()
    try:
        assert len(fig.axes) == 4 * len(uncertain)
        for ax in fig.axes:
            [line] = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
            y = _px(ax, *line.get_data())[:, 1]
            height = ax.get_window_extent().height
            assert y.max() - y.min() >= max(MIN_PX, height / 3), (ax.get_title(), y.max() - y.min(), height)
        units = {ax.get_ylabel() for ax in fig.axes}
        assert units == {"[mm]", "[µm]"}  # CTC's errors in mm, RAFSMSC's in µm
    finally:
        plt.close(fig)


def test_units_are_scaled_to_the_values():
    assert scaled_unit(np.array([0.0, 8e-7])) == (1e6, "µm")
    assert scaled_unit(np.array([-3e-4, 1e-5])) == (1e3, "mm")
    assert scaled_unit(np.array([np.nan, 2.0]), "N") == (1.0, "N")
