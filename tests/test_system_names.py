"""Every system ``rapm-cosim build`` writes runs by name (``run``, ``export``, a study's
``--base``, ``check-swap --system``): the names, the refusals (an unknown name lists the known
ones with a "did you mean"; a known one whose FMUs are not in the folder names the build
command that writes them), and check-swap finding the component of a native twin or a
variant by its model name (no ``--component``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from md_fmus import write_md_fmu

from rapm_cosim.app.building import built_system, shipped_ssd_paths
from rapm_cosim.app.check_swap import check_swap
from rapm_cosim.app.systems import named_system, system_names, write_shipped_ssd
from rapm_cosim.common.errors import NotBuiltError, ParameterError
from rapm_cosim.master.ssp import read_ssd

#: every name, with the FMU file of its controller (the other components follow the same build)
CONTROLLER_FILE = {"rose-ctc": "CtcController.fmu", "rose-rafsmsc": "RafsmscController.fmu",
                   "rose-rafsmsc-sampled": "RafsmscSampledController.fmu",
                   "rose-ctc-integral": "CtcIntegralController.fmu", "rose-ctc-sampled": "CtcSampledController.fmu",
                   "rose-ctc-native": "CtcControllerNative.fmu", "rose-rafsmsc-native": "RafsmscControllerNative.fmu",
                   "rose-ctc-fmi3": "CtcController-fmi3.fmu", "rose-rafsmsc-fmi3": "RafsmscController-fmi3.fmu",
                   "rose-ctc-native-fmi3": "CtcControllerNative-fmi3.fmu",
                   "rose-rafsmsc-native-fmi3": "RafsmscControllerNative-fmi3.fmu"}


def test_every_name_is_a_system_the_build_writes() -> None:
    assert set(system_names()) == set(CONTROLLER_FILE)
    fmi2 = {p.name for p in shipped_ssd_paths("d")}
    for name in system_names():
        if name.endswith("-fmi3"):
            continue
        assert f"{name}.ssd" in fmi2 and f"{name}-offset.ssd" in fmi2, name


@pytest.mark.parametrize("name", sorted(CONTROLLER_FILE))
def test_a_name_gives_the_system_build_writes_for_it(tmp_path: Path, name: str) -> None:
    system = named_system(name, tmp_path, "offset")
    ctrl = system.component("controller")
    assert Path(ctrl.source) == tmp_path / CONTROLLER_FILE[name]
    # the offset scenario's bindings: the plant starts 5 mm off the rose, at rest
    values = {p.name: p.value for b in system.component("plant").parameter_bindings for p in b.parameters}
    assert (values["x0"], values["y0"], values["vx0"]) == (0.305, 0.255, 0.0)
    path = write_shipped_ssd(name, tmp_path, "offset")
    assert path == tmp_path / f"{name}-offset.ssd"
    ssd = read_ssd(path)
    assert tuple(c.name for c in ssd.components) == ("trajectory", "controller", "plant")
    assert Path(ssd.component("controller").source).name == CONTROLLER_FILE[name]


def test_an_unknown_name_lists_the_known_ones_and_a_close_one() -> None:
    with pytest.raises(ParameterError) as info:
        named_system("rose-ctc-natve", ".")
    text = str(info.value)
    assert all(n in text for n in system_names())
    assert "did you mean rose-ctc-native" in text


def test_an_ssd_stem_as_a_name_says_which_scenario_to_pass() -> None:
    with pytest.raises(ParameterError, match=r"did you mean rose-rafsmsc-native with scenario='offset'\?"):
        named_system("rose-rafsmsc-native-offset", ".")


def test_the_cli_names_the_scenario_option_for_an_ssd_stem(capsys: pytest.CaptureFixture[str],
                                                           tmp_path: Path) -> None:
    from rapm_cosim.app.cli import main

    assert main(["run", "rose-ctc-native-uncertain", "--out", str(tmp_path / "o"),
                 "--fmu-dir", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "did you mean rose-ctc-native with --scenario uncertain?" in err and "rose-ctc-native-fmi3" in err
    assert not (tmp_path / "nowhere").exists() and not (tmp_path / "o").exists()  # nothing built or written


def test_an_fmi3_system_not_built_names_the_build_option(tmp_path: Path) -> None:
    with pytest.raises(NotBuiltError) as info:
        built_system("rose-ctc-native-fmi3", tmp_path, "uncertain")
    err = info.value
    assert err.command == "rapm-cosim build --fmi-version 3"
    assert err.missing == ("RoseTrajectoryNative-fmi3.fmu", "CtcControllerNative-fmi3.fmu", "RapmPlantNative-fmi3.fmu")
    assert f"`rapm-cosim build --fmi-version 3 --out {tmp_path}` writes them" in str(err)
    assert list(tmp_path.iterdir()) == []  # the FMI 3.0 systems are not built on the fly


def test_an_fmi3_system_missing_one_fmu_names_that_one(tmp_path: Path) -> None:
    for f in ("RoseTrajectory-fmi3.fmu", "RapmPlant-fmi3.fmu"):
        (tmp_path / f).write_bytes(b"")
    with pytest.raises(NotBuiltError, match=r"needs CtcController-fmi3\.fmu in .*, which is not there: "
                                            r"`rapm-cosim build --fmi-version 3 --out .*` writes it$"):
        built_system("rose-ctc-fmi3", tmp_path)


def test_a_native_system_without_a_compiler_says_so(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rapm_cosim.app.building as building
    import rapm_cosim.build.sources as sources

    for f in ("RoseTrajectory.fmu", "CtcController.fmu", "RapmPlant.fmu"):  # what a build without cc leaves
        (tmp_path / f).write_bytes(b"")
    monkeypatch.setattr(building, "ensure_built", lambda d: [])
    monkeypatch.setattr(sources, "c_compiler", lambda: None)
    with pytest.raises(NotBuiltError) as info:
        built_system("rose-ctc-native", tmp_path)
    assert info.value.command == "rapm-cosim build"
    assert "RapmPlantNative.fmu" in str(info.value) and "none found, set CC" in str(info.value)


def test_a_bad_scenario_of_a_named_system_is_refused_before_anything_is_built(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="noise"):
        built_system("rose-rafsmsc-native", tmp_path / "fmus", "noise")
    assert not (tmp_path / "fmus").exists()


def test_a_study_base_by_an_unknown_name_lists_the_names() -> None:
    from rapm_cosim.app.studies import Exec

    with pytest.raises(ParameterError, match=r"base = 'rose-ctc-nativ' is invalid: .*rose-rafsmsc-native-fmi3\) "
                                             r"or an existing \.ssd/\.ssp \(did you mean rose-ctc-native"):
        Exec(base="rose-ctc-nativ").resolve()


@pytest.mark.parametrize(("model", "component", "expected"), [
    ("CtcControllerNative", "controller", ("rose-ctc-native",)),
    ("RafsmscControllerNative", "controller", ("rose-rafsmsc-native",)),
    ("RoseTrajectoryNative", "trajectory", ("rose-ctc-native", "rose-rafsmsc-native")),
    ("RapmPlantNative", "plant", ("rose-ctc-native", "rose-rafsmsc-native")),
    ("CtcIntegralController", "controller", ("rose-ctc-integral",)),
    ("RafsmscSampledController", "controller", ("rose-rafsmsc-sampled",)),
    ("CtcController", "controller", ("rose-ctc",)),
    ("RapmPlant", "plant", ("rose-ctc", "rose-rafsmsc")),
])
def test_check_swap_finds_a_twin_or_variant_by_its_model_name(model: str, component: str,
                                                              expected: tuple[str, ...], tmp_path: Path) -> None:
    fmu = write_md_fmu(tmp_path / f"{model}.fmu", model, model.removesuffix("Native"))
    report = check_swap(fmu, fmu)
    assert (report.component, report.systems) == (component, expected)


def test_check_swap_fits_an_unknown_controller_by_its_ports_and_their_causality(tmp_path: Path) -> None:
    """A controller of another name has the trajectory's port names too (as inputs): only the
    controller fits; a trajectory's ports fit only the trajectory."""
    ctrl = write_md_fmu(tmp_path / "TheirController.fmu", "TheirController", "CtcController")
    report = check_swap(ctrl, ctrl)
    assert (report.component, report.systems) == ("controller", ("rose-ctc", "rose-rafsmsc"))
    traj = write_md_fmu(tmp_path / "TheirTrajectory.fmu", "TheirTrajectory", "RoseTrajectory")
    assert check_swap(traj, traj).component == "trajectory"


# ------------------------------------------------------------------ slow: runs by name


def test_the_native_ctc_by_name_runs_the_native_loop_like_rose_ctc(fmu_dir: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """``run rose-ctc-native --fmu-dir --scenario``: the all-native loop (the twins are bit-identical
    to the Python FMUs, so its results are rose-ctc's)."""
    import rapm_cosim as rc
    from rapm_cosim.app.cli import main

    assert main(["run", "rose-ctc-native", "--fmu-dir", str(fmu_dir), "--scenario", "uncertain",
                 "--stop-time", "0.3", "--out", str(tmp_path / "native")]) == 0
    assert "rose-ctc-native / uncertain" in capsys.readouterr().out
    native = rc.read_run(tmp_path / "native")
    assert {Path(f).name for f in native.results.fmus.values()} == {
        "RoseTrajectoryNative.fmu", "CtcControllerNative.fmu", "RapmPlantNative.fmu"}
    python = rc.run("rose-ctc", scenario="uncertain", stop_time=0.3, fmu_dir=fmu_dir)
    for col in ("plant.x", "plant.y", "controller.tau_a1", "controller.tau_a3"):
        assert np.array_equal(native.results[col], python.results[col], equal_nan=True), col


def test_a_ctc_variant_by_name_runs_its_own_controller(fmu_dir: Path, tmp_path: Path) -> None:
    import rapm_cosim as rc

    cosim = rc.run("rose-ctc-integral", scenario="offset", stop_time=0.5, fmu_dir=fmu_dir)
    ref = rc.simulate("ctc-integral", "offset", stop_time=0.5)
    assert cosim.results.fmus["controller"].endswith("CtcIntegralController.fmu")
    for col in ("controller.tau_a1", "plant.x", "plant.y"):
        np.testing.assert_allclose(cosim.results[col][1:], ref.results[col][1:], rtol=1e-9, atol=1e-12, err_msg=col)
    ctc = rc.simulate("ctc", "offset", stop_time=0.5)
    assert not np.allclose(ctc.results["controller.tau_a1"][1:], ref.results["controller.tau_a1"][1:])
    out = rc.export("rose-ctc-sampled", tmp_path / "s.ssp", scenario="offset", fmu_dir=fmu_dir)
    import zipfile

    assert "resources/CtcSampledController.fmu" in zipfile.ZipFile(out).namelist()


def test_check_swap_says_why_an_unknown_fmu_fits_no_component(tmp_path: Path) -> None:
    """--component is needed only when the ports fit none or several components: the message
    says, per component, the port that does not fit."""
    from rapm_cosim.app.check_swap.fmu_info import SwapArgumentError

    # the controller with x_d an output: neither a controller (x_d is an input there) nor anything else
    odd = write_md_fmu(tmp_path / "TheirController.fmu", "TheirController", "CtcController",
                       edit={"x_d": {"causality": "output"}})
    with pytest.raises(SwapArgumentError) as info:
        check_swap(odd, odd)
    text = str(info.value)
    assert ("its ports fit no component (trajectory: A's 'y_d' is an input, not an output; controller: A's 'x_d' "
            "is an output, not an input; plant: A's 'tau_a1' is an output, not an input); pass component=NAME") in text


def test_a_study_base_by_name_is_the_system_build_writes(fmu_dir: Path) -> None:
    """``--base rose-ctc-native``: the .ssd written into --fmu-dir, its own controller the CTC's
    native twin (the other laws' native twins beside it), as ``--base fmus/rose-ctc-native.ssd``."""
    from rapm_cosim.app.studies import Exec

    base, bundle = Exec(base="rose-ctc-native", fmu_dir=fmu_dir).resolve()
    assert base is not None and bundle is not None
    assert (fmu_dir / "rose-ctc-native.ssd").is_file()
    assert base.own_law == "ctc" and base.controller_fmus["rafsmsc"] == "RafsmscControllerNative.fmu"
    by_path, _ = Exec(base=str(fmu_dir / "rose-ctc-native.ssd")).resolve()
    assert by_path == base
