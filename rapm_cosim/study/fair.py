"""A computed-torque controller with the RAFSMSC's linearised closed-loop poles.

Along the path, with the model exact and the sliding term linearised
(eps theta(s) + K s ~ K_eff s for small s), the RAFSMSC gives
M_e sdot = -K_eff s with s = edot + A e, so the error has the poles -A and
-K_eff / lambda(M_e) (the synchronisation term R acts in the normal direction only; the
robust term rho Y^T s / (||Y^T s|| + delta_r) is neglected: its small-signal gain
rho / delta_r |Y|^2 is small at the paper's values). A CTC,
e'' + Kd e' + Kp e = 0, with the same poles has

    Kp = A p,  Kd = A + p,   p = K_eff / lambda(M_e).

lambda(M_e) is taken over the rose from the model (both eigenvalues at every sample of
the path): the matched CTC uses the mean eigenvalue; the range of p over the path is
reported. K_eff is measured on the controller itself: the secant slope of its sliding
term (fuzzy surface or eps/delta + K) between s = -s1 and +s1 with sdot = 0, s1 = 5 % of
the fuzzy input scale (the operating point's normalised |s|, model-notes section 5).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from rapm_cosim.control.rafsmsc import RafsmscController
from rapm_cosim.control.registry import make_controller
from rapm_cosim.model.dynamics import Manipulator
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.trajectory import RoseCurve


@dataclass(frozen=True)
class MatchedGains:
    """The matched CTC and what it was computed from.

    Attributes:
        kp, kd: the CTC gains (both axes).
        A: the RAFSMSC's A (x axis).
        k_eff: the small-signal gain of the sliding term [N s/m].
        lam_min, lam_mean, lam_max: eigenvalues of M_e over the rose [kg].
        p_min, p_max: K_eff / lambda over the rose [rad/s] (p_mean = K_eff / lam_mean).
    """

    kp: float
    kd: float
    A: float
    k_eff: float
    lam_min: float
    lam_mean: float
    lam_max: float

    @property
    def p_mean(self) -> float:
        return self.k_eff / self.lam_mean

    @property
    def p_min(self) -> float:
        return self.k_eff / self.lam_max

    @property
    def p_max(self) -> float:
        return self.k_eff / self.lam_min

    def ctc_params(self) -> dict[str, float]:
        """As ``controller.*`` parameters of a CTC."""
        return {"controller.kp_x": self.kp, "controller.kp_y": self.kp,
                "controller.kd_x": self.kd, "controller.kd_y": self.kd}


def me_eigenvalues(params: ManipulatorParams | None = None, path: RoseCurve | None = None,
                   n: int = 629) -> np.ndarray:
    """Eigenvalues of M_e (n x 2, ascending) at n points of the rose over one period."""
    model = Manipulator(params or ManipulatorParams())
    path = path or RoseCurve()
    period = 2 * math.pi / path.omega
    out = np.empty((n, 2))
    for i, t in enumerate(np.linspace(0.0, period, n, endpoint=False)):
        ref = path.evaluate(float(t))
        st = model.evaluate(ref.x, ref.y, ref.vx, ref.vy)
        out[i] = np.linalg.eigvalsh(np.asarray(st.M_e))
    return out


def sliding_gain(gains: Mapping[str, float | bool] | None = None, controller: str = "rafsmsc") -> float:
    """The small-signal gain K_eff [N s/m] of the RAFSMSC's sliding term on the x axis."""
    ctrl = make_controller(controller, gains=gains)
    assert isinstance(ctrl, RafsmscController)
    if ctrl.gains.fuzzy:
        s1 = 0.05 * ctrl.gains.fuzzy_scaling.s_scale
    else:
        s1 = 1e-6 * ctrl.gains.delta[0]
    hi = sum(ctrl._sliding_term(0, s1, 0.0))
    lo = sum(ctrl._sliding_term(0, -s1, 0.0))
    return (hi - lo) / (2 * s1)


def matched_ctc(gains: Mapping[str, float | bool] | None = None, controller: str = "rafsmsc",
                params: ManipulatorParams | None = None) -> MatchedGains:
    """The CTC whose poles match the RAFSMSC's (``gains``: flat RAFSMSC overrides)."""
    ctrl = make_controller(controller, gains=gains)
    assert isinstance(ctrl, RafsmscController)
    a = float(ctrl.gains.A[0])
    k_eff = sliding_gain(gains, controller)
    lam = me_eigenvalues(params)
    lam_mean = float(lam.mean())
    p = k_eff / lam_mean
    return MatchedGains(kp=a * p, kd=a + p, A=a, k_eff=k_eff, lam_min=float(lam.min()), lam_mean=lam_mean,
                        lam_max=float(lam.max()))


def ctc_poles(kp: float, kd: float) -> tuple[float, float]:
    """The two (real or complex-pair real part) poles of e'' + kd e' + kp e = 0 [rad/s]."""
    disc = kd * kd - 4 * kp
    if disc >= 0:
        r = math.sqrt(disc)
        return (-kd + r) / 2, (-kd - r) / 2
    return -kd / 2, -kd / 2
