"""``rapm-cosim export`` of an ``.ssd``: every FMU its components name is packed under
``resources/`` (``../``, an absolute path and a link included) and the sources rewritten; only
files that are not FMUs are refused (tests/test_bad_input.py has the refusals). An experiment the
system does not state is the FMUs' (what the master runs it with), written for every engine."""

from __future__ import annotations

import dataclasses
import os
import zipfile
from pathlib import Path

import pytest

from rapm_cosim.app.export import export_system
from rapm_cosim.app.systems import write_shipped_ssd
from rapm_cosim.master import DefaultExperiment, read_system, write_ssd


@pytest.fixture
def spread(fmu_dir: Path, tmp_path: Path) -> Path:
    """rose-ctc's .ssd in ``tmp/system/``, its plant named as ``../fmus/RapmPlant.fmu``, its
    controller by an absolute path, its trajectory through a link to a file outside the folder."""
    outside = tmp_path / "fmus"
    outside.mkdir()
    for name in ("RapmPlant", "CtcController", "RoseTrajectory"):
        os.link(fmu_dir / f"{name}.fmu", outside / f"{name}.fmu")
    folder = tmp_path / "system"
    folder.mkdir()
    os.symlink(outside / "RoseTrajectory.fmu", folder / "Trajectory.fmu")
    text = write_shipped_ssd("rose-ctc", folder).read_text()
    for old, new in (('source="RapmPlant.fmu"', 'source="../fmus/RapmPlant.fmu"'),
                     ('source="CtcController.fmu"', f'source="{outside / "CtcController.fmu"}"'),
                     ('source="RoseTrajectory.fmu"', 'source="Trajectory.fmu"')):
        assert old in text
        text = text.replace(old, new)
    ssd = folder / "spread.ssd"
    ssd.write_text(text)
    return ssd


def test_export_packs_every_fmu_a_system_names_and_rewrites_the_sources(spread: Path, fmu_dir: Path,
                                                                         tmp_path: Path) -> None:
    ssp = export_system(str(spread), tmp_path / "out" / "spread.ssp")
    with zipfile.ZipFile(ssp) as zf:
        members = set(zf.namelist())
        for name in ("RapmPlant", "CtcController", "RoseTrajectory"):  # the link: packed as the file it names
            assert zf.read(f"resources/{name}.fmu") == (fmu_dir / f"{name}.fmu").read_bytes()
    assert members == {"SystemStructure.ssd", "resources/RapmPlant.fmu", "resources/CtcController.fmu",
                       "resources/RoseTrajectory.fmu"}
    system = read_system(ssp)
    assert {c.name: c.source for c in system.components} == {
        "plant": "resources/RapmPlant.fmu", "controller": "resources/CtcController.fmu",
        "trajectory": "resources/RoseTrajectory.fmu"}
    # the parameters travel with it, flattened onto the components
    assert read_system(spread).parameter_values() == system.parameter_values()


def test_an_export_states_the_experiment_the_fmus_give(fmu_dir: Path, tmp_path: Path) -> None:
    """An .ssd without a DefaultExperiment: the archive states the FMUs' own (they agree: 0 to
    6.283 s, 1 ms), for OMSimulator, whose importer needs the step on the root system."""
    bare = fmu_dir / "rose-ctc-no-experiment.ssd"  # beside the FMUs it names
    write_ssd(dataclasses.replace(read_system(write_shipped_ssd("rose-ctc", fmu_dir)), default_experiment=None), bare)
    assert read_system(bare).default_experiment is None
    ssp = export_system(str(bare), tmp_path / "bare.ssp")
    assert read_system(ssp).default_experiment == DefaultExperiment(0.0, 6.283, 0.001)
    assert b'<oms:FixedStepMaster description="oms-ma" stepSize="0.001"' in \
        zipfile.ZipFile(ssp).read("SystemStructure.ssd")


def test_a_run_reports_the_annotations_the_master_does_not_read(fmu_dir: Path, tmp_path: Path) -> None:
    """The reader's note is one of the run's warnings (the CLI prints it as ``warning: ...``)."""
    from rapm_cosim.app.runs import run_system

    text = write_shipped_ssd("rose-ctc", fmu_dir).read_text()
    vendor = ('<ssd:Annotations><ssc:Annotation type="com.example.layout"><Position x="1"/></ssc:Annotation>'
              '</ssd:Annotations></ssd:Component>')
    marked = fmu_dir / "rose-ctc-vendor-annotation.ssd"  # beside the FMUs it names
    marked.write_text(text.replace("</ssd:Component>", vendor, 1))
    run = run_system(str(marked), tmp_path / "out", stop_time=0.01)
    assert run.completed
    (note,) = [w for w in run.warnings if "annotations the master does not read" in w]
    assert "com.example.layout on ssd:Component 'trajectory'" in note
