"""The in-process closed loop (no FMI): the reference every co-simulation must reproduce.

At each communication point t_k = k h (k an integer, never accumulated):

1. the trajectory gives the reference at t_k;
2. the controller reads the plant state at t_k (through its sensor model) and
   the reference at t_k, and returns the torques to hold over [t_k, t_k+1];
3. the row for t_k is recorded (state and reference at t_k, the torques applied
   over [t_k, t_k+1), the controller's diagnostics);
4. the plant integrates [t_k, t_k+1] with RK4 (``substeps`` per step), torques
   and disturbance force held constant (zero-order hold).

The last row, at t_N, has the state and reference; the controller's columns are
empty there (no torque is applied after the stop time). This is the
Gauss-Seidel order of the co-simulation master (controller, then plant and
trajectory). ``algorithm="jacobi"`` instead gives the plant the torques computed
at the previous point (zero at t_0), which is what a Jacobi master (libcosim)
does; its rows then hold the controller's outputs as the plant saw them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rapm_cosim.common.errors import ParameterError, RapmError
from rapm_cosim.common.results import Results
from rapm_cosim.common.results_csv import CsvRecorder
from rapm_cosim.common.timegrid import communication_steps
from rapm_cosim.control.base import Controller
from rapm_cosim.fmu.column_units import column_units
from rapm_cosim.fmu.ports import PLANT_OUTPUTS, TORQUES, TRAJECTORY_OUTPUTS
from rapm_cosim.model.plant import Plant
from rapm_cosim.model.trajectory import ReferencePath


class SimulationError(RapmError):
    """A run stopped early; ``result`` holds everything up to the last good step (status ``failed``).

    Attributes:
        component: ``"plant"`` or ``"controller"``, the part that failed.
        time: the step's time t_k [s].
        reason: what the part raised (its message).
        result: the rows up to the failure.
    """

    def __init__(self, component: str, time: float, reason: str, result: Results) -> None:
        super().__init__(self.text(component, time, reason))
        self.component = component
        self.time = time
        self.reason = reason
        self.result = result

    @staticmethod
    def text(component: str, time: float, reason: str) -> str:
        """The message: ``plant failed at t = 0.123 s: ...``."""
        return f"{component} failed at t = {time:.6g} s: {reason}"


def result_columns(controller: Controller) -> list[str]:
    """The CSV header of a run with this controller."""
    return (["time"] + [f"trajectory.{n}" for n in TRAJECTORY_OUTPUTS] + [f"plant.{n}" for n in PLANT_OUTPUTS]
            + [f"controller.{n}" for n in TORQUES] + [f"controller.{n}" for n in controller.diagnostic_names])


#: rows collected before they are handed on as one block (``on_block``) and stored
_BLOCK_ROWS = 1000


class _Rows:
    """The rows of a run: streamed to the CSV one by one, handed on and kept in blocks."""

    def __init__(self, names: list[str], csv_path: Path | str | None, keep: bool,
                 on_block: Callable[[np.ndarray], None] | None) -> None:
        self.names = names
        self.csv = CsvRecorder(csv_path, names) if csv_path is not None else None
        self.keep = keep
        self.on_block = on_block
        self.kept: list[np.ndarray] = []
        self.pending: list[list[float]] = []
        self.count = 0

    def record(self, row: list[float]) -> None:
        self.pending.append(row)
        if self.csv is not None:
            self.csv.write(row)
        if len(self.pending) >= _BLOCK_ROWS:
            self.flush()

    def flush(self) -> None:
        if not self.pending:
            return
        block = np.array(self.pending, dtype=float).reshape(len(self.pending), len(self.names))
        self.pending = []
        self.count += len(block)
        if self.on_block is not None:
            self.on_block(block)
        self.kept = [*self.kept, block] if self.keep else [block[-1:]]

    def close(self) -> np.ndarray:
        """Flush, close the CSV, and return the rows kept."""
        self.flush()
        if self.csv is not None:
            self.csv.close()
        return np.concatenate(self.kept) if self.kept else np.empty((0, len(self.names)))


def run_closed_loop(controller: Controller, plant: Plant, path: ReferencePath, stop_time: float = 2 * math.pi,
                    h: float | None = None, csv_path: Path | str | None = None,
                    algorithm: str = "gauss-seidel",
                    progress: Callable[[float, float], None] | None = None, keep_rows: bool = True,
                    on_block: Callable[[np.ndarray], None] | None = None) -> Results:
    """Run the loop over [0, stop_time] with communication step h (default: the controller's period).

    Returns the :class:`~rapm_cosim.common.results.Results` (the units from the FMU
    interfaces); writes the rows to ``csv_path`` while running when given, and hands them
    to ``on_block`` in blocks (arrays, columns :func:`result_columns`). ``keep_rows=False``
    keeps only the last row in memory. Raises SimulationError (carrying the partial result)
    when the plant or the controller fails (e.g. the plant leaves the workspace).
    """
    h = controller.h if h is None else h
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise ParameterError("algorithm", algorithm, "'gauss-seidel' or 'jacobi'")
    n_steps = communication_steps(0.0, stop_time, h)
    names = result_columns(controller)
    rows = _Rows(names, csv_path, keep_rows, on_block)
    record = rows.record
    n_diag = len(controller.diagnostic_names)
    empty_ctrl = [math.nan] * (3 + n_diag)
    jacobi = algorithm == "jacobi"
    held = [0.0] * (3 + n_diag)  # Jacobi: the controller's outputs before it steps (initial: zeros)
    error: tuple[str, float, str] | None = None  # (component, t, reason)
    # progress and signal checks at least every 100 steps: a signal acts within a fraction of a
    # second however long the run (1 % of a 1e5 s run was 344 s)
    every = max(1, min(n_steps // 100, 100))
    try:
        for k in range(n_steps + 1):
            t = k * h
            ref = path.evaluate(t)
            qa, qb = plant.joint_angles()
            x, y, vx, vy = plant.state
            row = [t, *ref, x, y, vx, vy, *qa, *qb]
            if k == n_steps:
                record(row + (held if jacobi else empty_ctrl))
                break
            try:
                out = controller.step(t, x, y, vx, vy, *ref)
            except RapmError as exc:
                record(row + empty_ctrl)
                error = ("controller", t, str(exc))
                break
            d = out.diagnostics
            fresh = [*out.tau, *(d[n] for n in controller.diagnostic_names)]
            outputs = held if jacobi else fresh
            record(row + outputs)
            held = fresh
            try:
                plant.step(t, h, outputs[:3])
            except RapmError as exc:
                error = ("plant", t, str(exc))
                break
            if progress is not None and k % every == 0:
                progress(t, stop_time)
    finally:
        arr = rows.close()
    result = Results(arr[:, 0], {n: arr[:, i] for i, n in enumerate(names) if i}, column_units(names),
                     status="completed" if error is None else "failed",
                     error=None if error is None else SimulationError.text(*error),
                     end_time=float(arr[-1, 0]) if len(arr) else math.nan, rows=rows.count, algorithm=algorithm,
                     step_size=h, step_order=() if jacobi else ("controller", "trajectory", "plant"),
                     csv_path=Path(csv_path) if csv_path is not None else None)
    if error is not None:
        raise SimulationError(*error, result)
    return result
