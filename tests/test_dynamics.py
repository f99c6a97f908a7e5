"""Dynamics: regressor, skew symmetry, forward dynamics against an independent constrained
multibody model, energy conservation and power balance of the plant, torque distribution,
joint-space matrices.

The reference model in this file (:class:`ConstrainedModel`) is written from scratch from the
rigid-body description of the mechanism: 8 generalized coordinates (the 6 absolute joint angles
and the payload point (x, y)), the 6 links as rigid bodies, 6 loop-closure constraints and
Lagrange multipliers. It uses neither rapm_cosim.model.dynamics nor the lumped parameters p1, p2, p3;
from rapm_cosim it only reads the raw link data (mass, length, centre-of-mass distance, inertia,
bases, modes, friction) out of the parameter object.
"""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from scipy.integrate import simpson

from rapm_cosim.common.errors import InputError, ParameterError, SingularityError
from rapm_cosim.model import kinematics as kin
from rapm_cosim.model.dynamics import Manipulator, distribute_torque
from rapm_cosim.model.kinematics import inverse_kinematics
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.plant import Plant

ALL_MODES = list(itertools.product((1, -1), repeat=3))


def e(q):
    return np.array([np.cos(q), np.sin(q)])


def de(q):
    """d e(q) / dq."""
    return np.array([-np.sin(q), np.cos(q)])


class ConstrainedModel:
    """Independent reference: the mechanism as 6 rigid links + a point mass, with constraints.

    z = (q_a1, q_a2, q_a3, q_b1, q_b2, q_b3, x, y). Link a_i's centre of mass is at
    A_i + lc_a e(q_a), link b_i's at A_i + l_a e(q_a) + lc_b e(q_b); angular velocities are the
    absolute angle rates. Constraints Phi_i(z) = A_i + l_a e(q_a) + l_b e(q_b) - (x, y) = 0.
    """

    def __init__(self, params: ManipulatorParams) -> None:
        self.chains = []
        for c in params.chains:
            self.chains.append({"A": np.array([c.base_x, c.base_y]), "mode": c.mode, "fc": c.fc, "fv": c.fv,
                                    "ma": c.a.m, "la": c.a.l, "lca": c.a.lc, "Ia": c.a.I,
                                    "mb": c.b.m, "lb": c.b.l, "lcb": c.b.lc, "Ib": c.b.I})
        self.mp = params.m_payload

    # ---- kinematics, from the triangle A - E - P
    def configuration(self, P):
        z = np.zeros(8)
        for i, ch in enumerate(self.chains):
            d = P - ch["A"]
            D = np.linalg.norm(d)
            la, lb = ch["la"], ch["lb"]
            alpha = np.arccos((D**2 + la**2 - lb**2) / (2 * la * D))  # angle at A, law of cosines
            qa = np.arctan2(d[1], d[0]) + ch["mode"] * alpha
            E = ch["A"] + la * e(qa)
            z[i], z[3 + i] = qa, np.arctan2(*(P - E)[::-1])
        z[6:] = P
        return z

    def velocities(self, z, Pdot):
        """Joint rates from the per-chain velocity constraint l_a e'(q_a) w_a + l_b e'(q_b) w_b = Pdot."""
        zd = np.zeros(8)
        for i, ch in enumerate(self.chains):
            B = np.column_stack([ch["la"] * de(z[i]), ch["lb"] * de(z[3 + i])])
            zd[i], zd[3 + i] = np.linalg.solve(B, Pdot)
        zd[6:] = Pdot
        return zd

    def tangent_map(self, z):
        """T (8, 2): zdot = T Pdot."""
        return np.column_stack([self.velocities(z, np.array([1.0, 0.0])),
                                self.velocities(z, np.array([0.0, 1.0]))])

    # ---- rigid bodies
    def bodies(self, z, zd):
        """For each body: (mass, Jv (2, 8), centripetal acceleration (2,), inertia, Jw (8,))."""
        out = []
        for i, ch in enumerate(self.chains):
            qa, qb, wa, wb = z[i], z[3 + i], zd[i], zd[3 + i]
            Jv = np.zeros((2, 8))
            Jv[:, i] = ch["lca"] * de(qa)
            Jw = np.zeros(8)
            Jw[i] = 1.0
            out.append((ch["ma"], Jv, -ch["lca"] * e(qa) * wa**2, ch["Ia"], Jw))
            Jv = np.zeros((2, 8))
            Jv[:, i] = ch["la"] * de(qa)
            Jv[:, 3 + i] = ch["lcb"] * de(qb)
            Jw = np.zeros(8)
            Jw[3 + i] = 1.0
            out.append((ch["mb"], Jv, -ch["la"] * e(qa) * wa**2 - ch["lcb"] * e(qb) * wb**2, ch["Ib"], Jw))
        Jv = np.zeros((2, 8))
        Jv[:, 6:] = np.eye(2)
        out.append((self.mp, Jv, np.zeros(2), 0.0, np.zeros(8)))  # the payload point mass
        return out

    def mass_and_bias(self, z, zd):
        """M (8, 8) = sum m Jv^T Jv + I Jw^T Jw, h (8,) = sum Jv^T m (centripetal acceleration):
        the generalized inertia force is M zdd + h (Kane)."""
        M = np.zeros((8, 8))
        h = np.zeros(8)
        for m, Jv, cent, inertia, Jw in self.bodies(z, zd):
            M += m * Jv.T @ Jv + inertia * np.outer(Jw, Jw)
            h += m * Jv.T @ cent
        return M, h

    def kinetic_energy(self, z, zd):
        return sum(0.5 * m * np.sum((Jv @ zd) ** 2) + 0.5 * inertia * (Jw @ zd) ** 2
                   for m, Jv, _c, inertia, Jw in self.bodies(z, zd))

    def constraints(self, z, zd):
        """Phi_z (6, 8) and gamma (6,) with Phi_z zdd = gamma."""
        Phi = np.zeros((6, 8))
        gamma = np.zeros(6)
        for i, ch in enumerate(self.chains):
            r = slice(2 * i, 2 * i + 2)
            Phi[r, i] = ch["la"] * de(z[i])
            Phi[r, 3 + i] = ch["lb"] * de(z[3 + i])
            Phi[r, 6:] = -np.eye(2)
            gamma[r] = ch["la"] * e(z[i]) * zd[i] ** 2 + ch["lb"] * e(z[3 + i]) * zd[3 + i] ** 2
        return Phi, gamma

    def generalized_forces(self, zd, tau_a, f_ext):
        Q = np.zeros(8)
        for i, ch in enumerate(self.chains):
            w = zd[i]
            Q[i] = tau_a[i] - (ch["fc"] * np.sign(w) + ch["fv"] * w)
        Q[6:] = f_ext
        return Q

    def acceleration(self, P, Pdot, tau_a, f_ext):
        """Pddot from the KKT system [[M, Phi^T], [Phi, 0]] (zdd, -lambda) = (Q - h, gamma)."""
        z = self.configuration(P)
        zd = self.velocities(z, Pdot)
        M, h = self.mass_and_bias(z, zd)
        Phi, gamma = self.constraints(z, zd)
        K = np.zeros((14, 14))
        K[:8, :8], K[:8, 8:], K[8:, :8] = M, Phi.T, Phi
        sol = np.linalg.solve(K, np.concatenate([self.generalized_forces(zd, tau_a, f_ext) - h, gamma]))
        return sol[6:8]


def random_states(rng, n, vmax=0.4):
    """Poses within 2 cm of the rose (eq. 25) and random velocities."""
    t = rng.uniform(0, 2 * np.pi, n)
    r = 0.1 * np.sin(2 * t)
    P = np.column_stack([0.3 + r * np.cos(t), 0.25 + r * np.sin(t)]) + rng.uniform(-0.014, 0.014, (n, 2))
    return P, rng.uniform(-vmax, vmax, (n, 2))


def random_params(rng, modes=(1, 1, 1), payload=0.0, friction=(0.0, 0.0)):
    """Link data perturbed by up to +-40 % (no symmetry between chains 2 and 3 left)."""
    flat = ManipulatorParams().to_flat()
    out = {}
    for name, value in flat.items():
        if name[:2] in ("m_", "I_") or name.startswith("lc_"):
            out[name] = value * rng.uniform(0.6, 1.4)
    out.update({"mode_1": modes[0], "mode_2": modes[1], "mode_3": modes[2], "m_payload": payload})
    for i in (1, 2, 3):
        out[f"fc_{i}"], out[f"fv_{i}"] = friction[0] * rng.uniform(0.5, 1.5), friction[1] * rng.uniform(0.5, 1.5)
    return ManipulatorParams.from_flat(out)


# ------------------------------------------------------------------ (a) regressor

@pytest.mark.parametrize("modes", [(1, 1, 1), (1, -1, 1), (-1, -1, 1)])
def test_regressor_reproduces_model(modes):
    rng = np.random.default_rng(1)
    params = ManipulatorParams().with_modes(modes)
    model = Manipulator(params)
    theta = model.theta()
    for P, V in zip(*random_states(rng, 40)):
        st = model.evaluate(*P, *V)
        v_r, a_r = rng.normal(0, 0.3, 2), rng.normal(0, 2.0, 2)
        Y = np.array(model.regressor(st, *v_r, *a_r))
        assert Y.shape == (2, 9)
        rhs = st.M_e @ a_r + st.C_e @ v_r
        # 1e-12 of the size of the terms (both sides are sums of ~30 products of O(1-100) numbers)
        scale = np.abs(st.M_e) @ np.abs(a_r) + np.abs(st.C_e) @ np.abs(v_r)
        np.testing.assert_allclose(Y @ theta, rhs, rtol=0, atol=1e-12 * scale.max())
        np.testing.assert_allclose(model.regressor_matrix(*P, *V, v_r, a_r), Y, rtol=0, atol=0)


def test_regressor_is_linear_in_theta_of_any_mechanism():
    """Y depends on geometry only: Y of the nominal model times Theta of a model with other
    masses/inertias/centre distances gives that model's M_e a_r + C_e v_r. A mix-up in the order
    of Theta (or a p computed from the wrong link) fails here even where it could cancel for
    chains 2 and 3 of Table 1, which are identical."""
    rng = np.random.default_rng(2)
    nominal = Manipulator(ManipulatorParams())
    for P, V in zip(*random_states(rng, 20)):
        other = Manipulator(random_params(rng))
        st_o = other.evaluate(*P, *V)
        v_r, a_r = rng.normal(0, 0.3, 2), rng.normal(0, 2.0, 2)
        Y = np.array(nominal.regressor(nominal.evaluate(*P, *V), *v_r, *a_r))
        rhs = st_o.M_e @ a_r + st_o.C_e @ v_r
        scale = np.abs(st_o.M_e) @ np.abs(a_r) + np.abs(st_o.C_e) @ np.abs(v_r)
        np.testing.assert_allclose(Y @ other.theta(), rhs, rtol=0, atol=1e-12 * scale.max())


def test_regressor_excludes_payload():
    rng = np.random.default_rng(3)
    model = Manipulator(ManipulatorParams(m_payload=0.8))
    P, V = random_states(rng, 5)
    for p, v in zip(P, V):
        st = model.evaluate(*p, *v)
        a_r, v_r = rng.normal(0, 2.0, 2), rng.normal(0, 0.3, 2)
        Y = np.array(model.regressor(st, *v_r, *a_r))
        np.testing.assert_allclose(Y @ model.theta() + 0.8 * a_r, st.M_e @ a_r + st.C_e @ v_r,
                                   rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ (b) skew symmetry

@pytest.mark.parametrize("modes", [(1, 1, 1), (1, -1, -1)])
def test_Me_dot_minus_2Ce_is_skew(modes):
    rng = np.random.default_rng(4)
    model = Manipulator(random_params(rng, modes=modes, payload=0.3))
    for P, V in zip(*random_states(rng, 30)):
        st = model.evaluate(*P, *V)
        # a 1e-5 m step along the motion: FD truncation ~ (1e-5 m / 0.05 m)^2 / 6 ~ 1e-8 relative,
        # round-off ~ 1e-16 * 0.05 m / 1e-5 m ~ 1e-12 relative; the 1e-6 tolerance is far above both
        dt = 1e-5 / np.linalg.norm(V)
        Mdot = (model.evaluate(*(P + V * dt), *V).M_e - model.evaluate(*(P - V * dt), *V).M_e) / (2 * dt)
        N = Mdot - 2 * st.C_e
        scale = np.abs(Mdot).max() + np.abs(st.C_e).max()
        np.testing.assert_allclose(N + N.T, 0.0, rtol=0, atol=1e-6 * scale)
        # not vacuous: M_e changes along the motion at a rate comparable with C_e (a C_e missing
        # its Jdot or its C_i part, or with a wrong sign, fails); the antisymmetric part of C_e,
        # which skew symmetry cannot see, is pinned by the regressor and forward-dynamics tests
        assert np.abs(Mdot).max() > 0.05 * scale


# ------------------------------------------------------------------ (c) forward dynamics

@pytest.mark.parametrize("modes", ALL_MODES)
def test_forward_dynamics_equals_constrained_model(modes):
    rng = np.random.default_rng([7, *[m + 1 for m in modes]])
    params = random_params(rng, modes=modes, payload=0.4, friction=(0.1, 0.05))
    model = Manipulator(params)
    ref = ConstrainedModel(params)
    for P, V in zip(*random_states(rng, 12)):
        tau = rng.uniform(-2.0, 2.0, 3)
        f = rng.uniform(-5.0, 5.0, 2)
        expected = ref.acceleration(P, V, tau, f)
        got = np.array(model.forward_dynamics(*P, *V, tau, f))
        # both solve well-conditioned systems of size 2 and 14 (cond(KKT) < 100 here, measured):
        # 1e-9 relative leaves a margin of ~1e3 over the round-off of either
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
        # the independent configuration agrees with the library's inverse kinematics
        z = ref.configuration(P)
        qa, qb = inverse_kinematics(params, *P)
        np.testing.assert_allclose(np.angle(np.exp(1j * (z[:6] - np.concatenate([qa, qb])))), 0, atol=1e-12)


def test_forward_dynamics_velocity_terms_alone():
    """No torque, no force, no friction: Pddot = -M_e^-1 C_e Pdot only (the velocity-product
    terms are tested separately from the torque map)."""
    rng = np.random.default_rng(8)
    params = random_params(rng)
    model, ref = Manipulator(params), ConstrainedModel(params)
    for P, V in zip(*random_states(rng, 20, vmax=1.0)):
        expected = ref.acceleration(P, V, np.zeros(3), np.zeros(2))
        got = np.array(model.forward_dynamics(*P, *V, (0.0, 0.0, 0.0)))
        assert np.abs(expected).max() > 1e-3  # centripetal effects are not negligible at 1 m/s
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_task_space_inertia_equals_rigid_body_inertia():
    """M_e = T^T M T with T = dz/dP, including the payload; and 1/2 Pdot^T M_e Pdot is the sum of
    the bodies' kinetic energies."""
    rng = np.random.default_rng(9)
    params = random_params(rng, modes=(1, -1, 1), payload=0.6)
    model, ref = Manipulator(params), ConstrainedModel(params)
    for P, V in zip(*random_states(rng, 20)):
        z = ref.configuration(P)
        T = ref.tangent_map(z)
        M, _ = ref.mass_and_bias(z, T @ V)
        st = model.evaluate(*P, *V)
        np.testing.assert_allclose(st.M_e, T.T @ M @ T, rtol=1e-12, atol=1e-12 * np.abs(st.M_e).max())
        assert model.kinetic_energy(st) == pytest.approx(ref.kinetic_energy(z, T @ V), rel=1e-12)


# ------------------------------------------------------------------ (d) energy conservation

def test_free_motion_conserves_kinetic_energy():
    params = ManipulatorParams()  # no friction, no payload
    ref = ConstrainedModel(params)
    # 0.04 m/s: in 2 s the point travels ~8 cm from the centre of the rose, well inside the workspace
    start = (0.3, 0.25, 0.03, 0.025)
    plant = Plant(params, state=start, substeps=10)
    # h = 1 ms per RK4 substep; the dynamics' time scale is ~ (5 cm) / (4 cm/s) ~ 1 s, so the
    # RK4 energy error ~ (1e-3)^4 per unit time is ~1e-12: the 1e-8 bound tests the model, not RK4
    def energy():
        z = ref.configuration(np.array(plant.state[:2]))
        return ref.kinetic_energy(z, ref.velocities(z, np.array(plant.state[2:])))
    E0 = energy()
    energies, speeds, positions = [], [], []
    for k in range(200):  # 200 x 10 ms = 2 s
        plant.step(0.01 * k, 0.01, (0.0, 0.0, 0.0))
        energies.append(energy())
        speeds.append(np.hypot(*plant.state[2:]))
        positions.append(plant.state[:2])
    positions = np.array(positions)
    # stayed well inside the workspace all along: every chain reaches every recorded point with
    # |sin(q_b - q_a)| > 0.3 (the plant would also have raised WorkspaceError on leaving it)
    for P in positions:
        z = ref.configuration(P)
        assert np.all(np.isfinite(z)) and np.abs(np.sin(z[3:6] - z[:3])).min() > 0.3
    assert np.ptp(positions, axis=0).max() > 0.03  # it did move
    # the speed changes by a few % (M_e varies along the path): constant energy is not trivial
    assert (max(speeds) - min(speeds)) / max(speeds) > 0.02
    assert np.max(np.abs(np.array(energies) - E0)) <= 1e-8 * E0
    # the library's own energy function agrees
    assert plant.model.kinetic_energy(plant.evaluate()) == pytest.approx(energies[-1], rel=1e-12)


# ------------------------------------------------------------------ (e) power balance

def test_power_balance_with_torques_friction_and_force():
    fv = 0.02
    params = ManipulatorParams().with_friction(0.0, fv)
    ref = ConstrainedModel(params)
    tau = np.array([0.05, -0.03, 0.04])  # includes an internal-force (null-space) component
    F = np.array([0.1, -0.05])
    h, n = 1e-3, 1000  # 1 s, n even for Simpson
    plant = Plant(params, state=(0.3, 0.25, 0.02, -0.01), substeps=1)
    energy, power, friction, force = [], [], [], []
    for k in range(n + 1):
        P, V = np.array(plant.state[:2]), np.array(plant.state[2:])
        z = ref.configuration(P)
        zd = ref.velocities(z, V)
        w = zd[:3]
        energy.append(ref.kinetic_energy(z, zd))
        power.append((tau - fv * w) @ w + F @ V)
        friction.append(-fv * w @ w)
        force.append(F @ V)
        if k < n:
            plant.step(k * h, h, tau, F)
    dE = energy[-1] - energy[0]
    work = simpson(power, dx=h)
    # the point moved ~8 cm and the energy grew ~35x: the balance is tested on a real change
    assert abs(dE) > 10 * energy[0]
    # Simpson's error ~ h^4 f'''' / 180 and RK4's energy error ~ h^4 are both O(1e-12) relative for
    # a motion whose time scale is ~0.1 s (measured: 3e-14 at h = 1 ms, 4e-13 at 2 ms, i.e. h^4);
    # 1e-10 keeps a 1000x margin while a wrong Coriolis or friction term gives > 1e-3
    assert dE == pytest.approx(work, rel=1e-10)
    # the friction and force terms are far above the tolerance: leaving one out would fail
    assert -simpson(friction, dx=h) > 1e-4 * abs(dE)
    assert abs(simpson(force, dx=h)) > 1e-4 * abs(dE)


def test_power_balance_detects_missing_friction():
    """Sanity check of the check above: the work without the friction term does not balance."""
    fv = 0.02
    params = ManipulatorParams().with_friction(0.0, fv)
    ref = ConstrainedModel(params)
    tau = np.array([0.05, -0.03, 0.04])
    plant = Plant(params, state=(0.3, 0.25, 0.02, -0.01), substeps=1)
    E, p_no_friction = [], []
    for k in range(201):
        z = ref.configuration(np.array(plant.state[:2]))
        zd = ref.velocities(z, np.array(plant.state[2:]))
        E.append(ref.kinetic_energy(z, zd))
        p_no_friction.append(tau @ zd[:3])
        if k < 200:
            plant.step(k * 1e-3, 1e-3, tau)
    assert abs((E[-1] - E[0]) - simpson(p_no_friction, dx=1e-3)) > 1e-6 * abs(E[-1] - E[0])


# ------------------------------------------------------------------ (f) torque distribution

@pytest.mark.parametrize("modes", [(1, 1, 1), (-1, 1, -1)])
def test_minimum_norm_torque_distribution(modes):
    rng = np.random.default_rng(10)
    model = Manipulator(ManipulatorParams().with_modes(modes))
    for P, V in zip(*random_states(rng, 20)):
        st = model.evaluate(*P, *V)
        S = st.S
        tau_e = rng.normal(0, 5.0, 2)
        tau = np.array(distribute_torque(st, *tau_e))
        np.testing.assert_allclose(S.T @ tau, tau_e, rtol=0, atol=1e-12 * np.abs(tau_e).max() * np.abs(S).max())
        # orthogonal to the null space of S^T (spanned by the cross product of S's columns)
        n = np.cross(S[:, 0], S[:, 1])
        assert abs(n @ tau) <= 1e-12 * np.linalg.norm(n) * np.linalg.norm(tau)
        # numpy's minimum-norm solutions
        np.testing.assert_allclose(tau, np.linalg.pinv(S.T) @ tau_e, rtol=1e-10, atol=0)
        np.testing.assert_allclose(tau, np.linalg.lstsq(S.T, tau_e, rcond=None)[0], rtol=1e-10, atol=0)
        # any other solution is longer
        other = tau + 0.1 * n / np.linalg.norm(n)
        assert np.linalg.norm(other) > np.linalg.norm(tau)


# ------------------------------------------------------------------ (g) joint-space matrices

@pytest.mark.parametrize("modes", [(1, 1, 1), (1, -1, 1)])
def test_joint_space_matrices(modes):
    rng = np.random.default_rng(12)
    params = random_params(rng, modes=modes, payload=0.5)
    model, ref = Manipulator(params), ConstrainedModel(params)
    for P, V in zip(*random_states(rng, 15)):
        M, C = model.joint_space_matrices(*P, *V)
        st = model.evaluate(*P, *V)
        J = st.J
        np.testing.assert_allclose(J.T @ M @ J, st.M_e - 0.5 * np.eye(2), rtol=1e-12, atol=1e-12)
        # M is the rigid bodies' inertia restricted to the joint angles (order a1 a2 a3 b1 b2 b3)
        z = ref.configuration(P)
        M_ref, _ = ref.mass_and_bias(z, ref.velocities(z, V))
        np.testing.assert_allclose(M, M_ref[:6, :6], rtol=1e-13, atol=1e-15)
        # C u reproduces the centripetal forces: C(q, u) u = h restricted to the joints
        u = J @ V
        _, h_ref = ref.mass_and_bias(z, ref.velocities(z, V))
        np.testing.assert_allclose(C @ u, h_ref[:6], rtol=0, atol=1e-12 * np.abs(h_ref).max())
        # Mdot - 2C skew, Mdot by central differences along the motion (error budget as in (b))
        dt = 1e-5 / np.linalg.norm(V)
        Mdot = (model.joint_space_matrices(*(P + V * dt), *V)[0]
                - model.joint_space_matrices(*(P - V * dt), *V)[0]) / (2 * dt)
        N = Mdot - 2 * C
        np.testing.assert_allclose(N + N.T, 0.0, rtol=0, atol=1e-6 * (np.abs(Mdot).max() + np.abs(C).max()))
        # block structure: chains do not couple in joint space
        for a, b in itertools.product(range(3), repeat=2):
            if a != b:
                assert M[a, b] == M[a, 3 + b] == M[3 + a, 3 + b] == 0.0


def test_velocity_product_form_equals_the_matrix_form():
    # forward_dynamics accumulates C_e Pdot as a vector (the plant's hot path);
    # evaluate() + acceleration() form Jdot_i and C_e as matrices: two formulations.
    import dataclasses

    from rapm_cosim.model.dynamics import Manipulator
    from rapm_cosim.model.parameters import ManipulatorParams

    rng = np.random.default_rng(7)
    base = ManipulatorParams().with_friction(0.05, 0.02)
    model = Manipulator(dataclasses.replace(base, m_payload=0.5))
    for _ in range(200):
        x, y = 0.3 + rng.uniform(-0.07, 0.07), 0.25 + rng.uniform(-0.07, 0.07)
        vx, vy = rng.normal(0, 0.3, 2)
        tau = rng.normal(0, 1, 3)
        f = rng.normal(0, 2, 2)
        fast = model.forward_dynamics(x, y, vx, vy, tau, f)
        slow = model.acceleration(model.evaluate(x, y, vx, vy), tau, f)
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ mutation-run survivors
# Written for the survivors of the mutmut run (docs/testing.md; until now in tests/test_mutants_model.py),
# each against an independent expectation (exact messages, unequal or asymmetric values).

PARAMS = ManipulatorParams()


def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


STRICT = 0.999  # larger than |sin(q_b - q_a)| of every chain at the rose's centre


def test_coulomb_friction_is_zero_at_rest_and_opposes_motion():
    """-(fc sign(w) + fv w) with sign(0) = 0: no friction torque on a joint at rest."""
    model = Manipulator(PARAMS.with_friction(fc=0.3, fv=0.7))
    assert model.friction_torques(model.evaluate(0.3, 0.25, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    st = model.evaluate(0.3, 0.25, 0.05, -0.02)
    for tau, ch in zip(model.friction_torques(st), st.chains):
        w = ch.qa_dot
        assert w != 0.0
        assert tau == pytest.approx(-(0.3 * math.copysign(1.0, w) + 0.7 * w), rel=1e-15)
    # at rest the forward dynamics (friction inlined) equal the model without friction
    free = Manipulator(PARAMS)
    tau = (0.1, -0.2, 0.05)
    assert model.forward_dynamics(0.3, 0.25, 0.0, 0.0, tau) == pytest.approx(
        free.forward_dynamics(0.3, 0.25, 0.0, 0.0, tau), rel=1e-14)


def test_manipulator_min_sin_reaches_both_model_paths():
    model = Manipulator(PARAMS, min_sin=STRICT)
    with pytest.raises(SingularityError):
        model.forward_dynamics(0.3, 0.25, 0.0, 0.0, (0.0, 0.0, 0.0))
    with pytest.raises(SingularityError):
        model.evaluate(0.3, 0.25, 0.0, 0.0)


def test_plant_reset_to_a_new_state_and_back():
    plant = Plant(PARAMS)
    plant.step(0.0, 1e-3, (0.5, -0.3, 0.2))
    assert plant.state != (0.3, 0.25, 0.0, 0.0)
    plant.reset()
    assert plant.state == (0.3, 0.25, 0.0, 0.0)
    plant.reset((0.31, 0.24, 0.01, 0.0))
    assert plant.state == (0.31, 0.24, 0.01, 0.0)
    plant.step(0.0, 1e-3, (0.0, 0.0, 0.0))
    plant.reset()
    assert plant.state == (0.31, 0.24, 0.01, 0.0)  # the new initial state
    with pytest.raises(ParameterError, match=_exact("vx0 = nan is invalid: expected a finite number")):
        plant.reset((0.3, 0.25, math.nan, 0.0))


def test_plant_joint_angles_are_the_inverse_kinematics():
    plant = Plant(PARAMS, state=(0.31, 0.26, 0.0, 0.0))
    for _ in range(2):  # before any step (computed) and after one (cached)
        qa, qb = plant.joint_angles()
        want_a, want_b = kin.inverse_kinematics(PARAMS, plant.state[0], plant.state[1])
        np.testing.assert_allclose(qa, want_a, rtol=0, atol=1e-15)
        np.testing.assert_allclose(qb, want_b, rtol=0, atol=1e-15)
        plant.step(0.0, 1e-3, (0.3, 0.1, -0.2))


def test_plant_defaults_to_one_rk4_step_per_period():
    assert Plant().substeps == 1 and Plant().state == (0.3, 0.25, 0.0, 0.0)


@pytest.mark.parametrize("bad", [0, -1, 2.0, True, None, 10001])
def test_plant_substeps_must_be_a_positive_integer_within_the_cost_bound(bad):
    with pytest.raises(ParameterError, match=_exact(
            f"substeps = {bad!r} is invalid: expected an integer from 1 to MAX_SUBSTEPS = 10000 "
            "(each step costs substeps RK4 steps)")):
        Plant(substeps=bad)


def test_plant_accepts_the_largest_substeps():
    assert Plant(substeps=10000).substeps == 10000


def test_plant_joint_angles_follow_a_reset():
    """The angles cached by a step are not reused once the state changed (here by reset)."""
    plant = Plant(PARAMS)
    plant.step(0.0, 1e-3, (2.0, -1.5, 1.0))
    plant.step(1e-3, 1e-3, (2.0, -1.5, 1.0))
    moved = plant.joint_angles()
    plant.reset()
    qa, qb = plant.joint_angles()
    want_a, want_b = kin.inverse_kinematics(PARAMS, 0.3, 0.25)
    np.testing.assert_allclose(qa, want_a, rtol=0, atol=1e-15)
    np.testing.assert_allclose(qb, want_b, rtol=0, atol=1e-15)
    assert moved[0] != qa


@pytest.mark.parametrize(("tau", "f_ext", "message"), [
    ((0.0, math.nan, 0.0), (0.0, 0.0), "tau_a[1] = nan is not finite"),
    ((0.0, 0.0, 0.0), (math.inf, 0.0), "f_ext[0] = inf is not finite"),
])
def test_plant_step_names_a_non_finite_input_and_keeps_its_state(tau, f_ext, message):
    plant = Plant(PARAMS)
    with pytest.raises(InputError, match=_exact(message)):
        plant.step(0.0, 1e-3, tau, f_ext)
    assert plant.state == (0.3, 0.25, 0.0, 0.0)


@pytest.mark.parametrize(("state", "message"), [
    ((0.3, 0.25, 0.0), "state = (0.3, 0.25, 0.0) is invalid: expected (x, y, vx, vy), shape (4,)"),
    ((math.nan, 0.25, 0.0, 0.0), "x0 = nan is invalid: expected a finite number"),
    ((0.3, math.inf, 0.0, 0.0), "y0 = inf is invalid: expected a finite number"),
    ((0.3, 0.25, 0.0, -math.inf), "vy0 = -inf is invalid: expected a finite number"),
])
def test_plant_initial_state_is_checked(state, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        Plant(PARAMS, state=state)
