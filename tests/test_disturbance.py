"""The external force on the end effector (rapm_cosim.model.disturbance): a pulse plus a delayed sine,
and the messages that name a bad field."""

from __future__ import annotations

import math
import re

import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.model.disturbance import ForceProfile

# ------------------------------------------------------------------ mutation-run survivors
# Written for the survivors of the mutmut run (docs/testing.md; until now in tests/test_mutants_model.py),
# each against an independent expectation (exact messages, unequal or asymmetric values).

def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"pulse_fx": math.nan}, "disturbance pulse_fx = nan is invalid: expected a finite real number"),
    ({"pulse_duration": -1.0}, "disturbance pulse_duration = -1.0 is invalid: expected a number >= 0"),
    ({"sine_freq": -2.0}, "disturbance sine_freq = -2.0 is invalid: expected a number >= 0"),
])
def test_force_profile_names_the_bad_field(kwargs, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        ForceProfile(**kwargs)


def test_force_profile_is_a_pulse_plus_a_delayed_sine():
    """F(t) = pulse on [start, start + duration) + amplitude sin(2 pi f (t - sine_start)) for t >= sine_start."""
    f = ForceProfile(pulse_fx=3.0, pulse_fy=-2.0, pulse_start=0.1, pulse_duration=0.2,
                     sine_ax=1.5, sine_ay=-0.5, sine_freq=0.5, sine_start=0.25)
    assert f.force(0.05) == (0.0, 0.0)
    assert f.force(0.1) == (3.0, -2.0)                   # pulse only: the sine has not started
    for t in (0.26, 0.29, 0.75, 1.6):
        w = math.sin(math.pi * (t - 0.25))             # 2 pi * 0.5 Hz
        pulse = (3.0, -2.0) if 0.1 <= t < 0.3 else (0.0, 0.0)
        assert f.force(t) == pytest.approx((pulse[0] + 1.5 * w, pulse[1] - 0.5 * w), abs=1e-15)
    assert f.force(0.75) == pytest.approx((1.5, -0.5), abs=1e-15)  # a quarter period after the start
    assert ForceProfile(sine_ax=1.0, sine_freq=2.0, sine_start=1.0).force(0.9) == (0.0, 0.0)
