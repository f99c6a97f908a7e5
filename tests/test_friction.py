"""The first-visit friction of issue 31, each tried as a user would: the command line's
``main()`` (exit code and message), or the co-simulation through it where a run is needed
(those take ``fmu_dir``: slow)."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import pytest

import rapm_cosim as rc
from rapm_cosim.app.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------- --param with a unit


def test_a_parameter_given_with_a_unit_is_the_same_run_as_in_si(tmp_path, capsys):
    assert main(["simulate", "--controller", "ctc", "--stop-time", "0.05", "--out", str(tmp_path / "g"),
                 "--param", "plant.m_payload=500 g"]) == 0
    assert main(["simulate", "--controller", "ctc", "--stop-time", "0.05", "--out", str(tmp_path / "kg"),
                 "--param", "plant.m_payload=0.5"]) == 0
    assert main(["simulate", "--controller", "ctc", "--stop-time", "0.05", "--out", str(tmp_path / "none")]) == 0
    g, kg, none = (rc.read_run(tmp_path / n) for n in ("g", "kg", "none"))
    assert g.metrics.rms_e == kg.metrics.rms_e != none.metrics.rms_e
    ms = rc.simulate("ctc", "nominal", stop_time=0.05, params={"trajectory.omega": "57.29577951308232 deg/s"})
    assert ms.metrics.rms_e == rc.simulate("ctc", "nominal", stop_time=0.05, params={"trajectory.omega": 1.0}).metrics.rms_e


@pytest.mark.parametrize(("value", "words"), [
    ("5 m", "plant.m_payload takes kg"),
    ("heavy", "in SI units (plant.m_payload takes kg)"),
    ("5 parsecs", "a unit the unit table knows (plant.m_payload takes kg"),
])
def test_a_wrong_unit_names_the_unit_the_parameter_takes(value, words, tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path / "x"), "--param", f"plant.m_payload={value}"]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "x" / "results.csv").exists()


def test_a_unit_on_a_parameter_without_one_is_refused(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path / "x"), "--param", "controller.rho=5 m"]) == 2
    assert "a plain number: controller.rho has no unit" in capsys.readouterr().err


def test_the_param_help_says_values_are_si():
    pages = {a.dest: a for a in build_parser()._actions}
    sub = pages["command"].choices
    for command in ("simulate", "run", "compare", "paper"):
        text = sub[command].format_help()
        assert "values are SI" in re.sub(r"\s+", " ", text), command
    assert "in every run" not in re.sub(r"\s+", " ", sub["simulate"].format_help())


# ----------------------------------------------------------------------- describe


def test_describe_lists_a_components_parameters_with_units_and_defaults(capsys):
    assert main(["describe", "plant"]) == 0
    out = capsys.readouterr().out
    assert "| m_payload | Real | kg | 0 | - | payload point mass at the end-effector |" in out
    assert "inputs (5):" in out and "| tau_a1 | Real | N.m |" in out and "outputs (" in out
    assert main(["describe", "rafsmsc-sampled"]) == 0
    out = capsys.readouterr().out
    assert "| share_k | Real | - | 0.5 |" in out and "| A_x | Real | 1/s | 50 |" in out


def test_describe_a_misspelt_component(capsys):
    assert main(["describe", "rafsmc"]) == 2
    assert "did you mean rafsmsc" in capsys.readouterr().err
    assert main(["describe", "controller"]) == 2
    assert "a controller's name: one of ctc, rafsmsc" in capsys.readouterr().err
    assert main(["describe", "missing.fmu"]) == 2
    assert "FMU = 'missing.fmu' is invalid: expected an existing .fmu file" in capsys.readouterr().err


def test_describe_refuses_a_file_that_is_not_an_fmu(tmp_path, capsys):
    """A ``.fmu`` that is not a zip archive: exit 2 naming the file and what it is not (not an
    internal error), as ``run --fmu`` and ``check-swap`` refuse it."""
    text = tmp_path / "text.fmu"
    text.write_text("not a zip archive\n")
    assert main(["describe", str(text)]) == 2
    err = capsys.readouterr().err
    assert f"FMU = '{text}' is invalid: expected an FMU (a zip archive with a modelDescription.xml)" in err
    assert "internal error" not in err


def test_describe_an_fmu_reads_its_model_description(fmu_dir, capsys):
    assert main(["describe", str(fmu_dir / "RapmPlantNative.fmu")]) == 0
    out = capsys.readouterr().out
    assert "| m_payload | Real | kg | 0 |" in out and "| x | Real | m |" in out


# ----------------------------------------------------------------------- options and folders


@pytest.mark.parametrize(("argv", "words"), [
    (["simulate", "--out", "x", "--stop-tme", "1"], "--stop-tme (did you mean --stop-time"),
    (["run", "rose-ctc", "--out", "x", "--scenaro", "noise"], "--scenaro (did you mean --scenario"),
    (["simulat", "--out", "x"], "did you mean simulate?"),
    (["study", "montecarlo", "--out", "x", "--rnus", "3"], "--rnus (did you mean --runs"),
])
def test_a_misspelt_option_or_command_gets_a_did_you_mean(argv, words, capsys):
    assert main(argv) == 2
    assert words in capsys.readouterr().err


def test_an_unwritable_output_folder_is_named_with_the_reason(tmp_path, capsys):
    assert main(["simulate", "--out", "/proc/x", "--stop-time", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "--out /proc/x: cannot write there: creating a folder in /proc fails" in err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["simulate", "--out", str(blocker / "sub"), "--stop-time", "0.01"]) == 2
    assert f"{blocker} is a file, not a folder" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path / "new" / "deeper"), "--stop-time", "0.01"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "new"]  # the probe leaves nothing


def test_the_package_namespace_is_its_api():
    public = [n for n in dir(rc) if not n.startswith("__")]
    assert public == sorted(["API_NAMES", *(n for n in rc.__all__ if not n.startswith("__"))])
    assert not {"Any", "logging", "importlib", "annotations"} & set(dir(rc))


# ----------------------------------------------------------------------- docs


def test_the_check_swap_example_renames_a_port_of_a_to_one_of_b():
    from rapm_cosim.app.cli_help import PAGES

    examples = PAGES["check-swap"][1]
    [rename] = re.findall(r"--rename (\S+)=(\S+)", examples)
    from rapm_cosim.fmu.interface import PLANT

    assert rename[0] in PLANT.names("input")  # A (RapmPlant.fmu) has tau_a1; Their.fmu calls it tau1


def test_tv_tau_has_one_unit_everywhere():
    """TV(tau) is sum |tau(t_k+1) - tau(t_k)| [N m] (rapm_cosim.sim.metrics); per second it
    is the TV(tau) rate [N m/s]: no page calls the rate TV(tau)."""
    from rapm_cosim.sim.metrics import Metrics

    assert Metrics.unit_of("tv_tau") == "N.m" and Metrics.unit_of("tv_rate_tau") == "N.m/s"
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        text = path.read_text()
        assert not re.search(r"TV\(tau\) \[N m/s\]", text), path
        assert not re.search(r"TV\(tau\) \[N m\.?/s", text), path


def test_the_fmi_table_lists_the_native_fmi3_builds():
    text = (ROOT / "docs" / "cosimulation.md").read_text()
    row = next(ln for ln in text.splitlines() if ln.startswith("| built by `rapm-cosim build`"))
    assert "not yet" not in row and "Native-fmi3.fmu" in row


# ----------------------------------------------------------------------- runs (slow)


def test_a_sample_period_that_does_not_divide_the_step_is_refused_before_the_run(fmu_dir, tmp_path, capsys):
    out = tmp_path / "h"
    assert main(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--stop-time", "0.05", "--out", str(out),
                 "--param", "controller.h=0.0015"]) == 2
    err = capsys.readouterr().err
    assert "controller.h = 0.0015 is invalid: expected a sample period [s] that divides the communication step" in err
    assert not out.exists()  # refused before the folder is touched
    assert main(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--stop-time", "0.05", "--out", str(out),
                 "--param", "controller.h=0.5 ms"]) == 0


def _bounded(src: Path, dst: Path, name: str, lo: float, hi: float) -> Path:
    """A copy of ``src`` whose model description declares ``min``/``max`` on ``name``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                text, n = re.subn(rf'(<ScalarVariable name="{name}"[^>]*>\s*<Real )', rf'\1min="{lo}" max="{hi}" ',
                                  text)
                assert n == 1
                data = text.encode()
            zout.writestr(item, data)
    return dst


def test_a_parameter_outside_its_declared_range_is_refused_before_the_run(fmu_dir, tmp_path, capsys):
    fmu = _bounded(fmu_dir / "CtcController.fmu", tmp_path / "CtcBounded.fmu", "kp_x", 0.0, 5000.0)
    base = ["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--stop-time", "0.05", "--fmu", f"controller={fmu}"]
    assert main([*base, "--out", str(tmp_path / "bad"), "--param", "controller.kp_x=6000"]) == 2
    err = capsys.readouterr().err
    assert "controller.kp_x = 6000.0 is invalid: expected a value in [0, 5000] 1/s2, the range its FMU declares" in err
    assert not (tmp_path / "bad").exists()
    assert main([*base, "--out", str(tmp_path / "ok"), "--param", "controller.kp_x=4000"]) == 0
    assert "with controller = CtcBounded.fmu" in capsys.readouterr().out  # the summary names the swap


def test_the_noise_skip_warning_only_where_the_scenario_sets_noise(fmu_dir, tmp_path, capsys, run_process):
    import os
    import sys

    from test_swap_doc import _template

    d = tmp_path / "pd"
    d.mkdir()
    (d / "pd_controller.py").write_text(_template())
    run_process([sys.executable, "-m", "pythonfmu", "build", "-f", "pd_controller.py", "--no-external-tool"],
                cwd=d, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True, capture_output=True, timeout=300)
    warned = {}
    for scenario in ("uncertain", "noise"):
        assert main(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--stop-time", "0.02", "--scenario", scenario,
                     "--fmu", f"controller={d / 'PdController.fmu'}", "--out", str(tmp_path / scenario)]) == 0
        captured = capsys.readouterr()
        warned[scenario] = "skipping parameter bindings" in captured.err
        assert "with controller = PdController.fmu" in captured.out
    assert warned == {"uncertain": False, "noise": True}


def test_an_interrupted_paper_resumes_the_runs_it_finished(fmu_dir, tmp_path, capsys, caplog):
    out = tmp_path / "paper"
    base = ["paper", "--fmu-dir", str(fmu_dir), "--stop-time", "0.02", "--out", str(out)]
    assert main(base) == 0
    first = json.loads((out / "comparison.json").read_text())
    # an interrupted comparison: no table yet, one run unfinished
    (out / "comparison.md").unlink()
    (out / "comparison.json").unlink()
    info = json.loads((out / "offset" / "rose-rafsmsc" / "metrics.json").read_text())
    (out / "offset" / "rose-rafsmsc" / "metrics.json").write_text(json.dumps({**info, "status": "interrupted",
                                                                              "completed": False}))
    capsys.readouterr()
    caplog.clear()
    with caplog.at_level("INFO", logger="rapm_cosim.app.paper"):
        assert main(base) == 0
    messages = [r.getMessage() for r in caplog.records if r.name == "rapm_cosim.app.paper"]
    assert sum("resumed from" in m for m in messages) == 9, messages
    assert "offset / rose-rafsmsc" in messages
    again = json.loads((out / "comparison.json").read_text())
    assert again["offset"]["rafsmsc"]["rms_e"] == first["offset"]["rafsmsc"]["rms_e"]
    assert again["uncertain"]["ctc"]["rms_e"] == first["uncertain"]["ctc"]["rms_e"]
    # a finished comparison is refused; another stop time does not take the runs of this one
    assert main(base) == 2
    (out / "comparison.md").unlink()
    (out / "comparison.json").unlink()
    assert main([*base[:-4], "--stop-time", "0.03", "--out", str(out)]) == 2
    assert "holds an earlier result" in capsys.readouterr().err


# ----------------------------------------------------------------------- figures


@pytest.fixture(scope="module")
def two_runs():
    from rapm_cosim.app.api import simulate

    return {"CTC": simulate("ctc", "uncertain", stop_time=1.2).results.as_dict(),
            "RAFSMSC": simulate("rafsmsc", "uncertain", stop_time=1.2).results.as_dict()}


def test_one_colour_per_controller_in_every_figure(two_runs):
    from matplotlib.colors import to_hex

    from rapm_cosim.app.plot import errors_figure, paths_figure
    from rapm_cosim.study.plots import controller_colour

    assert controller_colour("CTC") == controller_colour("ctc") != controller_colour("RAFSMSC")
    assert len({controller_colour(n) for n in ("ctc", "rafsmsc", "rafsmsc-sampled", "ctc-integral", "ctc-sampled")}) == 5
    for runs in (two_runs, {"RAFSMSC": two_runs["RAFSMSC"]}):  # alone (sliding terms), it keeps its colour
        for fig in (paths_figure(runs, "t"), errors_figure(runs, "t")):
            labels = [*runs] * (len(fig.axes) // len(runs))  # Fig. 5's axes row by row, one column per run
            assert len(labels) == len(fig.axes) >= len(runs)
            for ax, label in zip(fig.axes, labels):
                coloured = {to_hex(line.get_color()) for line in ax.lines if to_hex(line.get_color()) != "#000000"}
                assert coloured == {controller_colour(label)}, (label, coloured)
            fig.clf()


def test_the_figures_scale_is_shared_on_request_and_the_caption_says_which(two_runs):
    from rapm_cosim.app.plot import errors_figure, magnification, paths_figure

    own, shared = paths_figure(two_runs, "t", "own"), paths_figure(two_runs, "t", "shared")
    k_ctc, k_raf = magnification({"CTC": two_runs["CTC"]}), magnification({"RAFSMSC": two_runs["RAFSMSC"]})
    assert k_ctc != k_raf  # each its own by default ...
    assert [ax.get_title() for ax in own.axes] == [f"CTC: desired + {k_ctc:g} x error",
                                                  f"RAFSMSC: desired + {k_raf:g} x error"]
    k = magnification(two_runs)  # ... one for both when shared
    assert [ax.get_title() for ax in shared.axes] == [f"CTC: desired + {k:g} x error", f"RAFSMSC: desired + {k:g} x error"]
    assert "each run its own scale" in own._suptitle.get_text() and "the default" in own._suptitle.get_text()
    assert "all runs on one scale" in shared._suptitle.get_text()
    fig = errors_figure(two_runs, "t", "shared")
    assert len({ax.get_ylabel() for ax in fig.axes[:2]}) == 1 and fig.axes[0].get_ylim() == fig.axes[1].get_ylim()
    assert main(["paper", "--out", "x", "--scale", "big"]) == 2


def test_describe_checks_an_fmu_against_the_reading_limits_first(tmp_path, capsys):
    bomb = tmp_path / "bomb.fmu"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", b"\0" * (8 << 20))  # 8 MiB of zeros: ratio ~1000
    assert main(["describe", str(bomb)]) == 2
    assert "max_compression_ratio" in capsys.readouterr().err
