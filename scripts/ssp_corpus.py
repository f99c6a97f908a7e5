"""Run every SSP system file of a folder through the master and through an independent engine,
and write a table: source, our result, the engine's, the max difference, the refusal message.

    python scripts/ssp_corpus.py FOLDER [--out table.md] [--omsimulator PATH] [--timeout 300]
                                 [--max-stop-time 10]

FOLDER holds ``.ssp`` archives and ``.ssd`` files (searched recursively), e.g. other tools' and
engines' public test data; nothing of it belongs to this repository. Each file is run:

* by the master, ``rapm-cosim run FILE --algorithm jacobi`` (the engines below are Jacobi
  masters), with ``--stop-time`` capped at ``--max-stop-time``;
* by the first independent engine that runs it: OMSimulator's command line (``.ssp`` only; the
  executable from ``--omsimulator``, ``$RAPM_OMSIMULATOR`` or ``OMSimulator`` on PATH), libcosim
  (``libcosimpy``'s ``CosimExecution.from_ssp_file``, its outputs recorded every step), Ecos
  (``ecospy``'s ``ecos simulate``, with the parameter set named when the file has one name);
  the stop time is the one our run used.

Every run is a subprocess of its own with a timeout (its process group is killed past it), so a
bad file is a row of the table, never a crash of this script. The values of every output the two
runs share are compared at the communication points both have: ``agree`` within
``|a - b| <= 1e-6 + 1e-6 |a|`` (Ecos writes 6 decimals), else ``DISAGREE``, naming the worst
column and time: a run that completes with a different result is never silent.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ATOL = RTOL = 1e-6

LIBCOSIM_SCRIPT = r"""
import json, sys
from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

path, stop, step = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]) or None
log_output_level(CosimLogLevel.ERROR)
try:  # the file's own algorithm (the OSP annotation), else the step given
    ex = CosimExecution.from_ssp_file(path)
except Exception:
    ex = CosimExecution.from_ssp_file(path, step_size=step)
obs = CosimObserver.create_time_series()
assert ex.add_observer(obs)
series = []
for info in ex.slave_infos():
    for v in ex.slave_variables(info.index):
        if v.type == CosimVariableType.REAL.value and v.causality == CosimVariableCausality.OUTPUT.value:
            assert obs.start_time_series(info.index, v.reference, CosimVariableType.REAL)
            series.append((info.name.decode() + "." + v.name.decode(), info.index, v.reference))
assert ex.simulate_until(round(stop * 1e9)), "simulate_until failed"
n = int(round(stop / step)) + 2 if step else 100000
out = {}
for name, index, ref in series:
    t, _, values = obs.time_series_real_samples(index, ref, 0, n)
    out["time"] = [s / 1e9 for s in t]
    out[name] = list(values)
del obs, ex
print(json.dumps(out))
"""


@dataclass
class Outcome:
    """One engine's run of one file."""

    engine: str
    status: str  # completed, refused, failed, timeout, unavailable
    message: str = ""
    data: dict[str, np.ndarray] = field(default_factory=dict)
    stop_time: float | None = None
    step: float | None = None


@dataclass
class Row:
    file: str
    ours: Outcome
    engine: Outcome | None
    verdict: str
    max_diff: float | None = None
    worst: str = ""
    compared: int = 0


def _run(cmd: list[str], cwd: Path, timeout: float, env: dict[str, str] | None = None) -> tuple[int | None, str, str]:
    """``cmd`` in a process group of its own; (returncode, stdout, stderr), returncode None past
    the timeout (the group killed)."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            errors="replace", start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        return None, out, err
    return proc.returncode, out, err


def _message(text: str, limit: int = 400) -> str:
    """The error lines of a run's output (from the first line naming an error on), one line."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    first = next((i for i, ln in enumerate(lines) if "error" in ln.lower() or "fatal" in ln.lower()), None)
    shown = " / ".join(lines[first:] if first is not None else lines[-2:])
    return shown if len(shown) <= limit else shown[: limit - 3] + "..."


def _read_csv(path: Path, sep: str = ",") -> dict[str, np.ndarray]:
    with path.open(newline="") as f:
        reader = csv.reader(f, delimiter=sep, skipinitialspace=True)
        head = [h.strip().strip('"').split(" [")[0].split("[")[0].strip() for h in next(reader)]
        rows = []
        for row in reader:
            try:
                rows.append([float(x) if x.strip() else math.nan for x in row])
            except ValueError:  # a String column
                rows.append([_float_or_nan(x) for x in row])
    table = np.array(rows, dtype=float) if rows else np.zeros((0, len(head)))
    return {name: table[:, i] for i, name in enumerate(head) if i < table.shape[1]}


def _float_or_nan(x: str) -> float:
    try:
        return float(x)
    except ValueError:
        return math.nan


def file_facts(path: Path) -> tuple[float | None, float | None, str | None]:
    """The file's own stop time and step (None where it gives none or cannot be read) and the
    one parameter set name its bindings use (for Ecos), read by the master's reader."""
    from rapm_cosim.master import read_system

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            system = read_system(path)
    except Exception:  # a file the master refuses (its run says why): the experiment as the file states it
        return (*_experiment_only(path), None)
    de = system.default_experiment
    names = {b.name for c in system.components for b in c.parameter_bindings} | {
        b.name for b in system.parameter_bindings}
    return (de.stop_time if de else None, de.step_size if de else None,
            names.pop() if len(names) == 1 else None)


def _experiment_only(path: Path) -> tuple[float | None, float | None]:
    """The stop time and step the file's ``SystemStructure.ssd`` states (None where it cannot be read)."""
    import xml.etree.ElementTree as ET
    import zipfile

    from rapm_cosim.master.ssp.annotations import read_experiment

    try:
        if path.suffix.lower() == ".ssp":
            with zipfile.ZipFile(path) as zf:
                data = zf.read("SystemStructure.ssd")
        else:
            data = path.read_bytes()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            de = read_experiment(ET.fromstring(data), str(path))
    except Exception:  # unreadable: the engines use their defaults
        return None, None
    return (de.stop_time, de.step_size) if de else (None, None)


def run_ours(path: Path, work: Path, stop: float | None, timeout: float) -> Outcome:
    out = work / "ours"
    cmd = [sys.executable, "-m", "rapm_cosim", "run", str(path), "--algorithm", "jacobi", "--out", str(out)]
    if stop is not None:
        cmd += ["--stop-time", repr(stop)]
    rc, stdout, stderr = _run(cmd, work, timeout)
    if rc is None:
        return Outcome("ours", "timeout", f"no result in {timeout:g} s")
    if rc != 0:
        return Outcome("ours", "refused" if rc == 2 else "failed", f"exit {rc}: {_message(stderr or stdout)}")
    from rapm_cosim.common.results_csv import read_results

    metrics = json.loads((out / "metrics.json").read_text())
    data = {k: np.asarray(v, dtype=float) for k, v in read_results(out / "results.csv").items()}
    return Outcome("ours", "completed", "", data, float(metrics["stop_time"]), float(metrics["step"]))


def run_omsimulator(exe: Path, path: Path, work: Path, stop: float, timeout: float) -> Outcome:
    cwd = work / "omsimulator"
    cwd.mkdir()
    result = cwd / "result.csv"
    rc, stdout, stderr = _run([str(exe), str(path), f"--stopTime={stop!r}", f"--resultFile={result}",
                               f"--tempDir={cwd / 'tmp'}"], cwd, timeout)
    if rc is None:
        return Outcome("OMSimulator", "timeout", f"no result in {timeout:g} s")
    text = stdout + stderr
    if rc != 0 or not result.is_file() or "error:" in text.lower():
        return Outcome("OMSimulator", "failed", f"exit {rc}: {_message(text)}")
    raw = _read_csv(result)
    # OMSimulator names a column <model>.<root system>.<component>.<variable>: ours are <component>.<variable>
    data = {"time": raw.pop("time")}
    for name, values in raw.items():
        parts = name.split(".")
        data[".".join(parts[2:]) if len(parts) > 3 else name] = values
    return Outcome("OMSimulator", "completed", "", data)


def run_libcosim(path: Path, work: Path, stop: float, step: float | None, timeout: float) -> Outcome:
    target = path.parent if path.name == "SystemStructure.ssd" else path
    rc, stdout, stderr = _run([sys.executable, "-c", LIBCOSIM_SCRIPT, str(target), repr(stop), repr(step or 0.0)],
                              work, timeout)
    if rc is None:
        return Outcome("libcosim", "timeout", f"no result in {timeout:g} s")
    if rc != 0:
        return Outcome("libcosim", "failed", f"exit {rc}: {_message(stderr or stdout)}")
    raw = json.loads(stdout.strip().splitlines()[-1])
    return Outcome("libcosim", "completed", "", {k: np.asarray(v, dtype=float) for k, v in raw.items()})


def ecos_command() -> tuple[Path, dict[str, str]] | None:
    """A runnable copy of ecospy's ``ecos`` binary and the environment it needs (libtbb)."""
    import importlib.util

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        return None
    src = Path(next(iter(spec.submodule_search_locations))) / "binaries" / "ecos"
    if not src.is_file():
        return None
    exe = Path(tempfile.mkdtemp(prefix="ecos_")) / "ecos"
    shutil.copy2(src, exe)
    exe.chmod(0o755)  # the wheel installs it without its execute bit
    libdir = str(Path(sys.prefix) / "lib")
    return exe, {**os.environ, "LD_LIBRARY_PATH": os.pathsep.join(p for p in (libdir, os.environ.get(
        "LD_LIBRARY_PATH", "")) if p)}


def run_ecos(ecos: tuple[Path, dict[str, str]], path: Path, work: Path, stop: float, step: float,
             parameter_set: str | None, timeout: float) -> Outcome:
    exe, env = ecos
    cwd = work / "ecos"
    cwd.mkdir()
    target = path.parent if path.name == "SystemStructure.ssd" else path
    cmd = [str(exe), "simulate", "--path", str(target), "--stopTime", repr(stop), "--stepSize", repr(step)]
    if parameter_set:
        cmd += ["--parameterSet", parameter_set]
    rc, stdout, stderr = _run(cmd, cwd, timeout, env)
    if rc is None:
        return Outcome("Ecos", "timeout", f"no result in {timeout:g} s")
    found = sorted(cwd.glob("*.csv"))
    if rc != 0 or not found:
        return Outcome("Ecos", "failed", f"exit {rc}: {_message(stderr or stdout)}")
    data = {k.replace("::", "."): v for k, v in _read_csv(found[0]).items()}
    return Outcome("Ecos", "completed", "", data)


def compare(ours: Outcome, theirs: Outcome) -> tuple[str, float | None, str, int]:
    """(verdict, max |difference|, the worst column and time, columns compared)."""
    t_ours, t_theirs = ours.data["time"], theirs.data["time"]
    step = ours.step or 1.0
    k_ours = np.rint((t_ours - t_ours[0]) / step).astype(np.int64)
    k_theirs = np.rint((t_theirs - t_ours[0]) / step).astype(np.int64)
    on_grid = np.abs(t_theirs - (t_ours[0] + k_theirs * step)) <= 1e-9 * np.maximum(1.0, np.abs(t_theirs))
    common, i_ours, i_theirs = np.intersect1d(k_ours, k_theirs[on_grid], return_indices=True)
    i_theirs = np.flatnonzero(on_grid)[i_theirs]
    if len(common) == 0:
        return "unchecked (no common time)", None, "", 0
    worst, worst_where, compared, bad = 0.0, "", 0, ""
    for name, values in theirs.data.items():
        if name == "time" or name not in ours.data:
            continue
        a, b = ours.data[name][i_ours], values[i_theirs]
        both = np.isfinite(a) & np.isfinite(b)
        if not both.any():
            continue
        compared += 1
        diff = np.abs(a - b)
        diff[~both] = 0.0
        j = int(np.argmax(diff))
        if diff[j] > worst:
            worst, worst_where = float(diff[j]), f"{name} at t={t_ours[i_ours[j]]:.6g}"
        out = diff > ATOL + RTOL * np.abs(a)
        if out.any() and not bad:
            j = int(np.argmax(out))
            bad = f"{name} at t={t_ours[i_ours[j]]:.6g}: ours {float(a[j])!r}, theirs {float(b[j])!r}"
    if compared == 0:
        return "unchecked (no common column)", None, "", 0
    return ("DISAGREE" if bad else "agree"), worst, bad or worst_where, compared


def run_file(path: Path, root: Path, args: argparse.Namespace, ecos: tuple[Path, dict[str, str]] | None,
             omsimulator: Path | None) -> Row:
    work = Path(tempfile.mkdtemp(prefix="ssp_corpus_"))
    try:
        stop, step, pset = file_facts(path)
        # the cap also where the file states no stop time (the FMUs' may be hours of small steps)
        capped = None if stop is not None and stop <= args.max_stop_time else args.max_stop_time
        ours = run_ours(path, work, capped, args.timeout)
        stop = ours.stop_time or capped or stop or args.max_stop_time
        step = ours.step or step
        attempts: list[Outcome] = []
        if omsimulator is not None and path.suffix == ".ssp":
            attempts.append(run_omsimulator(omsimulator, path, work, stop, args.timeout))
        if not any(a.status == "completed" for a in attempts):
            attempts.append(run_libcosim(path, work, stop, step, args.timeout))
            if ecos is not None and step is not None and attempts[-1].status != "completed":
                attempts.append(run_ecos(ecos, path, work, stop, step, pset, args.timeout))
        engine = next((a for a in attempts if a.status == "completed"), None)
        if engine is None and attempts:
            engine = Outcome(" / ".join(a.engine for a in attempts), "failed",
                             " | ".join(f"{a.engine}: {a.message}" for a in attempts))
        rel = str(path.relative_to(root))
        if ours.status != "completed":
            verdict = "refused by us" if ours.status == "refused" else f"{ours.status} (ours)"
            if engine is not None and engine.status == "completed":
                verdict += f", runs in {engine.engine}"
            return Row(rel, ours, engine, verdict)
        if engine is None or engine.status != "completed":
            return Row(rel, ours, engine, "unchecked (no engine ran it)")
        verdict, worst, where, n = compare(ours, engine)
        return Row(rel, ours, engine, verdict, worst, where, n)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table(rows: list[Row]) -> str:
    lines = ["| file | ours | engine | verdict | columns compared | max difference | where / message |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        engine = r.engine.engine + (f" ({r.engine.status})" if r.engine.status != "completed" else "") \
            if r.engine else "none"
        note = r.worst if r.ours.status == "completed" else r.ours.message
        if r.ours.status == "completed" and r.engine is not None and r.engine.status != "completed":
            note = r.engine.message
        diff = "" if r.max_diff is None else f"{r.max_diff:.3g}"
        lines.append(f"| `{r.file}` | {r.ours.status} | {_cell(engine)} | {r.verdict} | {r.compared or ''} | "
                     f"{diff} | {_cell(note)} |")
    return "\n".join(lines) + "\n"


def summary(rows: list[Row]) -> str:
    count = lambda pred: sum(1 for r in rows if pred(r))  # noqa: E731
    return (f"{len(rows)} files: {count(lambda r: r.ours.status == 'completed')} run by the master "
            f"({count(lambda r: r.verdict == 'agree')} agree with an engine, "
            f"{count(lambda r: r.verdict == 'DISAGREE')} DISAGREE, "
            f"{count(lambda r: r.verdict.startswith('unchecked'))} unchecked), "
            f"{count(lambda r: r.ours.status == 'refused')} refused, "
            f"{count(lambda r: r.ours.status in ('failed', 'timeout'))} failed or timed out; "
            f"{count(lambda r: r.ours.status != 'completed' and 'runs in' in r.verdict)} of those not run "
            "by the master run in an engine\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--out", type=Path, help="write the table (Markdown) here as well")
    ap.add_argument("--omsimulator", type=Path, help="OMSimulator's executable (default: $RAPM_OMSIMULATOR, "
                    "else OMSimulator on PATH)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per run (default 300)")
    ap.add_argument("--max-stop-time", type=float, default=10.0, help="cap on a file's stop time [s] (default 10)")
    args = ap.parse_args(argv)
    root = args.folder.resolve()
    files = sorted(p for p in root.rglob("*") if p.suffix.lower() in (".ssp", ".ssd") and p.is_file())
    oms = args.omsimulator or os.environ.get("RAPM_OMSIMULATOR") or shutil.which("OMSimulator")
    ecos = ecos_command()
    rows = []
    for path in files:
        print(f"{path.relative_to(root)} ...", file=sys.stderr, flush=True)
        rows.append(run_file(path, root, args, ecos, Path(oms) if oms else None))
        print(f"  {rows[-1].verdict}", file=sys.stderr, flush=True)
    text = table(rows) + "\n" + summary(rows)
    print(text)
    if args.out:
        args.out.write_text(text)
    if ecos is not None:
        shutil.rmtree(ecos[0].parent, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
