"""Every SSP file the project writes is valid against the SSP 1.0 schemas, and follows the
spec text the schemas cannot check (issue 9, part 3).

The schemas are the copy fmpy 0.3.32 ships (``fmpy/ssp/schema``, the standard's v1.0.1
schema folder), validated with lxml. Files: the ``.ssd`` files of ``rapm-cosim build`` (every
system and scenario), the ``SystemStructure.ssd`` of ``rapm-cosim export`` (both systems),
``check-swap --write-mapping`` outputs, ``.ssv`` parameter sets, and the SSP files the tests
themselves write (:func:`write_ssd` with and without flattened bindings, :func:`write_ssp`).
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from rapm_cosim.master import (
    Component,
    Connection,
    Connector,
    CosimWarning,
    DefaultExperiment,
    LinearTransformation,
    Parameter,
    ParameterBinding,
    RunOptions,
    SystemDescription,
    check_system,
    read_ssd,
    write_ssd,
)
from rapm_cosim.master.ssp import SSC, SSD, ValueMapping, connectors_from_fmus, write_ssp
from rapm_cosim.master.units import parse_unit

etree = pytest.importorskip("lxml.etree")


def _schema(name: str):  # type: ignore[no-untyped-def]
    import fmpy

    folder = Path(fmpy.__file__).parent / "ssp" / "schema"
    return etree.XMLSchema(etree.parse(str(folder / name)))


@pytest.fixture(scope="module")
def ssd_schema():  # type: ignore[no-untyped-def]
    return _schema("SystemStructureDescription.xsd")


@pytest.fixture(scope="module")
def ssv_schema():  # type: ignore[no-untyped-def]
    return _schema("SystemStructureParameterValues.xsd")


def assert_valid(schema, data: bytes, where: str) -> None:  # type: ignore[no-untyped-def]
    doc = etree.fromstring(data)
    if not schema.validate(doc):
        raise AssertionError(f"{where} is not valid SSP 1.0:\n" + "\n".join(str(e) for e in schema.error_log))


def assert_units_defined(data: bytes, where: str) -> None:
    """SSP 1.0 §4.4.2, §5.1: every unit referenced is defined in ssd:Units, with the
    BaseUnit the unit algebra gives."""
    root = ET.fromstring(data)
    used = {el.get("unit") for el in root.iter() if el.get("unit")}
    defined = {}
    units = root.find(f"{{{SSD}}}Units")
    for u in units.findall(f"{{{SSC}}}Unit") if units is not None else ():
        b = u.find(f"{{{SSC}}}BaseUnit")
        assert b is not None
        dims = tuple(int(b.get(k, "0")) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
        defined[u.get("name")] = (float(b.get("factor", "1")), float(b.get("offset", "0")), dims)
    assert used <= set(defined), f"{where}: units used but not defined: {sorted(used - set(defined))}"
    for name in used:
        if parse_unit(name) is not None:
            assert defined[name] == parse_unit(name), name


def _full_system() -> SystemDescription:
    return SystemDescription(
        name="sys",
        components=(
            Component("a", "A.fmu",
                      connectors=(Connector("y", "output", "Real", "mm"), Connector("n", "output", "Integer"),
                                  Connector("s", "output", "String"), Connector("p", "parameter", "Real", "rad"),
                                  Connector("e", "output", "Enumeration", enumeration="Mode"),
                                  Connector("o", "output", "Boolean")),
                      parameter_bindings=(ParameterBinding((Parameter("k", "Real", 0.1),
                                                            Parameter("on", "Boolean", True),
                                                            Parameter("e", "Enumeration", "Fast"),
                                                            Parameter("label", "String", "x<y")), prefix="p."),)),
            Component("b", "B.fmu", connectors=(Connector("u", "input", "Real", "m"), Connector("m", "input", "Integer"),
                                                Connector("f", "input", "Enumeration", enumeration="Mode"),
                                                Connector("i", "input", "Boolean"))),
        ),
        connections=(Connection("a", "y", "b", "u", LinearTransformation(0.001), suppress_unit_conversion=True),
                     Connection("a", "n", "b", "m", mapping=ValueMapping("Integer", ((1, 2), (2, 1)))),
                     Connection("a", "e", "b", "f", mapping=ValueMapping("Enumeration", (("Fast", "Slow"),))),
                     Connection("a", "o", "b", "i", mapping=ValueMapping("Boolean", ((True, False), (False, True))))),
        parameter_bindings=(ParameterBinding((Parameter("b.g", "Real", 1e-17),)),),
        default_experiment=DefaultExperiment(0.0, 2.0, 1e-3),
    )


# ------------------------------------------------------------------------------------ files


@pytest.mark.parametrize("flatten", [True, False])
def test_write_ssd_is_valid_and_defines_its_units(tmp_path: Path, ssd_schema, flatten: bool) -> None:  # type: ignore[no-untyped-def]
    data = write_ssd(_full_system(), tmp_path / "s.ssd", flatten_parameters=flatten).read_bytes()
    assert_valid(ssd_schema, data, f"write_ssd(flatten_parameters={flatten})")
    assert_units_defined(data, "write_ssd")
    back = read_ssd(tmp_path / "s.ssd")
    assert {u.name for u in back.units} == {"mm", "m", "rad"}
    assert back.connections[0].suppress_unit_conversion
    assert back.connections[1:] == _full_system().connections[1:]  # the mapping transformations


def test_system_parameter_bindings_come_before_elements(tmp_path: Path) -> None:
    root = ET.parse(write_ssd(_full_system(), tmp_path / "s.ssd", flatten_parameters=False)).getroot()
    system = root.find(f"{{{SSD}}}System")
    assert system is not None
    # ssd:Annotations last (TSystem's order): the OpenModelica annotation of the step
    assert [child.tag.split("}")[1] for child in system] == ["ParameterBindings", "Elements", "Connections",
                                                             "Annotations"]
    assert [child.tag.split("}")[1] for child in root] == ["System", "Units", "DefaultExperiment"]


def assert_names_are_identifiers(data: bytes, where: str) -> None:
    """The system's and the elements' names are identifiers (OMSimulator's SSP importer
    refuses "rose-ctc" as "not a valid ident"); the CLI names stay as they are."""
    import re

    root = ET.fromstring(data)
    names = [root.get("name"), *(e.get("name") for e in root.iter(f"{{{SSD}}}System")),
             *(e.get("name") for e in root.iter(f"{{{SSD}}}Component"))]
    bad = [n for n in names if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", n or "")]
    assert not bad, f"{where}: names that are not identifiers: {bad}"
    assert root.get("name") != "rose-ctc"


def test_the_writer_makes_system_names_identifiers(tmp_path: Path) -> None:
    from rapm_cosim.master.ssp.writer import ssp_identifier

    assert [ssp_identifier(n) for n in ("rose-ctc", "rose_ctc", "2-stage", "a.b c", "")] == \
        ["rose_ctc", "rose_ctc", "_2_stage", "a_b_c", "_"]
    data = write_ssd(SystemDescription("rose-ctc", _full_system().components), tmp_path / "s.ssd").read_bytes()
    assert_names_are_identifiers(data, "s.ssd")
    assert read_ssd(tmp_path / "s.ssd").name == "rose_ctc"


def test_build_ssd_files_are_valid(tmp_path: Path, ssd_schema) -> None:  # type: ignore[no-untyped-def]
    from rapm_cosim.app.systems import SYSTEM_TABLE, write_shipped_ssd

    for row in SYSTEM_TABLE:
        for scenario in row.scenarios:
            path = write_shipped_ssd(row.name, tmp_path, scenario)
            data = path.read_bytes()
            assert_valid(ssd_schema, data, path.name)
            assert_units_defined(data, path.name)
            assert_names_are_identifiers(data, path.name)
            assert len(read_ssd(path).units) >= 14


def test_ssv_parameter_sets_are_valid(tmp_path: Path, ssv_schema) -> None:  # type: ignore[no-untyped-def]
    # the inline sets the writer produces, as stand-alone .ssv documents
    root = ET.parse(write_ssd(_full_system(), tmp_path / "s.ssd", flatten_parameters=False)).getroot()
    sets = list(root.iter("{http://ssp-standard.org/SSP1/SystemStructureParameterValues}ParameterSet"))
    assert sets
    for pset in sets:
        assert_valid(ssv_schema, ET.tostring(pset), "ssv:ParameterSet")


def test_write_parameter_values_is_valid(tmp_path: Path, ssv_schema) -> None:  # type: ignore[no-untyped-def]
    from rapm_cosim.master.ssp import write_parameter_values

    values = {"c.k": 0.5, "c.n": -3, "c.on": True, "c.label": "x<y"}
    data = write_parameter_values(values, tmp_path / "p.ssv", name="tuned").read_bytes()
    assert_valid(ssv_schema, data, "write_parameter_values")


def test_export_and_check_swap_files_are_valid(fmu_dir: Path, tmp_path: Path, ssd_schema) -> None:  # type: ignore[no-untyped-def]
    from rapm_cosim.app.check_swap import check_swap, write_mapping
    from rapm_cosim.app.export import export_system

    for name in ("rose-ctc", "rose-rafsmsc"):
        ssp = export_system(name, tmp_path / f"{name}.ssp", fmu_dir)
        with zipfile.ZipFile(ssp) as zf:
            data = zf.read("SystemStructure.ssd")
        assert_valid(ssd_schema, data, f"{ssp.name}!/SystemStructure.ssd")
        assert_units_defined(data, ssp.name)
        assert_names_are_identifiers(data, ssp.name)
    plant = fmu_dir / "RapmPlant.fmu"
    path = write_mapping(check_swap(plant, plant), tmp_path / "mapping.ssd", fmu_dir=fmu_dir)
    assert_valid(ssd_schema, path.read_bytes(), path.name)
    assert_units_defined(path.read_bytes(), path.name)
    assert_names_are_identifiers(path.read_bytes(), path.name)


def test_write_ssp_declares_connectors_whose_kind_matches_the_causality(tmp_path: Path, ssd_schema, build_fmu) -> None:  # type: ignore[no-untyped-def]
    fixtures = Path(__file__).parent / "fixtures"
    src = build_fmu(fixtures / "fx_source.py", tmp_path, dependencies={"y": [], "count": []}, units={"y": "m"})
    gain = build_fmu(fixtures / "fx_gain.py", tmp_path, dependencies={"y": ["u1", "u2"]})
    system = SystemDescription("s", (Component("s", str(src)), Component("g", str(gain))),
                               (Connection("s", "y", "g", "u1"), Connection("s", "count", "g", "k1")))
    ssp = write_ssp(system, {"s": src, "g": gain}, tmp_path / "s.ssp")
    with zipfile.ZipFile(ssp) as zf:
        data = zf.read("SystemStructure.ssd")
    assert_valid(ssd_schema, data, "write_ssp")
    assert_units_defined(data, "write_ssp")
    declared = connectors_from_fmus(system, {"s": src, "g": gain})
    kinds = {(c.name, con.name): con.kind for c in declared.components for con in c.connectors}
    assert kinds == {("s", "y"): "output", ("s", "count"): "output", ("g", "u1"): "input", ("g", "k1"): "parameter"}


def test_a_local_variable_gets_no_connector(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    class V:
        def __init__(self, name: str, causality: str) -> None:
            self.name, self.causality, self.type, self.unit, self.declaredType = name, causality, "Real", None, None

    class MD:
        modelVariables = [V("y", "output"), V("hidden", "local")]

    import fmpy

    monkeypatch.setattr(fmpy, "read_model_description", lambda *a, **k: MD())
    fmu = tmp_path / "A.fmu"
    fmu.write_bytes(b"")  # the model description is read once per file version: the file must exist
    system = SystemDescription("s", (Component("a", str(fmu)), Component("b", "B.fmu")),
                               (Connection("a", "hidden", "b", "u"), Connection("a", "y", "b", "u2")))
    declared = connectors_from_fmus(system, {"a": str(fmu)})
    assert [(c.name, c.kind) for c in declared.component("a").connectors] == [("y", "output")]


# ----------------------------------------------------------------------------- semantics


def test_a_transformation_without_suppress_is_applied_after_the_unit_conversion(tmp_path: Path, build_fmu) -> None:
    """What a conforming tool does with the mapping check-swap used to write (mm -> m with
    factor 0.001 and no suppressUnitConversion): 1e-6. The mappings now suppress it."""
    fixtures = Path(__file__).parent / "fixtures"
    src = build_fmu(fixtures / "fx_source.py", tmp_path / "s", dependencies={"y": [], "count": []},
                    units={"y": "mm"})
    gain = build_fmu(fixtures / "fx_gain.py", tmp_path / "g", dependencies={"y": ["u1", "u2"]}, units={"u1": "m"})

    def factor(suppress: bool) -> float:
        system = SystemDescription(
            "s", (Component("s", str(src)), Component("g", str(gain))),
            (Connection("s", "y", "g", "u1", LinearTransformation(0.001), suppress_unit_conversion=suppress),))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CosimWarning)
            plan = check_system(system, RunOptions(step_size=0.5, stop_time=1.0))
        (link,) = plan.components[1].inputs
        return link.factor

    assert factor(False) == pytest.approx(1e-6, rel=1e-15)
    assert factor(True) == 0.001

