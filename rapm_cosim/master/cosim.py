"""A fixed-step FMI 2.0 co-simulation master on fmpy's ``FMU2Slave``.

:func:`run` instantiates every component of a system description, calls
``setupExperiment``, sets the parameters and start values (the system's bindings, then the
per-run overrides), calls ``enterInitializationMode`` (the inputs' values are set there),
propagates the initial outputs along the connections in initialization mode (in the step
order, repeated until nothing changes), calls ``exitInitializationMode``, reads back the
values it set (:func:`ignored_values`: a warning, or a refusal with
``RunOptions.refuse_ignored_values``), and then steps all components from the
communication points t_k = t0 + k h (k an integer step counter) up to t_N = stop time. The
order is fmpy's and libcosim's (docs/cosimulation.md, "Initialization").

Algorithms (``RunOptions.algorithm``):

* **Gauss-Seidel** (default): components step one after the other in the order derived
  from the connections and the FMUs' declared output dependencies
  (:func:`rapm_cosim.master.dependencies.gauss_seidel_order`); each one, in turn, gets its inputs
  from the current values of its sources, steps [t_k, t_k + h] and has its outputs read.
  With a sampled feedthrough controller C, a plant P whose outputs are its state and a
  reference T, the order is C, T, P: at t_k, C reads the state and the reference valued at
  t_k, and P integrates [t_k, t_k+1] with the torques C computed from them.
* **Jacobi**: every component gets its inputs from the outputs valued at t_k, then all
  step, then all outputs are read (what libcosim's fixed-step algorithm does): a consumer
  of a feedthrough output sees it one step late.

Each step of the loop is four named calls per component (``set_inputs``, ``do_step``,
``get_outputs``) and one ``record`` per communication point. Value references and ctypes
buffers are prepared once; each component costs one ``fmi2SetReal``, one ``fmi2DoStep``
and one ``fmi2GetReal`` per step (plus one per other type used).

Results: row k of the CSV (and of the :class:`~rapm_cosim.common.results.Results`) holds
t_k and the values valued at t_k (docs/cosimulation.md, "What row t_k holds"). An output
that depends on no input (a state) is recorded as read before its component steps from t_k.
A ``continuous`` output with direct feedthrough is read after its component's inputs of t_k
are set and before any component steps from t_k (:meth:`~rapm_cosim.master.plan.Slot.read_at_inputs`),
in both algorithms; in Gauss-Seidel those inputs come from the row itself, in the step order
(so a broken algebraic loop is recorded with values of t_k only), in Jacobi from the values
read after the previous step (so is a ``discrete`` output without a ``dependencies``
attribute). A ``discrete`` output whose declared dependencies name an input (a sampled
controller's, computed in its step; :meth:`~rapm_cosim.master.plan.Slot.read_after_step`) is, in Gauss-Seidel, recorded as read after its component stepped from t_k
(the value held over [t_k, t_k+1)); it does not exist at t_N, so the final row leaves it
empty (NaN in the arrays); in Jacobi it is recorded as read before the step. The final row
holds every other value at t_N (the continuous feedthrough outputs read after the inputs of
t_N are set). Extra recorded variables follow their component's feedthrough.

Terminate requests: an FMU whose step from t_k returns discard with fmi2Terminated ends
the run; the row at t_k is recorded as far as it is known and, when its
fmi2LastSuccessfulTime is past t_k, the row there (:func:`_terminated`).

Failure: an FMI call returning discard, error or fatal, or an exception in fmpy, stops
the run; the CSV keeps every row up to t_{k-1} (the rows before the failing step at t_k)
and is closed, every instance that can be is terminated and freed (an instance that
returned fatal is not called again, as FMI 2.0 requires), and a
:class:`~rapm_cosim.master.errors.CosimError` names the component, t_k and the FMU's log
messages (the FMUs are instantiated with logging on; their messages also go to the
``rapm_cosim.master.fmu`` logger).

Python FMUs (pythonfmu) insert their ``resources`` directory into ``sys.path`` and import
their slave module into ``sys.modules``; after a run the master removes the entries that
point into its temporary directory, so that the next run imports its FMUs afresh.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import re
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common import interrupts
from rapm_cosim.common.results import Results
from rapm_cosim.master.bindings import open_instance
from rapm_cosim.master.c_loop import CLoop, prepare_c_loop
from rapm_cosim.master.errors import CosimError, CosimWarning
from rapm_cosim.master.instances import (
    Failure,
    Instance,
    InstanceCache,
    Step,
    call,
    raise_call_status,
    release_folders,
    status_of,
)
from rapm_cosim.master.names import check_system_names
from rapm_cosim.master.plan import Algorithm, Plan, RunOptions, make_plan
from rapm_cosim.master.results import ResultRecorder
from rapm_cosim.master.ssp import Component, SystemDescription, read_system

__all__ = ["InstanceCache", "check_system", "fmu_alone", "load_system", "planned", "run"]

log = logging.getLogger("rapm_cosim.master")

ProgressCallback = Callable[[float, float], None]


# ------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------


def fmu_alone(fmu: str | Path) -> SystemDescription:
    """The system of one FMU alone: one component named after the file's stem (characters
    other than letters, digits and ``_`` replaced by ``_``), no connection, no binding; the run
    takes the FMU's DefaultExperiment, its inputs keep their start values and every output is
    recorded."""
    path = Path(fmu)
    name = re.sub(r"\W", "_", path.stem, flags=re.ASCII) or "fmu"
    if name[0].isdigit():
        name = f"_{name}"
    return SystemDescription(name, (Component(name, str(path.resolve())),))


def load_system(path: str | Path, collect: bool = False) -> SystemDescription:
    """The system of ``path``: an ``.ssd`` or ``.ssp`` (:func:`~rapm_cosim.master.ssp.read_system`,
    ``collect`` passed on), or an ``.fmu`` alone (:func:`fmu_alone`)."""
    if Path(path).suffix.lower() == ".fmu":
        return fmu_alone(path)
    return read_system(path, collect=collect)


def check_system(
    system: SystemDescription | str | Path, options: RunOptions | None = None
) -> Plan:
    """Validate a system against its FMUs without running it (the plan's work folder is
    gone when this returns: to run the plan, use :func:`planned`).

    Raises :class:`~rapm_cosim.master.errors.SystemValidationError` listing every problem;
    warnings are issued as :class:`~rapm_cosim.master.errors.CosimWarning`.
    """
    with planned(system, options) as plan:
        return plan


@contextlib.contextmanager
def planned(
    system: SystemDescription | str | Path, options: RunOptions | None = None
) -> Iterator[Plan]:
    """The validated plan of one run, made once: pass it to :func:`run` (and read the run's
    facts from it: :meth:`Plan.column_units`, :meth:`Plan.fmu_sources`, its times).

    The FMUs inside an ``.ssp`` are extracted into a work folder that lives as long as the
    block. Raises :class:`~rapm_cosim.master.errors.SystemValidationError` listing every
    problem; warnings are issued as :class:`~rapm_cosim.master.errors.CosimWarning`.
    """
    if not isinstance(system, SystemDescription):
        system = load_system(system, collect=True)  # its problems in the planner's report
    check_system_names(system)  # a system built in code: the reader's rule for names
    options = options or RunOptions()
    work = Path(tempfile.mkdtemp(prefix="rapm_cosim_"))
    try:
        plan = make_plan(system, options, work)
        yield plan
    finally:
        # ``work`` only holds the FMUs taken out of an .ssp: their extractions (and the
        # Python modules loaded from them) are in master.extraction's folders, released
        # with the instances, so nothing here needs forgetting (a scan of sys.modules for
        # this folder cost 14 ms per run: cProfile of benchmarks/bench_studies.py's FMU runs).
        shutil.rmtree(work, ignore_errors=True)


def run(
    system: SystemDescription | str | Path | Plan,
    options: RunOptions | None = None,
    *,
    csv_path: str | Path | None = None,
    progress: ProgressCallback | None = None,
    keep: InstanceCache | None = None,
    keep_rows: bool = True,
    on_block: Callable[[Any], None] | None = None,
) -> Results:
    """Run a co-simulation of ``system``: a :class:`Plan` from :func:`planned` (validated
    already), or a description or ``.ssd``/``.ssp`` path (planned here).

    Parameters:
        system: the system or its plan.
        options: step size, stop time, algorithm (Gauss-Seidel by default, or Jacobi),
            parameter overrides, FMU overrides, extra recorded variables... (ignored with a
            plan, which holds its options).
        csv_path: where to stream the results (None: keep them in memory only).
        progress: called as ``progress(t, stop_time)`` every ``options.report_every`` steps.
        keep: optional :class:`InstanceCache`: instances are taken from it (``fmi2Reset``) and
            put back after a run that completed, instead of being loaded and freed every run.
        keep_rows: False: do not keep the rows in memory (only the CSV and ``on_block`` get
            them; the result holds the last row), so memory does not grow with the run.
        on_block: called with each block of rows (numpy array, columns ``time``, ...) as it
            is written.

    Returns:
        The :class:`~rapm_cosim.common.results.Results` (status ``completed`` or
        ``terminated``), with the column units and the FMUs of the plan.

    Raises:
        SystemValidationError: before running, listing every problem found.
        CosimError: an FMU failed (``phase`` says when); the CSV holds the rows before the
            failing step and ``result`` the same rows in memory (status ``failed``).
    """
    path = None if csv_path is None else Path(csv_path)
    if isinstance(system, Plan):
        return _execute(system, path, progress, keep, keep_rows, on_block)
    with planned(system, options) as plan:
        return _execute(plan, path, progress, keep, keep_rows, on_block)


def _execute(
    plan: Plan,
    csv_path: Path | None,
    progress: ProgressCallback | None,
    keep: InstanceCache | None = None,
    keep_rows: bool = True,
    on_block: Callable[[Any], None] | None = None,
) -> Results:
    by_name: dict[str, Instance] = {}
    completed = False
    recorder = ResultRecorder(plan.columns, plan.n_steps + 1, csv_path,
                              types=[s.type for s in plan.slots], keep=keep_rows, on_block=on_block)
    t0, h = plan.start_time, plan.step_size
    facts: dict[str, Any] = {"algorithm": plan.algorithm.value, "step_order": tuple(plan.order), "step_size": h,
             "warnings": tuple(dict.fromkeys(plan.warnings)), "fmus": plan.fmu_sources()}
    units = plan.column_units()
    current = t0
    try:
        try:
            for cp in plan.components:
                by_name[cp.name] = keep.take(cp) if keep is not None else open_instance(cp)
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
                raise  # the disk is full, not the component's fault
            raise CosimError(cp.name, t0, "loading the FMU", "exception", str(exc), phase="instantiate") from exc
        except Exception as exc:
            raise CosimError(cp.name, t0, "loading the FMU", "exception", str(exc), phase="instantiate") from exc
        instances = [by_name[n] for n in (c.name for c in plan.components)]
        order = [by_name[n] for n in plan.order]
        values: list[Any] = ["" if s.type == "String" else 0.0 for s in plan.slots]
        reason: str | None = None
        try:
            # the FMUs' stop time: where the last step ends, t_N-1 + h, which the grid's rounding
            # can put a few ulps past the stop time (19.990000000000002 + 0.01 > 20)
            t_last = t0 + (plan.n_steps - 1) * plan.step_size + plan.step_size
            _initialize(instances, order, values, t0, max(plan.stop_time, t_last))
            found = {inst.name: ignored_values(inst) for inst in instances}
            ignored = [w for ws in found.values() for w in ws]
            if ignored and plan.options.refuse_ignored_values:
                recorder.close()
                err = CosimError(next(n for n, ws in found.items() if ws), t0, "the read-back of the values set", "refused",
                                 "; ".join(ignored) + " (refused: refuse_ignored_values; the run did not start)",
                                 phase="initialise")
                err.result = recorder.result(units, status="failed", error=str(err), end_time=t0,
                                             **{**facts, "warnings": (*facts["warnings"], *ignored)})
                raise err
            for w in ignored:
                warnings.warn(w, CosimWarning, stacklevel=3)
            facts["warnings"] = tuple(dict.fromkeys((*facts["warnings"], *ignored)))
            current, reason = _loop(plan, order, values, recorder, progress)
        except Failure as f:
            if f.instance.state in ("instantiated", "ok"):
                f.instance.state = {"fatal": "fatal", "discard": "discard"}.get(f.status, "error")
            recorder.close()
            message = f.instance.failure_text()
            if f.status == "refused":  # the master's refusal (no FMU call failed): its reason alone
                message = f.detail
            elif f.status == "exception" and f.detail:
                message = f"{f.detail} | {message}"
            when = t0 if f.time is None else f.time
            err = CosimError(f.instance.name, when, f.function, f.status, message, phase=f.phase)
            last = float(recorder.data[min(recorder.n_rows, len(recorder.data)) - 1, 0]) if recorder.n_rows else t0
            err.result = recorder.result(units, status="failed", error=str(err), end_time=last, **facts)
            raise err from f
        recorder.close()
        log.debug("run of %r finished at t = %r", plan.system.name, current)
        completed = True
        return recorder.result(units, status="terminated" if reason is not None else "completed",
                               end_time=current, reason=reason, **facts)
    finally:
        recorder.close()
        freed = []
        for inst in reversed(list(by_name.values())):
            if keep is not None and completed:
                keep.put(inst)
            else:
                inst.close(release=False)
                freed.append(inst)
        release_folders(freed)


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
    Raises :class:`~rapm_cosim.master.instances.Failure`."""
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
