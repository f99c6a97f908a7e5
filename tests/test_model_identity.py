"""What fmpy's reading of a modelDescription.xml lets through or reports without a name
(rapm_cosim.master.model_descriptions.identity_problem): an unknown fmiVersion, a
valueReference held by two FMI 3.0 variables. Refused before the run, naming the file."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from rapm_cosim.master import check_system
from rapm_cosim.master.errors import SystemValidationError
from rapm_cosim.master.ssp import Component, SystemDescription


def _fmu(tmp_path: Path, version: str, second_vr: int) -> Path:
    md = (f'<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="{version}" modelName="m" '
          'instantiationToken="{00000000-0000-0000-0000-000000000000}"><CoSimulation modelIdentifier="m"/>'
          '<ModelVariables><Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>'
          '<Float64 name="a" valueReference="1" causality="output" variability="continuous"/>'
          f'<Float64 name="b" valueReference="{second_vr}" causality="output" variability="continuous"/>'
          '</ModelVariables><ModelStructure><Output valueReference="1"/>'
          f'<Output valueReference="{second_vr}"/></ModelStructure></fmiModelDescription>')
    path = tmp_path / f"m{version}_{second_vr}.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", md)
    return path


def _problems(fmu: Path) -> str:
    with pytest.raises(SystemValidationError) as info:
        check_system(SystemDescription("s", (Component("m", str(fmu)),)))
    return str(info.value)


def test_a_valuereference_held_by_two_fmi3_variables_is_named(tmp_path: Path) -> None:
    text = _problems(_fmu(tmp_path, "3.0", 1))
    assert "m3.0_1.fmu/modelDescription.xml: valueReference 1 is held by both 'a' and 'b'" in text


@pytest.mark.parametrize("version", ["3.1", "2.5", "4.0", ""])
def test_an_fmi_version_this_master_does_not_implement_is_refused(tmp_path: Path, version: str) -> None:
    text = _problems(_fmu(tmp_path, version, 2))
    assert f"fmiVersion {version!r} is not one of 1.0, 2.0, 3.0" in text


def test_distinct_valuereferences_pass_the_identity_check(tmp_path: Path) -> None:
    """The same FMU with two valueReferences gets past the check (its next problem is the
    missing binary, named by the master's own check)."""
    text = _problems(_fmu(tmp_path, "3.0", 2))
    assert "held by both" not in text and "fmiVersion" not in text and "has no binary for this platform" in text
