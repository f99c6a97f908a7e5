"""What every controller is: a sampled-data controller with internal state.

Contract (used unchanged inside the controller FMUs):

- constructed from its gains, a nominal model (:class:`ManipulatorParams`, which
  may differ from the plant's), a sample period ``h`` [s] and optional
  measurement noise;
- ``reset()`` returns to the initial internal state;
- ``step(t, x, y, vx, vy, x_d, y_d, vx_d, vy_d, ax_d, ay_d) -> ControlOutput``
  reads the measured end-effector state and the reference, all valued at t,
  returns the three actuator torques to hold over [t, t + h] plus diagnostics,
  and advances the internal state by one period;
- ``get_state() -> dict`` / ``set_state(dict)`` read out and restore the
  complete internal state exactly (JSON-serialisable plain values), so a
  restored controller continues bit-identically.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from rapm_cosim.common.errors import InputError, ParameterError
from rapm_cosim.common.validation import check_scalar
from rapm_cosim.control.contour import contour_error, contour_matrix, normal_distance
from rapm_cosim.model.sensors import NoiseSpec, SensorNoise
from rapm_cosim.model.trajectory import tangent_angle

#: the shortest sample period [s] a controller accepts (RAPM_MIN_SAMPLE_PERIOD in
#: fmu_src/native/rapm_model.h): far below any real controller's, and far above the periods whose
#: sample count per step would overflow or never end
MIN_SAMPLE_PERIOD = 1e-6

INPUT_NAMES = ("x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d")


@dataclass(frozen=True)
class ControlOutput:
    """Torques [N m] to hold over the next period and named diagnostics."""

    tau: tuple[float, float, float]
    diagnostics: dict[str, float]


def check_sample_period(h: float) -> float:
    """``h`` as a float if it is a sample period a controller accepts (a finite number >=
    :data:`MIN_SAMPLE_PERIOD`), else ParameterError naming ``h``."""
    h = check_scalar("h", h, positive=True)
    if h < MIN_SAMPLE_PERIOD:
        raise ParameterError("h", h, "a sample period >= MIN_SAMPLE_PERIOD = 1e-06 s")
    return h


def check_inputs(values: Sequence[float]) -> None:
    """Raise InputError naming the first non-finite input (names in INPUT_NAMES)."""
    for name, v in zip(INPUT_NAMES, values):
        if not math.isfinite(v):
            kind = "measurement" if not name.endswith("_d") else "reference"
            raise InputError(f"{kind} {name} = {v!r} is not finite")


def saturate(tau: tuple[float, float, float], tau_max: float) -> tuple[float, float, float]:
    """Clip each actuator torque to [-tau_max, tau_max]."""
    if math.isinf(tau_max):
        return tau
    return tuple(min(tau_max, max(-tau_max, t)) for t in tau)  # type: ignore[return-value]


def tracking_diagnostics(ex: float, ey: float, vx_d: float, vy_d: float, ax_d: float,
                         ay_d: float) -> tuple[dict[str, float], float, float, tuple[float, float, float]]:
    """Tracking and contour errors of e = P_d - P: diagnostics dict, theta, thetadot and H."""
    theta, theta_dot = tangent_angle(vx_d, vy_d, ax_d, ay_d)
    h = contour_matrix(theta)
    esx, esy = contour_error(h, ex, ey)
    diag = {"e_x": ex, "e_y": ey, "e_norm": math.hypot(ex, ey), "es_x": esx, "es_y": esy,
            "e_contour": normal_distance(theta, ex, ey)}
    return diag, theta, theta_dot, h


class Controller(ABC):
    """Base class of the sampled-data controllers (see the module docstring)."""

    #: names of the diagnostics every ``step`` returns, in a fixed order
    diagnostic_names: ClassVar[tuple[str, ...]] = ("e_x", "e_y", "e_norm", "es_x", "es_y", "e_contour")

    def __init__(self, h: float, noise: NoiseSpec | None = None) -> None:
        self.h = check_sample_period(h)
        self.noise = SensorNoise(noise)

    def reset(self) -> None:
        """Back to the initial internal state (including the noise generator)."""
        self.noise.reset()
        self._reset()

    def step(self, t: float, x: float, y: float, vx: float, vy: float, x_d: float, y_d: float,
             vx_d: float, vy_d: float, ax_d: float, ay_d: float) -> ControlOutput:
        """One control period at time t: torques to hold over [t, t + h] and diagnostics."""
        check_inputs((x, y, vx, vy, x_d, y_d, vx_d, vy_d, ax_d, ay_d))
        x, y, vx, vy = self.noise.apply(x, y, vx, vy)
        return self._step(t, x, y, vx, vy, x_d, y_d, vx_d, vy_d, ax_d, ay_d)

    def get_state(self) -> dict:
        """Complete internal state as JSON-serialisable values."""
        return {"noise": self.noise.get_state(), "controller": self._get_state()}

    def set_state(self, state: dict) -> None:
        """Restore a state produced by :meth:`get_state` of a controller with the same parameters."""
        self.noise.set_state(state["noise"])
        self._set_state(state["controller"])

    @abstractmethod
    def _reset(self) -> None: ...

    @abstractmethod
    def _step(self, t: float, x: float, y: float, vx: float, vy: float, x_d: float, y_d: float,
              vx_d: float, vy_d: float, ax_d: float, ay_d: float) -> ControlOutput: ...

    @abstractmethod
    def _get_state(self) -> dict: ...

    @abstractmethod
    def _set_state(self, state: dict) -> None: ...
