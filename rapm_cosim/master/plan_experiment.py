"""The planner's experiment phase: start, stop and step of the run, its time grid, and
the integration of each model-exchange component."""

from __future__ import annotations

import math

from rapm_cosim.common.timegrid import communication_steps
from rapm_cosim.master.plan_state import PlannerState
from rapm_cosim.master.plan_types import DEFAULT_TOLERANCE, SOLVERS, Integration


class ExperimentPhase(PlannerState):
    """Phase 6 of the planner."""

    # ---- phase 6: experiment
    def experiment(self) -> None:
        """Start, stop and step: the run's options, else the system's DefaultExperiment, else
        the FMUs' own (when they agree); every problem with them noted."""
        start = self._experiment_value(self.options.start_time, "start_time", "startTime", 0.0)
        stop = self._experiment_value(self.options.stop_time, "stop_time", "stopTime")
        step = self._experiment_value(self.options.step_size, "step_size", "stepSize")
        assert start is not None
        step_ok = stop_ok = False
        if step is None:
            if "stepSize" not in self._experiment_conflict:
                self.problems.append("no step size: give one (RunOptions.step_size; the command line: --step): "
                                     "the system has no OSP FixedStepAlgorithm and no FMU a DefaultExperiment "
                                     "stepSize")
        elif not (math.isfinite(step) and step > 0):
            self.problems.append(f"step size {step!r} must be finite and > 0")
        else:
            step_ok = True
        if stop is None:
            if "stopTime" not in self._experiment_conflict:
                self.problems.append(f"no stop time: give one (RunOptions.stop_time; the command line: "
                                     f"--stop-time): neither the system's DefaultExperiment nor any FMU's has "
                                     f"one (the run starts at {start!r} s); the master does not guess one, "
                                     "where fmpy.simulate_fmu stops at start + 1 s")
        elif not (math.isfinite(stop) and math.isfinite(start) and stop > start):
            self.problems.append(f"stop time {stop!r} must be finite and after the start time {start!r}")
        else:
            stop_ok = True
        if step_ok and stop_ok:
            assert step is not None and stop is not None
            self._check_grid(start, stop, step)
        if self.options.report_every < 1:
            self.problems.append(f"report_every = {self.options.report_every!r} must be >= 1")
        self.start, self.stop, self.step = start, stop, step
        self._integration(step if step_ok else None)

    def _integration(self, step: float | None) -> None:
        """The solver options (every problem with them noted) and each model-exchange
        component's :class:`Integration`."""
        o = self.options
        ok = True
        if o.solver not in SOLVERS:
            self.problems.append(f"solver {o.solver!r} is not one of {', '.join(SOLVERS)}")
            ok = False
        for what, value in (("tolerance", o.tolerance), ("solver_step", o.solver_step)):
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                self.problems.append(f"{what} {value!r} must be a finite number > 0")
                ok = False
        if not ok or step is None:
            return
        for name, cp in self.plans.items():
            tolerance = o.tolerance
            if tolerance is None:
                de = cp.model_description.defaultExperiment
                raw = getattr(de, "tolerance", None) if de is not None else None
                try:
                    tolerance = float(raw) if raw is not None else None
                except ValueError:
                    self.problems.append(f"component {name!r}: DefaultExperiment tolerance={raw!r} is not a number")
                    continue
                if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0):
                    self.problems.append(f"component {name!r}: DefaultExperiment tolerance={raw!r} must be "
                                         "a finite number > 0")
                    continue
            if cp.kind != "ModelExchange":
                cp.tolerance = tolerance
                continue
            if tolerance is None:
                tolerance = DEFAULT_TOLERANCE
            solver_step = step if o.solver_step is None else min(o.solver_step, step)
            if o.solver == "euler" and not math.isclose(round(step / solver_step) * solver_step, step,
                                                        rel_tol=1e-9):
                self.problems.append(f"solver_step {o.solver_step!r}: Euler's step must divide the "
                                     f"communication step {step!r} s")
                continue
            cp.integration = Integration(o.solver, float(tolerance), float(solver_step))

    def _experiment_value(self, given: float | None, system_attr: str, fmu_attr: str,
                          default: float | None = None) -> float | None:
        if given is not None:
            return given
        de = self.system.default_experiment
        from_system = getattr(de, system_attr) if de is not None else None
        if from_system is not None:
            return float(from_system)
        return self._fmu_experiment(fmu_attr, default)

    def _check_grid(self, start: float, stop: float, step: float) -> None:
        self.n_steps = communication_steps(start, stop, step)
        if self.n_steps < 1:
            self.problems.append(f"the run [{start!r}, {stop!r}] s is shorter than one step of {step!r} s")
        elif not math.isclose(start + self.n_steps * step, stop, rel_tol=1e-9, abs_tol=1e-12):
            self.notes.append(
                f"the run [{start!r}, {stop!r}] s is not a whole number of steps of {step!r} s: "
                f"it ends at the last communication point before the stop time, "
                f"t = {start + self.n_steps * step!r} s"
            )

    def _fmu_experiment(self, attr: str, default: float | None = None) -> float | None:
        """The FMUs' ``DefaultExperiment/@attr`` where the system gives none: the value they
        agree on (FMUs without one are left out), else ``default``; a problem naming every
        FMU's value where they disagree."""
        found: dict[str, float] = {}
        for name, md in self.mds.items():
            de = md.defaultExperiment
            raw = getattr(de, attr, None) if de is not None else None
            if raw is None:
                continue
            try:
                found[name] = float(raw)
            except (TypeError, ValueError):
                self.problems.append(f"component {name!r}: DefaultExperiment {attr}={raw!r} is not a number")
        values = set(found.values())
        if len(values) > 1:
            self._experiment_conflict.add(attr)
            listed = ", ".join(f"{n} ({self.fmu_files[n].name}) {attr}={v!r}" for n, v in found.items())
            self.problems.append(
                f"the system has no DefaultExperiment {attr} and its FMUs' DefaultExperiments "
                f"disagree: {listed}; give the value for the run (RunOptions stop_time/step_size; the command line: --stop-time/--step)"
            )
            return None
        if values:
            value = values.pop()
            return value
        return default
