"""The one modelDescription generator (``rapm_cosim.build.model_description``): one description
of an FMU, serialised for FMI 2.0 and FMI 3.0 with the same variables, value references, units,
dependencies and default experiment; what pythonfmu writes read back as written; what cannot be
right refused naming it. Nothing is built here (the built FMUs are checked in test_fmi3*.py,
test_native*.py and test_build*.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from fmpy import read_model_description

from rapm_cosim.build.errors import FmuBuildError
from rapm_cosim.build.model_description import Experiment, declare, fmi2_xml, fmi3_xml, from_interface, read
from rapm_cosim.fmu.interface import CTC, INTERFACES, TRAJECTORY


def _md(iface=CTC):  # type: ignore[no-untyped-def]
    return from_interface(iface, {"modelName": iface.model_name, "guid": "{g}", "description": "d"},
                          {"modelIdentifier": iface.model_name}, log_categories=[("logAll", "all")])


def _fmpy(xml: bytes, tmp_path: Path, name: str):  # type: ignore[no-untyped-def]
    path = tmp_path / name
    path.mkdir()
    (path / "modelDescription.xml").write_bytes(xml)
    return read_model_description(str(path / "modelDescription.xml"), validate=True)


@pytest.mark.parametrize("model", sorted(INTERFACES))
def test_both_serialisations_declare_the_interface(model: str, tmp_path: Path) -> None:
    iface = INTERFACES[model]
    md = _md(iface)
    md3 = _md(iface)
    md3 = type(md3)(**{**md3.__dict__, "attributes": {"modelName": model, "instantiationToken": "{g}"}})
    v2 = _fmpy(fmi2_xml(md), tmp_path, "two")
    v3 = _fmpy(fmi3_xml(md3), tmp_path, "three")
    assert v2.fmiVersion == "2.0" and v3.fmiVersion == "3.0"
    types3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    for vr, v in enumerate(iface.variables):
        a = next(x for x in v2.modelVariables if x.name == v.name)
        b = next(x for x in v3.modelVariables if x.name == v.name)
        assert a.valueReference == b.valueReference == vr
        assert (a.type, b.type) == (v.type, types3[v.type])
        assert a.causality == b.causality == v.causality and a.variability == b.variability == v.variability
        assert a.unit == b.unit == (v.unit if v.type == "Real" else None)
        assert (a.start is None) == (b.start is None) == (v.causality == "output")
    [time] = [x for x in v3.modelVariables if x.causality == "independent"]
    assert (time.name, time.valueReference, time.unit) == ("time", len(iface.variables), "s")
    for desc in (v2, v3):
        deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in desc.outputs}
        assert deps == {o: sorted(i) for o, i in iface.dependencies.items()}
        params = sorted(iface.names("parameter"))
        initial = {u.variable.name: sorted(d.name for d in u.dependencies) for u in desc.initialUnknowns}
        assert initial == {o: sorted([*i, *params]) for o, i in iface.dependencies.items()}
        start, stop, step = iface.default_experiment
        assert (desc.defaultExperiment.startTime, desc.defaultExperiment.stopTime,
                desc.defaultExperiment.stepSize) == (str(start), str(stop), str(step))


@pytest.mark.parametrize("serialiser", [fmi2_xml, fmi3_xml], ids=["fmi2", "fmi3"])
def test_a_serialised_description_reads_back_as_written(serialiser) -> None:  # type: ignore[no-untyped-def]
    xml = serialiser(_md(TRAJECTORY))
    assert serialiser(read(xml)) == xml


def test_declare_writes_dependencies_units_experiment_and_description() -> None:
    md = read(fmi2_xml(_md(TRAJECTORY)))
    md = declare(md, where="x.fmu", dependencies={"x_d": []}, units={"omega": "1/s"},
                 experiment=Experiment(0.0, 2.0, 0.01), description="new")
    xml = fmi2_xml(md).decode()
    assert 'description="new"' in xml and '<DefaultExperiment startTime="0.0" stopTime="2.0" stepSize="0.01" />' in xml
    assert '<Real start="1.0" unit="1/s" />' in xml and '<Unit name="1/s" />' in xml


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"dependencies": {"nope": []}}, "dependencies: no output 'nope'"),
    ({"dependencies": {"omega": []}}, "dependencies: 'omega' has causality 'parameter', not output"),
    ({"dependencies": {"x_d": ["omega"]}}, "dependencies['x_d']: 'omega' is not an input"),
    ({"dependencies": {"x_d": "omega"}}, "must be a list of input names, not a string"),
    ({"units": {"nope": "m"}}, "units: no variable 'nope'"),
])
def test_declare_refuses_what_the_variables_do_not_have(kwargs: dict, message: str) -> None:
    with pytest.raises(FmuBuildError, match="x.fmu") as info:
        declare(_md(TRAJECTORY), where="x.fmu", **kwargs)
    assert any(message in p for p in info.value.problems), info.value.problems


def test_a_model_description_it_cannot_carry_is_refused_not_dropped() -> None:
    xml = fmi2_xml(_md(TRAJECTORY)).replace(b"<LogCategories>", b"<TypeDefinitions /><LogCategories>")
    with pytest.raises(FmuBuildError, match="cannot carry TypeDefinitions of the FMI 2.0 modelDescription"):
        read(xml, "t.fmu")
    with pytest.raises(FmuBuildError, match="only FMI 2.0 and 3.0"):
        read(b'<fmiModelDescription fmiVersion="1.0" />')


def test_fmi3_refuses_source_files_and_a_variable_named_time() -> None:
    md = from_interface(TRAJECTORY, {"modelName": "T"}, {}, source_files=["t.c"])
    with pytest.raises(FmuBuildError, match="SourceFiles"):
        fmi3_xml(md)
    assert b'<File name="t.c" />' in fmi2_xml(md)
    first = md.variables[0]
    timed = dataclasses.replace(md, source_files=(), variables=(
        dataclasses.replace(first, attributes={**first.attributes, "name": "time"}), *md.variables[1:]))
    with pytest.raises(FmuBuildError, match="a variable is named 'time'"):
        fmi3_xml(timed)
