"""Tests written for the survivors of a mutmut run over rapm_cosim/control (docs/testing.md).

What they pin down, each against an independent expectation:

- the gain objects normalise what they are given (sequences to tuples of Python floats,
  numpy scalars to floats) and name the field of a bad value in the documented
  ParameterError format ("field = value is invalid: expected ...");
- the flat (FMU) gain names round-trip with every gain different, so a swapped index
  or a dropped keyword shows up (the defaults are symmetric per axis);
- the robust term's factor with no boundary layer at Y^T s = 0, the sample period the
  paper uses (1 kHz), the fuzzy scaling reaching the controller, the y-axis
  diagnostics recomputed from eq. 23;
- the control-surface table's file format: what ``save`` writes, what ``from_file``
  refuses (each with its message), and that tables are read-only floats.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control import registry
from rapm_cosim.control.ctc import ComputedTorqueController, CtcGains
from rapm_cosim.control.flat_gains import (
    ctc_gains_from_flat,
    ctc_gains_to_flat,
    rafsmsc_gains_from_flat,
    rafsmsc_gains_to_flat,
)
from rapm_cosim.control.fuzzy import rules
from rapm_cosim.control.fuzzy.surface import FuzzyGains, FuzzyScaling, FuzzySurface, StaleSurfaceError
from rapm_cosim.control.rafsmsc import RafsmscController, RafsmscGains, robust_scale
from rapm_cosim.model.trajectory import RoseCurve


def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


# --------------------------------------------------------------- gain objects

def test_ctc_gains_are_normalised():
    g = CtcGains(kp=[np.float32(1.5), 2], kd=np.array([3.0, 4.0]), tau_max=np.int64(7))
    assert g.kp == (1.5, 2.0) and g.kd == (3.0, 4.0) and g.tau_max == 7.0
    assert type(g.kp) is tuple and type(g.kd) is tuple and type(g.tau_max) is float
    assert all(type(v) is float for v in g.kp + g.kd)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"kp": (0.0, 1.0)}, "kp = (0.0, 1.0) is invalid: expected 2 numbers > 0"),
    ({"kd": (1.0, -1.0)}, "kd = (1.0, -1.0) is invalid: expected 2 numbers > 0"),
    ({"kd": (0.0, 1.0)}, "kd = (0.0, 1.0) is invalid: expected 2 numbers > 0"),
    ({"tau_max": 0.0}, "tau_max = 0.0 is invalid: expected a number > 0"),
])
def test_ctc_gains_name_the_bad_field(kwargs, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        CtcGains(**kwargs)


def test_rafsmsc_gains_are_normalised():
    g = RafsmscGains(R=[1, 2], A=np.array([3.0, 4.0]), delta=[np.float32(0.5), 0.25], rho=np.int64(2),
                     delta_r=np.float32(0.5), gamma=np.float64(0.25), theta_bounds=[0.5, 2], tau_max=np.int64(3),
                     sdot_filter=np.float32(0.25), eps=[1, 2], k=[3, 4])
    tuples = {"R": (1.0, 2.0), "A": (3.0, 4.0), "delta": (0.5, 0.25), "gamma": (0.25,) * 9,
              "theta_bounds": (0.5, 2.0), "eps": (1.0, 2.0), "k": (3.0, 4.0)}
    for name, want in tuples.items():
        got = getattr(g, name)
        assert type(got) is tuple and got == want, name
        assert all(type(v) is float for v in got), name
    for name, want in {"rho": 2.0, "delta_r": 0.5, "tau_max": 3.0, "sdot_filter": 0.25}.items():
        got = getattr(g, name)
        assert type(got) is float and got == want, name
    assert len(g.gammas) == 9


def test_rafsmsc_gains_accept_one_gamma_per_parameter():
    gammas = tuple(0.1 * (i + 1) for i in range(9))
    g = RafsmscGains(gamma=list(gammas))
    assert g.gamma == g.gammas == gammas and type(g.gamma) is tuple
    with pytest.raises(ParameterError, match=_exact(f"gamma = {gammas[:8]!r} is invalid: expected shape (9,) but found (8,)")):
        RafsmscGains(gamma=gammas[:8])
    with pytest.raises(ParameterError, match=r"^gamma = \(-0\.1, .* is invalid: expected 9 numbers >= 0$"):
        RafsmscGains(gamma=(-0.1,) + gammas[1:])


def test_rafsmsc_gains_boundary_values_accepted():
    g = RafsmscGains(R=(0.0, 0.0), rho=0.0, delta_r=0.0, gamma=0.0, theta_bounds=(1.0, 1.0), sdot_filter=0.0,
                     eps=(0.0, 0.0), k=(0.0, 0.0), tau_max=math.inf)
    assert g.gammas == (0.0,) * 9 and g.tau_max == math.inf


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"R": (-1.0, 0.0)}, "R = (-1.0, 0.0) is invalid: expected 2 numbers >= 0"),
    ({"A": (0.0, 1.0)}, "A = (0.0, 1.0) is invalid: expected 2 numbers > 0"),
    ({"delta": (1.0, 0.0)}, "delta = (1.0, 0.0) is invalid: expected 2 numbers > 0"),
    ({"rho": -1.0}, "rho = -1.0 is invalid: expected a number >= 0"),
    ({"delta_r": -1.0}, "delta_r = -1.0 is invalid: expected a number >= 0"),
    ({"gamma": -1.0}, "gamma = -1.0 is invalid: expected a number >= 0"),
    ({"theta_bounds": (1.5, 3.0)}, "theta_bounds = (1.5, 3.0) is invalid: expected (lo, hi) with 0 < lo <= 1 <= hi"),
    ({"theta_bounds": (0.5, 0.9)}, "theta_bounds = (0.5, 0.9) is invalid: expected (lo, hi) with 0 < lo <= 1 <= hi"),
    ({"theta_bounds": (0.0, 2.0)}, "theta_bounds = (0.0, 2.0) is invalid: expected 2 numbers > 0"),
    ({"tau_max": 0.0}, "tau_max = 0.0 is invalid: expected a number > 0"),
    ({"sdot_filter": -1.0}, "sdot_filter = -1.0 is invalid: expected a number >= 0"),
    ({"fuzzy": 1}, "fuzzy = 1 is invalid: expected True or False"),
    ({"adapt": None}, "adapt = None is invalid: expected True or False"),
    ({"eps": (-1.0, 0.0)}, "eps = (-1.0, 0.0) is invalid: expected 2 numbers >= 0"),
    ({"k": (0.0, -1.0)}, "k = (0.0, -1.0) is invalid: expected 2 numbers >= 0"),
    ({"fuzzy_scaling": None}, "fuzzy_scaling = None is invalid: expected a FuzzyScaling"),
    ({"fuzzy_scaling": 0.5}, "fuzzy_scaling = 0.5 is invalid: expected a FuzzyScaling"),
])
def test_rafsmsc_gains_name_the_bad_field(kwargs, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        RafsmscGains(**kwargs)


# --------------------------------------------------------------- flat names

def test_ctc_flat_round_trip_with_every_gain_different():
    g = CtcGains(kp=(1.0, 2.0), kd=(3.0, 4.0), tau_max=5.0)
    flat = ctc_gains_to_flat(g)
    assert flat == {"kp_x": 1.0, "kp_y": 2.0, "kd_x": 3.0, "kd_y": 4.0, "tau_max": 5.0}
    assert ctc_gains_from_flat(flat) == g


def test_rafsmsc_flat_round_trip_with_every_gain_different():
    sc = FuzzyScaling(s_scale=0.02, sdot_scale=11.0, eps_scale=6.0, k_scale=7.0)
    g = RafsmscGains(R=(1.0, 2.0), A=(3.0, 4.0), delta=(0.1, 0.2), rho=5.5, delta_r=6.5, gamma=0.75,
                     theta_bounds=(0.3, 4.0), tau_max=8.5, sdot_filter=0.01, fuzzy=False, adapt=False,
                     eps=(9.0, 10.0), k=(11.0, 12.0), fuzzy_scaling=sc)
    flat = rafsmsc_gains_to_flat(g)
    assert flat == {
        "R_x": 1.0, "R_y": 2.0, "A_x": 3.0, "A_y": 4.0, "delta_x": 0.1, "delta_y": 0.2, "rho": 5.5,
        "delta_r": 6.5, "gamma": 0.75, "theta_lo": 0.3, "theta_hi": 4.0, "tau_max": 8.5, "sdot_filter": 0.01,
        "fuzzy": False, "adapt": False, "eps_x": 9.0, "eps_y": 10.0, "k_x": 11.0, "k_y": 12.0,
        "s_scale": 0.02, "sdot_scale": 11.0, "eps_scale": 6.0, "k_scale": 7.0}
    assert rafsmsc_gains_from_flat(flat) == g


def test_per_parameter_gamma_has_no_flat_form():
    with pytest.raises(ValueError, match=_exact("per-parameter gamma has no flat form; use one value")):
        rafsmsc_gains_to_flat(RafsmscGains(gamma=tuple(float(i) for i in range(9))))


def test_registry_controller_class():
    assert registry.controller_class("ctc") is ComputedTorqueController
    for name in ("rafsmsc", "rafsmsc-const", "rafsmsc-noadapt", "rafsmsc-nosync"):
        assert registry.controller_class(name) is RafsmscController
    with pytest.raises(ParameterError, match=r"^controller = 'pid' is invalid: expected one of ctc, rafsmsc, "):
        registry.controller_class("pid")


# --------------------------------------------------------------- the RAFSMSC law

def test_robust_scale_without_boundary_layer_at_zero():
    """r = rho Y^T s / ||Y^T s||: with delta_r = 0 and Y^T s = 0 the term is 0 (not a division by 0)."""
    assert robust_scale([0.0, 0.0, 0.0], 5.0, 0.0) == 0.0
    assert robust_scale([3.0, 4.0], 5.0, 0.0) == 1.0
    assert robust_scale([3.0, 4.0], 5.0, 5.0) == 0.5


def test_default_sample_period_is_one_millisecond():
    assert RafsmscController().h == 1e-3
    assert ComputedTorqueController().h == 1e-3


def test_fresh_state_is_plain_json_values():
    ctrl = RafsmscController()
    state = ctrl.get_state()["controller"]
    assert state["started"] is False
    json.dumps(state)
    ctrl.step(0.0, 0.3, 0.25, 0.0, 0.0, 0.3, 0.25, 0.2, 0.0, 0.0, 0.0)
    assert ctrl.get_state()["controller"]["started"] is True


def test_the_fuzzy_scaling_reaches_the_controller():
    sc = FuzzyScaling(s_scale=0.02, sdot_scale=5.0, eps_scale=3.0, k_scale=3.0)
    ctrl = RafsmscController(RafsmscGains(fuzzy_scaling=sc))
    assert ctrl.fuzzy is not None and ctrl.fuzzy.scaling is sc
    ref = RoseCurve().evaluate(0.3)
    out = ctrl.step(0.3, ref.x + 0.002, ref.y - 0.001, ref.vx, ref.vy, ref.x, ref.y, ref.vx, ref.vy, ref.ax, ref.ay)
    d = out.diagnostics
    want = FuzzyGains(sc)
    for axis in ("x", "y"):
        eps_term, k_term = want.evaluate(d[f"s_{axis}"], d[f"sdot_{axis}"])
        assert (d[f"eps_term_{axis}"], d[f"k_term_{axis}"]) == (eps_term, k_term)
    assert (d["eps_term_x"], d["k_term_x"]) != FuzzyGains().evaluate(d["s_x"], d["sdot_x"])


def test_constant_sliding_terms_of_both_axes_follow_eq_23():
    g = RafsmscGains(fuzzy=False, eps=(2.0, 3.0), k=(40.0, 70.0), delta=(0.5, 0.25))
    ctrl = RafsmscController(g)
    rose = RoseCurve()
    for k in range(3):
        t = 0.2 + k * 1e-3
        r = rose.evaluate(t)
        d = ctrl.step(t, r.x - 0.003, r.y + 0.002, r.vx, r.vy, r.x, r.y, r.vx, r.vy, r.ax, r.ay).diagnostics
        for j, axis in enumerate(("x", "y")):
            s = d[f"s_{axis}"]
            assert s != 0.0
            assert d[f"eps_term_{axis}"] == pytest.approx(g.eps[j] * s / (abs(s) + g.delta[j]), rel=1e-14)
            assert d[f"k_term_{axis}"] == pytest.approx(g.k[j] * s, rel=1e-14)


# --------------------------------------------------------------- fuzzy: rules and surface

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


def test_tracking_error_norm_uses_both_axes():
    ctrl = ComputedTorqueController()
    d = ctrl.step(0.0, 0.3, 0.25, 0.0, 0.0, 0.303, 0.254, 0.2, 0.0, 0.0, 0.0).diagnostics
    assert (d["e_x"], d["e_y"]) == pytest.approx((0.003, 0.004), abs=1e-15)
    assert d["e_norm"] == pytest.approx(0.005, abs=1e-15)


def test_make_controller_names_an_unknown_gain():
    names = ", ".join(registry.default_gain_parameters("ctc"))
    with pytest.raises(ParameterError, match=_exact(f"rho = 5.0 is invalid: expected a gain of ctc: one of {names}")):
        registry.make_controller("ctc", gains={"rho": 5.0})
