"""Tests written for the survivors of a mutmut run over rapm_cosim/model (docs/testing.md).

Each test checks behaviour that no other test pinned down, against an independent
expectation: the documented message format of ParameterError ("field = value is invalid:
expected ..."), Coulomb friction's sign convention at rest, a mechanism with unequal link
lengths (the paper's Table 1 makes chains 2 and 3 identical, which hides index mix-ups),
a caller's ``min_sin`` actually reaching the singularity check, and the working-mode
check of the forward kinematics close to a stretched chain.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from rapm_cosim.common.errors import InputError, ParameterError, SingularityError, WorkspaceError
from rapm_cosim.model import kinematics as kin
from rapm_cosim.model.disturbance import ForceProfile
from rapm_cosim.model.dynamics import Manipulator
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.plant import Plant
from rapm_cosim.model.trajectory import Circle, RoseCurve, tangent_angle

PARAMS = ManipulatorParams()


def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


# --------------------------------------------------------------- parameters

def test_with_modes_needs_three_values():
    with pytest.raises(ParameterError, match=_exact("modes = (1, 1) is invalid: expected three values, each +1 or -1")):
        PARAMS.with_modes((1, 1))  # type: ignore[arg-type]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"mass": 0.0}, "mass factor = 0.0 is invalid: expected a finite number > 0"),
    ({"inertia": -1.0}, "inertia factor = -1.0 is invalid: expected a finite number > 0"),
])
def test_scaled_names_the_bad_factor(kwargs, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        PARAMS.scaled(**kwargs)


def test_scaled_defaults_leave_the_other_factor_alone():
    heavier = PARAMS.scaled(mass=2.0)
    stiffer = PARAMS.scaled(inertia=3.0)
    assert PARAMS.scaled() == PARAMS
    for c0, cm, ci in zip(PARAMS.chains, heavier.chains, stiffer.chains):
        for l0, lm, li in ((c0.a, cm.a, ci.a), (c0.b, cm.b, ci.b)):
            assert (lm.m, lm.I) == (2.0 * l0.m, l0.I)
            assert (li.m, li.I) == (l0.m, 3.0 * l0.I)


# --------------------------------------------------------------- disturbance and trajectories

@pytest.mark.parametrize(("kwargs", "message"), [
    ({"pulse_fx": math.nan}, "disturbance pulse_fx = nan is invalid: expected a finite real number"),
    ({"pulse_duration": -1.0}, "disturbance pulse_duration = -1.0 is invalid: expected a number >= 0"),
    ({"sine_freq": -2.0}, "disturbance sine_freq = -2.0 is invalid: expected a number >= 0"),
])
def test_force_profile_names_the_bad_field(kwargs, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        ForceProfile(**kwargs)


@pytest.mark.parametrize(("make", "message"), [
    (lambda: Circle(radius=0.0), "radius = 0.0 is invalid: expected a number > 0"),
    (lambda: Circle(omega=-1.0), "omega = -1.0 is invalid: expected a number > 0"),
    (lambda: Circle(center_y=math.inf), "center_y = inf is invalid: expected a finite real number"),
    (lambda: RoseCurve(amplitude=-0.1), "amplitude = -0.1 is invalid: expected a number > 0"),
])
def test_path_parameters_name_the_field(make, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        make()


def test_centres_and_phase_may_be_zero_or_negative():
    """Only radius, amplitude, petal factor and omega must be positive: a centre or a phase is any number."""
    c = Circle(center_x=0.0, center_y=-0.5, phase=-1.0)
    r = c.evaluate(0.0)
    assert (r.x, r.y) == pytest.approx((0.05 * math.cos(-1.0), -0.5 + 0.05 * math.sin(-1.0)))
    rose = RoseCurve(center_x=0.0, center_y=-0.25)
    assert (rose.evaluate(0.0).x, rose.evaluate(0.0).y) == (0.0, -0.25)


# --------------------------------------------------------------- friction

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


# --------------------------------------------------------------- kinematics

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


# --------------------------------------------------------------- plant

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


def test_replace_keeps_validation():
    with pytest.raises(ParameterError, match=_exact("mode_1 = 0 is invalid: expected +1 or -1")):
        replace(PARAMS.chains[0], mode=0)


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


def test_force_profile_is_a_pulse_plus_a_delayed_sine():
    """F(t) = pulse on [start, start + duration) + amplitude sin(2 pi f (t - sine_start)) for t >= sine_start."""
    f = ForceProfile(pulse_fx=3.0, pulse_fy=-2.0, pulse_start=0.1, pulse_duration=0.2,
                     sine_ax=1.5, sine_ay=-0.5, sine_freq=0.5, sine_start=0.25)
    assert f.force(0.05) == (0.0, 0.0)
    assert f.force(0.1) == (3.0, -2.0)                   # pulse only: the sine has not started
    for t in (0.26, 0.29, 0.75, 1.6):
        w = math.sin(math.pi * (t - 0.25))             # 2 pi * 0.5 Hz
        pulse = (3.0, -2.0) if 0.1 <= t < 0.3 else (0.0, 0.0)
        assert f.force(t) == pytest.approx((pulse[0] + 1.5 * w, pulse[1] - 0.5 * w), abs=1e-15)
    assert f.force(0.75) == pytest.approx((1.5, -0.5), abs=1e-15)  # a quarter period after the start
    assert ForceProfile(sine_ax=1.0, sine_freq=2.0, sine_start=1.0).force(0.9) == (0.0, 0.0)


def test_tangent_angle_reports_the_speed_at_rest():
    with pytest.raises(ParameterError, match=_exact(
            "reference speed = 1e-15 is invalid: expected a non-zero speed (the tangent angle is undefined at rest)")):
        tangent_angle(1e-15, 0.0, 0.0, 0.0)


def test_manipulator_min_sin_reaches_both_model_paths():
    model = Manipulator(PARAMS, min_sin=STRICT)
    with pytest.raises(SingularityError):
        model.forward_dynamics(0.3, 0.25, 0.0, 0.0, (0.0, 0.0, 0.0))
    with pytest.raises(SingularityError):
        model.evaluate(0.3, 0.25, 0.0, 0.0)


def test_rose_with_another_time_scale_is_eq_25():
    """omega = 2, petal factor 3 (the paper's omega = 1 hides k w against k / w): positions from
    eq. 25 typed in, velocity and acceleration from central differences of them."""
    rose = RoseCurve(center_x=0.3, center_y=0.25, amplitude=0.1, petal_factor=3.0, omega=2.0)

    def pos(t):
        r = 0.1 * math.sin(3.0 * 2.0 * t)
        return np.array([0.3 + r * math.cos(2.0 * t), 0.25 + r * math.sin(2.0 * t)])

    h = 1e-4
    for t in (0.1, 0.7, 1.9):
        ref = rose.evaluate(t)
        np.testing.assert_allclose((ref.x, ref.y), pos(t), rtol=0, atol=1e-15)
        v = (pos(t + h) - pos(t - h)) / (2 * h)
        a = (pos(t + h) - 2 * pos(t) + pos(t - h)) / h ** 2
        np.testing.assert_allclose((ref.vx, ref.vy), v, rtol=0, atol=1e-6)
        np.testing.assert_allclose((ref.ax, ref.ay), a, rtol=0, atol=1e-4)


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


def test_link_values_are_stored_as_floats():
    from rapm_cosim.model.parameters import Link
    link = Link(np.int64(2), 1, np.float32(0.5), 3, name="a1")
    assert (link.m, link.l, link.lc, link.I) == (2.0, 1.0, 0.5, 3.0)
    assert all(type(v) is float for v in (link.m, link.l, link.lc, link.I))


def test_manipulator_params_name_bad_chains():
    c = PARAMS.chains
    with pytest.raises(ParameterError, match=_exact(
            f"chains = {list(c)!r} is invalid: expected a tuple of 3 Chain objects")):
        ManipulatorParams(chains=list(c))  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=_exact(
            f"chains = {c[:2]!r} is invalid: expected a tuple of 3 Chain objects")):
        ManipulatorParams(chains=c[:2])  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=_exact("chains[1] = 'chain' is invalid: expected a Chain")):
        ManipulatorParams(chains=(c[0], "chain", c[2]))  # type: ignore[arg-type]


def test_chain_values_are_stored_as_floats():
    from rapm_cosim.model.parameters import Chain
    a, b = PARAMS.chains[0].a, PARAMS.chains[0].b
    c = Chain(np.int64(0), 1, a, b, mode=np.int64(-1), fc=np.int64(2), fv=1, index=1)
    assert (c.base_x, c.base_y, c.fc, c.fv, c.mode) == (0.0, 1.0, 2.0, 1.0, -1)
    assert all(type(v) is float for v in (c.base_x, c.base_y, c.fc, c.fv)) and type(c.mode) is int


@pytest.mark.parametrize("which", ["a", "b"])
def test_chain_names_a_link_that_is_not_a_link(which):
    from rapm_cosim.model.parameters import Chain
    links = {"a": PARAMS.chains[1].a, "b": PARAMS.chains[1].b, which: "rod"}
    with pytest.raises(ParameterError, match=_exact(f"chain 2 link {which} = 'rod' is invalid: expected a Link")):
        Chain(0.4, 0.0, links["a"], links["b"], index=2)


def test_manipulator_params_check_the_chain_order_and_store_the_payload_as_float():
    c = PARAMS.chains
    with pytest.raises(ParameterError, match=_exact("chains[1].index = 3 is invalid: expected 2")):
        ManipulatorParams(chains=(c[0], c[2], c[1]))
    p = ManipulatorParams(m_payload=np.int64(2))
    assert p.m_payload == 2.0 and type(p.m_payload) is float
