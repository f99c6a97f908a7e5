"""A fixed-step FMI 2.0 co-simulation master on fmpy's ``FMU2Slave``.

:func:`run` instantiates every component of a system description, calls
``setupExperiment``, sets the parameters and start values (the system's bindings, then the
per-run overrides), calls ``enterInitializationMode`` (the inputs' values are set there),
propagates the initial outputs along the connections in initialization mode (in the step
order, repeated until nothing changes), calls ``exitInitializationMode``, reads back the
values it set (:func:`~rapm_cosim.master.initialization.ignored_values`: a warning, or a refusal with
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
fmi2LastSuccessfulTime is past t_k, the row there (:func:`~rapm_cosim.master.stepping._terminated`).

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
import re
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from rapm_cosim.common.results import Results
from rapm_cosim.master.bindings import open_instance
from rapm_cosim.master.errors import CosimError, CosimWarning
from rapm_cosim.master.failures import Failure
from rapm_cosim.master.initialization import _initialize, ignored_values
from rapm_cosim.master.instance_cache import InstanceCache
from rapm_cosim.master.instances import Instance, release_folders
from rapm_cosim.master.names import check_system_names
from rapm_cosim.master.plan import Plan, RunOptions, make_plan
from rapm_cosim.master.results import ResultRecorder
from rapm_cosim.master.ssp import Component, SystemDescription, read_system
from rapm_cosim.master.stepping import ProgressCallback, _loop

__all__ = ["check_system", "fmu_alone", "load_system", "planned", "run"]


log = logging.getLogger("rapm_cosim.master")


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
