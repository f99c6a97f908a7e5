"""Which instance binding runs a component: by the FMI version of its FMU and the interface
the plan chose for it (``ComponentPlan.kind``: ``CoSimulation`` or ``ModelExchange``).

=========  ============================================  ==================================================
FMI        co-simulation                                 model exchange (integrated by the master)
=========  ============================================  ==================================================
1.0        :class:`~rapm_cosim.master.instances1.Instance1`  :class:`~rapm_cosim.master.ModelExchange1`
2.0        :class:`~rapm_cosim.master.instances.Instance`    :class:`~rapm_cosim.master.ModelExchange2`
3.0        :class:`~rapm_cosim.master.instances3.Instance3`  :class:`~rapm_cosim.master.ModelExchange3`
=========  ============================================  ==================================================
"""

from __future__ import annotations

from rapm_cosim.master.instance_cache import OPEN_INSTANCE
from rapm_cosim.master.instances import Instance
from rapm_cosim.master.instances1 import Instance1
from rapm_cosim.master.instances3 import Instance3
from rapm_cosim.master.model_exchange import ModelExchange1, ModelExchange2, ModelExchange3
from rapm_cosim.master.plan import ComponentPlan

__all__ = ["open_instance"]


def open_instance(plan: ComponentPlan) -> Instance:
    """A new instance of ``plan``'s FMU, of the binding of its FMI version and interface."""
    version = str(plan.model_description.fmiVersion)
    if plan.kind == "ModelExchange":
        if version.startswith("3."):
            return ModelExchange3(plan)
        if version == "1.0":
            return ModelExchange1(plan)
        return ModelExchange2(plan)
    if version.startswith("3."):
        return Instance3(plan)
    if version == "1.0":
        return Instance1(plan)
    return Instance(plan)


OPEN_INSTANCE[:] = [open_instance]
