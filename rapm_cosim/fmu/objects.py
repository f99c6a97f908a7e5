"""The library objects an FMU builds from its flat parameters (the names of :mod:`rapm_cosim.fmu.interface`).

One mapping, used by the FMU components (:mod:`rapm_cosim.fmu.components`) and by the
in-process base of the studies (:mod:`rapm_cosim.study.execute`), so both build the same
objects from the same values:

- the plant (``RapmPlant``): :func:`manipulator` (the :class:`ManipulatorParams` flat
  names), :func:`initial_state` (``x0, y0, vx0, vy0``), :func:`disturbance` (``dist_*``),
  ``substeps``, together :func:`plant`;
- a controller (``CtcController``, ``RafsmscController``): :func:`manipulator` (the nominal
  model), :func:`noise` (``noise_pos``, ``noise_vel``, ``noise_seed``), the sample period
  ``h`` and the gains (every other parameter, :func:`controller_gains`), together
  :func:`controller`;
- the reference (``RoseTrajectory``): :func:`trajectory`.

Each function takes the component's complete parameter set (name -> value) and raises
:class:`~rapm_cosim.common.errors.ParameterError` for an invalid value.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rapm_cosim.control.base import Controller
from rapm_cosim.control.registry import make_controller
from rapm_cosim.model.disturbance import ForceProfile
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.plant import Plant
from rapm_cosim.model.sensors import NoiseSpec
from rapm_cosim.model.trajectory import RoseCurve

Parameters = Mapping[str, Any]

#: the flat names of :class:`ManipulatorParams` (the plant's model, a controller's nominal model)
MODEL_NAMES = tuple(ManipulatorParams().to_flat())
#: the plant's initial state
STATE_NAMES = ("x0", "y0", "vx0", "vy0")
#: a controller's measurement noise
NOISE_NAMES = ("noise_pos", "noise_vel", "noise_seed")
#: the prefix of the plant's built-in disturbance force profile (``dist_<ForceProfile field>``)
DISTURBANCE_PREFIX = "dist_"
#: the trajectory's parameters, in the order of :class:`RoseCurve`'s fields
TRAJECTORY_NAMES = ("center_x", "center_y", "amplitude", "petal_factor", "omega")


def manipulator(p: Parameters) -> ManipulatorParams:
    """The mechanism of :data:`MODEL_NAMES` (the plant's, or a controller's nominal model)."""
    return ManipulatorParams.from_flat({n: p[n] for n in MODEL_NAMES})


def initial_state(p: Parameters) -> tuple[float, float, float, float]:
    """The plant's state at the start time, ``(x0, y0, vx0, vy0)``."""
    x0, y0, vx0, vy0 = (float(p[n]) for n in STATE_NAMES)
    return x0, y0, vx0, vy0


def disturbance(p: Parameters) -> ForceProfile:
    """The plant's built-in force profile from the ``dist_*`` parameters."""
    n = len(DISTURBANCE_PREFIX)
    return ForceProfile(**{k[n:]: float(v) for k, v in p.items() if k.startswith(DISTURBANCE_PREFIX)})


def plant(p: Parameters) -> Plant:
    """The plant of ``RapmPlant``'s parameters: mechanism, initial state, RK4 substeps, disturbance."""
    return Plant(manipulator(p), initial_state(p), substeps=int(p["substeps"]), disturbance=disturbance(p))


def noise(p: Parameters) -> NoiseSpec:
    """A controller's measurement noise."""
    return NoiseSpec(float(p["noise_pos"]), float(p["noise_vel"]), int(p["noise_seed"]))


def controller_gains(p: Parameters) -> dict[str, Any]:
    """A controller's gains: every parameter other than the nominal model, the noise and ``h``."""
    skip = {*MODEL_NAMES, *NOISE_NAMES, "h"}
    return {k: v for k, v in p.items() if k not in skip}


def controller(name: str, p: Parameters) -> Controller:
    """Controller ``name`` (a registry name: ``ctc``, ``rafsmsc``, an ablation) of a controller
    FMU's parameters: sample period ``h``, nominal model, noise and gains."""
    return make_controller(name, h=float(p["h"]), nominal=manipulator(p), noise=noise(p), gains=controller_gains(p))


def trajectory(p: Parameters) -> RoseCurve:
    """The rose of ``RoseTrajectory``'s parameters."""
    return RoseCurve(*(float(p[n]) for n in TRAJECTORY_NAMES))


__all__ = ["DISTURBANCE_PREFIX", "MODEL_NAMES", "NOISE_NAMES", "STATE_NAMES", "TRAJECTORY_NAMES", "controller",
           "controller_gains", "disturbance", "initial_state", "manipulator", "noise", "plant", "trajectory"]
