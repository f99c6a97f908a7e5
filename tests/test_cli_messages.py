"""One message, two vocabularies: a refusal that tells which argument to pass, leave out or
change says it in the API's keyword arguments (``str(exc)``) and, on the command line, in its
options (``rapm-cosim`` prints ``cli_terms(exc)``). Each kind of such message, raised by the
code that raises it, is checked whole in both renderings, and through ``main`` where a
command reaches it without building anything."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import pytest
from md_fmus import write_md_fmu

from rapm_cosim.app.check_swap import SwapArgumentError, check_swap, write_mapping
from rapm_cosim.app.cli import cli_terms, main
from rapm_cosim.app.systems import unknown_system_error
from rapm_cosim.build.fmus import build_all
from rapm_cosim.common.component_checks import PlannedComponent
from rapm_cosim.common.errors import RefusedError, message_of
from rapm_cosim.common.output_dir import prepare_output_dir
from rapm_cosim.fmu.components import CtcComponent
from rapm_cosim.fmu.interface import INTERFACES
from rapm_cosim.master.errors import InvalidParameterError, SystemValidationError
from rapm_cosim.study.engine import claim_folder


def both(exc: BaseException) -> tuple[str, str]:
    """The API's text and the command line's of ``exc``."""
    return str(exc), cli_terms(exc)


def printed(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """The exit code and stderr of ``rapm-cosim ARGV``."""
    capsys.readouterr()
    code = main(argv)
    return code, capsys.readouterr().err


def _controller_refusal(h: float, step: float, step_given: bool) -> BaseException:
    [refused] = CtcComponent.check(PlannedComponent("controller", "CtcController", {"h": h}, step, step_given))
    return refused


STEP_API = ("step = 0.002 is invalid: expected the controller's sample period h = 0.001 s: pass "
            "params={'controller.h': 0.002} with step=0.002, or do not pass step")
STEP_CLI = ("--step = 0.002 is invalid: expected the controller's sample period h = 0.001 s: pass "
            "--param controller.h=0.002 with --step 0.002, or leave --step out")


def test_a_step_other_than_the_sample_period_names_params_step_and_leaving_step_out():
    refused = _controller_refusal(0.001, 0.002, True)
    assert both(refused) == (STEP_API, STEP_CLI)
    assert both(InvalidParameterError("rose-ctc", refused)) == (STEP_API, STEP_CLI)  # the planner's one refusal


def test_a_refusal_among_several_problems_keeps_its_words():
    """The planner's several problems: the field stays ``step`` in the list, the fix is rendered."""
    several = SystemValidationError("rose-ctc", ["plant.m_a1 = -1.0 is invalid", message_of(_controller_refusal(0.001, 0.002, True))])
    head = "system 'rose-ctc' has 2 problem(s):\n  1. plant.m_a1 = -1.0 is invalid\n  2. "
    assert both(several) == (head + STEP_API, head + STEP_CLI.replace("--step = ", "step = ", 1))
    assert several.problems == ["plant.m_a1 = -1.0 is invalid", STEP_API]


def test_a_sample_period_that_does_not_divide_the_step_names_params():
    head = ("controller.h = 0.0015 is invalid: expected a sample period [s] that divides the communication step "
            "0.001 s (step = n h, n = 1, 2, ..., at most MAX_SAMPLES_PER_STEP = 10000): set both, e.g. ")
    expected = (head + "params={'controller.h': 0.001}, or a step of n h",
                head + "--param controller.h=0.001, or a step of n h")
    refused = _controller_refusal(0.0015, 0.001, False)
    assert both(refused) == expected
    assert both(InvalidParameterError("rose-ctc", refused)) == expected  # the planner's one refusal


def test_an_earlier_result_names_overwrite_and_another_out(tmp_path, capsys):
    (tmp_path / "comparison.md").write_text("earlier")
    with pytest.raises(RefusedError) as info:
        prepare_output_dir(tmp_path, files=("comparison.md",))
    head = f"{tmp_path} holds an earlier result (comparison.md); pass "
    assert both(info.value) == (head + "overwrite=True to replace it, or choose another output folder",
                                head + "--overwrite to replace it, or choose another --out")
    assert printed(["compare", "--out", str(tmp_path)], capsys) == (2, f"error: {head}--overwrite to replace it, "
                                                                       "or choose another --out\n")


def test_another_studys_results_name_overwrite_and_another_out(tmp_path):
    (tmp_path / "runs.jsonl").write_text("")
    with pytest.raises(RefusedError) as info:
        claim_folder(tmp_path, "abc", "mystudy", False, ["runs.jsonl"])
    head = (f"{tmp_path} holds the results of another results without study.json: runs.jsonl; 'mystudy' "
            "(fingerprint abc) would replace them: pass ")
    assert both(info.value) == (head + "overwrite=True to replace them, or choose another output folder",
                                head + "--overwrite to replace them, or choose another --out")


def test_an_output_path_that_is_a_file_names_another_out(tmp_path, capsys):
    file = tmp_path / "file"
    file.write_text("x")
    expected = (f"{file}: exists and is not a directory; choose another output folder",
                f"{file}: exists and is not a directory; choose another --out")
    for refuse in (lambda: prepare_output_dir(file), lambda: build_all(file)):
        with pytest.raises(RefusedError) as info:
            refuse()
        assert both(info.value) == expected
    assert printed(["build", "--out", str(file)], capsys) == (2, f"error: {expected[1]}\n")


def test_a_result_file_that_is_a_link_names_another_out(tmp_path):
    os.symlink(tmp_path / "elsewhere", tmp_path / "metrics.json")
    with pytest.raises(RefusedError) as info:
        prepare_output_dir(tmp_path)
    head = (f"{tmp_path / 'metrics.json'}: exists and is not a regular file (a symbolic link, a folder or a special "
            "file); remove it or choose ")
    assert both(info.value) == (head + "another output folder", head + "another --out")


def test_a_system_name_with_a_scenario_suffix_names_scenario():
    head = "system = 'rose-ctc-offset' is invalid: expected a shipped system ("
    api, cli = both(unknown_system_error("rose-ctc-offset"))
    assert api.startswith(head) and cli.startswith(head)
    assert api.endswith(") or a path to an .ssd/.ssp (did you mean rose-ctc with scenario='offset'?)")
    assert cli == api.replace("scenario='offset'", "--scenario offset")


@pytest.fixture
def controllers(tmp_path: Path) -> tuple[Path, ...]:
    """Two controller FMUs (model descriptions only) with the shipped CtcController's ports, without
    units (a unit needs a UnitDefinitions entry to validate)."""
    unitless = {v.name: {"unit": None} for v in INTERFACES["CtcController"].variables}
    return tuple(write_md_fmu(tmp_path / f"{n}.fmu", "CtcController", edit=unitless) for n in "AB")


def test_a_rename_of_a_missing_port_names_renames(controllers, capsys):
    a, b = controllers
    for renames, api, cli in (
            ({"nope": "tau_a1"}, f"renames={{'nope': 'tau_a1'}}: A ({a}) has no port 'nope'",
             f"--rename nope=tau_a1: A ({a}) has no port 'nope'"),
            ({"tau_a1": "nope"}, f"renames={{'tau_a1': 'nope'}}: B ({b}) has no port 'nope'",
             f"--rename tau_a1=nope: B ({b}) has no port 'nope'"),
            ({"tau_a1": "tau_a1", "tau_a2": "tau_a1"}, "renames: B's port 'tau_a1' is the target of several renames",
             "--rename: B's port 'tau_a1' is the target of several renames")):
        with pytest.raises(SwapArgumentError) as info:
            check_swap(a, b, renames=renames)
        assert both(info.value) == (api, cli)
        options = [word for an, bn in renames.items() for word in ("--rename", f"{an}={bn}")]
        assert printed(["check-swap", str(a), str(b), *options], capsys) == (2, f"error: {cli}\n")


def test_a_system_or_scenario_the_mapping_cannot_take_names_it(controllers, tmp_path, capsys):
    a, b = controllers
    report = check_swap(a, b)
    with pytest.raises(SwapArgumentError) as info:
        write_mapping(report, tmp_path / "m.ssd", system="rose-rafsmsc")
    tail = ": component 'controller' with A's model 'CtcController' is in rose-ctc"
    assert both(info.value) == ("system='rose-rafsmsc'" + tail, "--system rose-rafsmsc" + tail)
    assert printed(["check-swap", str(a), str(b), "--write-mapping", str(tmp_path / "m.ssd"), "--system",
                    "rose-rafsmsc"], capsys) == (2, f"error: --system rose-rafsmsc{tail}\n")
    with pytest.raises(SwapArgumentError) as info:
        write_mapping(report, tmp_path / "m.ssd", scenario="windy")
    tail = ": expected one of nominal, uncertain, disturbance, offset, noise"
    assert both(info.value) == ("scenario='windy'" + tail, "--scenario windy" + tail)


def test_an_unknown_component_names_component(controllers):
    with pytest.raises(SwapArgumentError) as info:
        check_swap(*controllers, component="gearbox")
    tail = ": expected one of trajectory, controller, plant"
    assert both(info.value) == ("component='gearbox'" + tail, "--component gearbox" + tail)


def test_an_fmu_of_no_known_component_asks_for_component_name(tmp_path, capsys):
    md = ('<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="Foo" guid="{1}">'
          '<CoSimulation modelIdentifier="Foo"/><ModelVariables><ScalarVariable name="y" valueReference="1" '
          'causality="output" variability="continuous"><Real/></ScalarVariable></ModelVariables>'
          '<ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure></fmiModelDescription>')
    for name in ("a.fmu", "b.fmu"):
        with zipfile.ZipFile(tmp_path / name, "w") as zf:
            zf.writestr("modelDescription.xml", md)
    with pytest.raises(SwapArgumentError) as info:
        check_swap(tmp_path / "a.fmu", tmp_path / "b.fmu")
    api, cli = both(info.value)
    head = (f"{tmp_path / 'a.fmu'}: model 'Foo' (and B's 'Foo') is none of the shipped models (RoseTrajectory, ")
    assert api.startswith(head) and api.endswith("; pass component=NAME (trajectory, controller or plant)")
    assert cli == api.replace("component=NAME", "--component NAME")
    assert printed(["check-swap", str(tmp_path / "a.fmu"), str(tmp_path / "b.fmu")], capsys) == (2, f"error: {cli}\n")


def test_a_message_without_arguments_is_the_same_in_both():
    """Text alone is not rewritten: a path that looks like an argument stays as it is."""
    plain = RefusedError("/data/step=2/overwrite=True: another output folder")
    assert both(plain) == (str(plain), str(plain))


def test_the_planners_refusals_keep_their_words_through_run(fmu_dir, tmp_path, capsys):
    """``run``: the component check's refusal alone, and among the planner's other problems
    (what ``run`` prints from its error on; a first run logs the systems it writes before)."""
    run = ["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "o"), "--step", "0.002"]
    code, err = printed(run, capsys)
    assert (code, err[err.find("error: "):]) == (2, f"error: {STEP_CLI}\n")
    code, err = printed([*run, "--param", "plant.m_a1=-1"], capsys)
    assert (code, err[err.find("error: "):]) == (
        2, "error: system 'rose-ctc' has 2 problem(s):\n  1. " + STEP_CLI.replace("--step = ", "step = ", 1)
        + "\n  2. plant.m_a1 = -1.0 is invalid: expected a value plant (RapmPlant) accepts: a finite number > 0\n")
