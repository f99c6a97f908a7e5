"""Controllers: the laws against independent formulations, state save/restore, ablations, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rapm_cosim.common.errors import InputError, ParameterError
from rapm_cosim.control.ctc import ComputedTorqueController, CtcGains
from rapm_cosim.control.rafsmsc import RafsmscController, RafsmscGains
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
