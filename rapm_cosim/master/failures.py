"""A failed FMI call of an instance: :func:`call` runs one lifecycle call and turns its
failure into :class:`Failure`, which carries the phase of the run it happened in
(:data:`~rapm_cosim.master.errors.PHASES`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rapm_cosim.master.calls import status_of
from rapm_cosim.master.instances import Instance

__all__ = ["Failure", "call"]


class Failure(Exception):
    """An FMI call of one instance failed (carries what :class:`~rapm_cosim.master.errors.CosimError`
    needs, its phase among them)."""

    def __init__(
        self, instance: Instance, function: str, status: str, detail: str,
        time: float | None = None, phase: str = "step",
    ) -> None:
        super().__init__(function)
        self.instance = instance
        self.function = function
        self.status = status
        self.detail = detail
        self.time = time  # None: during initialization (reported as the start time)
        self.phase = phase


def call(inst: Instance, phase: str, function: str, fn: Callable[..., Any], *args: Any) -> Any:
    """Run one lifecycle call of ``phase``, turning a failure into :class:`Failure`."""
    try:
        return fn(*args)
    except Exception as exc:
        name, status = status_of(exc)
        if name == "fmpy call":
            name = function
        raise Failure(inst, name, status, str(exc), phase=phase) from exc
