"""Measurement noise: a seeded Gaussian sensor model on the measured end-effector state.

The noise is part of what the controller sees, not of the plant's state: the
plant's outputs stay the true state (the metrics use them) and the controller
adds ``N(0, std_pos^2)`` to x, y and ``N(0, std_vel^2)`` to vx, vy before using them.
Draws come from numpy's PCG64 generator seeded with ``seed``, four per sample in
the order x, y, vx, vy, so a run is reproducible and its generator state can be
saved and restored exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rapm_cosim.common.validation import check_scalar, non_negative_int


@dataclass(frozen=True)
class NoiseSpec:
    """Standard deviations [m], [m/s] and the seed; zeros mean no noise."""

    std_pos: float = 0.0
    std_vel: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("std_pos", "std_vel"):
            object.__setattr__(self, name, check_scalar(f"noise {name}", getattr(self, name), non_negative=True))
        object.__setattr__(self, "seed", non_negative_int("noise seed", self.seed))

    @property
    def active(self) -> bool:
        return self.std_pos > 0.0 or self.std_vel > 0.0


class SensorNoise:
    """Adds seeded Gaussian noise to (x, y, vx, vy); a no-op when the spec is all zeros."""

    def __init__(self, spec: NoiseSpec | None = None) -> None:
        self.spec = spec or NoiseSpec()
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.Generator(np.random.PCG64(self.spec.seed))

    def apply(self, x: float, y: float, vx: float, vy: float) -> tuple[float, float, float, float]:
        if not self.spec.active:
            return x, y, vx, vy
        n = self._rng.standard_normal(4)
        sp, sv = self.spec.std_pos, self.spec.std_vel
        return x + sp * float(n[0]), y + sp * float(n[1]), vx + sv * float(n[2]), vy + sv * float(n[3])

    def get_state(self) -> dict:
        """The generator state (JSON-serialisable)."""
        st = self._rng.bit_generator.state
        return {"state": int(st["state"]["state"]), "inc": int(st["state"]["inc"]),
                "has_uint32": int(st["has_uint32"]), "uinteger": int(st["uinteger"])}

    def set_state(self, state: dict) -> None:
        self._rng.bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": int(state["state"]), "inc": int(state["inc"])},
            "has_uint32": int(state["has_uint32"]), "uinteger": int(state["uinteger"]),
        }
