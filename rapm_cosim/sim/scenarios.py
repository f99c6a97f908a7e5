"""Named scenarios of the comparison: what differs between the plant and the controllers' model.

The controllers always keep the paper's model (Table 1, no payload, no friction).

- ``nominal``: plant = controller model; starts on the reference.
- ``uncertain``: plant link masses and inertias x1.3, a 0.5 kg payload at the
  end-effector, Coulomb 0.05 N m and viscous 0.02 N m s/rad friction at each
  actuated joint; starts on the reference.
- ``disturbance``: nominal plant plus an external force on the end-effector: a
  pulse of (2, -2) N for 0.2 s from t = 2 s, and a sine of amplitude (0.5, 0.5) N
  at 2 Hz over the whole run; starts on the reference.
- ``offset``: nominal plant starting 5 mm off in x and in y from the reference, at rest.
- ``noise``: nominal plant; the controllers see the position with Gaussian noise of
  standard deviation 10 um and the velocity with 1 mm/s (seed 1); starts on the reference.

:func:`scenario_parameters` is the scenario as flat FMU parameters (``plant.*``,
``controller.*``): what the shipped systems bind, what the studies start from.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.model.disturbance import ForceProfile
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.sensors import NoiseSpec
from rapm_cosim.model.trajectory import ReferencePath, RoseCurve

Value = float | int | bool


@dataclass(frozen=True)
class Scenario:
    """What the plant is, where it starts, what force acts on it and what the controller sees."""

    name: str
    description: str
    plant: ManipulatorParams = field(default_factory=ManipulatorParams)
    start_offset: tuple[float, float] = (0.0, 0.0)
    start_at_rest: bool = False
    disturbance: ForceProfile = field(default_factory=ForceProfile)
    noise: NoiseSpec = field(default_factory=NoiseSpec)

    def initial_state(self, path: ReferencePath) -> tuple[float, float, float, float]:
        """Plant state at t = 0: the reference's position (plus the offset) and velocity (or rest)."""
        ref = path.evaluate(0.0)
        vx, vy = (0.0, 0.0) if self.start_at_rest else (ref.vx, ref.vy)
        return ref.x + self.start_offset[0], ref.y + self.start_offset[1], vx, vy


_NOMINAL = ManipulatorParams()

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("nominal", "plant = controller model, start on the reference"),
        Scenario("uncertain", "plant masses and inertias x1.3, 0.5 kg payload, Coulomb 0.05 N m and "
                 "viscous 0.02 N m s/rad at each actuated joint",
                 plant=replace(_NOMINAL.scaled(mass=1.3, inertia=1.3).with_friction(0.05, 0.02),
                               m_payload=0.5)),
        Scenario("disturbance", "external force on the end-effector: pulse (2, -2) N for 0.2 s from t = 2 s, "
                 "sine (0.5, 0.5) N at 2 Hz",
                 disturbance=ForceProfile(pulse_fx=2.0, pulse_fy=-2.0, pulse_start=2.0, pulse_duration=0.2,
                                          sine_ax=0.5, sine_ay=0.5, sine_freq=2.0)),
        Scenario("offset", "start 5 mm off in x and in y, at rest", start_offset=(0.005, 0.005),
                 start_at_rest=True),
        Scenario("noise", "measurement noise: position std 10 um, velocity std 1 mm/s, seed 1",
                 noise=NoiseSpec(std_pos=1e-5, std_vel=1e-3, seed=1)),
    )
}


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        from rapm_cosim.common.validation import did_you_mean

        raise ParameterError("scenario", name, f"one of {', '.join(SCENARIOS)}{did_you_mean(name, SCENARIOS)}") from None


def scenario_parameters(scenario: str | Scenario, path: ReferencePath | None = None) -> dict[str, Value]:
    """The scenario's values as ``component.variable`` FMU parameters: on ``plant`` the
    mechanism (flat names of :class:`ManipulatorParams`), the initial state ``x0, y0, vx0, vy0``
    on ``path`` (default: the paper's rose) and the force profile ``dist_*``; on ``controller``
    the measurement noise ``noise_pos, noise_vel, noise_seed``."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    out: dict[str, Value] = {f"plant.{k}": v for k, v in sc.plant.to_flat().items()}
    x0, y0, vx0, vy0 = sc.initial_state(RoseCurve() if path is None else path)
    out.update({"plant.x0": x0, "plant.y0": y0, "plant.vx0": vx0, "plant.vy0": vy0})
    out.update({f"plant.dist_{k}": v for k, v in sc.disturbance.__dict__.items()})
    out.update({"controller.noise_pos": sc.noise.std_pos, "controller.noise_vel": sc.noise.std_vel,
                "controller.noise_seed": sc.noise.seed})
    return out
