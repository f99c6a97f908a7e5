"""The modelDescription.xml of the native twins, FMI 2.0 (:func:`model_description`) and FMI
3.0 (:func:`fmi3_model_description`): one description from the twin's interface
(:func:`rapm_cosim.build.model_description.from_interface`) with each version's header and
capability flags, through the one generator's serialisers."""

from __future__ import annotations

from datetime import datetime, timezone

from rapm_cosim.build.model_description import fmi2_xml, fmi3_xml, from_interface
from rapm_cosim.fmu.interface import FmuInterface

__all__ = ["LOG_CATEGORIES", "fmi3_model_description", "model_description"]

#: the log categories of every native FMU (both FMI versions): (name, description)
LOG_CATEGORIES = (("logStatusWarning", "warnings (always logged)"), ("logStatusError", "errors (always logged)"),
                  ("logCalls", "every FMI call (with logging on)"), ("logAll", "all of the above"))


def model_description(iface: FmuInterface, guid: str, model_name: str, source_files: list[str]) -> bytes:
    """The FMI 2.0 modelDescription.xml of a native twin: :func:`rapm_cosim.build.model_description.from_interface`
    with the native header and capability flags, serialised for FMI 2.0."""
    md = from_interface(iface, {
        "modelName": model_name, "guid": guid, "description": iface.description + " (native C implementation)",
        "generationTool": "rapm_cosim.build.native",
        "generationDateAndTime": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "variableNamingConvention": "flat", "numberOfEventIndicators": "0"}, {
        "modelIdentifier": model_name, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false"}, source_files, LOG_CATEGORIES)
    return fmi2_xml(md)


def fmi3_model_description(iface: FmuInterface, token: str, model_name: str) -> bytes:
    """The FMI 3.0 modelDescription.xml of ``iface`` (see the module docstring): the one generator's
    (:func:`rapm_cosim.build.model_description.from_interface`, serialised for FMI 3.0, which adds ``time``)."""
    md = from_interface(iface, {
        "modelName": model_name, "instantiationToken": token,
        "description": iface.description + " (native C implementation, FMI 3.0 over its FMI 2.0 source)",
        "generationTool": "rapm_cosim.build.native_fmi3",
        "generationDateAndTime": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "variableNamingConvention": "flat"}, {
        "modelIdentifier": model_name, "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false"}, log_categories=LOG_CATEGORIES)
    return fmi3_xml(md)
