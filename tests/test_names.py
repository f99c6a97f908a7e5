"""Component and connector names: one rule (rapm_cosim.master.names), checked by the SSP
reader, for a system built in code (check/run) and by write_ssd/write_ssp; column names the
CSV header quotes read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.common.results_csv import CsvRecorder, read_results
from rapm_cosim.master import check_system
from rapm_cosim.master.errors import SspError, SystemValidationError
from rapm_cosim.master.names import component_name_problem, connector_name_problem
from rapm_cosim.master.ssp import Component, Connection, Connector, SystemDescription, read_system, write_ssd, write_ssp

BAD_COMPONENTS = ["a.b", "a,b", "a\nb", 'a"b', "a'b", "a=b", "a\tb", "", " a", "a ", "a\x00b", "a\u2028b"]


def _system(component: str = "plant", connector: str = "y") -> SystemDescription:
    comps = (Component(component, "p.fmu", (Connector(connector, "output"),)),
             Component("controller", "c.fmu", (Connector("u", "input"),)))
    return SystemDescription("s", comps, (Connection(component, connector, "controller", "u"),))


@pytest.mark.parametrize("name", BAD_COMPONENTS)
def test_a_component_name_that_breaks_the_results_is_refused_by_the_rule(name: str) -> None:
    problem = component_name_problem(name)
    assert problem is not None and repr(name) in problem and "component.variable" in problem


@pytest.mark.parametrize("name", ["plant", "controller_2", "Größe", "a-b", "a[1]", "a b"])
def test_a_component_name_that_fits_is_taken(name: str) -> None:
    assert component_name_problem(name) is None


@pytest.mark.parametrize(("name", "ok"), [("der(x)", True), ("a.b[1]", True), ("'a,b'", True), ('q"1', True),
                                          ("a\nb", False), ("a\rb", False), ("", False), ("a\x7fb", False)])
def test_connector_names_refuse_only_what_no_quoting_carries(name: str, ok: bool) -> None:
    assert (connector_name_problem(name) is None) == ok


def _written(tmp_path: Path) -> Path:
    for f in ("p.fmu", "c.fmu"):
        (tmp_path / f).write_bytes(b"")
    return write_ssd(_system(), tmp_path / "s.ssd")


@pytest.mark.parametrize("name", ["plant=x", "pl,ant\nx", "plant..x"])
def test_the_reader_refuses_a_component_name_naming_the_file_and_element(tmp_path: Path, name: str) -> None:
    ssd = _written(tmp_path)
    text = ssd.read_text(encoding="utf-8").replace('name="plant"', f'name="{name.replace(chr(10), "&#10;")}"')
    ssd.write_text(text, encoding="utf-8")
    with pytest.raises(SspError, match=r"(?s)s\.ssd: .*Component.*component name .*component\.variable"):
        read_system(ssd)


def test_the_reader_refuses_a_connector_name_with_a_newline(tmp_path: Path) -> None:
    ssd = _written(tmp_path)
    ssd.write_text(ssd.read_text(encoding="utf-8").replace('name="y"', 'name="y&#10;z"'), encoding="utf-8")
    with pytest.raises(SspError, match=r"connector name 'y\\nz'"):
        read_system(ssd)
    assert read_system(_written(tmp_path)).component("plant").connectors[0].name == "y"


def test_a_system_built_in_code_is_checked_before_any_fmu_is_read(tmp_path: Path) -> None:
    """check_system (and run) on a SystemDescription: every name problem listed, though the
    FMUs do not exist (the names are checked first)."""
    with pytest.raises(SystemValidationError) as info:
        check_system(_system("plant,x", "y\nz"))
    assert len(info.value.problems) == 2
    assert "component name 'plant,x'" in str(info.value) and "connector name 'y\\nz'" in str(info.value)


def test_write_ssd_and_write_ssp_refuse_a_bad_name_and_write_nothing(tmp_path: Path) -> None:
    for f in ("p.fmu", "c.fmu"):
        (tmp_path / f).write_bytes(b"")
    with pytest.raises(SystemValidationError, match="component name 'a,b'"):
        write_ssd(_system("a,b"), tmp_path / "bad.ssd", link_fmus=True)
    with pytest.raises(SystemValidationError, match="component name 'a=b'"):
        write_ssp(_system("a=b"), {}, tmp_path / "bad.ssp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.fmu", "p.fmu"]


def test_a_column_name_with_a_comma_or_a_quote_reads_back(tmp_path: Path) -> None:
    columns = ["time", "plant.'a,b'", 'plant.q"1', "plant.y"]
    with CsvRecorder(tmp_path / "r.csv", columns) as rec:
        rec.write([0.0, 1.0, 2.0, 3.0])
    header = (tmp_path / "r.csv").read_text().splitlines()[0]
    assert header == 'time,"plant.\'a,b\'","plant.q""1",plant.y'  # the plain names as they were
    back = read_results(tmp_path / "r.csv")
    assert list(back) == columns
    np.testing.assert_array_equal(back["plant.'a,b'"], [1.0])


def test_a_parameter_set_twice_in_an_ssv_is_refused_naming_it(tmp_path: Path) -> None:
    from rapm_cosim.master.ssp import read_parameter_values

    ssv = tmp_path / "p.ssv"
    body = "".join(f'<ssv:Parameter name="{n}"><ssv:Real value="{v}"/></ssv:Parameter>'
                   for n, v in (("plant.m_a1", 1.0), ("plant.m_a2", 2.0), ("plant.m_a1", 3.0)))
    ssv.write_text('<?xml version="1.0"?><ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
                   f'SystemStructureParameterValues" version="1.0" name="p"><ssv:Parameters>{body}'
                   "</ssv:Parameters></ssv:ParameterSet>")
    with pytest.raises(SspError, match=r"p\.ssv: .*parameter 'plant\.m_a1' is set twice"):
        read_parameter_values(ssv)
    ssv.write_text(ssv.read_text().replace('name="plant.m_a1"><ssv:Real value="3.0"', 'name="plant.m_a3"><ssv:Real value="3.0"'))
    assert read_parameter_values(ssv) == {"plant.m_a1": 1.0, "plant.m_a2": 2.0, "plant.m_a3": 3.0}


def test_a_system_with_many_problems_lists_the_first_and_counts_the_rest() -> None:
    """100000 unknown names printed 12 MB; the message lists 50 and says how many more, the
    exception keeps them all."""
    from rapm_cosim.master.errors import MAX_PROBLEMS_SHOWN

    problems = [f"unknown parameter 'plant.p{i}'" for i in range(100_000)]
    exc = SystemValidationError("s", problems)
    text = str(exc)
    assert text.startswith("system 's' has 100000 problem(s):")
    assert f"{MAX_PROBLEMS_SHOWN}. unknown parameter 'plant.p{MAX_PROBLEMS_SHOWN - 1}'" in text
    assert "plant.p50'" not in text and f"... and {100_000 - MAX_PROBLEMS_SHOWN} more" in text
    assert len(text) < 100 * MAX_PROBLEMS_SHOWN and exc.problems == problems
    few = str(SystemValidationError("s", problems[:3]))
    assert "more" not in few and few.count("\n") == 3


def test_a_dotted_name_is_a_path_and_one_that_would_name_two_variables_is_refused(tmp_path: Path) -> None:
    """A component named ``plant.x`` is the path of a nested component (what a flattened system
    has, and writes flat): read, checked and written like any name; beside a component ``plant``
    its ``plant.x.y`` would also be plant's ``x.y``, so the pair is refused naming both."""
    ssd = _written(tmp_path)
    ssd.write_text(ssd.read_text(encoding="utf-8").replace('name="plant"', 'name="plant.x"'), encoding="utf-8")
    assert read_system(ssd).component("plant.x") is not None
    both = SystemDescription("s", (Component("plant", "p.fmu"), Component("plant.x", "p.fmu")))
    with pytest.raises(SystemValidationError, match="'plant' names another component"):
        check_system(both)
