"""Shared fixtures: the project's FMUs, built once per test session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """A folder with every FMU of ``rapm-cosim build`` (Python FMUs and the native plant).
    Tests may add files to it but must not change the FMUs."""
    from rapm_cosim.build.fmus import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out
