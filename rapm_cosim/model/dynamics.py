"""Dynamics of the manipulator (paper section II, eqs. 2-8; model-notes.md section 2).

Per chain, with c = cos(q_b - q_a), s = sin(q_b - q_a) and
p1 = I_a + m_a lc_a^2 + m_b l_a^2, p2 = m_b l_a lc_b, p3 = I_b + m_b lc_b^2::

    M_i = [[p1, p2 c], [p2 c, p3]],  C_i = [[0, -p2 s qdot_b], [p2 s qdot_a, 0]]      (eq. 2)

Task space (eqs. 5-7), with the payload point mass m_p at P and friction at the
actuated joints::

    M_e = sum_i J_i^T M_i J_i + m_p I,   C_e = sum_i J_i^T (M_i Jdot_i + C_i J_i)
    M_e Pddot + C_e Pdot = S^T (tau_a + tau_friction) + F_ext

:class:`Manipulator` is the hot-path object used by the plant and the
controllers: it caches the constants of a :class:`ManipulatorParams` and
evaluates everything with scalar ``math`` (measured: see docs/benchmarks.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rapm_cosim.model.kinematics import (
    DEFAULT_MIN_SIN,
    chain_jacobian,
    chain_jacobian_derivative,
    chain_pose,
    geometries,
)
from rapm_cosim.model.parameters import ManipulatorParams

_new_tuple = tuple.__new__


class ChainState(NamedTuple):
    """One chain at a state (P, Pdot): joint angles [rad] and rates [rad/s], its Jacobian
    J_i = (j11, j12, j21, j22) (row-major, (qdot_a, qdot_b) = J_i Pdot) and dJ_i/dt, and
    cos / sin of the relative angle q_b - q_a."""

    qa: float
    qb: float
    qa_dot: float
    qb_dot: float
    jac: tuple[float, float, float, float]
    jac_dot: tuple[float, float, float, float]
    cos_rel: float
    sin_rel: float


class TaskSpaceState:
    """Everything the model knows at one state (P, Pdot): joint angles and rates, the
    chains' Jacobians, and the task-space M_e, C_e and S.

    Scalar fields are for the hot path; the properties return numpy arrays.
    ``chains`` holds one :class:`ChainState` per chain.
    """

    __slots__ = ("x", "y", "vx", "vy", "chains", "me11", "me12", "me22",
                 "ce11", "ce12", "ce21", "ce22")
    x: float
    y: float
    vx: float
    vy: float
    chains: list[ChainState]
    me11: float
    me12: float
    me22: float
    ce11: float
    ce12: float
    ce21: float
    ce22: float

    # ---- numpy views (not used on the hot path)
    @property
    def M_e(self) -> np.ndarray:
        """Task-space inertia matrix (2, 2) (paper eq. 6)."""
        return np.array([[self.me11, self.me12], [self.me12, self.me22]])

    @property
    def C_e(self) -> np.ndarray:
        """Task-space Coriolis/centrifugal matrix (2, 2) (paper eq. 6)."""
        return np.array([[self.ce11, self.ce12], [self.ce21, self.ce22]])

    @property
    def S(self) -> np.ndarray:
        """Actuated Jacobian (3, 2): qdot_a = S Pdot (paper eq. 4)."""
        return np.array([[ch.jac[0], ch.jac[1]] for ch in self.chains])

    @property
    def J(self) -> np.ndarray:
        """Full Jacobian (6, 2), joint order a1 a2 a3 b1 b2 b3 (paper eq. 4)."""
        rows = [ch.jac[:2] for ch in self.chains] + [ch.jac[2:] for ch in self.chains]
        return np.array(rows)

    @property
    def J_dot(self) -> np.ndarray:
        """dJ/dt (6, 2) along the current motion."""
        rows = [ch.jac_dot[:2] for ch in self.chains] + [ch.jac_dot[2:] for ch in self.chains]
        return np.array(rows)

    @property
    def qa(self) -> np.ndarray:
        """Actuated joint angles (3,) [rad]."""
        return np.array([ch.qa for ch in self.chains])

    @property
    def qb(self) -> np.ndarray:
        """Passive joint angles (3,) [rad]."""
        return np.array([ch.qb for ch in self.chains])

    @property
    def qa_dot(self) -> np.ndarray:
        """Actuated joint rates (3,) [rad/s]."""
        return np.array([ch.qa_dot for ch in self.chains])

    @property
    def qb_dot(self) -> np.ndarray:
        """Passive joint rates (3,) [rad/s]."""
        return np.array([ch.qb_dot for ch in self.chains])


class Manipulator:
    """The dynamic model of one mechanism (immutable parameters, cached constants).

    ``min_sin``: poses closer than that to a chain's serial singularity raise
    SingularityError (see :mod:`rapm_cosim.model.kinematics`).
    """

    def __init__(self, params: ManipulatorParams | None = None, min_sin: float = DEFAULT_MIN_SIN) -> None:
        self.params = params if params is not None else ManipulatorParams()
        self.min_sin = float(min_sin)
        self._geom = geometries(self.params)
        self._p = tuple((c.p1, c.p2, c.p3) for c in self.params.chains)
        self._friction = tuple((c.fc, c.fv) for c in self.params.chains)
        self.m_payload = self.params.m_payload

    # ------------------------------------------------------------------ parameters
    def theta(self) -> np.ndarray:
        """Theta (9,): (p1, p2, p3) of chains 1, 2, 3, the parameters the regressor multiplies (eq. 8)."""
        return np.array(self.params.theta())

    # ------------------------------------------------------------------ model
    def evaluate(self, x: float, y: float, vx: float, vy: float) -> TaskSpaceState:
        """Kinematics and the task-space model M_e, C_e, S at (P, Pdot) (paper eqs. 2, 4-7).

        M_e = sum_i J_i^T M_i J_i + m_p I,  C_e = sum_i J_i^T (M_i Jdot_i + C_i J_i).
        Raises WorkspaceError / SingularityError for a pose no chain configuration reaches.
        """
        st = TaskSpaceState()
        st.x, st.y, st.vx, st.vy = x, y, vx, vy
        me11 = me22 = self.m_payload
        me12 = 0.0
        ce11 = ce12 = ce21 = ce22 = 0.0
        chains: list[ChainState] = []
        min_sin = self.min_sin
        for g, (p1, p2, p3) in zip(self._geom, self._p):
            qa, qb, ca, sa, cb, sb, c, s = chain_pose(g, x, y, min_sin)
            jac = chain_jacobian(g, ca, sa, cb, sb)
            j11, j12, j21, j22 = jac
            wa = j11 * vx + j12 * vy
            wb = j21 * vx + j22 * vy
            jd = chain_jacobian_derivative(g, ca, sa, cb, sb, jac, wa, wb)
            d11, d12, d21, d22 = jd
            m12 = p2 * c
            # M_i J_i
            mj11 = p1 * j11 + m12 * j21
            mj12 = p1 * j12 + m12 * j22
            mj21 = m12 * j11 + p3 * j21
            mj22 = m12 * j12 + p3 * j22
            me11 += j11 * mj11 + j21 * mj21
            me12 += j11 * mj12 + j21 * mj22
            me22 += j12 * mj12 + j22 * mj22
            # N = M_i Jdot_i + C_i J_i,  C_i = [[0, -p2 s wb], [p2 s wa, 0]]
            kb = -p2 * s * wb
            ka = p2 * s * wa
            n11 = p1 * d11 + m12 * d21 + kb * j21
            n12 = p1 * d12 + m12 * d22 + kb * j22
            n21 = m12 * d11 + p3 * d21 + ka * j11
            n22 = m12 * d12 + p3 * d22 + ka * j12
            ce11 += j11 * n11 + j21 * n21
            ce12 += j11 * n12 + j21 * n22
            ce21 += j12 * n11 + j22 * n21
            ce22 += j12 * n12 + j22 * n22
            # tuple.__new__ instead of ChainState(...): 0.16 us against 0.37 us per call,
            # measured with timeit (12 calls per RK4 step of the plant)
            chains.append(_new_tuple(ChainState, (qa, qb, wa, wb, jac, jd, c, s)))
        st.chains = chains
        st.me11, st.me12, st.me22 = me11, me12, me22
        st.ce11, st.ce12, st.ce21, st.ce22 = ce11, ce12, ce21, ce22
        return st

    def joint_space_matrices(self, x: float, y: float, vx: float, vy: float) -> tuple[np.ndarray, np.ndarray]:
        """M (6, 6) and C (6, 6) of the joint-space model M udot + C u = tau (paper eq. 3),
        joint order a1 a2 a3 b1 b2 b3, block-assembled from the chains' M_i, C_i (eq. 2)."""
        st = self.evaluate(x, y, vx, vy)
        M = np.zeros((6, 6))
        C = np.zeros((6, 6))
        for k, ((p1, p2, p3), (_qa, _qb, wa, wb, _j, _jd, c, s)) in enumerate(zip(self._p, st.chains)):
            a, b = k, 3 + k
            M[a, a], M[a, b], M[b, a], M[b, b] = p1, p2 * c, p2 * c, p3
            C[a, b] = -p2 * s * wb
            C[b, a] = p2 * s * wa
        return M, C

    def friction_torques(self, st: TaskSpaceState) -> tuple[float, float, float]:
        """Friction torque at each actuated joint [N m]: -(fc sign(qdot_a) + fv qdot_a)."""
        out = []
        for (fc, fv), ch in zip(self._friction, st.chains):
            w = ch.qa_dot
            out.append(-(fc * (1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0)) + fv * w))
        return out[0], out[1], out[2]

    def acceleration(self, st: TaskSpaceState, tau_a: Sequence[float],
                     f_ext: Sequence[float] = (0.0, 0.0)) -> tuple[float, float]:
        """Forward dynamics (paper eq. 7 solved for Pddot):
        M_e Pddot = S^T (tau_a + tau_friction) + F_ext - C_e Pdot. Returns (ax, ay) [m/s^2]."""
        fx = f_ext[0] - (st.ce11 * st.vx + st.ce12 * st.vy)
        fy = f_ext[1] - (st.ce21 * st.vx + st.ce22 * st.vy)
        for ch, t, f in zip(st.chains, tau_a, self.friction_torques(st)):
            jac = ch.jac
            fx += jac[0] * (t + f)
            fy += jac[1] * (t + f)
        det = st.me11 * st.me22 - st.me12 * st.me12
        return (st.me22 * fx - st.me12 * fy) / det, (st.me11 * fy - st.me12 * fx) / det

    def forward_dynamics(self, x: float, y: float, vx: float, vy: float, tau_a: Sequence[float],
                         f_ext: Sequence[float] = (0.0, 0.0)) -> tuple[float, float]:
        """End-effector acceleration (ax, ay) [m/s^2] under actuator torques ``tau_a`` [N m],
        friction and an external force ``f_ext`` [N] at P (paper eq. 7 solved for Pddot):
        M_e Pddot = S^T (tau_a + tau_friction) + F_ext - C_e Pdot.

        Velocity-product form, the plant's hot path: C_e Pdot is accumulated as the vector
        sum_i J_i^T (M_i Jdot_i Pdot + C_i w_i), with Jdot_i Pdot = -J_i (Bdot_i w_i) and
        Bdot_i w_i = -(l_a w_a^2 e(q_a) + l_b w_b^2 e(q_b)), instead of forming Jdot_i and
        C_e as matrices (:meth:`evaluate` + :meth:`acceleration`, tested equal to 1e-12).
        Measured: 5.8 us against 7.8 us per call (rows 5 and 6 of benchmarks/bench_model.py).
        """
        me11 = me22 = self.m_payload
        me12 = 0.0
        fx, fy = f_ext[0], f_ext[1]
        min_sin = self.min_sin
        for g, (p1, p2, p3), (fc, fv), t in zip(self._geom, self._p, self._friction, tau_a):
            _qa, _qb, ca, sa, cb, sb, c, s = chain_pose(g, x, y, min_sin)
            j11, j12, j21, j22 = chain_jacobian(g, ca, sa, cb, sb)
            wa = j11 * vx + j12 * vy
            wb = j21 * vx + j22 * vy
            ka = g.la * wa * wa
            kb = g.lb * wb * wb
            bx = -(ka * ca + kb * cb)          # Bdot_i w_i
            by = -(ka * sa + kb * sb)
            da = -(j11 * bx + j12 * by)        # Jdot_i Pdot = -J_i Bdot_i w_i
            db = -(j21 * bx + j22 * by)
            m12 = p2 * c
            na = p1 * da + m12 * db - p2 * s * wb * wb   # M_i Jdot_i Pdot + C_i w_i
            nb = m12 * da + p3 * db + p2 * s * wa * wa
            # actuator torque plus friction -(fc sign(w) + fv w), friction_torques inlined (hot path)
            tt = t - fv * wa - (fc if wa > 0.0 else (-fc if wa < 0.0 else 0.0))
            fx += j11 * tt - (j11 * na + j21 * nb)
            fy += j12 * tt - (j12 * na + j22 * nb)
            mj11 = p1 * j11 + m12 * j21
            mj12 = p1 * j12 + m12 * j22
            mj21 = m12 * j11 + p3 * j21
            mj22 = m12 * j12 + p3 * j22
            me11 += j11 * mj11 + j21 * mj21
            me12 += j11 * mj12 + j21 * mj22
            me22 += j12 * mj12 + j22 * mj22
        det = me11 * me22 - me12 * me12
        return (me22 * fx - me12 * fy) / det, (me11 * fy - me12 * fx) / det

    def kinetic_energy(self, st: TaskSpaceState) -> float:
        """T = 1/2 Pdot^T M_e Pdot [J]."""
        vx, vy = st.vx, st.vy
        return 0.5 * (st.me11 * vx * vx + 2.0 * st.me12 * vx * vy + st.me22 * vy * vy)

    def regressor(self, st: TaskSpaceState, vrx: float, vry: float,
                  arx: float, ary: float) -> tuple[list[float], list[float]]:
        """Regressor Y (2 x 9) with Y Theta = M_e a_r + C_e v_r (payload excluded) (paper eq. 8).

        Per chain, v = J_i v_r, a = J_i a_r + Jdot_i v_r and w the actual joint rates::

            W_i = [[a_a, c a_b - s w_b v_b, 0], [0, c a_a + s w_a v_a, a_b]],  Y = [J_1^T W_1, J_2^T W_2, J_3^T W_3]

        The C_e terms use the actual joint rates w, so Y Theta equals M_e a_r + C_e v_r
        with C_e evaluated at the actual velocity. Returned as two rows of 9 floats.
        """
        row_x: list[float] = []
        row_y: list[float] = []
        for (_qa, _qb, wa, wb, jac, jd, c, s) in st.chains:
            j11, j12, j21, j22 = jac
            d11, d12, d21, d22 = jd
            va = j11 * vrx + j12 * vry
            vb = j21 * vrx + j22 * vry
            aa = j11 * arx + j12 * ary + d11 * vrx + d12 * vry
            ab = j21 * arx + j22 * ary + d21 * vrx + d22 * vry
            w12 = c * ab - s * wb * vb
            w22 = c * aa + s * wa * va
            # J^T W with W = [[aa, w12, 0], [0, w22, ab]]
            row_x += [j11 * aa, j11 * w12 + j21 * w22, j21 * ab]
            row_y += [j12 * aa, j12 * w12 + j22 * w22, j22 * ab]
        return row_x, row_y

    def regressor_matrix(self, x: float, y: float, vx: float, vy: float,
                         v_r: Sequence[float], a_r: Sequence[float]) -> np.ndarray:
        """Y (2, 9) as a numpy array (see :meth:`regressor`)."""
        rx, ry = self.regressor(self.evaluate(x, y, vx, vy), v_r[0], v_r[1], a_r[0], a_r[1])
        return np.array([rx, ry])


def distribute_torque(st: TaskSpaceState, tau_ex: float, tau_ey: float) -> tuple[float, float, float]:
    """Minimum-norm actuator torques for a task-space force: tau_a = S (S^T S)^-1 tau_e.

    The redundant map tau_a -> S^T tau_a is 3 -> 2; this is the solution of least
    Euclidean norm (model-notes section 2). Returns (tau_a1, tau_a2, tau_a3) [N m].
    """
    s = [ch.jac for ch in st.chains]
    g11 = s[0][0] ** 2 + s[1][0] ** 2 + s[2][0] ** 2
    g12 = s[0][0] * s[0][1] + s[1][0] * s[1][1] + s[2][0] * s[2][1]
    g22 = s[0][1] ** 2 + s[1][1] ** 2 + s[2][1] ** 2
    det = g11 * g22 - g12 * g12
    ux = (g22 * tau_ex - g12 * tau_ey) / det
    uy = (g11 * tau_ey - g12 * tau_ex) / det
    return (s[0][0] * ux + s[0][1] * uy, s[1][0] * ux + s[1][1] * uy, s[2][0] * ux + s[2][1] * uy)

