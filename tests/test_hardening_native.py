"""Issue 29, the C side: the C loop's cache loads only what this process compiled or verified
(a private folder, no links followed, the digest recorded when it was compiled), and the
master checks what the loop returns (planted, truncated, symlinked, world-writable caches)."""

from __future__ import annotations

import ctypes
import json
import logging
import math
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from rapm_cosim.master import c_loop

ROOT = Path(__file__).resolve().parents[1]
#: a loop that "completes" every block in one step: what a planted library could do
PLANTED = """
typedef struct { long step, component, call, status; } Failure;
long rapm_cosim_loop(void *c, long n, int gs, double t0, double h, long k0, long k1, double *v, long nv,
                     double *rows, const long *after, long na, Failure *failure) {
    failure->call = 0;
    return 1;
}
"""


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``$RAPM_COSIM_CACHE`` in a folder of the test's own, so ``library()`` looks at it afresh
    (what this process loaded from another folder is not this one's)."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("RAPM_COSIM_CACHE", str(folder))
    return folder


#: ``c_loop.library()`` as a later process of the same user calls it: whether a loop is loaded,
#: and the libraries ctypes is asked to load
_LATER_PROCESS = """
import ctypes, json
from rapm_cosim.master import c_loop
seen, real = [], ctypes.CDLL
ctypes.CDLL = lambda name, *args, **kw: (seen.append(str(name)), real(name, *args, **kw))[1]
print(json.dumps([c_loop.library() is not None, seen]))
"""


def _in_a_later_process(run_process: Any) -> tuple[bool, list[str]]:
    out = run_process([sys.executable, "-c", _LATER_PROCESS], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    loaded, seen = json.loads(out.stdout.splitlines()[-1])
    return loaded, seen


@pytest.fixture
def no_compiler(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.delenv("CC", raising=False)


@pytest.fixture
def loads(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The libraries ctypes is asked to load (each still loaded)."""
    seen: list[str] = []
    real = ctypes.CDLL

    def spy(name: str, *args: object, **kw: object) -> ctypes.CDLL:
        seen.append(name)
        return real(name, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(ctypes, "CDLL", spy)
    return seen


def _name() -> str:
    """The cache's file name of the loop of this source (as the cache names it)."""
    import hashlib

    key = hashlib.sha256(c_loop.SOURCE.read_bytes() + " ".join(c_loop.CFLAGS).encode()
                         + sys.platform.encode()).hexdigest()[:16]
    return f"c_loop-{key}.so"


def _plant(folder: Path, data: bytes, *, digest: bool = True, mode: int = 0o700) -> Path:
    """``data`` as the cached library (with a matching sidecar when ``digest``)."""
    import hashlib

    folder.mkdir(mode=mode, exist_ok=True)
    os.chmod(folder, mode)
    lib = folder / _name()
    lib.write_bytes(data)
    if digest:
        (folder / f"{lib.name}.sha256").write_text(f"{hashlib.sha256(data).hexdigest()}  {lib.name}\n")
    return lib


# ------------------------------------------------------------------------------ the cache, no compiler
def test_a_library_in_a_world_writable_cache_is_never_loaded(cache: Path, no_compiler: None, loads: list[str],
                                                             caplog: pytest.LogCaptureFixture) -> None:
    _plant(cache, b"\x7fELF planted", mode=0o777)
    with caplog.at_level(logging.DEBUG, logger="rapm_cosim.master.c_loop"):
        assert c_loop.library() is None  # nothing trusted, nothing to compile with: the Python loop
    assert loads == []


def test_a_cache_folder_that_is_a_link_is_never_read(cache: Path, tmp_path: Path, no_compiler: None,
                                                     loads: list[str]) -> None:
    elsewhere = tmp_path / "elsewhere"
    _plant(elsewhere, b"\x7fELF planted")
    cache.symlink_to(elsewhere)
    assert c_loop.library() is None
    assert loads == []


def test_a_library_that_is_a_link_is_never_followed(cache: Path, tmp_path: Path, no_compiler: None,
                                                    loads: list[str]) -> None:
    real = _plant(tmp_path / "elsewhere", b"\x7fELF planted")
    cache.mkdir(mode=0o700)
    (cache / real.name).symlink_to(real)
    (cache / f"{real.name}.sha256").write_bytes((real.parent / f"{real.name}.sha256").read_bytes())
    assert c_loop.library() is None
    assert loads == []


@pytest.mark.parametrize("damage", ["truncated", "no-digest", "other-digest"])
def test_a_library_that_does_not_match_its_recorded_digest_is_never_loaded(cache: Path, no_compiler: None,
                                                                           loads: list[str], damage: str) -> None:
    lib = _plant(cache, b"\x7fELF" + bytes(range(256)) * 40, digest=damage != "no-digest")
    if damage == "truncated":
        os.truncate(lib, 1000)
    elif damage == "other-digest":
        (cache / f"{lib.name}.sha256").write_text(f"{'0' * 64}  {lib.name}\n")
    assert c_loop.library() is None
    assert loads == []


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a folder to another user needs root")
def test_a_cache_owned_by_another_user_is_never_read(cache: Path, no_compiler: None, loads: list[str]) -> None:
    lib = _plant(cache, b"\x7fELF planted")
    for path in (cache, lib, cache / f"{lib.name}.sha256"):
        os.chown(path, 12345, 12345)
    assert c_loop.library() is None
    assert loads == []


def test_a_verified_library_that_does_not_load_is_reported_without_a_crash(cache: Path, no_compiler: None,
                                                                            loads: list[str],
                                                                            caplog: pytest.LogCaptureFixture) -> None:
    _plant(cache, b"not a shared library at all")  # the digest matches: checked, then refused by the loader
    with caplog.at_level(logging.WARNING, logger="rapm_cosim.master.c_loop"):
        assert c_loop.library() is None
    assert len(loads) == 1 and not loads[0].startswith(str(cache))  # a private copy, not the cached path
    assert "does not load" in caplog.text


# ------------------------------------------------------------------------------ the cache, compiled
def test_a_compiled_loop_is_cached_with_its_digest_and_reused(cache: Path, c_compiler: list[str],
                                                              loads: list[str], run_process: Any) -> None:
    assert c_loop.library() is not None
    lib = cache / _name()
    assert (os.stat(cache).st_mode & 0o077) == 0 and lib.is_file()
    digest = subprocess.run(["sha256sum", "-c", f"{lib.name}.sha256"], cwd=cache, capture_output=True, text=True)
    assert digest.returncode == 0, digest.stdout + digest.stderr
    stamp = os.stat(lib).st_mtime_ns
    loaded, later = _in_a_later_process(run_process)
    assert loaded and os.stat(lib).st_mtime_ns == stamp  # read, not compiled again
    assert len(loads) == 1 and len(later) == 1  # once per process, each time a private copy, never the cached path
    assert all(not name.startswith(str(cache)) for name in loads + later)


def test_a_truncated_cached_library_is_compiled_again(cache: Path, c_compiler: list[str], run_process: Any) -> None:
    assert c_loop.library() is not None
    lib = cache / _name()
    whole = lib.read_bytes()
    os.truncate(lib, len(whole) // 3)
    loaded, _ = _in_a_later_process(run_process)
    assert loaded
    assert lib.read_bytes() == whole  # the same compiler, the same bytes


def test_a_world_writable_cache_is_left_alone_and_the_loop_compiled_for_the_process(
        cache: Path, c_compiler: list[str], caplog: pytest.LogCaptureFixture) -> None:
    _plant(cache, b"\x7fELF planted", mode=0o777)
    with caplog.at_level(logging.WARNING, logger="rapm_cosim.master.c_loop"):
        assert c_loop.library() is not None
    assert f"the C loop cache {cache} cannot be trusted (writable by others (mode 777))" in caplog.text
    assert (cache / _name()).read_bytes() == b"\x7fELF planted"  # not written to, not loaded


def test_a_loop_that_returns_fewer_steps_than_asked_stops_the_run(cache: Path, c_compiler: list[str],
                                                                  tmp_path: Path, fmu_dir: Path) -> None:
    """The planted loop, loaded as if verified (its own digest beside it): the master sees
    that it returned 1 step of the block asked and stops, instead of 'completing' the run."""
    src = tmp_path / "planted.c"
    src.write_text(PLANTED)
    out = tmp_path / "planted.so"
    subprocess.run([*c_compiler, "-shared", "-fPIC", str(src), "-o", str(out)], check=True)
    _plant(cache, out.read_bytes())
    env = dict(os.environ, PYTHONPATH=str(ROOT), RAPM_COSIM_CACHE=str(cache))
    done = subprocess.run([sys.executable, "-m", "rapm_cosim", "run", "rose-ctc-native", "--fmu-dir", str(fmu_dir),
                           "--stop-time", "0.5", "--out", str(tmp_path / "run")], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "the master's C loop returned 1 steps of the" in done.stderr
    assert '"status": "failed"' in (tmp_path / "run" / "metrics.json").read_text()


# ------------------------------------------------------------------------------ bounded samples per step
def test_a_controller_refuses_a_sample_period_below_the_floor() -> None:
    from rapm_cosim.common.errors import ParameterError
    from rapm_cosim.fmu.components import COMPONENTS

    for model in ("CtcController", "RafsmscController", "CtcSampledController", "RafsmscSampledController"):
        comp = COMPONENTS[model]()
        comp.set("h", 1e-300)  # (long)(1e-3 / 1e-300) overflowed in the native twins
        with pytest.raises(ParameterError, match=r"h = 1e-300 is invalid: expected a sample period >= "
                                                 r"MIN_SAMPLE_PERIOD = 1e-06 s"):
            comp.outputs_at_start()
        comp.set("h", 1e-6)
        comp.outputs_at_start()  # the floor itself is allowed


@pytest.mark.parametrize("h", [10.001, 1e300, math.inf])
def test_a_controller_refuses_more_samples_per_step_than_the_bound_before_the_first(h: float) -> None:
    from rapm_cosim.common.errors import ParameterError
    from rapm_cosim.fmu.components import COMPONENTS, MAX_SAMPLES_PER_STEP

    comp = COMPONENTS["CtcController"]()
    comp.enter_initialization_mode(0.0)
    comp.values.update(x=0.3, y=0.25, x_d=0.3, y_d=0.25, vx_d=0.1)
    comp.exit_initialization_mode()
    assert MAX_SAMPLES_PER_STEP == 10_000
    with pytest.raises(ParameterError, match=r"communication step = .* is invalid: expected at most "
                                             r"MAX_SAMPLES_PER_STEP = 10000 sample periods of the controller's "
                                             r"h = 0.001 s"):
        comp.step(0.0, h)
    comp.step(0.0, 1e-3 * 3)  # 3 samples: accepted


def test_too_many_samples_per_step_are_refused_before_the_run(fmu_dir: Path, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """A system whose step is 50 000 controller periods: exit 2 before anything is written."""
    from rapm_cosim.app.building import write_systems
    from rapm_cosim.app.cli import main

    write_systems(fmu_dir)
    ssd = fmu_dir / "rose-ctc-native-coarse.ssd"
    ssd.write_text((fmu_dir / "rose-ctc-native.ssd").read_text()  # the OSP and the OpenModelica step
                   .replace('baseStepSize="0.001"', 'baseStepSize="0.05"').replace('stepSize="0.001"', 'stepSize="0.05"'))
    out = tmp_path / "run"
    code = main(["run", str(ssd), "--param", "controller.h=1e-6", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "controller.h = 1e-06 is invalid: expected a sample period [s] that divides the communication step 0.05 s" in err
    assert "at most MAX_SAMPLES_PER_STEP = 10000" in err
    assert not out.exists()


# ------------------------------------------------------------------------------ Python FMUs and the host
HOST_SCRIPT = """
import importlib.util, json, multiprocessing, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def main():
    before = list(sys.path)
    had = "rapm_cosim" in sys.modules
    for fmu in sys.argv[1:]:
        md = read_model_description(fmu)
        where = extract(fmu)
        for i in range(2):  # pythonfmu adds the resources folder at every instantiation
            s = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=f"i{i}")
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            s.terminate()
            s.freeInstance()
    import rapm_cosim
    import rapm_cosim.study  # the host's whole package, not an FMU's lean copy
    with multiprocessing.get_context("spawn").Pool(1) as pool:  # a spawned worker inherits sys.path
        worker = pool.apply(importlib.util.find_spec, ("rapm_cosim.study",)) is not None
    print(json.dumps({"had": had, "same_path": sys.path == before, "added": [p for p in sys.path if p not in before],
                      "file": rapm_cosim.__file__, "worker": worker}))


if __name__ == "__main__":
    main()
"""


def test_python_fmus_leave_the_hosts_sys_path_and_run_its_installed_package(fmu_dir: Path, tmp_path: Path) -> None:
    import json

    script = tmp_path / "host.py"
    script.write_text(HOST_SCRIPT)
    fmus = [str(fmu_dir / f"{m}.fmu") for m in ("RoseTrajectory", "CtcController", "RapmPlant")]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, str(script), *fmus], env=env, capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert not seen["had"]  # rapm_cosim was first imported by the FMUs
    assert seen["same_path"], seen["added"]
    assert Path(seen["file"]).resolve() == (ROOT / "rapm_cosim" / "__init__.py").resolve()  # the installed one
    assert seen["worker"]


FREE_SCRIPT = """
import json, os, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def load(fmu, name):
    md = read_model_description(fmu)
    where = extract(fmu)
    s = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    return s, where


def from_fmus(wheres):
    folders = tuple(os.path.join(f, "") for w in wheres for f in (w, os.path.realpath(w)))
    return sorted(n for n, m in list(sys.modules.items()) if str(getattr(m, "__file__", "") or "").startswith(folders))


host = None
if sys.argv[1] == "host-first":
    import rapm_cosim as host
a, where_a = load(sys.argv[2], "a")
b, where_b = load(sys.argv[3], "b")
wheres = [where_a, where_b]
both = from_fmus(wheres)
a.terminate()
a.freeInstance()
one = from_fmus(wheres)
b.terminate()
b.freeInstance()
after = from_fmus(wheres)
import rapm_cosim.study
print(json.dumps({"both": both, "one": one, "after": after, "study": rapm_cosim.study.__file__,
                  "same": sys.modules["rapm_cosim"] is host if host is not None else None}))
"""


@pytest.mark.parametrize("first", ["fmus-first", "host-first"])
def test_python_fmus_leave_no_module_of_theirs_once_the_last_instance_is_freed(
        fmu_dir: Path, tmp_path: Path, run_process, first: str) -> None:
    """Two Python FMUs loaded through fmpy in one process share their modules (pythonfmu runs
    them in one interpreter): freeing one leaves them all; freeing the last takes every module
    imported from the FMUs' resources folders (the slave scripts, their prelude, an FMU's copy
    of rapm_cosim) out of sys.modules, so the host's ``import rapm_cosim.study`` then finds its
    own package; a ``rapm_cosim`` the host imported first stays the same module."""
    import json

    script = tmp_path / "host.py"
    script.write_text(FREE_SCRIPT)
    fmus = [str(fmu_dir / f"{m}.fmu") for m in ("CtcController", "RoseTrajectory")]
    done = run_process([sys.executable, str(script), first, *fmus], env=dict(os.environ, PYTHONPATH=str(ROOT)),
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert {"ctc_controller_fmu", "rose_trajectory_fmu", "rapm_cosim_bundle"} <= set(seen["both"]), seen
    assert seen["one"] == seen["both"]  # the other FMU still runs them
    assert seen["after"] == []
    assert Path(seen["study"]).resolve().is_relative_to((ROOT / "rapm_cosim").resolve())
    if first == "host-first":
        assert seen["same"] is True
        assert not [m for m in seen["both"] if m == "rapm_cosim" or m.startswith("rapm_cosim.")]  # the FMUs ran the host's


# ------------------------------------------------------------------------------ signals during a long step
SLOW_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="slow">
  <ssd:System name="slow">
    <ssd:Elements>
      <ssd:Component name="slow" source="NativeSlow.fmu" type="application/x-fmu-sharedlibrary">
        <ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="1.0"/>
</ssd:SystemStructureDescription>
"""


@pytest.fixture(scope="module")
def slow_system(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An .ssd of NativeSlow (tests/fixtures/native_slow, hand-written C): y = t, each step from
    ``block_at`` on takes ``block_for`` seconds of wall clock and never looks at signals."""
    from rapm_cosim.build.native import build_native_fixture

    where = tmp_path_factory.mktemp("slow")
    build_native_fixture(where, ROOT / "tests" / "fixtures" / "native_slow", "CoSimulation")
    (where / "slow.ssd").write_text(SLOW_SSD)
    return where / "slow.ssd"


def _slow_run(slow_system: Path, tmp_path: Path, out: Path, block_for: float, loop: str) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp_path), RAPM_COSIM_LOOP=loop,
               NATIVE_SLOW_MARK=str(out.with_suffix(".mark")))
    return subprocess.Popen([sys.executable, "-m", "rapm_cosim", "run", str(slow_system), "--step", "0.01",
                             "--param", "slow.block_at=0.5", "--param", f"slow.block_for={block_for}",
                             "--out", str(out)], env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _inside_the_slow_step(proc: subprocess.Popen[str], mark: Path) -> None:
    """Wait until the FMU's slow step began (it creates ``mark``)."""
    import time

    end = time.monotonic() + 120
    while not mark.exists():
        if proc.poll() is not None or time.monotonic() > end:
            raise AssertionError(f"no slow step began: exit {proc.poll()}")
        time.sleep(0.02)


def _final(out: Path) -> dict:
    import json

    return json.loads((out / "metrics.json").read_text())


@pytest.fixture
def slow_runs() -> Iterator[list[subprocess.Popen[str]]]:
    """The runs a test starts, killed if a failed test left one alive (a slow step lasts a minute)."""
    procs: list[subprocess.Popen[str]] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.parametrize("loop", ["c", "python"])
def test_a_second_signal_during_a_step_that_does_not_return_ends_the_run_at_once(
        slow_system: Path, tmp_path: Path, loop: str, slow_runs: list[subprocess.Popen[str]]) -> None:
    """Two signals while an FMU's step runs for a minute: the process ends within a few
    seconds (the watcher, interrupts.GRACE), metrics.json says interrupted, results.csv
    ends with a complete row, no lock and no temporary folder are left."""
    import random

    from rapm_cosim.common.locks import LOCK_NAME

    rng = random.Random(29 + len(loop))
    for i in range(2):
        sig = rng.choice((signal.SIGINT, signal.SIGTERM))
        out = tmp_path / f"run{i}"
        proc = _slow_run(slow_system, tmp_path, out, 60.0, loop)
        slow_runs.append(proc)
        _inside_the_slow_step(proc, out.with_suffix(".mark"))
        proc.send_signal(sig)
        # a second one once the first was delivered (two sent at once merge into one pending
        # signal): sent again every 0.25 s while the process lives, for at most 30 s
        for _ in range(120):
            try:
                proc.wait(timeout=0.25)
                break
            except subprocess.TimeoutExpired:
                proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)  # the step alone would take 60 s
        case = f"{loop} {signal.Signals(sig).name}: exit {proc.returncode}: {err[-2000:]}"
        assert proc.returncode == 128 + sig, case
        doc = _final(out)
        assert doc["status"] == "interrupted" and "twice during a step that did not return" in doc["error"], doc
        assert out.joinpath("results.csv").read_bytes().endswith(b"\n"), case
        assert not (out / LOCK_NAME).exists(), case
        assert not [p for p in tmp_path.iterdir() if p.name.startswith("rapm_cosim_fmus_")], case
        assert "Traceback" not in err, case


def test_a_first_signal_during_a_long_step_of_the_c_loop_is_taken_after_that_step(
        slow_system: Path, tmp_path: Path, slow_runs: list[subprocess.Popen[str]]) -> None:
    """The C loop polls the stop request after each step: a SIGTERM during the slow step ends
    the run after it (not after the C loop's block of up to 512 steps), with its rows."""
    out = tmp_path / "run"
    proc = _slow_run(slow_system, tmp_path, out, 2.0, "c")
    slow_runs.append(proc)
    _inside_the_slow_step(proc, out.with_suffix(".mark"))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)  # all 50 slow steps would take 100 s
    assert proc.returncode == 143, err[-2000:]
    doc = _final(out)
    assert doc["status"] == "interrupted" and doc["error"].startswith("interrupted by SIGTERM"), doc
    assert 51 <= doc["rows"] <= 54, doc  # the 50 fast steps, the slow one it was in, the final row
