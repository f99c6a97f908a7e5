"""FMU instances kept between runs of one process (:class:`InstanceCache`, ``fmi2Reset``), and
the opening of a new instance by the binding of its FMI version and interface
(:data:`OPEN_INSTANCE`, registered by :mod:`rapm_cosim.master.bindings`).
"""

from __future__ import annotations

from collections.abc import Callable

from rapm_cosim.master.instances import Instance
from rapm_cosim.master.log_dispatch import _LOG_SINKS
from rapm_cosim.master.plan import ComponentPlan

__all__ = ["OPEN_INSTANCE", "InstanceCache"]


#: the function that opens an instance of the binding of a plan's FMI version and interface,
#: registered by :mod:`rapm_cosim.master.bindings` when it is imported (the master's
#: :mod:`~rapm_cosim.master.cosim` imports it), so that this module does not import the bindings back
OPEN_INSTANCE: list[Callable[[ComponentPlan], Instance]] = []


def _open(plan: ComponentPlan) -> Instance:
    """A new instance of ``plan``'s FMU (:func:`rapm_cosim.master.bindings.open_instance`)."""
    if not OPEN_INSTANCE:
        raise RuntimeError("import rapm_cosim.master.bindings first")
    return OPEN_INSTANCE[0](plan)


class InstanceCache:
    """FMU instances kept between runs of one process (opt-in, ``run(..., keep=cache)``).

    An instance is keyed by its component name, FMU file and GUID. After a run that
    completed, :func:`run` terminates it and puts it back; the next run with the same key
    takes it with ``fmi2Reset`` (back to the instantiated state, start values restored)
    instead of extracting, loading and instantiating the FMU again. A run that failed frees
    its instances as usual. :meth:`close` frees every kept instance.
    """

    def __init__(self) -> None:
        self._kept: dict[tuple[str, str, str], Instance] = {}
        self.loads = 0
        self.resets = 0

    def take(self, plan: ComponentPlan) -> Instance:
        key = (plan.name, str(plan.fmu), str(plan.model_description.guid))
        inst = self._kept.pop(key, None)
        if inst is None:
            self.loads += 1
            return _open(plan)
        try:
            inst.reset()
        except Exception:
            inst.state = "error"
            inst.close()
            self.loads += 1
            return _open(plan)
        self.resets += 1
        inst.plan = plan
        inst.messages.clear()
        inst.state = "instantiated"
        _LOG_SINKS[inst.env] = inst
        inst.__dict__.pop("do_step", None)
        inst._prepare_buffers()
        return inst

    def put(self, inst: Instance) -> None:
        try:
            inst.fmu.terminate()
        except Exception:
            inst.close()
            return
        key = (inst.plan.name, str(inst.plan.fmu), str(inst.plan.model_description.guid))
        old = self._kept.pop(key, None)
        if old is not None:
            old.close()
        self._kept[key] = inst

    def close(self) -> None:
        for inst in self._kept.values():
            inst.state = "instantiated"  # terminated: free without a second fmi2Terminate
            inst.close()
        self._kept.clear()
