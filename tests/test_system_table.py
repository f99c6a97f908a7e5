"""The one table of systems (``rapm_cosim.app.systems.SYSTEM_TABLE``) drives the names, what
``rapm-cosim build`` builds and writes, and the list of docs/reference.md: a row added to it is a
system by name, written and built, and a row that cannot be right is refused naming the field."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rapm_cosim.app import building, systems
from rapm_cosim.app.systems import SYSTEM_TABLE, SystemRow
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.master.ssp import read_ssd

ROOT = Path(__file__).resolve().parents[1]

#: a system no family had: the integral CTC with the native plant, FMI 2.0, two scenarios
EXTRA = SystemRow("rose-ctc-integral-cplant", "rose-ctc", "variant",
                  {"trajectory": "RoseTrajectory", "controller": "CtcIntegralController", "plant": "RapmPlantNative"},
                  scenarios=("nominal", "offset"), why="a test row")


@pytest.fixture
def extra_row(monkeypatch: pytest.MonkeyPatch) -> SystemRow:
    monkeypatch.setattr(systems, "SYSTEM_TABLE", (*SYSTEM_TABLE, EXTRA))
    return EXTRA


def test_the_docs_list_of_systems_is_the_table() -> None:
    doc = (ROOT / "docs" / "reference.md").read_text()
    assert systems.markdown_table() in doc, (
        "docs/reference.md 'Systems by name' is stale: paste the output of python -c "
        "\"from rapm_cosim.app.systems import markdown_table; print(markdown_table())\"")
    for r in SYSTEM_TABLE:
        assert f"| `{r.name}` |" in doc


def test_the_docs_table_changes_with_a_row(extra_row: SystemRow) -> None:
    table = systems.markdown_table()
    assert "| `rose-ctc-integral-cplant` |" in table and "`RapmPlantNative.fmu`" in table
    assert "every one but uncertain, disturbance, noise (a test row)" in table


def test_a_row_added_to_the_table_is_a_system_by_name(extra_row: SystemRow, tmp_path: Path) -> None:
    assert systems.system_names()[-1] == "rose-ctc-integral-cplant"
    system = systems.named_system("rose-ctc-integral-cplant", tmp_path, "offset")
    assert {c.name: Path(c.source).name for c in system.components} == {
        "trajectory": "RoseTrajectory.fmu", "controller": "CtcIntegralController.fmu", "plant": "RapmPlantNative.fmu"}
    assert systems.system_models("rose-ctc-integral-cplant")["plant"] == "RapmPlantNative"
    assert systems.build_command("rose-ctc-integral-cplant") == "rapm-cosim build"
    with pytest.raises(ParameterError, match=r"one of nominal, offset for rose-ctc-integral-cplant \(a test row\)"):
        systems.named_system("rose-ctc-integral-cplant", tmp_path, "noise")


def test_a_row_added_to_the_table_is_written_and_built(extra_row: SystemRow, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from rapm_cosim.build import fmus

    asked: list[tuple[tuple[str, ...], int]] = []

    def build_all(out_dir: Path, models: tuple[str, ...], fmi_version: int = 2) -> dict[str, Path]:
        asked.append((tuple(models), fmi_version))
        return {}

    monkeypatch.setattr(fmus, "build_all", build_all)
    written = building.build(tmp_path, fmi_version=2)
    names = {p.name for p in written}
    assert {"rose-ctc-integral-cplant.ssd", "rose-ctc-integral-cplant-offset.ssd"} <= names
    assert "rose-ctc-integral-cplant-noise.ssd" not in names
    assert names == {p.name for p in building.shipped_ssd_paths(tmp_path)}
    ssd = read_ssd(tmp_path / "rose-ctc-integral-cplant-offset.ssd")
    assert Path(ssd.component("plant").source).name == "RapmPlantNative.fmu"
    [(models, version)] = asked
    assert version == 2 and "CtcIntegralController" in models and "RapmPlantNative" in models
    assert "CtcController-fmi3" not in models and len(models) == len(set(models))


def test_a_row_naming_a_model_the_project_does_not_build_fails_the_build_before_it_starts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    motor = dataclasses.replace(EXTRA, models={**EXTRA.models, "plant": "RapmMotor"})
    monkeypatch.setattr(systems, "SYSTEM_TABLE", (*SYSTEM_TABLE, motor))
    with pytest.raises(ParameterError, match=r"models = 'RapmMotor' is invalid: expected FMUs this project builds"):
        building.build(tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_build_builds_the_models_of_its_fmi_version_s_rows() -> None:
    fmi2, fmi3 = systems.built_models(2), systems.built_models(3)
    assert set(fmi2) == {m for r in SYSTEM_TABLE if r.fmi_version == 2 for m in r.models.values()}
    assert set(fmi3) == {m for r in SYSTEM_TABLE if r.fmi_version == 3 for m in r.models.values()}
    assert "CtcSampledController" in fmi2 and "CtcSampledController" not in fmi3  # no FMI 3.0 row has it
    assert [m.endswith("Native") for m in fmi2] == sorted(m.endswith("Native") for m in fmi2)  # Python FMUs first


def test_every_written_ssd_is_a_row_in_one_of_its_scenarios() -> None:
    for version in (2, 3):
        pairs = systems.written_systems(version)
        assert pairs == [(r.name, s) for r in SYSTEM_TABLE if r.fmi_version == version for s in r.scenarios]
    assert ("rose-ctc-native", "noise") not in systems.written_systems(2)
    assert ("rose-ctc-native-fmi3", "offset") in systems.written_systems(3, kind="native")
    assert all(r.kind == "native" for r in (systems.row(n) for n, _ in systems.written_systems(3, kind="native")))


def test_the_fmi3_rows_name_the_fmi3_builds_and_a_subset_mixes_versions(tmp_path: Path) -> None:
    system = systems.named_system("rose-ctc-native-fmi3", tmp_path)
    assert all(c.source.endswith("-fmi3.fmu") for c in system.components)
    mixed = systems.named_system("rose-ctc-native-fmi3", tmp_path, fmi3=("plant",))
    assert {c.name for c in mixed.components if c.source.endswith("-fmi3.fmu")} == {"plant"}
    assert systems.named_system("rose-ctc", tmp_path, fmi3=("plant",)).component("plant").source.endswith(
        "RapmPlant-fmi3.fmu")
    with pytest.raises(ParameterError, match=r"fmi3 = 'motor' is invalid: expected components of rose-ctc"):
        systems.named_system("rose-ctc", tmp_path, fmi3=("motor",))


@pytest.mark.parametrize(("change", "field"), [
    ({"models": {"trajectory": "RoseTrajectory", "plant": "RapmPlant"}}, "x.models"),
    ({"fmi_version": 4}, "x.fmi_version"),
    ({"scenarios": ("nominal", "windy")}, "x.scenarios"),
    ({"scenarios": ()}, "x.scenarios"),
])
def test_a_row_that_cannot_be_right_is_refused_naming_the_field(change: dict, field: str) -> None:
    with pytest.raises(ParameterError) as info:
        dataclasses.replace(dataclasses.replace(SYSTEM_TABLE[0], name="x"), **change)
    assert info.value.field == field


def test_a_model_the_project_does_not_build_is_refused_before_building(tmp_path: Path) -> None:
    from rapm_cosim.build.fmus import build_all

    with pytest.raises(ParameterError, match=r"models = 'RapmMotor' is invalid: expected FMUs this project builds"):
        build_all(tmp_path / "out", models=("RapmMotor",))
    assert not (tmp_path / "out").exists()
