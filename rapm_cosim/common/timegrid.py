"""The communication grid t_k = t0 + k h, shared by the in-process runner and the master."""

from __future__ import annotations

import math

from rapm_cosim.common.errors import ParameterError


def communication_steps(start: float, stop: float, h: float) -> int:
    """Number N of steps of size h from start to (at most) stop: t_N = start + N h <= stop.

    Round-off tolerant: a stop time that is a multiple of h within 1e-9 h counts as
    reached. A stop time between two grid points ends the run at the last point before
    it (t in [0, 2 pi] with h = 1 ms ends at 6.283 s).
    """
    if not (math.isfinite(h) and h > 0):
        raise ParameterError("step size", h, "a finite number > 0")
    if not (math.isfinite(stop) and math.isfinite(start) and stop > start):
        raise ParameterError("stop time", stop, f"a finite number > start time {start}")
    return int(math.floor((stop - start) / h + 1e-9))
