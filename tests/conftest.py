"""Shared fixtures: the project's FMUs and the test fixture FMUs, built once per test session;
the fixtures through which tests build FMUs, start processes or use a C compiler; and the rule
that marks tests ``slow``.

The rule (``pytest_collection_modifyitems``): a test is slow when its fixture closure holds one
of ``SLOW_FIXTURES``, the fixtures that build FMUs, compile C, start processes or co-simulate
(and one long in-process computation, ``rafsmsc_sweep``). Nothing else marks a test slow. A
test that does such work in its body takes the fixture that does it (``build_fmu``,
``run_process``, ``start_process``, ``worker_processes``, ``c_compiler``, or an FMU fixture).

The guard (``pytest_runtest_protocol``) makes the entry points of that work fail in every test
that is not slow, so a test the rule misses fails loudly instead of making the fast subset
slow or needing a C compiler."""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Generator, Iterator
from pathlib import Path
from typing import Any

import pytest

FIXTURES = Path(__file__).parent / "fixtures"

#: Fixtures that build FMUs, compile C, start processes or co-simulate, by name (here and in the
#: test files). A test whose fixture closure holds one is marked slow; fixtures that depend on
#: one (``fmu_base``, ``places``, ...) need not be listed, the closure holds both.
SLOW_FIXTURES = frozenset({
    # this file
    "fmu_dir",           # build_all: every FMU of ``rapm-cosim build`` (test_clean_env.py has its own)
    "rogue_fmu",         # build_fmu
    "build_fmu",         # the tests that build an FMU themselves
    "run_process",       # subprocess.run
    "start_process",     # subprocess.Popen
    "worker_processes",  # run_batch's process pool or Dask LocalCluster
    "c_compiler",        # the tests that compile C themselves
    # test files
    "fmus",              # test_master.py: build_fmu; test_native_plant.py: fmu_dir
    "fx",                # test_master_fmi.py: build_fmu
    "hierarchy_dir",     # test_ssp_hierarchy.py: builds the fixture FMUs of tests/fixtures/ssp_hierarchy
    "native_discard",    # test_master_fmi.py: compiles tests/fixtures/native_cs
    "fmi3_fmus",         # test_fmi3.py, test_fmi3_swap.py: compile the FMI 3.0 C fixtures and FMI 2.0 ones
    "reference_fmus3",   # test_fmi3_reference.py: runs the Reference FMUs built for FMI 3.0 (RAPM_REFERENCE_FMUS3)
    "tool_fmus",         # test_tool_fmus.py: compiles the C fixtures of FMUs "from other tools"
    "lifecycle_fmus",    # test_lifecycle.py: compiles the C fixtures of the initialization quirks
    "corpus_quirk_fmus", # test_corpus_quirks.py: compiles the C fixtures that behave like corpus FMUs
    "me_fmu",            # test_native_plant.py: compiles tests/fixtures/native_me
    "host",              # test_c_host.py: compiles the C host
    "native_fmi3_fmus",  # test_native_fmi3.py: builds the native FMUs as FMI 2.0 and FMI 3.0
    "feedthrough3",      # test_native_fmi3.py: compiles NativeFeedthrough through the FMI 3.0 adapter
    "slow_system",       # test_hardening_native.py: compiles tests/fixtures/native_slow (a long step)
    "clean_python",      # test_clean_env.py: a venv, pip
    "ecos",              # test_ecos.py: the Ecos host (processes)
    "omsimulator",       # test_omsimulator.py, test_ssp_hierarchy.py: OMSimulator (RAPM_OMSIMULATOR; skips without it)
    "cpu_load",          # test_exit_stress.py: a busy process
    "wheel",             # test_packaging.py: pip wheel
    "python_env",        # test_python_loader.py: asks this Python for its libpython (a process)
    "py_fmi3_dir",       # test_fmi3_python.py: build --fmi-version 3 (pythonfmu3) into fmu_dir
    "host3",             # test_fmi3_python.py: compiles the FMI 3.0 C host
    "fmi1_fmus",         # test_fmu_kinds.py: compiles the FMI 1.0 C fixtures (tests/fixtures/native1_cs, native1_me)
    "types3_fmu",        # test_fmi3_types.py: compiles the FMI 3.0 every-type C fixture (native3_types)
    "reference_fmus",    # test_reference_fmus_me.py: runs the Reference FMUs, FMI 1.0/2.0/3.0 (RAPM_REFERENCE_FMUS)
    "me_event_fmus",     # test_fmu_kinds.py: compiles the model-exchange C fixtures with events (native_me_events, native3_me_events)
    # long computations in process (tens of seconds each)
    "rafsmsc_sweep",     # test_docs_tables.py: scripts/sweep_rafsmsc.py, about 50 s of closed-loop runs
})


def pytest_sessionstart(session: pytest.Session) -> None:
    """Fill matplotlib's font cache before any test: the first import in a fresh cache runs
    ``fc-list``, which the guard would otherwise charge to whichever fast test imports it first."""
    import matplotlib.font_manager  # noqa: F401


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark ``slow`` every test whose fixture closure holds one of SLOW_FIXTURES."""
    for item in items:
        if SLOW_FIXTURES.intersection(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


def _refuse(what: str) -> Callable[..., Any]:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        shown = ""
        if args and what == "subprocess.Popen":
            shown = f" {args[1]!r}" if len(args) > 1 else ""
        raise RuntimeError(f"a test not marked slow called {what}{shown}: take the fixture that does it "
                           f"(tests/conftest.py, SLOW_FIXTURES) so that the test is marked slow")
    return refuse


def _forbid_slow_work(mp: pytest.MonkeyPatch) -> None:
    """Make building FMUs, compiling, starting processes and co-simulating fail (undone by ``mp``)."""
    import multiprocessing.process
    import os

    import fmpy.fmi1
    import pythonfmu.builder
    import pythonfmu3.builder

    import rapm_cosim.build.fmus
    import rapm_cosim.build.pythonfmu_build
    import rapm_cosim.master.instances

    mp.setattr(subprocess.Popen, "__init__", _refuse("subprocess.Popen"))  # also subprocess.run, the C compiler
    for name in ("system", "fork", "posix_spawn", "posix_spawnp"):
        if hasattr(os, name):
            mp.setattr(os, name, _refuse(f"os.{name}"))
    mp.setattr(multiprocessing.process.BaseProcess, "start", _refuse("multiprocessing's Process.start"))
    mp.setattr(rapm_cosim.build.fmus, "_build_locked", _refuse("rapm_cosim.build.fmus.build_all (building)"))
    mp.setattr(rapm_cosim.build.pythonfmu_build, "build_fmu", _refuse("rapm_cosim.build.pythonfmu_build.build_fmu"))
    mp.setattr(pythonfmu.builder.FmuBuilder, "build_FMU", staticmethod(_refuse("pythonfmu's FmuBuilder.build_FMU")))
    mp.setattr(pythonfmu3.builder.FmuBuilder, "build_FMU", staticmethod(_refuse("pythonfmu3's FmuBuilder.build_FMU")))
    mp.setattr(rapm_cosim.master.instances.Instance, "__init__", _refuse("the co-simulation master (an FMU instance)"))
    mp.setattr(fmpy.fmi1._FMU, "__init__", _refuse("fmpy (loading an FMU's binary)"))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Generator[None, object, object]:
    """The guard: in a test that is not slow (its setup, including module and session fixtures
    set up for it, its call and its teardown), the slow work of ``_forbid_slow_work`` fails."""
    if item.get_closest_marker("slow") is not None:
        return (yield)
    with pytest.MonkeyPatch.context() as mp:
        _forbid_slow_work(mp)
        return (yield)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """A folder with every FMU of ``rapm-cosim build`` (Python FMUs and the native plant).
    Tests may add files to it but must not change the FMUs."""
    from rapm_cosim.build.fmus import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def rogue_fmu(tmp_path_factory):
    """A controller FMU with the controller's ports whose torques turn NaN from its parameter
    ``nan_at`` on (``tests/fixtures/fx_rogue_controller.py``), to exercise failure paths."""
    from rapm_cosim.build.pythonfmu_build import build_fmu

    deps = {f"tau_a{i}": ["x", "y", "vx", "vy", "x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d"] for i in (1, 2, 3)}
    return build_fmu(FIXTURES / "fx_rogue_controller.py", tmp_path_factory.mktemp("rogue"), dependencies=deps)


@pytest.fixture
def build_fmu() -> Callable[..., Path]:
    """``rapm_cosim.build.pythonfmu_build.build_fmu``, for tests that build an FMU themselves."""
    from rapm_cosim.build.pythonfmu_build import build_fmu

    return build_fmu


@pytest.fixture
def run_process() -> Callable[..., subprocess.CompletedProcess[Any]]:
    """``subprocess.run``, for tests that run a process (a script, ``python -c``, the CLI)."""
    return subprocess.run


@pytest.fixture
def start_process() -> Iterator[Callable[..., subprocess.Popen[Any]]]:
    """``subprocess.Popen``, for tests that start a process and talk to it or kill it; a process
    still running when the test ends is killed."""
    started: list[subprocess.Popen[Any]] = []

    def start(*args: Any, **kwargs: Any) -> subprocess.Popen[Any]:
        proc = subprocess.Popen(*args, **kwargs)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.fixture
def worker_processes() -> int:
    """The number of worker processes (``run_batch(..., workers=...)``) of the tests that run a
    batch on the process pool or on Dask."""
    return 2


@pytest.fixture
def c_compiler() -> list[str]:
    """The C compiler the build uses (``rapm_cosim.build.sources.c_compiler``), for tests that
    compile C themselves; fails if there is none."""
    from rapm_cosim.build.sources import c_compiler as find

    cc = find()
    if cc is None:
        pytest.fail("no C compiler ($CC, cc, gcc, clang): the slow tests need one")
    return cc


@pytest.fixture
def private_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A temporary folder of the test's own (TMPDIR) for this process and the processes it
    starts: what is left in it after the test was left behind."""
    import tempfile

    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setenv("TMPDIR", str(d))
    monkeypatch.setattr(tempfile, "tempdir", None)
    return d
