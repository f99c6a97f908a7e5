"""Fuzz (issue 17), bounded in count and time (about a minute for the file):

* signals at random moments of many short runs: each run ends 0, 130 (SIGINT) or 143
  (SIGTERM), never with a traceback, and leaves no lock; once ``metrics.json`` exists it
  holds a final status that matches the exit code; the same from the exec on (most signals
  during start-up, ``-m`` and the console script): only while CPython itself starts may a
  run end by the signal or CPython's own start-up error, and then nothing of ours exists;
* mutated ``.ssd``, ``.ssv`` and ``modelDescription.xml`` files: each command ends 0 or 2
  (1 only for a run that started and failed, with the component and the time), never with
  a traceback, an internal error or a signal.

The seed is ``RAPM_COSIM_FUZZ_SEED`` (default: a fixed one); a failure names it and the case.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from rapm_cosim.app.cli import main
from rapm_cosim.common.locks import LOCK_NAME

ROOT = Path(__file__).resolve().parents[1]
SEED = int(os.environ.get("RAPM_COSIM_FUZZ_SEED", "17"))
FINAL = {"completed", "terminated", "failed", "interrupted"}


def _wait_until(condition: Callable[[], bool], timeout: float = 60.0) -> bool:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


def _rows(csv: Path) -> int:
    try:
        return max(0, csv.read_bytes().count(b"\n") - 1)
    except OSError:
        return 0


def _status(out: Path) -> str | None:
    try:
        return json.loads((out / "metrics.json").read_text()).get("status")
    except (OSError, ValueError):
        return None


# ------------------------------------------------------------------------------ signals
#: when the signal is sent: at once (interpreter start-up, planning), once the folder is
#: locked (``metrics.json`` running), after the first rows, after many rows, never
MOMENTS = ("at-once", "running", "first-rows", "many-rows", "none")


def test_signals_at_random_moments_of_short_runs(fmu_dir: Path, tmp_path: Path, start_process: Any) -> None:
    rng = random.Random(SEED)
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp_path))
    outcomes: list[tuple[str, str, int, str | None]] = []
    started = time.monotonic()
    for i in range(16):
        if time.monotonic() - started > 40:
            break  # bounded in time on a loaded machine
        moment = MOMENTS[i % len(MOMENTS)] if i < len(MOMENTS) else rng.choice(MOMENTS)
        sig = rng.choice((signal.SIGINT, signal.SIGTERM))
        out = tmp_path / f"run{i}"
        proc = start_process([sys.executable, "-m", "rapm_cosim", "run", "rose-ctc", "--fmu-dir", str(fmu_dir),
                              "--out", str(out), "--stop-time", str(rng.choice((0.3, 1.0, 2.0)))],
                             env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        many = rng.randint(50, 1500)
        cond = {"at-once": lambda: True,
                "running": lambda: _status(out) == "running",
                "first-rows": lambda: _rows(out / "results.csv") > 0,
                "many-rows": lambda: _rows(out / "results.csv") > many,
                "none": lambda: False}[moment]
        _wait_until(lambda: cond() or proc.poll() is not None, 60)
        if moment != "none" and proc.poll() is None:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        code = proc.returncode
        status = _status(out)
        case = f"seed {SEED}, run {i}: {moment} {signal.Signals(sig).name} -> exit {code}, status {status}: {err[-500:]}"
        outcomes.append((moment, signal.Signals(sig).name, code, status))
        if moment == "at-once" and code == -sig:
            code = 128 + sig  # killed before the interpreter ran a line: what a shell reports as 128 + n
        assert code in (0, 130, 143), case
        assert "Traceback" not in err and "internal error" not in err, case
        assert not (out / LOCK_NAME).exists(), case
        if code == 0:
            assert status == "completed", case
        elif status is not None:  # no metrics.json: the signal came before the folder was made
            # interrupted; or completed when the signal came after the last step (raised
            # once the final status is on disk, RunFolder)
            assert status in ("interrupted", "completed"), case
    print("signal fuzz:", outcomes)
    assert len(outcomes) >= len(MOMENTS)
    assert {c for _, _, c, _ in outcomes} & {130, 143}, outcomes  # some runs were interrupted


#: pip's console script, as ``pip install`` writes ``rapm-cosim`` (its name is what counts)
CONSOLE_SCRIPT = """import re
import sys
from rapm_cosim.app.cli import entry
if __name__ == '__main__':
    sys.argv[0] = re.sub(r'(-script\\.pyw|\\.exe)?$', '', sys.argv[0])
    sys.exit(entry())
"""


def test_signals_at_random_early_times(fmu_dir: Path, tmp_path: Path, start_process: Any) -> None:
    """SIGINT/SIGTERM from the exec of ``python -m rapm_cosim run`` (and of the console script)
    on, most of them before the run folder exists: each run ends 0, 130 or 143 without a
    traceback, or, only while CPython itself starts (before the first line of
    rapm_cosim/__init__.py), by the signal or CPython's "Fatal Python error: init_..." (exit 1,
    no frame of ours); in every case nothing of ours is left (no folder, no lock, no temporary
    folder) unless it holds a final status. docs/cosimulation.md, "Signals", has the numbers."""
    rng = random.Random(SEED + 1)
    script = tmp_path / "rapm-cosim"
    script.write_text(CONSOLE_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def command(i: int, out: Path) -> list[str]:
        entry = [sys.executable, "-m", "rapm_cosim"] if i % 2 == 0 else [sys.executable, str(script)]
        return [*entry, "run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--out", str(out), "--stop-time", "0.05"]

    begin = time.monotonic()  # how long a whole run takes here: the horizon of the delays
    plain = start_process(command(0, tmp_path / "plain"), env=env, text=True, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE)
    _, plain_err = plain.communicate(timeout=120)
    assert plain.returncode == 0, plain_err
    whole = time.monotonic() - begin
    outcomes: list[tuple[str, str, int | str, str | None]] = []
    started = time.monotonic()
    for i in range(40):
        if time.monotonic() - started > 30:
            break  # bounded in time on a loaded machine
        sig = rng.choice((signal.SIGINT, signal.SIGTERM))
        delay = rng.uniform(0, min(0.3, whole)) if i % 3 else rng.uniform(0, whole)  # mostly start-up
        out, tmp = tmp_path / f"early{i}", tmp_path / f"tmp{i}"
        tmp.mkdir()
        proc = start_process(command(i, out), env=dict(env, TMPDIR=str(tmp)), text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        code, status = proc.returncode, _status(out)
        left = [p.name for p in tmp.iterdir()]
        case = (f"seed {SEED}, run {i} ({'-m' if i % 2 == 0 else 'script'}): {signal.Signals(sig).name} after "
                f"{delay * 1000:.0f} ms -> exit {code}, status {status}, left {left}: {err[-800:]}")
        ours = re.search(r'File "[^"]*rapm_cosim/[^"]*\.py"', err)
        if code == -sig or "Fatal Python error: " in err:  # CPython's start-up, before our first line
            kind = "killed" if code == -sig else "cpython-init"
            assert not ours and not out.exists(), case
        else:
            kind = str(code)
            assert code in (0, 130, 143), case
            assert "Traceback" not in err and "internal error" not in err, case
        assert not left, case  # no temporary folder (the FMUs' extraction) left behind
        assert not (out / LOCK_NAME).exists(), case
        assert status in (None, "completed", "interrupted"), case
        if code == 0:
            assert status == "completed", case
        outcomes.append((f"{delay * 1000:.0f} ms", signal.Signals(sig).name, kind, status))
    print(f"early signal fuzz (a whole run {whole:.2f} s):", outcomes)
    assert len(outcomes) >= 8
    assert {k for _, _, k, _ in outcomes} & {"130", "143"}, outcomes  # some ended by our handlers


# ------------------------------------------------------------------------------ mutated files
def _mutations(text: str, rng: random.Random, n: int) -> Iterator[tuple[str, str]]:
    """``n`` structural mutations of the XML ``text``: (what, mutated text)."""
    tags = [m.start() for m in re.finditer(r"<", text)]
    attrs = list(re.finditer(r'(\w+)="([^"]*)"', text))
    for _ in range(n):
        kind = rng.choice(("truncate", "flip", "drop-element", "duplicate", "attr-name", "attr-value",
                           "delete-char", "insert-junk"))
        if kind == "truncate":
            k = rng.randrange(len(text))
            yield f"truncate at {k}", text[:k]
        elif kind == "flip":
            k = rng.randrange(len(text))
            yield f"flip {k}", text[:k] + chr((ord(text[k]) ^ (1 << rng.randrange(7))) or 65) + text[k + 1:]
        elif kind == "drop-element":
            a = rng.choice(tags)
            b = text.find(">", a)
            yield f"drop tag at {a}", text[:a] + text[b + 1:]
        elif kind == "duplicate":
            a = rng.choice(tags)
            b = text.find(">", a)
            yield f"duplicate tag at {a}", text[:b + 1] + text[a:b + 1] + text[b + 1:]
        elif kind == "attr-name":
            m = rng.choice(attrs)
            yield f"rename attribute {m.group(1)}", text[:m.start(1)] + m.group(1) + "x" + text[m.end(1):]
        elif kind == "attr-value":
            m = rng.choice(attrs)
            value = rng.choice(("", "-1", "nan", "1e999", "x" * 300, "&amp;", "2147483648", "../../x", "0"))
            yield f"attribute {m.group(1)}={value!r}", text[:m.start(2)] + value + text[m.end(2):]
        elif kind == "delete-char":
            k = rng.randrange(len(text))
            yield f"delete {k}", text[:k] + text[k + 1:]
        else:
            k = rng.randrange(len(text))
            junk = rng.choice(("<", ">", "&", "\0", "]]>", "<!--", "\udcff", "<x>"))
            yield f"insert {junk!r} at {k}", text[:k] + junk + text[k:]


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Iterator[Callable[[list[str]], tuple[int, str]]]:
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def call(argv: list[str]) -> tuple[int, str]:
        code = main(argv)
        captured = capsys.readouterr()
        return code, captured.err + captured.out

    yield call
    for s, h in saved.items():
        signal.signal(s, h)


CODES: dict[str, dict[int, int]] = {}


def _check(code: int, text: str, case: str) -> None:
    kind = case.split(": ")[1].split(" mutation")[0]
    CODES.setdefault(kind, {}).setdefault(code, 0)
    CODES[kind][code] += 1
    assert "Traceback" not in text and "internal error" not in text, case + "\n" + text
    assert code in (0, 1, 2), case + "\n" + text
    if code == 1:  # a run that started and failed names the component and the time
        assert "failed at t =" in text, case + "\n" + text


def test_mutated_system_parameter_and_model_description_files(fmu_dir: Path, tmp_path: Path, cli: Any) -> None:
    from rapm_cosim.app.systems import write_shipped_ssd
    from rapm_cosim.master.ssp import write_parameter_values

    rng = random.Random(SEED)
    d = tmp_path / "d"
    d.mkdir()
    for fmu in fmu_dir.glob("*.fmu"):  # copies: a system reads only files inside its folder
        shutil.copyfile(fmu, d / fmu.name)
    ssd = write_shipped_ssd("rose-ctc", d).read_text()
    ssv = write_parameter_values({"plant.m_a1": 0.4, "plant.substeps": 2, "controller.kp_x": 100.0,
                                  "controller.noise_seed": 3}, d / "p.ssv").read_text()
    with zipfile.ZipFile(fmu_dir / "RapmPlant.fmu") as z:
        members = {i.filename: z.read(i) for i in z.infolist()}
    md = members["modelDescription.xml"].decode()
    started = time.monotonic()
    count = 0
    for n, (what, text) in enumerate(_mutations(ssd, rng, 60)):
        path = d / f"m{n}.ssd"
        path.write_text(text, errors="surrogateescape")
        code, out = cli(["run", str(path), "--out", str(tmp_path / f"o_ssd{n}"), "--stop-time", "0.01"])
        _check(code, out, f"seed {SEED}: .ssd mutation {n}: {what}")
        count += 1
    for n, (what, text) in enumerate(_mutations(ssv, rng, 60)):
        path = d / f"m{n}.ssv"
        path.write_text(text, errors="surrogateescape")
        code, out = cli(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--parameter-set", str(path),
                         "--out", str(tmp_path / f"o_ssv{n}"), "--stop-time", "0.01"])
        _check(code, out, f"seed {SEED}: .ssv mutation {n}: {what}")
        count += 1
    for n, (what, text) in enumerate(_mutations(md, rng, 40)):
        if time.monotonic() - started > 45:
            break
        fmu = d / f"md{n}.fmu"
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
            for name, data in members.items():
                z.writestr(name, text.encode("utf-8", "surrogateescape") if name == "modelDescription.xml" else data)
        code, out = cli(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--fmu", f"plant={fmu}",
                         "--out", str(tmp_path / f"o_md{n}"), "--stop-time", "0.01"])
        _check(code, out, f"seed {SEED}: modelDescription mutation {n}: {what}")
        count += 1
    print("mutation fuzz, exit codes per file kind:", CODES)
    assert count >= 120
