"""Every CLI message and exit code of two installations of rapm-cosim, side by side.

Runs a fixed table of ``rapm-cosim`` invocations (:data:`CASES`: the refusal and failure
paths a user meets, every command's ``--help``, a few short runs) with installation A and
installation B, and prints a Markdown table: case, exit A, exit B, same message yes/no, then
a unified diff of the normalised text for every case that differs. Exit 0 when every case
is the same, 1 otherwise::

    python scripts/cli_messages.py --a /work/ext/base-venv/bin/rapm-cosim --fmu-dir-a /work/ext/base-fmus \\
        --b .venv/bin/rapm-cosim --fmu-dir-b fmus

In a case, ``{out}`` is a fresh temporary folder (its files, if the case has any, written
into it first) and ``{fmus}`` the installation's FMU folder. A refusal compares exit code,
stdout and stderr; a run (kind ``run``) compares those and the list of files written into
``{out}`` (not their contents: those are scripts/results_fingerprint.py's).

:func:`normalise` takes out what legitimately differs between two installations and two
runs: the case's temporary folders, the FMU folder, the installation's own paths, random
temporary names, elapsed times and wall-clock stamps, progress bars and process ids.
Everything else, every word and number of a message, is compared as printed.
"""

from __future__ import annotations

import argparse
import difflib
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

# ----------------------------------------------------------------------------- the cases

#: a small malformed .ssd (XML cut off) and ones that are XML but not a system
_SSD_TRUNCATED = '<?xml version="1.0"?>\n<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
_SSD_WRONG_ROOT = '<?xml version="1.0"?>\n<html><body>not a system</body></html>\n'
_SSD_NO_FMU = ('<?xml version="1.0" encoding="UTF-8"?>\n'
               '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
               ' version="1.0" name="s">\n'
               '  <ssd:System name="s">\n'
               '    <ssd:Elements>\n'
               '      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="none.fmu"/>\n'
               '    </ssd:Elements>\n'
               '  </ssd:System>\n'
               '</ssd:SystemStructureDescription>\n')
_EARLIER_RESULT = {"done/results.csv": "time\n0.0\n", "done/metrics.json": '{"status": "completed"}\n'}
_TEXT_FMU = {"text.fmu": "this is not a zip archive\n"}


@dataclass(frozen=True)
class Case:
    """One invocation: ``argv`` after ``rapm-cosim``; ``files`` written into ``{out}`` first;
    kind ``message`` (exit code, stdout, stderr compared) or ``run`` (those and the names of
    the files written)."""

    name: str
    argv: tuple[str, ...]
    files: Mapping[str, str] = field(default_factory=dict)
    kind: str = "message"
    timeout: float = 180.0


def _case(name: str, *argv: str, files: Mapping[str, str] | None = None, kind: str = "message",
          timeout: float = 180.0) -> Case:
    return Case(name, tuple(argv), dict(files or {}), kind, timeout)


_RUN = ("run", "rose-ctc", "--fmu-dir", "{fmus}", "--stop-time", "0.02", "--out", "{out}/r")
_RUN_R = ("run", "rose-rafsmsc", "--fmu-dir", "{fmus}", "--stop-time", "0.02", "--out", "{out}/r")
_SIM = ("simulate", "--stop-time", "0.02", "--out", "{out}/r")

#: the commands whose --help is compared
_HELP = ("simulate", "compare", "build", "run", "paper", "export", "check-swap", "describe", "fuzzy-table",
         "port-tables", "study", "study montecarlo", "study sweep", "study fair", "study grid", "study run",
         "tune", "tune-check")

CASES: tuple[Case, ...] = (
    # ---- the command line itself
    _case("no-command"),
    _case("version", "--version"),
    _case("unknown-command", "frobnicate"),
    _case("command-near-miss", "simulat", "--out", "{out}/r"),
    _case("option-near-miss", "simulate", "--out", "{out}/r", "--stop-tme", "1"),
    _case("option-unknown", "run", "rose-ctc", "--out", "{out}/r", "--bogus"),
    _case("run-no-out", "run", "rose-ctc"),
    # ---- systems
    _case("system-unknown", "run", "nope", "--fmu-dir", "{fmus}", "--out", "{out}/r"),
    _case("system-near-miss", "run", "rose-rafsmc", "--fmu-dir", "{fmus}", "--out", "{out}/r"),
    _case("scenario-near-miss", *_RUN, "--scenario", "uncertan"),
    _case("run-fmu-missing", "run", "{out}/missing.fmu", "--out", "{out}/r"),
    _case("ssd-missing", "run", "{out}/nope.ssd", "--out", "{out}/r"),
    _case("ssd-truncated", "run", "{out}/bad.ssd", "--out", "{out}/r", files={"bad.ssd": _SSD_TRUNCATED}),
    _case("ssd-wrong-root", "run", "{out}/bad.ssd", "--out", "{out}/r", files={"bad.ssd": _SSD_WRONG_ROOT}),
    _case("ssd-fmu-missing", "run", "{out}/s.ssd", "--out", "{out}/r", files={"s.ssd": _SSD_NO_FMU}),
    # ---- --param
    _case("param-no-equals", *_RUN, "--param", "plant.m_a1"),
    _case("param-unknown-component", *_RUN, "--param", "gearbox.ratio=1"),
    _case("param-unknown-parameter", *_RUN, "--param", "plant.no_such=1"),
    _case("param-near-miss", *_RUN, "--param", "plant.m_paylod=1"),
    _case("param-not-a-number", *_RUN, "--param", "plant.m_a1=heavy"),
    _case("param-wrong-unit", *_RUN, "--param", "plant.m_payload=5 m"),
    _case("param-unknown-unit", *_RUN, "--param", "plant.m_payload=5 parsecs"),
    _case("param-unit-on-unitless", *_RUN_R, "--param", "controller.rho=5 m"),
    _case("param-negative-mass", *_RUN, "--param", "plant.m_a1=-1"),
    _case("param-out-of-range", *_RUN, "--param", "plant.x0=5"),
    _case("param-int-overflow", *_RUN, "--param", f"plant.substeps={2**70}"),
    _case("param-underscore", *_RUN, "--param", "plant.m_a1=1_0"),
    _case("sim-param-wrong-unit", *_SIM, "--param", "plant.m_payload=5 m"),
    _case("sim-param-unknown", *_SIM, "--param", "plant.no_such=1"),
    # ---- the sample period and the step
    _case("h-zero", *_RUN, "--param", "controller.h=0"),
    _case("h-negative", *_RUN, "--param", "controller.h=-0.001"),
    _case("h-not-dividing", *_RUN, "--param", "controller.h=0.0015"),
    _case("h-tiny", *_RUN, "--param", "controller.h=1e-300"),
    _case("step-not-h", *_RUN, "--step", "0.002"),
    _case("step-not-h-rafsmsc", *_RUN_R, "--step", "0.0005"),
    _case("step-zero", *_RUN, "--step", "0"),
    _case("stop-time-negative", *_RUN, "--stop-time", "-1"),
    _case("stop-time-zero", *_RUN, "--stop-time", "0"),
    _case("stop-time-text", *_RUN, "--stop-time", "abc"),
    _case("sim-one-step", "simulate", "--stop-time", "0.1", "--step", "1", "--out", "{out}/r"),
    _case("sim-stop-too-short", "simulate", "--stop-time", "0.001", "--out", "{out}/r"),
    # ---- --fmu swaps
    _case("fmu-swap-missing", *_RUN, "--fmu", "controller={out}/none.fmu"),
    _case("fmu-swap-not-fmu", *_RUN, "--fmu", "controller={out}/text.fmu", files=_TEXT_FMU),
    _case("fmu-swap-unknown-component", *_RUN, "--fmu", "gearbox={out}/text.fmu", files=_TEXT_FMU),
    _case("fmu-swap-no-equals", *_RUN, "--fmu", "controller"),
    # ---- output folders
    _case("out-proc", *_RUN[:-2], "--out", "/proc/x"),
    _case("out-empty", "run", "rose-ctc", "--fmu-dir", "{fmus}", "--out", ""),
    _case("out-under-a-file", *_SIM[:-2], "--out", "{out}/a_file/sub", files={"a_file": ""}),
    _case("run-earlier-result", *_RUN[:-2], "--out", "{out}/done", files=_EARLIER_RESULT),
    _case("sim-earlier-result", *_SIM[:-2], "--out", "{out}/done", files=_EARLIER_RESULT),
    _case("compare-earlier-result", "compare", "--stop-time", "0.01", "--out", "{out}/done",
          files={"done/comparison.md": "# earlier\n"}),
    _case("build-out-proc", "build", "--out", "/proc/x"),
    _case("paper-bad-scale", "paper", "--fmu-dir", "{fmus}", "--out", "{out}/r", "--scale", "big"),
    _case("parameter-set-malformed", *_RUN, "--parameter-set", "{out}/p.ssv", files={"p.ssv": "<ssv:Param"}),
    _case("parameter-set-missing", *_RUN, "--parameter-set", "{out}/none.ssv"),
    # ---- runs that start and fail (exit 1): the component, the time and the reason
    _case("run-plant-leaves-workspace", *_RUN[:-4], "--stop-time", "0.03", "--out", "{out}/r",
          "--param", "plant.dist_pulse_fx=1e7", "--param", "plant.dist_pulse_duration=1",
          "--param", "plant.dist_pulse_start=0.01", timeout=300),
    _case("sim-plant-leaves-workspace", "simulate", "--stop-time", "0.03", "--out", "{out}/r",
          "--param", "plant.dist_pulse_fx=1e7", "--param", "plant.dist_pulse_duration=1",
          "--param", "plant.dist_pulse_start=0.01", timeout=300),
    # ---- simulate
    _case("sim-unknown-controller", *_SIM, "--controller", "pid"),
    _case("sim-controller-near-miss", *_SIM, "--controller", "rafsmc"),
    _case("sim-unknown-scenario", *_SIM, "--scenario", "storm"),
    _case("sim-bad-gain", *_SIM, "--controller", "ctc", "--param", "controller.kd_x=-150"),
    _case("sim-gain-not-number", *_SIM, "--param", "controller.A_x=fast"),
    _case("sim-substeps-zero", *_SIM, "--substeps", "0"),
    _case("sim-gains-option", *_SIM, "--gains", "A_x=1"),
    # ---- describe
    _case("describe-near-miss", "describe", "rafsmc"),
    _case("describe-family", "describe", "controller"),
    _case("describe-missing-fmu", "describe", "missing.fmu"),
    _case("describe-not-fmu", "describe", "{out}/text.fmu", files=_TEXT_FMU),
    # ---- check-swap
    _case("check-swap-one-arg", "check-swap", "{fmus}/RapmPlant.fmu"),
    _case("check-swap-missing", "check-swap", "{out}/none_a.fmu", "{out}/none_b.fmu"),
    _case("check-swap-not-fmu", "check-swap", "{fmus}/RapmPlant.fmu", "{out}/text.fmu", files=_TEXT_FMU),
    _case("check-swap-bad-component", "check-swap", "{fmus}/RapmPlant.fmu", "{fmus}/RapmPlant.fmu",
          "--component", "gearbox"),
    _case("check-swap-bad-rename", "check-swap", "{fmus}/RapmPlant.fmu", "{fmus}/RapmPlant.fmu", "--rename", "tau"),
    _case("check-swap-incompatible", "check-swap", "{fmus}/RapmPlant.fmu", "{fmus}/CtcController.fmu"),
    # ---- export
    _case("export-unknown-system", "export", "nope", "--fmu-dir", "{fmus}", "--out", "{out}/s.ssp"),
    _case("export-no-out", "export", "rose-ctc", "--fmu-dir", "{fmus}"),
    _case("export-bad-scenario", "export", "rose-ctc", "--fmu-dir", "{fmus}", "--scenario", "storm",
          "--out", "{out}/s.ssp"),
    _case("export-out-proc", "export", "rose-ctc", "--fmu-dir", "{fmus}", "--out", "/proc/x/s.ssp"),
    _case("export-bad-ssd", "export", "{out}/bad.ssd", "--out", "{out}/s.ssp", files={"bad.ssd": _SSD_TRUNCATED}),
    # ---- study
    _case("study-missing-file", "study", "run", "{out}/none.toml", "--out", "{out}/r"),
    _case("study-not-toml", "study", "run", "{out}/s.toml", "--out", "{out}/r", files={"s.toml": "controllers = [\n"}),
    _case("study-unknown-key", "study", "run", "{out}/s.toml", "--out", "{out}/r",
          files={"s.toml": 'controllers = ["ctc"]\nbogus = 1\n'}),
    _case("study-unknown-controller", "study", "run", "{out}/s.toml", "--out", "{out}/r",
          files={"s.toml": 'controllers = ["pid"]\n'}),
    _case("study-unknown-scenario", "study", "run", "{out}/s.toml", "--out", "{out}/r",
          files={"s.toml": 'controllers = ["ctc"]\nscenarios = ["storm"]\n'}),
    _case("study-bad-json", "study", "run", "{out}/s.json", "--out", "{out}/r", files={"s.json": "{controllers"}),
    _case("study-workers-zero", "study", "run", "{out}/s.toml", "--out", "{out}/r", "--workers", "0",
          files={"s.toml": 'controllers = ["ctc"]\nstop_time = 0.01\n'}),
    _case("study-montecarlo-unknown-controller", "study", "montecarlo", "--out", "{out}/r", "--controllers", "pid"),
    _case("tune-unknown-controller", "tune", "--out", "{out}/r", "--controller", "pid"),
    _case("fuzzy-table-no-action", "fuzzy-table"),
    _case("study-option-near-miss", "study", "montecarlo", "--out", "{out}/r", "--rnus", "3"),
    # ---- what the commands print when the input is fine
    _case("describe-plant", "describe", "plant"),
    _case("describe-fmu", "describe", "{fmus}/RapmPlantNative.fmu"),
    _case("check-swap-compatible", "check-swap", "{fmus}/RapmPlant.fmu", "{fmus}/RapmPlantNative.fmu"),
    _case("check-swap-write-mapping", "check-swap", "{fmus}/CtcController.fmu", "{fmus}/CtcControllerNative.fmu",
          "--write-mapping", "{out}/m.ssd", kind="run"),
    _case("export", "export", "rose-ctc", "--fmu-dir", "{fmus}", "--out", "{out}/s.ssp", kind="run"),
    _case("run-native-noise", "run", "rose-ctc-native", "--fmu-dir", "{fmus}", "--scenario", "noise",
          "--stop-time", "0.01", "--out", "{out}/r", timeout=300),
    _case("run-swap-noise", "run", "rose-ctc", "--fmu-dir", "{fmus}", "--scenario", "noise", "--stop-time", "0.01",
          "--fmu", "controller={fmus}/CtcControllerNative.fmu", "--out", "{out}/r", timeout=300),
    # ---- help of every command
    _case("help", "--help"),
    *(_case(f"help-{c.replace(' ', '-')}", *c.split(), "--help") for c in _HELP),
    # ---- short runs that complete
    _case("run-rose-ctc", "run", "rose-ctc", "--fmu-dir", "{fmus}", "--stop-time", "0.01", "--out", "{out}/r",
          kind="run", timeout=300),
    _case("run-rose-ctc-payload-g", "run", "rose-ctc", "--fmu-dir", "{fmus}", "--stop-time", "0.01", "--out",
          "{out}/r", "--param", "plant.m_payload=500 g", kind="run", timeout=300),
    _case("run-h-with-unit", "run", "rose-ctc", "--fmu-dir", "{fmus}", "--stop-time", "0.01", "--out", "{out}/r",
          "--param", "controller.h=0.5 ms", kind="run", timeout=300),
    _case("run-plant-swapped", "run", "rose-ctc", "--fmu-dir", "{fmus}", "--stop-time", "0.01", "--out", "{out}/r",
          "--fmu", "plant={fmus}/RapmPlantNative.fmu", kind="run", timeout=300),
    _case("run-jacobi-uncertain", "run", "rose-rafsmsc", "--fmu-dir", "{fmus}", "--stop-time", "0.01", "--out",
          "{out}/r", "--scenario", "uncertain", "--algorithm", "jacobi", kind="run", timeout=300),
    _case("run-ssd-file", "run", "{fmus}/rose-ctc-offset.ssd", "--stop-time", "0.01", "--out", "{out}/r",
          kind="run", timeout=300),
    _case("run-one-fmu", "run", "{fmus}/RoseTrajectory.fmu", "--stop-time", "0.01", "--out", "{out}/r",
          kind="run", timeout=300),
    _case("compare", "compare", "--stop-time", "0.01", "--out", "{out}/r", kind="run", timeout=600),
    _case("paper", "paper", "--fmu-dir", "{fmus}", "--stop-time", "0.01", "--out", "{out}/r", kind="run",
          timeout=900),
    _case("study-run", "study", "run", "{out}/s.toml", "--out", "{out}/r", "--workers", "1",
          files={"s.toml": 'controllers = ["ctc", "rafsmsc"]\nscenarios = ["nominal", "noise"]\nstop_time = 0.01\n'},
          kind="run", timeout=600),
    _case("run-refuse-ignored-values", "run", "rose-rafsmsc", "--fmu-dir", "{fmus}", "--stop-time", "0.01", "--out",
          "{out}/r", "--refuse-ignored-values", kind="run", timeout=300),
    _case("study-montecarlo", "study", "montecarlo", "--runs", "2", "--stop-time", "0.01", "--controllers", "ctc",
          "--workers", "1", "--out", "{out}/r", kind="run", timeout=600),
    _case("simulate", "simulate", "--stop-time", "0.01", "--out", "{out}/r", kind="run", timeout=300),
    _case("simulate-payload-g", "simulate", "--stop-time", "0.01", "--out", "{out}/r", "--param",
          "plant.m_payload=500 g", kind="run", timeout=300),
)


# ----------------------------------------------------------------------------- normalising

#: elapsed times and wall-clock stamps: (pattern, replacement)
_TIMES = (
    (re.compile(r"\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}:\d{2}(?:\.\d+)?(?:Z|[+-]\d{2}:?\d{2})?"), "<timestamp>"),
    (re.compile(r"\b(run time|elapsed|wall time|took) [0-9.]+(?:e[+-]?\d+)? ?(s|ms|min)\b"), r"\1 <elapsed> \2"),
    (re.compile(r"\b[0-9.]+(?:e[+-]?\d+)? ?s (elapsed|wall)\b"), r"<elapsed> s \1"),
    (re.compile(r"\b\d+:\d{2}(?::\d{2})?<\d+:\d{2}(?::\d{2})?\b"), "<elapsed>"),
)
#: a process id
_PID = re.compile(r"\b(pid|PID|process) \d+\b")
#: a tqdm bar (stderr not a terminal shows none, but a forced one is not a message)
_BAR = re.compile(r"^.*(?:\d+%\||\|[#\u2588-\u258f ]+\|).*$")
_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
#: the random part of a name tempfile made (tmpab12_x9z, .build-xxxxxxxx, prefix-xxxxxxxx)
_RANDOM_NAME = re.compile(r"(?<=[/_.-])(tmp)?[a-z0-9_]{8}(?=[/'\"\s:)]|$)")


def normalise(text: str, places: Mapping[str, str]) -> str:
    """``text`` without what legitimately differs between two installations and two runs.

    ``places`` maps each path of this run (the case's temporary folder, the FMU folder, the
    installation's folders) to the placeholder written instead (``{out}``, ``{fmus}``, ...);
    the longest path is replaced first, a resolved symlink as the path. Then the random names
    of temporary files under a placeholder, elapsed times and time stamps, process ids,
    progress bars and terminal escapes. Words and numbers of the message stay as printed."""
    pairs: dict[str, str] = {}
    for path, placeholder in places.items():
        if not path:
            continue
        for form in {path.rstrip("/"), os.path.realpath(path)}:
            pairs.setdefault(form, placeholder)
    for path in sorted(pairs, key=len, reverse=True):
        text = re.sub(re.escape(path) + r"(?![\w-]|\.\w)", pairs[path].replace("\\", r"\\"), text)
    text = _ANSI.sub("", text)
    lines = []
    for line in text.split("\n"):  # a line redrawn with \r shows its last state; a bar is dropped
        kept = [seg for seg in line.split("\r") if seg and not _BAR.match(seg)]
        if kept or not line:
            lines.append(kept[-1] if kept else "")
    text = "\n".join(lines)
    text = re.sub(r"(\{[a-z]+\}(?:/[^\s'\"/:]+)*)", _derandom, text)
    for pattern, repl in _TIMES:
        text = pattern.sub(repl, text)
    return _PID.sub(r"\1 <pid>", text)


def _derandom(match: re.Match[str]) -> str:
    """A path under a placeholder with its tempfile-random components made ``<random>``."""
    return _RANDOM_NAME.sub(lambda m: "<random>" if _looks_random(m.group(0)) else m.group(0), match.group(0))


def _looks_random(name: str) -> bool:
    """tempfile's 8 characters of [a-z0-9_] (after an optional ``tmp``): a digit or ``_`` among
    letters, not a word of ours (``controller`` has no digit)."""
    core = name[3:] if name.startswith("tmp") and len(name) == 11 else name
    return len(core) == 8 and any(c.isdigit() or c == "_" for c in core) and any(c.isalpha() for c in core)


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class Installation:
    """``exe``: its rapm-cosim; ``fmus``: its FMU folder; ``label``: A or B."""

    label: str
    exe: Path
    fmus: Path

    def own_paths(self) -> dict[str, str]:
        """Paths an installation may print (its venv, its package's folder) -> placeholders."""
        places = {str(self.exe.parent.parent): "{venv}"}
        python = self.exe.parent / "python"
        if python.exists():
            try:
                found = subprocess.run([str(python), "-c", "import rapm_cosim, pathlib; "
                                        "print(pathlib.Path(rapm_cosim.__file__).parent)"],
                                       capture_output=True, text=True, timeout=120, env=_environment(None))
                if found.returncode == 0 and found.stdout.strip():
                    places[found.stdout.strip()] = "{package}"
                    places[str(Path(found.stdout.strip()).parent)] = "{source}"
            except subprocess.TimeoutExpired:
                pass
        return places


@dataclass
class Outcome:
    """What one installation printed for one case, normalised (``code`` None: timed out)."""

    code: int | None
    text: str


def _environment(tmp: Path | None) -> dict[str, str]:
    """The inherited environment without the project's settings (limits, progress) and
    Python paths; a fixed width for help texts; TMPDIR the case's own folder."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("RAPM_COSIM_", "PYTHON")) and k not in ("COLUMNS", "LINES", "VIRTUAL_ENV")}
    env.update(COLUMNS="100", LC_ALL="C.UTF-8", PYTHONHASHSEED="0", PYTHONDONTWRITEBYTECODE="1")
    if tmp is not None:
        env["TMPDIR"] = str(tmp)
    return env


def _written(out: Path, given: Mapping[str, str]) -> list[str]:
    """The files under ``out`` that the case did not bring (relative, sorted)."""
    return sorted(str(p.relative_to(out)) for p in out.rglob("*")
                  if p.is_file() and str(p.relative_to(out)) not in given)


def run_case(case: Case, inst: Installation, own: Mapping[str, str], nice: int) -> Outcome:
    """Run ``case`` with ``inst`` in a fresh folder; its normalised outcome."""
    root = Path(tempfile.mkdtemp(prefix=f"cli-messages-{inst.label}-"))
    out, tmp = root / "out", root / "tmp"
    out.mkdir()
    tmp.mkdir()
    try:
        for name, content in case.files.items():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            (out / name).write_text(content)
        argv = [a.replace("{out}", str(out)).replace("{fmus}", str(inst.fmus)) for a in case.argv]
        cmd = ["nice", "-n", str(nice), str(inst.exe), *argv] if nice else [str(inst.exe), *argv]
        proc = subprocess.Popen(cmd, cwd=root, env=_environment(tmp), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            stdout, stderr = proc.communicate(timeout=case.timeout)
            code: int | None = proc.returncode
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            stdout, stderr = proc.communicate()
            code = None
        places = {str(out): "{out}", str(tmp): "{tmp}", str(root): "{case}", str(inst.fmus): "{fmus}", **own}
        if case.kind == "run":
            text = f"stdout:\n{stdout}\nstderr:\n{stderr}\nfiles written:\n" + "".join(f"  {f}\n" for f in _written(out, case.files))
        else:
            text = f"stdout:\n{stdout}\nstderr:\n{stderr}"
        if code is None:
            text += f"\n(timed out after {case.timeout:g} s)\n"
        return Outcome(code, normalise(text, places))
    finally:
        shutil.rmtree(root, ignore_errors=True)


def compare(cases: Sequence[Case], a: Installation, b: Installation, jobs: int = 2,
            nice: int = 10, show: bool = False) -> tuple[bool, str]:
    """(every case the same, the Markdown report; ``show``: with every case's normalised text of A)."""
    own = {inst.label: inst.own_paths() for inst in (a, b)}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {(c.name, inst.label): pool.submit(run_case, c, inst, own[inst.label], nice)
                   for c in cases for inst in (a, b)}
        outcomes = {key: f.result() for key, f in futures.items()}
    rows = ["| case | exit A | exit B | same message |", "|---|---|---|---|"]
    diffs = []
    for c in cases:
        oa, ob = outcomes[(c.name, a.label)], outcomes[(c.name, b.label)]
        same_text = oa.text == ob.text
        rows.append(f"| {c.name} | {_code(oa.code)} | {_code(ob.code)} | {'yes' if same_text else 'no'} |")
        if not same_text or oa.code != ob.code:
            diff = list(difflib.unified_diff(oa.text.splitlines(), ob.text.splitlines(), "A", "B", lineterm=""))
            diff = diff or ["(the same text; the exit codes differ)"]
            diffs.append(f"### {c.name}\n\n`rapm-cosim {' '.join(_quoted(x) for x in c.argv)}`: exit "
                         f"{_code(oa.code)} (A), {_code(ob.code)} (B)\n\n```diff\n" + "\n".join(diff) + "\n```")
    shown = [f"### {c.name} (A, exit {_code(outcomes[(c.name, a.label)].code)})\n\n```\n"
             f"{outcomes[(c.name, a.label)].text.rstrip()}\n```" for c in cases] if show else []
    differ = len(diffs)
    head = (f"A: {a.exe} (FMUs {a.fmus})\nB: {b.exe} (FMUs {b.fmus})\n\n"
            + ("all equal" if not differ else f"{differ} of {len(cases)} cases differ") + f" ({len(cases)} cases)\n")
    return not differ, "\n".join([head, *rows, "", *diffs, *(["", "## What A printed", "", *shown] if show else [])])


def _code(code: int | None) -> str:
    return "timeout" if code is None else str(code)


def _quoted(arg: str) -> str:
    return arg if arg and re.fullmatch(r"[\w{}/.=:,+-]+", arg) else repr(arg)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--a", type=Path, help="installation A's rapm-cosim (e.g. VENV/bin/rapm-cosim)")
    p.add_argument("--b", type=Path, help="installation B's rapm-cosim")
    p.add_argument("--fmu-dir-a", type=Path, help="A's FMU folder (built by A's 'build --out')")
    p.add_argument("--fmu-dir-b", type=Path, help="B's FMU folder")
    p.add_argument("--only", nargs="+", default=None, metavar="CASE", help="run only these cases")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.add_argument("--jobs", type=int, default=2, help="processes at a time (default 2)")
    p.add_argument("--nice", type=int, default=10, help="niceness of the processes (default 10; 0: none)")
    p.add_argument("--show", action="store_true", help="also print every case's normalised text (A's)")
    p.add_argument("--output", type=Path, default=None, help="also write the report to this file")
    args = p.parse_args(argv)
    if args.list:
        for c in CASES:
            print(f"{c.name}: rapm-cosim {' '.join(_quoted(x) for x in c.argv)}")
        return 0
    missing = [o for o in ("a", "b", "fmu_dir_a", "fmu_dir_b") if getattr(args, o) is None]
    if missing:
        p.error("required: " + ", ".join("--" + o.replace("_", "-") for o in missing))
    cases = CASES if args.only is None else tuple(c for c in CASES if c.name in set(args.only))
    unknown = set(args.only or ()) - {c.name for c in cases}
    if unknown:
        p.error(f"unknown case(s): {', '.join(sorted(unknown))} (--list lists them)")
    for exe in (args.a, args.b):
        if not os.access(exe, os.X_OK):
            p.error(f"{exe}: not an executable rapm-cosim")
    a = Installation("A", args.a.absolute(), args.fmu_dir_a.absolute())
    b = Installation("B", args.b.absolute(), args.fmu_dir_b.absolute())
    same, report = compare(cases, a, b, jobs=max(1, args.jobs), nice=args.nice,
                           show=args.show)
    print(report)
    if args.output is not None:
        args.output.write_text(report + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
