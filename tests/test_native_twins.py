"""The native twins of the Python FMUs (C, fmu_src/native/) against them: RoseTrajectoryNative,
CtcControllerNative, RafsmscControllerNative (and the sources of every native FMU, RapmPlantNative
included).

Checks: the modelDescription declares the Python FMU's interface (ports, parameters, defaults,
units, variability, dependencies, default experiment) and its C sources; ``check-swap`` says the
twin is a drop-in; the outputs are bit-identical to the Python FMU's (fmpy.simulate_fmu over
the default experiment, several parameter sets) and so are the shipped systems' results with
the twin swapped in, in every shipped scenario (the table of max |native - python| is printed);
bad parameters and refused steps give the Python FMU's checks and words; with ``binaries/``
deleted, fmpy compiles the FMU from its sources (``fmpy compile``, cmake)
and the results are the same to the bit.
"""

from __future__ import annotations

import math
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from run_helpers import run_code
from test_native_plant import Slave

from rapm_cosim.common.python_modules import forget_fmu_modules

#: native twin -> its Python FMU
TWINS = {"RoseTrajectoryNative": "RoseTrajectory", "CtcControllerNative": "CtcController",
         "RafsmscControllerNative": "RafsmscController"}
#: what check-swap says each twin replaces
ROLES = {"RoseTrajectoryNative": "the trajectory of rose-ctc, rose-rafsmsc", "CtcControllerNative":
         "the controller of rose-ctc", "RafsmscControllerNative": "the controller of rose-rafsmsc"}
#: every native FMU of ``rapm-cosim build``, for the sources tests
NATIVE = ("RapmPlantNative", "RoseTrajectoryNative", "CtcControllerNative", "RafsmscControllerNative")
#: the all-native rose-ctc loop
ALL_NATIVE = {"trajectory": "RoseTrajectoryNative", "controller": "CtcControllerNative", "plant": "RapmPlantNative"}
#: the all-native rose-rafsmsc loop
ALL_NATIVE_RAFSMSC = {**ALL_NATIVE, "controller": "RafsmscControllerNative"}
ROSES = [{}, {"amplitude": 0.05, "omega": 2.5, "petal_factor": 3.0, "center_x": 0.31, "center_y": -0.2},
         {"amplitude": 1e-3, "omega": 0.1, "petal_factor": 0.5}]


def _key(v):
    start = v.start if v.start is None or v.type == "Boolean" else float(v.start)
    return (v.name, v.valueReference, v.causality, v.variability, v.type, v.unit, v.description, start)


@pytest.mark.parametrize("twin", TWINS)
def test_twin_declares_the_python_fmus_interface_and_its_sources(fmu_dir, twin):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    path = fmu_dir / f"{twin}.fmu"
    assert validate_fmu(str(path)) == []
    nat = read_model_description(str(path))
    py = read_model_description(str(fmu_dir / f"{TWINS[twin]}.fmu"))
    assert nat.modelName == nat.coSimulation.modelIdentifier == twin
    assert [_key(v) for v in nat.modelVariables] == [_key(v) for v in py.modelVariables]
    deps = lambda md: [(u.variable.name, sorted(d.name for d in (u.dependencies or []))) for u in md.outputs]  # noqa: E731
    assert deps(nat) == deps(py)
    de_n, de_p = nat.defaultExperiment, py.defaultExperiment
    assert (float(de_n.startTime), float(de_n.stopTime), float(de_n.stepSize)) == (
        float(de_p.startTime), float(de_p.stopTime), float(de_p.stepSize))
    assert {u.name for u in nat.unitDefinitions} == {u.name for u in py.unitDefinitions}
    assert nat.coSimulation.canGetAndSetFMUstate and not nat.coSimulation.needsExecutionTool


@pytest.mark.parametrize("twin", TWINS)
def test_check_swap_says_the_twin_is_a_drop_in(fmu_dir, twin, run_process):
    import sys

    proc = run_process([sys.executable, "-m", "rapm_cosim", "check-swap", str(fmu_dir / f"{TWINS[twin]}.fmu"),
                        str(fmu_dir / f"{twin}.fmu")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith(f"verdict: B can replace A as {ROLES[twin]}: a drop-in")


@pytest.mark.parametrize("params", ROSES, ids=["default", "other-rose", "slow-rose"])
def test_trajectory_twin_is_bit_identical_alone(fmu_dir, params):
    from fmpy import simulate_fmu

    py = simulate_fmu(str(fmu_dir / "RoseTrajectory.fmu"), start_values=params)
    nat = simulate_fmu(str(fmu_dir / "RoseTrajectoryNative.fmu"), start_values=params)
    assert py.dtype.names == nat.dtype.names and len(py) == len(nat) > 700
    for name in py.dtype.names:
        assert np.array_equal(py[name], nat[name]), name
    assert np.ptp(py["x_d"]) > 0.0  # it moved


def test_trajectory_twin_in_every_shipped_scenario_is_bit_identical(tmp_path, fmu_dir):
    from rapm_cosim.sim.scenarios import SCENARIOS

    table = []
    for system in ("rose-ctc", "rose-rafsmsc"):
        for scenario in SCENARIOS:
            code_p, py = run_code(system, tmp_path / f"{system}-{scenario}-py", fmu_dir, scenario=scenario)
            code_n, nat = run_code(system, tmp_path / f"{system}-{scenario}-nat", fmu_dir, scenario=scenario,
                                   fmus={"trajectory": str(fmu_dir / "RoseTrajectoryNative.fmu")})
            assert code_p == code_n == 0, (system, scenario)
            assert py is not None and nat is not None and list(py) == list(nat)
            worst = max(float(np.nanmax(np.abs(nat[c] - py[c]))) for c in py if c != "time")
            table.append((system, scenario, worst))
            for c in py:  # (the controller's outputs of the last row are NaN: the recording rule)
                assert np.array_equal(py[c], nat[c], equal_nan=True), (system, scenario, c)
    print("\nRoseTrajectoryNative against RoseTrajectory, max |native - python| over every column:")
    for row in table:
        print(f"  {row[0]:<14} {row[1]:<12} {row[2]:g}")


def test_ctc_twin_alone_is_bit_identical(fmu_dir):
    """fmpy.simulate_fmu of each controller alone, its inputs at their start values."""
    from fmpy import simulate_fmu

    py = simulate_fmu(str(fmu_dir / "CtcController.fmu"), output_interval=1e-3, stop_time=0.5)
    nat = simulate_fmu(str(fmu_dir / "CtcControllerNative.fmu"), output_interval=1e-3, stop_time=0.5)
    assert py.dtype.names == nat.dtype.names and len(py) == len(nat) == 501
    for name in py.dtype.names:
        assert np.array_equal(py[name], nat[name]), name
    assert np.any(py["tau_a1"] != 0.0)


def test_the_all_native_rose_ctc_loop_is_bit_identical_in_every_scenario_but_noise(tmp_path, fmu_dir):
    from rapm_cosim.sim.scenarios import SCENARIOS

    swaps = {comp: str(fmu_dir / f"{model}.fmu") for comp, model in ALL_NATIVE.items()}
    table = []
    for scenario in SCENARIOS:
        if scenario == "noise":
            continue
        code_p, py = run_code("rose-ctc", tmp_path / f"{scenario}-py", fmu_dir, scenario=scenario)
        code_n, nat = run_code("rose-ctc", tmp_path / f"{scenario}-nat", fmu_dir, scenario=scenario, fmus=swaps)
        assert code_p == code_n == 0, scenario
        assert py is not None and nat is not None and list(py) == list(nat)
        table.append((scenario, max(float(np.nanmax(np.abs(nat[c] - py[c]))) for c in py if c != "time")))
        for c in py:
            assert np.array_equal(py[c], nat[c], equal_nan=True), (scenario, c)
    print("\nrose-ctc, all native against all Python, max |native - python| over every column:")
    for scenario, worst in table:
        print(f"  {scenario:<12} {worst:g}")


def test_the_native_ctc_refuses_measurement_noise_naming_why(tmp_path, fmu_dir):
    from rapm_cosim.app.runs import run_system
    from rapm_cosim.common.errors import RapmError

    with pytest.raises(RapmError) as exc:  # refused at initialisation: the run does not start
        run_system("rose-ctc", tmp_path / "n", fmu_dir=fmu_dir, scenario="noise",
                   fmus={"controller": str(fmu_dir / "CtcControllerNative.fmu")})
    err = str(exc.value)
    assert "parameter noise_pos = 1e-05 is invalid: expected 0: CtcControllerNative has no measurement noise" in err
    assert "use CtcController.fmu for noisy measurements" in err and "(the run did not start)" in err


@pytest.mark.parametrize("model", NATIVE)
def test_native_fmus_carry_and_declare_their_sources(fmu_dir, model):
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as zf:
        names = set(zf.namelist())
        root = ET.fromstring(zf.read("modelDescription.xml"))
    declared = [f.get("name") for f in root.findall("./CoSimulation/SourceFiles/File")]
    assert declared and all(f"sources/{f}" in names for f in declared)
    assert {n for n in names if n.startswith("sources/") and n.endswith(".c")} == {f"sources/{f}" for f in declared}


@pytest.mark.parametrize("model", NATIVE)
def test_with_binaries_removed_fmpy_compiles_the_sources_and_gets_the_same_results(fmu_dir, tmp_path, model,
                                                                                   c_compiler, run_process):
    import sys

    from fmpy import simulate_fmu

    if shutil.which("cmake") is None:
        pytest.fail("cmake is needed by fmpy compile")
    src = tmp_path / f"{model}.fmu"
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as zin, zipfile.ZipFile(src, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if not info.filename.startswith("binaries/"):
                zout.writestr(info, zin.read(info.filename))
    with zipfile.ZipFile(src) as zf:
        assert not [n for n in zf.namelist() if n.startswith("binaries/")]
    # the command an importer on another platform runs: fmpy compile <fmu> (cmake, the C compiler)
    proc = run_process([sys.executable, "-m", "fmpy.cli", "compile", str(src)], capture_output=True, text=True,
                       timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    with zipfile.ZipFile(src) as zf:
        assert f"binaries/linux64/{model}.so" in zf.namelist()
    inputs = None
    if model == "RapmPlantNative":
        t = np.arange(0.0, 2.0, 1e-3)
        inputs = np.array(list(zip(t, 0.3 * np.sin(2 * np.pi * t), 0.2 * np.cos(3 * t), 0.1 * np.sin(t))),
                          dtype=[("time", float), ("tau_a1", float), ("tau_a2", float), ("tau_a3", float)])
    kw = {"input": inputs, "stop_time": 2.0} if inputs is not None else {}
    ours = simulate_fmu(str(fmu_dir / f"{model}.fmu"), **kw)
    theirs = simulate_fmu(str(src), **kw)
    forget_fmu_modules(Path(tmp_path))
    assert ours.dtype.names == theirs.dtype.names and len(ours) == len(theirs)
    for name in ours.dtype.names:
        assert np.array_equal(ours[name], theirs[name]), name


def test_build_writes_the_all_native_system_and_run_and_export_take_it(tmp_path, fmu_dir):
    from rapm_cosim.app.building import shipped_ssd_paths, write_systems
    from rapm_cosim.app.export import export_system
    from rapm_cosim.app.systems import native_scenarios

    written = write_systems(fmu_dir)
    names = {p.name for p in written}
    assert {p.name for p in shipped_ssd_paths(fmu_dir)} == names
    for base in ("rose-ctc-native", "rose-rafsmsc-native"):
        assert {f"{base}.ssd", f"{base}-uncertain.ssd", f"{base}-disturbance.ssd", f"{base}-offset.ssd"} <= names
        assert f"{base}-noise.ssd" not in names
    assert "noise" not in native_scenarios()
    text = (fmu_dir / "rose-rafsmsc-native-offset.ssd").read_text()
    for model in ALL_NATIVE_RAFSMSC.values():
        assert f'source="{model}.fmu"' in text
    text = (fmu_dir / "rose-ctc-native-uncertain.ssd").read_text()
    for model in ALL_NATIVE.values():
        assert f'source="{model}.fmu"' in text
    for system, scenario in (("rose-ctc", "uncertain"), ("rose-rafsmsc", "offset")):
        out = tmp_path / system
        code_p, py = run_code(system, out / "py", fmu_dir, scenario=scenario)
        native = str(fmu_dir / f"{system}-native-{scenario}.ssd")
        code_n, nat = run_code(native, out / "nat")
        ssp = export_system(native, out / "native.ssp")
        code_s, packed = run_code(str(ssp), out / "ssp")
        assert code_p == code_n == code_s == 0, system
        assert py is not None and nat is not None and packed is not None
        for c in py:  # (the column names are the components', not the FMUs')
            assert np.array_equal(py[c], nat[c], equal_nan=True), (system, c)
            assert np.array_equal(py[c], packed[c], equal_nan=True), (system, c)


@pytest.mark.parametrize("name", ["rose-ctc-native", "rose-rafsmsc-native"])
def test_a_native_system_in_the_noise_scenario_is_refused_naming_why(name):
    from rapm_cosim.app.systems import named_system
    from rapm_cosim.common.errors import ParameterError

    with pytest.raises(ParameterError, match=r"scenario = 'noise' is invalid: expected one of nominal, uncertain, "
                                             rf"disturbance, offset for {name} \(its native controller has "
                                             r"no measurement noise\)"):
        named_system(name, ".", "noise")


def test_a_study_on_the_native_system_keeps_its_native_controller(fmu_dir) -> None:
    """The study engine's FMU base of rose-ctc-native.ssd: its own controller (the CTC's native
    twin) runs the ctc variations, no Python CtcController is swapped in; the other laws'
    FMUs beside it are."""
    from rapm_cosim.app.building import write_systems
    from rapm_cosim.fmu.interface import LAW_INTERFACES
    from rapm_cosim.study.execute import bundle_from_system

    write_systems(fmu_dir)
    base, _bundle = bundle_from_system(fmu_dir / "rose-ctc-native.ssd")
    assert base.own_law == "ctc"
    assert "ctc" not in base.controller_fmus
    # the other laws' native twins where they exist, else their Python FMUs
    expected = {law: (f"{iface.model_name}Native.fmu" if (fmu_dir / f"{iface.model_name}Native.fmu").is_file()
                      else f"{iface.model_name}.fmu") for law, iface in LAW_INTERFACES.items() if law != "ctc"}
    assert dict(base.controller_fmus) == expected
    python, _ = bundle_from_system(fmu_dir / "rose-ctc.ssd")
    assert python.own_law == "ctc" and "ctc" not in python.controller_fmus
    assert all(not f.endswith("Native.fmu") for f in python.controller_fmus.values())




# ------------------------------------------------------------------ RafsmscControllerNative

#: parameter sets of the RAFSMSC alone: the defaults, the ablations, other gains and scaling
RAFSMSC_PARAMS = [{}, {"fuzzy": False}, {"adapt": False}, {"R_x": 0.0, "R_y": 0.0},
                  {"gamma": 5.0, "theta_lo": 0.9, "theta_hi": 1.1, "rho": 50.0, "delta_r": 0.0, "tau_max": math.inf,
                   "s_scale": 0.001, "sdot_scale": 0.5, "eps_scale": 3.0, "k_scale": 7.0, "sdot_filter": 0.0}]
#: the measured state off the reference, so that the law and its memory work from the first sample
OFF_REFERENCE = {"x": 0.30005, "y": 0.24998, "vx": 0.1995, "vy": 0.0003}


@pytest.mark.parametrize("params", RAFSMSC_PARAMS, ids=["default", "const", "noadapt", "nosync", "other"])
def test_rafsmsc_twin_alone_is_bit_identical(fmu_dir, params):
    """fmpy.simulate_fmu of each controller alone, 0.5 s, the measured state held off the reference."""
    from fmpy import simulate_fmu

    start = {**OFF_REFERENCE, **params}
    py = simulate_fmu(str(fmu_dir / "RafsmscController.fmu"), output_interval=1e-3, stop_time=0.5,
                      start_values=start)
    nat = simulate_fmu(str(fmu_dir / "RafsmscControllerNative.fmu"), output_interval=1e-3, stop_time=0.5,
                       start_values=start)
    assert py.dtype.names == nat.dtype.names and len(py) == len(nat) == 501
    for name in py.dtype.names:
        assert np.array_equal(py[name], nat[name]), name
    assert np.ptp(py["tau_a1"][1:]) > 0.0  # the memory (the integral, Theta_hat) moved the outputs


def _loop_table(tmp_path, fmu_dir, system, swaps, params=None):
    from rapm_cosim.sim.scenarios import SCENARIOS

    table = []
    for scenario in SCENARIOS:
        if scenario == "noise":
            continue
        code_p, py = run_code(system, tmp_path / f"{scenario}-py", fmu_dir, scenario=scenario, params=params)
        code_n, nat = run_code(system, tmp_path / f"{scenario}-nat", fmu_dir, scenario=scenario, fmus=swaps,
                               params=params)
        assert code_p == code_n == 0, scenario
        assert py is not None and nat is not None and list(py) == list(nat) and len(py["time"]) == 6284
        table.append((scenario, max(float(np.nanmax(np.abs(nat[c] - py[c]))) for c in py if c != "time")))
        for c in py:
            assert np.array_equal(py[c], nat[c], equal_nan=True), (scenario, c)
    return table


def test_the_all_native_rose_rafsmsc_loop_is_bit_identical_in_every_scenario_but_noise(tmp_path, fmu_dir):
    swaps = {comp: str(fmu_dir / f"{model}.fmu") for comp, model in ALL_NATIVE_RAFSMSC.items()}
    table = _loop_table(tmp_path / "all", fmu_dir, "rose-rafsmsc", swaps)
    only = _loop_table(tmp_path / "ctrl", fmu_dir, "rose-rafsmsc",
                       {"controller": str(fmu_dir / "RafsmscControllerNative.fmu")})
    print("\nrose-rafsmsc, max |native - python| over every column: all native / the controller only")
    for (scenario, worst), (_s, worst_c) in zip(table, only):
        print(f"  {scenario:<12} {worst:g} / {worst_c:g}")


@pytest.mark.parametrize("gains", [{"fuzzy": False}, {"adapt": False}, {"R_x": 0.0, "R_y": 0.0}],
                         ids=["const", "noadapt", "nosync"])
def test_the_all_native_rose_rafsmsc_ablations_are_bit_identical(tmp_path, fmu_dir, gains):
    swaps = {comp: str(fmu_dir / f"{model}.fmu") for comp, model in ALL_NATIVE_RAFSMSC.items()}
    params = {f"controller.{k}": v for k, v in gains.items()}
    code_p, py = run_code("rose-rafsmsc", tmp_path / "py", fmu_dir, scenario="uncertain", params=params)
    code_n, nat = run_code("rose-rafsmsc", tmp_path / "nat", fmu_dir, scenario="uncertain", params=params,
                           fmus=swaps)
    assert code_p == code_n == 0 and py is not None and nat is not None
    for c in py:
        assert np.array_equal(py[c], nat[c], equal_nan=True), c


def test_a_sign_flipped_in_the_native_law_fails_the_comparison(tmp_path, fmu_dir):
    """The behaviour the bit-identity tests stand on: one sign changed in the C law (the
    synchronisation term of e_c, eq. 12) and the twin no longer equals the Python FMU."""
    from fmpy import simulate_fmu

    from rapm_cosim.build.native import build_native, native_source

    src = native_source("RafsmscControllerNative").read_text()
    line = "ecy = ey + m->R[1] * mem->integral_es[1];"
    assert src.count(line) == 1
    mutant = tmp_path / "rafsmsc_controller_native.c"
    mutant.write_text(src.replace(line, line.replace("ey + m->R", "ey - m->R")))
    fmu = build_native("RafsmscControllerNative", tmp_path / "out", source=mutant)
    py = simulate_fmu(str(fmu_dir / "RafsmscController.fmu"), stop_time=0.2, start_values=OFF_REFERENCE)
    nat = simulate_fmu(str(fmu), stop_time=0.2, start_values=OFF_REFERENCE)
    assert np.array_equal(py["tau_a1"][:2], nat["tau_a1"][:2])  # the integral is 0 at the first sample
    assert not np.array_equal(py["tau_a1"], nat["tau_a1"])


def test_a_stale_fuzzy_table_is_refused_by_the_build(tmp_path):
    from rapm_cosim.build.native import NativeBuildError, build_native
    from rapm_cosim.control.fuzzy.surface import shipped_surface_path

    with np.load(shipped_surface_path(), allow_pickle=False) as data:
        entries = {k: data[k] for k in data.files}
    entries["fingerprint"] = np.array("0" * 64)  # a table built for another fuzzy system
    stale = tmp_path / "stale.npz"
    np.savez_compressed(stale, **entries)
    with pytest.raises(NativeBuildError) as exc:
        build_native("RafsmscControllerNative", tmp_path / "out", fuzzy_table=stale)
    msg = str(exc.value)
    assert "cannot be compiled in" in msg and "fingerprint = '" + "0" * 64 + "' is invalid" in msg, msg
    assert "is stale: regenerate with rapm-cosim fuzzy-table --regenerate" in msg
    assert not (tmp_path / "out" / "RafsmscControllerNative.fmu").exists()


def test_a_stale_fuzzy_table_header_does_not_compile(tmp_path, c_compiler):
    """The C side of the check: the vars header expects the fingerprint of the current fuzzy
    system; a table header generated for another one stops the compiler (#error), so sources
    edited by hand or mixed from two builds cannot compile a stale table in."""
    from rapm_cosim.build.native import (
        FUZZY_HEADER,
        TWINS,
        NativeBuildError,
        compile_shared,
        fmi_headers,
        generate_fuzzy_header,
        generate_header,
        native_source,
    )
    from rapm_cosim.control.fuzzy.rules import surface_fingerprint

    twin = TWINS["RafsmscControllerNative"]
    table, fingerprint = generate_fuzzy_header()
    assert fingerprint == surface_fingerprint()
    sources = [native_source(twin.model_name).parent / name for name in twin.c_sources]
    (tmp_path / FUZZY_HEADER).write_text(table)
    for expected, compiles in ((fingerprint, True), ("f" * 64, False)):
        (tmp_path / twin.header).write_text(generate_header(twin.interface, "{G}", twin.model_name, twin.header,
                                                            fuzzy_fingerprint=expected))
        lib = tmp_path / f"lib{compiles}.so"
        if compiles:
            compile_shared(sources, lib, [tmp_path, fmi_headers()])
            assert lib.is_file()
        else:
            with pytest.raises(NativeBuildError, match="rafsmsc_fuzzy_surface.h is stale"):
                compile_shared(sources, lib, [tmp_path, fmi_headers()])


def test_the_native_rafsmsc_refuses_measurement_noise_naming_why(tmp_path, fmu_dir):
    from rapm_cosim.app.runs import run_system
    from rapm_cosim.common.errors import RapmError

    with pytest.raises(RapmError) as exc:
        run_system("rose-rafsmsc", tmp_path / "n", fmu_dir=fmu_dir, scenario="noise",
                   fmus={"controller": str(fmu_dir / "RafsmscControllerNative.fmu")})
    err = str(exc.value)
    assert "parameter noise_pos = 1e-05 is invalid: expected 0: RafsmscControllerNative has no measurement" in err
    assert "use RafsmscController.fmu for noisy measurements" in err and "(the run did not start)" in err


def test_rafsmsc_steps_of_n_sample_periods_run_n_samples_as_the_python_fmu(fmu_dir):
    from fmpy import simulate_fmu

    kw = {"output_interval": 4e-3, "stop_time": 0.2, "start_values": OFF_REFERENCE}
    py = simulate_fmu(str(fmu_dir / "RafsmscController.fmu"), **kw)
    nat = simulate_fmu(str(fmu_dir / "RafsmscControllerNative.fmu"), **kw)
    one = simulate_fmu(str(fmu_dir / "RafsmscControllerNative.fmu"), **{**kw, "output_interval": 1e-3})
    assert len(py) == len(nat) == 51
    for name in py.dtype.names:
        assert np.array_equal(py[name], nat[name]), name
    # alone, the inputs are the same at every sample: a step of 4 periods is 4 steps of one
    assert np.array_equal(nat["tau_a1"][1:], one["tau_a1"][4::4])
    assert not np.array_equal(nat["tau_a1"][1:], one["tau_a1"][1:51])  # (not one sample per step)


def test_the_rafsmsc_twins_fmu_state_restores_its_memory(fmu_dir):
    """fmi2GetFMUstate / serialize / deserialize / fmi2SetFMUstate in the middle of a run: the
    steps after the restored state repeat the first continuation, as in the Python FMU."""
    outs = ["tau_a1", "tau_a2", "tau_a3", "s_x", "sdot_x", "eps_term_y", "k_term_x", "tau_ey"]
    runs = {}
    for model in ("RafsmscController", "RafsmscControllerNative"):
        s = Slave(fmu_dir / f"{model}.fmu", "controller")
        try:
            s.set(OFF_REFERENCE)
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
            s.fmu.exitInitializationMode()
            for k in range(20):
                s.fmu.doStep(k * 1e-3, 1e-3)
            state = s.fmu.getFMUstate()
            blob = s.fmu.serializeFMUstate(state)
            s.fmu.freeFMUstate(state)

            def go(start):
                rows = []
                for k in range(start, start + 10):
                    s.fmu.doStep(k * 1e-3, 1e-3)
                    rows.append(s.fmu.getReal([s.vr[o] for o in outs]))
                return rows

            first = go(20)
            again = s.fmu.deSerializeFMUstate(blob)
            s.fmu.setFMUstate(again)
            s.fmu.freeFMUstate(again)
            assert go(20) == first, model
            runs[model] = first
        finally:
            s.close()
    assert runs["RafsmscController"] == runs["RafsmscControllerNative"]


@pytest.mark.parametrize("model", NATIVE)
def test_the_sources_compile_with_a_function_prefix_every_fmi_function_prefixed(fmu_dir, tmp_path, model,
                                                                                c_compiler, run_process):
    """FMI2_FUNCTION_PREFIX (with the standard fmi2Functions.h; fmpy's copy ignores it) renames
    every exported FMI function and every global name of the shared glue: the FMUs can be
    linked together into one program, or wrapped by another interface."""
    from rapm_cosim.build.native import compile_shared, fmi_headers

    headers = tmp_path / "fmi2"
    headers.mkdir()
    for h in fmi_headers().glob("fmi2*.h"):
        shutil.copy(h, headers / h.name)
    text = (headers / "fmi2Functions.h").read_text()
    assert text.count("#define fmi2FullName(name) name\n") == 1
    (headers / "fmi2Functions.h").write_text(text.replace(
        "#define fmi2FullName(name) name\n",
        "#ifdef FMI2_FUNCTION_PREFIX\n#define fmi2Paste(a, b) a ## b\n#define fmi2PasteB(a, b) fmi2Paste(a, b)\n"
        "#define fmi2FullName(name) fmi2PasteB(FMI2_FUNCTION_PREFIX, name)\n#else\n"
        "#define fmi2FullName(name) name\n#endif\n"))
    src = tmp_path / "src"
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as zf:
        for n in zf.namelist():
            if n.startswith("sources/"):
                zf.extract(n, src)
    lib = tmp_path / "prefixed.so"
    compile_shared(sorted((src / "sources").glob("*.c")), lib, [src / "sources", headers],
                   defines={"FMI2_FUNCTION_PREFIX": f"{model}_"})
    proc = run_process(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    names = [line.split()[-1] for line in proc.stdout.splitlines() if line.strip()]
    assert len([n for n in names if n.startswith(f"{model}_fmi2")]) == 34
    assert [n for n in names if not n.startswith(f"{model}_")] == []  # the glue's own names too


# ------------------------------------------------------------------ refusals, every twin

#: bad parameters of each twin's Python FMU, (name, value, the twin's words, what the Python FMU's
#: message holds); the twin is refused in the Python FMU's checks, both at initialisation
_CTC_BAD = [
    ("kp_x", -1.0, "parameter kp_x = -1 is invalid: expected 2 numbers > 0"),
    ("kd_y", math.nan, "parameter kd_y = nan is invalid: expected 2 finite numbers"),
    ("tau_max", 0.0, "parameter tau_max = 0 is invalid: expected a number > 0"),
    ("tau_max", -math.inf, "parameter tau_max = -inf is invalid: expected a finite number"),
    ("h", 0.0, "parameter h = 0 is invalid: expected a number > 0"),
    ("h", 1e-300, "parameter h = 1e-300 is invalid: expected a sample period >= MIN_SAMPLE_PERIOD = "
     "1e-06 s"),
    ("m_a1", 0.0, "parameter m_a1 = 0 is invalid: expected a finite number > 0"),
    ("mode_2", 0, "parameter mode_2 = 0 is invalid: expected +1 or -1"),
    ("noise_vel", -1.0, "parameter noise_vel = -1 is invalid: expected a number >= 0"),
    ("noise_seed", -1, "parameter noise_seed = -1 is invalid: expected an integer >= 0"),
]
#: the Python FMU says the value as Python's repr (0.0), the native one as %.17g (0)
_ROSE_BAD = [
    ("amplitude", 0.0, "parameter amplitude = 0 is invalid: expected a number > 0",
     "amplitude = 0.0 is invalid: expected a number > 0"),
    ("omega", -1.0, "parameter omega = -1 is invalid: expected a number > 0",
     "omega = -1.0 is invalid: expected a number > 0"),
    ("petal_factor", math.inf, "parameter petal_factor = inf is invalid: expected a finite real number",
     "petal_factor = inf is invalid: expected a finite real number"),
    ("center_x", math.nan, "parameter center_x = nan is invalid: expected a finite real number",
     "center_x = nan is invalid: expected a finite real number"),
]
_RAFSMSC_BAD = [
    ("R_x", -1.0, "parameter R_x = -1 is invalid: expected 2 numbers >= 0"),
    ("A_y", 0.0, "parameter A_y = 0 is invalid: expected 2 numbers > 0"),
    ("delta_x", math.nan, "parameter delta_x = nan is invalid: expected 2 finite numbers"),
    ("rho", -1.0, "parameter rho = -1 is invalid: expected a number >= 0"),
    ("delta_r", math.inf, "parameter delta_r = inf is invalid: expected a finite number"),
    ("gamma", math.nan, "parameter gamma = nan is invalid: expected a real number"),
    ("theta_lo", 1.5, "parameter theta_lo = 1.5 is invalid: expected (lo, hi) with 0 < lo <= 1 <= hi"),
    ("theta_hi", 0.5, "parameter theta_hi = 0.5 is invalid: expected (lo, hi) with 0 < lo <= 1 <= hi"),
    ("theta_lo", 0.0, "parameter theta_lo = 0 is invalid: expected 2 numbers > 0"),
    ("tau_max", 0.0, "parameter tau_max = 0 is invalid: expected a number > 0"),
    ("sdot_filter", -1e-3, "parameter sdot_filter = -0.001 is invalid: expected a number >= 0"),
    ("eps_y", -5.0, "parameter eps_y = -5 is invalid: expected 2 numbers >= 0"),
    ("k_x", math.inf, "parameter k_x = inf is invalid: expected 2 finite numbers"),
    ("s_scale", 0.0, "parameter s_scale = 0 is invalid: expected a finite number > 0"),
    ("k_scale", math.inf, "parameter k_scale = inf is invalid: expected a finite number > 0"),
    ("h", -1e-3, "parameter h = -0.001 is invalid: expected a number > 0"),
    ("h", 9e-7, "parameter h = 9e-07 is invalid: expected a sample period >= MIN_SAMPLE_PERIOD = "
     "1e-06 s"),
    ("lc_b2", 1.0, "parameter lc_b2 = 1 is invalid: expected a distance within the link, 0 <= lc <= l = 0.244"),
    ("noise_pos", -1.0, "parameter noise_pos = -1 is invalid: expected a number >= 0"),
]
#: (Python FMU, component, name, value, the twin's words, what the Python FMU's message holds)
BAD_PARAMETERS = (
    # the Python CTC names the parameter
    [pytest.param("CtcController", "controller", n, v, w, (n,), id=f"ctc-{n}={v}") for n, v, w in _CTC_BAD]
    + [pytest.param("RoseTrajectory", "trajectory", n, v, w, (pw,), id=f"rose-{n}={v}") for n, v, w, pw in _ROSE_BAD]
    # the Python RAFSMSC names it with the same allowed values
    + [pytest.param("RafsmscController", "controller", n, v, w, (f"{n} = ", w.split("expected ")[1]),
                    id=f"rafsmsc-{n}={v}") for n, v, w in _RAFSMSC_BAD])


@pytest.mark.parametrize("python,component,name,value,words,python_words", BAD_PARAMETERS)
def test_bad_parameters_are_refused_by_the_twin_as_by_its_python_fmu(fmu_dir, python, component, name, value, words,
                                                                     python_words):
    from fmpy.fmi1 import FMICallException

    for model in (python, f"{python}Native"):
        s = Slave(fmu_dir / f"{model}.fmu", component)
        try:
            s.set({name: value})
            s.fmu.setupExperiment(startTime=0.0)
            with pytest.raises(FMICallException):
                s.fmu.enterInitializationMode()
                s.fmu.exitInitializationMode()
            expected = (words,) if model.endswith("Native") else python_words
            assert all(w in s.errors() for w in expected), (model, s.errors())
        finally:
            s.close()


_CTC_OUTS = ("tau_a1", "tau_a2", "tau_a3", "e_norm")
_ROSE_OUTS = ("x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d")
_RAFSMSC_OUTS = ("tau_a1", "tau_a2", "tau_a3", "e_norm", "s_x", "sdot_y", "tau_ex")


def _step_refusal(python, outs, inputs, h, words, *, t=None, start=None, warmup=1, after=1, id):
    """A refused step: after ``warmup`` steps of 1 ms (``start`` set before initialisation),
    ``inputs`` set and a step from ``t`` (default: the FMU's time) of ``h``, refused with
    ``words`` (one or a tuple of fragments); then the inputs restored and ``after`` steps of 1 ms
    whose ``outs`` are compared."""
    return pytest.param(python, outs, inputs, h, (words,) if isinstance(words, str) else words, t, start or {},
                        warmup, after, id=id)


REFUSED_STEPS = [
    _step_refusal("CtcController", _CTC_OUTS, {"x": math.nan}, 1e-3, "measurement x = nan is not finite",
                  id="ctc-x-nan"),
    _step_refusal("CtcController", _CTC_OUTS, {"ay_d": math.inf}, 1e-3, "reference ay_d = inf is not finite",
                  id="ctc-ay_d-inf"),
    _step_refusal("CtcController", _CTC_OUTS, {"x": 5.0}, 1e-3, "chain 1 cannot reach P = (5, ", id="ctc-unreachable"),
    _step_refusal("CtcController", _CTC_OUTS, {"vx_d": 0.0, "vy_d": 0.0}, 1e-3,
                  "reference speed = 0.0 is invalid: expected a non-zero speed", id="ctc-speed-0"),
    _step_refusal("CtcController", _CTC_OUTS, {}, 1.5e-3, "communication step = 0.0015 is invalid: expected an "
                  "integer multiple of the controller's sample period h = 0.001 s", id="ctc-step-1.5h"),
    # MAX_SAMPLES_PER_STEP: 10001 samples are refused before one of them runs
    _step_refusal("CtcController", _CTC_OUTS, {}, 10.001, "communication step = 10.001 is invalid: "
                  "expected at most MAX_SAMPLES_PER_STEP = 10000 sample periods of the controller's h = 0.001 s",
                  id="ctc-step-10001h"),
    _step_refusal("RoseTrajectory", _ROSE_OUTS, {}, 0.0, ("the communication step size 0 s must be finite and > 0", "; refused"),
                  t=0.0, id="rose-h-0"),
    _step_refusal("RoseTrajectory", _ROSE_OUTS, {}, math.nan,
                  ("the communication step size nan s must be finite and > 0", "; refused"), t=0.0, id="rose-h-nan"),
    _step_refusal("RoseTrajectory", _ROSE_OUTS, {}, 1e-3,
                  ("the communication point t = 0.5 s is not the FMU's time 0.001 s", "; refused"), t=0.5,
                  id="rose-t-off"),
    # the RAFSMSC's memory (integral, Theta_hat, s, sdot) is unchanged: the next 3 steps equal the Python FMU's
    _step_refusal("RafsmscController", _RAFSMSC_OUTS, {"y": math.nan}, 1e-3, "measurement y = nan is not finite",
                  start=OFF_REFERENCE, warmup=5, after=3, id="rafsmsc-y-nan"),
    _step_refusal("RafsmscController", _RAFSMSC_OUTS, {"vx_d": -math.inf}, 1e-3,
                  "reference vx_d = -inf is not finite", start=OFF_REFERENCE, warmup=5, after=3,
                  id="rafsmsc-vx_d-inf"),
    _step_refusal("RafsmscController", _RAFSMSC_OUTS, {"x": 5.0}, 1e-3, "chain 1 cannot reach P = (5, ",
                  start=OFF_REFERENCE, warmup=5, after=3, id="rafsmsc-unreachable"),
    _step_refusal("RafsmscController", _RAFSMSC_OUTS, {"vx_d": 0.0, "vy_d": 0.0}, 1e-3,
                  "reference speed = 0.0 is invalid: expected a non-zero speed", start=OFF_REFERENCE, warmup=5,
                  after=3, id="rafsmsc-speed-0"),
    _step_refusal("RafsmscController", _RAFSMSC_OUTS, {}, 2.5e-3, "communication step = 0.0025 is invalid: "
                  "expected an integer multiple of the controller's sample period h = 0.001 s", start=OFF_REFERENCE,
                  warmup=5, after=3, id="rafsmsc-step-2.5h"),
    _step_refusal("RafsmscController", _RAFSMSC_OUTS, {}, 1e300, "communication step = 1e+300 is "
                  "invalid: expected at most MAX_SAMPLES_PER_STEP = 10000 sample periods of the controller's h = "
                  "0.001 s", start=OFF_REFERENCE, warmup=5, after=3, id="rafsmsc-step-1e300"),
]


def _plain(text: str) -> str:
    """``text`` with whole numbers as %.17g writes them (``0.0`` -> ``0``, ``5.0`` -> ``5``): the
    Python FMUs say a float as its repr, the native twins as %.17g."""
    return re.sub(r"(?<![\d.])(\d+)\.0(?![\d])", r"\1", text)


@pytest.mark.parametrize("python,outs,inputs,h,words,t,start,warmup,after", REFUSED_STEPS)
def test_refused_steps_are_discarded_by_the_twin_as_by_its_python_fmu(fmu_dir, python, outs, inputs, h, words, t,
                                                                      start, warmup, after):
    """Refused with fmi2Discard and the Python FMU's words; the outputs and the memory are
    unchanged, the instance goes on: the next steps equal the Python FMU's."""
    from fmpy.fmi1 import FMICallException

    component = "trajectory" if python == "RoseTrajectory" else "controller"
    got = {}
    for model in (python, f"{python}Native"):
        s = Slave(fmu_dir / f"{model}.fmu", component)
        try:
            s.set(start)
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
            s.fmu.exitInitializationMode()
            for k in range(warmup):
                s.fmu.doStep(k * 1e-3, 1e-3)
            before = s.fmu.getReal([s.vr[o] for o in outs])
            saved = {n: s.fmu.getReal([s.vr[n]])[0] for n in inputs}
            s.set(inputs)
            with pytest.raises(FMICallException) as exc:
                s.fmu.doStep(warmup * 1e-3 if t is None else t, h)
            assert exc.value.status == 2, model  # fmi2Discard: nothing changed
            msg = s.errors()
            assert all(_plain(w) in _plain(msg) for w in words), (model, msg)
            assert s.fmu.getReal([s.vr[o] for o in outs]) == before
            s.set(saved)
            rows = []
            for k in range(warmup, warmup + after):
                s.fmu.doStep(k * 1e-3, 1e-3)  # the instance goes on
                rows.append(s.fmu.getReal([s.vr[o] for o in outs]))
            got[model] = rows
        finally:
            s.close()
    assert got[python] == got[f"{python}Native"]
