"""One in-process run of a named controller in a named scenario, with its files.

This is what ``rapm-cosim simulate`` does: build the rose trajectory, the
scenario's plant and the controller (with the scenario's sensor noise), run
:func:`rapm_cosim.sim.closed_loop.run_closed_loop`, then write ``results.csv``
(streamed while running) and ``metrics.json``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from rapm_cosim.common.units import write_units
from rapm_cosim.control.registry import make_controller
from rapm_cosim.fmu.column_units import column_units
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.plant import Plant
from rapm_cosim.model.trajectory import RoseCurve
from rapm_cosim.sim.closed_loop import LoopResult, SimulationError, result_columns, run_closed_loop
from rapm_cosim.sim.metrics import compute_metrics, write_metrics
from rapm_cosim.sim.scenarios import get_scenario


def simulate(controller: str = "rafsmsc", scenario: str = "nominal", stop_time: float = 2 * math.pi,
             h: float = 1e-3, substeps: int = 1, out_dir: Path | str | None = None,
             gains: Mapping[str, float | bool] | None = None, algorithm: str = "gauss-seidel",
             progress: Callable[[float, float], None] | None = None,
             overwrite: bool = False) -> tuple[LoopResult, dict]:
    """Run ``controller`` in ``scenario``; returns the result and its metrics.

    With ``out_dir``, writes ``out_dir/results.csv``, its units (``results.units.json``,
    :mod:`rapm_cosim.common.units`) and ``out_dir/metrics.json`` (``stop_time`` the requested
    stop time, ``last_time`` the last communication point reached); on failure all are still
    written (metrics of the partial run, with the error) before SimulationError propagates.
    ``out_dir`` is locked for the run and an earlier result in it is refused unless
    ``overwrite`` (:func:`rapm_cosim.common.files.prepare_output_dir`); a SIGINT/SIGTERM
    between steps leaves metrics.json with status ``interrupted``.
    """
    from rapm_cosim.common import interrupts
    from rapm_cosim.common.errors import Interrupted, ParameterError
    from rapm_cosim.common.files import count_rows, now_iso, prepare_output_dir

    sc = get_scenario(scenario)
    path = RoseCurve()
    ctrl = make_controller(controller, h=h, nominal=ManipulatorParams(), noise=sc.noise, gains=gains)
    plant = Plant(sc.plant, sc.initial_state(path), substeps=substeps, disturbance=sc.disturbance)
    if math.floor(stop_time / h * (1 + 1e-9)) < 2:
        raise ParameterError("--stop-time", stop_time, f"at least 2 steps of h = {h!r} s (a stop time >= {2 * h!r} s)")
    out = Path(out_dir) if out_dir is not None else None
    lock = prepare_output_dir(out, overwrite=overwrite, purpose="simulate") if out is not None else None
    info = {"controller": controller, "scenario": scenario, "stop_time": stop_time, "step": h,
            "substeps": substeps, "algorithm": algorithm, "runner": "in-process", "start_time": now_iso()}
    csv = out / "results.csv" if out else None
    if out is not None:
        write_units(out / "results.csv", column_units(result_columns(ctrl)))
    started = time.perf_counter()

    def finish(status: str, extra: dict) -> dict:
        metrics = {**info, "status": status, "completed": status == "completed", **extra,
                   "end_time": now_iso(), "rows": count_rows(csv) if csv else 0,
                   "elapsed": time.perf_counter() - started}
        if out is not None:
            write_metrics(out / "metrics.json", metrics)
        return metrics

    def tick(t: float, stop: float) -> None:
        interrupts.check()
        if progress is not None:
            progress(t, stop)

    try:
        if out is not None:
            write_metrics(out / "metrics.json", {**info, "status": "running", "completed": False})
        try:
            with interrupts.deferred():
                result = run_closed_loop(ctrl, plant, path, stop_time, h, csv_path=csv,
                                         algorithm=algorithm, progress=tick)
        except SimulationError as exc:
            finish("failed", {"error": str(exc), **_last_time(exc.result.columns),
                              **compute_metrics(exc.result.columns)})
            raise
        except Interrupted as exc:
            finish("interrupted", {"error": f"interrupted by signal {exc.signum}; the rows before it are kept"})
            raise
        return result, finish("completed", {**_last_time(result.columns), **compute_metrics(result.columns)})
    finally:
        if lock is not None:
            lock.release()


def _last_time(columns: Mapping[str, np.ndarray]) -> dict[str, float]:
    t = columns["time"]
    return {"last_time": float(t[-1]) if len(t) else math.nan}
