"""What the master reads and checks about FMU interfaces and FMI 3.0 values without running
an FMU: the ``ssd:Component implementation`` attribute, the element names of FMI 3.0 arrays,
and the values of the FMI 3.0-only types (the runs: tests/test_fmu_kinds.py,
tests/test_fmi3_types.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rapm_cosim.master import SspError, read_ssd
from rapm_cosim.master.fmi3 import coerce_fmi3, element_names

NS = 'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'


def _ssd(tmp_path: Path, attribute: str) -> Path:
    path = tmp_path / "s.ssd"
    path.write_text(f'<ssd:SystemStructureDescription {NS} name="n" version="1.0"><ssd:System name="s">'
                    f'<ssd:Elements><ssd:Component name="a" source="a.fmu" {attribute}/>'
                    '<ssd:Component name="b" source="b.fmu"/></ssd:Elements></ssd:System>'
                    "</ssd:SystemStructureDescription>")
    return path


@pytest.mark.parametrize("value", ["ModelExchange", "CoSimulation", "any"])
def test_the_implementation_attribute_is_read(tmp_path: Path, value: str) -> None:
    system = read_ssd(_ssd(tmp_path, f'implementation="{value}"'))
    assert [c.implementation for c in system.components] == [value, "any"]


def test_an_unknown_implementation_is_refused_naming_it(tmp_path: Path) -> None:
    with pytest.raises(SspError, match="implementation 'Scheduled' is not one of any, CoSimulation, ModelExchange"):
        read_ssd(_ssd(tmp_path, 'implementation="Scheduled"'))


def test_array_elements_are_named_row_major_one_based() -> None:
    assert element_names("a", (2, 3)) == ["a[1][1]", "a[1][2]", "a[1][3]", "a[2][1]", "a[2][2]", "a[2][3]"]
    assert element_names("v", (3,)) == ["v[1]", "v[2]", "v[3]"]
    assert element_names("s", ()) == ["s"]


@pytest.mark.parametrize(("value", "vtype", "expected"), [
    (127, "Int8", 127), ("-128", "Int8", -128), (255.0, "UInt8", 255), (2**64 - 1, "UInt64", 2**64 - 1),
    (-(2**63), "Int64", -(2**63)), ("1.5", "Float32", 1.5), (b"\x00\xff", "Binary", "00ff"), ("AbCd", "Binary", "abcd"),
])
def test_fmi3_values_are_coerced_to_their_type(value: object, vtype: str, expected: object) -> None:
    assert coerce_fmi3(value, vtype) == expected


@pytest.mark.parametrize(("value", "vtype", "reason"), [
    (128, "Int8", "out of range: Int8 is from -128 to 127"), (-1, "UInt32", "out of range"),
    (2**64, "UInt64", "out of range"), (2.5, "Int16", "is not an integer"), (True, "Int32", "a Boolean"),
    (1e39, "Float32", "a Float32 is at most"), ("abc", "Binary", "not hexadecimal text"), ("1_0", "Int8", "'_'"),
])
def test_fmi3_values_out_of_their_type_are_refused(value: object, vtype: str, reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        coerce_fmi3(value, vtype)


def test_the_implementation_attribute_is_written_back(tmp_path: Path) -> None:
    from rapm_cosim.master import Component, SystemDescription, write_ssd

    system = SystemDescription("s", (Component("a", "a.fmu", implementation="ModelExchange"), Component("b", "b.fmu")))
    path = write_ssd(system, tmp_path / "s.ssd")
    assert 'implementation="ModelExchange"' in path.read_text() and path.read_text().count("implementation") == 1
    assert [c.implementation for c in read_ssd(path).components] == ["ModelExchange", "any"]
