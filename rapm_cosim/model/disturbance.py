"""External force profiles on the end-effector: a rectangular pulse plus a sine.

The force is evaluated at the start of each communication step and held over it
(zero-order hold, like the torques), so the in-process runner and the plant FMU
apply exactly the same force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.common.validation import finite


@dataclass(frozen=True)
class ForceProfile:
    """F(t) = pulse + sine [N]:

    pulse: (pulse_fx, pulse_fy) for pulse_start <= t < pulse_start + pulse_duration;
    sine:  (sine_ax, sine_ay) sin(2 pi sine_freq (t - sine_start)) for t >= sine_start.
    All zeros (the default) is no force.
    """

    pulse_fx: float = 0.0
    pulse_fy: float = 0.0
    pulse_start: float = 0.0
    pulse_duration: float = 0.0
    sine_ax: float = 0.0
    sine_ay: float = 0.0
    sine_freq: float = 0.0
    sine_start: float = 0.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            object.__setattr__(self, name, finite(f"disturbance {name}", value))
        for name in ("pulse_duration", "sine_freq"):
            if getattr(self, name) < 0:
                raise ParameterError(f"disturbance {name}", getattr(self, name), "a number >= 0")

    def force(self, t: float) -> tuple[float, float]:
        """(fx, fy) [N] at time t [s]."""
        fx = fy = 0.0
        if self.pulse_duration > 0.0 and self.pulse_start <= t < self.pulse_start + self.pulse_duration:
            fx += self.pulse_fx
            fy += self.pulse_fy
        if self.sine_freq > 0.0 and t >= self.sine_start:
            w = math.sin(2.0 * math.pi * self.sine_freq * (t - self.sine_start))
            fx += self.sine_ax * w
            fy += self.sine_ay * w
        return fx, fy
