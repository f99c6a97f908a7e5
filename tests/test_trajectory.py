"""Reference trajectories: the rose of paper eq. 25, the circle, the tangent angle.

Positions are checked against eq. 25 typed in here; velocities and accelerations against
central finite differences of the positions and velocities the classes return.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.model.trajectory import Circle, Reference, RoseCurve, tangent_angle

T = np.linspace(0.0, 2 * np.pi, 97)
# central differences with dt = 1e-5 s: truncation dt^2 |x'''| / 6 with |x'''| <= 15 m/s^3 and
# |v'''| <= 110 m/s^4 (the fast rose in PATHS; eq. 25 itself has 1.4 and 4.1, measured) is
# <= 2.5e-10 for velocities and <= 2e-9 for accelerations; round-off ~ 1e-16 / 1e-5 ~ 1e-11.
# Tolerances 1e-8 and 1e-7 are far above both and far below any error in a derivative formula
# (which would be O(0.01-1))
DT = 1e-5
TOL = 1e-8


def fd(fn, t, dt=DT):
    return (np.asarray(fn(t + dt)) - np.asarray(fn(t - dt))) / (2 * dt)


def pos(path):
    return lambda t: path.evaluate(t)[0:2]


def vel(path):
    return lambda t: path.evaluate(t)[2:4]


PATHS = [RoseCurve(),
         RoseCurve(center_x=0.25, center_y=0.2, amplitude=0.05, petal_factor=3.0, omega=2.0),
         Circle(), Circle(center_x=0.2, radius=0.08, omega=3.0, phase=0.7)]


def test_rose_is_eq_25():
    rose = RoseCurve()
    for t in T:
        ref = rose.evaluate(t)
        assert isinstance(ref, Reference)
        r = 0.1 * math.sin(2 * t)
        assert ref.x == pytest.approx(0.3 + r * math.cos(t), abs=1e-15)
        assert ref.y == pytest.approx(0.25 + r * math.sin(t), abs=1e-15)


def test_rose_at_t0():
    ref = RoseCurve().evaluate(0.0)
    # model-notes section 4: P_d = (0.3, 0.25), v_d = (0.2, 0); with r(0) = r''(0) = 0 and
    # r'(0) = 0.2, the acceleration is a_d = (r'' - r) e(t) + 2 r' e'(t) = (0, 0.4)
    np.testing.assert_allclose(ref, (0.3, 0.25, 0.2, 0.0, 0.0, 0.4), rtol=0, atol=1e-15)


def test_rose_closes_after_two_pi():
    rose = RoseCurve()
    np.testing.assert_allclose(rose.evaluate(2 * np.pi), rose.evaluate(0.0), rtol=0, atol=1e-14)


@pytest.mark.parametrize("path", PATHS, ids=lambda p: repr(p))
def test_derivatives_against_finite_differences(path):
    for t in T:
        ref = path.evaluate(t)
        np.testing.assert_allclose(ref[2:4], fd(pos(path), t), rtol=0, atol=TOL)
        np.testing.assert_allclose(ref[4:6], fd(vel(path), t), rtol=0, atol=TOL * 10)


def test_rose_speed():
    rose = RoseCurve()
    for t in T:
        ref = rose.evaluate(t)
        expected = 0.04 * math.cos(2 * t) ** 2 + 0.01 * math.sin(2 * t) ** 2  # model-notes section 4
        assert ref.vx**2 + ref.vy**2 == pytest.approx(expected, rel=1e-13)
        assert expected >= 0.01  # the speed never vanishes: theta is defined everywhere


@pytest.mark.parametrize("path", PATHS, ids=lambda p: repr(p))
def test_tangent_angle_and_rate(path):
    def theta(t):
        ref = path.evaluate(t)
        return tangent_angle(ref.vx, ref.vy, ref.ax, ref.ay)[0]

    for t in T:
        ref = path.evaluate(t)
        th, th_dot = tangent_angle(ref.vx, ref.vy, ref.ax, ref.ay)
        # theta is the direction of the finite-difference velocity
        v_fd = fd(pos(path), t)
        assert math.cos(th) * v_fd[1] - math.sin(th) * v_fd[0] == pytest.approx(0.0, abs=TOL)
        assert math.cos(th) * v_fd[0] + math.sin(th) * v_fd[1] > 0
        # its rate against a difference of theta, unwrapped across +-pi; with dt = 1e-6 and
        # |theta'''| <= 100 rad/s^3 (eq. 25, measured) the difference is good to ~1e-10
        d = math.remainder(theta(t + 1e-6) - theta(t - 1e-6), 2 * math.pi) / 2e-6
        assert th_dot == pytest.approx(d, abs=1e-6)


def test_circle_geometry():
    c = Circle(center_x=0.2, center_y=0.3, radius=0.07, omega=2.5, phase=0.4)
    for t in T:
        ref = c.evaluate(t)
        assert math.hypot(ref.x - 0.2, ref.y - 0.3) == pytest.approx(0.07, rel=1e-14)
        assert math.hypot(ref.vx, ref.vy) == pytest.approx(0.07 * 2.5, rel=1e-14)
        assert math.atan2(ref.y - 0.3, ref.x - 0.2) == pytest.approx(math.remainder(0.4 + 2.5 * t, 2 * math.pi), abs=1e-12)
        # counter-clockwise at constant rate: the tangent turns at omega
        assert tangent_angle(ref.vx, ref.vy, ref.ax, ref.ay)[1] == pytest.approx(2.5, rel=1e-13)


def test_tangent_angle_undefined_at_rest():
    with pytest.raises(ParameterError, match=r"^reference speed = 0\.0 is invalid: expected a non-zero speed") as err:
        tangent_angle(0.0, 0.0, 1.0, 0.0)
    assert "speed" in str(err.value)
    with pytest.raises(ParameterError, match=r"^reference speed = nan is invalid: expected a non-zero speed"):
        tangent_angle(math.nan, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("cls, field, value", [
    (RoseCurve, "amplitude", 0.0), (RoseCurve, "amplitude", -0.1), (RoseCurve, "amplitude", math.nan),
    (RoseCurve, "omega", 0.0), (RoseCurve, "omega", -1.0), (RoseCurve, "petal_factor", -2.0),
    (RoseCurve, "center_x", math.nan), (RoseCurve, "center_y", math.inf), (RoseCurve, "omega", True),
    (RoseCurve, "amplitude", "0.1"),
    (Circle, "radius", 0.0), (Circle, "radius", -0.05), (Circle, "omega", 0.0), (Circle, "phase", math.nan),
    (Circle, "center_x", -math.inf),
])
def test_invalid_parameters_name_the_field(cls, field, value):
    with pytest.raises(ParameterError, match=f"^{field} = .* is invalid: expected") as err:
        cls(**{field: value})
    assert err.value.field == field
    assert str(err.value).startswith(field) and repr(value) in str(err.value)


# ------------------------------------------------------------------ mutation-run survivors
# Written for the survivors of the mutmut run (docs/testing.md; until now in tests/test_mutants_model.py),
# each against an independent expectation (exact messages, unequal or asymmetric values).

def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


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


def test_tangent_angle_reports_the_speed_at_rest():
    with pytest.raises(ParameterError, match=_exact(
            "reference speed = 1e-15 is invalid: expected a non-zero speed (the tangent angle is undefined at rest)")):
        tangent_angle(1e-15, 0.0, 0.0, 0.0)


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
