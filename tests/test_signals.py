"""Signals, as a process sees them (rapm_cosim.common.interrupts, the one module that sets
handlers): a library import sets none; the command's start-up ends quietly with 128 + n; a
run through the Python API takes the signal between steps, writes ``interrupted`` and puts
back the program's own handlers; the Python stepping loop takes it after the step it came in;
a signal that lands where Python can only report it as unraisable is not printed and is
raised at the next check. Each case runs in a process of its own (they are slow tests).

The command line's cases (exit 130/143, ``interrupted`` with the rows kept, a second signal
during a step that does not return, a study's workers) are in test_hardening.py,
test_hardening_native.py, test_study_engine.py and test_fuzz.py.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _python(run_process, code: str, *args: str, env: dict[str, str] | None = None,
            script: Path | None = None) -> subprocess.CompletedProcess[str]:
    if script is not None:
        script.write_text(textwrap.dedent(code))
        cmd = [sys.executable, str(script), *args]
    else:
        cmd = [sys.executable, "-c", textwrap.dedent(code), *args]
    return run_process(cmd, capture_output=True, text=True, timeout=300, env=env or ENV)


def test_importing_the_package_sets_no_handler_and_imports_none_of_its_modules(run_process) -> None:
    done = _python(run_process, """
        import json, signal, sys
        import rapm_cosim
        print(json.dumps({"modules": sorted(m for m in sys.modules if m.startswith("rapm_cosim.")),
                          "sigint": signal.getsignal(signal.SIGINT) is signal.default_int_handler,
                          "sigterm": signal.getsignal(signal.SIGTERM) == signal.SIG_DFL,
                          "version": rapm_cosim.__version__}))
    """)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout)
    assert seen["modules"] == [] and seen["sigint"] and seen["sigterm"], seen


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_command_starts_ends_it_quietly(run_process, tmp_path: Path, sig: int) -> None:
    """A process named ``rapm-cosim`` (the console script) that gets a signal right after the
    package's import: 128 + n, no output. The same lines in a script of another name (a
    program importing the package) end by the signal's default: the start-up handlers are the
    command's only."""
    code = f"""
        import os, signal
        import rapm_cosim
        os.kill(os.getpid(), {int(sig)})
        print("went on", flush=True)
    """
    command = _python(run_process, code, script=tmp_path / "rapm-cosim")
    assert (command.returncode, command.stdout, command.stderr) == (128 + sig, "", "")
    program = _python(run_process, code, script=tmp_path / "program.py")
    if sig == signal.SIGTERM:
        assert program.returncode == -sig
    else:
        assert "KeyboardInterrupt" in program.stderr and "went on" not in program.stdout


def test_a_signal_in_a_weakref_callback_is_not_printed_and_is_raised_at_the_next_check(run_process) -> None:
    """A signal that lands in a weakref callback (importlib's module-lock callback, a
    WeakSet's) raises ``Interrupted`` where the interpreter can only report it as unraisable
    ("Exception ignored in ...", with a traceback, seen by tests/test_fuzz.py): while the
    command's handlers are set it is not printed and the next check raises it; any other
    unraisable exception is printed as before, and so is that one once the command is done."""
    done = _python(run_process, """
        import gc, os, signal, weakref
        from rapm_cosim.common import interrupts
        from rapm_cosim.common.errors import Interrupted

        class Thing:
            pass

        def signalled(_ref):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler runs here, inside the callback
                pass

        def drop(callback):
            thing = Thing()
            ref = weakref.ref(thing, callback)
            del thing
            gc.collect()
            return ref() is None

        interrupts.install()
        assert drop(signalled)
        print("after the callback", flush=True)
        try:
            interrupts.check()
        except Interrupted as exc:
            print("raised by the check:", exc.signum, flush=True)
        assert drop(lambda _ref: 1 / 0)  # printed: not a signal
        interrupts.forget()  # the command is done: nothing would raise it later, so it is printed
        assert drop(signalled)
        print("end", flush=True)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["after the callback", f"raised by the check: {int(signal.SIGTERM)}", "end"]
    assert done.stderr.count("Exception ignored") == 2, done.stderr
    assert "ZeroDivisionError" in done.stderr and "Interrupted" in done.stderr.split("ZeroDivisionError", 1)[1]


API_RUN = """
    import json, os, signal, sys
    import rapm_cosim as rc
    from rapm_cosim.common.errors import Interrupted

    def mine(signum, frame):
        print("the program's handler", flush=True)

    signal.signal(signal.SIGTERM, mine)
    sigint = signal.getsignal(signal.SIGINT)
    sent = []

    def progress(t, stop):
        if not sent:
            sent.append(t)
            os.kill(os.getpid(), signal.SIGTERM)

    try:
        rc.run(sys.argv[1], sys.argv[2], fmu_dir=sys.argv[3], stop_time=0.5, progress=progress)
        print("completed", flush=True)
    except Interrupted as exc:
        print(json.dumps({"signum": exc.signum, "restored": signal.getsignal(signal.SIGTERM) is mine
                          and signal.getsignal(signal.SIGINT) is sigint}), flush=True)
"""


@pytest.mark.parametrize("loop", ["c", "python"])
def test_a_run_through_the_api_takes_a_signal_and_puts_back_the_programs_handlers(
        fmu_dir: Path, run_process, tmp_path: Path, loop: str) -> None:
    """``rc.run`` in a program with its own SIGTERM handler: a SIGTERM during the run (sent from
    its first progress report, after 100 rows) is taken after the next step, by either loop
    (``Interrupted`` raised from ``rc.run``, ``interrupted`` in metrics.json with 101 rows),
    the program's handlers are back afterwards, and its handler did not see the run's signal."""
    out = tmp_path / "run"
    done = _python(run_process, API_RUN, "rose-ctc-native", str(out), str(fmu_dir),
                   env=dict(ENV, RAPM_COSIM_LOOP=loop))
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.splitlines()[-1])
    assert seen == {"signum": int(signal.SIGTERM), "restored": True}, done.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["error"].startswith("interrupted by SIGTERM"), m
    assert m["rows"] == 101  # sent at the first progress report, after 100 rows: taken after the next step


def test_the_python_loop_takes_a_signal_after_the_step_it_came_in(fmu_dir: Path, run_process,
                                                                  tmp_path: Path) -> None:
    """The Python stepping loop (``RAPM_COSIM_LOOP=python``) with a SIGTERM that arrives in
    the step of row 37 (sent when that row is recorded): the run stops after that step, with
    37 rows, not at the end of the block of ``report_every`` (100) steps."""
    out = tmp_path / "run"
    done = _python(run_process, """
        import os, signal, sys
        import rapm_cosim as rc
        from rapm_cosim.common.errors import Interrupted
        from rapm_cosim.master.results import ResultRecorder

        add = ResultRecorder.add
        rows = []

        def add_and_signal(self, row, missing=()):
            add(self, row, missing)
            rows.append(row[0])
            if len(rows) == 37:
                os.kill(os.getpid(), signal.SIGTERM)

        ResultRecorder.add = add_and_signal
        try:
            rc.run("rose-ctc-native", sys.argv[1], fmu_dir=sys.argv[2], stop_time=0.5)
        except Interrupted:
            print("interrupted", len(rows), flush=True)
    """, str(out), str(fmu_dir), env=dict(ENV, RAPM_COSIM_LOOP="python"))
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["interrupted", "37"], done.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["rows"] == 37, m
    assert len((out / "results.csv").read_text().splitlines()) == 1 + 37
