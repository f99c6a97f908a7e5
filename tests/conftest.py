"""Shared fixtures: the project's FMUs and the test fixture FMUs, built once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """A folder with every FMU of ``rapm-cosim build`` (Python FMUs and the native plant).
    Tests may add files to it but must not change the FMUs."""
    from rapm_cosim.build.fmus import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def rogue_fmu(tmp_path_factory):
    """A controller FMU with the controller's ports whose torques turn NaN from its parameter
    ``nan_at`` on (``tests/fixtures/fx_rogue_controller.py``), to exercise failure paths."""
    from rapm_cosim.build.pythonfmu_build import build_fmu

    deps = {f"tau_a{i}": ["x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d"] for i in (1, 2, 3)}
    return build_fmu(FIXTURES / "fx_rogue_controller.py", tmp_path_factory.mktemp("rogue"), dependencies=deps)
