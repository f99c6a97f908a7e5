"""One run of a :class:`~rapm_cosim.execution.spec.RunSpec`, on one of two backends: what
``rapm-cosim run``, ``simulate``, ``paper``, ``compare`` and every study batch do.

- ``cosim``: the fmpy master (:func:`rapm_cosim.master.planned`, :func:`rapm_cosim.master.run`)
  runs the system with the resolved parameters as overrides; the metrics are computed as
  the rows stream by (the torques read from what feeds the plant's inputs).
- ``inprocess``: the closed loop (:func:`rapm_cosim.sim.closed_loop.run_closed_loop`) with
  the controller, plant and reference built from the resolved parameters
  (:mod:`rapm_cosim.fmu.objects`).

With ``files="run"`` (the default) the run's folder is a
:class:`~rapm_cosim.sim.run_folder.RunFolder`: locked, ``results.csv`` streamed,
``results.units.json`` and ``metrics.json`` (the outcome's :meth:`~Outcome.to_json`), a
signal between steps leaves status ``interrupted`` and propagates. With ``files="csv"`` only
``out/results.csv`` is written (a study's kept rows), no signal is deferred and the master's
warnings are issued as they come (the batch shows them), not collected. A run that
fails after it started is an :class:`~rapm_cosim.execution.outcome.Outcome` of status ``failed``
whose error record holds the failing component, phase, time and function; a run that cannot
start raises (:class:`~rapm_cosim.common.errors.ParameterError`,
:class:`~rapm_cosim.master.SystemValidationError`,
:class:`~rapm_cosim.common.errors.StartError`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rapm_cosim.execution.outcome import ErrorRecord, Outcome, Provenance
from rapm_cosim.execution.spec import RunSpec, resolve_parameters

__all__ = ["COSIM_RUNNER", "INPROCESS_RUNNER", "execute"]

log = logging.getLogger(__name__)

#: the ``runner`` each backend names in ``metrics.json``
COSIM_RUNNER = "co-simulation (fmpy master)"
INPROCESS_RUNNER = "in-process"


def execute(spec: RunSpec) -> Outcome:
    """Run ``spec`` on its backend; the :class:`~rapm_cosim.execution.outcome.Outcome`."""
    if spec.backend == "inprocess":
        return _inprocess(spec)
    return _cosim(spec)


def _csv(spec: RunSpec) -> Path | None:
    out = spec.options.out
    if out is None:
        return None
    Path(out).mkdir(parents=True, exist_ok=True)
    return Path(out) / "results.csv"


# ---------------------------------------------------------------------- in process
def _inprocess(spec: RunSpec) -> Outcome:
    from rapm_cosim.common.errors import ParameterError
    from rapm_cosim.fmu import objects
    from rapm_cosim.fmu.column_units import column_units
    from rapm_cosim.fmu.interface import STOP_TIME
    from rapm_cosim.sim.closed_loop import SimulationError, result_columns, run_closed_loop
    from rapm_cosim.sim.metrics import StreamingMetrics, compute_metrics
    from rapm_cosim.sim.run_folder import RowsSeen, RunFolder

    opts = spec.options
    resolved = resolve_parameters(spec)
    controller = str(spec.controller)
    ctrl_values = resolved.component("controller")
    path = objects.trajectory(resolved.component("trajectory"))
    ctrl = objects.controller(controller, ctrl_values)
    plant = objects.plant(resolved.component("plant"))
    h = float(ctrl_values["h"])
    stop_time = opts.stop_time if opts.stop_time is not None else STOP_TIME
    if math.floor(stop_time / h * (1 + 1e-9)) < 2:
        raise ParameterError("stop_time", stop_time, f"at least 2 steps of h = {h!r} s (a stop time >= {2 * h!r} s)")
    provenance = Provenance(system=spec.name, scenario=spec.scenario, backend="inprocess", runner=INPROCESS_RUNNER,
                            algorithm=opts.algorithm, stop_time=stop_time,
                            substeps=int(resolved.component("plant")["substeps"]), params=dict(spec.parameters))

    def loop(csv_path: Path | None, progress: Any, on_block: Any) -> tuple[Any, ErrorRecord | None]:
        try:
            result = run_closed_loop(ctrl, plant, path, stop_time, h, csv_path=csv_path, algorithm=opts.algorithm,
                                     progress=progress, keep_rows=opts.keep_rows, on_block=on_block)
        except SimulationError as exc:
            return exc.result, ErrorRecord.from_simulation(exc)
        return result, None

    names = result_columns(ctrl)
    if opts.files == "csv":
        result, error = loop(_csv(spec), opts.progress, None)
        metrics = compute_metrics(result.as_dict()) if len(result) > 1 else None
        return Outcome(result.status, provenance, error=error, metrics=metrics, results=result,
                       out_dir=opts.out)
    streamed = StreamingMetrics(names)
    seen = RowsSeen()

    def on_block(block: Any) -> None:
        streamed.add(block)
        seen.add(block)

    info = {**provenance.to_json(), "step": h}
    with RunFolder(opts.out, info, overwrite=opts.overwrite, purpose="simulate", progress=opts.progress) as folder:
        folder.partial = lambda: (streamed.result(), seen.facts())
        folder.write_units(column_units(names))
        result, error = loop(folder.csv_path, folder.tick, on_block)
        # the exact metrics of the rows in memory; past its exact window the streamed ones
        metrics = compute_metrics(result.as_dict()) if opts.keep_rows else streamed.result()
        doc = folder.finish(result.status, metrics=metrics, **_error_fields(error), rows=result.rows,
                            last_time=result.end_time)
    return Outcome.from_json(doc, results=result, out_dir=opts.out)


def _error_fields(error: ErrorRecord | None) -> dict[str, Any]:
    """``error`` and the record's fields for :meth:`RunFolder.finish` (nothing without an error)."""
    return {} if error is None else error.to_json()


# ---------------------------------------------------------------------- co-simulation
def _cosim(spec: RunSpec) -> Outcome:
    from rapm_cosim.common import interrupts
    from rapm_cosim.common.errors import StartError
    from rapm_cosim.fmu.components import COMPONENT_CHECKS
    from rapm_cosim.master import CosimError, CosimWarning, RunOptions, planned
    from rapm_cosim.master import run as run_plan
    from rapm_cosim.sim.metrics import StreamingMetrics
    from rapm_cosim.sim.run_folder import RowsSeen, RunFolder

    opts = spec.options
    resolved = resolve_parameters(spec)
    swaps = dict(opts.fmus)
    options = RunOptions(step_size=opts.step, stop_time=opts.stop_time, algorithm=opts.algorithm,
                         parameters=dict(resolved.overrides), fmus=swaps, skip_unknown_parameters=bool(swaps),
                         refuse_ignored_values=opts.refuse_ignored_values, strict=opts.strict, solver=opts.solver,
                         tolerance=opts.tolerance, component_checks=COMPONENT_CHECKS)
    csv_only = opts.files == "csv"  # a study's run: its warnings go where the batch shows them
    with contextlib.nullcontext([]) if csv_only else warnings.catch_warnings(record=True) as caught:
        if not csv_only:
            warnings.simplefilter("always", CosimWarning)
        with planned(spec.system, options) as plan:  # the one validation, before the folder is touched
            sources = plan.fmu_sources()
            provenance = Provenance(system=spec.name, scenario=spec.scenario, backend="cosim", runner=COSIM_RUNNER,
                                    algorithm=opts.algorithm, stop_time=plan.stop_time, fmus=sources,
                                    swapped={c: sources.get(c, p) for c, p in swaps.items()})
            if csv_only:
                try:
                    result = run_plan(plan, csv_path=_csv(spec), progress=opts.progress, keep=opts.instances,
                                      keep_rows=opts.keep_rows)
                except CosimError as exc:
                    return Outcome("failed", provenance, error=ErrorRecord.from_cosim(exc), results=exc.result,
                                   out_dir=opts.out)
                return Outcome(result.status, provenance, results=result, out_dir=opts.out)
            streamed = StreamingMetrics(["time", *plan.columns], sources=metric_sources(plan))
            seen = RowsSeen()

            def on_block(block: Any) -> None:  # metrics as the rows stream by: memory stays bounded
                streamed.add(block)
                seen.add(block)

            with RunFolder(opts.out, provenance.to_json(), overwrite=opts.overwrite, purpose="run",
                           progress=opts.progress) as folder:
                if folder.stale:
                    log.warning("took over the lock of %s left by %s", opts.out, folder.stale)
                folder.partial = lambda: (streamed.result(), {**seen.facts(), **_partial(streamed)})
                folder.write_units(plan.column_units())
                try:
                    result = run_plan(plan, csv_path=folder.csv_path, progress=folder.tick, keep=opts.instances,
                                      keep_rows=opts.keep_rows, on_block=on_block)
                except CosimError as exc:
                    interrupts.check()  # a signal that made an FMU fail is reported as the signal
                    error = ErrorRecord.from_cosim(exc)
                    if exc.phase in ("instantiate", "initialise") and exc.status != "refused":
                        folder.discard()  # nothing ran: nothing is left behind
                        raise StartError(exc.component, f"{error} (the run did not start)") from None
                    doc = folder.finish("failed", metrics=streamed.result(), **error.to_json(), **seen.facts(),
                                        warnings=_warnings(caught), **_partial(streamed))
                    result = exc.result.with_outcome(error=str(error))
                else:
                    done: dict[str, Any] = {"step": result.step_size, "step_order": list(result.step_order),
                                            "rows": result.rows, "last_time": result.end_time}
                    if result.terminated:
                        done.update(terminated_at=result.end_time, termination_reason=result.reason)
                    done["warnings"] = _warnings(caught)
                    doc = folder.finish(result.status, metrics=streamed.result(), **done, **_partial(streamed))
    return Outcome.from_json(doc, results=result, out_dir=opts.out)


#: the plant's torque inputs, and the metrics columns they stand for
_PLANT_TORQUES = {f"tau_a{i}": f"controller.tau_a{i}" for i in (1, 2, 3)}


def metric_sources(plan: Any) -> dict[str, tuple[str, float, float]]:
    """The columns the torque metrics read, from the plan's connections: what feeds
    ``plant.tau_a1..3`` (whatever the source's port names), with the conversion on the way
    (units, LinearTransformation), as :class:`StreamingMetrics` takes them."""
    if not any(c.name == "plant" for c in plan.components):
        return {}
    # an unconnected torque input: only the plant's own column of it (if recorded) says what it got
    return {needed: plan.source_of("plant", port) or (f"plant.{port}", 1.0, 0.0)
            for port, needed in _PLANT_TORQUES.items()}


def _warnings(caught: Sequence[warnings.WarningMessage]) -> list[str]:
    """The warnings caught so far, each once, in their order."""
    return list(dict.fromkeys(str(w.message) for w in caught))


def _partial(streamed: Any) -> dict[str, Any]:
    """The metrics that can be computed and ``metrics_missing`` when some cannot (else nothing:
    the full :class:`Metrics` are written)."""
    return streamed.available() if streamed.missing else {}
