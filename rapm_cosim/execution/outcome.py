"""How one run ended: the one outcome type of :func:`rapm_cosim.execution.execute`.

An :class:`Outcome` holds the status, the error as an :class:`ErrorRecord` (built from the
fields of the master's :class:`~rapm_cosim.master.errors.CosimError` or of the in-process
loop's :class:`~rapm_cosim.sim.closed_loop.SimulationError`, never parsed from a message),
the metrics with their units, the warnings, what ran (:class:`Provenance`) and the run's
facts (:class:`RunFacts`). ``metrics.json`` is :meth:`Outcome.to_json`, read back by
:meth:`Outcome.from_json`; a study's row (:func:`rapm_cosim.study.execute.execute`) and its
``runs.jsonl`` line take the status and the error record from it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from rapm_cosim.common.results import Results
from rapm_cosim.sim.metrics import Metrics, compute_metrics, metrics_document

#: the metrics a study's row holds of its run (:meth:`Outcome.study_row`)
STUDY_METRICS = ("rms_e", "max_e", "rms_contour", "max_contour", "rms_e_settled", "rms_contour_settled",
                 "final_time", "max_tau", "tv_tau", "tv_rate_tau", "bounded")

__all__ = ["ErrorRecord", "Outcome", "Provenance", "RunFacts"]

#: the phases an error record names: the master's (:data:`rapm_cosim.master.errors.PHASES`),
#: ``setup`` (the run's values were refused before it started) and ``run`` (the run stopped
#: for another reason: a signal, a full disk)
RECORD_PHASES = ("setup", "instantiate", "initialise", "step", "terminate", "run")

_NOISE = ("Fatal py exception encountered", "unknown error")


@dataclass(frozen=True)
class ErrorRecord:
    """Why a run stopped early.

    Attributes
    ----------
    phase : str
        One of :data:`RECORD_PHASES`.
    component : str or None
        The failing component (``plant``, ``controller``, an FMU instance); None: none.
    time : float or None
        When it failed [s] (the communication point of the failing call).
    function : str or None
        The FMI function that failed (``fmi2DoStep``); None for the in-process loop.
    status : str or None
        What the FMI function returned (``error``, ``discard``, ``fatal``, ``exception``,
        ``refused``); None for the in-process loop.
    message : str
        What the component said (its log messages, or the exception's text).
    """

    phase: str
    component: str | None
    time: float | None
    function: str | None
    status: str | None
    message: str

    @classmethod
    def from_cosim(cls, exc: Any) -> ErrorRecord:
        """The record of a :class:`~rapm_cosim.master.errors.CosimError`: its fields, the FMU's
        messages without pythonfmu's generic lines (``Fatal py exception encountered``)."""
        # pythonfmu logs "Fatal py exception encountered: [doStep] ...\nValueError('...')": its first
        # line says nothing, the lines after it are the Python exception raised in the FMU's code
        parts = [" ".join(ln.strip() for ln in p.splitlines()
                          if ln.strip() and not any(ln.strip().startswith(n) for n in _NOISE))
                 for p in str(exc.message).split(" | ")]
        text = " | ".join(p for p in parts if p) or "(the FMU logged no message)"
        return cls(exc.phase, exc.component, exc.time, exc.function, exc.status, text)

    @classmethod
    def from_simulation(cls, exc: Any) -> ErrorRecord:
        """The record of a :class:`~rapm_cosim.sim.closed_loop.SimulationError`."""
        return cls("step", exc.component, exc.time, None, None, exc.reason)

    def __str__(self) -> str:
        """The message of the CLI and of ``metrics.json``'s ``error``."""
        if self.function is not None:
            return (f"component {self.component!r} failed at t = {self.time!r} s: {self.function} returned "
                    f"{self.status}: {self.message}")
        if self.component is not None and self.time is not None:
            from rapm_cosim.sim.closed_loop import SimulationError

            return SimulationError.text(self.component, self.time, self.message)
        return self.message

    def to_json(self) -> dict[str, Any]:
        """``error`` (the message) and ``error_phase``, ``error_component``, ``error_time``,
        ``error_function``, ``error_status``, ``error_message``."""
        return {"error": str(self), **{f"error_{f.name}": getattr(self, f.name) for f in fields(self)}}

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> ErrorRecord | None:
        """The record in ``doc`` (None: no ``error``); an ``error`` without the fields (a run
        stopped by a signal) is a record of phase ``run`` holding the message only."""
        if doc.get("error") is None:
            return None
        if "error_phase" not in doc:
            return cls("run", None, None, None, None, str(doc["error"]))
        values: dict[str, Any] = {f.name: doc.get(f"error_{f.name}") for f in fields(cls)}
        return cls(**values)


@dataclass(frozen=True)
class Provenance:
    """What ran: the system, the scenario, the backend and the FMUs."""

    system: str
    scenario: str | None
    backend: str
    runner: str
    algorithm: str = "gauss-seidel"
    stop_time: float | None = None
    fmus: Mapping[str, str] = field(default_factory=dict)
    swapped: Mapping[str, str] = field(default_factory=dict)
    substeps: int | None = None
    params: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The keys ``metrics.json`` has had: ``controller`` for the in-process loop's system,
        ``system`` else; ``fmus`` for a co-simulation; ``swapped``, ``substeps`` and
        ``params`` when set."""
        out: dict[str, Any]
        if self.backend == "inprocess":
            out = {"controller": self.system, "scenario": self.scenario, "stop_time": self.stop_time}
            if self.substeps is not None:
                out["substeps"] = self.substeps
            out.update(algorithm=self.algorithm, runner=self.runner)
        else:
            out = {"system": self.system, "scenario": self.scenario, "algorithm": self.algorithm,
                   "runner": self.runner, "fmus": dict(self.fmus), "stop_time": self.stop_time}
        if self.swapped:
            out["swapped"] = dict(self.swapped)
        if self.params:
            out["params"] = dict(self.params)
        return out

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> Provenance:
        inprocess = "controller" in doc and "system" not in doc
        return cls(system=str(doc.get("controller") if inprocess else doc.get("system")),
                   scenario=doc.get("scenario"), backend="inprocess" if inprocess else "cosim",
                   runner=str(doc.get("runner", "")), algorithm=str(doc.get("algorithm", "gauss-seidel")),
                   stop_time=doc.get("stop_time"), fmus=dict(doc.get("fmus") or {}),
                   swapped=dict(doc.get("swapped") or {}), substeps=doc.get("substeps"),
                   params=dict(doc.get("params") or {}))


@dataclass(frozen=True)
class RunFacts:
    """When the run ran, how far it got and how it stepped (None: not known)."""

    start_time: str | None = None
    end_time: str | None = None
    elapsed: float | None = None
    rows: int | None = None
    last_time: float | None = None
    step: float | None = None
    step_order: tuple[str, ...] | None = None
    terminated_at: float | None = None
    termination_reason: str | None = None

    def to_json(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}
        if self.step_order is not None:
            out["step_order"] = list(self.step_order)
        return out

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> RunFacts:
        values = {f.name: doc.get(f.name) for f in fields(cls)}
        if values["step_order"] is not None:
            values["step_order"] = tuple(values["step_order"])
        return cls(**values)


@dataclass(frozen=True)
class Outcome:
    """How one run ended (:func:`rapm_cosim.execution.execute`).

    Attributes
    ----------
    status : str
        ``completed``, ``terminated`` (an FMU ended the run early on purpose), ``failed``
        or ``interrupted`` (:data:`rapm_cosim.common.results.STATUSES`).
    provenance : Provenance
        What ran.
    error : ErrorRecord or None
        Why it stopped early (None: it completed).
    metrics : Metrics or None
        None when some metric cannot be computed (``available`` has the others).
    available : Mapping[str, float or bool]
        With ``metrics`` None: the metrics that could be computed.
    metrics_missing : Mapping[str, str]
        Metric -> why it is not computed.
    warnings : tuple[str, ...]
        The master's warnings, each once (None: the run records none, the in-process loop).
    facts : RunFacts
        Timestamps, rows, last time, step.
    results : Results or None
        The time series (not serialised: ``results.csv`` holds it).
    out_dir : Path or None
        The run's folder (None: no files).
    """

    status: str
    provenance: Provenance
    error: ErrorRecord | None = None
    metrics: Metrics | None = None
    available: Mapping[str, Any] = field(default_factory=dict)
    metrics_missing: Mapping[str, str] = field(default_factory=dict)
    warnings: tuple[str, ...] | None = None
    facts: RunFacts = field(default_factory=RunFacts)
    results: Results | None = None
    out_dir: Path | None = None

    @property
    def completed(self) -> bool:
        """It reached its stop time, or an FMU ended it early on purpose."""
        return self.status in ("completed", "terminated")

    def to_json(self) -> dict[str, Any]:
        """The content of ``metrics.json`` (NaN as null, the ``units`` of every quantity)."""
        doc: dict[str, Any] = {**self.provenance.to_json(), "status": self.status, "completed": self.completed}
        if self.error is not None:
            doc.update(self.error.to_json())
        doc.update(self.facts.to_json())
        if self.warnings is not None:
            doc["warnings"] = list(self.warnings)
        doc.update(self.metrics.as_dict() if self.metrics is not None else self.available)
        if self.metrics_missing:
            doc["metrics_missing"] = dict(self.metrics_missing)
        return metrics_document(doc)

    def study_row(self, tau_max: float) -> dict[str, Any]:
        """The outcome as a study's row (``table.csv``, ``runs.jsonl``): the metrics
        :data:`STUDY_METRICS` of its rows and ``saturated`` (max |tau| at ``tau_max`` [N m]),
        none for fewer than 2 rows or without a manipulator's columns; ``status`` ``ok`` or
        ``failed`` with the error record's fields (:meth:`ErrorRecord.to_json`)."""
        cols = self.results.as_dict() if self.results is not None else {}
        row: dict[str, Any] = {}
        if cols and len(cols.get("time", ())) > 1:
            try:  # the in-process backend computed them already; the co-simulation's csv runs did not
                m = self.metrics if self.metrics is not None else compute_metrics(cols)
                row = {k: m[k] for k in STUDY_METRICS}
            except KeyError:  # not a manipulator's columns
                row = {}
            if row:
                row["saturated"] = bool(math.isfinite(row["max_tau"]) and row["max_tau"] >= tau_max * (1 - 1e-9))
        if self.error is not None:
            row.update(status="failed", **self.error.to_json())
        else:
            row.update(status="ok", error_component=None, error_time=None, error=None)
        return row

    @classmethod
    def from_json(cls, doc: Mapping[str, Any], *, results: Results | None = None,
                  out_dir: Path | None = None) -> Outcome:
        """The outcome ``metrics.json`` holds (``doc``: its content)."""
        metrics = Metrics.from_mapping(doc)
        names = Metrics.names()
        available = {} if metrics is not None else {
            k: (math.nan if doc[k] is None and k != "bounded" else doc[k]) for k in names if k in doc}
        warnings = doc.get("warnings")
        return cls(status=str(doc.get("status", "completed")), provenance=Provenance.from_json(doc),
                   error=ErrorRecord.from_json(doc), metrics=metrics, available=available,
                   metrics_missing=dict(doc.get("metrics_missing") or {}),
                   warnings=None if warnings is None else tuple(warnings), facts=RunFacts.from_json(doc),
                   results=results, out_dir=out_dir)
