"""Reference trajectories: the four-leaf rose of paper eq. 25, a circle, and their interface.

A path is anything with ``evaluate(t) -> Reference``, giving position, velocity
and acceleration of the desired end-effector point at time t (analytic
derivatives, no finite differences). The tangent angle theta and its rate
follow from velocity and acceleration (:func:`tangent_angle`), so any path that
implements ``evaluate`` drives the contour error of the controllers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.common.validation import finite


class Reference(NamedTuple):
    """Desired end-effector point at one time: position [m], velocity [m/s], acceleration [m/s^2]."""

    x: float
    y: float
    vx: float
    vy: float
    ax: float
    ay: float


class ReferencePath(Protocol):
    """What a reference trajectory implements."""

    def evaluate(self, t: float) -> Reference:
        """Position, velocity and acceleration at time t [s]."""
        ...


def tangent_angle(vx: float, vy: float, ax: float, ay: float) -> tuple[float, float]:
    """Tangent angle theta = atan2(vy, vx) [rad] of a path and its rate
    thetadot = (vx ay - vy ax) / (vx^2 + vy^2) [rad/s] (model-notes section 3).

    Raises ParameterError where the speed vanishes (theta undefined)."""
    v2 = vx * vx + vy * vy
    if not v2 > 1e-24:
        raise ParameterError("reference speed", math.sqrt(v2) if math.isfinite(v2) else v2,
                             "a non-zero speed (the tangent angle is undefined at rest)")
    return math.atan2(vy, vx), (vx * ay - vy * ax) / v2


def _check(name: str, value: float, positive: bool = False) -> float:
    value = finite(name, value)
    if positive and value <= 0:
        raise ParameterError(name, value, "a number > 0")
    return value


@dataclass(frozen=True)
class RoseCurve:
    """The rose of paper eq. 25, generalised::

        r(t) = amplitude sin(petal_factor omega t)
        x_d = center_x + r cos(omega t),  y_d = center_y + r sin(omega t)

    Paper: center (0.3, 0.25) m, amplitude 0.1 m, petal factor 2 (four leaves),
    omega (time scale) 1 rad/s, t in [0, 2 pi].
    """

    center_x: float = 0.3
    center_y: float = 0.25
    amplitude: float = 0.1
    petal_factor: float = 2.0
    omega: float = 1.0

    def __post_init__(self) -> None:
        _check("center_x", self.center_x)
        _check("center_y", self.center_y)
        _check("amplitude", self.amplitude, positive=True)
        _check("petal_factor", self.petal_factor, positive=True)
        _check("omega", self.omega, positive=True)

    def evaluate(self, t: float) -> Reference:
        """Position, velocity, acceleration of eq. 25 at time t, differentiated analytically."""
        a, k, w = self.amplitude, self.petal_factor, self.omega
        kw = k * w
        r = a * math.sin(kw * t)
        rd = a * kw * math.cos(kw * t)
        rdd = -kw * kw * r
        c, s = math.cos(w * t), math.sin(w * t)
        x = self.center_x + r * c
        y = self.center_y + r * s
        vx = rd * c - r * w * s
        vy = rd * s + r * w * c
        ax = rdd * c - 2.0 * rd * w * s - r * w * w * c
        ay = rdd * s + 2.0 * rd * w * c - r * w * w * s
        return Reference(x, y, vx, vy, ax, ay)


@dataclass(frozen=True)
class Circle:
    """A circle of ``radius`` [m] about (center_x, center_y) at angular rate ``omega`` [rad/s],
    starting at angle ``phase`` [rad]."""

    center_x: float = 0.3
    center_y: float = 0.25
    radius: float = 0.05
    omega: float = 1.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        _check("center_x", self.center_x)
        _check("center_y", self.center_y)
        _check("radius", self.radius, positive=True)
        _check("omega", self.omega, positive=True)
        _check("phase", self.phase)

    def evaluate(self, t: float) -> Reference:
        r, w = self.radius, self.omega
        c, s = math.cos(w * t + self.phase), math.sin(w * t + self.phase)
        return Reference(self.center_x + r * c, self.center_y + r * s, -r * w * s, r * w * c,
                         -r * w * w * c, -r * w * w * s)
