"""The matched CTC (rapm_cosim.study.fair): the robust term's small-signal gain against a finite
difference of the RAFSMSC's own law, and the matched gains against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control.registry import make_controller
from rapm_cosim.model.trajectory import RoseCurve
from rapm_cosim.study import fair


def _tau_e(rho: float, ref, vx: float, vy: float) -> np.ndarray:
    """tau_e of a fresh RAFSMSC at P = P_d with velocity (vx, vy) (so e = 0 and s = Pdot_d - Pdot)."""
    ctrl = make_controller("rafsmsc", gains={"rho": rho})
    d = ctrl.step(0.0, ref.x, ref.y, vx, vy, ref.x, ref.y, ref.vx, ref.vy, ref.ax, ref.ay).diagnostics
    return np.array([d["tau_ex"], d["tau_ey"]])


def _robust_torque(ref, ds: np.ndarray) -> np.ndarray:
    """The robust term's part of tau_e at s = ds: the law with the paper's rho minus the law with rho = 0
    (nothing else in the law depends on rho)."""
    vx, vy = ref.vx - ds[0], ref.vy - ds[1]
    return _tau_e(5.0, ref, vx, vy) - _tau_e(0.0, ref, vx, vy)


@pytest.mark.parametrize(("omega", "t"), [(1.0, 0.7), (1.0, 2.9), (2.5, 0.4)])
def test_the_robust_gain_is_the_finite_difference_of_the_law(omega: float, t: float) -> None:
    ref = RoseCurve(omega=omega).evaluate(t)
    h = 1e-6
    fd = np.column_stack([(_robust_torque(ref, h * e) - _robust_torque(ref, -h * e)) / (2 * h) for e in np.eye(2)])
    ctrl = make_controller("rafsmsc")
    g = fair.robust_gain_matrix(ctrl, ref.x, ref.y, ref.vx, ref.vy, (ref.vx, ref.vy), (ref.ax, ref.ay))
    assert np.max(np.abs(g)) > 10.0  # not a trivially small matrix
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6 * np.max(np.abs(g)))
    # the path's matrices are these, sample by sample
    n = 16
    path = RoseCurve(omega=omega)
    mats = fair.robust_gain_matrices(path=path, n=n)
    tk = 2 * np.pi / omega * 3 / n
    r3 = path.evaluate(tk)
    np.testing.assert_allclose(mats[3], fair.robust_gain_matrix(ctrl, r3.x, r3.y, r3.vx, r3.vy, (r3.vx, r3.vy),
                                                                (r3.ax, r3.ay)), rtol=1e-12)


def test_the_robust_gain_grows_as_omega_to_the_fourth() -> None:
    prof = fair.robust_gain_profile(omegas=(1.0, 2.0))
    ratio = prof[1]["mean_eig_mean"] / prof[0]["mean_eig_mean"]
    assert 0.9 * 16 < ratio < 1.1 * 16, ratio


def test_the_matched_gains_without_the_robust_term_are_the_shipped_ones() -> None:
    m = fair.matched_ctc(robust="none")
    assert (round(m.kp), round(m.kd)) == (20962, 469)  # docs/studies/fair.md before issue 19
    assert m.k_robust == 0.0


def test_the_matched_gains_include_the_robust_term() -> None:
    lam = fair.me_eigenvalues()
    g = np.linalg.eigvalsh(fair.robust_gain_matrices())
    k_eff = fair.sliding_gain()
    m = fair.matched_ctc()
    assert m.k_robust == pytest.approx(g.mean(), rel=1e-12)
    assert m.kp == pytest.approx(m.A * (k_eff + g.mean()) / lam.mean(), rel=1e-12)
    assert m.kd == pytest.approx(m.A + (k_eff + g.mean()) / lam.mean(), rel=1e-12)
    # the worst-direction variant is issue 19's independent measurement (127 N s/m, Kp 23970, Kd 529)
    w = fair.matched_ctc(robust="median-max")
    assert w.k_robust == pytest.approx(127.0, rel=0.02)
    assert w.kp == pytest.approx(23970, rel=0.005)
    assert w.kd == pytest.approx(529, rel=0.005)
    assert fair.matched_ctc(robust="none").kp < m.kp < w.kp


def test_mean_pole_averaging_is_the_mean_of_k_over_lambda() -> None:
    lam = fair.me_eigenvalues()
    m = fair.matched_ctc(robust="none", averaging="mean-pole")
    assert m.p == pytest.approx(float(np.mean(fair.sliding_gain() / lam)), rel=1e-9)
    assert (m.p_min, m.p_max) == pytest.approx((fair.sliding_gain() / lam.max(), fair.sliding_gain() / lam.min()))


def test_the_secant_point_moves_k_eff_as_the_fuzzy_surface_bends() -> None:
    gains = [fair.sliding_gain(secant=s) for s in (0.01, 0.05, 0.2)]
    assert gains[0] > gains[1] > gains[2]  # the fuzzy surface flattens away from s = 0
    # constant gains: eps/delta + K whatever the secant
    assert fair.sliding_gain({"fuzzy": False}, secant=0.2) == pytest.approx(5.0 / 0.5 + 950.0, rel=1e-5)


@pytest.mark.parametrize(("kwargs", "field"), [({"robust": "max"}, "robust"), ({"averaging": "median"}, "averaging"),
                                               ({"secant": 0.0}, "secant"), ({"gains": {"delta_r": 0.0}}, "delta_r"),
                                               ({"controller": "ctc"}, "controller")])
def test_bad_choices_are_refused_with_their_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ParameterError) as exc:
        fair.matched_ctc(**kwargs)
    assert exc.value.field == field


@pytest.mark.parametrize("command", [["study", "sweep"], ["study", "fair"], ["study", "grid"]])
def test_every_sweep_of_the_study_commands_runs_30_plants_by_default(command: list[str]) -> None:
    """Issue 19: the sweeps' statistics over 30 plants per value unless --plants says otherwise, and the
    shipped tables are made with that default (their commands pass no --plants)."""
    import inspect
    import json
    from pathlib import Path

    from rapm_cosim.app.cli import build_parser
    from rapm_cosim.study import catalog, report

    args = build_parser().parse_args([*command, "--out", "x"])
    assert args.plants == catalog.SWEEP_PLANTS == 30
    for fn in (report.run_sweep, report.run_fair, report.run_grid, catalog.sweep, catalog.grid):
        assert inspect.signature(fn).parameters["plants"].default == 30, fn
    fp = json.loads((Path(__file__).resolve().parents[1] / "docs" / "studies" / "fingerprints.json").read_text())
    assert all("--plants" not in entry["command"] for name, entry in fp.items() if name != "tune")
