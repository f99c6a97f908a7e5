"""The experiment's vendor annotations (``master/ssp/annotations.py``): the step size written for
every engine (the OSP annotation for libcosim and Ecos, the OpenModelica one OMSimulator's SSP
importer requires on the root system), read back from either, a disagreement refused, and every
annotation the master does not read named in one warning. The engines themselves load the
exported files in tests/test_omsimulator.py, tests/test_libcosim.py and tests/test_ecos.py."""

from __future__ import annotations

import re
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rapm_cosim.master import (
    Component,
    CosimWarning,
    DefaultExperiment,
    SspError,
    SystemDescription,
    read_ssd,
    write_ssd,
)
from rapm_cosim.master.ssp import SSC, SSD

FIXTURE = Path(__file__).parent / "fixtures" / "ssp" / "omsimulator_style.ssd"


def _system(de: DefaultExperiment) -> SystemDescription:
    return SystemDescription("rose-ctc", (Component("a", "a.fmu"),), default_experiment=de)


def _read_quietly(path: Path) -> SystemDescription:
    with warnings.catch_warnings():
        warnings.simplefilter("error", CosimWarning)  # a note here would be a defect
        return read_ssd(path)


def test_the_step_is_written_for_osp_and_for_omsimulator(tmp_path: Path) -> None:
    data = write_ssd(_system(DefaultExperiment(0.0, 2.5, 0.004)), tmp_path / "s.ssd").read_bytes()
    text = data.decode()
    # OMSimulator (pugixml) matches the elements by their prefixed names, not by namespace
    system = text[text.index("<ssd:System "):text.index("</ssd:System>")]
    oms = re.search(r'<ssd:Annotations>\s*<ssc:Annotation type="org.openmodelica">\s*<oms:Annotations>\s*'
                    r'<oms:SimulationInformation>\s*<oms:FixedStepMaster ([^>]*)/>', system)
    assert oms is not None, system
    assert 'description="oms-ma"' in oms.group(1) and 'stepSize="0.004"' in oms.group(1)
    assert 'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"' in text
    root = ET.fromstring(data)
    de = root.find(f"{{{SSD}}}DefaultExperiment")
    assert de is not None and de.get("stopTime") == "2.5"  # where OMSimulator's importer reads the stop time
    osp = de.find(".//{http://opensimulationplatform.com/SSP/OSPAnnotations}FixedStepAlgorithm")
    assert osp is not None and osp.get("baseStepSize") == "0.004"
    # the annotation is the root system's last child (TSystem's order)
    system_el = root.find(f"{{{SSD}}}System")
    assert system_el is not None and system_el[-1].tag == f"{{{SSD}}}Annotations"
    assert _read_quietly(tmp_path / "s.ssd").default_experiment == DefaultExperiment(0.0, 2.5, 0.004)


def test_no_step_no_annotation(tmp_path: Path) -> None:
    data = write_ssd(_system(DefaultExperiment(0.0, 1.0, None)), tmp_path / "s.ssd").read_bytes()
    assert b"org.openmodelica" not in data and b"FixedStepAlgorithm" not in data
    assert _read_quietly(tmp_path / "s.ssd").default_experiment == DefaultExperiment(0.0, 1.0, None)


def test_omsimulators_own_files_give_their_step_and_name_the_rest() -> None:
    with pytest.warns(CosimWarning) as caught:
        system = read_ssd(FIXTURE)
    assert system.default_experiment == DefaultExperiment(0.0, 4.0, 0.002)
    (note,) = [str(w.message) for w in caught]
    assert "annotations the master does not read" in note
    assert "org.openmodelica on ssd:System 'root' (oms:Buses)" in note
    assert "org.openmodelica on ssd:DefaultExperiment" in note  # OMSimulator's result file settings
    assert "com.example.layout on ssd:Component 'source'" in note


def _with(tmp_path: Path, old: str, new: str) -> Path:
    text = FIXTURE.read_text()
    assert old in text
    path = tmp_path / "s.ssd"
    path.write_text(text.replace(old, new))
    return path


def test_an_osp_step_that_disagrees_with_omsimulators_is_refused(tmp_path: Path) -> None:
    osp = ('<ssd:DefaultExperiment startTime="0.000000" stopTime="4.000000">\n<ssd:Annotations><ssc:Annotation '
           'type="com.opensimulationplatform" xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">'
           '<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{}"/></osp:Algorithm></ssc:Annotation>')
    old = '<ssd:DefaultExperiment startTime="0.000000" stopTime="4.000000">\n\t\t<ssd:Annotations>'
    path = _with(tmp_path, old, osp.format("0.001"))
    with pytest.raises(SspError, match=r"disagree: osp:FixedStepAlgorithm baseStepSize=0.001; "
                                       r"oms:FixedStepMaster stepSize=0.002000"), warnings.catch_warnings():
        warnings.simplefilter("ignore", CosimWarning)
        read_ssd(path)
    path = _with(tmp_path, old, osp.format("2e-3"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CosimWarning)
        assert read_ssd(path).default_experiment == DefaultExperiment(0.0, 4.0, 0.002)


@pytest.mark.parametrize("step", ["0", "-0.001", "nan", "fast"])
def test_a_step_that_is_not_a_positive_number_is_refused(tmp_path: Path, step: str) -> None:
    path = _with(tmp_path, 'stepSize="0.002000"', f'stepSize="{step}"')
    with pytest.raises(SspError, match="stepSize"), warnings.catch_warnings():
        warnings.simplefilter("ignore", CosimWarning)
        read_ssd(path)


def test_a_variable_step_master_is_named_not_taken_for_a_step(tmp_path: Path) -> None:
    path = _with(tmp_path, '<oms:FixedStepMaster description="oms-ma" stepSize="0.002000" relativeTolerance="0.000100" />',
                 '<oms:VariableStepMaster description="oms-mav" initialStepSize="1e-3" maximumStepSize="0.1" />')
    with pytest.warns(CosimWarning, match=r"org.openmodelica on ssd:System 'root' \(oms:VariableStepMaster, oms:Buses\)"):
        system = read_ssd(path)
    assert system.default_experiment == DefaultExperiment(0.0, 4.0, None)


def test_an_osp_only_file_reads_as_before(tmp_path: Path) -> None:
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", {"name": "x", "version": "1.0"})
    system = ET.SubElement(root, f"{{{SSD}}}System", {"name": "x"})
    comp = ET.SubElement(ET.SubElement(system, f"{{{SSD}}}Elements"), f"{{{SSD}}}Component",
                         {"name": "a", "source": "a.fmu"})
    ann = ET.SubElement(ET.SubElement(comp, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation",
                        {"type": "com.opensimulationplatform"})
    ET.SubElement(ann, "{http://opensimulationplatform.com/SSP/OSPAnnotations}StepSizeHint", {"value": "0.01"})
    de = ET.SubElement(root, f"{{{SSD}}}DefaultExperiment", {"stopTime": "3"})
    osp = ET.SubElement(ET.SubElement(de, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation",
                        {"type": "com.opensimulationplatform"})
    ET.SubElement(ET.SubElement(osp, "{http://opensimulationplatform.com/SSP/OSPAnnotations}Algorithm"),
                  "{http://opensimulationplatform.com/SSP/OSPAnnotations}FixedStepAlgorithm", {"baseStepSize": "1e-4"})
    (tmp_path / "s.ssd").write_bytes(ET.tostring(root))
    # libcosim's step size hint (multi-rate) is not what our master does: named
    with pytest.warns(CosimWarning, match="com.opensimulationplatform on ssd:Component 'a'"):
        system_read = read_ssd(tmp_path / "s.ssd")
    assert system_read.default_experiment == DefaultExperiment(0.0, 3.0, 1e-4)
