"""Issue 10: one run per output folder, results never silently destroyed, interrupts, atomic
builds, streamed results, bounded memory, FMU messages kept off the terminal."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import pytest

from rapm_cosim.app.runs import run_system
from rapm_cosim.common.atomic import atomic_write_text
from rapm_cosim.common.errors import BusyError, ParameterError, RefusedError
from rapm_cosim.common.locks import LOCK_NAME, DirLock
from rapm_cosim.common.output_dir import prepare_output_dir

ROOT = Path(__file__).resolve().parents[1]
FAIL = {"plant.dist_pulse_fx": "1e7", "plant.dist_pulse_duration": "1", "plant.dist_pulse_start": "0.01"}


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp))
    return env


def _cli(args: list[str], tmp: Path, start: Any = subprocess.Popen) -> subprocess.Popen[str]:
    return start([sys.executable, "-m", "rapm_cosim", *args], env=_env(tmp), text=True,
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_until(condition: Any, what: str, timeout: float = 60.0) -> None:
    """Poll ``condition()`` until it is true; fail naming ``what`` after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"{what} after {timeout} s")
        time.sleep(0.05)


def _wait_for(path: Path, timeout: float = 60.0) -> None:
    _wait_until(path.exists, f"{path} did not appear", timeout)


def _data_rows(csv: Path) -> int:
    return max(0, csv.read_text().count("\n") - 1) if csv.exists() else 0


# ------------------------------------------------------------------------------ locks
def test_a_second_holder_is_refused_naming_the_first(tmp_path: Path) -> None:
    with DirLock(tmp_path / "d", "run"), pytest.raises(BusyError, match=rf"in use by another run \(pid {os.getpid()}, "):
        DirLock(tmp_path / "d").acquire()
    assert not (tmp_path / "d" / LOCK_NAME).exists()
    DirLock(tmp_path / "d").acquire().release()  # free again


def test_a_lock_left_by_a_dead_process_is_taken_over(tmp_path: Path, run_process) -> None:
    d = tmp_path / "d"
    d.mkdir()
    dead = run_process([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    (d / LOCK_NAME).write_text(json.dumps({"pid": pid, "started": "2026-01-01T00:00:00+00:00"}))
    with DirLock(d) as lock:
        assert lock.stale is not None and f"pid {pid}" in lock.stale and "(dead)" in lock.stale


def test_concurrent_run_is_refused_and_sigterm_interrupts_cleanly(fmu_dir: Path, tmp_path: Path) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    a = _cli(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--out", str(out), "--stop-time", "60"], tmp)
    try:
        _wait_for(out / "results.csv")
        with pytest.raises(BusyError, match=rf"pid {a.pid}, started"):
            run_system("rose-ctc", out, fmu_dir=fmu_dir, stop_time=0.01)
        _wait_until(lambda: _data_rows(out / "results.csv") > 0, "no result row")
        a.send_signal(signal.SIGTERM)
        _, err = a.communicate(timeout=60)
    finally:
        a.kill()
    assert a.returncode == 143, err
    assert "Traceback" not in err and "interrupted (SIGTERM)" in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["end_time"]
    rows = (out / "results.csv").read_text().count("\n") - 1
    assert m["rows"] == rows > 0
    assert list(tmp.iterdir()) == [], "temp dirs left behind"
    assert not (out / LOCK_NAME).exists()


def test_sigint_exits_130_with_the_rows_so_far(fmu_dir: Path, tmp_path: Path) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    a = _cli(["simulate", "--out", str(out), "--stop-time", "600"], tmp)
    try:
        _wait_until(lambda: _data_rows(out / "results.csv") > 0, "no result row")
        a.send_signal(signal.SIGINT)
        _, err = a.communicate(timeout=60)
    finally:
        a.kill()
    assert a.returncode == 130, err
    assert "Traceback" not in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted"
    assert m["rows"] == (out / "results.csv").read_text().count("\n") - 1


# ------------------------------------------------------------------------------ results kept
def test_an_earlier_result_is_refused_then_replaced_with_overwrite(fmu_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = run_system("rose-ctc", out, fmu_dir=fmu_dir, stop_time=0.05)
    assert first.completed and first.info["status"] == "completed"
    assert first.info["scenario"] == "nominal"
    before = (out / "results.csv").read_bytes()
    with pytest.raises(ParameterError, match="plant.m_a1"):  # refused before the folder is looked at
        run_system("rose-ctc", out, fmu_dir=fmu_dir, stop_time=0.05, params={"plant.m_a1": "-1"})
    with pytest.raises(RefusedError, match="overwrite=True"):
        run_system("rose-ctc", out, fmu_dir=fmu_dir, stop_time=0.05)
    assert (out / "results.csv").read_bytes() == before
    failed = run_system("rose-ctc", out, fmu_dir=fmu_dir, stop_time=0.05, params=FAIL, overwrite=True)
    m = json.loads((out / "metrics.json").read_text())
    assert not failed.completed and m["status"] == "failed" and "cannot reach" in m["error"]
    assert m["rows"] == (out / "results.csv").read_text().count("\n") - 1 == 10
    assert m["end_time"] and m["start_time"]


def test_validation_failure_creates_no_folder(fmu_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"plant\.m_a1 = -1\.0"):
        run_system("rose-ctc", tmp_path / "never", fmu_dir=fmu_dir, params={"plant.m_a1": "-1"})
    assert not (tmp_path / "never").exists()


def test_prepare_output_dir_refuses_a_file_and_a_csv_directory(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(RefusedError, match="not a directory"):
        prepare_output_dir(tmp_path / "f")
    (tmp_path / "d" / "results.csv").mkdir(parents=True)
    with pytest.raises(RefusedError, match="not a regular file"):
        prepare_output_dir(tmp_path / "d", overwrite=True)


def test_atomic_write_leaves_no_temp_file(tmp_path: Path) -> None:
    atomic_write_text(tmp_path / "m.json", "{}\n")
    atomic_write_text(tmp_path / "m.json", '{"a": 1}\n')
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]
    assert json.loads((tmp_path / "m.json").read_text()) == {"a": 1}


def test_atomic_writes_take_the_umask_mode(tmp_path: Path) -> None:
    import os
    import stat

    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "a.json", "{}\n")
        mode = stat.S_IMODE((tmp_path / "a.json").stat().st_mode)
    finally:
        os.umask(old)
    assert mode == 0o640  # mkstemp alone gives 0o600 (unreadable to the group)


def test_a_failed_atomic_write_leaves_the_old_file(tmp_path: Path) -> None:
    from rapm_cosim.common.atomic import atomic_output

    target = tmp_path / "table.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError, match="interrupted"), atomic_output(target) as tmp:
        tmp.write_text("half of the ne")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]


def test_an_interrupted_ssp_write_leaves_the_previous_archive(tmp_path: Path, monkeypatch) -> None:
    from rapm_cosim.master import ssp as ssp_module
    from rapm_cosim.master.ssp import writer

    fmu = tmp_path / "A.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription/>")
    system = ssp_module.SystemDescription(name="s", components=(ssp_module.Component(name="a", source="A.fmu"),),
                                          default_experiment=ssp_module.DefaultExperiment(0.0, 1.0, 0.1))
    target = tmp_path / "s.ssp"
    target.write_bytes(b"previous archive")
    real_write = zipfile.ZipFile.write

    def failing_write(self, *args, **kwargs):
        real_write(self, *args, **kwargs)
        raise OSError("disk full")

    monkeypatch.setattr(writer, "connectors_from_fmus", lambda system, files: system)
    monkeypatch.setattr(zipfile.ZipFile, "write", failing_write)
    with pytest.raises(OSError, match="disk full"):
        ssp_module.write_ssp(system, {"a": fmu}, target)
    assert target.read_bytes() == b"previous archive"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["A.fmu", "s.ssp"]


# ------------------------------------------------------------------------------ builds
def _fmus_ok(folder: Path) -> dict[str, bytes]:
    out = {}
    for f in sorted(folder.glob("*.fmu")):
        with zipfile.ZipFile(f) as zf:
            assert zf.testzip() is None
            assert "modelDescription.xml" in zf.namelist()
        out[f.name] = f.read_bytes()
    return out


def test_concurrent_builds_both_succeed(tmp_path: Path, start_process) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "F"
    procs = [_cli(["build", "--out", str(out)], tmp, start_process) for _ in range(2)]
    results = [p.communicate(timeout=600) for p in procs]
    for p, (_, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err
        assert "Traceback" not in err
    assert len(_fmus_ok(out)) >= 4
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_an_interrupted_build_keeps_the_previous_fmus(fmu_dir: Path, tmp_path: Path) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "F"
    out.mkdir()
    for f in fmu_dir.glob("*.fmu"):
        (out / f.name).write_bytes(f.read_bytes())
    before = _fmus_ok(out)
    p = _cli(["build", "--out", str(out)], tmp)
    # the build has begun (it stages each FMU in a .build-* folder) and builds for seconds more
    _wait_until(lambda: any(q.name.startswith(".build-") for q in out.iterdir()), "the build did not start")
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "Traceback" not in err
    after = _fmus_ok(out)
    assert set(after) == set(before)
    assert not [q for q in out.iterdir() if q.name.startswith(".")]


def test_a_busy_build_folder_is_waited_for_then_refused(tmp_path: Path) -> None:
    from rapm_cosim.build.fmus import build_all

    with DirLock(tmp_path / "F", "build"):
        t0 = time.monotonic()
        with pytest.raises(BusyError, match="in use by another build"):
            build_all(tmp_path / "F", ("RapmPlant",), wait=0.5)
        assert time.monotonic() - t0 >= 0.4


# ------------------------------------------------------------------------------ streaming, messages, memory
def test_a_run_keeps_no_rows_in_memory_and_metrics_match(fmu_dir: Path, tmp_path: Path) -> None:
    from rapm_cosim.common.results_csv import read_results
    from rapm_cosim.sim.metrics import compute_metrics

    report = run_system("rose-ctc", tmp_path / "o", fmu_dir=fmu_dir, stop_time=0.2, keep_rows=False)
    assert len(report.results) == 1 and report.results.rows == 201  # the last row only in memory
    exact = compute_metrics(read_results(report.csv_path))
    for k in ("rms_e", "max_e", "rms_contour", "tv_tau1", "final_time"):
        assert report.info[k] == pytest.approx(exact[k], rel=1e-12)
        assert report.metrics is not None and report.metrics[k] == report.info[k]
    assert report.info["rows"] == 201


def test_streaming_metrics_equal_the_exact_ones_past_the_exact_window() -> None:
    import numpy as np

    from rapm_cosim.sim.metrics import StreamingMetrics, compute_metrics

    names = ["time", "trajectory.x_d", "trajectory.y_d", "trajectory.vx_d", "trajectory.vy_d", "plant.x", "plant.y",
             "controller.tau_a1", "controller.tau_a2", "controller.tau_a3"]
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5003, len(names)))
    a[:, 0] = np.arange(len(a)) * 1e-3
    a[-1, 7:] = np.nan
    exact = compute_metrics({n: a[:, i] for i, n in enumerate(names)})
    s = StreamingMetrics(names, exact_rows=100)
    for k in range(0, len(a), 97):
        s.add(a[k:k + 97])
    got = s.result()
    assert got is not None
    for key, v in exact.as_dict().items():
        assert got[key] == pytest.approx(v, rel=1e-9, nan_ok=True), key


def test_fmu_messages_go_to_the_logger_not_the_terminal(fmu_dir: Path, tmp_path: Path,
                                                        capfd: pytest.CaptureFixture[str],
                                                        caplog: pytest.LogCaptureFixture) -> None:
    report = run_system("rose-ctc", tmp_path / "a", fmu_dir=fmu_dir, stop_time=0.05, params=FAIL)
    assert not report.completed
    out, err = capfd.readouterr()
    assert "cannot reach" not in out + err
    caplog.set_level(logging.DEBUG, logger="rapm_cosim.master.fmu")
    report = run_system("rose-ctc", tmp_path / "b", fmu_dir=fmu_dir, stop_time=0.05, params=FAIL)
    assert any("cannot reach" in r.getMessage() for r in caplog.records if r.name == "rapm_cosim.master.fmu")


def test_memory_of_many_runs_half_failing(fmu_dir: Path) -> None:
    """A smaller count of benchmarks/bench_memory.py (its 1000-run figure is in docs/benchmarks.md)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from bench_memory import measure
    finally:
        sys.path.pop(0)
    m: dict[str, Any] = measure(60, fmu_dir, warmup=10)
    assert m["failed"] == 30
    # pythonfmu 0.7.0 keeps ~25 kB per run alive (see docs/benchmarks.md); the bound catches a
    # regression to the 0.4 MB per failed run of issue 10
    assert m["growth_mb"] < 4.0, m


def test_the_jacobi_loop_warning_does_not_quote_a_step_order(tmp_path: Path, build_fmu) -> None:
    import warnings

    from rapm_cosim.master import CosimWarning, RunOptions, check_system
    from rapm_cosim.master.ssp import Component, Connection, SystemDescription

    gain = build_fmu(ROOT / "tests" / "fixtures" / "fx_gain.py", tmp_path, dependencies={"y": ["u1", "u2"]})
    system = SystemDescription(name="ring", components=(Component("g1", str(gain)), Component("g2", str(gain))),
                               connections=(Connection("g1", "y", "g2", "u1"), Connection("g2", "y", "g1", "u1")))
    for algorithm, expected, absent in (("gauss-seidel", "stepping g1, g2", "under Jacobi"),
                                        ("jacobi", "under Jacobi", "stepping")):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_system(system, RunOptions(step_size=0.5, stop_time=1.0, algorithm=algorithm))
        loop = [str(w.message) for w in caught if issubclass(w.category, CosimWarning) and "loop" in str(w.message)]
        assert loop and expected in loop[0] and absent not in loop[0], loop


# ------------------------------------------------------------------------------ issue 17: our own files only
def test_the_lock_file_is_never_followed_through_a_symbolic_link(tmp_path: Path) -> None:
    victim = tmp_path / "victim"
    victim.write_text("ORIGINAL")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / LOCK_NAME).symlink_to(victim)
    with pytest.raises(RefusedError, match="symbolic link"):
        DirLock(tmp_path / "d").acquire()
    assert victim.read_text() == "ORIGINAL"
    with pytest.raises(RefusedError, match="symbolic link"):
        prepare_output_dir(tmp_path / "d")
    assert victim.read_text() == "ORIGINAL"


def test_a_fifo_as_the_lock_file_is_refused_without_blocking(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    os.mkfifo(tmp_path / "d" / LOCK_NAME)
    with pytest.raises(RefusedError, match="not a regular file"):
        DirLock(tmp_path / "d").acquire()


@pytest.mark.parametrize("name", ["results.csv", "metrics.json"])
def test_a_result_file_that_is_a_link_is_refused_even_with_overwrite(tmp_path: Path, name: str) -> None:
    victim = tmp_path / "victim"
    victim.write_text("ORIGINAL")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / name).symlink_to(victim)
    with pytest.raises(RefusedError, match="symbolic link"):
        prepare_output_dir(tmp_path / "d", overwrite=True)
    assert victim.read_text() == "ORIGINAL"
    assert not (tmp_path / "d" / LOCK_NAME).exists()


def test_the_csv_writer_and_the_units_sidecar_do_not_follow_links(tmp_path: Path) -> None:
    from rapm_cosim.common.results_csv import CsvRecorder
    from rapm_cosim.common.units import write_units

    victim = tmp_path / "victim"
    victim.write_text("ORIGINAL")
    (tmp_path / "results.csv").symlink_to(victim)
    with pytest.raises(RefusedError, match="symbolic link"):
        CsvRecorder(tmp_path / "results.csv", ["time", "x"])
    (tmp_path / "results.csv").unlink()
    (tmp_path / "results.units.json").symlink_to(victim)
    write_units(tmp_path / "results.csv", {"time": "s"})  # replaces the link, not its target
    assert victim.read_text() == "ORIGINAL"
    assert not (tmp_path / "results.units.json").is_symlink()


def test_an_atomic_write_whose_temporary_file_is_swapped_for_a_link_is_refused(tmp_path: Path) -> None:
    from rapm_cosim.common.atomic import atomic_output

    victim = tmp_path / "victim"
    victim.write_text("ORIGINAL")
    with pytest.raises(RefusedError, match="replaced"), atomic_output(tmp_path / "out.txt") as tmp:
        tmp.unlink()
        tmp.symlink_to(victim)
    assert victim.read_text() == "ORIGINAL"
    assert not (tmp_path / "out.txt").exists()


def test_limits_are_printed_without_exponent_notation() -> None:
    from rapm_cosim.common.reading import plain_number

    assert plain_number(16 * 2**20) == "16777216"
    assert plain_number(200.0) == "200"
    assert plain_number(2.5) == "2.5"
    assert "e" not in plain_number(1e30) and "e" not in plain_number(1.5e-7)


# ------------------------------------------------------------------------------ issue 17: the disk is full
def test_a_file_size_limit_fails_the_run_with_the_path_and_keeps_complete_rows(fmu_dir: Path, tmp_path: Path,
                                                                               run_process) -> None:
    out = tmp_path / "o"
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, 400_000)); "
            "from rapm_cosim.app.cli import main; sys.exit(main(sys.argv[1:]))")
    p = run_process([sys.executable, "-c", code, "run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--out", str(out)],
                    env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr
    assert f"the disk is full: {out / 'results.csv'}" in p.stderr
    assert "Traceback" not in p.stderr
    info = json.loads((out / "metrics.json").read_text())
    assert info["status"] == "failed" and "the disk is full" in info["error"]
    text = (out / "results.csv").read_text()
    assert text.endswith("\n")
    lines = text.splitlines()
    assert len(lines) > 10 and len({line.count(",") for line in lines}) == 1  # every row complete


def test_an_atomic_write_into_an_unwritable_folder_names_the_target(tmp_path: Path, monkeypatch) -> None:
    import tempfile

    from rapm_cosim.common.atomic import atomic_output

    def refused(*args: Any, dir: Any = None, **kwargs: Any) -> Any:
        raise PermissionError(13, "Permission denied", str(Path(dir) / ".x.ssp.abc123.tmp"))

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    with pytest.raises(PermissionError) as info, atomic_output(tmp_path / "x.ssp"):
        pass  # pragma: no cover
    assert info.value.filename == str(tmp_path / "x.ssp")


# ------------------------------------------------------------------------------ issue 17: freed after a failed start
def test_an_fmu_of_ours_failing_at_initialisation_returns_error_and_is_freed(fmu_dir: Path, monkeypatch) -> None:
    """The C loader returns fmi2Error where pythonfmu returns fmi2Fatal (the instance is
    intact), so the master frees the instance instead of leaking it (FMI 2.0: no call after
    fatal, not even fmi2FreeInstance)."""
    from rapm_cosim.app.systems import named_system
    from rapm_cosim.master import instances
    from rapm_cosim.master.cosim import run
    from rapm_cosim.master.errors import CosimError
    from rapm_cosim.master.plan import RunOptions

    closed: list[tuple[str, str]] = []
    original = instances.Instance.close

    def close(self: Any, release: bool = True) -> None:
        before = self.state
        original(self, release)
        closed.append((self.name, f"{before}->{self.state}"))

    monkeypatch.setattr(instances.Instance, "close", close)
    system = named_system("rose-ctc", fmu_dir)
    with pytest.raises(CosimError, match=r"component 'plant' .*returned error") as info:
        run(system, RunOptions(stop_time=0.01, parameters={"plant.m_a1": -1.0}))
    assert info.value.phase == "initialise"
    assert ("plant", "error->freed") in closed, closed
    assert all(after.endswith("freed") for _, after in closed), closed
