"""The run-folder protocol (rapm_cosim.sim.run_folder.RunFolder): lock, status document and
signals, used by run, simulate, paper, compare and the studies.

The signal cases: a signal inside the run is raised at the next step and leaves
``interrupted``; one that arrives after the last step leaves ``completed`` and is raised only
once that status is on disk; one that arrives while the interpreter exits is ignored, so the
command's exit code stands, no traceback is printed and no temporary FMU folder is left.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from rapm_cosim.common import interrupts
from rapm_cosim.common.errors import Interrupted, RefusedError
from rapm_cosim.common.locks import LOCK_NAME
from rapm_cosim.sim.metrics import Metrics
from rapm_cosim.sim.run_folder import RowsSeen, RunFolder


@pytest.fixture
def handlers() -> Iterator[None]:
    """SIGINT/SIGTERM routed to Interrupted (as the CLI does), restored afterwards."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    hook = sys.unraisablehook
    interrupts.install()
    yield
    for s, h in saved.items():
        signal.signal(s, h)
    sys.unraisablehook = hook
    interrupts.forget()  # a signal raised at once is also left pending (a lost raise acts later)


def _status(out: Path, name: str = "metrics.json") -> dict:
    return json.loads((out / name).read_text())


def test_a_run_goes_from_running_to_completed_and_returns_what_it_wrote(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with RunFolder(out, {"system": "s"}) as folder:
        assert _status(out)["status"] == "running" and _status(out)["pid"] == os.getpid()
        assert (out / LOCK_NAME).exists()
        folder.write_units({"time": "s", "a.x": "m"})
        doc = folder.finish("completed", rows=3, last_time=0.5)
    assert doc == _status(out)
    assert doc["status"] == "completed" and doc["completed"] is True and doc["system"] == "s"
    assert doc["rows"] == 3 and doc["units"]["last_time"] == "s" and doc["elapsed"] >= 0
    assert json.loads((out / "results.units.json").read_text())["units"] == {"time": "s", "a.x": "m"}
    assert not (out / LOCK_NAME).exists()


def test_without_a_folder_the_same_document_is_built_and_nothing_written(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with RunFolder(None, {"system": "s"}) as folder:
        assert folder.csv_path is None
        doc = folder.finish("terminated", metrics=None)
    assert doc["status"] == "terminated" and doc["completed"] is True
    assert list(tmp_path.iterdir()) == []


def test_an_exception_leaves_failed_with_its_message_and_the_partial_facts(tmp_path: Path) -> None:
    out = tmp_path / "run"
    seen = RowsSeen()
    with pytest.raises(ValueError, match="boom"), RunFolder(out, {}) as folder:
        folder.partial = lambda: (None, seen.facts())
        import numpy as np

        seen.add(np.array([[0.0, 1.0], [0.1, 2.0]]))
        raise ValueError("boom")
    m = _status(out)
    assert m["status"] == "failed" and m["error"] == "boom" and m["rows"] == 2 and m["last_time"] == 0.1
    assert not (out / LOCK_NAME).exists()


def test_an_earlier_result_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with RunFolder(out, {"n": 1}) as folder:
        folder.finish("completed")
    with pytest.raises(RefusedError, match="holds an earlier result"), RunFolder(out, {"n": 2}):
        pass
    assert _status(out)["n"] == 1
    with RunFolder(out, {"n": 3}, overwrite=True) as folder:
        folder.finish("completed")
    assert _status(out)["n"] == 3


def test_a_signal_inside_the_run_is_raised_at_the_next_step_and_leaves_interrupted(tmp_path: Path,
                                                                                 handlers: None) -> None:
    out = tmp_path / "run"
    metrics = Metrics(**{n: 0.0 for n in Metrics.names() if n != "bounded"}, bounded=True)
    with pytest.raises(Interrupted) as info, RunFolder(out, {}) as folder:
        folder.partial = lambda: (metrics, {"rows": 7})
        os.kill(os.getpid(), signal.SIGTERM)  # deferred: the handler only sets a flag
        assert interrupts.pending() == signal.SIGTERM
        folder.tick(0.1, 1.0)  # the next step raises it
        pytest.fail("tick did not raise the pending signal")
    assert info.value.signum == signal.SIGTERM
    m = _status(out)
    assert m["status"] == "interrupted" and m["error"].startswith("interrupted by SIGTERM") and m["rows"] == 7
    assert m["rms_e"] == 0.0  # the metrics of the rows so far
    assert not (out / LOCK_NAME).exists()


def test_a_signal_after_the_last_step_leaves_completed_and_is_raised_after_it(tmp_path: Path,
                                                                            handlers: None) -> None:
    out = tmp_path / "run"
    seen_on_disk: list[str] = []
    with pytest.raises(Interrupted) as info, RunFolder(out, {}) as folder:
        os.kill(os.getpid(), signal.SIGINT)  # after the loop, before the final status
        folder.finish("completed", rows=10)
        seen_on_disk.append(_status(out)["status"])
    assert info.value.signum == signal.SIGINT
    assert seen_on_disk == ["completed"] and _status(out)["status"] == "completed"
    assert not (out / LOCK_NAME).exists() and interrupts.pending() == 0


@pytest.mark.parametrize("ignore_at_exit", [True, False])
def test_a_signal_during_interpreter_exit_changes_nothing(fmu_dir: Path, tmp_path: Path, run_process,
                                                          ignore_at_exit: bool) -> None:
    """``rapm-cosim run`` whose process gets SIGTERM while the interpreter exits (from an atexit
    handler that runs before the removal of the FMU folders): exit 0, metrics.json completed, no
    traceback, no temporary folder left. The control case (``ignore_at_exit=False``: the
    signals are not ignored at exit) shows that the test sees the failure it guards against."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    script = textwrap.dedent(f"""
        import atexit, os, signal, sys, time
        from rapm_cosim.app import cli
        from rapm_cosim.common import interrupts

        def late():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)

        original = interrupts.ignore

        def ignore_then_signal():
            if {ignore_at_exit!r}:
                original()
            atexit.register(late)  # registered last: runs first at exit

        interrupts.ignore = ignore_then_signal
        sys.argv = ["rapm-cosim", "run", "rose-ctc", "--stop-time", "0.05", "--fmu-dir", {str(fmu_dir)!r},
                    "--out", {str(out)!r}]
        cli.entry()
    """)
    done = run_process([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "TMPDIR": str(tmp)})
    assert _status(out)["status"] == "completed"
    if ignore_at_exit:
        assert done.returncode == 0, done.stderr
        assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr
        assert list(tmp.iterdir()) == [], "temporary folders left behind"
    else:
        assert "Traceback" in done.stderr and "Interrupted" in done.stderr, "the control case shows the harm"


def _disk_full(*args: object, **kwargs: object) -> None:
    """What a write on a full disk raises: ENOSPC naming no file."""
    import errno

    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_names_the_file_and_the_final_status_replaces_running(tmp_path: Path, monkeypatch) -> None:
    """The disk fills during the run (results.csv named) and metrics.json cannot be written
    atomically any more (no space for its temporary file): the final status is written over
    the ``running`` one, in the space that file holds, instead of leaving ``running``."""
    import errno

    import rapm_cosim.common.atomic as atomic

    out = tmp_path / "o"
    with pytest.raises(OSError) as info, RunFolder(out, {"system": "s"}):
        monkeypatch.setattr(atomic.Path, "write_bytes", _disk_full)  # the temporary file of every atomic write
        raise OSError(errno.ENOSPC, "No space left on device", str(out / "results.csv"))
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["status"] == "failed" and doc["system"] == "s"
    assert doc["error"].startswith(f"the disk is full: {out / 'results.csv'} (No space left on device)")
    assert info.value.filename == str(out / "results.csv")
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]  # no temporary file left


def test_an_atomic_write_that_fills_the_disk_names_the_target(tmp_path: Path) -> None:
    import errno

    from rapm_cosim.common.atomic import atomic_output

    with pytest.raises(OSError) as info, atomic_output(tmp_path / "metrics.json"):
        _disk_full()
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(tmp_path / "metrics.json")
    assert list(tmp_path.iterdir()) == []


def test_rewrite_in_place_only_within_the_space_the_file_holds(tmp_path: Path) -> None:
    from rapm_cosim.common.atomic import rewrite_in_place

    p = tmp_path / "m.json"
    p.write_text("x" * 100)
    assert rewrite_in_place(p, b"short") and p.read_bytes() == b"short"
    assert not rewrite_in_place(p, b"y" * (os.stat(p).st_blocks * 512 + 1)) and p.read_bytes() == b"short"
    (tmp_path / "link").symlink_to(p)
    assert not rewrite_in_place(tmp_path / "link", b"z") and p.read_bytes() == b"short"
