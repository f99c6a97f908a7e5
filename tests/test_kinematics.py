"""Kinematics: inverse/forward kinematics, J, S, Jdot, workspace and singularity errors.

The checks are geometric (the chain closes at P, the elbow lies on the side the working mode
says) or numerical (finite differences), so they do not re-use the formulas under test.
Reference numbers are typed in from model-notes.md section 1.
"""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError, SingularityError, WorkspaceError
from rapm_cosim.model import kinematics as kin
from rapm_cosim.model.dynamics import Manipulator
from rapm_cosim.model.kinematics import (
    actuated_jacobian,
    check_pose,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    jacobian_derivative,
    transmission_condition,
)
from rapm_cosim.model.parameters import ManipulatorParams

BASES = np.array([(0.0, 0.25), (0.4330, 0.0), (0.4330, 0.5)])  # paper section II.A
L = 0.244  # every link length, Table 1
ALL_MODES = list(itertools.product((1, -1), repeat=3))


def rose(t):
    """Paper eq. 25, typed in here."""
    r = 0.1 * np.sin(2 * t)
    return 0.3 + r * np.cos(t), 0.25 + r * np.sin(t)


def rose_neighbourhood(rng, n, radius=0.03):
    """n points within ``radius`` of random points of the rose."""
    t = rng.uniform(0, 2 * np.pi, n)
    x, y = rose(t)
    rho = radius * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([x + rho * np.cos(phi), y + rho * np.sin(phi)])


def wrap(a):
    """Angle difference mapped to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


def e(q):
    return np.array([np.cos(q), np.sin(q)])


def own_S(qa, qb):
    """S (3, 2) from the velocity constraint Pdot = B_i (qdot_a, qdot_b), solved with numpy."""
    rows = []
    for k in range(3):
        B = np.array([[-L * np.sin(qa[k]), -L * np.sin(qb[k])], [L * np.cos(qa[k]), L * np.cos(qb[k])]])
        rows.append(np.linalg.inv(B)[0])
    return np.array(rows)


# ------------------------------------------------------------------ inverse kinematics

def test_ik_reference_pose_model_notes():
    qa, qb = inverse_kinematics(ManipulatorParams(), 0.3, 0.25)
    # model-notes prints 2 decimals in degrees: half a unit of the last digit
    np.testing.assert_allclose(np.degrees(qa), [52.07, 172.54, -63.48], rtol=0, atol=0.005)
    np.testing.assert_allclose(np.degrees(qb), [-52.07, 63.48, -172.54], rtol=0, atol=0.005)


def _check_ik_geometry(params, P, qa, qb):
    """The chain closes at P (tip = A + l_a e(q_a) + l_b e(q_b)) and the elbow lies on the
    working mode's side of the line A -> P: cross(P - A, E - A) has the sign of the mode."""
    for k, chain in enumerate(params.chains):
        A = BASES[k]
        E = A + L * e(qa[k])
        tip = E + L * e(qb[k])
        np.testing.assert_allclose(tip, P, rtol=0, atol=1e-13)  # round-off of m-sized sums
        d, r = P - A, E - A
        assert np.sign(d[0] * r[1] - d[1] * r[0]) == chain.mode


@pytest.mark.parametrize("modes", ALL_MODES)
def test_ik_geometry_and_fk_round_trip(modes):
    params = ManipulatorParams().with_modes(modes)
    rng = np.random.default_rng([m + 2 for m in modes])
    for P in rose_neighbourhood(rng, 60):
        qa, qb = inverse_kinematics(params, *P)
        assert np.all(np.isfinite(qa)) and np.all(np.isfinite(qb))
        _check_ik_geometry(params, P, qa, qb)
        # FK inverts IK: the 2x2 linear solve is well conditioned here, 1e-12 m is ~1e4 eps
        np.testing.assert_allclose(forward_kinematics(params, qa), P, rtol=0, atol=1e-12)
        # angles shifted by full turns describe the same configuration
        np.testing.assert_allclose(forward_kinematics(params, qa + 2 * np.pi * np.array([1, -1, 2])),
                                   P, rtol=0, atol=1e-12)


def test_fk_rejects_inconsistent_angles():
    params = ManipulatorParams()
    qa, _ = inverse_kinematics(params, 0.31, 0.27)
    for k in range(3):
        bad = qa.copy()
        bad[k] += 1e-3  # elbow moves 0.24 mm: the three circles no longer meet
        with pytest.raises(ParameterError, match=r"^qa\[\d\] = .* is invalid: expected angles consistent with a closed loop \(chain \d misses P by"):
            forward_kinematics(params, bad)
    with pytest.raises(ParameterError, match=r"^qa = .* is invalid: expected three actuated angles, shape \(3,\)$"):
        forward_kinematics(params, qa[:2])
    # closed-loop angles, but chain 2 in the other working mode than the parameters say
    qa_other, _ = inverse_kinematics(params.with_modes((1, -1, 1)), 0.31, 0.27)
    assert abs(wrap(qa_other[1] - qa[1])) > 0.1
    with pytest.raises(ParameterError, match=r"^qa\[1\] = .* is invalid: expected an angle of working mode \+1 for chain 2$") as err:
        forward_kinematics(params, qa_other)
    assert "qa[1]" in str(err.value)
    # and accepted with the matching modes
    np.testing.assert_allclose(forward_kinematics(params.with_modes((1, -1, 1)), qa_other),
                               (0.31, 0.27), atol=1e-12)


# ------------------------------------------------------------------ Jacobians

@pytest.mark.parametrize("modes", [(1, 1, 1), (-1, 1, -1), (1, -1, -1)])
def test_jacobian_against_finite_differences_of_ik(modes):
    params = ManipulatorParams().with_modes(modes)
    rng = np.random.default_rng(11)
    h = 1e-6  # m; truncation ~ (h / 0.05 m)^2 ~ 4e-10 rel., round-off ~ 1e-16 / h ~ 1e-10 rad/m
    for P in rose_neighbourhood(rng, 25):
        J = jacobian(params, *P)
        S = actuated_jacobian(params, *P)
        assert J.shape == (6, 2) and S.shape == (3, 2)
        fd = np.empty((6, 2))
        for col in range(2):
            dP = np.zeros(2)
            dP[col] = h
            qa_p, qb_p = inverse_kinematics(params, *(P + dP))
            qa_m, qb_m = inverse_kinematics(params, *(P - dP))
            fd[:, col] = wrap(np.concatenate([qa_p - qa_m, qb_p - qb_m])) / (2 * h)
        np.testing.assert_allclose(J, fd, rtol=0, atol=1e-7 * np.abs(fd).max())
        np.testing.assert_allclose(S, fd[:3], rtol=0, atol=1e-7 * np.abs(fd).max())


@pytest.mark.parametrize("modes", [(1, 1, 1), (1, -1, 1)])
def test_jacobian_derivative_against_finite_differences(modes):
    params = ManipulatorParams().with_modes(modes)
    rng = np.random.default_rng(5)
    for P in rose_neighbourhood(rng, 25):
        v = rng.normal(0, 0.3, 2)
        dt = 1e-6 / np.linalg.norm(v)  # a 1 um step along the motion (same error budget as above)
        fd = (jacobian(params, *(P + v * dt)) - jacobian(params, *(P - v * dt))) / (2 * dt)
        Jd = jacobian_derivative(params, *P, *v)
        np.testing.assert_allclose(Jd, fd, rtol=0, atol=1e-6 * np.abs(fd).max())
        # the Manipulator's cached state agrees with the array API
        st = Manipulator(params).evaluate(*P, *v)
        np.testing.assert_allclose(st.J_dot, Jd, rtol=1e-14, atol=1e-14 * np.abs(Jd).max())


def test_joint_rates_reproduce_the_tip_velocity():
    """w = J Pdot, put into each chain's own velocity P' = l_a w_a e'(q_a) + l_b w_b e'(q_b)."""
    params = ManipulatorParams()
    rng = np.random.default_rng(2)
    for P in rose_neighbourhood(rng, 20):
        v = rng.normal(0, 0.3, 2)
        qa, qb = inverse_kinematics(params, *P)
        w = jacobian(params, *P) @ v
        for k in range(3):
            tip_v = L * w[k] * np.array([-np.sin(qa[k]), np.cos(qa[k])]) + \
                L * w[3 + k] * np.array([-np.sin(qb[k]), np.cos(qb[k])])
            np.testing.assert_allclose(tip_v, v, rtol=0, atol=1e-14)


# ------------------------------------------------------------------ errors

def _no_nan_or_workspace_error(fn):
    try:
        out = fn()
    except WorkspaceError:
        return False
    assert np.all(np.isfinite(np.asarray(out, dtype=float)))
    return True


def test_unreachable_point_names_chain_and_pose():
    params = ManipulatorParams()
    # 0.9 m from A1 > l_a + l_b = 0.488 m
    with pytest.raises(WorkspaceError, match=r"^chain 1 cannot reach P = \(0\.9, 0\.25\) m: distance to the base 0\.9 m > l_a \+ l_b") as err:
        inverse_kinematics(params, 0.9, 0.25)
    assert err.value.chain == 1 and "chain 1" in str(err.value) and "0.9" in str(err.value)
    assert not isinstance(err.value, SingularityError)
    # reachable by chain 1 (0.38 m) but 0.508 m from A2
    with pytest.raises(WorkspaceError, match=r"^chain 2 cannot reach P = \(0\.3, 0\.49\) m: distance to the base .* > l_a \+ l_b") as err:
        inverse_kinematics(params, 0.3, 0.49)
    assert err.value.chain == 2 and err.value.pose == (0.3, 0.49)
    assert "chain 2" in str(err.value) and "(0.3, 0.49)" in str(err.value)
    # exactly at base A1: no direction to the point
    with pytest.raises(WorkspaceError, match=r"^chain 1 cannot reach P = \(0, 0\.25\) m: distance to the base 0 m < \|l_a - l_b\|") as err:
        inverse_kinematics(params, 0.0, 0.25)
    assert err.value.chain == 1 and "(0, 0.25)" in str(err.value)
    for fn in (lambda: check_pose(params, 0.3, 0.49), lambda: jacobian(params, 0.3, 0.49),
               lambda: Manipulator(params).evaluate(0.3, 0.49, 0.0, 0.0)):
        with pytest.raises(WorkspaceError, match=r"^chain 2 cannot reach P = \(0\.3, 0\.49\) m: distance to the base .* > l_a \+ l_b"):
            fn()


def test_stretched_chain_is_a_singularity():
    params = ManipulatorParams()
    A3 = BASES[2]
    u = np.array([0.2, 0.1]) - A3
    u /= np.linalg.norm(u)
    for reach in (2 * L, 2 * L * (1 - 1e-12), 2 * L * (1 - 1e-6)):
        P = A3 + reach * u  # chains 1 and 2 are comfortably inside their reach there
        with pytest.raises(SingularityError, match=r"^chain 3 cannot reach P = .* < 0\.01 \(serial singularity\)$") as err:
            inverse_kinematics(params, *P)
        assert err.value.chain == 3 and "chain 3" in str(err.value)
        assert f"{P[0]:.6g}" in str(err.value)
        with pytest.raises(SingularityError, match=r"^chain 3 cannot reach P = .* < 0\.01 \(serial singularity\)$"):
            Manipulator(params).evaluate(*P, 0.01, 0.0)
    # a hair beyond the reach: a WorkspaceError, not NaN from acos
    P = A3 + 2 * L * (1 + 1e-15) * u
    with pytest.raises(WorkspaceError, match=r"^chain 3 cannot reach P = .* m: distance to the base .* > l_a \+ l_b"):
        inverse_kinematics(params, *P)
    # far enough from stretched (|sin| ~ 0.2) is fine
    qa, qb = inverse_kinematics(params, *(A3 + 0.98 * 2 * L * u))
    assert abs(math.sin(qb[2] - qa[2])) > 0.1


def test_never_nan_over_a_large_box():
    params = ManipulatorParams()
    model = Manipulator(params)
    rng = np.random.default_rng(13)
    ok = 0
    for x, y in rng.uniform([-0.3, -0.3], [0.8, 0.8], size=(400, 2)):
        ok += _no_nan_or_workspace_error(lambda: np.concatenate(inverse_kinematics(params, x, y)))
        _no_nan_or_workspace_error(lambda: model.evaluate(x, y, 0.1, -0.1).M_e)
    assert 20 < ok < 400  # the box holds both reachable and unreachable points
    with pytest.raises(WorkspaceError, match=r"^chain 1 cannot reach P = \(nan, 0\.25\) m: the pose is not finite$"):
        inverse_kinematics(params, math.nan, 0.25)


# ------------------------------------------------------------------ conditioning along the rose

def _rose_conditioning(modes, n=2001):
    params = ManipulatorParams().with_modes(modes)
    min_sin, max_cond = np.inf, 0.0
    for t in np.linspace(0, 2 * np.pi, n):
        P = np.array(rose(t))
        qa, qb = inverse_kinematics(params, *P)
        min_sin = min(min_sin, np.abs(np.sin(qb - qa)).min())
        max_cond = max(max_cond, np.linalg.cond(own_S(qa, qb)))
    return min_sin, max_cond


def test_rose_is_well_conditioned_with_modes_plus():
    min_sin, max_cond = _rose_conditioning((1, 1, 1))
    # model-notes: 0.71 and 1.9
    assert 0.7 <= min_sin < 0.72
    assert 1.85 < max_cond < 2.0


def test_mixed_modes_reach_worse_conditioning():
    # model-notes: mixed modes reach cond(S) = 10.6 (the worst combination)
    worst = max(_rose_conditioning(m, n=1001)[1] for m in [(1, -1, -1), (1, 1, -1), (1, -1, 1)])
    assert 10.5 < worst < 10.7


def test_transmission_condition_is_cond_of_S():
    params = ManipulatorParams().with_modes((1, -1, 1))
    for t in np.linspace(0, 2 * np.pi, 13):
        P = rose(t)
        qa, qb = inverse_kinematics(params, *P)
        assert transmission_condition(params, *P) == pytest.approx(np.linalg.cond(own_S(qa, qb)), rel=1e-12)


# ------------------------------------------------------------------ mutation-run survivors
# Written for the survivors of the mutmut run (docs/testing.md; until now in tests/test_mutants_model.py),
# each against an independent expectation (exact messages, unequal or asymmetric values).

PARAMS = ManipulatorParams()


def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


STRICT = 0.999  # larger than |sin(q_b - q_a)| of every chain at the rose's centre


def test_the_callers_min_sin_reaches_the_singularity_check():
    x, y = 0.3, 0.25
    sins = [abs(kin.chain_pose(g, x, y, 0.0)[7]) for g in kin.geometries(PARAMS)]
    assert max(sins) < STRICT  # so each call below must refuse the pose
    g1 = kin.geometries(PARAMS)[0]
    calls = [
        lambda: kin.chain_inverse_kinematics(g1, x, y, STRICT),
        lambda: kin.inverse_kinematics(PARAMS, x, y, STRICT),
        lambda: kin.jacobian(PARAMS, x, y, STRICT),
        lambda: kin.actuated_jacobian(PARAMS, x, y, STRICT),
        lambda: kin.jacobian_derivative(PARAMS, x, y, 0.1, 0.0, STRICT),
        lambda: kin.check_pose(PARAMS, x, y, STRICT),
        lambda: kin.transmission_condition(PARAMS, x, y, STRICT),
        lambda: kin.forward_kinematics(PARAMS, kin.inverse_kinematics(PARAMS, x, y)[0], min_sin=STRICT),
    ]
    for call in calls:
        with pytest.raises(SingularityError, match=r"serial singularity"):
            call()


def test_a_small_min_sin_accepts_a_pose_near_a_singularity():
    """A stretched-out chain 1 (|sin| about 5e-3) passes with min_sin = 1e-3, is refused by the default 1e-2."""
    g1 = kin.geometries(PARAMS)[0]
    x, y = g1.ax + 0.4879985, g1.ay  # l_a + l_b = 0.488
    s = abs(kin.chain_pose(g1, x, y, 0.0)[7])
    assert 1e-3 < s < 1e-2
    with pytest.raises(SingularityError):
        kin.check_pose(PARAMS, x, y)
    with pytest.raises(SingularityError):
        kin.chain_inverse_kinematics(g1, x, y)
    kin.chain_inverse_kinematics(g1, x, y, 1e-3)


def test_forward_kinematics_with_unequal_distal_links():
    """Chains with three different l_b: FK(IK(P)) = P (Table 1 has l_b equal for all chains)."""
    params = ManipulatorParams.from_flat({"l_b1": 0.25, "l_b2": 0.27, "l_b3": 0.23})
    for x, y in ((0.3, 0.25), (0.33, 0.2), (0.27, 0.3)):
        qa, _ = kin.inverse_kinematics(params, x, y)
        assert kin.forward_kinematics(params, qa) == pytest.approx((x, y), abs=1e-12)


def test_forward_kinematics_error_messages():
    with pytest.raises(ParameterError, match=_exact(
            "qa = [0.1, 0.2] is invalid: expected three actuated angles, shape (3,)")):
        kin.forward_kinematics(PARAMS, [0.1, 0.2])
    # elbows on one line: the two circle differences are parallel
    params = ManipulatorParams.from_flat({"base_x1": 0.0, "base_y1": 0.0, "base_x2": 0.2, "base_y2": 0.0,
                                          "base_x3": 0.4, "base_y3": 0.0})
    with pytest.raises(ParameterError, match=_exact(
            "qa = (0.0, 0.0, 0.0) is invalid: expected angles whose three elbows are not collinear")):
        kin.forward_kinematics(params, (0.0, 0.0, 0.0))


def test_forward_kinematics_names_the_chain_that_misses():
    qa, _ = kin.inverse_kinematics(PARAMS, 0.3, 0.25)
    bad = (float(qa[0]), float(qa[1]), float(qa[2]) + 0.05)
    with pytest.raises(ParameterError) as err:
        kin.forward_kinematics(PARAMS, bad)
    k = int(err.value.field[3])
    assert err.value.field == f"qa[{k}]" and err.value.value == bad[k]
    assert re.fullmatch(rf"angles consistent with a closed loop \(chain {k + 1} misses P by -?[0-9.e-]+ m\)",
                        err.value.allowed)


def test_forward_kinematics_rejects_the_other_working_mode_near_a_stretched_chain():
    """Close to stretched, the two elbow solutions of chain 1 differ by 2 acos(...) < 1 rad:
    the mode check must still see the difference."""
    x, y = 0.46, 0.25
    g1 = kin.geometries(PARAMS)[0]
    d = math.hypot(x - g1.ax, y - g1.ay)
    half = math.acos((d * d + g1.la ** 2 - g1.lb ** 2) / (2.0 * g1.la * d))
    assert 2.0 * half < 1.0
    qa_minus, _ = kin.inverse_kinematics(PARAMS.with_modes((-1, 1, 1)), x, y)
    assert kin.forward_kinematics(PARAMS.with_modes((-1, 1, 1)), qa_minus) == pytest.approx((x, y), abs=1e-12)
    with pytest.raises(ParameterError) as err:
        kin.forward_kinematics(PARAMS, qa_minus)
    assert str(err.value) == (f"qa[0] = {float(qa_minus[0])!r} is invalid: "
                              "expected an angle of working mode +1 for chain 1")


def test_workspace_messages_name_the_reach():
    with pytest.raises(WorkspaceError, match=_exact(
            "chain 1 cannot reach P = (0.6, 0.25) m: distance to the base 0.6 m > l_a + l_b = 0.488 m")):
        kin.check_pose(PARAMS, 0.6, 0.25)
    g = kin.ChainGeometry(1, 0.0, 0.0, 0.3, 0.1, 1)  # an annulus 0.2 <= |P - A| <= 0.4
    with pytest.raises(WorkspaceError, match=_exact(
            "chain 1 cannot reach P = (0.1, 0) m: distance to the base 0.1 m < |l_a - l_b| = 0.2 m")):
        kin.chain_pose(g, 0.1, 0.0)


@pytest.mark.parametrize(("la", "lb", "x", "y"), [
    (0.2, 0.3, 0.2539736080967859, 0.4306940983926994),     # stretched: |P - A| = l_a + l_b
    (0.3, 0.1, -0.19757392615428707, 0.031057103921330438),  # folded: |P - A| = l_a - l_b
    (0.244, 0.3, 0.018448436740220328, -0.05287395560994172),  # folded: |P - A| = l_b - l_a, cos = -1 - eps
])
def test_pose_on_the_workspace_boundary_where_rounding_leaves_the_acos_domain(la, lb, x, y):
    """At these points the law of cosines gives cos = +-(1 + 2.2e-16) in floating point; with the
    singularity check off (min_sin = 0) the pose is still returned, and the chain closes at P."""
    d = math.hypot(x, y)
    assert abs((d * d + la * la - lb * lb) / (2.0 * la * d)) > 1.0
    g = kin.ChainGeometry(1, 0.0, 0.0, la, lb, 1)
    qa, qb, *_ = kin.chain_pose(g, x, y, 0.0)
    assert la * math.cos(qa) + lb * math.cos(qb) == pytest.approx(x, abs=1e-12)
    assert la * math.sin(qa) + lb * math.sin(qb) == pytest.approx(y, abs=1e-12)
    folded_back = math.isclose(d, lb - la)  # folded with l_b > l_a: the elbow points away from P
    want = math.atan2(y, x) + (math.pi if folded_back else 0.0)
    assert math.remainder(qa - want, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-6)
