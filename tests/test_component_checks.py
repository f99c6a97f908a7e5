"""Values refused before a run, by the planner: the ranges the FMUs declare, and the component
checks the layer owning the FMUs registers (``RunOptions.component_checks``;
:data:`rapm_cosim.fmu.components.COMPONENT_CHECKS` for this package's FMUs).

The fast tests drive the fmu layer's checks directly; the slow ones plan runs of fixture FMUs
(a check of our own registered for them) and of the shipped FMUs, and count the model
description reads of one ``rapm-cosim run``.
"""

from __future__ import annotations

import collections
import re
import zipfile
from pathlib import Path
from typing import Any

import pytest

from rapm_cosim.common.component_checks import PlannedComponent
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.fmu.components import COMPONENT_CHECKS, MAX_SAMPLES_PER_STEP
from rapm_cosim.master import (
    Component,
    Connection,
    LinearTransformation,
    Parameter,
    ParameterBinding,
    RunOptions,
    SystemDescription,
    SystemValidationError,
    planned,
)
from rapm_cosim.master.errors import InvalidParameterError

FIXTURES = Path(__file__).parent / "fixtures"


def _check(model: str, name: str, values: dict[str, Any], step: float = 1e-3, given: bool = False) -> list[str]:
    return [str(p) for p in COMPONENT_CHECKS[model](PlannedComponent(name, model, values, step, given))]


# ----------------------------------------------------------------------- the fmu layer's checks


@pytest.mark.parametrize("model", ["RapmPlant", "RapmPlantNative"])
def test_the_plant_check_names_the_component_the_value_and_what_is_allowed(model: str) -> None:
    assert _check(model, "plant", {"m_a1": -1.0}) == [
        "plant.m_a1 = -1.0 is invalid: expected a value plant (RapmPlant) accepts: a finite number > 0"]
    assert _check(model, "plant", {"m_a1": 1.5, "m_payload": 0.2}) == []


def test_the_plant_check_takes_one_dry_step() -> None:
    # 1e308 kg builds (the pose at the start is fine); the first step's pose is not finite
    assert _check("RapmPlant", "arm", {"m_a1": 1e308}) == [
        "arm.m_a1 = 1e+308 is invalid: expected a value arm (RapmPlant) accepts: chain 1 cannot reach "
        "P = (nan, nan) m: the pose is not finite"]


def test_the_trajectory_check_evaluates_the_reference() -> None:
    # builds, but the reference is not finite
    assert _check("RoseTrajectoryNative", "trajectory", {"omega": 1e308}) == [
        "trajectory.omega = 1e+308 is invalid: expected a value trajectory (RoseTrajectory) accepts: the "
        "reference is not finite at t = 0.0 s"]


@pytest.mark.parametrize("model", ["CtcController", "CtcControllerNative", "RafsmscSampledController"])
def test_the_controller_check_wants_a_step_of_n_sample_periods(model: str) -> None:
    assert _check(model, "c", {"h": 0.0005}, step=1e-3) == []  # two samples per step
    assert _check(model, "c", {"h": 1e-6}, step=MAX_SAMPLES_PER_STEP * 1e-6) == []
    divides = ("c.h = {h!r} is invalid: expected a sample period [s] that divides the communication step "
               "{step!r} s (step = n h, n = 1, 2, ..., at most MAX_SAMPLES_PER_STEP = 10000): set both, e.g. "
               "params={{'c.h': {step!r}}}, or a step of n h")
    assert _check(model, "c", {"h": 0.0015}, step=1e-3) == [divides.format(h=0.0015, step=1e-3)]
    assert _check(model, "c", {"h": 0.002}, step=1e-3) == [divides.format(h=0.002, step=1e-3)]
    over = (MAX_SAMPLES_PER_STEP + 1) * 1e-6
    assert _check(model, "c", {"h": 1e-6}, step=over) == [divides.format(h=1e-6, step=over)]
    assert _check(model, "c", {}, step=0.05) == []  # its default h, 50 samples
    assert _check(model, "c", {}, step=0.0015) == [divides.format(h=0.001, step=0.0015)]


def test_a_step_given_for_the_run_must_be_the_controllers_sample_period() -> None:
    assert _check("CtcController", "controller", {}, step=0.002, given=True) == [
        "step = 0.002 is invalid: expected the controller's sample period h = 0.001 s: pass "
        "params={'controller.h': 0.002} with step=0.002, or do not pass step"]
    assert _check("CtcController", "controller", {"h": 0.002}, step=0.002, given=True) == []
    assert _check("CtcController", "controller", {}, step=0.002) == []  # the system's step: 2 samples


def test_a_controller_value_it_cannot_build_is_named() -> None:
    found = _check("RafsmscController", "controller", {"h": 0.0})
    assert len(found) == 1 and found[0].startswith("controller.h = 0.0 is invalid: expected a value controller "
                                                   "(RafsmscController) accepts: ")


# ----------------------------------------------------------------------- the planner (slow)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """FxSource (a DefaultExperiment step of 0.1 s) and FxGain, and FxGain with k1 in [0, 10]."""
    from rapm_cosim.build.pythonfmu_build import Experiment, build_fmu

    out = tmp_path_factory.mktemp("fmus")
    gain = build_fmu(FIXTURES / "fx_gain.py", out, dependencies={"y": ["u1", "u2"]})
    bounded = out / "bounded" / "FxGain.fmu"
    bounded.parent.mkdir()
    with zipfile.ZipFile(gain) as zin, zipfile.ZipFile(bounded, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text, n = re.subn(r'(<ScalarVariable name="k1"[^>]*>\s*<Real )', r'\1min="0" max="10" ',
                                  data.decode())
                assert n == 1
                data = text.encode()
            zout.writestr(item, data)
    source = build_fmu(FIXTURES / "fx_source.py", out, dependencies={"y": [], "count": []},
                       default_experiment=Experiment(start_time=0.0, stop_time=1.0, step_size=0.1))
    return {"source": source, "gain": gain, "bounded": bounded}


def _system(fmus: dict[str, Path], gain: str = "gain", *bound: Parameter) -> SystemDescription:
    return SystemDescription(
        name="s", components=(Component("src", str(fmus["source"])), Component("g", str(fmus[gain]))),
        connections=(Connection("src", "y", "g", "u1", LinearTransformation(2.0, 0.5)),
                     Connection("src", "y", "g", "u2")),
        parameter_bindings=(ParameterBinding(bound),))


def _refused(system: SystemDescription, options: RunOptions) -> SystemValidationError:
    """The planner's refusal of ``system`` run with ``options``."""
    with pytest.raises(SystemValidationError) as info, planned(system, options):
        pass
    return info.value


def test_a_component_check_sees_the_values_the_fmu_will_get_and_refuses_through_the_planner(
        fmus: dict[str, Path]) -> None:
    seen: list[PlannedComponent] = []

    def check(c: PlannedComponent) -> list[ParameterError]:
        seen.append(c)
        k1 = c.values.get("k1", 1.0)
        return [] if k1 < 100 else [ParameterError(f"{c.name}.k1", k1, "a gain < 100")]

    checks = {"FxGain": check}
    options = RunOptions(stop_time=0.5, parameters={"g.k1": "2.5"}, component_checks=checks)
    with planned(_system(fmus, "gain", Parameter("g.fail_mode", "Integer", 1)), options) as plan:
        assert plan.step_size == 0.1
        assert plan.source_of("g", "u1") == ("src.y", 2.0, 0.5) and plan.source_of("g", "u2") == ("src.y", 1.0, 0.0)
        assert plan.source_of("g", "k1") is None and plan.source_of("g", "nope") is None
    assert seen == [PlannedComponent("g", "FxGain", {"fail_mode": 1, "k1": 2.5}, 0.1, False)]  # coerced

    refused = _refused(_system(fmus), RunOptions(step_size=0.05, stop_time=0.5, parameters={"g.k1": 500},
                                                 component_checks=checks))
    assert isinstance(refused, InvalidParameterError) and isinstance(refused, ParameterError)  # one: its own message
    assert str(refused) == "g.k1 = 500.0 is invalid: expected a gain < 100" and refused.field == "g.k1"
    assert refused.problems == [str(refused)] and seen[-1].step_given

    both = _refused(_system(fmus), RunOptions(stop_time=0.5, parameters={"g.k1": 500, "g.nope": 1},
                                              component_checks=checks))
    assert not isinstance(both, ParameterError)  # with another problem: every problem in one report
    assert "g.k1 = 500.0 is invalid: expected a gain < 100" in str(both)
    assert "has no variable 'nope'" in str(both)

    with planned(_system(fmus), RunOptions(stop_time=0.5, parameters={"g.k1": 500})):
        pass  # no check passed: the planner knows nothing of the FMU's rules


def test_a_value_outside_the_range_its_fmu_declares_is_refused_by_the_planner(fmus: dict[str, Path]) -> None:
    refused = _refused(_system(fmus, "bounded", Parameter("g.k1", "Real", 11.0)), RunOptions(stop_time=0.5))
    assert isinstance(refused, InvalidParameterError)
    assert str(refused) == "g.k1 = 11.0 is invalid: expected a value in [0, 10], the range its FMU declares"
    with planned(_system(fmus, "bounded", Parameter("g.k1", "Real", 10.0)), RunOptions(stop_time=0.5)):
        pass


def test_the_shipped_fmus_refusals_come_from_the_planner(fmu_dir: Path) -> None:
    from rapm_cosim.app.building import built_system

    system = built_system("rose-ctc", fmu_dir)
    refused = _refused(system, RunOptions(stop_time=0.01, parameters={"plant.m_a1": -1.0},
                                          component_checks=COMPONENT_CHECKS))
    assert isinstance(refused, InvalidParameterError)
    assert str(refused) == "plant.m_a1 = -1.0 is invalid: expected a value plant (RapmPlant) accepts: a finite number > 0"
    step = _refused(system, RunOptions(step_size=0.002, stop_time=0.01, component_checks=COMPONENT_CHECKS))
    assert isinstance(step, InvalidParameterError) and step.field == "step"
    assert str(step).startswith("step = 0.002 is invalid: expected the controller's sample period h = 0.001 s")
    two = _refused(system, RunOptions(stop_time=0.01, parameters={"plant.m_a1": -1.0, "controller.h": 0.0015},
                                      component_checks=COMPONENT_CHECKS))
    assert sorted(p.split(" is invalid")[0] for p in two.problems) == ["controller.h = 0.0015", "plant.m_a1 = -1.0"]
    with planned(system, RunOptions(stop_time=0.01, parameters={"plant.m_a1": -1.0})) as plan:
        assert plan.source_of("plant", "tau_a1") == ("controller.tau_a1", 1.0, 0.0)
        assert plan.source_of("plant", "m_a1") is None and plan.source_of("nobody", "x") is None


def test_one_run_reads_each_model_description_once(fmu_dir: Path, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import fmpy
    import fmpy.model_description

    from rapm_cosim.app.cli import main
    from rapm_cosim.master import model_descriptions

    reads: collections.Counter[str] = collections.Counter()
    real = fmpy.model_description.read_model_description

    def spy(filename: Any, *args: Any, **kw: Any) -> Any:
        reads[Path(str(filename)).name] += 1
        return real(filename, *args, **kw)

    monkeypatch.setattr(fmpy, "read_model_description", spy)
    monkeypatch.setattr(fmpy.model_description, "read_model_description", spy)
    model_descriptions.clear()
    assert main(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--stop-time", "0.01", "--out", str(tmp_path / "o"),
                 "--param", "plant.m_payload=100 g", "--fmu", "controller=CtcControllerNative.fmu"]) == 0
    assert reads == {"RapmPlant.fmu": 1, "RoseTrajectory.fmu": 1, "CtcControllerNative.fmu": 1}
