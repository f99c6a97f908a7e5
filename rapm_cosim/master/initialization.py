"""The initialization of a run's instances, in the mainstream hosts' order (fmpy's
``simulate_fmu``, libcosim; :mod:`rapm_cosim.master.cosim` describes it), and the read-back of
the values set (:func:`ignored_values`, :func:`same_value`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rapm_cosim.master.calls import Step
from rapm_cosim.master.failures import call
from rapm_cosim.master.instances import Instance

__all__ = ["ignored_values", "same_value"]


def _initialize(
    instances: list[Instance], order: list[Instance], values: list[Any], t0: float,
    t_stop: float,
) -> None:
    """FMI 2.0 initialization in the mainstream hosts' order (fmpy's ``simulate_fmu``,
    libcosim): instantiate, setupExperiment, the parameters and start values, then
    initialization mode (the inputs' values set there), the initial exchange, exit."""
    for inst in instances:
        if inst.state != "instantiated":  # a kept instance was reset (InstanceCache)
            call(inst, "instantiate", inst.step_name(Step.INSTANTIATE), inst.instantiate)
    for inst in instances:
        call(inst, "initialise", inst.step_name(Step.SETUP), inst.setup_experiment, t0, t_stop)
        inst.state = "ok"
    for inst in instances:
        call(inst, "initialise", inst.step_name(Step.SET_PARAMETERS), inst.set_parameters)
    for inst in instances:
        call(inst, "initialise", inst.step_name(Step.ENTER_INIT), inst.enter_initialization)
    for inst in instances:
        if inst.plan.input_values:
            call(inst, "initialise", inst.step_name(Step.SET_INPUT_STARTS), inst.set_parameters,
                 inst.plan.input_values)
    for inst in instances:
        call(inst, "initialise", inst.step_name(Step.GET_INITIAL_OUTPUTS), inst.get_outputs, values)
    # Propagate the initial outputs along the connections, in the step order, until they
    # settle (an acyclic system settles within len(order) passes).
    for _ in range(len(order) + 1):
        before = list(values)
        for inst in order:
            call(inst, "initialise", inst.step_name(Step.SET_INITIAL_INPUTS), inst.set_inputs, values)
            call(inst, "initialise", inst.step_name(Step.SET_PARAMETER_LINKS), inst.set_init_links, values)
            call(inst, "initialise", inst.step_name(Step.GET_INITIAL_OUTPUTS), inst.get_outputs, values)
        if values == before:
            break
    for inst in instances:
        call(inst, "initialise", inst.step_name(Step.EXIT_INIT), inst.exit_initialization)
    for inst in instances:
        call(inst, "initialise", inst.step_name(Step.GET_OUTPUTS_AFTER_INIT), inst.get_outputs, values)
        inst.bind_step()


def same_value(vtype: str, given: Any, read: Any) -> bool:
    """Whether an FMU's value ``read`` back is the value ``given`` of type ``vtype`` it was set.

    Integers, Enumeration, Boolean, String and Binary (hexadecimal text): equal; an array element
    by element. Real and Float32: the same number (bit equality,
    NaN equal to NaN: what an FMU that keeps a double gives), or the value rounded to the
    nearest float32 when that is finite (an FMU that stores its variable in single precision
    gives that and nothing else). Any other difference, however small, is a value the FMU
    did not keep.
    """
    if isinstance(given, list):  # an FMI 3.0 array: element by element
        return isinstance(read, list) and len(read) == len(given) and all(
            same_value(vtype, g, r) for g, r in zip(given, read, strict=True))
    if vtype in ("Real", "Float32"):
        g, r = float(given), float(read)
        if g == r or (math.isnan(g) and math.isnan(r)):
            return True
        with np.errstate(over="ignore"):
            single = float(np.float32(g))
        return single == r and math.isfinite(single)  # out of float32's range is no rounding
    if vtype == "Boolean":
        return bool(given) == bool(read)
    if vtype in ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64"):
        return int(given) == int(read)
    return str(given) == str(read)


def ignored_values(inst: Instance) -> list[str]:
    """The values the run set on ``inst`` (parameters and start values) that it reports
    otherwise after its initialization, each as a sentence naming component.variable, the
    value set and the value read. Inputs and parameters fed by a connection are left out
    (the connection gives them their value)."""
    cp = inst.plan
    fed = {(link.value_reference, link.type) for link in (*cp.inputs, *cp.init_links)}
    given = [(vr, vtype, value) for vr, vtype, value in (*cp.parameters, *cp.input_values) if (vr, vtype) not in fed]
    if not given:
        return []
    refs = [(vr, vtype) for vr, vtype, _ in given]
    sizes = [len(value) if isinstance(value, list) else None for _, _, value in given]
    read = call(inst, "initialise", inst.step_name(Step.READ_BACK), inst.read_values,
                refs, *([sizes] if any(s is not None for s in sizes) else []))
    return [f"{inst.name}.{cp.set_names.get((vr, vtype), f'#{vr}')}: the run set {value!r}, the FMU reports "
            f"{got!r} after its initialization (it ignored or reset the value)"
            for (vr, vtype, value), got in zip(given, read, strict=True) if not same_value(vtype, value, got)]
