"""scripts/cli_messages.py's normaliser and case table (the script itself runs processes, so it
is run by hand against two installations, not here): what legitimately differs between two
installations and two runs is normalised; a changed word or number of a message is not."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cm():
    spec = importlib.util.spec_from_file_location("cli_messages", ROOT / "scripts" / "cli_messages.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["cli_messages"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _places(case: str, fmus: str, venv: str) -> dict[str, str]:
    return {f"{case}/out": "{out}", f"{case}/tmp": "{tmp}", case: "{case}", fmus: "{fmus}", venv: "{venv}"}


A = _places("/tmp/cli-messages-A-k3j9x0aa", "/work/ext/base-fmus", "/work/ext/base-venv")
B = _places("/tmp/cli-messages-B-q8w2e1zz", "/srv/fmus", "/home/u/venv")


def test_the_folders_of_two_installations_read_the_same(cm):
    a = ("error: system 's' has 1 problem(s):\n  1. /tmp/cli-messages-A-k3j9x0aa/out/s.ssd: FMU "
         "/work/ext/base-fmus/RapmPlant.fmu does not exist (read by /work/ext/base-venv/lib/x.py)")
    b = ("error: system 's' has 1 problem(s):\n  1. /tmp/cli-messages-B-q8w2e1zz/out/s.ssd: FMU "
         "/srv/fmus/RapmPlant.fmu does not exist (read by /home/u/venv/lib/x.py)")
    assert cm.normalise(a, A) == cm.normalise(b, B)
    assert "{out}/s.ssd: FMU {fmus}/RapmPlant.fmu does not exist (read by {venv}/lib/x.py)" in cm.normalise(a, A)


def test_a_longer_path_is_not_cut_at_a_shorter_ones_end(cm):
    places = {"/srv/fmus": "{fmus}"}
    assert cm.normalise("/srv/fmus2/x.fmu and /srv/fmus/x.fmu and /srv/fmus.", places) == \
        "/srv/fmus2/x.fmu and {fmus}/x.fmu and {fmus}."


def test_a_path_through_a_symlink_is_the_path(cm, tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    assert cm.normalise(f"wrote {real}/a.csv", {str(tmp_path / "link"): "{out}"}) == "wrote {out}/a.csv"


def test_random_temporary_names_elapsed_times_stamps_and_pids(cm):
    a = ("extracted into /tmp/cli-messages-A-k3j9x0aa/tmp/tmpa1b2_c3d/RapmPlant: run time 0.123 s, "
         "in use by another run (pid 4242, started 2026-12-24T06:17:43+00:00); 1.5 s elapsed")
    b = ("extracted into /tmp/cli-messages-B-q8w2e1zz/tmp/tmpzz9y8x7w/RapmPlant: run time 12.5 s, "
         "in use by another run (pid 17, started 2026-12-24 07:01:02.5); 0.2 s elapsed")
    assert cm.normalise(a, A) == cm.normalise(b, B)
    assert "{tmp}/<random>/RapmPlant: run time <elapsed> s" in cm.normalise(a, A)


def test_a_progress_bar_is_dropped_and_the_message_after_it_kept(cm):
    bar = "\r 40%|####      | t = 0.004 / 0.010 s [00:01<00:02]\r100%|##########| t = 0.010 / 0.010 s [00:03<00:00]"
    assert cm.normalise(f"{bar}\nerror: plant failed at t = 0.01 s\n", {}) == "error: plant failed at t = 0.01 s\n"
    assert cm.normalise("\x1b[31merror: x\x1b[0m", {}) == "error: x"


@pytest.mark.parametrize(("a", "b"), [
    ("{out}/done holds an earlier result", "{out}/done holds a previous result"),  # a word
    ("RMS tracking error 9.58e-06 mm", "RMS tracking error 9.59e-06 mm"),  # a number
    ("t = 0..0.01 s", "t = 0..0.02 s"),  # simulated time is not elapsed time
    ("controller.h = 0.0015 is invalid", "controller.h = 0.0015 is refused"),
    ("error: --out /proc/x: cannot write there", "error: --out /proc/y: cannot write there"),
    ("in /tmp/cli-messages-A-k3j9x0aa/out/results.csv", "in /tmp/cli-messages-A-k3j9x0aa/out/result.csv"),
    ("usage: rapm-cosim run [-h] --out OUT", "usage: rapm-cosim run [-h] [--out OUT]"),
    ("{out}/controller.fmu", "{out}/plant.fmu"),  # a name of ours is no random name
    ("{out}/scenario/rose-ctc", "{out}/disturbs/rose-ctc"),  # nor a word of 8 letters
])
def test_a_changed_word_or_number_is_not_normalised(cm, a, b):
    assert cm.normalise(a, A) != cm.normalise(b, A)


def test_the_case_table_names_each_case_once_with_known_placeholders(cm):
    names = [c.name for c in cm.CASES]
    assert len(names) == len(set(names)) >= 40
    for case in cm.CASES:
        assert case.kind in ("message", "run"), case.name
        assert set(re.findall(r"\{\w+\}", " ".join(case.argv))) <= {"{out}", "{fmus}"}, case.name
        assert all(not Path(name).is_absolute() and ".." not in Path(name).parts for name in case.files), case.name
    assert {c.argv[0] for c in cm.CASES if c.argv and c.argv[-1] == "--help"} >= {
        "run", "simulate", "compare", "paper", "export", "check-swap", "describe", "study", "tune", "build"}


def test_every_command_of_the_command_line_has_its_help_case(cm):
    import argparse

    from rapm_cosim.app.cli import build_parser

    def commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
        found = []
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    found += [(*prefix, name), *commands(sub, (*prefix, name))]
        return found

    helped = {c.argv[:-1] for c in cm.CASES if c.argv and c.argv[-1] == "--help"}
    assert () in helped
    assert [c for c in commands(build_parser()) if c not in helped] == []
