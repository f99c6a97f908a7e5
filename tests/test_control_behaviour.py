"""The control laws checked against computations written out here, independently of the code.

Each test recomputes what a law must give from the equations of model-notes.md
section 3 (numpy, no call into the controller's own helpers), so a changed sign,
gain or term in a controller shows up as a numerical difference:

- CTC (eq. 26): tau_e = M_e (a_d + Kp e + Kd edot) + C_e Pdot, min-norm distribution;
- RAFSMSC (eq. 24) with constant eps, K: every diagnostic and the adapted Theta_hat
  over a closed-loop run, recomputed step by step;
- the payload feed-forward, the robust term and the sdot filter, each isolated;
- the adaptation's effect: on a plant heavier than the model, under the rose's
  persistent excitation, Theta_hat moves towards the plant's Theta and tracking
  beats the same controller without adaptation.

M_e, C_e and the regressor Y come from :class:`Manipulator`; they are themselves
checked here (Y Theta = M_e a_r + C_e v_r, M_e with the payload = M_e + m_p I).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from rapm_cosim.control.registry import make_controller
from rapm_cosim.model.dynamics import Manipulator
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.plant import Plant
from rapm_cosim.model.trajectory import RoseCurve
from rapm_cosim.sim.closed_loop import run_closed_loop
from rapm_cosim.sim.scenarios import SCENARIOS

ROSE = RoseCurve()
H = 1e-3
NOMINAL_THETA = np.array([0.09326, 0.04260, 0.03810, 0.04270, 0.01105, 0.00856,
                          0.04270, 0.01105, 0.00856])  # model-notes section 2, from Table 1


def _ref(t):
    r = ROSE.evaluate(t)
    return np.array([r.x, r.y]), np.array([r.vx, r.vy]), np.array([r.ax, r.ay])


def _inputs(p, v, pd, vd, ad):
    """The controller's step arguments (after t): x, y, vx, vy, x_d, y_d, vx_d, vy_d, ax_d, ay_d."""
    return (*map(float, p), *map(float, v), *map(float, pd), *map(float, vd), *map(float, ad))


def _model_matrices(model, p, v):
    st = model.evaluate(float(p[0]), float(p[1]), float(v[0]), float(v[1]))
    return st.M_e, st.C_e, st.S


def _contour(vd, ad):
    """H = n n^T and dH/dt from the tangent angle of the reference (model-notes section 3)."""
    theta = math.atan2(vd[1], vd[0])
    thetadot = (vd[0] * ad[1] - vd[1] * ad[0]) / (vd[0] ** 2 + vd[1] ** 2)
    n = np.array([-math.sin(theta), math.cos(theta)])
    dn = thetadot * np.array([-math.cos(theta), -math.sin(theta)])
    return np.outer(n, n), np.outer(dn, n) + np.outer(n, dn)


class ReferenceRafsmsc:
    """RAFSMSC with constant eps, K written out from model-notes section 3 (numpy)."""

    def __init__(self, R, A, delta, rho, delta_r, gamma, bounds, sdot_filter, eps, k, nominal):
        self.R, self.A, self.delta = np.diag(R), np.diag(A), np.array(delta)
        self.rho, self.delta_r, self.gamma = rho, delta_r, gamma
        self.eps, self.k, self.T = np.array(eps), np.array(k), sdot_filter
        self.model = Manipulator(nominal)
        self.m_p = nominal.m_payload
        self.theta_hat = np.array(nominal.theta())
        self.lo, self.hi = bounds[0] * self.theta_hat, bounds[1] * self.theta_hat
        self.integral = np.zeros(2)
        self.s_prev = None
        self.sdot = np.zeros(2)

    def step(self, p, v, pd, vd, ad):
        e, ed = pd - p, vd - v
        Hm, Hd = _contour(vd, ad)
        es = Hm @ e
        esd = Hd @ e + Hm @ ed
        ec = e + self.R @ self.integral
        ecd = ed + self.R @ es
        s = ecd + self.A @ ec
        v_r = vd + self.R @ es + self.A @ ec
        a_r = ad + self.R @ esd + self.A @ ecd
        assert np.allclose(v_r, v + s, rtol=0, atol=1e-12)          # eq. 15: v_r = Pdot + s
        Y = self.model.regressor_matrix(p[0], p[1], v[0], v[1], v_r, a_r)
        yts = Y.T @ s
        r = self.rho * yts / (np.linalg.norm(yts) + self.delta_r)
        sliding = self.eps * s / (np.abs(s) + self.delta) + self.k * s
        tau_e = Y @ (self.theta_hat + r) + self.m_p * a_r + sliding
        if self.s_prev is not None:                                  # backward difference, 1st-order filter
            a = H / (self.T + H)
            self.sdot = self.sdot + a * ((s - self.s_prev) / H - self.sdot)
        self.s_prev = s
        self.integral = self.integral + H * es
        self.theta_hat = np.clip(self.theta_hat + H * self.gamma * yts, self.lo, self.hi)
        return {"s": s, "sdot": self.sdot.copy(), "tau_e": tau_e, "Y": Y, "v_r": v_r, "a_r": a_r,
                "robust": Y @ r}


# ---------------------------------------------------------------------------- the model used below

def test_regressor_and_payload_enter_the_model_as_the_notes_say():
    """Y Theta = M_e a_r + C_e v_r (payload excluded), and a payload adds m_p I to M_e only."""
    nominal = ManipulatorParams()
    np.testing.assert_allclose(nominal.theta(), NOMINAL_THETA, rtol=0, atol=6e-6)
    m0 = Manipulator(nominal)
    mp = Manipulator(replace(nominal, m_payload=0.7))
    p, v = np.array([0.33, 0.27]), np.array([0.12, -0.08])
    v_r, a_r = np.array([0.2, -0.1]), np.array([1.5, 2.5])
    M0, C0, _ = _model_matrices(m0, p, v)
    Mp, Cp, _ = _model_matrices(mp, p, v)
    Y = m0.regressor_matrix(p[0], p[1], v[0], v[1], v_r, a_r)
    np.testing.assert_allclose(Y @ np.array(nominal.theta()), M0 @ a_r + C0 @ v_r, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Mp - M0, 0.7 * np.eye(2), rtol=0, atol=1e-14)
    np.testing.assert_allclose(Cp, C0, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------- CTC

def test_ctc_is_computed_torque_with_each_axis_own_gains():
    """tau_e = M_e (a_d + Kp e + Kd edot) + C_e Pdot with Kp, Kd different on x and y (and
    all four gains different from each other), then tau_a = S (S^T S)^-1 tau_e."""
    kp, kd = np.array([900.0, 400.0]), np.array([150.0, 60.0])
    ctrl = make_controller("ctc", gains={"kp_x": kp[0], "kp_y": kp[1], "kd_x": kd[0], "kd_y": kd[1],
                                         "tau_max": math.inf})
    model = Manipulator(ManipulatorParams())
    for t, de, dv in ((0.3, (2e-3, -1.5e-3), (0.01, -0.02)), (1.7, (-1e-3, 3e-3), (-0.03, 0.015)),
                      (4.1, (0.5e-3, 0.8e-3), (0.02, 0.04))):
        pd, vd, ad = _ref(t)
        p, v = pd - np.array(de), vd - np.array(dv)
        M, C, S = _model_matrices(model, p, v)
        tau_e = M @ (ad + kp * (pd - p) + kd * (vd - v)) + C @ v
        out = ctrl.step(t, *_inputs(p, v, pd, vd, ad))
        got = np.array([out.diagnostics["tau_ex"], out.diagnostics["tau_ey"]])
        np.testing.assert_allclose(got, tau_e, rtol=1e-12)
        tau_a = S @ np.linalg.solve(S.T @ S, tau_e)
        np.testing.assert_allclose(out.tau, tau_a, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(S.T @ np.array(out.tau), tau_e, rtol=1e-11)


def test_ctc_uses_its_nominal_model_not_the_plant():
    """A controller built on a heavier nominal model applies that model's M_e and C_e."""
    heavy = ManipulatorParams().scaled(mass=1.4, inertia=1.2)
    ctrl = make_controller("ctc", nominal=heavy, gains={"tau_max": math.inf})
    model = Manipulator(heavy)
    pd, vd, ad = _ref(2.2)
    p, v = pd + np.array([1e-3, -2e-3]), vd + np.array([0.01, 0.0])
    M, C, _ = _model_matrices(model, p, v)
    tau_e = M @ (ad + 900.0 * (pd - p) + 150.0 * (vd - v)) + C @ v
    d = ctrl.step(2.2, *_inputs(p, v, pd, vd, ad)).diagnostics
    np.testing.assert_allclose([d["tau_ex"], d["tau_ey"]], tau_e, rtol=1e-12)


# ---------------------------------------------------------------------------- RAFSMSC, whole law

CONST_GAINS = {"fuzzy": False, "rho": 5.0, "delta_r": 0.5, "gamma": 20.0, "sdot_filter": 0.005,
               "eps_x": 5.0, "eps_y": 3.0, "k_x": 950.0, "k_y": 700.0, "R_x": 10.0, "R_y": 8.0,
               "A_x": 50.0, "A_y": 40.0, "delta_x": 0.5, "delta_y": 0.3, "tau_max": math.inf}


def _reference_for(gains, nominal):
    g = gains
    return ReferenceRafsmsc((g["R_x"], g["R_y"]), (g["A_x"], g["A_y"]), (g["delta_x"], g["delta_y"]),
                            g["rho"], g["delta_r"], g["gamma"], (0.2, 5.0), g["sdot_filter"],
                            (g["eps_x"], g["eps_y"]), (g["k_x"], g["k_y"]), nominal)


def test_rafsmsc_law_step_by_step_over_a_closed_loop_run():
    """Over 300 closed-loop steps from the offset start on a heavier plant (adaptation
    active, a 0.2 kg payload in the controller's model), every s, sdot, tau_e and the final Theta_hat equal the law written out
    here (eqs. 9-24 with the notes' corrections, constant eps and K)."""
    nominal = replace(ManipulatorParams(), m_payload=0.2)   # a known payload in the model, too
    gains = dict(CONST_GAINS, tau_max=10.0)           # saturated torques: tau_e is before saturation
    ctrl = make_controller("rafsmsc", nominal=nominal, gains=gains)
    sc = SCENARIOS["offset"]
    plant = Plant(replace(nominal.scaled(mass=1.3, inertia=1.3), m_payload=0.5), sc.initial_state(ROSE))
    r = run_closed_loop(ctrl, plant, ROSE, 0.3, H).as_dict()
    ref = _reference_for(gains, nominal)
    n = len(r["time"]) - 1
    assert n == 300
    robust_seen = sdot_seen = 0.0
    for k in range(n):
        pd, vd, ad = _ref(float(r["time"][k]))
        p = np.array([r["plant.x"][k], r["plant.y"][k]])
        v = np.array([r["plant.vx"][k], r["plant.vy"][k]])
        want = ref.step(p, v, pd, vd, ad)
        for name, key in (("s", "s"), ("sdot", "sdot"), ("tau_e", "tau_e")):
            got = np.array([r[f"controller.{key}_x"][k], r[f"controller.{key}_y"][k]]) if key != "tau_e" \
                else np.array([r["controller.tau_ex"][k], r["controller.tau_ey"][k]])
            np.testing.assert_allclose(got, want[name], rtol=1e-9, atol=1e-12, err_msg=f"{name} at step {k}")
        robust_seen = max(robust_seen, float(np.max(np.abs(want["robust"]))))
        sdot_seen = max(sdot_seen, float(np.max(np.abs(want["sdot"]))))
    # the terms checked are not negligible (else the comparison would prove nothing)
    assert robust_seen > 1e-2 and sdot_seen > 1e-2
    theta_hat = np.array(ctrl.get_state()["controller"]["theta_hat"])
    assert np.max(np.abs(theta_hat - NOMINAL_THETA)) > 1e-4          # it did adapt
    np.testing.assert_allclose(theta_hat, ref.theta_hat, rtol=1e-9, atol=1e-13)


def test_adaptation_step_is_gamma_times_regressor_transpose_s():
    """One step: Theta_hat(t + h) = Theta_hat(t) + h Gamma Y^T s (inside the box), and the
    projection: a large step is clipped to [0.2, 5] x Theta_nominal."""
    gains = dict(CONST_GAINS, gamma=0.2)
    ctrl = make_controller("rafsmsc", gains=gains)
    pd, vd, ad = _ref(0.8)
    p, v = pd - np.array([3e-3, -2e-3]), vd - np.array([0.05, 0.03])
    want = _reference_for(gains, ManipulatorParams()).step(p, v, pd, vd, ad)
    before = np.array(ctrl.get_state()["controller"]["theta_hat"])
    ctrl.step(0.8, *_inputs(p, v, pd, vd, ad))
    after = np.array(ctrl.get_state()["controller"]["theta_hat"])
    step = H * 0.2 * (want["Y"].T @ want["s"])
    assert np.max(np.abs(step)) > 1e-6
    assert np.all(before + step > 0.2 * before) and np.all(before + step < 5.0 * before)  # inside the box
    np.testing.assert_allclose(after - before, step, rtol=1e-9, atol=1e-15)
    big = make_controller("rafsmsc", gains=dict(gains, gamma=1e4))
    big.step(0.8, *_inputs(p, v, pd, vd, ad))
    clipped = np.array(big.get_state()["controller"]["theta_hat"])
    raw = before + H * 1e4 * (want["Y"].T @ want["s"])
    assert np.any(raw < 0.2 * before) and np.any(raw > 5.0 * before)
    np.testing.assert_allclose(clipped, np.clip(raw, 0.2 * before, 5.0 * before), rtol=1e-12)


# ---------------------------------------------------------------------------- isolated terms

@pytest.mark.parametrize("name", ["rafsmsc", "rafsmsc-const"])
def test_payload_of_the_model_adds_m_payload_times_a_r(name):
    """A payload m_p in the controller's nominal model changes tau_e by exactly m_p a_r, with
    a_r = Pddot_d + R es' + A ec' computed here; tau_e is linear in m_p (two payloads)."""
    pd, vd, ad = _ref(1.1)
    p, v = pd - np.array([2e-3, 1e-3]), vd - np.array([-0.02, 0.03])
    base = ManipulatorParams()
    want = _reference_for(CONST_GAINS, base).step(p, v, pd, vd, ad)
    a_r = want["a_r"]
    assert np.min(np.abs(a_r)) > 0.5

    def tau_e(m_p):
        ctrl = make_controller(name, nominal=replace(base, m_payload=m_p),
                               gains={k: CONST_GAINS[k] for k in ("R_x", "R_y", "A_x", "A_y", "tau_max")})
        d = ctrl.step(1.1, *_inputs(p, v, pd, vd, ad)).diagnostics
        return np.array([d["tau_ex"], d["tau_ey"]])

    t0 = tau_e(0.0)
    for m_p in (0.3, 1.2):
        np.testing.assert_allclose(tau_e(m_p) - t0, m_p * a_r, rtol=1e-9)


def test_robust_term_is_rho_yts_over_norm_plus_delta_r():
    """tau_e(rho) - tau_e(rho = 0) = Y r, r = rho Y^T s / (||Y^T s|| + delta_r), with Y^T s
    from the regressor and s computed here; checked at several delta_r and rho."""
    pd, vd, ad = _ref(2.6)
    p, v = pd - np.array([-2e-3, 4e-3]), vd - np.array([0.03, -0.04])
    for rho, delta_r in ((5.0, 10.0), (5.0, 0.5), (2.0, 0.0), (30.0, 1.0)):
        gains = dict(CONST_GAINS, rho=rho, delta_r=delta_r)
        want = _reference_for(gains, ManipulatorParams()).step(p, v, pd, vd, ad)
        Y, s = want["Y"], want["s"]
        yts = Y.T @ s
        robust = Y @ (rho * yts / (np.linalg.norm(yts) + delta_r))
        assert np.max(np.abs(robust)) > 1e-3

        def tau_e(rho_, gains=gains):
            d = make_controller("rafsmsc", gains=dict(gains, rho=rho_)).step(
                2.6, *_inputs(p, v, pd, vd, ad)).diagnostics
            return np.array([d["tau_ex"], d["tau_ey"]])

        np.testing.assert_allclose(tau_e(rho) - tau_e(0.0), robust, rtol=1e-9,
                                   err_msg=f"rho = {rho}, delta_r = {delta_r}")


def test_sdot_estimate_is_a_first_order_filter_of_the_backward_difference():
    """Fed a sequence of states, the sdot diagnostic is z_k = z_{k-1} + h/(T + h)
    ((s_k - s_{k-1})/h - z_{k-1}), z_0 = 0 (backward Euler of T z' + z = s'), for several T;
    for T = 0 it is the raw backward difference. s itself is checked against eq. 14 here."""
    rng = np.random.default_rng(7)
    times = np.arange(40) * H + 0.4
    states = []
    for t in times:
        pd, vd, ad = _ref(float(t))
        states.append((pd - rng.normal(0, 2e-3, 2), vd - rng.normal(0, 0.02, 2), pd, vd, ad))
    for T in (0.005, 0.02, 0.0):
        gains = dict(CONST_GAINS, sdot_filter=T)
        ctrl = make_controller("rafsmsc", gains=gains)
        ref = _reference_for(gains, ManipulatorParams())
        s_seq, sdot_seq = [], []
        for t, st in zip(times, states):
            d = ctrl.step(float(t), *_inputs(*st)).diagnostics
            want = ref.step(*st)
            np.testing.assert_allclose([d["s_x"], d["s_y"]], want["s"], rtol=1e-9, atol=1e-13)
            s_seq.append([d["s_x"], d["s_y"]])
            sdot_seq.append([d["sdot_x"], d["sdot_y"]])
        s_seq, sdot_seq = np.array(s_seq), np.array(sdot_seq)
        z = np.zeros(2)
        expected = [z]
        for k in range(1, len(s_seq)):
            diff = (s_seq[k] - s_seq[k - 1]) / H
            z = (T * z + H * diff) / (T + H)          # (T + h) z_k = T z_{k-1} + h diff
            expected.append(z)
        np.testing.assert_allclose(sdot_seq, np.array(expected), rtol=1e-9, atol=1e-9,
                                   err_msg=f"sdot_filter = {T}")
        assert np.max(np.abs(sdot_seq)) > 1.0
        if T == 0.0:
            np.testing.assert_allclose(sdot_seq[1:], np.diff(s_seq, axis=0) / H, rtol=1e-9)


# ---------------------------------------------------------------------------- adaptation, behaviour

def _adaptive_run(adapt, gamma, stop=2 * math.pi):
    """Rose on a plant 1.5x heavier than the controller's model (Theta scales by 1.5 exactly)."""
    plant_params = ManipulatorParams().scaled(mass=1.5, inertia=1.5)
    ctrl = make_controller("rafsmsc", gains={"adapt": adapt, "gamma": gamma})
    ref = ROSE.evaluate(0.0)
    plant = Plant(plant_params, (ref.x, ref.y, ref.vx, ref.vy))
    r = run_closed_loop(ctrl, plant, ROSE, stop, H).as_dict()
    e = np.hypot(r["trajectory.x_d"] - r["plant.x"], r["trajectory.y_d"] - r["plant.y"])
    theta_hat = np.array(ctrl.get_state()["controller"]["theta_hat"])
    return theta_hat, np.array(plant_params.theta()), float(np.sqrt(np.mean(e ** 2)))


@pytest.mark.parametrize("gamma", [0.5, 5.0])
def test_adaptation_moves_theta_hat_towards_the_plant_and_improves_tracking(gamma):
    """gamma = 0.5 is the shipped value. Theta_hat starts at the nominal Theta, a distance
    0.5 |Theta| from the plant's; after one rose it must be closer, and the tracking error
    lower than with the adaptation switched off (rafsmsc-noadapt)."""
    np.testing.assert_allclose(ManipulatorParams().scaled(mass=1.5, inertia=1.5).theta(),
                               1.5 * np.array(ManipulatorParams().theta()), rtol=1e-12)
    theta_hat, theta_true, rms = _adaptive_run(True, gamma)
    d0 = np.linalg.norm(NOMINAL_THETA - theta_true)
    d = np.linalg.norm(theta_hat - theta_true)
    assert d < 0.95 * d0 if gamma == 0.5 else d < 0.8 * d0
    _, _, rms_fixed = _adaptive_run(False, gamma)
    assert rms < 0.9 * rms_fixed
