"""Tests of rapm_cosim.control.fuzzy.surface: the section IV fuzzy system (Tables 2 and 3) and its control surface.

No test builds a full table through ControlSystemSimulation (about 2.5 minutes):
the shipped 129 x 129 table was built that way, and the vectorised builder is
shown equal to ControlSystemSimulation.compute() on random points and to the
shipped table at every node.
"""

from __future__ import annotations

import ast
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.app.cli import main
from rapm_cosim.common.errors import InputError, ParameterError
from rapm_cosim.control.fuzzy import builder, rules
from rapm_cosim.control.fuzzy import surface as fsurface
from rapm_cosim.control.fuzzy.surface import FuzzyGains, FuzzyScaling, FuzzySurface, StaleSurfaceError
from rapm_cosim.control.rafsmsc import RafsmscGains

N = rules.DEFAULT_GRID_SIZE
RANGE = 2.0  # width of the normalised universe [-1, 1]

# Worst-case bilinear error of the 129 x 129 table against the exact inference,
# measured with the vectorised builder (equal to compute() to ~1e-16) on a 4x refined
# grid (513 x 513 nodes) plus 301 x 301 patches around the worst cells:
#   eps: 0.01623 at (s, sdot) = (0.9928, -0.0144)  -> 0.0081 of the range
#   K:   0.01184 at (s, sdot) = (0.9928,  0.9856)  -> 0.0059 of the range
# (near the edge s = 1 the surface is steep, about 4 per unit, and kinked along the
# min() lines of vanishing memberships, which bilinear cells cannot follow). On 200
# uniform random points it is only about 0.0023 / 0.0040 absolute. The bounds sit a
# bit above the worst case, so they hold whatever the random points, and within the
# 0.01 (eps) / 0.02 (K) of the range that model-notes section 3 leads one to expect.
EPS_ERR_BOUND = 0.009 * RANGE
K_ERR_BOUND = 0.0065 * RANGE


@pytest.fixture(scope="module")
def surface() -> fsurface.FuzzySurface:
    return fsurface.FuzzySurface.default()


@pytest.fixture(scope="module")
def exact() -> builder.ExactFuzzySystem:
    return builder.ExactFuzzySystem()


@pytest.fixture(scope="module")
def random_points() -> np.ndarray:
    rng = np.random.default_rng(20240611)
    return rng.uniform(-1.0, 1.0, size=(256, 2))


@pytest.fixture(scope="module")
def exact_at_random(exact: builder.ExactFuzzySystem, random_points: np.ndarray) -> np.ndarray:
    """ControlSystemSimulation.compute() at the random points (about 7 ms each)."""
    return np.array([exact.exact_inference(s, d) for s, d in random_points])


def peak_index(value: float) -> int:
    return round((value + 1.0) * (N - 1) / 2.0)


# ------------------------------------------------------- exactness of the builders

def test_vectorised_inference_equals_control_system_simulation(random_points, exact_at_random):
    eps, k = builder.vectorised_inference(random_points[:, 0], random_points[:, 1])
    assert np.max(np.abs(eps - exact_at_random[:, 0])) <= 1e-9
    assert np.max(np.abs(k - exact_at_random[:, 1])) <= 1e-9


def test_vectorised_inference_clips_like_the_simulation(exact):
    pts = [(-3.0, 0.2), (1.7, -5.0), (0.3, 2.5), (-1.2, -1.2)]
    eps, k = builder.vectorised_inference([p[0] for p in pts], [p[1] for p in pts])
    for (s, d), e_v, k_v in zip(pts, eps, k):
        e_x, k_x = exact.exact_inference(s, d)
        assert e_v == pytest.approx(e_x, abs=1e-9)
        assert k_v == pytest.approx(k_x, abs=1e-9)
        assert (e_x, k_x) == exact.exact_inference(max(-1.0, min(1.0, s)), max(-1.0, min(1.0, d)))


def test_shipped_table_equals_vectorised_build(surface):
    # The shipped table was computed node by node with ControlSystemSimulation.compute().
    eps, k = builder.build_tables(N, "vectorised")
    assert np.max(np.abs(eps - surface.eps_table)) <= 1e-12
    assert np.max(np.abs(k - surface.k_table)) <= 1e-12


def test_shipped_table_equals_simulation_at_sample_nodes(surface, exact):
    axis = surface.axis
    rng = np.random.default_rng(7)
    for i, j in rng.integers(0, N, size=(20, 2)):
        e_x, k_x = exact.exact_inference(axis[i], axis[j])
        assert surface.eps_table[i, j] == pytest.approx(e_x, abs=1e-9)
        assert surface.k_table[i, j] == pytest.approx(k_x, abs=1e-9)


def test_each_exact_system_has_its_own_state():
    a, b = builder.ExactFuzzySystem(), builder.ExactFuzzySystem()
    alone = [builder.ExactFuzzySystem().exact_inference(0.3, -0.4),
             builder.ExactFuzzySystem().exact_inference(-0.8, 0.9)]
    interleaved = [a.exact_inference(0.3, -0.4), b.exact_inference(-0.8, 0.9)]
    assert interleaved == alone
    assert a.exact_inference(0.3, -0.4) == alone[0]  # again, after b computed


# ------------------------------------------------------- (a) interpolation error

def test_interpolation_error_against_simulation_is_bounded(surface, random_points, exact_at_random):
    interp = np.array([surface.evaluate(s, d) for s, d in random_points])
    err = np.abs(interp - exact_at_random).max(axis=0)
    assert err[0] <= EPS_ERR_BOUND, err
    assert err[1] <= K_ERR_BOUND, err


def test_interpolation_error_bounded_in_the_worst_cells(surface):
    # Dense patches where the measured error peaks (vectorised = exact inference).
    for (s0, s1), (d0, d1) in (((0.96, 1.0), (-0.06, 0.0)), ((0.96, 1.0), (0.94, 1.0))):
        s, d = np.meshgrid(np.linspace(s0, s1, 41), np.linspace(d0, d1, 41), indexing="ij")
        eps, k = builder.vectorised_inference(s, d)
        interp = np.array([surface.evaluate(a, b) for a, b in zip(s.ravel(), d.ravel())])
        assert np.abs(interp[:, 0] - eps.ravel()).max() <= EPS_ERR_BOUND
        assert np.abs(interp[:, 1] - k.ravel()).max() <= K_ERR_BOUND


def test_outputs_stay_within_output_limit(surface, exact_at_random):
    assert np.abs(surface.eps_table).max() == pytest.approx(rules.OUTPUT_LIMIT, abs=1e-12)
    assert np.abs(surface.k_table).max() == pytest.approx(rules.OUTPUT_LIMIT, abs=1e-12)
    assert np.abs(exact_at_random).max() <= rules.OUTPUT_LIMIT + 1e-12
    assert rules.OUTPUT_LIMIT < 0.89


# ------------------------------------------------------- (b) grid nodes

def test_interpolation_is_exact_at_every_node(surface):
    axis = surface.axis
    eps = np.array([[surface.evaluate(s, d)[0] for d in axis] for s in axis])
    k = np.array([[surface.evaluate(s, d)[1] for d in axis] for s in axis])
    assert np.array_equal(eps, surface.eps_table)
    assert np.array_equal(k, surface.k_table)


def test_grid_contains_every_membership_peak(surface):
    axis = list(surface.axis)
    for n_terms in (len(rules.S_TERMS), len(rules.SDOT_TERMS)):
        for _, peak, _ in rules.membership_params(n_terms):
            assert peak in axis


def test_bilinear_interpolation_reproduces_a_bilinear_function():
    axis = rules.grid_axis(17)
    s, d = np.meshgrid(axis, axis, indexing="ij")
    surf = fsurface.FuzzySurface(0.1 + 0.3 * s - 0.2 * d + 0.4 * s * d, -0.5 * s + 0.25 * d)
    rng = np.random.default_rng(3)
    for a, b in rng.uniform(-1, 1, size=(200, 2)):
        e, k = surf.evaluate(a, b)
        assert e == pytest.approx(0.1 + 0.3 * a - 0.2 * b + 0.4 * a * b, abs=1e-12)
        assert k == pytest.approx(-0.5 * a + 0.25 * b, abs=1e-12)


def test_evaluate_matches_scipy_regular_grid_interpolator(surface):
    from scipy.interpolate import RegularGridInterpolator

    axis = surface.axis
    rgi = RegularGridInterpolator((axis, axis), np.stack([surface.eps_table, surface.k_table], -1))
    pts = np.random.default_rng(5).uniform(-1, 1, size=(300, 2))
    ref = rgi(pts)
    ours = np.array([surface.evaluate(a, b) for a, b in pts])
    assert np.abs(ours - ref).max() <= 1e-12


def test_evaluate_clips_inputs_and_returns_floats(surface):
    assert surface.evaluate(5.0, -7.0) == surface.evaluate(1.0, -1.0)
    assert surface.evaluate(-math.inf, math.inf) == surface.evaluate(-1.0, 1.0)
    e, k = surface.evaluate(0.123, -0.456)
    assert type(e) is float and type(k) is float


@pytest.mark.parametrize("args", [(math.nan, 0.0), (0.0, math.nan)])
def test_evaluate_rejects_nan(surface, args):
    with pytest.raises(InputError, match=r"^(s|sdot)_n = nan is not a number$"):
        surface.evaluate(*args)


# ------------------------------------------------------- (c) the rules at the peaks

@pytest.mark.parametrize("i_row", range(3))
@pytest.mark.parametrize("j_col", range(5))
def test_rule_tables_at_membership_peaks(surface, i_row, j_col):
    # At a cell centre (sdot peak, s peak) exactly one rule fires, fully: the output
    # is the centroid of its consequent term (Table 2 for eps, Table 3 for K).
    centroid = rules.term_centroids()
    s_peak = rules.membership_params(5)[j_col][1]
    d_peak = rules.membership_params(3)[i_row][1]
    e, k = surface.evaluate(s_peak, d_peak)
    assert e == pytest.approx(centroid[rules.EPS_RULES[i_row][j_col]], abs=1e-12)
    assert k == pytest.approx(centroid[rules.K_RULES[i_row][j_col]], abs=1e-12)


def test_rule_tables_are_the_papers():
    assert rules.EPS_RULES == (("NB", "NS", "Z", "PS", "PB"),
                            ("NS", "Z", "PS", "PB", "PB"),
                            ("NS", "Z", "PS", "PB", "PB"))
    assert rules.K_RULES == (("NB", "NM", "NS", "Z", "PS"),
                          ("NB", "NM", "NS", "Z", "PM"),
                          ("NM", "NS", "Z", "PS", "PB"))


def test_term_centroids():
    c = rules.term_centroids()
    assert c["NB"] == pytest.approx(-8 / 9) and c["PB"] == pytest.approx(8 / 9)
    assert c["NM"] == pytest.approx(-2 / 3) and c["NS"] == pytest.approx(-1 / 3)
    assert c["Z"] == 0.0
    for neg, pos in (("NB", "PB"), ("NM", "PM"), ("NS", "PS")):
        assert c[neg] == -c[pos]


def test_corner_and_centre_values(surface, exact):
    # s NB, sdot N: both outputs NB, i.e. at the negative end (-8/9).
    e, k = exact.exact_inference(-1.0, -1.0)
    assert e == pytest.approx(-rules.OUTPUT_LIMIT, abs=1e-12)
    assert k == pytest.approx(-rules.OUTPUT_LIMIT, abs=1e-12)
    # s Z, sdot Z: Table 2 says eps PS, Table 3 says K NS. Each output alone is NOT
    # ~0 at the origin (+-1/3); their sum, the control contribution, is 0.
    e, k = exact.exact_inference(0.0, 0.0)
    assert e == pytest.approx(1 / 3, abs=1e-12)
    assert k == pytest.approx(-1 / 3, abs=1e-12)
    assert e + k == pytest.approx(0.0, abs=1e-12)
    assert sum(surface.evaluate(0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)


# ------------------------------------------------------- (d) monotonicity

def test_sum_is_nondecreasing_in_s_on_the_table(surface):
    # Non-decreasing node rows make the bilinear interpolant non-decreasing in s at
    # every sdot (it is a convex combination of two such rows): nodes suffice.
    steps = np.diff(surface.eps_table + surface.k_table, axis=0)
    assert steps.min() >= 0.0  # measured min step 0.0036


def test_sum_is_nondecreasing_in_s_exact_and_interpolated(surface):
    s = np.linspace(-1.0, 1.0, 1001)
    for d in np.linspace(-1.0, 1.0, 13):
        eps, k = builder.vectorised_inference(s, d)
        assert np.diff(eps + k).min() >= -1e-12, d  # measured min step 0.00085 at 1/256
        interp = [sum(surface.evaluate(x, d)) for x in s]
        assert np.diff(interp).min() >= -1e-12, d


def test_k_alone_is_nondecreasing_in_s_but_eps_alone_is_not(surface):
    assert np.diff(surface.k_table, axis=0).min() >= 0.0
    # eps dips where Table 2 repeats PB (columns PS, PB of rows Z and P): the PB cut
    # falls from 1 to 0.5 between the peaks and the clipped centroid moves left.
    assert np.diff(surface.eps_table, axis=0).min() < -1e-3


def test_sum_is_not_monotone_in_sdot(surface):
    # Not required by the tables and not true: for sdot in [0, 0.75] eps + K dips
    # slightly as sdot grows (measured max drop 0.009 of a unit, worst near s = -0.75,
    # sdot = 0.5). This documents the measured behaviour of Tables 2 and 3 as given.
    total = surface.eps_table + surface.k_table
    drop = (np.maximum.accumulate(total, axis=1) - total).max()
    assert 1e-3 < drop < 0.01


# ------------------------------------------------------- (e) symmetries and signs

def test_eps_symmetric_about_sdot_half(surface):
    # Rows Z and P of Table 2 are equal: on sdot in [0, 1] eps(s, sdot) = eps(s, 1 - sdot).
    t = surface.eps_table
    half = peak_index(0.0)
    assert np.abs(t[:, half:] - t[:, half:][:, ::-1]).max() <= 1e-12


def test_k_symmetric_about_sdot_minus_half_for_s_up_to_ps(surface):
    # Rows N and Z of Table 3 differ only in column PB: for s <= 0.5 (mu_PB = 0) and
    # sdot in [-1, 0], K(s, sdot) = K(s, -1 - sdot).
    t = surface.k_table[: peak_index(0.5) + 1, : peak_index(0.0) + 1]
    assert np.abs(t - t[:, ::-1]).max() <= 1e-12
    # ...and not beyond s = 0.5, where column PB (PS vs PM) matters.
    tb = surface.k_table[peak_index(0.5) + 1:, : peak_index(0.0) + 1]
    assert not np.allclose(tb, tb[:, ::-1])


def test_eps_odd_in_s_at_sdot_negative(surface):
    # Row N of Table 2 (NB NS Z PS PB) is antisymmetric and the output terms are.
    col = surface.eps_table[:, 0]
    assert np.abs(col + col[::-1]).max() <= 1e-12


def test_eps_at_s_pb_is_even_in_sdot(surface):
    # Column PB of Table 2 is PB in every row: the cut is max(mu_sdot), even in sdot.
    row = surface.eps_table[-1, :]
    assert np.abs(row - row[::-1]).max() <= 1e-12
    assert row.min() > 0.8


def test_system_is_not_odd_symmetric(surface):
    # The tables are not antisymmetric under (s, sdot) -> (-s, -sdot) (e.g. eps at
    # (NS, N) is NS but at (PS, P) it is PB): no such symmetry may be assumed.
    e = surface.eps_table
    assert np.abs(e + e[::-1, ::-1]).max() > 0.1


_SIGN_CHECKS = {
    "<0": lambda v: v.max() < 0.0,
    "<=0": lambda v: v.max() <= 1e-12,
    ">=0": lambda v: v.min() >= -1e-12,
    ">0": lambda v: v.min() > 0.0,
}


@pytest.mark.parametrize("s, eps_sign, k_sign", [
    (-1.0, "<0", "<0"),    # column NB: eps NB NS NS, K NB NB NM
    (-0.5, "<=0", "<0"),   # column NS: eps NS Z Z,   K NM NM NS
    (0.0, ">=0", "<=0"),   # column Z:  eps Z PS PS,  K NS NS Z
    (0.5, ">0", ">=0"),    # column PS: eps PS PB PB, K Z Z PS
    (1.0, ">0", ">0"),     # column PB: eps PB PB PB, K PS PM PB
])
def test_signs_along_each_s_peak(surface, s, eps_sign, k_sign):
    # On s = a peak only that column of Tables 2 and 3 fires; a centroid of terms of
    # one sign (or Z) has that sign, for every sdot.
    i = peak_index(s)
    assert _SIGN_CHECKS[eps_sign](surface.eps_table[i])
    assert _SIGN_CHECKS[k_sign](surface.k_table[i])


# ------------------------------------------------------- (f) fingerprint

def test_shipped_table_fingerprint_is_current(surface):
    assert surface.fingerprint == rules.surface_fingerprint(N)
    assert fsurface.shipped_surface_path(N).is_file()


def test_fingerprint_depends_on_rules_and_grid():
    base = rules.surface_fingerprint(N)
    assert rules.surface_fingerprint(N) == base
    assert rules.surface_fingerprint(65) != base
    eps = [list(r) for r in rules.EPS_RULES]
    eps[1][0] = "NB"
    assert rules.surface_fingerprint(N, eps_rules=eps) != base
    k = [list(r) for r in rules.K_RULES]
    k[2][4] = "PM"
    assert rules.surface_fingerprint(N, k_rules=k) != base


def test_save_and_load_round_trip(tmp_path):
    surf = builder.build_surface(17)
    path = tmp_path / "surface.npz"
    surf.save(path, {"note": "test"})
    back = fsurface.FuzzySurface.from_file(path)
    assert back.fingerprint == surf.fingerprint == rules.surface_fingerprint(17)
    assert np.array_equal(back.eps_table, surf.eps_table)
    assert back.evaluate(0.3, -0.2) == surf.evaluate(0.3, -0.2)


def _rewrite(path: Path, **changes: object) -> None:
    with np.load(path, allow_pickle=False) as data:
        entries = {name: data[name] for name in data.files}
    for name, value in changes.items():
        if value is None:
            del entries[name]
        else:
            entries[name] = np.asarray(value)
    np.savez_compressed(path, **entries)


def test_stale_fingerprint_is_detected(tmp_path):
    path = tmp_path / "surface.npz"
    builder.build_surface(17).save(path)
    # A table built from other rules carries their fingerprint: refused.
    eps = [list(r) for r in rules.EPS_RULES]
    eps[0][2] = "NS"
    _rewrite(path, fingerprint=rules.surface_fingerprint(17, eps_rules=eps))
    with pytest.raises(fsurface.StaleSurfaceError, match=r"^fingerprint = '[0-9a-f]+' is invalid: expected [0-9a-f]+") as info:
        fsurface.FuzzySurface.from_file(path)
    assert info.value.field == "fingerprint"
    assert "regenerate" in str(info.value)
    assert isinstance(info.value, ParameterError)


def test_grid_size_tampering_is_detected(tmp_path):
    path = tmp_path / "surface.npz"
    builder.build_surface(17).save(path)
    _rewrite(path, grid_size=21)  # fingerprint no longer matches the stated grid
    with pytest.raises(fsurface.StaleSurfaceError, match=r"^fingerprint = '[0-9a-f]+' is invalid: expected [0-9a-f]+"):
        fsurface.FuzzySurface.from_file(path)


def test_missing_entry_is_detected(tmp_path):
    path = tmp_path / "surface.npz"
    builder.build_surface(17).save(path)
    _rewrite(path, fingerprint=None)
    with pytest.raises(fsurface.StaleSurfaceError, match=r"surface\.npz: entry = 'fingerprint is not a file in the archive' is invalid"):
        fsurface.FuzzySurface.from_file(path)


def test_cli_regenerate_and_check(tmp_path, capsys):
    path = tmp_path / "s.npz"
    assert main(["fuzzy-table", "--regenerate", "--grid-size", "17", "--output", str(path)]) == 0
    assert main(["fuzzy-table", "--check", "--output", str(path)]) == 0
    assert "fingerprint ok" in capsys.readouterr().out


# ------------------------------------------------------- (g) validation, scaling, API

@pytest.mark.parametrize("field", ["s_scale", "sdot_scale", "eps_scale", "k_scale"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "1.0", True, None])
def test_scaling_validation_names_the_field(field, bad):
    with pytest.raises(ParameterError, match=f"^{field} = .* is invalid: expected a (positive real number|finite number > 0)$") as info:
        fsurface.FuzzyScaling(**{field: bad})
    assert info.value.field == field
    assert field in str(info.value)


@pytest.mark.parametrize("bad", [4, 128, 130, 129.0, True, "129"])
def test_grid_size_validation(bad):
    with pytest.raises(ParameterError, match=r"^grid_size = .* is invalid: expected an integer n >= 5 with \(n - 1\) divisible by 4") as info:
        rules.grid_axis(bad)
    assert info.value.field == "grid_size"


def test_default_scaling_is_the_controllers():
    sc = fsurface.FuzzyScaling()
    assert (sc.s_scale, sc.sdot_scale, sc.eps_scale, sc.k_scale) == (0.01, 10.0, 5.0, 5.0)
    assert RafsmscGains().fuzzy_scaling == sc


def test_fuzzy_gains_scale_and_clip(surface):
    sc = fsurface.FuzzyScaling(s_scale=0.1, sdot_scale=2.0, eps_scale=3.0, k_scale=7.0)
    gains = fsurface.FuzzyGains(sc, surface)
    e_n, k_n = surface.evaluate(0.04 / 0.1, -0.5 / 2.0)
    e, k = gains.evaluate(0.04, -0.5)
    assert e == pytest.approx(3.0 * e_n, rel=1e-15)
    assert k == pytest.approx(7.0 * k_n, rel=1e-15)
    assert gains.evaluate(10.0, 10.0) == pytest.approx((3.0 * rules.OUTPUT_LIMIT,
                                                        7.0 * rules.OUTPUT_LIMIT))
    assert gains.evaluate(-10.0, -10.0) == pytest.approx((-3.0 * rules.OUTPUT_LIMIT,
                                                          -7.0 * rules.OUTPUT_LIMIT))


def test_fuzzy_gains_is_stateless_and_serves_both_axes():
    gains = fsurface.FuzzyGains()
    x1 = gains.evaluate(0.01, 0.2)
    gains.evaluate(-0.03, -0.7)  # the other axis
    assert gains.evaluate(0.01, 0.2) == x1
    assert gains.surface is fsurface.FuzzySurface.default()


def test_fuzzy_gains_sum_has_the_sign_of_s_at_zero_sdot_with_equal_scales():
    gains = fsurface.FuzzyGains(fsurface.FuzzyScaling(eps_scale=10.0, k_scale=10.0))
    for s in (-0.2, -0.05, -0.01, -1e-4, 1e-4, 0.01, 0.05, 0.2):
        assert math.copysign(1.0, sum(gains.evaluate(s, 0.0))) == math.copysign(1.0, s)


def test_fuzzy_gains_offset_at_origin_with_unequal_scales():
    # Tables 2 and 3 give eps PS and K NS at (Z, Z): eps_n = 1/3, k_n = -1/3. In
    # physical units the sum at s = sdot = 0 is (eps_scale - k_scale) / 3, not 0,
    # unless eps_scale == k_scale.
    sc = fsurface.FuzzyScaling(eps_scale=5.0, k_scale=20.0)
    e, k = fsurface.FuzzyGains(sc).evaluate(0.0, 0.0)
    assert e == pytest.approx(sc.eps_scale / 3, abs=1e-12)
    assert k == pytest.approx(-sc.k_scale / 3, abs=1e-12)
    assert e + k == pytest.approx((sc.eps_scale - sc.k_scale) / 3, abs=1e-12)


@pytest.mark.parametrize("ratio, monotone", [(0.25, True), (1.0, True), (2.0, True), (2.5, False)])
def test_weighted_sum_monotone_in_s_only_for_moderate_eps_weight(surface, ratio, monotone):
    # k_n is non-decreasing in s, eps_n is not: eps_scale eps_n + k_scale k_n is
    # non-decreasing in s while eps_scale / k_scale <= 2.15 at the table nodes
    # (2.08 for the exact inference on a 513 x 513 grid).
    steps = np.diff(ratio * surface.eps_table + surface.k_table, axis=0)
    assert (steps.min() >= 0.0) == monotone


def test_fuzzy_gains_rejects_bad_arguments():
    with pytest.raises(ParameterError, match=r"^scaling = .* is invalid: expected a FuzzyScaling$") as info:
        fsurface.FuzzyGains(scaling=(0.05, 1.0, 5.0, 20.0))
    assert info.value.field == "scaling"
    with pytest.raises(ParameterError, match=r"^surface = 'table' is invalid: expected a FuzzySurface$") as info:
        fsurface.FuzzyGains(surface="table")
    assert info.value.field == "surface"


def test_surface_constructor_validation():
    with pytest.raises(ParameterError, match=r"^eps_table = \(3, 4\) is invalid: expected a square \(n, n\) array$"):
        fsurface.FuzzySurface(np.zeros((3, 4)), np.zeros((3, 4)))
    with pytest.raises(ParameterError, match=r"^k_table = \(9, 9\) is invalid: expected shape \(17, 17\) like eps_table$"):
        fsurface.FuzzySurface(np.zeros((17, 17)), np.zeros((9, 9)))
    bad = np.zeros((17, 17))
    bad[3, 4] = math.nan
    with pytest.raises(ParameterError, match=r"^eps_table = 'non-finite entries' is invalid: expected finite values$"):
        fsurface.FuzzySurface(bad, np.zeros((17, 17)))


# ------------------------------------------------------- FMU constraints

@pytest.mark.parametrize("module", [rules, builder, fsurface])
def test_module_imports_only_allowed_packages(module):
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    allowed = {"numpy", "scipy", "skfuzzy"} | set(sys.stdlib_module_names)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = [node.module or ""]
        else:
            continue
        for name in names:
            if name.startswith("rapm_cosim."):
                assert name.startswith(("rapm_cosim.common.", "rapm_cosim.control.fuzzy.")), name
            else:
                assert name.split(".")[0] in allowed, name


def test_run_time_path_does_not_import_skfuzzy(run_process):
    code = ("import sys, rapm_cosim.control.fuzzy.surface as f; g = f.FuzzyGains(); g.evaluate(0.01, 0.1); "
            "print('skfuzzy' in sys.modules, 'networkx' in sys.modules)")
    out = run_process([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ------------------------------------------------------------------ mutation-run survivors
# Written for the survivors of the mutmut run (docs/testing.md; until now in tests/test_mutants_control.py),
# each against an independent expectation (exact messages, unequal or asymmetric values).

def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


def test_check_rules_messages():
    bad_rows = (("Z",) * 5,) * 2
    with pytest.raises(ParameterError, match=_exact(f"eps_rules = {bad_rows!r} is invalid: expected 3 rows of 5 terms")):
        rules.surface_fingerprint(17, eps_rules=bad_rows)
    short = (("Z",) * 5, ("Z",) * 5, ("Z",) * 4)
    with pytest.raises(ParameterError, match=r"^k_rules = .* is invalid: expected 3 rows of 5 terms$"):
        rules.surface_fingerprint(17, k_rules=short)
    unknown = (("Z",) * 5, ("Z", "Z", "XL", "Z", "Z"), ("Z",) * 5)
    with pytest.raises(ParameterError, match=_exact("k_rules = 'XL' is invalid: expected one of NB NM NS Z PS PM PB")):
        rules.surface_fingerprint(17, k_rules=unknown)
    assert rules.check_rules("x", [list(r) for r in rules.EPS_RULES]) == rules.EPS_RULES


def _tables(n=17):
    axis = rules.grid_axis(n)
    return np.add.outer(axis, 0.5 * axis), np.subtract.outer(axis, axis)


def test_surface_tables_are_read_only_floats_with_a_fingerprint():
    eps, k = _tables()
    surf = FuzzySurface(eps.astype(int), k.astype(int))
    assert surf.eps_table.dtype == float and surf.k_table.dtype == float
    for t in (surf.eps_table, surf.k_table):
        with pytest.raises(ValueError, match="read-only"):
            t[0, 0] = 1.0
    assert surf.fingerprint == rules.surface_fingerprint(17)
    assert FuzzySurface(eps, k, "given").fingerprint == "given"
    bad = k.copy()
    bad[2, 3] = math.inf
    with pytest.raises(ParameterError, match=_exact("k_table = 'non-finite entries' is invalid: expected finite values")):
        FuzzySurface(eps, bad)


def test_save_writes_the_documented_entries(tmp_path):
    eps, k = _tables()
    surf = FuzzySurface(eps, k)
    path = tmp_path / "t.npz"
    surf.save(path, meta={"b": 1, "a": 2})
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) == {"eps", "k", "axis", "grid_size", "fingerprint", "meta"}
        assert str(data["meta"]) == '{"a": 2, "b": 1}'
        assert str(data["fingerprint"]) == rules.surface_fingerprint(17)
        assert int(data["grid_size"]) == 17
        np.testing.assert_array_equal(data["axis"], rules.grid_axis(17))
    back = FuzzySurface.from_file(path)
    np.testing.assert_array_equal(back.eps_table, eps)
    np.testing.assert_array_equal(back.k_table, k)
    assert back.fingerprint == surf.fingerprint
    surf.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert str(data["meta"]) == "{}"


def _write(path, **entries):
    eps, k = _tables()
    full = {"eps": eps, "k": k, "axis": rules.grid_axis(17), "grid_size": np.array(17),
            "fingerprint": np.array(rules.surface_fingerprint(17)), "meta": np.array("{}")}
    full.update(entries)
    np.savez(path, **{key: v for key, v in full.items() if v is not None})


def test_from_file_refuses_malformed_tables(tmp_path):
    path = tmp_path / "t.npz"
    _write(path, k=None)
    with pytest.raises(StaleSurfaceError, match=_exact(f"{path}: entry = 'k is not a file in the archive' is invalid: expected present")):
        FuzzySurface.from_file(path)
    eps, k = _tables()
    _write(path, k=k[:9, :9])
    with pytest.raises(StaleSurfaceError, match=_exact(
            "table shape = ((17, 17), (9, 9)) is invalid: expected (17, 17)")):
        FuzzySurface.from_file(path)
    _write(path, axis=np.linspace(-1.0, 1.0, 17) ** 3)
    with pytest.raises(StaleSurfaceError, match=_exact(
            "axis = 'different nodes' is invalid: expected grid_axis(17)")):
        FuzzySurface.from_file(path)
    # an object array would need pickle: the loader never unpickles
    _write(path, eps=np.array([[float(v) for v in row] for row in eps], dtype=object))
    with pytest.raises(ValueError, match="allow_pickle"):
        FuzzySurface.from_file(path)


def test_fuzzy_gains_keep_their_scaling_and_name_a_bad_one():
    sc = FuzzyScaling(eps_scale=2.0)
    assert FuzzyGains(sc).scaling is sc
    with pytest.raises(ParameterError, match=_exact("scaling = 1.0 is invalid: expected a FuzzyScaling")):
        FuzzyGains(1.0)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=_exact("surface = 'table' is invalid: expected a FuzzySurface")):
        FuzzyGains(sc, "table")  # type: ignore[arg-type]


GRID_RULE = ("an integer n >= 5 with (n - 1) divisible by 4, so that the grid contains "
             "every membership peak of s (step 0.5) and sdot (step 1)")


@pytest.mark.parametrize("bad", [1, 3, 6, 7, 8, True, 9.0, np.float64(9.0)])
def test_grid_size_needs_four_intervals_per_unit_and_at_least_5_nodes(bad):
    with pytest.raises(ParameterError, match=_exact(f"grid_size = {bad!r} is invalid: expected {GRID_RULE}")):
        rules.check_grid_size(bad)


def test_smallest_grid_has_5_nodes():
    """n = 5: nodes -1, -0.5, 0, 0.5, 1, every peak of s (step 0.5) and of sdot (step 1)."""
    assert rules.check_grid_size(5) == 5 and rules.check_grid_size(np.int64(9)) == 9
    np.testing.assert_array_equal(rules.grid_axis(5), [-1.0, -0.5, 0.0, 0.5, 1.0])
    eps, k = np.arange(25.0).reshape(5, 5), -np.arange(25.0).reshape(5, 5)
    surf = FuzzySurface(eps, k)
    assert surf.grid_size == 5 and surf.evaluate(0.5, -1.0) == (15.0, -15.0)


@pytest.mark.parametrize(("s_n", "sdot_n", "clipped"), [
    (-1.5, 0.25, (-1.0, 0.25)), (0.25, -1.5, (0.25, -1.0)), (1.7, -3.0, (1.0, -1.0)),
    (-2.5, 2.5, (-1.0, 1.0)),
])
def test_surface_clips_each_input_to_the_unit_interval(s_n, sdot_n, clipped):
    """Outside [-1, 1] an input is clipped: the value is the edge value, from a bilinear table
    f = 3 s + 2 sdot + s sdot that the interpolation reproduces exactly."""
    axis = rules.grid_axis(17)
    s, sd = np.meshgrid(axis, axis, indexing="ij")
    surf = FuzzySurface(3.0 * s + 2.0 * sd + s * sd, -s)
    cs, cd = clipped
    eps, k = surf.evaluate(s_n, sdot_n)
    assert eps == pytest.approx(3.0 * cs + 2.0 * cd + cs * cd, abs=1e-14)
    assert k == pytest.approx(-cs, abs=1e-14)
