"""Run every FMU of a folder alone through the master, ``fmpy.simulate_fmu``, libcosim and Ecos,
and write a markdown table of how each engine did and how far its results are from fmpy's.

    python scripts/fmu_corpus.py FOLDER [--out docs-table.md] [--timeout 60] [--max-steps 2000]

Each FMU found under FOLDER (``**/*.fmu``; the first folder under FOLDER names its tool, as in
``FOLDER/<tool>/<origin>/<Model>.fmu``) runs once per engine, each run in its own process with
a timeout (a crashing or hanging FMU costs its row, never the table). Every engine runs the same
experiment, from the FMU's DefaultExperiment: start time (else 0), step size (else
(stop - start)/500), stop time (else 1 s), at most ``--max-steps`` steps (a longer experiment
stops earlier; the table says so), inputs at their start values, every output recorded. The
interface is co-simulation where the FMU has one, else model exchange. Where a cross-check
``<Model>_in.csv`` lies beside the FMU the engines still run at the inputs' start values (the
master has no table source to feed it), and the table says so; a ``<Model>_ref.csv`` is then
not compared either.

fmpy is the reference: each other engine's outputs are compared with fmpy's at the time points
both recorded (libcosim's observer and Ecos record t_0..t_{N-1}, the master and fmpy t_0..t_N).
A result is *different* where, for some output, max |engine - fmpy| > atol + rtol * max(1,
max |fmpy|) with (atol, rtol) from :data:`TOLERANCES` (co-simulation: the same FMU stepped the
same way gives the same numbers, so rounding only; model exchange: two integrators; Ecos: its
CSV's 6 decimals). A master run that completes and is different is *silently different*, the
defect this table exists to find; a refusal carries its message.

The engine ``system`` is the master again, the FMU in a small system: each of its Real inputs
fed by a connection from a constant source FMU of our own (``tests/fixtures/fx_source.py``, built
once per table, bound to the input's start value), so the connection path (slots, the initial
exchange, the per-step setters) carries what the lone run leaves at the start values; its
results must equal the lone run's, and are compared with fmpy's like the master's. An FMU with
no Real input with a start value has nothing to feed (``n/a``).

Engines: the master (``rapm_cosim.master.run`` on a one-component system), fmpy 0.3.32
(``simulate_fmu``), libcosim (PyPI ``libcosimpy``; co-simulation only, FMI 1.0 and 2.0), Ecos
(PyPI ``ecospy``'s ``ecos`` command line, which needs PyPI ``tbb``); the last two are skipped
when not installed.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib.util
import json
import math
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import zipfile
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ENGINES = ("master", "system", "fmpy", "libcosim", "ecos")
#: the constant source of the ``system`` engine (built by :func:`source_fmu`)
SOURCE_SCRIPT = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "fx_source.py"
#: (atol, rtol) of the comparison with fmpy, by engine and interface
TOLERANCES: dict[tuple[str, str], tuple[float, float]] = {
    ("master", "CS"): (1e-12, 1e-9),
    ("master", "ME"): (1e-9, 1e-4),
    ("libcosim", "CS"): (1e-12, 1e-9),
    ("ecos", "CS"): (5.1e-7, 1e-9),
    ("ecos", "ME"): (5.1e-7, 1e-4),
}
COMPONENT = "fmu"  # the component's name in the master's one-component system
MESSAGE_CHARS = 220
DEFAULT_STEP = 0.01  # [s] at most, where the DefaultExperiment gives no step size
#: an output whose difference stays within this many times fmpy's own spread (its change when
#: the step size changes by one ulp) is ill-conditioned, not different
SPREAD_FACTOR = 10.0
#: the master's warnings every lone FMU with inputs gets (not worth a note)
EXPECTED_WARNINGS = ("unconnected inputs of",)


# --------------------------------------------------------------------------- the experiment

@dataclass(frozen=True)
class Experiment:
    """What every engine runs: the interface (``CS`` or ``ME``) and the time grid."""

    kind: str
    start: float
    step: float
    steps: int
    truncated_from: float | None = None  # the DefaultExperiment's stop time, when cut at max_steps

    @property
    def stop(self) -> float:
        return self.start + self.steps * self.step


@dataclass
class FmuInfo:
    path: Path
    tool: str
    generation_tool: str
    fmi_version: str
    kinds: tuple[str, ...]  # offered: "CS", "ME"
    outputs: tuple[str, ...]
    experiment: Experiment | None
    inputs_csv: bool = False
    problem: str | None = None  # why it cannot be run at all (unreadable)
    tolerance: float | None = None  # the DefaultExperiment's (fmpy and the master pass it to the FMU; libcosim and Ecos do not)


def experiment_for(kinds: Sequence[str], start: float | None, stop: float | None, step: float | None,
                   max_steps: int) -> Experiment:
    """The common experiment from a DefaultExperiment's values (None: absent)."""
    t0 = start or 0.0
    t1 = stop if stop is not None and stop > t0 else t0 + 1.0
    h = step if step is not None and step > 0 else min((t1 - t0) / 500, DEFAULT_STEP)
    n = max(1, round((t1 - t0) / h))
    truncated = None
    if n > max_steps:
        n, truncated = max_steps, t1
    return Experiment("CS" if "CS" in kinds else "ME", t0, h, n, truncated)


def describe(path: Path, folder: Path, max_steps: int) -> FmuInfo:
    """The FMU's identity and experiment, read without loading its binary (never raises)."""
    rel = path.relative_to(folder)
    tool = rel.parts[0] if len(rel.parts) > 1 else "?"
    inputs_csv = path.with_name(path.stem + "_in.csv").is_file()
    try:
        from fmpy import read_model_description

        with zipfile.ZipFile(path) as z:
            head = z.read("modelDescription.xml")[:4000].decode("utf-8", "replace")
        found = re.search(r'generationTool="([^"]*)"', head)
        md = read_model_description(str(path), validate=False)
        kinds = tuple(k for k, a in (("CS", "coSimulation"), ("ME", "modelExchange")) if getattr(md, a, None))
        outputs = tuple(v.name for v in md.modelVariables if v.causality == "output")
        de = md.defaultExperiment

        def num(name: str) -> float | None:
            value = getattr(de, name, None) if de is not None else None
            return float(value) if value not in (None, "") else None

        experiment = (experiment_for(kinds, num("startTime"), num("stopTime"), num("stepSize"), max_steps)
                      if kinds else None)
        return FmuInfo(path, tool, found.group(1) if found else "", md.fmiVersion, kinds, outputs, experiment,
                       inputs_csv, None if kinds else "neither co-simulation nor model exchange", num("tolerance"))
    except Exception as exc:  # an FMU that breaks its worker is a row, not a crash
        return FmuInfo(path, tool, "", "?", (), (), None, inputs_csv, f"unreadable: {one_line(exc)}")


# --------------------------------------------------------------------------- the workers
# Each runs in its own process (``--worker ENGINE FMU SPEC OUT``) and writes a JSON outcome:
# {"status": completed|terminated|refused|failed|n/a, "message": str, "time": [...],
#  "columns": {output: [...]}, "notes": [...]}

def _numeric(values: Any) -> list[float] | None:
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError):
        return None


def work_master(fmu: Path, spec: Mapping[str, Any]) -> dict[str, Any]:
    from rapm_cosim.master import Component, RunOptions, SystemDescription

    system = SystemDescription(name="corpus", components=(Component(name=COMPONENT, source=str(fmu)),))
    return _master_run(system, RunOptions(step_size=_step(spec), stop_time=spec["stop"], start_time=spec["start"]))


def _step(spec: Mapping[str, Any]) -> float:
    """The communication step, one ulp longer for the ``ulp`` probe (the FMU's own spread)."""
    return math.nextafter(spec["step"], math.inf) if "ulp" in spec.get("variant", "") else spec["step"]


def work_system(fmu: Path, spec: Mapping[str, Any]) -> dict[str, Any]:
    """The FMU with each Real input that has a start value fed by a constant source at it."""
    from fmpy import read_model_description

    from rapm_cosim.master import Component, Connection, RunOptions, SystemDescription

    md = read_model_description(str(fmu), validate=False)
    inputs = [(v.name, float(v.start)) for v in md.modelVariables
              if v.causality == "input" and v.type in ("Real", "Float64") and v.start not in (None, "")
              and not getattr(v, "dimensions", None)]
    if not inputs:
        return {"status": "n/a", "message": "no Real input with a start value to feed"}
    sources = [Component(name=f"src{k}", source=spec["source_fmu"]) for k in range(len(inputs))]
    connections = tuple(Connection(f"src{k}", "y", COMPONENT, name) for k, (name, _) in enumerate(inputs))
    system = SystemDescription(name="corpus", components=(Component(name=COMPONENT, source=str(fmu)), *sources),
                               connections=connections)
    params: dict[str, Any] = {}
    for k, (_, start) in enumerate(inputs):
        params[f"src{k}.offset"], params[f"src{k}.slope"] = start, 0.0
    options = RunOptions(step_size=_step(spec), stop_time=spec["stop"], start_time=spec["start"], parameters=params)
    outcome = _master_run(system, options)
    outcome.setdefault("notes", []).insert(0, f"{len(inputs)} input(s) fed by a constant source")
    return outcome


def _master_run(system: Any, options: Any) -> dict[str, Any]:
    from rapm_cosim.master import CosimError, SystemValidationError, run

    try:
        result = run(system, options)
    except SystemValidationError as exc:
        return {"status": "refused", "message": str(exc)}
    except CosimError as exc:
        return {"status": "failed", "message": str(exc)}
    prefix = COMPONENT + "."
    columns = {}
    for name, values in result.columns.items():
        converted = _numeric(values)
        if name.startswith(prefix) and converted is not None:
            columns[name[len(prefix):]] = converted
    notes = list(result.warnings)
    if result.reason:
        notes.append(result.reason)
    return {"status": result.status, "message": result.error or "", "time": [float(t) for t in result.time],
            "columns": columns, "notes": notes}


def work_fmpy(fmu: Path, spec: Mapping[str, Any]) -> dict[str, Any]:
    from fmpy import read_model_description, simulate_fmu
    from fmpy.model_description import ValidationError

    variant = spec.get("variant", "")
    step = math.nextafter(spec["step"], math.inf) if "ulp" in variant else spec["step"]
    kwargs: dict[str, Any] = {"start_time": spec["start"], "stop_time": spec["stop"], "output_interval": step,
                                  "fmi_type": "CoSimulation" if spec["kind"] == "CS" else "ModelExchange",
                                  # model exchange: one row per output point, an event there recorded
                                  # after its iteration (the right limit), as the master's rows; with
                                  # events recorded fmpy also has the left limit at the same time
                                  "record_events": False}
    notes = []
    try:
        md = read_model_description(str(fmu), validate=True)
    except ValidationError as exc:
        notes.append(f"fmpy's validation refuses it ({one_line(exc)}); ran with validate=False")
        kwargs["validate"] = False
        md = read_model_description(str(fmu), validate=False)
    if "no-tolerance" in variant and md.defaultExperiment is not None:
        md.defaultExperiment.tolerance = None  # as libcosim and Ecos: fmi2SetupExperiment without a tolerance
    result = simulate_fmu(str(fmu), model_description=md, **kwargs)
    outputs = set(spec["outputs"])
    columns = {}
    for name in (n for n in result.dtype.names if n in outputs):
        converted = _numeric(result[name])
        if converted is not None:
            columns[name] = converted
    return {"status": "completed", "time": [float(t) for t in result["time"]], "columns": columns, "notes": notes}


def work_libcosim(fmu: Path, spec: Mapping[str, Any]) -> dict[str, Any]:
    if spec["kind"] != "CS":
        return {"status": "n/a", "message": "libcosim runs co-simulation FMUs only"}
    if spec["fmi_version"].startswith("3"):
        return {"status": "n/a", "message": "libcosimpy 0.0.6 crashes loading FMI 3.0 FMUs"}
    if spec["start"] != 0.0:
        return {"status": "n/a", "message": "libcosimpy's execution starts at t = 0"}
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    step_ns = round(spec["step"] * 1e9)
    execution = CosimExecution.from_step_size(step_ns)
    slave = CosimLocalSlave(fmu_path=str(fmu), instance_name=COMPONENT)
    index = execution.add_local_slave(slave)
    if index < 0:
        return {"status": "failed", "message": "libcosim could not load the FMU"}
    observer = CosimObserver.create_time_series(buffer_size=spec["steps"] + 10)
    execution.add_observer(observer)
    kinds = {CosimVariableType.REAL.value: CosimVariableType.REAL, CosimVariableType.INTEGER.value: CosimVariableType.INTEGER}
    watched = []
    for v in execution.slave_variables(index):
        if v.causality == CosimVariableCausality.OUTPUT.value and v.type in kinds:
            observer.start_time_series(index, v.reference, kinds[v.type])
            watched.append((v.name.decode(), v.reference, kinds[v.type]))
    if not execution.simulate_until(round(spec["stop"] * 1e9)):
        from libcosimpy._internal import get_last_error_message

        return {"status": "failed", "message": f"simulate_until: {get_last_error_message() or 'false'}"}
    time: list[float] = []
    columns = {}
    for name, ref, kind in watched:
        read = (observer.time_series_real_samples if kind == CosimVariableType.REAL
                else observer.time_series_integer_samples)
        t, _, values = read(index, ref, 0, spec["steps"] + 1)
        time = [s / 1e9 for s in t]
        columns[name] = [float(x) for x in values]
    del observer, execution, slave  # freed while the interpreter is whole
    return {"status": "completed", "time": time, "columns": columns}


def ecos_command(into: Path) -> tuple[Path, dict[str, str]] | None:
    """A runnable copy (in ``into``) of ecospy's ``ecos`` binary and its environment, or None."""
    found = importlib.util.find_spec("ecospy")
    if found is None or not found.submodule_search_locations:
        return None
    src = Path(next(iter(found.submodule_search_locations))) / "binaries" / "ecos"
    libdir = Path(sys.prefix) / "lib"
    if not src.is_file() or not (libdir / "libtbb.so.12").is_file():
        return None
    exe = into / "ecos"
    shutil.copy2(src, exe)  # the wheel installs it without its execute bit
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    ld = os.pathsep.join(p for p in (str(libdir), os.environ.get("LD_LIBRARY_PATH", "")) if p)
    return exe, {**os.environ, "LD_LIBRARY_PATH": ld}


def work_ecos(fmu: Path, spec: Mapping[str, Any]) -> dict[str, Any]:
    command = ecos_command(Path.cwd())  # the worker's own temporary folder
    if command is None:
        return {"status": "n/a", "message": "ecospy (with PyPI tbb) is not installed"}
    exe, env = command
    cwd = exe.parent
    proc = subprocess.run([str(exe), "simulate", "--noParallel", "--path", str(fmu), "--startTime", repr(spec["start"]),
                           "--stopTime", repr(spec["stop"]), "--stepSize", repr(spec["step"]), "--logLevel", "err"],
                          cwd=cwd, env=env, capture_output=True, text=True, check=False)
    found = sorted(cwd.glob("*.csv"))
    if proc.returncode != 0 or not found:
        code = proc.returncode
        what = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
        text = (proc.stderr.strip() or proc.stdout.strip()).splitlines()
        return {"status": "crashed" if code < 0 else "failed", "message": " / ".join([what, *text[-3:]])}
    import csv

    with found[0].open(newline="") as f:
        reader = csv.reader(f, skipinitialspace=True)
        head = [re.sub(r"\[[A-Z0-9]+\]$", "", h.strip()) for h in next(reader)]
        rows = [row for row in reader if row]
    data: dict[str, list[float]] = {}
    for i, name in enumerate(head):
        try:
            data[name] = [float(r[i]) if r[i] else math.nan for r in rows]
        except (ValueError, IndexError):
            continue
    outputs = set(spec["outputs"])
    columns = {name.split("::", 1)[-1]: v for name, v in data.items()
               if name != "time" and name.split("::", 1)[-1] in outputs}
    return {"status": "completed", "time": data.get("time", []), "columns": columns}


WORKERS = {"master": work_master, "system": work_system, "fmpy": work_fmpy, "libcosim": work_libcosim, "ecos": work_ecos}


def worker_main(engine: str, fmu: str, spec_json: str, out: str) -> int:
    with contextlib.suppress(OSError):
        os.nice(int(os.environ.get("FMU_CORPUS_NICE", "10")))
    spec = json.loads(spec_json)
    try:
        outcome = WORKERS[engine](Path(fmu), spec)
    except Exception as exc:  # an FMU that breaks its worker is a row, not a crash
        outcome = {"status": "failed", "message": f"{type(exc).__name__}: {one_line(exc)}"}
    Path(out).write_text(json.dumps(outcome))
    return 0


# --------------------------------------------------------------------------- running and comparing

@dataclass
class Outcome:
    engine: str
    status: str  # completed, terminated, refused, failed, timeout, crashed, n/a
    message: str = ""
    time: list[float] = field(default_factory=list)
    columns: dict[str, list[float]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def has_results(self) -> bool:
        return self.status in ("completed", "terminated") and bool(self.time)


def run_engine(engine: str, info: FmuInfo, timeout: float, variant: str = "") -> Outcome:
    """One engine on one FMU in its own process group (killed whole on timeout); ``variant``:
    ``no-tolerance`` (fmpy only) and/or ``ulp`` (the step one ulp longer; fmpy and the master),
    the probes that explain a difference."""
    exp = info.experiment
    assert exp is not None
    spec = {"kind": exp.kind, "start": exp.start, "step": exp.step, "steps": exp.steps, "stop": exp.stop,
            "fmi_version": info.fmi_version, "outputs": list(info.outputs), "variant": variant,
            "source_fmu": str(SOURCE_FMU[0]) if SOURCE_FMU else ""}
    with tempfile.TemporaryDirectory(prefix="fmu-corpus-") as tmp:
        out = Path(tmp) / "outcome.json"
        proc = subprocess.Popen([sys.executable, __file__, "--worker", engine, str(info.path.resolve()),
                                 json.dumps(spec), str(out)], cwd=tmp, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            _, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            return Outcome(engine, "timeout", f"no result within {timeout:g} s")
        if not out.is_file():
            code = proc.returncode
            what = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
            tail = " / ".join(stderr.strip().splitlines()[-2:])
            return Outcome(engine, "crashed", f"the process ended with {what}" + (f": {tail}" if tail else ""))
        data = json.loads(out.read_text())
    return Outcome(engine, data["status"], data.get("message", ""), data.get("time", []), data.get("columns", {}),
                   data.get("notes", []))


@dataclass(frozen=True)
class Comparison:
    """An engine's outputs against the reference's at their common time points."""

    points: int
    columns: int
    max_abs: float  # over every compared output, at the points where both values are numbers
    worst: str  # the output that gives max_abs
    exceeded: tuple[str, ...]  # outputs beyond the tolerance
    missing: tuple[str, ...]  # reference outputs the engine did not record
    gaps: int = 0  # values one side has and the other records as NaN (a value that does not exist)
    per_column: Mapping[str, float] = field(default_factory=dict)  # max |difference| of each output

    @property
    def agrees(self) -> bool:
        return self.points > 0 and self.columns > 0 and not self.exceeded


def matched_points(reference: Sequence[float], other: Sequence[float]) -> dict[int, int]:
    """``{index in other: index in reference}`` of the same time points (to 1e-9 of a step)."""
    span = (reference[-1] - reference[0]) if len(reference) > 1 else 1.0
    eps = 1e-9 * max(span / max(len(reference) - 1, 1), 1e-12)
    index = {}
    j = 0
    for i, t in enumerate(other):
        while j < len(reference) and reference[j] < t - eps:
            j += 1
        if j < len(reference) and abs(reference[j] - t) <= eps:
            index[i] = j
    return index


def compare(reference: Outcome, other: Outcome, atol: float, rtol: float) -> Comparison:
    """max |other - reference| per output at the time points both hold; an output differs where
    that exceeds ``atol + rtol * max(1, max |reference|)``. Equal infinities agree; a NaN on one
    side only is a gap (counted, not a difference)."""
    index = matched_points(reference.time, other.time)
    worst, max_abs, compared, gaps = "", 0.0, 0, 0
    exceeded, per_column = [], {}
    for name, ref_values in reference.columns.items():
        values = other.columns.get(name)
        if values is None:
            continue
        pairs = [(values[i], ref_values[j]) for i, j in index.items() if i < len(values) and j < len(ref_values)]
        if not pairs:
            continue
        compared += 1
        diff = 0.0
        for a, b in pairs:
            if math.isnan(a) or math.isnan(b):
                gaps += math.isnan(a) != math.isnan(b)
            elif a != b:
                diff = max(diff, abs(a - b))
        per_column[name] = diff
        scale = max([1.0] + [abs(b) for _, b in pairs if math.isfinite(b)])
        if diff > atol + rtol * scale:
            exceeded.append(name)
        if diff > max_abs or not worst:
            worst, max_abs = name, diff
    missing = tuple(sorted(set(reference.columns) - set(other.columns)))
    return Comparison(len(index), compared, max_abs, worst, tuple(exceeded), missing, gaps, per_column)


def one_step_later(outcome: Outcome) -> Outcome:
    """The outcome with each value moved to the previous time point (row k holds row k + 1)."""
    return Outcome(outcome.engine, outcome.status, outcome.message, outcome.time[:-1],
                   {n: v[1:] for n, v in outcome.columns.items()})


def within_spread(c: Comparison, spreads: Sequence[Comparison], atol: float) -> bool:
    """Every output beyond the tolerance stays within SPREAD_FACTOR times the largest one-ulp
    spread of ``spreads`` (fmpy's own; the engine's own where it can be probed)."""
    return bool(c.exceeded) and all(
        c.per_column[n] <= SPREAD_FACTOR * max(s.per_column.get(n, 0.0) for s in spreads) + atol
        for n in c.exceeded)


#: the engines that pass the DefaultExperiment tolerance to the FMU, as fmpy (the others pass none)
PASS_TOLERANCE = frozenset({"master", "system"})
#: the engines whose own one-ulp spread is probed too (``ulp``), besides fmpy's
OWN_SPREAD = frozenset({"master", "system"})

#: why an engine's result differs from fmpy's, as :func:`explain` finds it
CAUSES = {
    "tolerance": "equals fmpy's run without the DefaultExperiment tolerance (fmpy passes it to the FMU, "
                 "this engine does not)",
    "one step early": "row t_k holds fmpy's row t_k+1 (the outputs recorded after the step from t_k)",
    "ill-conditioned": f"within {SPREAD_FACTOR:g} times fmpy's own spread (its change when the step "
                       "size changes by one ulp) or, for the master, its own",
    "tolerance, ill-conditioned": "without the DefaultExperiment tolerance fmpy comes within "
                                  f"{SPREAD_FACTOR:g} times its own one-ulp spread",
}


@dataclass
class Row:
    info: FmuInfo
    outcomes: dict[str, Outcome]
    comparisons: dict[str, Comparison]
    causes: dict[str, str] = field(default_factory=dict)  # engine -> a key of CAUSES ("" unexplained)

    def different(self, engine: str) -> bool:
        c = self.comparisons.get(engine)
        o = self.outcomes.get(engine)
        return bool(c is not None and o is not None and o.has_results and c.exceeded)

    def silently_different(self) -> bool:
        """The master (alone or in a system) completed and disagrees with fmpy beyond the
        tolerance, other than by the FMU's own ill-conditioning (which no two hosts can agree
        through)."""
        return any(self.different(e) and self.causes.get(e) != "ill-conditioned" for e in ("master", "system"))


def tolerance(engine: str, kind: str) -> tuple[float, float]:
    return TOLERANCES.get((engine, kind), TOLERANCES[("master", kind)])


#: the built constant source of the ``system`` engine (one a table)
SOURCE_FMU: list[Path] = []


def source_fmu(into: Path) -> Path:
    """Build :data:`SOURCE_SCRIPT` (FxSource: y = offset + slope t, no input) into ``into``."""
    from rapm_cosim.build.pythonfmu_build import build_fmu

    return build_fmu(SOURCE_SCRIPT, into, dependencies={"y": [], "count": []})


def run_fmu(info: FmuInfo, engines: Sequence[str], timeout: float) -> Row:
    outcomes: dict[str, Outcome] = {}
    comparisons: dict[str, Comparison] = {}
    if info.experiment is None:
        return Row(info, {e: Outcome(e, "n/a", info.problem or "") for e in engines}, {})
    for engine in engines:
        outcomes[engine] = run_engine(engine, info, timeout)
    ref = outcomes.get("fmpy")
    if ref is not None and ref.has_results:
        for engine, outcome in outcomes.items():
            if engine != "fmpy" and outcome.has_results:
                comparisons[engine] = compare(ref, outcome, *tolerance(engine, info.experiment.kind))
    row = Row(info, outcomes, comparisons)
    explain(row, timeout)
    return row


def explain(row: Row, timeout: float) -> None:
    """Find why each different engine differs (fills ``row.causes``), with fmpy probes run only
    for a row that has a difference: without the DefaultExperiment tolerance, and with the step
    one ulp longer (the FMU's own sensitivity)."""
    info, exp = row.info, row.info.experiment
    different = [e for e in row.comparisons if row.different(e)]
    if not different or exp is None:
        return
    ref = row.outcomes["fmpy"]
    probes: dict[str, Outcome] = {}

    def probe(variant: str) -> Outcome:
        if variant not in probes:
            probes[variant] = run_engine("fmpy", info, timeout, variant)
        return probes[variant]

    for engine in different:
        atol, rtol = tolerance(engine, exp.kind)
        other = row.outcomes[engine]
        base, prefix = ref, ""
        if info.tolerance is not None and exp.kind == "CS" and engine not in PASS_TOLERANCE:
            untolerant = probe("no-tolerance")
            if untolerant.has_results:
                if compare(untolerant, other, atol, rtol).agrees:
                    row.causes[engine] = "tolerance"
                    continue
                base, prefix = untolerant, "tolerance, "
        if compare(one_step_later(ref), other, atol, rtol).agrees:
            row.causes[engine] = "one step early"
            continue
        wiggled = probe((prefix and "no-tolerance,") + "ulp")
        spreads = [compare(base, wiggled, 0, 0)] if wiggled.has_results else []
        if engine in OWN_SPREAD and spreads:
            own = run_engine(engine, info, timeout, "ulp")
            if own.has_results:
                spreads.append(compare(other, own, 0, 0))
        if spreads and within_spread(compare(base, other, atol, rtol), spreads, atol):
            row.causes[engine] = prefix + "ill-conditioned"
            continue
        row.causes[engine] = ""


# --------------------------------------------------------------------------- the table

def one_line(value: object, limit: int = MESSAGE_CHARS) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def cell(text: str) -> str:
    return text.replace("|", "\\|")


def number(x: float) -> str:
    return "0" if x == 0 else f"{x:.2g}"


def engine_cell(row: Row, engine: str) -> str:
    o = row.outcomes.get(engine)
    if o is None:
        return ""
    c = row.comparisons.get(engine)
    if o.has_results and c is not None:
        cause = row.causes.get(engine)
        verdict = ("ok" if c.agrees else
                   (f"**differs** ({cause})" if cause else "**differs**") if c.exceeded else "no outputs")
        return f"{o.status if o.status != 'completed' else 'ran'}, {verdict} {number(c.max_abs)}"
    if o.has_results:
        return "ran" if engine == "fmpy" else f"{o.status} (fmpy: none)"
    if o.status == "completed":
        return "ran, no outputs"
    return {"n/a": "n/a"}.get(o.status, f"**{o.status}**" if o.status != "refused" else "refused")


def notes_cell(row: Row) -> str:
    parts = []
    info = row.info
    if info.problem:
        parts.append(info.problem)
    exp = info.experiment
    if exp is not None and exp.truncated_from is not None:
        parts.append(f"stopped at {exp.stop:g} s of {exp.truncated_from:g}")
    if info.inputs_csv:
        parts.append("inputs at start values (the _in.csv is not used)")
    for engine, o in row.outcomes.items():
        if o.status not in ("completed", "n/a") and o.message:
            parts.append(f"{engine} {o.status}: {one_line(o.message)}")
        c = row.comparisons.get(engine)
        if c is not None and c.exceeded:
            cause = row.causes.get(engine)
            parts.append(f"{engine} differs in {len(c.exceeded)} of {c.columns} outputs (worst {c.worst}: "
                         f"{number(c.max_abs)})" + (f": {CAUSES[cause]}" if cause else ""))
        if c is not None and c.missing and engine in ("master", "system"):
            parts.append(f"{engine} lacks {len(c.missing)} output(s): {', '.join(c.missing[:3])}")
        if c is not None and c.gaps and engine in ("master", "system"):
            parts.append(f"{engine}: {c.gaps} value(s) NaN where fmpy has one (or the reverse)")
        for n in o.notes:
            if engine in ("fmpy", "master", "system") and not n.startswith(EXPECTED_WARNINGS):
                parts.append(f"{engine}: {one_line(n, 160)}")
    if row.silently_different():
        parts.insert(0, "**SILENTLY DIFFERENT**")
    return "; ".join(dict.fromkeys(parts))


def summary(rows: Sequence[Row], engines: Sequence[str]) -> list[str]:
    tools = Counter(r.info.tool for r in rows)
    lines = [f"- {len(rows)} FMUs from {len(tools)} tools: "
             + ", ".join(f"{t} {n}" for t, n in sorted(tools.items())) + "."]
    versions = Counter(f"FMI {r.info.fmi_version} {r.info.experiment.kind if r.info.experiment else '-'}" for r in rows)
    lines.append("- ran as: " + ", ".join(f"{k} {n}" for k, n in sorted(versions.items())) + ".")
    for engine in engines:
        statuses = Counter(r.outcomes[engine].status for r in rows if engine in r.outcomes)
        text = ", ".join(f"{s} {n}" for s, n in sorted(statuses.items()))
        if engine != "fmpy":
            compared = [r.comparisons[engine] for r in rows if engine in r.comparisons]
            agree = sum(c.agrees for c in compared)
            causes = Counter(r.causes.get(engine) or "unexplained" for r in rows if r.different(engine))
            text += (f"; compared with fmpy {len(compared)}: agree {agree}, different {sum(causes.values())}"
                     + (" (" + ", ".join(f"{k} {n}" for k, n in sorted(causes.items())) + ")" if causes else ""))
        lines.append(f"- {engine}: {text}.")
    silent = [f"{r.info.path.parent.name}/{r.info.path.stem}" for r in rows if r.silently_different()]
    lines.append(f"- master silently different (completed, beyond the tolerance, not ill-conditioning): {len(silent)}"
                 + (f" ({', '.join(silent)})" if silent else "") + ".")
    return lines


def table(rows: Sequence[Row], engines: Sequence[str], folder: Path) -> str:
    head = ["FMU", "tool", "generationTool", "FMI", "offers", "ran", "h, steps", *engines, "notes"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        info, exp = r.info, r.info.experiment
        grid = f"{exp.step:g}, {exp.steps}" if exp else ""
        values = [str(info.path.relative_to(folder).with_suffix("")), info.tool, one_line(info.generation_tool, 40),
                  info.fmi_version, "+".join(info.kinds) or "-", exp.kind if exp else "-", grid,
                  *(engine_cell(r, e) for e in engines), notes_cell(r)]
        lines.append("| " + " | ".join(cell(v) for v in values) + " |")
    return "\n".join(lines)


def tolerance_text() -> str:
    return "; ".join(f"{e} {k}: {a:g} + {r:g}·max(1, max\\|fmpy\\|)" for (e, k), (a, r) in TOLERANCES.items())


def unsupported_line(rows: Sequence[Row]) -> list[str]:
    """A line saying the table predates FMI 1.0 / model exchange in the master, while it refuses them."""
    def refused(r: Row) -> bool:
        return r.outcomes.get("master") is not None and r.outcomes["master"].status == "refused"

    fmi1 = [r for r in rows if r.info.fmi_version.startswith("1")]
    me = [r for r in rows if r.info.experiment is not None and r.info.experiment.kind == "ME"]
    what = [f"{sum(map(refused, group))} of the {len(group)} {name} FMUs"
            for group, name in ((fmi1, "FMI 1.0"), (me, "model-exchange-only")) if any(map(refused, group))]
    if not what:
        return []
    return ["", "Made before the master ran FMI 1.0 and model exchange: it refuses " + " and ".join(what) + "."]


def report(rows: Sequence[Row], engines: Sequence[str], folder: Path, command: str) -> str:
    today = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return "\n".join([
        "# FMUs exported by other tools: the master, fmpy, libcosim and Ecos",
        "",
        f"Made by `{command}` on {today}.",
        *unsupported_line(rows),
        "",
        "Each FMU runs alone in each engine, in its own process (the column `system`: the master again, each "
        "Real input fed by a connection from a constant source FMU of ours at the input's start value): the "
        "experiment of its DefaultExperiment "
        f"(no step size: at most {DEFAULT_STEP:g} s; at most the steps shown), inputs at their start values, "
        "every output recorded; co-simulation where the FMU offers it. fmpy's `simulate_fmu` is the reference. "
        "The FMU column is `<tool>/<origin>/<model>`, origin = `<owner>_<repository>__<folder>` of the public "
        "test data it came from (fetched, never committed).",
        "",
        "Engine cells: `ran, ok D` / `ran, **differs** D`: completed, and D = max |engine - fmpy| over all "
        "outputs at the common time points; `refused`, `failed`, `timeout`, `crashed`: see the notes; `n/a`: "
        "the engine cannot run this kind. Tolerance (atol + rtol·scale per output): " + tolerance_text() + ". "
        "A difference is explained where it can be: " + "; ".join(f"*{k}*: {v}" for k, v in CAUSES.items()) + ".",
        "",
        "Summary:",
        "",
        *summary(rows, engines),
        "",
        table(rows, engines, folder),
        "",
    ])


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv[1:] if argv is None else argv)
    if args_in[:1] == ["--worker"]:
        return worker_main(*args_in[1:5])
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="folder searched for *.fmu (FOLDER/<tool>/.../<Model>.fmu)")
    parser.add_argument("--out", type=Path, help="write the markdown here (else print it)")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per engine and FMU (default 60)")
    parser.add_argument("--max-steps", type=int, default=2000, help="communication steps at most (default 2000)")
    parser.add_argument("--engines", default=",".join(ENGINES), help=f"comma-separated subset of {','.join(ENGINES)}")
    parser.add_argument("--match", default="", help="only FMUs whose path relative to FOLDER contains this")
    parser.add_argument("--jobs", type=int, default=1, help="FMUs run at once (default 1; the machine may be shared)")
    args = parser.parse_args(args_in)
    engines = [e for e in args.engines.split(",") if e]
    unknown = sorted(set(engines) - set(ENGINES))
    if unknown or "fmpy" not in engines:
        parser.error(f"--engines: {','.join(unknown) or 'fmpy is missing'} (allowed: {','.join(ENGINES)}; fmpy is the reference)")
    folder = args.folder.resolve()
    paths = sorted(p for p in folder.rglob("*.fmu") if args.match in str(p.relative_to(folder)))
    if not paths:
        parser.error(f"no .fmu under {folder}")
    from concurrent.futures import ThreadPoolExecutor

    def one(path: Path) -> Row:
        row = run_fmu(describe(path, folder, args.max_steps), engines, args.timeout)
        print(f"{path.relative_to(folder)}: " + ", ".join(f"{e} {engine_cell(row, e)}" for e in engines),
              file=sys.stderr, flush=True)
        return row

    with tempfile.TemporaryDirectory(prefix="fmu-corpus-source-") as tmp:
        if "system" in engines:
            SOURCE_FMU[:] = [source_fmu(Path(tmp))]
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:  # each FMU's runs are processes
            rows = list(pool.map(one, paths))
    command = "python scripts/fmu_corpus.py " + " ".join(args_in)
    text = report(rows, engines, folder, command)
    if args.out:
        args.out.write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
