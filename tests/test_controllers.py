"""Controllers: the laws against independent formulations, state save/restore, ablations, bad input."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from rapm_cosim.common.errors import InputError, ParameterError
from rapm_cosim.control import registry
from rapm_cosim.control.ctc import ComputedTorqueController, CtcGains
from rapm_cosim.control.flat_gains import (
    ctc_gains_from_flat,
    ctc_gains_to_flat,
    rafsmsc_gains_from_flat,
    rafsmsc_gains_to_flat,
)
from rapm_cosim.control.fuzzy.surface import FuzzyGains, FuzzyScaling
from rapm_cosim.control.rafsmsc import RafsmscController, RafsmscGains, robust_scale
from rapm_cosim.control.registry import CONTROLLERS, default_gain_parameters, make_controller
from rapm_cosim.model.dynamics import Manipulator
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.sensors import NoiseSpec
from rapm_cosim.model.trajectory import RoseCurve

ROSE = RoseCurve()


def _inputs(t: float, dx: float = 0.0, dy: float = 0.0, dvx: float = 0.0, dvy: float = 0.0):
    r = ROSE.evaluate(t)
    return (r.x + dx, r.y + dy, r.vx + dvx, r.vy + dvy, *r)


def test_ctc_produces_the_commanded_acceleration_on_its_own_model():
    # eq. 26 is an inverse-dynamics law: on a plant equal to the nominal model the
    # resulting acceleration is Pddot_d + Kp e + Kd edot (checked through the
    # plant's forward dynamics, a different code path from the controller's).
    ctrl = ComputedTorqueController(h=1e-3)
    model = Manipulator()
    for t, (dx, dy, dvx, dvy) in [(0.3, (1e-3, -2e-3, 0.01, 0.02)), (2.0, (-3e-3, 1e-3, -0.05, 0.0))]:
        inp = _inputs(t, dx, dy, dvx, dvy)
        out = ctrl.step(t, *inp)
        x, y, vx, vy, xd, yd, vxd, vyd, axd, ayd = inp
        ax, ay = model.forward_dynamics(x, y, vx, vy, out.tau)
        np.testing.assert_allclose([ax, ay], [axd + 900 * (xd - x) + 150 * (vxd - vx),
                                              ayd + 900 * (yd - y) + 150 * (vyd - vy)], rtol=1e-10, atol=1e-10)


def test_ctc_torques_are_minimum_norm():
    ctrl = ComputedTorqueController()
    inp = _inputs(1.0, 1e-3, 1e-3)
    tau = np.array(ctrl.step(1.0, *inp).tau)
    S = Manipulator().evaluate(*inp[:4]).S
    # minimum norm: tau in range(S), i.e. orthogonal to the null space of S^T
    null = np.linalg.svd(S.T)[2][-1]
    assert abs(null @ tau) < 1e-12 * np.linalg.norm(tau)


def test_rafsmsc_on_the_reference_is_inverse_dynamics():
    # zero error, nominal estimates: s = 0, the robust and sliding terms vanish and
    # tau_e = Y Theta = M_e a_d + C_e v_d, so the forward dynamics give a_d back.
    ctrl = RafsmscController(h=1e-3)
    model = Manipulator()
    inp = _inputs(0.7)
    out = ctrl.step(0.7, *inp)
    assert out.diagnostics["s_x"] == 0.0 and out.diagnostics["s_y"] == 0.0
    ax, ay = model.forward_dynamics(*inp[:4], out.tau)
    np.testing.assert_allclose([ax, ay], inp[8:10], rtol=1e-10, atol=1e-12)


def test_rafsmsc_sliding_variable_matches_its_definition():
    # s = edot + R e_s + A (e + R int e_s) (eqs. 12-14) recomputed here with numpy.
    g = RafsmscGains(fuzzy=False)
    ctrl = RafsmscController(g, h=1e-3)
    integral = np.zeros(2)
    R, A = np.diag(g.R), np.diag(g.A)
    for k in range(5):
        t = 0.1 + k * 1e-3
        inp = _inputs(t, 1e-3 * (k + 1), -5e-4, 0.01, 0.0)
        out = ctrl.step(t, *inp)
        x, y, vx, vy, xd, yd, vxd, vyd, _axd, _ayd = inp
        e = np.array([xd - x, yd - y])
        ed = np.array([vxd - vx, vyd - vy])
        th = math.atan2(vyd, vxd)
        n = np.array([-math.sin(th), math.cos(th)])
        es = n * (n @ e)
        s = ed + R @ es + A @ (e + R @ integral)
        np.testing.assert_allclose([out.diagnostics["s_x"], out.diagnostics["s_y"]], s, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose([out.diagnostics["es_x"], out.diagnostics["es_y"]], es, atol=1e-15)
        integral += 1e-3 * es


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_state_save_restore_is_bit_identical(name):
    noise = NoiseSpec(std_pos=1e-5, std_vel=1e-3, seed=3)
    ctrl = make_controller(name, h=1e-3, noise=noise)

    def run(k0, k1):
        outs = []
        for k in range(k0, k1):
            t = k * 1e-3
            outs.append(ctrl.step(t, *_inputs(t, 2e-3 * math.sin(k), 1e-3, 0.01, -0.01)).tau)
        return outs

    run(0, 300)
    saved = json.loads(json.dumps(ctrl.get_state()))  # must survive JSON (FMU serialisation)
    first = run(300, 600)
    ctrl.set_state(saved)
    assert run(300, 600) == first
    ctrl.reset()
    a = run(0, 200)
    ctrl.reset()
    assert run(0, 200) == a


def test_adaptation_stays_in_the_projection_box_and_positive():
    g = RafsmscGains(gamma=1e3, theta_bounds=(0.5, 2.0))
    ctrl = RafsmscController(g, h=1e-3)
    nominal = np.array(ManipulatorParams().theta())
    for k in range(400):
        t = k * 1e-3
        ctrl.step(t, *_inputs(t, 5e-3, -5e-3, 0.1, 0.1))
    th = np.array(ctrl.theta_hat)
    assert np.all(th > 0)
    assert np.all(th >= 0.5 * nominal - 1e-15) and np.all(th <= 2.0 * nominal + 1e-15)
    assert np.any(np.abs(th - nominal) > 1e-3 * nominal), "adaptation should have moved the estimates"


def test_ablation_switches():
    inputs = [(k * 1e-3, _inputs(k * 1e-3, 2e-3, 1e-3)) for k in range(50)]
    noadapt = make_controller("rafsmsc-noadapt")
    for t, inp in inputs:
        noadapt.step(t, *inp)
    assert noadapt.theta_hat == list(ManipulatorParams().theta())
    nosync = make_controller("rafsmsc-nosync")
    assert nosync.gains.R == (0.0, 0.0)
    const = make_controller("rafsmsc-const")
    out = const.step(0.0, *inputs[0][1])
    g = const.gains
    s = out.diagnostics["s_x"]
    assert out.diagnostics["eps_term_x"] == pytest.approx(g.eps[0] * s / (abs(s) + g.delta[0]), rel=1e-15)
    assert out.diagnostics["k_term_x"] == pytest.approx(g.k[0] * s, rel=1e-15)
    assert const.fuzzy is None and make_controller("rafsmsc").fuzzy is not None


def test_saturation_limits_every_actuator():
    ctrl = make_controller("rafsmsc", gains={"tau_max": 0.5})
    out = ctrl.step(0.0, *_inputs(0.0, 5e-3, 5e-3, -0.2, 0.0))
    assert max(abs(t) for t in out.tau) <= 0.5
    assert max(abs(t) for t in out.tau) == 0.5


@pytest.mark.parametrize("index,name", [(0, "measurement x"), (3, "measurement vy"), (4, "reference x_d"),
                                        (9, "reference ay_d")])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_inputs_are_named(index, name, bad):
    inp = list(_inputs(0.1))
    inp[index] = bad
    for ctrl in (make_controller("ctc"), make_controller("rafsmsc")):
        with pytest.raises(InputError, match=name):
            ctrl.step(0.1, *inp)


@pytest.mark.parametrize("make,field", [
    (lambda: CtcGains(kp=(-1.0, 900.0)), "kp"),
    (lambda: CtcGains(kd=(150.0,)), "kd"),
    (lambda: CtcGains(tau_max=0.0), "tau_max"),
    (lambda: RafsmscGains(A=(50.0, 0.0)), "A"),
    (lambda: RafsmscGains(R=(10.0, 10.0, 10.0)), "R"),
    (lambda: RafsmscGains(rho=-5.0), "rho"),
    (lambda: RafsmscGains(gamma=(1.0,) * 8), "gamma"),
    (lambda: RafsmscGains(theta_bounds=(1.5, 2.0)), "theta_bounds"),
    (lambda: RafsmscGains(delta=(0.5, math.nan)), "delta"),
    (lambda: make_controller("ctc", h=0.0), "h"),
    (lambda: make_controller("ctc", gains={"kq_x": 1.0}), "kq_x"),
    (lambda: make_controller("pid"), "controller"),
])
def test_invalid_gains_name_the_parameter(make, field):
    with pytest.raises(ParameterError, match=f"^{field} = .* is invalid: expected") as info:
        make()
    assert info.value.field == field


def test_flat_defaults_cover_every_gain():
    flat = default_gain_parameters("rafsmsc")
    assert flat["R_x"] == 10.0 and flat["A_y"] == 50.0 and flat["rho"] == 5.0 and flat["delta_x"] == 0.5
    assert default_gain_parameters("rafsmsc-const")["fuzzy"] is False
    assert default_gain_parameters("ctc") == {"kp_x": 900.0, "kp_y": 900.0, "kd_x": 150.0, "kd_y": 150.0,
                                              "tau_max": 10.0}


def test_constant_ablation_has_the_fuzzy_small_signal_gain():
    # The constant eps, K of the 'rafsmsc-const' ablation are chosen so that
    # eps theta(s) + K s has the same slope at s = 0 as the fuzzy terms with the
    # default scaling: the ablation then isolates the fuzzy system's nonlinearity.
    from rapm_cosim.control.fuzzy.surface import FuzzyGains

    g = RafsmscGains()
    fz = FuzzyGains(g.fuzzy_scaling)
    ds = 1e-4
    slope = (sum(fz.evaluate(ds, 0.0)) - sum(fz.evaluate(-ds, 0.0))) / (2 * ds)
    assert g.eps[0] / g.delta[0] + g.k[0] == pytest.approx(slope, rel=0.05)
    assert sum(fz.evaluate(0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)  # eps_scale == k_scale


# ------------------------------------------------------------------ mutation-run survivors
# Written for the survivors of the mutmut run (docs/testing.md; until now in tests/test_mutants_control.py),
# each against an independent expectation (exact messages, unequal or asymmetric values).

def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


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


def test_tracking_error_norm_uses_both_axes():
    ctrl = ComputedTorqueController()
    d = ctrl.step(0.0, 0.3, 0.25, 0.0, 0.0, 0.303, 0.254, 0.2, 0.0, 0.0, 0.0).diagnostics
    assert (d["e_x"], d["e_y"]) == pytest.approx((0.003, 0.004), abs=1e-15)
    assert d["e_norm"] == pytest.approx(0.005, abs=1e-15)


def test_make_controller_names_an_unknown_gain():
    names = ", ".join(registry.default_gain_parameters("ctc"))
    with pytest.raises(ParameterError, match=_exact(f"rho = 5.0 is invalid: expected a gain of ctc: one of {names}")):
        registry.make_controller("ctc", gains={"rho": 5.0})
