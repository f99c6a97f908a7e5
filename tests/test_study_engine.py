"""The batch engine: bit-identity across executors, failures recorded, resume, bad input, killed workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from study_helpers import WorkerKiller, table_rows

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.study.engine import run_batch
from rapm_cosim.study.execute import InProcessBase
from rapm_cosim.study.run_log import read_table
from rapm_cosim.study.spec import Study, load_study, study_from_dict
from rapm_cosim.study.workers import StudyError

ROOT = Path(__file__).resolve().parents[1]
STOP = 0.3


def small_study(samples: int = 3, **extra: object) -> Study:
    d: dict[str, object] = {"controllers": ["ctc", "rafsmsc"], "samples": samples, "seed": 3, "stop_time": STOP,
                            "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0.0, "hi": 1.0},
                                              "plant.m_a1": {"kind": "uniform", "lo": 0.7, "hi": 1.3,
                                                             "relative": True}}}
    d.update(extra)
    return study_from_dict(d)




def test_serial_and_pool_give_identical_tables(tmp_path: Path, worker_processes, private_tmp: Path) -> None:
    st = small_study()
    a = run_batch(st, InProcessBase(), tmp_path / "serial")
    b = run_batch(st, InProcessBase(), tmp_path / "pool", executor="pool", workers=worker_processes)
    assert a.failed == 0 and len(a.records) == 6
    assert table_rows(a.table) == table_rows(b.table)
    # the workers' bundle folders are gone with the batch
    assert sorted(p.name for p in private_tmp.iterdir()) == []


def test_params_recorded_and_relative_draws_applied(tmp_path: Path) -> None:
    res = run_batch(small_study(samples=2), InProcessBase(), tmp_path)
    rows = read_table(res.table)
    assert {"plant.m_a1", "plant.m_payload"} <= set(rows[0])
    assert 0.7 * 1.2525 <= float(rows[0]["plant.m_a1"]) <= 1.3 * 1.2525
    # the same plants for every controller (common random numbers)
    assert rows[0]["plant.m_payload"] == rows[2]["plant.m_payload"]


def test_failing_variation_is_recorded_and_the_others_complete(tmp_path: Path) -> None:
    st = small_study(samples=1, grid={"trajectory.amplitude": [0.1, 0.6]})  # 0.6 m leaves the workspace
    res = run_batch(st, InProcessBase(), tmp_path)
    bad = [r for r in res.records if r["status"] != "ok"]
    good = [r for r in res.records if r["status"] == "ok"]
    assert len(bad) == 2 and len(good) == 2
    for r in bad:
        assert r["error"] and r["error_component"] in ("plant", "controller", "setup")
        assert r["error_time"] is not None
    rows = read_table(res.table)
    assert [r["status"] for r in rows].count("failed") == 2


def test_resume_skips_finished_runs(tmp_path: Path) -> None:
    st = small_study()
    first = run_batch(st, InProcessBase(), tmp_path)
    again = run_batch(st, InProcessBase(), tmp_path)
    assert first.executed == 6 and again.executed == 0 and again.resumed == 6
    assert table_rows(first.table) == table_rows(again.table)


def test_keep_results_writes_each_csv(tmp_path: Path) -> None:
    res = run_batch(small_study(samples=1), InProcessBase(), tmp_path, keep_results=True)
    assert len(list((tmp_path / "runs").rglob("results.csv"))) == len(res.records) == 2


@pytest.mark.parametrize(("data", "field"), [
    ({"distributions": {"plant.m_nope": {"kind": "uniform", "lo": 0, "hi": 1}}}, "distributions.plant.m_nope"),
    ({"distributions": {"plant.m_payload": {"kind": "uniform", "lo": 2, "hi": 1}}}, "distributions.plant.m_payload.lo"),
    ({"grid": {"controller.kp_x": []}}, "grid.controller.kp_x"),
    ({}, "study"),
    ({"controllers": []}, "controllers"),
    ({"controllers": ["pid"]}, "controllers[0]"),
    ({"scenarios": ["mars"]}, "scenarios"),
    ({"samples": 0}, "samples"),
    ({"samples": 100_000_000}, "samples"),  # ran out of memory making the variations
    ({"samples": 400_000, "controllers": ["ctc", "rafsmsc"], "grid": {"trajectory.omega": [1.0, 2.0]}}, "runs"),
])
def test_bad_study_names_the_field(data: dict, field: str) -> None:
    with pytest.raises(ParameterError, match="invalid") as info:
        study_from_dict(data)
    assert info.value.field == field


def test_study_files_toml_and_json(tmp_path: Path) -> None:
    toml = tmp_path / "s.toml"
    toml.write_text('[study]\ncontrollers = ["ctc"]\nsamples = 2\nseed = 5\n'
                    '[distributions]\n"plant.m_payload" = {kind = "loguniform", lo = 0.01, hi = 1.0}\n')
    js = tmp_path / "s.json"
    js.write_text(json.dumps({"controllers": ["ctc"], "samples": 2, "seed": 5,
                              "distributions": {"plant.m_payload": {"kind": "loguniform", "lo": 0.01, "hi": 1.0}}}))
    a, b = load_study(toml), load_study(js)
    assert [v.params for v in a.variations()] == [v.params for v in b.variations()]
    bad = tmp_path / "bad.toml"
    bad.write_text('[grid]\n"plant.zzz" = [1.0]\n')
    with pytest.raises(ParameterError, match="plant.zzz"):
        load_study(bad)


def test_unreachable_scheduler_is_named(tmp_path: Path, monkeypatch) -> None:
    import distributed

    real = distributed.Client  # the engine waits 10 s for a scheduler; 1 s is enough to find none
    monkeypatch.setattr(distributed, "Client", lambda address, timeout=None, **kw: real(address, timeout="1s", **kw))
    with pytest.raises(StudyError, match="tcp://127.0.0.1:9"):
        run_batch(small_study(samples=1), InProcessBase(), tmp_path, scheduler="tcp://127.0.0.1:9")


def test_bad_executor_and_workers(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="executor"):
        run_batch(small_study(), InProcessBase(), tmp_path, executor="threads")
    with pytest.raises(ParameterError, match="workers"):
        run_batch(small_study(), InProcessBase(), tmp_path, executor="pool", workers=0)


def test_killed_pool_worker_runs_are_redone(tmp_path: Path, worker_processes, private_tmp: Path) -> None:
    st = small_study(samples=4, stop_time=1.0)
    killer = WorkerKiller()
    res = run_batch(st, InProcessBase(), tmp_path / "pool", executor="pool", workers=worker_processes, progress=killer)
    assert killer.killed, "no worker was killed"
    assert res.failed == 0 and len(res.records) == 8
    ref = run_batch(st, InProcessBase(), tmp_path / "serial")
    assert table_rows(res.table) == table_rows(ref.table)
    # nor does the killed worker's folder outlive the batch
    assert sorted(p.name for p in private_tmp.iterdir()) == []


def test_resume_after_killing_a_batch_halfway(tmp_path: Path, start_process) -> None:
    study = tmp_path / "s.json"
    study.write_text(json.dumps({"controllers": ["ctc", "rafsmsc"], "samples": 6, "seed": 1, "stop_time": 1.0,
                                 "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0, "hi": 1}}}))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "rapm_cosim", "study", "run", str(study), "--out", str(out)]
    proc = start_process(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = out / "runs.jsonl"
    deadline = time.time() + 60
    while time.time() < deadline:
        if log.exists() and len(log.read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len([ln for ln in log.read_text().splitlines() if ln.strip()])
    assert 3 <= done_before < 12
    res = run_batch(load_study(study), InProcessBase(), out)
    assert res.resumed >= 3 and res.resumed + res.executed == 12 and res.failed == 0
    ref = run_batch(load_study(study), InProcessBase(), tmp_path / "ref")
    assert table_rows(res.table) == table_rows(ref.table)


def test_progress_counts(tmp_path: Path) -> None:
    seen: list[tuple[int, int, int]] = []
    lock = threading.Lock()

    def cb(d: int, f: int, t: int) -> None:
        with lock:
            seen.append((d, f, t))

    run_batch(small_study(samples=1), InProcessBase(), tmp_path, progress=cb)
    assert seen[0] == (0, 0, 2) and seen[-1] == (2, 0, 2)


def test_identical_variations_run_once_and_each_gets_its_row(tmp_path: Path, worker_processes) -> None:
    """Three samples and no distribution: three identical variations (one key). They ran
    three times and the table showed the last record three times, with the index of
    whichever finished last (nondeterministic on a pool)."""
    st = study_from_dict({"controllers": ["ctc", "rafsmsc"], "samples": 3, "seed": 1, "stop_time": 0.05})
    serial = run_batch(st, InProcessBase(), tmp_path / "serial")
    assert serial.executed == 2
    rows = read_table(serial.table)
    assert [(r["index"], r["controller"], r["sample"]) for r in rows] == [
        ("0", "ctc", "0"), ("1", "ctc", "1"), ("2", "ctc", "2"),
        ("3", "rafsmsc", "0"), ("4", "rafsmsc", "1"), ("5", "rafsmsc", "2")]
    assert len({r["rms_e"] for r in rows[:3]}) == 1 and rows[0]["rms_e"] != rows[3]["rms_e"]
    pool = run_batch(st, InProcessBase(), tmp_path / "pool", executor="pool", workers=worker_processes)
    assert table_rows(pool.table) == table_rows(serial.table)
    again = run_batch(st, InProcessBase(), tmp_path / "serial")
    assert again.executed == 0 and again.resumed == 2 and table_rows(again.table) == table_rows(serial.table)


# ---------------------------------------------------------------------- the folder rules of a run


def test_a_folder_of_another_study_is_refused_and_the_same_study_resumes(tmp_path: Path) -> None:
    from rapm_cosim.common.errors import RefusedError

    first = run_batch(small_study(samples=1), InProcessBase(), tmp_path)
    doc = json.loads((tmp_path / "study.json").read_text())
    assert doc["status"] == "completed" and len(doc["fingerprint"]) == 16
    again = run_batch(small_study(samples=1), InProcessBase(), tmp_path)
    assert (again.resumed, again.executed) == (2, 0)
    before = (tmp_path / "table.csv").read_bytes()
    with pytest.raises(RefusedError, match=r"another study .*pass overwrite=True"):
        run_batch(small_study(samples=2), InProcessBase(), tmp_path)
    assert (tmp_path / "table.csv").read_bytes() == before  # nothing touched
    other = run_batch(small_study(samples=2), InProcessBase(), tmp_path, overwrite=True)
    assert (other.resumed, other.executed) == (0, 4)  # the other study's runs are not reused
    assert json.loads((tmp_path / "study.json").read_text())["fingerprint"] != doc["fingerprint"]
    assert len(first.records) == 2 and len(other.records) == 4


def test_results_without_a_study_json_are_refused(tmp_path: Path) -> None:
    from rapm_cosim.common.errors import RefusedError

    (tmp_path / "table.csv").write_text("index\n")
    with pytest.raises(RefusedError, match="results without study.json: table.csv"):
        run_batch(small_study(samples=1), InProcessBase(), tmp_path)


def test_study_commands_refuse_another_study_and_report_resumed_runs(tmp_path: Path, capsys) -> None:
    from rapm_cosim.app.cli import main

    out = tmp_path / "mc"
    args = ["study", "montecarlo", "--out", str(out), "--stop-time", "0.05", "--controllers", "ctc"]
    assert main([*args, "--runs", "2"]) == 0
    first = (out / "summary.md").read_text()
    capsys.readouterr()
    assert main([*args, "--runs", "2"]) == 0
    assert "2 of 2 runs resumed" in capsys.readouterr().err
    assert main([*args, "--runs", "3"]) == 2
    err = capsys.readouterr().err
    assert "another study" in err and "pass --overwrite" in err and "another --out" in err
    assert (out / "summary.md").read_text() == first
    # another kind of study into the folder: refused too
    assert main(["study", "sweep", "--kind", "h", "--plants", "1", "--out", str(out), "--stop-time", "0.05",
                 "--controllers", "ctc"]) == 2
    assert main([*args, "--runs", "3", "--overwrite"]) == 0
    assert (out / "summary.md").read_text().startswith("Monte Carlo: 3 sampled plants")


def test_a_grid_study_is_summarised_per_grid_point_with_a_figure(tmp_path: Path) -> None:
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_file

    study = tmp_path / "grid.json"
    study.write_text(json.dumps({"name": "grid", "controllers": ["ctc"], "stop_time": 0.05,
                                 "grid": {"plant.m_payload": [0.0, 2.0]}}))
    rep = run_file(study, tmp_path / "out", Exec())
    rows = [ln for ln in rep.markdown.splitlines() if ln.startswith("| ctc @ ")]
    assert [r.split(" | ")[0] for r in rows] == ["| ctc @ plant.m_payload = 0.0", "| ctc @ plant.m_payload = 2.0"]
    assert rep.figures == [tmp_path / "out" / "study.png"] and rep.figures[0].stat().st_size > 1000


def test_the_bar_of_a_resumed_batch_counts_only_the_new_runs(monkeypatch) -> None:
    from rapm_cosim.app.progress import Progress

    monkeypatch.setenv("RAPM_COSIM_PROGRESS", "1")
    bar = Progress("study")
    bar.runs(900, 0, 1000)  # 900 resumed at once
    bar.runs(901, 0, 1000)
    d = bar.bar.format_dict
    assert d["initial"] == 900 and d["n"] == 901
    # one new run in one second is 1 run/s, not the 901 run/s of the resumed ones counted in
    assert "1.00run/s" in bar.bar.format_meter(**{**d, "elapsed": 1.0, "rate": None})
    bar.close()


def test_a_law_the_fmu_base_cannot_run_is_refused_before_any_run(tmp_path: Path) -> None:
    """A study of a law whose controller FMU is not beside the system (and is not the system's
    own controller's law) would run the system's own controller under that law's name."""
    from rapm_cosim.study.execute import Bundle, FmuBase

    bundle = Bundle({"rose-ctc.ssd": b"", "CtcController.fmu": b""})
    base = FmuBase("rose-ctc.ssd", bundle.digest, {"ctc": "CtcController.fmu"}, own_law="ctc")
    with pytest.raises(ParameterError) as err:
        run_batch(small_study(), base, tmp_path / "b", bundle=bundle)
    assert "rafsmsc" in str(err.value) and "RafsmscController.fmu" in str(err.value)
    assert not (tmp_path / "b" / "runs.jsonl").exists()
    # the system's own law needs no FMU beside it
    own = FmuBase("rose-ctc.ssd", bundle.digest, {"rafsmsc": "RafsmscController.fmu"}, own_law="ctc")
    from rapm_cosim.study.execute import missing_controllers

    assert missing_controllers(own, {"ctc", "rafsmsc"}) == []
    assert missing_controllers(own, {"rafsmsc-sampled"}) == ["rafsmsc-sampled"]


def test_a_study_file_sweeping_fewer_than_30_plants_says_so(tmp_path: Path) -> None:
    """Issue 19: sweeps over 30 plants by default; a study file's own ``samples`` stands, and its
    summary says when a grid point rests on fewer plants."""
    from rapm_cosim.app.studies import Exec
    from rapm_cosim.study.report import run_file

    spec = {"name": "few", "controllers": ["ctc"], "stop_time": 0.05, "grid": {"trajectory.omega": [1.0, 2.0]},
            "distributions": {"plant.m_payload": {"kind": "uniform", "lo": 0.0, "hi": 1.0}}, "samples": 2}
    study = tmp_path / "few.json"
    study.write_text(json.dumps(spec))
    md = run_file(study, tmp_path / "out", Exec()).markdown
    assert md.startswith("2 sampled plants per grid point (`samples = 2`), fewer than the 30 of the study "
                         "commands' sweeps: each point's median and p95 rest on 2 runs.\n\n")
    fixed = tmp_path / "fixed.json"
    fixed.write_text(json.dumps({k: v for k, v in spec.items() if k not in ("distributions", "samples")}))
    assert "fewer than the 30" not in run_file(fixed, tmp_path / "out2", Exec()).markdown  # no plants drawn


def test_a_busy_folder_is_refused_before_anything_is_removed_or_resumed(tmp_path: Path, caplog) -> None:
    """A second batch into a folder whose lock another holder has: refused (BusyError) with the
    resume log, the status and the table as they were, even with overwrite (it used to remove
    runs.jsonl and study.json before taking the lock), and without saying it resumed runs."""
    import logging

    from rapm_cosim.common.errors import BusyError
    from rapm_cosim.common.locks import locked

    run_batch(small_study(samples=1), InProcessBase(), tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    with locked(tmp_path, "study"):
        for study, overwrite in ((small_study(samples=2), True), (small_study(samples=1), False)):
            with caplog.at_level(logging.INFO, logger="rapm_cosim.study.engine"), \
                    pytest.raises(BusyError, match="in use by another study"):
                run_batch(study, InProcessBase(), tmp_path, overwrite=overwrite)
            assert "resumed" not in caplog.text
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def test_a_pool_worker_imports_this_package_whatever_sys_path_holds(tmp_path: Path, worker_processes,
                                                                   monkeypatch, caplog) -> None:
    """sys.path led by a folder holding a lean rapm_cosim (what a Python FMU run in process
    left: its resources/ folder): the pool's workers import this package all the same (the
    batch used to hang: the worker died with "No module named 'rapm_cosim.study'" before
    reading its start-up data), and sys.path is left as it was. A copy after this package's
    entry shadows nothing and stays (a checkout run beside a wheel install: that entry is
    site-packages, where numpy is)."""
    import logging

    lean, late = tmp_path / "resources", tmp_path / "site-packages"
    for folder in (lean, late):
        (folder / "rapm_cosim").mkdir(parents=True)
        (folder / "rapm_cosim" / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(lean))
    monkeypatch.setattr(sys, "path", [*sys.path, str(late)])
    path = list(sys.path)
    st = small_study(samples=1)
    with caplog.at_level(logging.INFO, logger="rapm_cosim.study.engine"):
        pool = run_batch(st, InProcessBase(), tmp_path / "pool", executor="pool", workers=1)
    assert sys.path == path
    assert pool.failed == 0
    assert table_rows(pool.table) == table_rows(run_batch(st, InProcessBase(), tmp_path / "serial").table)
    # an editable install's meta path finder provides the package before any entry: none shadowed
    if any(Path(e or ".", "rapm_cosim", "__init__.py").is_file() for e in path[1:-1]):
        assert f"hold another rapm_cosim first: {lean}" in caplog.text and str(late) not in caplog.text


def test_a_pool_worker_that_cannot_start_ends_the_batch_naming_the_cause(tmp_path: Path, worker_processes,
                                                                         monkeypatch) -> None:
    """A worker whose start fails (here a broken numpy in front of sys.path: the worker dies
    importing the engine) ends the batch with StudyError at once, not a hang nor retries;
    the status says failed."""
    broken = tmp_path / "broken"
    (broken / "numpy").mkdir(parents=True)
    (broken / "numpy" / "__init__.py").write_text("raise ImportError('a numpy that cannot be imported')\n")
    monkeypatch.syspath_prepend(str(broken))
    with pytest.raises(StudyError, match="a pool worker could not start: .*exited before it ran any code"):
        run_batch(small_study(samples=1), InProcessBase(), tmp_path / "pool", executor="pool", workers=1)
    assert json.loads((tmp_path / "pool" / "study.json").read_text())["status"] == "failed"


def test_a_signal_cancels_the_queued_runs_and_keeps_the_finished_records(tmp_path: Path, start_process) -> None:
    """SIGINT to a process running a pool batch: it ends with 130 and ``interrupted`` (the
    runs finished so far in runs.jsonl and counted in study.json), its workers are ended
    instead of running the queued runs (the batch used to wait for all of them, then drop
    their records), and a resume runs only the rest."""
    import psutil

    spec = {"controllers": ["ctc"], "samples": 40, "seed": 1, "stop_time": 0.5,
            "distributions": {"plant.fv_1": {"kind": "uniform", "lo": 0.0, "hi": 0.05}}}
    study = tmp_path / "s.json"
    study.write_text(json.dumps(spec))
    out = tmp_path / "out"
    code = ("import sys\n"
            "from rapm_cosim.common import interrupts\n"
            "from rapm_cosim.common.errors import Interrupted\n"
            "from rapm_cosim.study.engine import run_batch\n"
            "from rapm_cosim.study.execute import InProcessBase\n"
            "from rapm_cosim.study.spec import load_study\n"
            "interrupts.install()\n"
            "try:\n"
            f"    run_batch(load_study({str(study)!r}), InProcessBase(), {str(out)!r}, executor='pool', workers=1)\n"
            "except Interrupted as exc:\n"
            "    sys.exit(128 + exc.signum)\n")
    err = tmp_path / "stderr.txt"
    with err.open("w") as f:
        proc = start_process([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=f)
    log = out / "runs.jsonl"
    while not (log.exists() and log.read_text().strip()) and proc.poll() is None:
        time.sleep(0.05)
    # the pool's workers; not multiprocessing's resource tracker, which ends on its own once the
    # batch process has gone (it was seen still running at the check below)
    def command(p: psutil.Process) -> str:
        try:
            return " ".join(p.cmdline())
        except psutil.Error:
            return ""

    workers = [c for c in psutil.Process(proc.pid).children(recursive=True) if "resource_tracker" not in command(c)]
    signalled = time.monotonic()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 130, err.read_text()
    ended = time.monotonic() - signalled
    done = [json.loads(line) for line in log.read_text().splitlines()]
    # not a speed test: the queued runs, at the pace the first ones ran, would take far longer
    queued = (40 - len(done)) * min(r["wall_s"] for r in done)
    assert ended < queued / 2, f"{ended:.1f} s after the signal; the queued runs take about {queued:.1f} s"
    doc = json.loads((out / "study.json").read_text())
    assert doc["status"] == "interrupted" and doc["done"] == len(done) and 1 <= len(done) < 40

    def alive(p: psutil.Process) -> bool:
        try:
            return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False

    assert workers and not [p for p in workers if alive(p)]
    res = run_batch(load_study(study), InProcessBase(), out)
    assert res.resumed == len(done) and res.executed == 40 - len(done)
