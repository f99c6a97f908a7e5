"""What a first visit meets: the README's numbers and commands, one vocabulary for the API and
the CLI (parameter names, stop time, messages), "did you mean", a subcommand's own usage."""

from __future__ import annotations

import argparse
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import rapm_cosim as rc
from rapm_cosim.app.cli import build_parser, cli_terms, main
from rapm_cosim.common.errors import ParameterError, RefusedError

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


# ----------------------------------------------------------------------- the README


#: the pages whose commands are checked: the README, the reference docs, the studies' guide and reports
DOC_PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "docs" / "studies").glob("*.md"))]

_PROGRAM = r"(?:python -m rapm_cosim|(?:[\w./]*/)?rapm-cosim)"


def _doc_commands(text: str) -> list[str]:
    """The rapm-cosim command lines of a Markdown page: each code span that starts with the
    program, and each command in a fenced block that is not Python (backslash continuations
    joined), up to a comment, a quote or the end of the line; placeholders (``COMMAND``) left out."""
    fence = re.compile(r"^```([^\n]*)\n(.*?)^```", re.M | re.S)
    commands = re.findall(rf"`({_PROGRAM} [^`\n]+)`", fence.sub("", text))
    for language, block in fence.findall(text):
        if language.strip() in ("python", "py"):
            continue  # a docstring's prose, not a command line
        block = block.replace("\\\n", " ")
        commands += re.findall(rf"(?:^|[\s\"'(])({_PROGRAM} [^#\n`\"']+)", block, re.M)
    return [c.strip() for c in commands if "COMMAND" not in c]


def _unknown_options(command: str, pages: dict) -> set[str]:
    """The ``--options`` of a documented command line its command does not take. The command is
    the one or two words after the program (``study montecarlo``); ``study a\\|b`` (a table's
    alternatives) must hold for each; an unknown command is a KeyError naming it."""
    words = command.replace("\\|", "|").split()
    words = words[3:] if words[0] == "python" else words[1:]
    if words[0].startswith("-"):
        parsers = [build_parser()]
    else:
        alternatives = [f"{words[0]} {w}" for w in words[1].split("|")] if len(words) > 1 else []
        known = alternatives and all(a in pages for a in alternatives)
        parsers = [pages[a] for a in alternatives] if known else [pages[words[0]]]
    used = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", command))
    return {o for p in parsers for o in used - {s for a in p._actions for s in a.option_strings}}


@pytest.mark.parametrize("path", DOC_PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_rapm_cosim_command_the_docs_name_is_a_command_with_those_options(path):
    """The commands the README and the docs show (in code spans and code blocks) are ones the CLI
    takes: a renamed or removed command or option fails here."""
    commands = _doc_commands(path.read_text())
    if path.name == "README.md" and path.parent == ROOT:
        assert len(commands) >= 6, commands
    pages = dict(_pages())
    for command in commands:
        unknown = _unknown_options(command, pages)
        assert not unknown, (path.name, command, unknown)


def test_the_docs_command_check_sees_a_wrong_option_a_wrong_command_and_each_alternative():
    pages = dict(_pages())
    text = "`rapm-cosim run X --out D --scenarios u`\n```sh\nrapm-cosim study montecarlo --out O \\\n    --wokers 2  # note\n```\n"
    commands = _doc_commands(text)
    assert commands == ["rapm-cosim run X --out D --scenarios u", "rapm-cosim study montecarlo --out O      --wokers 2"]
    assert [_unknown_options(c, pages) for c in commands] == [{"--scenarios"}, {"--wokers"}]
    assert _unknown_options("rapm-cosim study montecarlo\\|run --out D --grid-only", pages) == {"--grid-only"}
    assert _unknown_options("python -m rapm_cosim run X --fmu-dir F", pages) == set()
    assert _unknown_options("rapm-cosim --version", pages) == set()
    with pytest.raises(KeyError, match="simulat"):
        _unknown_options("rapm-cosim simulat rafsmsc", pages)


def test_the_readme_quick_start_is_what_ci_runs():
    # .ci/run greps this line from the README and runs it
    [test_cmd] = [ln for ln in README.splitlines() if re.match(r"python3 -m venv \.venv && .*pytest", ln)]
    # both install as users do (not editable), and pytest's own script tests that installed copy
    assert test_cmd == "python3 -m venv .venv && .venv/bin/pip install '.[test]' && .venv/bin/pytest -q"
    assert "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/rapm-cosim paper --out out/paper" in README
    assert '-m "not slow"' in README and "C compiler" in README


def test_the_readme_results_are_those_of_docs_paper_cosim():
    """Each RMS tracking error the README quotes is the one in docs/paper_cosim.md's table."""
    paper = (ROOT / "docs" / "paper_cosim.md").read_text()
    rows = {(m.group(1), m.group(2)): m.group(3)
            for m in re.finditer(r"^\| (\w+) \| (ctc|rafsmsc) \| ([^ |]+) \|", paper, re.M)}
    section = README.split("## Results", 1)[1].split("\n## ", 1)[0]
    quoted = re.findall(r"^\| [^|]+\| ([\d.]+) mm \| ([\d.]+) mm \|$", section, re.M)
    scenarios = ("uncertain", "disturbance", "offset", "noise")
    assert len(quoted) == len(scenarios)
    for scenario, (rafsmsc, ctc) in zip(scenarios, quoted):
        assert (rows[(scenario, "rafsmsc")], rows[(scenario, "ctc")]) == (rafsmsc, ctc), scenario


# ----------------------------------------------------------------------- one vocabulary


def test_simulate_takes_the_parameter_names_of_run():
    base = rc.simulate("rafsmsc", "uncertain", stop_time=0.3)
    same = rc.simulate("rafsmsc", "uncertain", stop_time=0.3, params={"controller.A_x": 50.0, "trajectory.omega": 1})
    for name in base.results.columns:  # the defaults given by name: the same run, bit for bit
        np.testing.assert_array_equal(base.results[name], same.results[name])
    faster = rc.simulate("rafsmsc", "uncertain", stop_time=0.3, params={"controller.A_x": "80", "controller.A_y": 80})
    assert faster.metrics.rms_e < 0.8 * base.metrics.rms_e
    heavier = rc.simulate("ctc", "nominal", stop_time=0.3, params={"plant.m_payload": 2.0})
    assert heavier.metrics.rms_e > 10 * rc.simulate("ctc", "nominal", stop_time=0.3).metrics.rms_e
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = rc.simulate("rafsmsc", "uncertain", stop_time=0.3, gains={"A_x": 80.0, "A_y": 80.0})
    assert old.metrics == faster.metrics
    assert any(w.category is DeprecationWarning and "params={'controller.A_x'" in str(w.message) for w in caught)


@pytest.mark.parametrize(("params", "words"), [
    ({"controller.A_z": 1.0}, "did you mean A_y, A_x?"),
    ({"contoller.A_x": 1.0}, "did you mean controller?"),
    ({"controller.A_x": "fast"}, "controller.A_x = 'fast' is invalid: expected a Real value"),
    ({"controller.h": 0.002}, "pass step=<value> instead"),
])
def test_simulate_refuses_a_wrong_parameter_by_name(params, words):
    with pytest.raises(ParameterError) as info:
        rc.simulate("rafsmsc", "uncertain", stop_time=0.3, params=params)
    assert words in str(info.value)


def test_run_and_simulate_default_to_one_stop_time():
    from rapm_cosim.fmu.interface import STOP_TIME

    assert rc.simulate("ctc", "nominal").stop_time == STOP_TIME == 6.283
    parser = build_parser()
    for command in (["simulate", "--out", "x"], ["compare", "--out", "x"]):
        assert parser.parse_args(command).stop_time == STOP_TIME
    assert parser.parse_args(["run", "rose-ctc", "--out", "x"]).stop_time is None  # the system's: 6.283


def test_api_messages_speak_api_and_the_cli_speaks_options(tmp_path, capsys):
    rc.simulate("ctc", "nominal", tmp_path, stop_time=0.01)
    with pytest.raises(RefusedError, match=r"pass overwrite=True to replace it") as info:
        rc.simulate("ctc", "nominal", tmp_path, stop_time=0.01)
    assert "--" not in str(info.value)
    assert "pass --overwrite to replace it, or choose another --out" in cli_terms(info.value)
    with pytest.raises(ParameterError, match=r"^stop_time = 0.001 is invalid"):
        rc.simulate("ctc", "nominal", stop_time=0.001)
    assert main(["simulate", "--stop-time", "0.001", "--out", str(tmp_path / "b")]) == 2
    assert "error: --stop-time = 0.001 is invalid" in capsys.readouterr().err
    # every other message kind in both vocabularies: tests/test_cli_messages.py


def test_compare_takes_param_like_every_command_that_runs_a_loop(tmp_path):
    from rapm_cosim.app.compare import run_comparison

    base = run_comparison(tmp_path / "a", controllers=("ctc",), scenarios=("offset",), stop_time=0.1)
    capped = run_comparison(tmp_path / "b", controllers=("ctc",), scenarios=("offset",), stop_time=0.1,
                            params={"controller.tau_max": 2.0})
    assert base["offset"]["ctc"]["max_tau1"] > 2.0 >= capped["offset"]["ctc"]["max_tau1"]
    assert "--param controller.tau_max=2.0`" in (tmp_path / "b" / "comparison.md").read_text()
    parser = build_parser()
    for command in ("run", "simulate", "compare", "paper"):
        args = parser.parse_args([command, *(["rose-ctc"] if command == "run" else []), "--out", "x",
                                  "--param", "controller.kp_x=1"])
        assert args.param == ["controller.kp_x=1"], command


# ----------------------------------------------------------------------- help and names


@pytest.mark.parametrize(("argv", "words"), [
    (["simulate", "--controller", "rafsmc", "--out", "x"], "did you mean rafsmsc"),
    (["simulate", "--scenario", "uncertan", "--out", "x"], "did you mean uncertain"),
    (["run", "rose-rafsmc", "--out", "x", "--fmu-dir", "nowhere"], "did you mean rose-rafsmsc"),
])
def test_a_misspelt_name_gets_a_did_you_mean(argv, words, capsys):
    assert main(argv) == 2
    assert words in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "usage"), [
    (["run", "rose-ctc", "--out", "x", "--bogus"], "usage: rapm-cosim run "),
    (["study", "montecarlo", "--out", "x", "--bogus"], "usage: rapm-cosim study montecarlo "),
    (["simulate", "--out", "x", "--gains", "A_x=1"], "usage: rapm-cosim simulate "),
])
def test_an_unknown_option_shows_the_subcommands_usage(argv, usage, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(usage) and "unrecognized arguments: " + argv[-1 if argv[-1].startswith("-") else -2] in err


# ----------------------------------------------------------------------- a swapped FMU's error


def test_a_pythonfmu_exception_reaches_the_message():
    from rapm_cosim.execution import ErrorRecord
    from rapm_cosim.master import CosimError

    exc = CosimError("controller", 0.101, "fmi2DoStep", "fatal",
                     "Fatal py exception encountered: [doStep] PyObject_CallMethod\n"
                     "ValueError('gain table has no entry for this pose')")
    record = ErrorRecord.from_cosim(exc)
    assert str(record) == ("component 'controller' failed at t = 0.101 s: fmi2DoStep returned "
                           "fatal: ValueError('gain table has no entry for this pose')")
    assert (record.component, record.time, record.phase, record.function) == ("controller", 0.101, "step",
                                                                               "fmi2DoStep")
    exc.message = "Fatal py exception encountered: [doStep] PyObject_CallMethod"
    assert str(ErrorRecord.from_cosim(exc)).endswith("fatal: (the FMU logged no message)")


def _pages():
    """(command, parser) of every subcommand, ``study montecarlo`` and the like included."""
    import argparse

    def subs(p):
        return [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]

    for name, p in subs(build_parser())[0].choices.items():
        yield name, p
        for inner in subs(p):
            for sub, q in inner.choices.items():
                yield f"{name} {sub}", q


def test_every_subcommand_has_a_description_an_example_and_only_meaningful_defaults():
    import argparse

    pages = dict(_pages())
    assert {"study montecarlo", "study sweep", "study fair", "study run", "tune"} <= set(pages)
    for name, p in pages.items():
        page = p.format_help()
        assert p.description and "examples:\n  rapm-cosim " + name in page, name
        assert "(default: None)" not in page and "['" not in page, (name, page)
        for action in p._actions:
            if action.help in (None, argparse.SUPPRESS) or not action.option_strings or "-h" in action.option_strings:
                continue
            text = p._get_formatter()._get_help_string(action) % {"default": action.default}
            assert text.count("default") <= 1, (name, action.option_strings, text)
            assert action.required or "default" in text, (name, action.option_strings, text)


#: an example's option after which a path names a file the command writes -> the suffix it writes
_WRITES = {("export", "--out"): ".ssp", ("check-swap", "--write-mapping"): ".ssd",
           ("fuzzy-table", "--output"): ".npz", ("port-tables", "--write"): ".md"}
#: files a user brings (named in examples as inputs, written by no command)
_USERS = {"Their.fmu", "my_study.toml"}


def _example_files():
    """(command, option before the file or None, path) for every file an example names."""
    from rapm_cosim.app.cli_help import PAGES

    for command, (_line, examples) in PAGES.items():
        for line in examples.splitlines():
            words = line.split()
            for i, word in enumerate(words):
                if re.search(r"\.(ssv|ssd|ssp|fmu|toml|json|md|npz|csv)$", word):
                    option = words[i - 1] if words[i - 1].startswith("--") else None
                    if option == "--fmu":  # component=FILE; a bare name is looked up in --fmu-dir (fmus)
                        word = word.partition("=")[2]
                        word = word if "/" in word else f"fmus/{word}"
                    yield command, words[1], option, word


def test_the_files_the_examples_name_are_the_ones_the_commands_write(tmp_path, monkeypatch):
    from rapm_cosim.app.building import shipped_ssd_paths
    from rapm_cosim.build.fmus import NATIVE
    from rapm_cosim.build.sources import SLAVES
    from rapm_cosim.fmu.port_tables import BEGIN
    from rapm_cosim.study.report import run_tune

    built = {f"fmus/{m}.fmu" for m in (*SLAVES, *NATIVE)} | {f"fmus/{p.name}" for p in shipped_ssd_paths("fmus")}
    monkeypatch.chdir(tmp_path)
    from rapm_cosim.app.studies import Exec

    # what tune writes into --out, from a tiny budget of the same code
    run_tune(Path("out/tune"), Exec(), ["rafsmsc"], 5, 0, 1, 1, 0.05)
    tuned = {str(p) for p in Path("out/tune").glob("*.ssv")}
    checked = 0
    for page, command, option, path in _example_files():
        checked += 1
        if option is not None and (command, option) in _WRITES:
            assert path.endswith(_WRITES[(command, option)]), (page, option, path)
            if command == "port-tables":
                assert BEGIN in (ROOT / path).read_text(), path  # the file holds the tables
        elif path.startswith("fmus/"):
            assert path in built, (page, path)
        elif path.startswith("out/tune/"):
            assert path in tuned, (page, path, sorted(tuned))
        elif path.startswith("docs/"):
            assert (ROOT / path).is_file(), (page, path)
        else:
            assert Path(path).name in _USERS, (page, path)
    assert checked >= 10


def test_every_help_page_renders(capsys) -> None:
    """``rapm-cosim --help`` and each command's ``--help`` print (argparse %-formats each help
    text: a bare "%" in one made the top-level help an internal error) and exit 0."""
    parser = build_parser()
    commands = [name for a in parser._actions if isinstance(a, argparse._SubParsersAction) for name in a.choices]
    assert "tune-check" in commands and "describe" in commands
    for argv in (["--help"], *([c, "--help"] for c in commands)):
        assert main(list(argv)) == 0, (argv, capsys.readouterr().err)
        assert "usage:" in capsys.readouterr().out, argv
