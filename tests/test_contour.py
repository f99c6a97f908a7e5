"""Contour error: H is the projection onto the path normal, e_s is the normal distance from the
path to second order, the paper's printed H is not a projection, Hdot matches H(theta(t)).

The distance from a point to the path is computed independently, by minimizing |P - P_d(tau)|
over tau with scipy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from rapm_cosim.control.contour import (
    contour_error,
    contour_matrix,
    contour_matrix_rate,
    cross_coupling_error,
    cross_coupling_rate,
    normal_distance,
)
from rapm_cosim.model.trajectory import RoseCurve, tangent_angle

THETAS = np.linspace(-np.pi, np.pi, 73)


def H_of(theta):
    h11, h12, h22 = contour_matrix(theta)
    return np.array([[h11, h12], [h12, h22]])


def H_paper(theta):
    """Eq. (11) as printed: the first row has the opposite sign (model-notes section 3)."""
    s, c = math.sin(theta), math.cos(theta)
    return np.array([[-s * s, 0.5 * math.sin(2 * theta)], [-0.5 * math.sin(2 * theta), c * c]])


def tangent(theta):
    return np.array([math.cos(theta), math.sin(theta)])


def normal(theta):
    return np.array([-math.sin(theta), math.cos(theta)])


def test_H_is_the_normal_projection():
    for th in THETAS:
        H = H_of(th)
        t, n = tangent(th), normal(th)
        # all to round-off of products of sines and cosines
        np.testing.assert_allclose(H, H.T, rtol=0, atol=0)
        np.testing.assert_allclose(H @ H, H, rtol=0, atol=1e-15)
        np.testing.assert_allclose(H @ t, 0.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(H @ n, n, rtol=0, atol=1e-15)
        np.testing.assert_allclose(H, np.outer(n, n), rtol=0, atol=1e-15)
        # H depends on the line, not on the direction of travel
        np.testing.assert_allclose(H_of(th + math.pi), H, rtol=0, atol=1e-15)


def test_contour_error_is_the_normal_component():
    rng = np.random.default_rng(0)
    for th in THETAS:
        e = rng.normal(0, 1e-3, 2)
        es = np.array(contour_error(contour_matrix(th), *e))
        assert es @ tangent(th) == pytest.approx(0.0, abs=1e-18)
        np.testing.assert_allclose(es, (e @ normal(th)) * normal(th), rtol=0, atol=1e-18)
        assert normal_distance(th, *e) == pytest.approx(e @ normal(th), abs=1e-18)


def _distance_to_rose(rose, P, t0, window=0.3):
    """min over tau in [t0 - window, t0 + window] of |P - P_d(tau)|: the distance to the local branch
    (the rose crosses itself at its centre, the contour error is about the nearby branch)."""
    def f(tau):
        r = rose.evaluate(tau)
        return math.hypot(P[0] - r.x, P[1] - r.y)
    res = minimize_scalar(f, bounds=(t0 - window, t0 + window), method="bounded",
                          options={"xatol": 1e-12})
    assert res.success and abs(res.x - t0) < 0.9 * window  # an interior minimum
    return res.fun


@pytest.mark.parametrize("t0", [0.3, 0.7, 1.2, 2.0, 2.9, 3.5, 4.4, 5.6])
def test_contour_error_equals_distance_to_path(t0):
    rose = RoseCurve()
    ref = rose.evaluate(t0)
    th, _ = tangent_angle(ref.vx, ref.vy, ref.ax, ref.ay)
    Pd = np.array([ref.x, ref.y])
    h = contour_matrix(th)
    deviations = []
    for delta in (1e-3, 5e-4, 2.5e-4):
        # displaced along the normal only: the foot of the perpendicular is P_d(t0) itself
        P = Pd + delta * normal(th)
        es = np.array(contour_error(h, *(Pd - P)))
        assert np.linalg.norm(es) == pytest.approx(_distance_to_rose(rose, P, t0), rel=1e-8)
        # also along the tangent by the same amount: e has a tangential part, e_s does not,
        # and |e_s| is the distance to second order in the displacement
        P = Pd + delta * normal(th) + delta * tangent(th)
        e = Pd - P
        es = np.array(contour_error(h, *e))
        dist = _distance_to_rose(rose, P, t0)
        deviations.append(abs(np.linalg.norm(es) - dist))
        # curvature of the rose <= 50 /m (petal tips): |dev| <= kappa delta^2 is ~5 % of delta
        assert deviations[-1] <= 50.0 * delta**2 + 1e-12
        # |e| itself (the plain tracking error) is off at first order, by ~40 %
        assert abs(np.linalg.norm(e) - dist) > 0.3 * delta
        # the paper's printed matrix gives the right length but a vector with a tangential part
        # |e_s| sin(2 theta): it is not the normal component
        ep = H_paper(th) @ e
        assert abs(ep @ tangent(th)) == pytest.approx(np.linalg.norm(es) * abs(math.sin(2 * th)), rel=1e-9)
    # second order: halving the displacement divides the deviation by ~4
    # (measured ratios 4.01-4.11; [2.5, 6] leaves room for the third-order term)
    for big, small in zip(deviations, deviations[1:]):
        if big > 1e-10:
            assert 2.5 < big / small < 6.0


def test_paper_sign_is_not_a_projection():
    """Documents the typo in eq. (11): with the first row negated H is neither symmetric nor
    idempotent; it still annihilates the tangent, but maps the normal off the normal (its output
    has a tangential part), and H[0, 0] = -sin^2 theta < 0 (the x part of the integral of e_s
    feeds back with the wrong sign)."""
    th = 0.6
    Hp, H = H_paper(th), H_of(th)
    assert np.abs(Hp - H).max() > 0.1
    assert np.abs(Hp - Hp.T).max() > 0.1
    assert np.abs(Hp @ Hp - Hp).max() > 0.1
    assert np.linalg.norm(Hp @ tangent(th)) < 1e-15
    assert np.linalg.norm(Hp @ normal(th) - normal(th)) > 0.1
    assert (Hp @ normal(th)) @ tangent(th) == pytest.approx(math.sin(2 * th), rel=1e-12)
    assert Hp[0, 0] < 0 < H[0, 0]
    # it is H with its first row negated: same length of H e, x component mirrored
    np.testing.assert_allclose(Hp, np.diag([-1.0, 1.0]) @ H, rtol=0, atol=1e-15)
    # the two agree only in the second row's diagonal
    assert Hp[1, 1] == pytest.approx(H[1, 1])


def test_H_rate_against_finite_differences_along_the_rose():
    rose = RoseCurve()

    def theta(t):
        r = rose.evaluate(t)
        return tangent_angle(r.vx, r.vy, r.ax, r.ay)

    dt = 1e-6  # |d^3 H / dt^3| <= 600 /s^3 (measured): truncation ~1e-10, round-off ~1e-10
    for t in np.linspace(0, 2 * np.pi, 181):
        th, th_dot = theta(t)
        Hd = np.array(contour_matrix_rate(th, th_dot))
        Hp, Hm = contour_matrix(theta(t + dt)[0]), contour_matrix(theta(t - dt)[0])
        fd = (np.array(Hp) - np.array(Hm)) / (2 * dt)
        np.testing.assert_allclose(Hd, fd, rtol=0, atol=1e-6 * max(1.0, abs(th_dot)))


def test_cross_coupling_error_rate_is_its_derivative():
    """d/dt e_c = edot + R e_s (model-notes: the paper's (13) has a typo). Checked by differencing
    e_c(t) = e(t) + R integral(e_s) for e(t) = (sin t, cos 2t) and integral(e_s) = (t^2, t^3)."""
    R = (10.0, 7.0)
    for t in np.linspace(0.1, 2.0, 11):
        def ec(tt):
            return np.array(cross_coupling_error(math.sin(tt), math.cos(2 * tt), R, (tt**2, tt**3)))
        dt = 1e-5
        fd = (ec(t + dt) - ec(t - dt)) / (2 * dt)
        rate = cross_coupling_rate(math.cos(t), -2 * math.sin(2 * t), R, (2 * t, 3 * t**2))
        np.testing.assert_allclose(rate, fd, rtol=1e-8, atol=1e-8)
