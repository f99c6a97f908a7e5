"""Hierarchical SSP systems, parameter mappings and units in parameter sets (issue 28).

Each fixture system of ``tests/fixtures/ssp_hierarchy`` is read by the master and run against
the same system flattened by hand (built here in Python): the same columns and the same
values, bit for bit, and the same parameters set into the FMUs. The fast tests read the
fixtures without FMUs (what the reader flattens, what it refuses, every problem at once).
"""

from __future__ import annotations

import dataclasses
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.master import (
    Component,
    Connection,
    CosimWarning,
    LinearTransformation,
    Parameter,
    ParameterBinding,
    RunOptions,
    SspError,
    SystemDescription,
    SystemValidationError,
    check_system,
    read_ssd,
    read_system,
    run,
)
from rapm_cosim.master.ssp import SspProblems

FIXTURES = Path(__file__).parent / "fixtures"
SYSTEMS = FIXTURES / "ssp_hierarchy"
OPTIONS = RunOptions(step_size=0.25, stop_time=1.0)
pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


def _make_enumeration(fmu: Path, names: tuple[str, ...]) -> None:
    """Declare the Integer variables ``names`` of ``fmu`` Enumerations of type ``Mode``
    {Slow=1, Fast=2} (pythonfmu has no Enumeration; its Integer calls serve them)."""
    with zipfile.ZipFile(fmu) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    md = members["modelDescription.xml"].decode("utf-8")
    for name in names:
        pattern = re.compile(rf'(<ScalarVariable name="{re.escape(name)}"[^>]*>\s*)<Integer')
        md, count = pattern.subn(r'\1<Enumeration declaredType="Mode"', md)
        assert count == 1, name
    types = ('<TypeDefinitions><SimpleType name="Mode"><Enumeration><Item name="Slow" value="1"/>'
             '<Item name="Fast" value="2"/></Enumeration></SimpleType></TypeDefinitions>')
    anchor = md.index("<ModelVariables")
    for tag in ("<LogCategories", "<DefaultExperiment", "<VendorAnnotations"):
        if tag in md[:anchor]:
            anchor = md.index(tag)
    members["modelDescription.xml"] = (md[:anchor] + types + md[anchor:]).encode("utf-8")
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, data in members.items():
            zf.writestr(n, data)


@pytest.fixture(scope="module")
def hierarchy_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The fixture systems with their FMUs built into ``resources/``."""
    from rapm_cosim.build.pythonfmu_build import build_fmu

    out = tmp_path_factory.mktemp("ssp_hierarchy")
    shutil.copytree(SYSTEMS, out / "sys")
    res = out / "sys" / "resources"
    res.mkdir()
    gain_deps = {"y": ["u1", "u2"]}
    built = {
        "Source": build_fmu(FIXTURES / "fx_source.py", out / "src", dependencies={"y": [], "count": []},
                            units={"y": "m"}),
        "Gain": build_fmu(FIXTURES / "fx_gain.py", out / "gain", dependencies=gain_deps),
        "GainMm": build_fmu(FIXTURES / "fx_gain.py", out / "gain_mm", dependencies=gain_deps, units={"u1": "mm"}),
        "GainH": build_fmu(FIXTURES / "fx_gain.py", out / "gain_h", dependencies=gain_deps,
                           units={"k1": "H", "k2": "H"}),
    }
    types_deps = {"y": [], "n": [], "odd": [], "text": [], "mode_out": []}
    built["Types"] = build_fmu(FIXTURES / "fx_types.py", out / "types", dependencies=types_deps)
    shutil.copy(built["Types"], out / "types_enum.fmu")
    built["TypesEnum"] = out / "types_enum.fmu"
    _make_enumeration(built["TypesEnum"], ("mode", "mode_out"))
    shutil.copy(built["Types"], out / "types_enum_in.fmu")
    built["TypesEnumIn"] = out / "types_enum_in.fmu"
    _make_enumeration(built["TypesEnumIn"], ("mode", "m_in", "mode_out"))
    for name, fmu in built.items():
        shutil.copy(fmu, res / f"{name}.fmu")
    return out / "sys"


def _same_run(read: SystemDescription | Path, by_hand: SystemDescription, options: RunOptions = OPTIONS) -> None:
    """The system as read and as flattened by hand: the same parameters set, the same
    columns, the same values bit for bit."""
    a, b = check_system(read, options), check_system(by_hand, options)
    assert [(c.name, sorted(c.parameters), c.inputs) for c in a.components] == \
           [(c.name, sorted(c.parameters), c.inputs) for c in b.components]
    ra, rb = run(read, options), run(by_hand, options)
    assert list(ra.columns) == list(rb.columns)
    for col in rb.columns:
        a_col, b_col = ra.columns[col], rb.columns[col]
        assert np.array_equal(a_col, b_col, equal_nan=a_col.dtype.kind == "f"), col


def _binding(**values: object) -> tuple[ParameterBinding, ...]:
    return (ParameterBinding.from_values(values),)


# ------------------------------------------------------------------------ two levels
def _two_level_by_hand(folder: Path) -> SystemDescription:
    res = folder / "resources"
    return SystemDescription(
        "Top",
        (Component("src", str(res / "Source.fmu"), parameter_bindings=_binding(slope=2.0)),
         Component("Sub.g", str(res / "GainMm.fmu")),
         Component("Sub.h", str(res / "Gain.fmu")),
         Component("sink", str(res / "Gain.fmu"))),
        (Connection("src", "y", "Sub.g", "u1"),
         Connection("Sub.g", "y", "Sub.h", "u1", transformation=LinearTransformation(2.0, 1.0)),
         Connection("Sub.h", "y", "sink", "u1")),
        # Sub's gain connector -> g.k1; h.k1 from the top level (it overrides Sub's 0.5)
        _binding(**{"Sub.g.k1": 3.0, "Sub.h.k1": 0.25, "Sub.h.k2": 7.0}),
    )


def test_a_two_level_system_is_flattened_with_names_by_path() -> None:
    system = read_ssd(SYSTEMS / "two_level.ssd")
    assert system.component_names == ("src", "Sub.g", "Sub.h", "sink")
    assert set(system.connections) == {
        Connection("src", "y", "Sub.g", "u1"),
        Connection("Sub.g", "y", "Sub.h", "u1", transformation=LinearTransformation(2.0, 1.0)),
        Connection("Sub.h", "y", "sink", "u1"),
    }
    values = {k: p.value for k, p in system.parameter_values().items()}
    assert values == {("src", "slope"): 2.0, ("Sub.g", "k1"): 3.0, ("Sub.h", "k1"): 0.25, ("Sub.h", "k2"): 7.0}
    # the same system with Sub in its own .ssd
    ref = read_ssd(SYSTEMS / "two_level_ref.ssd")
    assert ref.component_names == system.component_names
    assert set(ref.connections) == set(system.connections)
    assert {k: p.value for k, p in ref.parameter_values().items()} == values


def test_a_flat_system_reads_as_before() -> None:
    # the top-level system's own components keep their names and its bindings their form
    system = read_ssd(SYSTEMS / "units.ssd")
    assert system.component_names == ("src", "coil", "coil2")
    assert system.connections == (Connection("src", "y", "coil", "u1"), Connection("src", "y", "coil2", "u1"))
    assert system.component("coil").parameter_bindings[0].parameters == (
        Parameter("k1", "Real", 1.0, unit="mH"),)


def test_two_level_runs_as_flattened_by_hand(hierarchy_dir: Path) -> None:
    by_hand = _two_level_by_hand(hierarchy_dir)
    _same_run(hierarchy_dir / "two_level.ssd", by_hand)
    _same_run(hierarchy_dir / "two_level_ref.ssd", by_hand)
    # every component connector declared, OpenModelica's annotation (for engines that need both)
    _same_run(hierarchy_dir / "two_level_declared.ssd", by_hand)
    r = run(hierarchy_dir / "two_level.ssd", OPTIONS)
    # src.y = 2 t [m] -> g.u1 in mm; g.y = 3 * 2000 t held a step; h.u1 = 2 g.y + 1
    assert list(r.columns["src.y"]) == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert list(r.columns["Sub.g.y"])[:4] == [0.0, 1500.0, 3000.0, 4500.0]
    assert list(r.columns["Sub.h.y"])[1] == 0.25 * (2 * 1500.0 + 1)


def test_nested_packages_and_archives_run_as_flattened_by_hand(hierarchy_dir: Path, tmp_path: Path) -> None:
    by_hand = _two_level_by_hand(hierarchy_dir)
    # Sub as an .ssp beside the .ssd (application/x-ssp-package)
    with zipfile.ZipFile(tmp_path / "sub.ssp", "w") as zf:
        zf.write(hierarchy_dir / "sub.ssd", "SystemStructure.ssd")
        for fmu in (hierarchy_dir / "resources").glob("*.fmu"):
            zf.write(fmu, f"resources/{fmu.name}")
    shutil.copytree(hierarchy_dir / "resources", tmp_path / "resources")
    text = (hierarchy_dir / "two_level_ref.ssd").read_text()
    (tmp_path / "pkg.ssd").write_text(text.replace('source="sub.ssd" type="application/x-ssp-definition"',
                                                   'source="sub.ssp" type="application/x-ssp-package"'))
    _same_run(tmp_path / "pkg.ssd", by_hand)
    # the whole as one .ssp: the nested .ssd a member beside the top-level one
    with zipfile.ZipFile(tmp_path / "all.ssp", "w") as zf:
        zf.write(hierarchy_dir / "two_level_ref.ssd", "SystemStructure.ssd")
        zf.write(hierarchy_dir / "sub.ssd", "sub.ssd")
        for fmu in (hierarchy_dir / "resources").glob("*.fmu"):
            zf.write(fmu, f"resources/{fmu.name}")
    system = read_system(tmp_path / "all.ssp")
    assert system.component_names == ("src", "Sub.g", "Sub.h", "sink")
    _same_run(system, by_hand)
    plan = check_system(system, OPTIONS)
    assert plan.fmu_sources()["Sub.g"] == f"{(tmp_path / 'all.ssp').resolve()}!/resources/GainMm.fmu"
    # written back as one flat .ssp (write_ssp extracts each FMU where its description names it)
    from rapm_cosim.master.ssp import write_ssp

    for read in (read_ssd(hierarchy_dir / "two_level_ref.ssd"), read_ssd(tmp_path / "pkg.ssd")):
        _same_run(write_ssp(read, {}, tmp_path / "flat.ssp"), by_hand)


# ------------------------------------------------------------------ parameter mapping
def test_a_parameter_mapping_applies_each_transformation(hierarchy_dir: Path) -> None:
    system = read_ssd(SYSTEMS / "mapping.ssd")
    values = {k: (p.value, p.transformation) for k, p in system.parameter_values().items()}
    assert values == {
        ("gain", "fail_at"): (3.0, LinearTransformation(100.0, 0.0)),  # inline mapping
        ("gain", "k1"): (1.5, LinearTransformation(2.0, 1.0)),
        ("types", "flag"): (False, None),   # Boolean map true -> false
        ("types", "mode"): (2, None),       # Integer map 5 -> 2
        ("modes", "mode"): ("Fast", None),  # Enumeration map Slow -> Fast
        ("gain", "k2"): (0.125, None),      # not in the mapping: by its own name
    }


def test_mapping_runs_as_flattened_by_hand(hierarchy_dir: Path) -> None:
    res = hierarchy_dir / "resources"
    by_hand = SystemDescription(
        "mapping",
        (Component("src", str(res / "Source.fmu")),
         Component("gain", str(res / "Gain.fmu"), parameter_bindings=_binding(fail_at=300.0)),
         Component("types", str(res / "Types.fmu")),
         Component("modes", str(res / "TypesEnum.fmu"))),
        (Connection("src", "y", "gain", "u1"),),
        (ParameterBinding((Parameter("gain.k1", "Real", 4.0), Parameter("types.flag", "Boolean", False),
                           Parameter("types.mode", "Integer", 2), Parameter("modes.mode", "Enumeration", "Fast"),
                           Parameter("gain.k2", "Real", 0.125))),),
    )
    _same_run(hierarchy_dir / "mapping.ssd", by_hand)
    r = run(hierarchy_dir / "mapping.ssd", OPTIONS)
    assert r.columns["types.mode_out"][-1] == 2 and r.columns["modes.mode_out"][-1] == 2
    assert r.columns["gain.y"][1] == 4.0 * 0.25


# ---------------------------------------------------------------- units in parameter sets
def test_ssv_values_are_converted_to_the_fmus_unit(hierarchy_dir: Path) -> None:
    res = hierarchy_dir / "resources"
    by_hand = SystemDescription(
        "units",
        (Component("src", str(res / "Source.fmu")),
         Component("coil", str(res / "GainH.fmu"), parameter_bindings=_binding(k1=0.001)),
         Component("coil2", str(res / "GainH.fmu"), parameter_bindings=_binding(k1=250e-6, k2=2000.0))),
        (Connection("src", "y", "coil", "u1"), Connection("src", "y", "coil2", "u1")),
    )
    _same_run(hierarchy_dir / "units.ssd", by_hand)
    r = run(hierarchy_dir / "units.ssd", OPTIONS)
    assert r.columns["coil.y"][3] == 0.001 * 0.75  # 1 mH is 0.001 H, not 1 H


def test_an_ssv_unit_that_does_not_convert_is_refused_naming_both(hierarchy_dir: Path, tmp_path: Path) -> None:
    shutil.copytree(hierarchy_dir / "resources", tmp_path / "resources")
    text = (hierarchy_dir / "units.ssd").read_text().replace('value="1" unit="mH"', 'value="1" unit="mm"')
    (tmp_path / "bad.ssd").write_text(text)
    with pytest.raises(SystemValidationError, match=r"parameter binding coil\.k1: the value 1\.0 is in 'mm' but "
                                                    r"coil\.k1 of the FMU GainH\.fmu in 'H', and they do not convert"):
        check_system(tmp_path / "bad.ssd", OPTIONS)


# ------------------------------------------------------------- refusals, in one report
def test_a_signal_dictionary_joins_the_references_of_its_entries() -> None:
    # src.y -> busout.y (an entry of "signals", defined at the top) ; Sub's busin.y -> g.u1
    system = read_ssd(SYSTEMS / "signal_dictionary.ssd")
    assert system.component_names == ("src", "Sub.g")
    assert system.connections == (Connection("src", "y", "Sub.g", "u1"),)


def test_signal_dictionary_runs_as_connected_by_hand(hierarchy_dir: Path) -> None:
    res = hierarchy_dir / "resources"
    by_hand = SystemDescription("bus", (Component("src", str(res / "Source.fmu")),
                                        Component("Sub.g", str(res / "GainMm.fmu"))),
                                (Connection("src", "y", "Sub.g", "u1"),))
    _same_run(hierarchy_dir / "signal_dictionary.ssd", by_hand)


@pytest.mark.parametrize(("old", "new", "says"), [
    ('dictionary="signals">\n            <ssd:Connectors>', 'dictionary="other">\n            <ssd:Connectors>',
     "the signal dictionary 'other' of the reference 'busin' is defined neither in its system nor in an enclosing one"),
    ('startElement="busin" startConnector="y"', 'startElement="busin" startConnector="z"',
     "the signal dictionary 'signals' has no entry 'z' (its entries: y)"),
    ('<ssd:SignalDictionary name="signals" source="signals.ssb"/>',
     '<ssd:SignalDictionary name="signals" source="signals.ssb" type="text/other"/>',
     "type 'text/other' is not supported"),
])
def test_signal_dictionary_problems_name_the_element(tmp_path: Path, old: str, new: str, says: str) -> None:
    shutil.copy(SYSTEMS / "signals.ssb", tmp_path)
    text = (SYSTEMS / "signal_dictionary.ssd").read_text()
    assert old in text
    (tmp_path / "d.ssd").write_text(text.replace(old, new))
    with pytest.raises(SspError) as info:
        read_ssd(tmp_path / "d.ssd")
    assert says in str(info.value)


def test_every_reading_problem_comes_in_one_report(tmp_path: Path) -> None:
    text = (SYSTEMS / "two_level.ssd").read_text()
    text = text.replace('endElement="h" endConnector="u1">', 'endElement="nothere" endConnector="u1">')
    text = text.replace('<ssd:Connector name="u1" kind="input">', '<ssd:Connector name="u1" kind="sideways">')
    text = text.replace('<ssv:Real value="7"/>', '<ssv:Real value="seven"/>')
    text = text.replace('startElement="src" startConnector="y" endElement="Sub" endConnector="u"',
                        'startElement="src" startConnector="y" endElement="Sub" endConnector="v"')
    (tmp_path / "bad.ssd").write_text(text)
    with pytest.raises(SspProblems) as info:
        read_ssd(tmp_path / "bad.ssd")
    reasons = [p.reason for p in info.value.problems]
    assert any("kind 'sideways'" in r for r in reasons)
    assert any("value 'seven' is not a valid Real" in r for r in reasons)
    assert any("no element 'nothere'" in r for r in reasons)
    assert any("the system 'Sub' has no connector 'v'" in r for r in reasons)
    assert isinstance(info.value, SspError) and len(info.value.problems) == 4


def test_a_description_that_includes_itself_is_refused(tmp_path: Path) -> None:
    text = (SYSTEMS / "two_level_ref.ssd").read_text().replace('source="sub.ssd"', 'source="loop.ssd"')
    (tmp_path / "loop.ssd").write_text(text)
    with pytest.raises(SspError, match="the descriptions form a loop"):
        read_ssd(tmp_path / "loop.ssd")


def test_a_transformation_through_connectors_of_different_units_is_refused(tmp_path: Path) -> None:
    # src.y (m) -> Sub.u (km), scaled by 2 -> g.u1 (mm): the km -> mm conversion would come after the
    # scaling, which the master's one conversion-then-transformation of a connection cannot express
    text = (SYSTEMS / "two_level.ssd").read_text().replace(
        '<ssd:Connection startElement="src" startConnector="y" endElement="Sub" endConnector="u"/>',
        '<ssd:Connection startElement="src" startConnector="y" endElement="Sub" endConnector="u">'
        '<ssc:LinearTransformation factor="2"/></ssd:Connection>').replace(
        '<ssd:Connector name="u" kind="input"><ssc:Real unit="m"/>', '<ssd:Connector name="u" kind="input"><ssc:Real unit="km"/>')
    (tmp_path / "t.ssd").write_text(text)
    with pytest.raises(SspError, match=r"the unit changes from 'km' to 'mm' after a LinearTransformation"):
        read_ssd(tmp_path / "t.ssd")


def test_transformations_along_a_chain_compose_in_order(tmp_path: Path) -> None:
    # src.y -> Sub.u scaled by 2, then Sub.u -> g.u1 by 3 x + 1: 3 (2 x) + 1 (connectors without units)
    text = (SYSTEMS / "two_level.ssd").read_text().replace(
        '<ssd:Connection startElement="src" startConnector="y" endElement="Sub" endConnector="u"/>',
        '<ssd:Connection startElement="src" startConnector="y" endElement="Sub" endConnector="u">'
        '<ssc:LinearTransformation factor="2"/></ssd:Connection>').replace(
        '<ssd:Connection startConnector="u" endElement="g" endConnector="u1"/>',
        '<ssd:Connection startConnector="u" endElement="g" endConnector="u1">'
        '<ssc:LinearTransformation factor="3" offset="1"/></ssd:Connection>').replace(
        ' unit="m"', "").replace(' unit="mm"', "")
    (tmp_path / "t.ssd").write_text(text)
    system = read_ssd(tmp_path / "t.ssd")
    assert Connection("src", "y", "Sub.g", "u1", transformation=LinearTransformation(6.0, 1.0)) in system.connections


def test_a_parameter_sets_units_are_its_own(hierarchy_dir: Path, tmp_path: Path) -> None:
    # ssd:Units defines "microhenry" otherwise (OMSimulator's ParkerSimPack defines "bar" twice):
    # the set's values are in the set's unit, the system's definition is the connections'
    shutil.copytree(hierarchy_dir / "resources", tmp_path / "resources")
    text = (hierarchy_dir / "units.ssd").read_text().replace(
        "</ssd:Units>", '<ssc:Unit name="microhenry"><ssc:BaseUnit kg="1" m="2" s="-2" A="-2" factor="1e-3"/>'
        "</ssc:Unit></ssd:Units>")
    (tmp_path / "scoped.ssd").write_text(text)
    plan = check_system(tmp_path / "scoped.ssd", OPTIONS)
    coil2 = next(c for c in plan.components if c.name == "coil2")
    assert sorted(value for _, _, value in coil2.parameters) == [250e-6, 2000.0]


def test_a_file_using_the_ssp_prefixes_undeclared_is_read_with_a_warning() -> None:
    from rapm_cosim.master import CosimWarning
    from rapm_cosim.master.ssp import read_parameter_values

    with pytest.warns(CosimWarning, match=r"undeclared_prefix\.ssv: uses the SSP namespace prefixes without "
                                          "declaring them"):
        assert read_parameter_values(SYSTEMS / "undeclared_prefix.ssv") == {"k1": 400.0}
    # another XML error is still one
    with pytest.raises(SspError, match="is not well-formed"):
        read_parameter_values(SYSTEMS / "README.md")


def test_a_binding_of_a_system_connector_follows_its_connections_transformed(tmp_path: Path) -> None:
    text = (SYSTEMS / "two_level.ssd").read_text().replace(
        '<ssd:Connection startConnector="gain" endElement="g" endConnector="k1"/>',
        '<ssd:Connection startConnector="gain" endElement="g" endConnector="k1">'
        '<ssc:LinearTransformation factor="2" offset="0.5"/></ssd:Connection>').replace(
        '<ssd:Connector name="gain" kind="parameter"><ssc:Real/>', '<ssd:Connector name="gain" kind="parameter"><ssc:Real unit="mm"/>')
    (tmp_path / "t.ssd").write_text(text)
    p = read_ssd(tmp_path / "t.ssd").parameter_values()[("Sub.g", "k1")]
    # the value 3 in the connector's unit, then the connection's transformation (the master converts first)
    assert (p.value, p.unit, p.transformation) == (3.0, "mm", LinearTransformation(2.0, 0.5))


@pytest.mark.parametrize(("old", "new", "says"), [
    ('<ssc:MapEntry source="5" target="2"/>', '<ssc:MapEntry source="4" target="2"/>',
     "the value 5 of 'level' is not a source of the map (sources: 4, 6)"),
    ('<ssm:MappingEntry source="k" target="gain.k1">', '<ssm:MappingEntry source="kk" target="gain.k1">',
     "the parameter set has no parameter 'kk'"),
    ('<ssm:MappingEntry source="on" target="types.flag">\n    <ssc:BooleanMappingTransformation>',
     '<ssm:MappingEntry source="on" target="types.flag">\n    <ssc:LinearTransformation factor="2"/>'
     '<ssc:BooleanMappingTransformation>', "a LinearTransformation needs a Real parameter, 'on' is Boolean"),
    ('<ssc:IntegerMappingTransformation>\n      <ssc:MapEntry source="5" target="2"/>',
     '<ssc:IntegerMappingTransformation>\n      <ssc:MapEntry source="5" target="two"/>', "target='two' is not a valid Integer"),
])
def test_mapping_problems_name_the_entry(tmp_path: Path, old: str, new: str, says: str) -> None:
    for name in ("mapping.ssd", "mapping.ssv"):
        shutil.copy(SYSTEMS / name, tmp_path)
    text = (SYSTEMS / "mapping.ssm").read_text()
    assert old in text
    (tmp_path / "mapping.ssm").write_text(text.replace(old, new))
    with pytest.raises(SspError) as info:
        read_ssd(tmp_path / "mapping.ssd")
    assert says in str(info.value) and "mapping.ssm" in str(info.value)


def test_an_ssp_inside_an_ssp_is_refused(tmp_path: Path) -> None:
    text = (SYSTEMS / "two_level_ref.ssd").read_text().replace(
        'source="sub.ssd" type="application/x-ssp-definition"', 'source="sub.ssp" type="application/x-ssp-package"')
    with zipfile.ZipFile(tmp_path / "outer.ssp", "w") as zf:
        zf.writestr("SystemStructure.ssd", text)
        zf.writestr("sub.ssp", b"")
    with pytest.raises(SspError, match="an .ssp inside an .ssp archive is not supported"):
        read_system(tmp_path / "outer.ssp")


def test_systems_nested_too_deep_are_refused(tmp_path: Path) -> None:
    ns = 'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
    inner = '<ssd:Component name="c" source="c.fmu"/>'
    for level in range(100):
        inner = f'<ssd:System name="s{level}"><ssd:Elements>{inner}</ssd:Elements></ssd:System>'
    (tmp_path / "deep.ssd").write_text(f'<ssd:SystemStructureDescription {ns} name="d" version="1.0">'
                                       f'{inner}</ssd:SystemStructureDescription>')
    with pytest.raises(SspError, match="systems nested deeper than 32 levels"):
        read_ssd(tmp_path / "deep.ssd")


def test_a_system_connector_with_two_sources_is_one_problem(tmp_path: Path) -> None:
    # Sub.u fed by src.y and by sink.y; it feeds g.u1 (and, added here, h.u2): one problem
    text = (SYSTEMS / "two_level.ssd").read_text().replace(
        '<ssd:Connection startElement="Sub" startConnector="out"',
        '<ssd:Connection startElement="sink" startConnector="y" endElement="Sub" endConnector="u"/>'
        '<ssd:Connection startElement="Sub" startConnector="out"').replace(
        '<ssd:Connection startConnector="u" endElement="g" endConnector="u1"/>',
        '<ssd:Connection startConnector="u" endElement="g" endConnector="u1"/>'
        '<ssd:Connection startConnector="u" endElement="h" endConnector="u2"/>')
    (tmp_path / "t.ssd").write_text(text)
    with pytest.raises(SspError) as info:
        read_ssd(tmp_path / "t.ssd")
    assert not isinstance(info.value, SspProblems)
    assert "system connector Sub.u: has 2 sources (src.y -> Sub.u, sink.y -> Sub.u)" in str(info.value)


@pytest.mark.parametrize("flatten", [True, False])
def test_written_parameter_sets_keep_their_units_and_mapped_values(tmp_path: Path, flatten: bool) -> None:
    import fmpy
    from lxml import etree

    from rapm_cosim.master.ssp import write_ssd

    schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema" /
                                             "SystemStructureDescription.xsd")))
    for name in ("units", "mapping"):
        system = read_ssd(SYSTEMS / f"{name}.ssd")
        written = write_ssd(system, tmp_path / f"{name}.ssd", flatten_parameters=flatten)
        assert schema.validate(etree.parse(str(written))), schema.error_log
        back = read_ssd(written)

        def bound(s: SystemDescription) -> dict[tuple[str, str], tuple[object, str | None, float | None]]:
            out = {}
            for key, p in s.parameter_values().items():
                w = p.written()
                defined = None if w.unit_definition is None else w.unit_definition.factor
                out[key] = (w.value, w.unit, defined)
            return out

        assert bound(back) == bound(system)
    assert bound(back)[("gain", "k1")] == (4.0, None, None)  # 2 * 1.5 + 1: the mapping applied


def test_a_value_converted_before_its_transformation_is_not_written_as_one_value(tmp_path: Path) -> None:
    from rapm_cosim.master.ssp import write_ssd

    p = Parameter("k1", "Real", 1.0, unit="mH", transformation=LinearTransformation(2.0, 0.0))
    system = SystemDescription("s", (Component("c", "c.fmu", parameter_bindings=(ParameterBinding((p,)),)),))
    with pytest.raises(SspError, match=r"<ssv:Parameter name=\"k1\">: the value 1.0 in 'mH' is converted"):
        write_ssd(system, tmp_path / "s.ssd")


def test_a_nested_descriptions_sources_are_written_as_the_files_they_name(tmp_path: Path) -> None:
    from rapm_cosim.master.ssp import write_ssd

    # Sub's .ssd in a folder of its own: its sources are relative to it, not to the top-level .ssd
    (tmp_path / "sub" / "resources").mkdir(parents=True)
    for name in ("GainMm.fmu", "Gain.fmu"):
        (tmp_path / "sub" / "resources" / name).write_bytes(b"sub's")
    shutil.copy(SYSTEMS / "sub.ssd", tmp_path / "sub" / "sub.ssd")
    (tmp_path / "top.ssd").write_text((SYSTEMS / "two_level_ref.ssd").read_text().replace(
        'source="sub.ssd"', 'source="sub/sub.ssd"'))
    system = read_ssd(tmp_path / "top.ssd")
    back = read_ssd(write_ssd(system, tmp_path / "flat.ssd"))
    assert back.component("Sub.g").source == "sub/resources/GainMm.fmu"
    assert back.component("src").source == "resources/Source.fmu"


# ------------------------------------------------------------------------ one report
def _broken_two_level(folder: Path) -> Path:
    """two_level.ssd with two reading problems, a component that cannot be read (and what
    names it), and two planning problems."""
    text = (folder / "two_level.ssd").read_text()
    # reading: a connector kind, a value, a component without a source (connected, bound)
    text = text.replace('<ssd:Connector name="u1" kind="input">', '<ssd:Connector name="u1" kind="sideways">')
    text = text.replace('<ssv:Real value="7"/>', '<ssv:Real value="seven"/>')
    text = text.replace('<ssd:Component name="sink" source="resources/Gain.fmu"/>',
                        '<ssd:Component name="sink" source="resources/Gain.fmu"/><ssd:Component name="lost"/>')
    text = text.replace('<ssd:Connection startElement="Sub" startConnector="out"',
                        '<ssd:Connection startElement="src" startConnector="y" endElement="lost" endConnector="u"/>'
                        '<ssd:Connection startElement="Sub" startConnector="out"')
    # planning: a variable the FMU does not have (bound), an output that is not there (connected)
    text = text.replace('<ssv:Parameter name="slope">', '<ssv:Parameter name="slpoe">')
    text = text.replace('startElement="Sub" startConnector="out" endElement="sink" endConnector="u1"',
                        'startElement="Sub" startConnector="out" endElement="sink" endConnector="u9"')
    (folder / "broken.ssd").write_text(text)
    return folder / "broken.ssd"


READING = ["kind 'sideways' is not one of", "value 'seven' is not a valid Real", "attribute 'source' is missing"]
PLANNING = ["has no variable 'slpoe'", "has no variable 'u9'"]


def test_reading_and_planning_problems_come_in_one_refusal(hierarchy_dir: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from rapm_cosim.app.cli import main

    broken = _broken_two_level(hierarchy_dir)
    try:
        with pytest.raises(SystemValidationError) as info:
            check_system(broken, OPTIONS)
        assert len(info.value.problems) == len(READING) + len(PLANNING), info.value.problems
        for says in READING + PLANNING:
            assert sum(says in p for p in info.value.problems) == 1, (says, info.value.problems)
        capsys.readouterr()
        code = main(["run", str(broken), "--stop-time", "1", "--step", "0.25", "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 2
        for says in READING + PLANNING:
            assert err.count(says) == 1, (says, err)
        assert "lost" not in err.replace("<ssd:Component name=\"lost\">", "")  # named once: its own problem
        assert not (tmp_path / "out").exists()
    finally:
        broken.unlink()


def test_reading_problems_alone_are_raised_as_the_reader_raises_them(hierarchy_dir: Path) -> None:
    text = (hierarchy_dir / "two_level.ssd").read_text().replace('<ssv:Real value="7"/>', '<ssv:Real value="seven"/>')
    broken = hierarchy_dir / "only_reading.ssd"
    broken.write_text(text)
    try:
        with pytest.raises(SspError) as info:
            check_system(broken, OPTIONS)
        assert "value 'seven' is not a valid Real" in str(info.value)
        assert not isinstance(info.value, SystemValidationError)
    finally:
        broken.unlink()


def test_a_collected_reading_keeps_what_could_be_read(tmp_path: Path) -> None:
    text = (SYSTEMS / "two_level.ssd").read_text().replace(
        '<ssd:Component name="sink" source="resources/Gain.fmu"/>', '<ssd:Component name="sink"/>')
    (tmp_path / "t.ssd").write_text(text)
    with pytest.raises(SspError):
        read_ssd(tmp_path / "t.ssd")
    system = read_system(tmp_path / "t.ssd", collect=True)
    assert system.component_names == ("src", "Sub.g", "Sub.h")
    assert [p.reason for p in system.reading_problems] == ["attribute 'source' is missing"]
    assert system.unread("sink") and system.unread("sink.u1") and not system.unread("src")


# ------------------------------------------------------------------------ mapping transformations on connections
MAP_N = {0: 2, 1: 1, 2: 2, 3: 1, 4: 2}  # a.n -> e.m_in (Mode), as connection_mapping.ssd
MAP_MODE = {1: 10, 2: 20}  # e.mode_out (Mode) -> f.m_in (Integer)
MAP_NAMES = {1: 2, 2: 1}  # e.mode_out -> g.m_in by item names, Slow <-> Fast
MAPPED_OPTIONS = RunOptions(step_size=0.25, stop_time=1.0, record=("g.flag",))


def _mapping_by_hand(folder: Path) -> SystemDescription:
    """connection_mapping.ssd without its maps: Integer ports throughout (``mode`` 0, so that
    ``mode_out`` is ``m_in``); the test applies the maps to its columns."""
    res = folder / "resources"
    return SystemDescription(
        name="connection_mapping",
        components=tuple(Component(n, str(res / "Types.fmu")) for n in "aefg"),
        connections=(Connection("a", "n", "e", "m_in"), Connection("e", "mode_out", "f", "m_in"),
                     Connection("e", "mode_out", "g", "m_in"), Connection("a", "odd", "g", "flag")),
        parameter_bindings=_binding(**{"e.mode": 0, "f.mode": 0, "g.mode": 0}))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_mapping_transformations_on_connections_map_every_value(hierarchy_dir: Path, algorithm: str) -> None:
    options = dataclasses.replace(MAPPED_OPTIONS, algorithm=algorithm)
    mapped = run(hierarchy_dir / "connection_mapping.ssd", options)
    plain = run(_mapping_by_hand(hierarchy_dir), options)
    assert list(mapped.columns) == list(plain.columns)
    by_hand = {
        "e.mode_out": [MAP_N[v] for v in plain.columns["e.mode_out"]],
        "f.mode_out": [MAP_MODE[MAP_N[v]] for v in plain.columns["f.mode_out"]],
        "g.mode_out": [MAP_NAMES[MAP_N[v]] for v in plain.columns["g.mode_out"]],
        "g.flag": [not v for v in plain.columns["g.flag"]],
    }
    assert set(plain.columns["e.mode_out"]) == {0, 1, 2, 3}  # every source but 4 is used
    for col, values in by_hand.items():
        assert [type(v)(x) for v, x in zip(values, mapped.columns[col], strict=True)] == values, col
    for col in ("a.n", "a.odd", "a.y"):  # the rest as without the maps
        assert np.array_equal(mapped.columns[col], plain.columns[col]), col


@pytest.mark.parametrize(("source", "time", "phase", "rows"), [("3", 0.75, "step", 3), ("0", 0.0, "initialise", 0)])
def test_a_value_a_connections_map_does_not_list_fails_the_run_naming_both(
        hierarchy_dir: Path, tmp_path: Path, source: str, time: float, phase: str, rows: int) -> None:
    from rapm_cosim.master import CosimError

    entry = f'<ssc:MapEntry source="{source}" target="{MAP_N[int(source)]}"/>'
    text = (hierarchy_dir / "connection_mapping.ssd").read_text()
    assert entry in text
    text = text.replace(entry, "")
    (tmp_path / "resources").symlink_to(hierarchy_dir / "resources")
    (tmp_path / "t.ssd").write_text(text)
    with pytest.raises(CosimError) as info:
        run(tmp_path / "t.ssd", MAPPED_OPTIONS)
    sources = ", ".join(str(k) for k in MAP_N if str(k) != source)
    assert str(info.value) == (
        f"component 'e' failed at t = {time!r} s: the mapping transformation of a connection returned refused: "
        f"connection a.n -> e.m_in: the value {source} is not a source of its ssc:IntegerMappingTransformation "
        f"(sources: {sources})")
    assert info.value.phase == phase
    assert len(info.value.result.time) == rows  # the rows before it


NESTED_MAPPING = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" name="nested" version="1.0">
  <ssd:System name="Top">
    <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
      <ssv:ParameterSet version="1.0" name="top"><ssv:Parameters>
        <ssv:Parameter name="Sub.p"><ssv:Integer value="5"/></ssv:Parameter>
      </ssv:Parameters></ssv:ParameterSet>
    </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="a" source="resources/Types.fmu"/>
      <ssd:System name="Sub">
        <ssd:Connectors>
          <ssd:Connector name="m" kind="input"><ssc:Integer/></ssd:Connector>
          <ssd:Connector name="p" kind="parameter"><ssc:Integer/></ssd:Connector>
        </ssd:Connectors>
        <ssd:Elements><ssd:Component name="e" source="resources/TypesEnumIn.fmu"/></ssd:Elements>
        <ssd:Connections>
          <ssd:Connection startConnector="m" endElement="e" endConnector="m_in"/>
          <ssd:Connection startConnector="p" endElement="e" endConnector="mode">
            <ssc:IntegerMappingTransformation><ssc:MapEntry source="5" target="2"/></ssc:IntegerMappingTransformation>
          </ssd:Connection>
        </ssd:Connections>
      </ssd:System>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="a" startConnector="n" endElement="Sub" endConnector="m">
        <ssc:IntegerMappingTransformation>
          <ssc:MapEntry source="0" target="2"/><ssc:MapEntry source="1" target="1"/>
          <ssc:MapEntry source="2" target="2"/><ssc:MapEntry source="3" target="1"/>
          <ssc:MapEntry source="4" target="2"/>
        </ssc:IntegerMappingTransformation>
      </ssd:Connection>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def test_a_connections_map_is_carried_through_system_connectors(hierarchy_dir: Path, tmp_path: Path) -> None:
    (tmp_path / "resources").symlink_to(hierarchy_dir / "resources")
    (tmp_path / "nested.ssd").write_text(NESTED_MAPPING)
    options = RunOptions(step_size=0.25, stop_time=1.0, record=("Sub.e.mode",))
    nested = run(tmp_path / "nested.ssd", options)
    flat = run(hierarchy_dir / "connection_mapping.ssd", MAPPED_OPTIONS)
    for col in ("a.n", "e.mode_out"):
        assert np.array_equal(nested.columns[col.replace("e.", "Sub.e.")], flat.columns[col]), col
    assert set(nested.columns["Sub.e.mode"]) == {2}  # the bound 5, mapped
    # a second map along the chain, and a bound value the map does not list, are refused
    twice = NESTED_MAPPING.replace(
        '<ssd:Connection startConnector="m" endElement="e" endConnector="m_in"/>',
        '<ssd:Connection startConnector="m" endElement="e" endConnector="m_in"><ssc:IntegerMappingTransformation>'
        '<ssc:MapEntry source="1" target="1"/></ssc:IntegerMappingTransformation></ssd:Connection>')
    (tmp_path / "twice.ssd").write_text(twice)
    with pytest.raises(SspError, match="a mapping transformation with another transformation along the chain"):
        read_ssd(tmp_path / "twice.ssd")
    (tmp_path / "unlisted.ssd").write_text(NESTED_MAPPING.replace('<ssv:Integer value="5"/>', '<ssv:Integer value="6"/>'))
    with pytest.raises(SspError, match=r"ssc:IntegerMappingTransformation: the value 6 is not a source of the map"):
        read_ssd(tmp_path / "unlisted.ssd")


@pytest.mark.parametrize(("old", "new", "problem"), [
    ('source="Slow" target="Fast"', 'source="Slow" target="Medium"',
     "ssc:EnumerationMappingTransformation: 'Medium' is not an item of g.m_in's enumeration 'Mode' (items: Slow, Fast)"),
    ('source="1" target="10"', 'source="1" target="3"', None),  # f.m_in is Integer: 3 is fine
    ('source="3" target="1"', 'source="3" target="3"',
     "ssc:IntegerMappingTransformation: 3 is not a value of e.m_in's enumeration 'Mode' (values: Slow=1, Fast=2)"),
    ('<ssc:BooleanMappingTransformation>\n          <ssc:MapEntry source="false" target="true"/>\n'
     '          <ssc:MapEntry source="true" target="false"/>\n        </ssc:BooleanMappingTransformation>',
     '<ssc:IntegerMappingTransformation><ssc:MapEntry source="0" target="1"/></ssc:IntegerMappingTransformation>',
     "ssc:IntegerMappingTransformation maps"),
])
def test_a_connections_map_is_checked_against_both_ends(hierarchy_dir: Path, tmp_path: Path, old: str, new: str,
                                                        problem: str | None) -> None:
    text = (hierarchy_dir / "connection_mapping.ssd").read_text()
    assert old in text
    (tmp_path / "resources").symlink_to(hierarchy_dir / "resources")
    (tmp_path / "t.ssd").write_text(text.replace(old, new))
    if problem is None:
        check_system(tmp_path / "t.ssd", MAPPED_OPTIONS)
        return
    with pytest.raises(SystemValidationError) as info:
        check_system(tmp_path / "t.ssd", MAPPED_OPTIONS)
    assert problem in str(info.value)


def test_a_connection_without_its_map_is_a_type_mismatch(hierarchy_dir: Path, tmp_path: Path) -> None:
    text = re.sub(r"<ssc:IntegerMappingTransformation>.*?</ssc:IntegerMappingTransformation>", "",
                  (hierarchy_dir / "connection_mapping.ssd").read_text(), count=1, flags=re.S)
    (tmp_path / "resources").symlink_to(hierarchy_dir / "resources")
    (tmp_path / "t.ssd").write_text(text)
    with pytest.raises(SystemValidationError, match="type mismatch, a.n is Integer but e.m_in is Enumeration"):
        check_system(tmp_path / "t.ssd", MAPPED_OPTIONS)


def test_a_connections_map_is_read_written_and_refused_where_it_cannot_be_one(tmp_path: Path) -> None:
    from rapm_cosim.master import write_ssd
    from rapm_cosim.master.ssp import ValueMapping

    system = read_ssd(SYSTEMS / "connection_mapping.ssd")
    maps = {str(c): c.mapping for c in system.connections}
    assert maps["a.n -> e.m_in"] == ValueMapping("Integer", ((0, 2), (1, 1), (2, 2), (3, 1), (4, 2)))
    assert maps["e.mode_out -> g.m_in"] == ValueMapping("Enumeration", (("Slow", "Fast"), ("Fast", "Slow")))
    assert maps["a.odd -> g.flag"] == ValueMapping("Boolean", ((False, True), (True, False)))
    write_ssd(system, tmp_path / "w.ssd")
    assert [c.mapping for c in read_ssd(tmp_path / "w.ssd").connections] == [c.mapping for c in system.connections]
    text = (SYSTEMS / "connection_mapping.ssd").read_text()
    for old, new, problem in [
        ('<ssc:MapEntry source="4" target="2"/>', '<ssc:MapEntry source="3" target="2"/>', "the source 3 is listed twice"),
        ('<ssc:MapEntry source="4" target="2"/>', '<ssc:MapEntry source="four" target="2"/>',
         "source='four' is not a valid Integer"),
        ("</ssc:BooleanMappingTransformation>", '</ssc:BooleanMappingTransformation><ssc:LinearTransformation/>',
         "has more than one transformation"),
    ]:
        (tmp_path / "t.ssd").write_text(text.replace(old, new))
        with pytest.raises(SspError, match=problem):
            read_ssd(tmp_path / "t.ssd")


def test_a_nested_descriptions_fmus_are_where_its_own_folder_names_them(tmp_path: Path) -> None:
    from rapm_cosim.master.ssp import fmu_file

    (tmp_path / "inner").mkdir()
    shutil.copy(SYSTEMS / "sub.ssd", tmp_path / "inner" / "sub.ssd")
    text = (SYSTEMS / "two_level_ref.ssd").read_text().replace('source="sub.ssd"', 'source="inner/sub.ssd"')
    (tmp_path / "top.ssd").write_text(text)
    system = read_ssd(tmp_path / "top.ssd")
    assert fmu_file(system, system.component("Sub.g")) == (tmp_path / "inner/resources/GainMm.fmu").resolve()
    assert fmu_file(system, system.component("src")) == (tmp_path / "resources/Source.fmu").resolve()
    # what copies a system's files takes only those inside the top .ssd's folder
    assert fmu_file(system, system.component("Sub.g"), within=tmp_path) is not None
    with pytest.raises(SspError, match="outside the .ssd's folder"):
        fmu_file(system, system.component("Sub.g"), within=tmp_path / "inner" / "resources" / "x")


# ------------------------------------------------------------------------ an independent engine
@pytest.fixture(scope="module")
def omsimulator() -> tuple[Path, Path]:
    """OMSimulator's executable (``RAPM_OMSIMULATOR``: its install folder, else ``OMSimulator``
    on PATH) and the Reference FMUs' ``Dahlquist.fmu`` built for FMI 2.0 with its
    model-exchange interface (``RAPM_REFERENCE_FMUS2``: their folder)."""
    import os

    folder = os.environ.get("RAPM_OMSIMULATOR")
    exe = Path(folder) / "bin" / "OMSimulator" if folder else shutil.which("OMSimulator")
    if exe is None:
        pytest.skip("OMSimulator is not installed (RAPM_OMSIMULATOR=<its install folder>, or OMSimulator on PATH)")
    if not Path(exe).is_file():
        pytest.fail(f"RAPM_OMSIMULATOR={folder}: no {exe}")
    refs = os.environ.get("RAPM_REFERENCE_FMUS2")
    if not refs:
        pytest.skip("RAPM_REFERENCE_FMUS2 is not set (the Reference FMUs built for FMI 2.0: OMSimulator runs a "
                    "nested system only as model-exchange FMUs, and ours are co-simulation only)")
    if not (Path(refs) / "Dahlquist.fmu").is_file():
        pytest.fail(f"RAPM_REFERENCE_FMUS2={refs}: no Dahlquist.fmu")
    return Path(exe), Path(refs) / "Dahlquist.fmu"


def test_a_two_level_system_runs_in_omsimulator_as_in_the_master(omsimulator: tuple[Path, Path],
                                                                 hierarchy_dir: Path, tmp_path: Path) -> None:
    """``two_level_oms.ssd``: ``Sub`` (a strongly coupled system to OMSimulator, the Dahlquist
    FMU in it as model exchange, explicit Euler at 0.1 s: what its co-simulation interface
    does in the master) with a system output connector and a binding of its component's
    parameter, beside co-simulation components at the top level. OMSimulator's master
    exchanges at t_k the values of t_k, as the master's Jacobi does."""
    import csv
    import os
    import subprocess
    import sysconfig

    exe, dahlquist = omsimulator
    folder = tmp_path / "sys"
    (folder / "resources").mkdir(parents=True)
    shutil.copy(hierarchy_dir / "two_level_oms.ssd", folder / "SystemStructure.ssd")
    for name in ("Source", "Gain"):
        shutil.copy(hierarchy_dir / "resources" / f"{name}.fmu", folder / "resources")
    shutil.copy(dahlquist, folder / "resources")
    ssp = tmp_path / "two_level_oms.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(folder).as_posix())
    # our Python FMUs need libpython's symbols, which the OMSimulator executable does not load
    libpython = Path(str(sysconfig.get_config_var("LIBDIR"))) / str(sysconfig.get_config_var("LDLIBRARY"))
    env = {**os.environ, "LD_PRELOAD": str(libpython)}
    proc = subprocess.run([str(exe), "--stopTime=1", "--stepSize=0.1", "--resultFile=oms.csv", str(ssp)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with open(tmp_path / "oms.csv", newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"') for h in rows[0]]
    theirs: dict[float, list[float]] = {}
    for row in rows[1:]:  # each communication point is written more than once: its first row
        theirs.setdefault(float(row[0]), [float(x) for x in row])
    ours = run(folder / "SystemStructure.ssd", RunOptions(step_size=0.1, stop_time=1.0, algorithm="jacobi"))
    times = list(ours.time)
    assert [round(t, 9) for t in times] == [round(t, 9) for t in theirs]
    for column in ("src.y", "Sub.d.x", "sink.y"):
        at = header.index(f"two_level_oms.Top.{column}")
        expected = [theirs[t][at] for t in theirs]
        # (OMSimulator's row at t_0 holds the sampled sink.y as before its input was set, 0;
        # the master's, after initialization, k1 x0 = 1: compared from t_1 on)
        first = 1 if column == "sink.y" else 0
        np.testing.assert_allclose(ours.columns[column][first:], expected[first:], rtol=1e-9, atol=1e-12,
                                   err_msg=column)
    assert theirs[0.0][header.index("two_level_oms.Top.sink.y")] == 0.0 and ours.columns["sink.y"][0] == 1.0
    # the binding on Sub reached the FMU in both: x = (1 - 0.1 k)^n with k = 2
    assert ours.columns["Sub.d.x"][1] == pytest.approx(0.8)


def test_a_nested_ssd_in_its_own_folder_exports_runs_and_ships_with_its_fmus(hierarchy_dir: Path,
                                                                            tmp_path: Path) -> None:
    # sub.ssd in inner/ names inner/resources/GainMm.fmu as resources/GainMm.fmu: the top
    # folder's resources/ has no GainMm.fmu, so a consumer resolving against it fails
    from rapm_cosim.app.cli import main
    from rapm_cosim.study.execute import bundle_from_system

    (tmp_path / "inner" / "resources").mkdir(parents=True)
    (tmp_path / "resources").mkdir()
    for name in ("Source", "Gain"):
        shutil.copy(hierarchy_dir / "resources" / f"{name}.fmu", tmp_path / "resources")
    for name in ("GainMm", "Gain"):
        shutil.copy(hierarchy_dir / "resources" / f"{name}.fmu", tmp_path / "inner" / "resources")
    shutil.copy(SYSTEMS / "sub.ssd", tmp_path / "inner" / "sub.ssd")
    text = (SYSTEMS / "two_level_ref.ssd").read_text().replace('source="sub.ssd"', 'source="inner/sub.ssd"')
    (tmp_path / "top.ssd").write_text(text)
    assert main(["export", str(tmp_path / "top.ssd"), "--out", str(tmp_path / "flat.ssp")]) == 0
    by_hand = _two_level_by_hand(hierarchy_dir)
    _same_run(tmp_path / "top.ssd", by_hand)
    _same_run(tmp_path / "flat.ssp", by_hand)
    _base, bundle = bundle_from_system(tmp_path / "top.ssd")
    assert {"top.ssd", "inner/sub.ssd", "inner/resources/GainMm.fmu", "resources/Source.fmu"} <= set(bundle.files)


def test_a_nested_description_that_cannot_be_read_is_one_problem(tmp_path: Path) -> None:
    # what the top level says of Sub (its connectors in connections, Sub.h.k1 bound) adds none
    shutil.copy(SYSTEMS / "two_level_ref.ssd", tmp_path / "top.ssd")
    (tmp_path / "sub.ssd").write_text("<ssd:SystemStructureDescription")
    system = read_system(tmp_path / "top.ssd", collect=True)
    assert len(system.reading_problems) == 1, system.reading_problems
    assert "is not well-formed" in str(system.reading_problems[0])
    assert system.component_names == ("src", "sink")
    assert system.unread("Sub.h.k1") and system.unresolved_system_parameters() == []


def test_a_parameter_connected_from_a_system_parameter_takes_the_connected_value() -> None:
    # OMSimulator's import_export_parameters1 test expects addP.k1 = k_cref (30), not the
    # value 10 the same parameter set gives addP.k1: the connection wins, at any level
    values = read_ssd(SYSTEMS / "connected_parameter.ssd").parameter_values()
    assert values[("g", "k1")].value == 30.0
    assert values[("g", "k2")].value == -1.0
    assert values[("Sub.h", "k1")].value == 3.0


def test_mapping_entries_with_an_empty_source_map_nothing_with_one_warning(tmp_path: Path) -> None:
    for name in ("mapping.ssv", "unfilled_mapping.ssm"):
        shutil.copy(SYSTEMS / name, tmp_path / name)
    text = (SYSTEMS / "mapping.ssd").read_text().replace('source="mapping.ssm"', 'source="unfilled_mapping.ssm"')
    (tmp_path / "m.ssd").write_text(text)
    with pytest.warns(CosimWarning) as record:
        values = read_ssd(tmp_path / "m.ssd").parameter_values()
    says = [str(w.message) for w in record if "empty source" in str(w.message)]
    assert len(says) == 1 and "3 ssm:MappingEntry element(s) with an empty source" in says[0]
    assert (values[("gain", "k1")].value, values[("gain", "k1")].transformation) == (1.5, LinearTransformation(2.0, 1.0))
    assert (values[("gain", "k2")].value, values[("gain", "k2")].transformation) == (0.125, None)
    assert ("types", "flag") not in values  # 'on' is not mapped: it binds its own name


def test_many_parameters_naming_no_component_are_one_problem(hierarchy_dir: Path) -> None:
    extra = "".join(f'<ssv:Parameter name="product_{i}.x"><ssv:Real value="{i}"/></ssv:Parameter>' for i in range(40))
    text = (SYSTEMS / "two_level.ssd").read_text().replace(
        '<ssv:Parameter name="h.k1"><ssv:Real value="0.25"/></ssv:Parameter>',
        '<ssv:Parameter name="h.k1"><ssv:Real value="0.25"/></ssv:Parameter>' + extra, 1)
    (hierarchy_dir / "unknown_names.ssd").write_text(text.replace('prefix="Sub."', "", 1).replace(
        '"h.k1"><ssv:Real value="0.25"/>', '"Sub.h.k1"><ssv:Real value="0.25"/>', 1))
    with pytest.raises(SystemValidationError) as info:
        check_system(hierarchy_dir / "unknown_names.ssd", OPTIONS)
    assert len(info.value.problems) == 1
    assert "system parameter bindings name no component (40: 'product_0.x'" in info.value.problems[0]
