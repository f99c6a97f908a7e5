"""Each FMI binding names the lifecycle's steps by its own functions (a table per binding, keyed
by the step's calls): FMI 2.0's messages as they have always been, FMI 1.0's and FMI 3.0's with
their own names, no FMI 2.0 name left in them."""

from __future__ import annotations

import pytest

from rapm_cosim.master.calls import Call, Step
from rapm_cosim.master.instances import Instance
from rapm_cosim.master.instances1 import Instance1
from rapm_cosim.master.instances3 import Instance3
from rapm_cosim.master.model_exchange import ModelExchange1, ModelExchange2, ModelExchange3

BINDINGS = (Instance, Instance1, Instance3, ModelExchange1, ModelExchange2, ModelExchange3)
MODEL_EXCHANGE = (ModelExchange1, ModelExchange2, ModelExchange3)


def _name(cls: type[Instance], step: Step) -> str:
    return object.__new__(cls).step_name(step)


def test_fmi2_cosimulation_names_the_steps_as_its_messages_always_did() -> None:
    assert {s.name: _name(Instance, s) for s in Step} == {
        "INSTANTIATE": "fmi2Instantiate",
        "SETUP": "fmi2SetupExperiment",
        "SET_PARAMETERS": "fmi2SetReal/Integer/Boolean/String (parameters)",
        "ENTER_INIT": "fmi2EnterInitializationMode",
        "SET_INPUT_STARTS": "fmi2SetXxx (input start values)",
        "GET_INITIAL_OUTPUTS": "fmi2GetXxx (initial outputs)",
        "SET_INITIAL_INPUTS": "fmi2SetXxx (initial inputs)",
        "SET_PARAMETER_LINKS": "fmi2SetXxx (parameter connections)",
        "EXIT_INIT": "fmi2ExitInitializationMode",
        "GET_OUTPUTS_AFTER_INIT": "fmi2GetXxx (outputs after initialization)",
        "READ_BACK": "fmi2GetXxx (the values set, read back)",
        "DO_STEP": "fmi2SetXxx/fmi2DoStep/fmi2GetXxx",
        "FINAL_VALUES": "fmi2SetXxx/fmi2GetXxx (the values at the stop time)",
        "GET_OUTPUTS": "fmi2GetXxx (outputs)",
        "GET_OUTPUTS_AT_LAST": "fmi2GetXxx (outputs at the last successful time)",
    }


@pytest.mark.parametrize(("cls", "step", "name"), [
    (Instance1, Step.INSTANTIATE, "fmiInstantiateSlave"),
    (Instance1, Step.ENTER_INIT, "fmiInitializeSlave"),
    (Instance1, Step.DO_STEP, "fmiSetXxx/fmiDoStep/fmiGetXxx"),
    (Instance3, Step.INSTANTIATE, "fmi3InstantiateCoSimulation"),
    (Instance3, Step.SET_PARAMETERS, "fmi3SetFloat64/Int32/Boolean/String (parameters)"),
    (Instance3, Step.DO_STEP, "fmi3SetXxx/fmi3DoStep/fmi3GetXxx"),
    (ModelExchange1, Step.INSTANTIATE, "fmiInstantiateModel"),
    (ModelExchange1, Step.ENTER_INIT, "fmiInitialize"),
    (ModelExchange2, Step.INSTANTIATE, "fmi2Instantiate"),
    (ModelExchange2, Step.DO_STEP,
     "fmi2SetXxx/the integration (fmi2SetTime/SetContinuousStates/GetDerivatives/...)/fmi2GetXxx"),
    (ModelExchange3, Step.INSTANTIATE, "fmi3InstantiateModelExchange"),
    (ModelExchange3, Step.READ_BACK, "fmi3GetXxx (the values set, read back)"),
])
def test_each_binding_names_its_own_functions(cls: type[Instance], step: Step, name: str) -> None:
    assert _name(cls, step) == name


@pytest.mark.parametrize("cls", BINDINGS)
def test_every_binding_names_every_step_with_its_versions_functions(cls: type[Instance]) -> None:
    names = [_name(cls, s) for s in Step]  # a call a binding does not name is a KeyError
    if cls.fmi != "fmi2":
        assert not [n for n in names if "fmi2" in n]
    if cls in MODEL_EXCHANGE:
        assert cls.FUNCTIONS[Call.COMPLETED_INTEGRATOR_STEP].startswith(cls.fmi if cls.fmi != "fmi1" else "fmi")
        assert "the integration" in cls.FUNCTIONS[Call.DO_STEP]
