"""The controllers: computed torque (eq. 26) and the RAFSMSC (eqs. 9-24), and their ablations.

Every controller is built by :func:`make_controller` from a name and flat,
FMU-style parameters (the names the controller FMUs expose), so the in-process
runner and the FMUs construct exactly the same object.
"""

from __future__ import annotations

from collections.abc import Mapping

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control.base import Controller
from rapm_cosim.control.ctc import ComputedTorqueController, CtcGains
from rapm_cosim.control.flat_gains import (
    ctc_gains_from_flat,
    ctc_gains_to_flat,
    rafsmsc_gains_from_flat,
    rafsmsc_gains_to_flat,
)
from rapm_cosim.control.rafsmsc import RafsmscController, RafsmscGains
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.sensors import NoiseSpec

#: controller name -> (base law, flat overrides that define the variant, description)
CONTROLLERS: dict[str, tuple[str, dict[str, float | bool], str]] = {
    "ctc": ("ctc", {}, "computed torque, eq. 26"),
    "rafsmsc": ("rafsmsc", {}, "robust adaptive fuzzy sliding-mode synchronous, eqs. 9-24"),
    "rafsmsc-const": ("rafsmsc", {"fuzzy": False}, "RAFSMSC with constant eps and K instead of fuzzy"),
    "rafsmsc-noadapt": ("rafsmsc", {"adapt": False}, "RAFSMSC without parameter adaptation"),
    "rafsmsc-nosync": ("rafsmsc", {"R_x": 0.0, "R_y": 0.0}, "RAFSMSC without synchronisation (R = 0)"),
}


def controller_law(name: str) -> str:
    """'ctc' or 'rafsmsc': the law a controller name uses."""
    try:
        return CONTROLLERS[name][0]
    except KeyError:
        from rapm_cosim.common.validation import did_you_mean

        raise ParameterError("controller", name,
                             f"one of {', '.join(CONTROLLERS)}{did_you_mean(name, CONTROLLERS)}") from None


def default_gain_parameters(name: str) -> dict[str, float | bool]:
    """The flat gain parameters of controller ``name`` with its defaults."""
    law = controller_law(name)
    base = ctc_gains_to_flat(CtcGains()) if law == "ctc" else rafsmsc_gains_to_flat(RafsmscGains())
    base.update(CONTROLLERS[name][1])
    return base


def controller_class(name: str) -> type[Controller]:
    """The class that implements controller ``name`` (its ``diagnostic_names`` are class attributes)."""
    return ComputedTorqueController if controller_law(name) == "ctc" else RafsmscController


def make_controller(name: str, h: float = 1e-3, nominal: ManipulatorParams | None = None,
                    noise: NoiseSpec | None = None,
                    gains: Mapping[str, float | bool] | None = None) -> Controller:
    """Build controller ``name`` with sample period h [s], nominal model, measurement noise
    and flat gain overrides (names as in :func:`default_gain_parameters`)."""
    law = controller_law(name)
    flat = default_gain_parameters(name)
    for key, value in (gains or {}).items():
        if key not in flat:
            raise ParameterError(key, value, f"a gain of {name}: one of {', '.join(flat)}")
        flat[key] = value
    if law == "ctc":
        return ComputedTorqueController(ctc_gains_from_flat(flat), nominal, h, noise)
    return RafsmscController(rafsmsc_gains_from_flat(flat), nominal, h, noise)


__all__ = ["CONTROLLERS", "controller_class", "controller_law", "default_gain_parameters", "make_controller"]
