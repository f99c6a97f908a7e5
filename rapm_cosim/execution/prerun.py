"""What the co-simulation backend reads from the plan before the run, until the planner
answers it: the columns the torque metrics read (:func:`metric_sources`)."""

from __future__ import annotations

from typing import Any

#: the plant's torque inputs, and the metrics columns they stand for
_PLANT_TORQUES = {f"tau_a{i}": f"controller.tau_a{i}" for i in (1, 2, 3)}


def metric_sources(plan: Any) -> dict[str, tuple[str, float, float]]:
    """The columns the torque metrics read, from the plan's connections: what feeds
    ``plant.tau_a1..3`` (whatever the source's port names), with the conversion on the way
    (units, LinearTransformation), as :class:`StreamingMetrics` takes them."""
    plant = next((c for c in plan.components if c.name == "plant"), None)
    if plant is None:
        return {}
    names = {v.valueReference: v.name for v in plant.model_description.modelVariables if v.causality == "input"}
    # an unconnected torque input: only the plant's own column of it (if recorded) says what it got
    out: dict[str, tuple[str, float, float]] = {needed: (f"plant.{port}", 1.0, 0.0)
                                                for port, needed in _PLANT_TORQUES.items()}
    for link in plant.inputs:
        needed = _PLANT_TORQUES.get(names.get(link.value_reference, ""))
        if needed is not None:
            out[needed] = (plan.slots[link.source].column, link.factor, link.offset)
    return out
