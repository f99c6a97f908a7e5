"""Hosts exit cleanly, every time: ``rapm-cosim run`` launched again and again through subprocess
with captured output (where pythonfmu's exit use-after-free used to abort it with
``corrupted double-linked list``, see :mod:`rapm_cosim.build.python_loader`), and libcosim twenty
times in a row under CPU load, with and without freeing its execution before interpreter shutdown."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def rapm_cosim() -> list[str]:
    script = Path(sys.executable).with_name("rapm-cosim")
    if script.is_file():
        return [str(script)]
    found = shutil.which("rapm-cosim")
    return [found] if found else [sys.executable, "-c", "import sys; from rapm_cosim.app.cli import main; sys.exit(main())"]


def _runs() -> list[tuple[str, ...]]:
    runs: list[tuple[str, ...]] = []
    for _ in range(11):
        runs.append(("rose-ctc", "--stop-time", "0.2"))
        runs.append(("rose-rafsmsc", "--scenario", "uncertain", "--stop-time", "0.2"))
        runs.append(("rose-ctc", "--scenario", "noise", "--stop-time", "0.2", "--fmu", "plant=NATIVE"))
        runs.append(("rose-rafsmsc", "--scenario", "uncertain", "--stop-time", "0.2", "--fmu", "plant=NATIVE"))
    runs.append(("rose-rafsmsc", "--scenario", "uncertain", "--stop-time", "0.2", "--algorithm", "jacobi"))
    runs.append(("rose-ctc", "--scenario", "uncertain", "--stop-time", "0.2", "--algorithm", "jacobi",
                 "--fmu", "plant=NATIVE"))
    for _ in range(2):  # full runs of each system, Python and native plant
        runs.append(("rose-ctc", "--scenario", "disturbance"))
        runs.append(("rose-rafsmsc", "--scenario", "uncertain", "--fmu", "plant=NATIVE"))
    return runs


def test_rapm_cosim_run_exits_0_every_time(fmu_dir, tmp_path):
    runs = _runs()
    assert len(runs) == 50
    failures = []
    for n, args in enumerate(runs):
        args = tuple(a.replace("NATIVE", str(fmu_dir / "RapmPlantNative.fmu")) for a in args)
        cmd = [*rapm_cosim(), "run", *args, "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / f"run{n}")]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)
        if proc.returncode != 0 or not (tmp_path / f"run{n}" / "results.csv").is_file():
            failures.append((args, proc.returncode, proc.stderr[-1500:]))
    assert not failures, failures


def _libcosim_script(free_first: bool) -> str:
    spec = importlib.util.spec_from_file_location("_test_libcosim", HERE / "test_libcosim.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    script: str = module.LIBCOSIM_SCRIPT
    if not free_first:  # leave the execution to interpreter shutdown, where the abort was seen
        script = script.replace("del obs, ex\n", "")
        assert "del obs, ex" not in script
    return script


@pytest.fixture
def cpu_load():
    """A busy process beside the test (the intermittent abort was seen under CPU load)."""
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield busy
    finally:
        busy.kill()
        busy.wait()


def test_libcosim_exits_0_twenty_times_in_a_row_under_load(fmu_dir, tmp_path, cpu_load):
    from rapm_cosim.app.export import export_system

    scripts = {free: _libcosim_script(free) for free in (True, False)}
    ssps = {system: export_system(system, tmp_path / f"{system}.ssp", fmu_dir, "uncertain")
            for system in ("rose-ctc", "rose-rafsmsc")}
    failures = []
    for k in range(20):  # both systems, with and without freeing the execution first
        system, free = ("rose-ctc", "rose-rafsmsc")[k % 2], k % 4 < 2
        proc = subprocess.run([sys.executable, "-c", scripts[free], str(ssps[system]), str(round(0.5e9)), "500"],
                              capture_output=True, text=True, timeout=600, check=False)
        lines = proc.stdout.strip().splitlines()
        if proc.returncode != 0 or not lines or not lines[-1].startswith("{"):
            failures.append((k, system, free, proc.returncode, proc.stderr[-1500:]))
        assert cpu_load.poll() is None  # the load was there throughout
    assert not failures, failures
