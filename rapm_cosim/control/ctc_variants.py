"""The computed-torque baselines of issue 19, each the CTC law of :mod:`rapm_cosim.control.ctc`
with one change (docs/controllers.md, "ctc-integral and ctc-sampled"):

- ``ctc-integral``: integral action on the tracking error, the counterpart of RAFSMSC's
  synchronisation term R::

      tau_e = M_e (Pddot_d + Kp e + Kd edot + Ki z) + C_e Pdot,   z = integral of e

  anti-windup by conditional integration: z is not advanced over a period whose
  unsaturated actuator torques exceed tau_max (any of the three);
- ``ctc-sampled``: the gains follow the sample period h, ``Kd = min(Kd0, kd_h / h)``,
  ``Kp = min(Kp0, kp_h2 / h^2, Kd / h)`` (:func:`~rapm_cosim.control.sampling.ctc_sampled_gains`):
  the targets Kp0, Kd0 where the sampled loop allows them, else a point inside its stability
  triangle (Kd h < 2, Kp h^2 < 2 Kd h) with complex poles.
"""

from __future__ import annotations

from dataclasses import dataclass

from rapm_cosim.common.validation import check_scalar, check_vector
from rapm_cosim.control.base import ControlOutput, check_sample_period
from rapm_cosim.control.ctc import ComputedTorqueController, CtcGains
from rapm_cosim.control.sampling import ctc_sampled_gains
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.sensors import NoiseSpec


@dataclass(frozen=True)
class CtcIntegralGains(CtcGains):
    """The CTC gains plus Ki [1/s^3] per axis, default R Kp = 10 x 900 (the ratio of integral to
    proportional action of RAFSMSC's e_c = e + R integral(e_s)); 0 is plain CTC."""

    ki: tuple[float, float] = (9000.0, 9000.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "ki", check_vector("ki", self.ki, 2, non_negative=True))


class CtcIntegralController(ComputedTorqueController):
    """CTC with integral action on the tracking error (module docstring); state: z (2)."""

    diagnostic_names = ComputedTorqueController.diagnostic_names + ("int_e_x", "int_e_y")

    def __init__(self, gains: CtcIntegralGains | None = None, nominal: ManipulatorParams | None = None,
                 h: float = 1e-3, noise: NoiseSpec | None = None) -> None:
        super().__init__(gains or CtcIntegralGains(), nominal, h, noise)
        self.ki = self.gains.ki  # type: ignore[attr-defined]
        self.z = [0.0, 0.0]

    def _reset(self) -> None:
        self.z = [0.0, 0.0]

    def _command(self, ex: float, ey: float, edx: float, edy: float, ax_d: float,
                 ay_d: float) -> tuple[float, float]:
        ux, uy = super()._command(ex, ey, edx, edy, ax_d, ay_d)
        return ux + self.ki[0] * self.z[0], uy + self.ki[1] * self.z[1]

    def _advance(self, ex: float, ey: float, tau: tuple[float, float, float]) -> None:
        limit = self.gains.tau_max
        if abs(tau[0]) <= limit and abs(tau[1]) <= limit and abs(tau[2]) <= limit:   # anti-windup
            self.z = [self.z[0] + self.h * ex, self.z[1] + self.h * ey]

    def _step(self, t, x, y, vx, vy, x_d, y_d, vx_d, vy_d, ax_d, ay_d) -> ControlOutput:
        z = self.z
        out = super()._step(t, x, y, vx, vy, x_d, y_d, vx_d, vy_d, ax_d, ay_d)
        out.diagnostics.update(int_e_x=z[0], int_e_y=z[1])   # the integral the torques used
        return out

    def _get_state(self) -> dict:
        return {"z": list(self.z)}

    def _set_state(self, state: dict) -> None:
        self.z = [float(v) for v in state["z"]]


@dataclass(frozen=True)
class CtcSampledGains(CtcGains):
    """Target gains Kp0, Kd0 (default about the bandwidth-matched CTC's, Kp 24000 1/s^2 and Kd
    530 1/s: issue 19's matched gains with the robust term) and the sampling caps
    ``kp_h2`` (Kp h^2, default 0.5) and ``kd_h`` (Kd h, default 1.0): at both caps the discrete
    poles are 0.5 exp(+-0.72 i), zeta about 0.7, and the loop stays stable for a plant up to
    2x lighter than the model (docs/controllers.md)."""

    kp: tuple[float, float] = (24000.0, 24000.0)
    kd: tuple[float, float] = (530.0, 530.0)
    kp_h2: float = 0.5
    kd_h: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "kp_h2", check_scalar("kp_h2", self.kp_h2, positive=True))
        object.__setattr__(self, "kd_h", check_scalar("kd_h", self.kd_h, positive=True))


class CtcSampledController(ComputedTorqueController):
    """CTC whose gains follow h (module docstring); ``gains`` holds the effective gains,
    ``targets`` the requested ones."""

    def __init__(self, gains: CtcSampledGains | None = None, nominal: ManipulatorParams | None = None,
                 h: float = 1e-3, noise: NoiseSpec | None = None) -> None:
        targets = gains or CtcSampledGains()
        h = check_sample_period(h)
        eff = [ctc_sampled_gains(kp, kd, h, targets.kp_h2, targets.kd_h) for kp, kd in zip(targets.kp, targets.kd)]
        super().__init__(CtcGains(kp=(eff[0][0], eff[1][0]), kd=(eff[0][1], eff[1][1]), tau_max=targets.tau_max),
                         nominal, h, noise)
        self.targets = targets


__all__ = ["CtcIntegralController", "CtcIntegralGains", "CtcSampledController", "CtcSampledGains"]
