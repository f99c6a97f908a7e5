"""Kinematics of the three 2R chains: inverse and forward kinematics, Jacobians (paper eq. 4).

Angles are absolute (model-notes.md section 1). For chain i with base A_i,
proximal link length l_a and distal link length l_b::

    P = A_i + l_a (cos q_a, sin q_a) + l_b (cos q_b, sin q_b)

The scalar functions (``chain_*``) are the hot path used by the plant and the
controllers (plain ``math`` on floats: for 2x2 work it is several times faster
than numpy, see docs/benchmarks.md). The array functions (``jacobian``,
``actuated_jacobian``, ...) are the public, numpy-returning API built on them.

Joint order of stacked quantities is the paper's: a1 a2 a3 b1 b2 b3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rapm_cosim.common.errors import ParameterError, SingularityError, WorkspaceError
from rapm_cosim.model.parameters import Chain, ManipulatorParams

#: Poses with |sin(q_b - q_a)| below this (about 0.57 deg from a folded or
#: stretched chain) are treated as singular: J_i has entries of order 1/(l sin).
DEFAULT_MIN_SIN = 1e-2


class ChainGeometry(NamedTuple):
    """The kinematic constants of one chain."""

    number: int  # the chain, 1..3 (not "index": that is tuple.index)
    ax: float
    ay: float
    la: float
    lb: float
    mode: int

    @classmethod
    def of(cls, chain: Chain) -> ChainGeometry:
        return cls(chain.index, chain.base_x, chain.base_y, chain.a.l, chain.b.l, chain.mode)


def geometries(params: ManipulatorParams) -> tuple[ChainGeometry, ChainGeometry, ChainGeometry]:
    """The three chains' kinematic constants."""
    g = tuple(ChainGeometry.of(c) for c in params.chains)
    return (g[0], g[1], g[2])


def chain_pose(g: ChainGeometry, x: float, y: float, min_sin: float = DEFAULT_MIN_SIN
               ) -> tuple[float, float, float, float, float, float, float, float]:
    """Inverse kinematics of chain ``g`` with its tip at P = (x, y), with the trigonometric
    values the Jacobians need: (q_a, q_b, cos q_a, sin q_a, cos q_b, sin q_b, c, s) with
    c = cos(q_b - q_a), s = sin(q_b - q_a).

    q_a = atan2(d_y, d_x) + sigma acos((D^2 + l_a^2 - l_b^2) / (2 l_a D)), d = P - A,
    q_b = atan2(P - E), E = A + l_a (cos q_a, sin q_a)   (model-notes section 1).

    Raises WorkspaceError when P is out of the chain's reach and
    SingularityError when |sin(q_b - q_a)| < ``min_sin``; never returns NaN.
    """
    dx = x - g.ax
    dy = y - g.ay
    d2 = dx * dx + dy * dy
    dist = math.sqrt(d2)
    la, lb = g.la, g.lb
    if not (math.isfinite(x) and math.isfinite(y)):
        raise WorkspaceError(g.number, (x, y), "the pose is not finite")
    if dist > la + lb:
        raise WorkspaceError(g.number, (x, y), f"distance to the base {dist:.6g} m > l_a + l_b = {la + lb:.6g} m")
    if dist < abs(la - lb) or dist < 1e-12:
        raise WorkspaceError(g.number, (x, y), f"distance to the base {dist:.6g} m < |l_a - l_b| = {abs(la - lb):.6g} m")
    cos_arg = (d2 + la * la - lb * lb) / (2.0 * la * dist)
    cos_arg = 1.0 if cos_arg > 1.0 else (-1.0 if cos_arg < -1.0 else cos_arg)
    qa = math.atan2(dy, dx) + g.mode * math.acos(cos_arg)
    ca, sa = math.cos(qa), math.sin(qa)
    # P - E has length l_b by construction: its direction gives cos q_b, sin q_b directly
    cb = (dx - la * ca) / lb
    sb = (dy - la * sa) / lb
    qb = math.atan2(sb, cb)
    s = sb * ca - cb * sa
    if abs(s) < min_sin:
        raise SingularityError(g.number, (x, y), f"|sin(q_b - q_a)| = {abs(s):.3g} < {min_sin:g} (serial singularity)")
    return qa, qb, ca, sa, cb, sb, cb * ca + sb * sa, s


def chain_inverse_kinematics(g: ChainGeometry, x: float, y: float,
                             min_sin: float = DEFAULT_MIN_SIN) -> tuple[float, float]:
    """Joint angles (q_a, q_b) [rad] of chain ``g`` with its tip at P = (x, y) (see :func:`chain_pose`)."""
    pose = chain_pose(g, x, y, min_sin)
    return pose[0], pose[1]


def chain_jacobian(g: ChainGeometry, ca: float, sa: float, cb: float, sb: float) -> tuple[float, float, float, float]:
    """J_i = B_i^-1 as (j11, j12, j21, j22): (qdot_a, qdot_b) = J_i Pdot (paper eq. 4), from
    the cosines and sines of q_a and q_b.

    B_i = [[-l_a sin q_a, -l_b sin q_b], [l_a cos q_a, l_b cos q_b]],
    det B_i = l_a l_b sin(q_b - q_a).
    """
    s = sb * ca - cb * sa
    ia = 1.0 / (g.la * s)
    ib = 1.0 / (g.lb * s)
    return cb * ia, sb * ia, -ca * ib, -sa * ib


def chain_jacobian_derivative(g: ChainGeometry, ca: float, sa: float, cb: float, sb: float,
                              jac: tuple[float, float, float, float],
                              wa: float, wb: float) -> tuple[float, float, float, float]:
    """Jdot_i = -J_i Bdot_i J_i as (d11, d12, d21, d22), for joint rates (wa, wb) (model-notes s. 1)."""
    j11, j12, j21, j22 = jac
    ka = g.la * wa
    kb = g.lb * wb
    # Bdot = [[-ka cos qa, -kb cos qb], [-ka sin qa, -kb sin qb]]
    b11, b12 = -ka * ca, -kb * cb
    b21, b22 = -ka * sa, -kb * sb
    # T = Bdot J
    t11 = b11 * j11 + b12 * j21
    t12 = b11 * j12 + b12 * j22
    t21 = b21 * j11 + b22 * j21
    t22 = b21 * j12 + b22 * j22
    return (-(j11 * t11 + j12 * t21), -(j11 * t12 + j12 * t22),
            -(j21 * t11 + j22 * t21), -(j21 * t12 + j22 * t22))


# --------------------------------------------------------------------------- array API

def inverse_kinematics(params: ManipulatorParams, x: float, y: float,
                       min_sin: float = DEFAULT_MIN_SIN) -> tuple[np.ndarray, np.ndarray]:
    """Actuated angles q_a (3,) and passive angles q_b (3,) [rad] for P = (x, y)."""
    qa, qb = np.empty(3), np.empty(3)
    for k, g in enumerate(geometries(params)):
        qa[k], qb[k] = chain_inverse_kinematics(g, float(x), float(y), min_sin)
    return qa, qb


def forward_kinematics(params: ManipulatorParams, qa: Sequence[float],
                       tol: float = 1e-9, min_sin: float = DEFAULT_MIN_SIN) -> tuple[float, float]:
    """End-effector P = (x, y) [m] from the three actuated angles q_a [rad].

    The elbows E_i = A_i + l_a,i (cos q_a,i, sin q_a,i) are known, and P lies at
    distance l_b,i from each: subtracting the circle equations pairwise gives
    two linear equations for P. The result is then checked against all three
    chains (|P - E_i| = l_b,i within ``tol``) and against the working modes (the
    inverse kinematics of P gives back q_a); otherwise ParameterError names the
    chain that disagrees.
    """
    if len(qa) != 3:
        raise ParameterError("qa", qa, "three actuated angles, shape (3,)")
    gs = geometries(params)
    ex = [g.ax + g.la * math.cos(q) for g, q in zip(gs, qa)]
    ey = [g.ay + g.la * math.sin(q) for g, q in zip(gs, qa)]
    rows, rhs = [], []
    for k in (1, 2):
        rows.append((2.0 * (ex[k] - ex[0]), 2.0 * (ey[k] - ey[0])))
        rhs.append(gs[0].lb ** 2 - gs[k].lb ** 2 + ex[k] ** 2 - ex[0] ** 2 + ey[k] ** 2 - ey[0] ** 2)
    det = rows[0][0] * rows[1][1] - rows[0][1] * rows[1][0]
    if abs(det) < 1e-12:
        raise ParameterError("qa", tuple(qa), "angles whose three elbows are not collinear")
    x = (rhs[0] * rows[1][1] - rows[0][1] * rhs[1]) / det
    y = (rows[0][0] * rhs[1] - rhs[0] * rows[1][0]) / det
    for k, g in enumerate(gs):
        gap = math.hypot(x - ex[k], y - ey[k]) - g.lb
        if abs(gap) > tol:
            raise ParameterError(f"qa[{k}]", float(qa[k]),
                                 f"angles consistent with a closed loop (chain {g.number} misses P by {gap:.3g} m)")
        qa_back, _ = chain_inverse_kinematics(g, x, y, min_sin)
        if abs(math.remainder(qa_back - qa[k], 2.0 * math.pi)) > max(1e3 * tol, 1e-6):
            raise ParameterError(f"qa[{k}]", float(qa[k]),
                                 f"an angle of working mode {g.mode:+d} for chain {g.number}")
    return x, y


def jacobian(params: ManipulatorParams, x: float, y: float,
             min_sin: float = DEFAULT_MIN_SIN) -> np.ndarray:
    """J (6, 2): (qdot_a1, qdot_a2, qdot_a3, qdot_b1, qdot_b2, qdot_b3) = J Pdot (paper eq. 4)."""
    out = np.empty((6, 2))
    for k, g in enumerate(geometries(params)):
        _qa, _qb, ca, sa, cb, sb, _c, _s = chain_pose(g, float(x), float(y), min_sin)
        j11, j12, j21, j22 = chain_jacobian(g, ca, sa, cb, sb)
        out[k] = (j11, j12)
        out[3 + k] = (j21, j22)
    return out


def actuated_jacobian(params: ManipulatorParams, x: float, y: float,
                      min_sin: float = DEFAULT_MIN_SIN) -> np.ndarray:
    """S (3, 2): qdot_a = S Pdot, the actuated rows of J (paper eq. 4)."""
    return jacobian(params, x, y, min_sin)[:3]


def jacobian_derivative(params: ManipulatorParams, x: float, y: float, vx: float, vy: float,
                        min_sin: float = DEFAULT_MIN_SIN) -> np.ndarray:
    """dJ/dt (6, 2) along the motion with end-effector velocity (vx, vy)."""
    out = np.empty((6, 2))
    for k, g in enumerate(geometries(params)):
        _qa, _qb, ca, sa, cb, sb, _c, _s = chain_pose(g, float(x), float(y), min_sin)
        jac = chain_jacobian(g, ca, sa, cb, sb)
        wa = jac[0] * vx + jac[1] * vy
        wb = jac[2] * vx + jac[3] * vy
        d11, d12, d21, d22 = chain_jacobian_derivative(g, ca, sa, cb, sb, jac, wa, wb)
        out[k] = (d11, d12)
        out[3 + k] = (d21, d22)
    return out


def check_pose(params: ManipulatorParams, x: float, y: float, min_sin: float = DEFAULT_MIN_SIN) -> None:
    """Raise WorkspaceError / SingularityError (naming the chain and the pose) unless every
    chain reaches P = (x, y) away from its serial singularity."""
    for g in geometries(params):
        chain_inverse_kinematics(g, float(x), float(y), min_sin)


def transmission_condition(params: ManipulatorParams, x: float, y: float,
                           min_sin: float = DEFAULT_MIN_SIN) -> float:
    """cond(S) at P: how far the pose is from a parallel (actuation) singularity."""
    return float(np.linalg.cond(actuated_jacobian(params, x, y, min_sin)))
