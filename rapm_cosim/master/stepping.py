"""The stepping loop of a run (Gauss-Seidel or Jacobi, in Python or in blocks of the C loop,
:mod:`rapm_cosim.master.c_loop`): the rows it records, the final row at the stop time, a
failed step and an FMU's request to terminate (the rules are in :mod:`rapm_cosim.master.cosim`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from rapm_cosim.common import interrupts
from rapm_cosim.master.c_loop import CLoop, prepare_c_loop
from rapm_cosim.master.calls import Step, raise_call_status, status_of
from rapm_cosim.master.failures import Failure, call
from rapm_cosim.master.instances import Instance
from rapm_cosim.master.plan import Algorithm, Plan
from rapm_cosim.master.results import ResultRecorder

__all__ = ["ProgressCallback"]

log = logging.getLogger("rapm_cosim.master")

ProgressCallback = Callable[[float, float], None]


#: the steps the C loop takes between two returns to Python (its row buffer: this many rows)
_C_BLOCK = 512


def _c_steps(fast: CLoop, gauss_seidel: bool, t0: float, h: float, k0: int, k1: int, values: list[Any],
             recorder: ResultRecorder) -> tuple[float, Instance, list[Any], str, int] | None:
    """Steps k0 .. k1 - 1 through the C loop, their rows recorded; a failed call's (time,
    instance, row of its step, function, status), or None."""
    c0 = k0
    while c0 < k1:
        c1 = min(k1, c0 + _C_BLOCK)
        rows, failed, row = fast.steps(gauss_seidel, t0, h, c0, c1, values)
        recorder.add_block(rows)
        if failed is not None:
            k, position, function, status = failed
            return t0 + k * h, fast.order[position], row, function, status
        c0 += len(rows)
        if c0 < c1:  # a stop request (a signal) ended the block early: taken now, else stepped on
            fast.take_signal()
    return None


def _loop(
    plan: Plan,
    order: list[Instance],
    values: list[Any],
    recorder: ResultRecorder,
    progress: ProgressCallback | None,
) -> tuple[float, str | None]:
    """The stepping loop; returns the final time and, if an FMU asked to terminate, why.
    Raises :class:`~rapm_cosim.master.failures.Failure`."""
    t0, h, n_steps, t_stop = plan.start_time, plan.step_size, plan.n_steps, plan.stop_time
    every = plan.options.report_every
    gauss_seidel = plan.algorithm is Algorithm.GAUSS_SEIDEL
    # row positions (value index + 1) recorded after the step (Gauss-Seidel only): the
    # discrete feedthrough outputs, held over [t_k, t_k+1)
    after = [s.index for s in plan.slots if s.read_after_step] if gauss_seidel else []
    record = recorder.add
    # the continuous feedthrough values are read into the row after the inputs are set
    steppers = [(inst, inst.set_inputs, inst.do_step, inst.get_outputs, inst.get_at_inputs) for inst in order]
    readers = [(inst, get_now) for inst, _, _, _, get_now in steppers if get_now is not None]
    # Gauss-Seidel: row t_k holds values of t_k only. A component's continuous feedthrough
    # values are read with its inputs taken from the row as it stands when the component's
    # turn comes (the states of t_k, the feedthrough values of t_k of the components before
    # it, their discrete values held from t_k; an algebraic loop is broken with the values
    # read after the step to t_k), then its step gets its inputs as before (``values``)
    held_after = set(after)
    gs_steps = [(inst, set_inputs, do_step, get_outputs, get_now,
                 [s.index for s in inst.plan.slots if s.index in held_after])
                for inst, set_inputs, do_step, get_outputs, get_now in steppers]
    inst: Instance | None = None
    t = t0
    row: list[Any] = []
    fast = prepare_c_loop(order, len(values), after, min(every, _C_BLOCK))
    take_signal = interrupts.check  # the Python loop's: a signal is raised after the step it came in
    for k0 in range(0, n_steps, every):
        k1 = min(n_steps, k0 + every)
        # the C loop's rows are stored and written here, outside the handling of the FMUs'
        # failures (a full disk is not a component's failure: it is raised as it is)
        failed = _c_steps(fast, gauss_seidel, t0, h, k0, k1, values, recorder) if fast is not None else None
        try:
            if failed is not None:  # raised as the Python loop raises it
                t, inst, row, function, status = failed
                raise_call_status(function, status)
            if fast is None:
                for k in range(k0, k1):
                    t = t0 + k * h
                    row = [t, *values]  # values at t_k, before any component steps
                    if gauss_seidel:
                        for inst, set_inputs, do_step, get_outputs, get_now, held in gs_steps:  # (inst names the failing component)
                            if get_now is not None:  # its row values: its inputs from the row
                                inst.set_inputs(row[1:])
                                get_now(row)
                            set_inputs(values)
                            do_step(t, h)
                            get_outputs(values)
                            for i in held:
                                row[i + 1] = values[i]
                    else:
                        for inst, set_inputs, _, _, _ in steppers:  # noqa: B007
                            set_inputs(values)
                        for inst, get_now in readers:  # noqa: B007
                            get_now(row)
                        for inst, _, do_step, _, _ in steppers:  # noqa: B007
                            do_step(t, h)
                        for inst, _, _, get_outputs, _ in steppers:  # noqa: B007
                            get_outputs(values)
                    record(row)
                    take_signal()
        except Exception as exc:
            assert inst is not None
            return _step_failed(exc, plan, order, inst, values, row, recorder, t)
        recorder.flush()
        if progress is not None:
            progress(t0 + k1 * h, t_stop)
    t_end = t0 + n_steps * h
    _final_row(t_end, values, readers, recorder, after, gauss_seidel)
    return t_end, None


def _step_failed(exc: Exception, plan: Plan, order: list[Instance], inst: Instance, values: list[Any],
                 row: list[Any], recorder: ResultRecorder, t: float) -> tuple[float, str | None]:
    """A call of ``inst``'s in the step from ``t`` raised ``exc``: the end of a run the FMU
    asked to terminate (:func:`_terminated`), or :class:`Failure` raised."""
    function, status = status_of(exc)
    if inst.is_terminate_request(function, status):
        return _terminated(plan, order, inst, values, row, recorder)
    recorder.flush()  # the rows of the steps that completed
    if function == "fmpy call":
        function = inst.step_name(Step.DO_STEP)
    detail = str(exc) if status in ("exception", "refused") else ""
    raise Failure(inst, function, status, detail, time=t, phase="step") from exc


def _final_row(t_end: float, values: list[Any], readers: list[tuple[Instance, Any]],
               recorder: ResultRecorder, after: list[int], gauss_seidel: bool) -> None:
    """Record the row at t_N: every value known there; the continuous feedthrough values
    read after the inputs of t_N are set (Gauss-Seidel: from the row, as at every t_k)."""
    final = [t_end, *values]
    inst: Instance | None = None
    try:
        for inst, get_now in readers:
            inst.set_inputs(final[1:] if gauss_seidel else values)
            get_now(final)
    except Exception as exc:
        recorder.flush()
        function, status = status_of(exc)
        assert inst is not None
        raise Failure(inst, inst.step_name(Step.FINAL_VALUES) if function == "fmpy call"
                      else function, status, str(exc) if status in ("exception", "refused") else "",
                      time=t_end, phase="step") from exc
    recorder.add(final, missing=[i + 1 for i in after])
    recorder.flush()


def _terminated(plan: Plan, order: list[Instance], inst: Instance, values: list[Any], row: list[Any],
                recorder: ResultRecorder) -> tuple[float, str | None]:
    """An FMU asked to end the run in its step from t_k (``row``): record the row at t_k as
    far as it is known and, if the FMU reached a later time (``fmi2LastSuccessfulTime``), the
    row there; returns that time and the reason."""
    t = float(row[0])
    h = plan.step_size
    gauss_seidel = plan.algorithm is Algorithm.GAUSS_SEIDEL
    inst.state = "discard"
    stepped = order[: order.index(inst)]  # the components whose step from t_k completed
    if not gauss_seidel:
        for other in stepped:
            call(other, "step", other.step_name(Step.GET_OUTPUTS), other.get_outputs, values)
    done = {s.index for other in stepped for s in other.plan.slots}
    own = {s.index for s in inst.plan.slots}
    reached = inst.last_successful_time()
    progressed = reached is not None and t < reached <= t + h * (1 + 1e-9)
    if progressed:
        # the terminating FMU's values where it stopped (FMI 2.0 allows fmi2GetXxx after the discard)
        call(inst, "step", inst.step_name(Step.GET_OUTPUTS_AT_LAST), inst.get_outputs, values)
    missing: list[int] = []
    if gauss_seidel:
        stepped_from_tk = done | own if progressed else done
        for s in plan.slots:
            if s.read_after_step and s.index in stepped_from_tk:
                row[s.index + 1] = values[s.index]
            elif s.read_after_step or (s.read_at_inputs and s.index not in done | own):
                missing.append(s.index + 1)
    recorder.add(row, missing=missing)
    end = t
    if progressed:
        assert reached is not None
        # the others' values are known there only if it is t_k+1 and they stepped to it; a
        # discrete feedthrough value held from there on is not (Gauss-Seidel, as at t_N)
        known = own | done if math.isclose(reached, t + h, rel_tol=1e-12, abs_tol=1e-12 * h) else own
        recorder.add([reached, *values], missing=[s.index + 1 for s in plan.slots
                                                  if s.index not in known or (gauss_seidel and s.read_after_step)])
        end = reached
    recorder.flush()
    reason = (f"component {inst.name!r} asked to end the run at t = {end!r} s "
              f"({inst.termination_note(t, reached)}): {inst.failure_text()}")
    log.info("%s", reason)
    return end, reason
