"""Contour (synchronisation) error and cross-coupling error (paper eqs. 10-13, corrected).

With theta the tangent angle of the desired path and n = (-sin theta, cos theta)
its unit normal, the contour-error matrix is H = n n^T::

    H = [[ sin^2 theta,      -1/2 sin 2theta],
         [-1/2 sin 2theta,    cos^2 theta   ]]

The paper's eq. 11 prints the first row with the opposite sign; with that sign
the integral of e_s is positive feedback on x and the loop diverges
(model-notes.md section 3). H projects the tracking error onto the path normal,
so e_s = H e is the normal (contour) component of e.
"""

from __future__ import annotations

import math


def contour_matrix(theta: float) -> tuple[float, float, float]:
    """H(t) of eq. 11 (first row's sign corrected: H = n n^T), as (h11, h12, h22); H is symmetric."""
    s, c = math.sin(theta), math.cos(theta)
    return s * s, -s * c, c * c


def contour_matrix_rate(theta: float, theta_dot: float) -> tuple[float, float, float]:
    """dH/dt = thetadot [[sin 2theta, -cos 2theta], [-cos 2theta, -sin 2theta]], as (h11, h12, h22)."""
    s2, c2 = math.sin(2.0 * theta), math.cos(2.0 * theta)
    return theta_dot * s2, -theta_dot * c2, -theta_dot * s2


def contour_error(h: tuple[float, float, float], ex: float, ey: float) -> tuple[float, float]:
    """e_s = H e (eq. 10): the component of the tracking error e normal to the desired path."""
    h11, h12, h22 = h
    return h11 * ex + h12 * ey, h12 * ex + h22 * ey


def cross_coupling_error(ex: float, ey: float, r: tuple[float, float],
                         integral_es: tuple[float, float]) -> tuple[float, float]:
    """e_c = e + R integral_0^t e_s dv (eq. 12), R = diag(r)."""
    return ex + r[0] * integral_es[0], ey + r[1] * integral_es[1]


def cross_coupling_rate(edx: float, edy: float, r: tuple[float, float],
                        es: tuple[float, float]) -> tuple[float, float]:
    """d/dt e_c = edot + R e_s (eq. 13; the paper prints R es', a typo: d/dt of the integral is e_s)."""
    return edx + r[0] * es[0], edy + r[1] * es[1]


def normal_distance(theta: float, ex: float, ey: float) -> float:
    """Signed normal component n . e of the tracking error, n = (-sin theta, cos theta)."""
    return -math.sin(theta) * ex + math.cos(theta) * ey
