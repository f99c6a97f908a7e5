"""One home for scalar checks (rapm_cosim.common.validation): every parameter object accepts
numpy scalars, as ManipulatorParams always did, and refuses booleans."""

from __future__ import annotations

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.control.ctc import CtcGains
from rapm_cosim.control.fuzzy.surface import FuzzyScaling
from rapm_cosim.control.rafsmsc import RafsmscGains
from rapm_cosim.model.sensors import NoiseSpec


def test_numpy_scalars_are_accepted_everywhere():
    g = CtcGains(kp=(np.float32(900.0), np.float64(400.0)), kd=(150, np.int64(60)), tau_max=np.float32(10))
    assert g.kp == (900.0, 400.0) and type(g.kp[0]) is float and g.kd == (150.0, 60.0)
    r = RafsmscGains(rho=np.float32(2.5), delta_r=np.int32(3))
    assert (r.rho, r.delta_r) == (2.5, 3.0)
    n = NoiseSpec(std_pos=np.float32(0.5), std_vel=0, seed=np.int64(7))
    assert (n.std_pos, n.seed) == (0.5, 7) and type(n.seed) is int
    assert FuzzyScaling(s_scale=np.float32(0.5)).s_scale == 0.5


@pytest.mark.parametrize("make, match", [
    (lambda: CtcGains(kp=(True, 900.0)), r"^kp = \(True, 900\.0\) is invalid: expected 2 finite numbers$"),
    (lambda: RafsmscGains(rho=True), r"^rho = True is invalid: expected a real number$"),
    (lambda: NoiseSpec(std_pos=-1.0), r"^noise std_pos = -1\.0 is invalid: expected a number >= 0$"),
    (lambda: NoiseSpec(seed=1.5), r"^noise seed = 1\.5 is invalid: expected an integer >= 0$"),
    (lambda: FuzzyScaling(k_scale=False), r"^k_scale = False is invalid: expected a positive real number$"),
])
def test_bad_values_name_the_field(make, match):
    with pytest.raises(ParameterError, match=match):
        make()
