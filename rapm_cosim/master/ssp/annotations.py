"""The experiment of an SSP file: ``ssd:DefaultExperiment`` and the vendor annotations that carry
its step size, read and written.

SSP 1.0 has no attribute for a co-simulation's step size; tools put it in their own
``ssc:Annotation`` s. Two are read and written here:

* the Open Simulation Platform's (libcosim, Ecos), on ``ssd:DefaultExperiment``:
  ``ssc:Annotation type="com.opensimulationplatform"`` /
  ``osp:Algorithm/osp:FixedStepAlgorithm/@baseStepSize``;
* OpenModelica's (OMSimulator), on the root ``ssd:System``:
  ``ssc:Annotation type="org.openmodelica"`` / ``oms:Annotations/oms:SimulationInformation/``
  ``oms:FixedStepMaster/@stepSize``. OMSimulator's SSP importer (its C API and command line)
  refuses a root system without one; it reads the stop time from
  ``ssd:DefaultExperiment/@stopTime`` (its command line then replaces it by its own
  ``--stopTime``, default 1 s).

When both give a step they must agree (else :class:`SspError` naming both). Every other
annotation of the file, and what the two carry beside the step (an OSP step size hint on a
component, an OpenModelica variable-step master, bus definitions, ...), is named in one
:class:`~rapm_cosim.master.errors.CosimWarning`: the master does not read it.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET

from rapm_cosim.master.errors import CosimWarning, SspError
from rapm_cosim.master.ssp.model import OSP, SSC, SSD, DefaultExperiment

__all__ = ["OMS", "OMS_TYPE", "OSP_TYPE", "read_experiment", "write_experiment"]

#: the namespace OMSimulator declares for ``oms:`` (it matches the prefix, not the namespace)
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OSP_TYPE = "com.opensimulationplatform"
OMS_TYPE = "org.openmodelica"


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _number(el: ET.Element, attr: str, file: str, where: str) -> float | None:
    raw = el.get(attr)
    if raw is None:
        return None
    try:
        value = float(raw)
    except ValueError:
        raise SspError(file, where, f"attribute {attr}={raw!r} is not a number") from None
    if not math.isfinite(value):
        raise SspError(file, where, f"attribute {attr}={raw!r} is not a finite number")
    return value


def _annotations(owner: ET.Element) -> list[ET.Element]:
    """The ``ssc:Annotation`` s of ``owner``'s ``ssd:Annotations`` (OMSimulator once wrote
    ``ssd:Annotation``: taken as well)."""
    container = owner.find(_q(SSD, "Annotations"))
    if container is None:
        return []
    return [a for a in container if a.tag in (_q(SSC, "Annotation"), _q(SSD, "Annotation"))]


def _owner_name(owner: ET.Element) -> str:
    name = owner.get("name")
    return f"ssd:{_local(owner.tag)}" + (f" {name!r}" if name is not None else "")


def read_experiment(root: ET.Element, file: str) -> DefaultExperiment | None:
    """The experiment of the ``ssd:SystemStructureDescription`` ``root``: start and stop time
    from ``ssd:DefaultExperiment``, the step size from the OSP or the OpenModelica annotation
    (None where the file gives none of them). Raises :class:`SspError` naming the element
    for a value that is not a number, or for two step sizes that disagree; warns
    (:class:`CosimWarning`) naming every annotation the master does not read."""
    unread: list[str] = []
    steps: dict[str, float] = {}  # the attribute as written -> step size
    read: set[int] = set()  # ids of the annotations read

    de = root.find(_q(SSD, "DefaultExperiment"))
    start = stop = None
    if de is not None:
        start = _number(de, "startTime", file, "<ssd:DefaultExperiment>")
        stop = _number(de, "stopTime", file, "<ssd:DefaultExperiment>")
        for ann in _annotations(de):
            if ann.get("type") == OSP_TYPE:
                _read_osp(ann, file, steps, unread)
                read.add(id(ann))
    system = root.find(_q(SSD, "System"))
    if system is not None:
        for ann in _annotations(system):
            if ann.get("type") == OMS_TYPE:
                _read_oms(ann, file, steps, unread, _owner_name(system))
                read.add(id(ann))

    values = list(steps.values())
    if any(not math.isclose(v, values[0], rel_tol=1e-12, abs_tol=0.0) for v in values[1:]):
        raise SspError(file, "step size", f"the annotations disagree: {'; '.join(steps)}")
    step = values[0] if values else None
    if step is not None and step <= 0:
        raise SspError(file, next(iter(steps)), "the step size must be > 0")

    for owner in root.iter():
        unread.extend(f"{ann.get('type') or '(no type)'} on {_owner_name(owner)}"
                      for ann in _annotations(owner) if id(ann) not in read)
    if unread:
        warnings.warn(f"{file}: annotations the master does not read: {'; '.join(unread)}", CosimWarning,
                      stacklevel=3)
    if de is None and step is None:
        return None
    return DefaultExperiment(start_time=0.0 if start is None else start, stop_time=stop, step_size=step)


def _read_osp(ann: ET.Element, file: str, steps: dict[str, float], unread: list[str]) -> None:
    """The step of an OSP annotation of ``ssd:DefaultExperiment`` into ``steps``; what else it
    holds into ``unread``."""
    extra = [_local(child.tag) for child in ann if child.tag != _q(OSP, "Algorithm")]
    for alg in ann.iter(_q(OSP, "Algorithm")):
        for child in alg:
            if child.tag != _q(OSP, "FixedStepAlgorithm"):
                extra.append(f"osp:{_local(child.tag)}")
                continue
            step = _number(child, "baseStepSize", file, "<osp:FixedStepAlgorithm>")
            if step is not None:
                steps[f"osp:FixedStepAlgorithm baseStepSize={child.get('baseStepSize')}"] = step
    if extra:
        unread.append(f"{OSP_TYPE} on ssd:DefaultExperiment ({', '.join(extra)})")


def _read_oms(ann: ET.Element, file: str, steps: dict[str, float], unread: list[str], owner: str) -> None:
    """The step of an OpenModelica annotation of the root system into ``steps``; what else it
    holds (a variable-step master, buses, ...) into ``unread``. OMSimulator matches the ``oms:``
    elements by their local names (older files have no ``oms:Annotations``): so does this."""
    extra = []
    oms = next((c for c in ann if _local(c.tag) == "Annotations"), ann)
    for child in oms:
        if _local(child.tag) != "SimulationInformation":
            extra.append(f"oms:{_local(child.tag)}")
            continue
        for solver in child:
            if _local(solver.tag) != "FixedStepMaster":
                extra.append(f"oms:{_local(solver.tag)}")
                continue
            step = _number(solver, "stepSize", file, "<oms:FixedStepMaster>")
            if step is not None:
                steps[f"oms:FixedStepMaster stepSize={solver.get('stepSize')}"] = step
    if extra:
        unread.append(f"{OMS_TYPE} on {owner} ({', '.join(extra)})")


def write_experiment(root: ET.Element, system: ET.Element, de: DefaultExperiment) -> None:
    """Write ``de`` into the ``ssd:SystemStructureDescription`` ``root`` being written, whose
    root ``ssd:System`` is ``system`` (its children already written: SSP 1.0 puts
    ``ssd:Annotations`` last): ``ssd:DefaultExperiment`` with the start and stop time, and the
    step size both as the OSP annotation and on ``system`` as the OpenModelica one."""
    de_el = ET.SubElement(root, "ssd:DefaultExperiment", {"startTime": repr(float(de.start_time))})
    if de.stop_time is not None:
        de_el.set("stopTime", repr(float(de.stop_time)))
    if de.step_size is None:
        return
    step = repr(float(de.step_size))
    osp = ET.SubElement(ET.SubElement(de_el, "ssd:Annotations"), "ssc:Annotation", {"type": OSP_TYPE})
    ET.SubElement(ET.SubElement(osp, "osp:Algorithm"), "osp:FixedStepAlgorithm", {"baseStepSize": step})
    root.set("xmlns:oms", OMS)
    oms = ET.SubElement(ET.SubElement(system, "ssd:Annotations"), "ssc:Annotation", {"type": OMS_TYPE})
    info = ET.SubElement(ET.SubElement(oms, "oms:Annotations"), "oms:SimulationInformation")
    # "oms-ma": OMSimulator's fixed-step master (the name its importer takes; empty is refused)
    ET.SubElement(info, "oms:FixedStepMaster", {"description": "oms-ma", "stepSize": step})
