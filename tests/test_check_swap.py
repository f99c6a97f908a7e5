"""``rapm-cosim check-swap``: interface comparison of two FMUs, the rename and unit
heuristics, the written SSP mapping, and the CLI exit codes.

Variant FMUs are copies of the built ones with a rewritten modelDescription.xml. Renaming a
variable there changes only the name the master uses (the value references, hence what the
binary does, are unchanged), so a renamed copy still runs; a unit changed in the XML does not
change what the binary computes, so unit conversions are checked on the report and the
master's plan, and only the rename-only copy is run.
"""

from __future__ import annotations

import math
import re
import shutil
import warnings
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from md_fmus import write_md_fmu

from rapm_cosim.app.check_swap import SwapArgumentError, check_swap, parse_renames, write_mapping
from rapm_cosim.app.cli import main
from rapm_cosim.master.units import parse_unit, unit_transformation

# --------------------------------------------------------------------------------------
# units and names (no build)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("source,target,factor", [
    ("m", "mm", 1000.0), ("mm", "m", 0.001), ("N.m", "N.mm", 1000.0), ("N.mm", "N.m", 0.001),
    ("m/s", "mm/s", 1000.0), ("m/s2", "mm/s2", 1000.0), ("rad", "deg", 180 / math.pi),
    ("deg", "rad", math.pi / 180), ("kg.m2", "kg.mm2", 1e6), ("km", "mm", 1e6), ("N", "kN", 0.001),
    ("N.m.s/rad", "N.mm.s/rad", 1000.0), ("1/s", "1/ms", 0.001), ("s", "ms", 1000.0),
    ("rad/s", "rpm", 60 / (2 * math.pi)),
])
def test_units_convert_linearly(source, target, factor):
    check = unit_transformation(source, target)
    assert check.status == "linear"
    assert check.transformation.factor == pytest.approx(factor, rel=1e-15)
    assert check.transformation.offset == 0.0


def test_unit_factors_are_clean_decimals_and_offsets_work():
    assert unit_transformation("m", "mm").transformation.factor == 1000.0  # not 1000.0000000000001
    assert unit_transformation("km", "mm").transformation.factor == 1e6
    degc = unit_transformation("degC", "K").transformation
    assert (degc.factor, degc.offset) == (1.0, 273.15)
    assert unit_transformation("K", "degC").transformation.offset == -273.15


@pytest.mark.parametrize("source,target,status", [
    ("m", "m", "same"), ("m", None, "unspecified"), (None, "N.m", "unspecified"), ("N.m", "J", "equivalent"),
    ("m", "kg", "incompatible"), ("N.m", "N", "incompatible"), ("rad/s", "Hz", "incompatible"),
    ("rad", "m", "incompatible"), ("m", "furlong", "unknown"), ("m/s/s", "m/s2", "unknown"),
])
def test_unit_checks(source, target, status):
    assert unit_transformation(source, target).status == status


def test_parse_unit_uses_the_fmus_base_units_first():
    assert parse_unit("mm") == (0.001, 0.0, (0, 1, 0, 0, 0, 0, 0, 0))
    defs = {"mm": (0.5, 0.0, (0, 1, 0, 0, 0, 0, 0, 0))}  # whatever the FMU declares wins
    assert parse_unit("mm", defs)[0] == 0.5
    assert parse_unit("bogus") is None


def test_ports_pair_by_names_equal_after_normalising_case_separators_and_a_unit_suffix(tmp_path):
    a = write_md_fmu(tmp_path / "RapmPlant.fmu", "RapmPlant")
    b = write_md_fmu(tmp_path / "B.fmu", "RapmPlant", edit={
        "vx": {"name": "V_X"}, "vy": {"name": "VY", "unit": None},  # case and separators; no unit
        "x": {"name": "x_mm", "unit": "mm"}, "tau_a1": {"name": "Tau_A1"},  # a trailing _<its own unit>
        "y": {"name": "ymm", "unit": "mm"},  # a unit without a separator is part of the name
    })
    report = check_swap(a, b)
    renamed = {n: m.b_port for n, m in report.mapping.items() if m.b_port != n}
    assert renamed == {"vx": "V_X", "vy": "VY", "x": "x_mm", "tau_a1": "Tau_A1"}
    assert {report.mapping[n].reason for n in renamed} == {"names equal after normalising case, separators and a unit suffix"}
    assert report.mapping["x"].transformation is not None and report.mapping["x"].transformation.factor == 0.001  # B's mm to the m the controller reads
    assert "y" not in report.mapping
    assert any(d.kind == "missing-port" and d.port == "y" and d.blocking for d in report.differences)


def test_parse_renames():
    assert parse_renames(["x=X", " vx = v_x "]) == {"x": "X", "vx": "v_x"}
    for bad in (["x"], ["=X"], ["x="], ["x=a", "x=b"]):
        with pytest.raises(SwapArgumentError, match=r"^--rename '[^']*': (expected A_PORT=B_PORT|'x' is renamed twice)$"):
            parse_renames(bad)


# --------------------------------------------------------------------------------------
# variant FMUs
# --------------------------------------------------------------------------------------


def variant(src: Path, dst: Path, *edits) -> Path:
    """A copy of ``src`` with its modelDescription.xml passed through ``edits``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                for edit in edits:
                    edit(root)
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            zout.writestr(item, data)
    return dst


def _var(root, name):
    for sv in root.iter("ScalarVariable"):
        if sv.get("name") == name:
            return sv
    raise KeyError(name)


def _index(root, name) -> int:
    return [sv.get("name") for sv in root.iter("ScalarVariable")].index(name) + 1


def rename(old, new):
    return lambda root: _var(root, old).set("name", new)


def unit(name, value):
    def edit(root):
        _var(root, name)[0].set("unit", value)
        defs = root.find("UnitDefinitions")
        if value not in {u.get("name") for u in defs}:
            ET.SubElement(defs, "Unit", name=value)
    return edit


def drop(name):
    """Remove a variable and renumber the ModelStructure indices."""
    def edit(root):
        gone = _index(root, name)
        mv = root.find("ModelVariables")
        mv.remove(_var(root, name))

        def renum(i: int) -> int:
            return i - 1 if i > gone else i

        for section in root.find("ModelStructure"):
            for u in list(section):
                i = int(u.get("index"))
                if i == gone:
                    section.remove(u)
                    continue
                u.set("index", str(renum(i)))
                deps = u.get("dependencies")
                if deps:
                    u.set("dependencies", " ".join(str(renum(int(d))) for d in deps.split() if int(d) != gone))
    return edit


def input_to_parameter(name):
    def edit(root):
        sv = _var(root, name)
        sv.set("causality", "parameter")
        sv.set("variability", "tunable")
    return edit


def add_dependency(output, on_input):
    def edit(root):
        i, j = str(_index(root, output)), str(_index(root, on_input))
        for u in root.find("ModelStructure").find("Outputs"):
            if u.get("index") == i:
                u.set("dependencies", " ".join(filter(None, [u.get("dependencies"), j])))
    return edit


def no_feedthrough(root):
    for u in root.find("ModelStructure").find("Outputs"):
        u.set("dependencies", "")


def model_exchange_only(root):
    cs = root.find("CoSimulation")
    ident = cs.get("modelIdentifier")
    pos = list(root).index(cs)
    root.remove(cs)
    root.insert(pos, ET.Element("ModelExchange", modelIdentifier=ident))


def model_name(name):
    return lambda root: root.set("modelName", name)


# --------------------------------------------------------------------------------------
# with built FMUs
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plant(fmu_dir):
    return fmu_dir / "RapmPlant.fmu"


@pytest.fixture(scope="module")
def variants(fmu_dir, plant, tmp_path_factory):
    d = tmp_path_factory.mktemp("variants")
    ctrl = fmu_dir / "CtcController.fmu"
    return {
        # rename only: runs like the original; x0 is bound by the scenarios
        "renamed": variant(plant, d / "Renamed.fmu", rename("x", "X"), rename("vx", "v_x"),
                           rename("tau_a1", "Tau_A_1"), rename("x0", "X_0")),
        # renamed and in millimetres (XML only: for the report, not for running)
        "mm": variant(plant, d / "Mm.fmu", rename("x", "x_mm"), unit("x_mm", "mm"), unit("vx", "mm/s"),
                      rename("tau_a1", "Tau_A1"), unit("Tau_A1", "N.mm"), unit("x0", "mm")),
        "similar": variant(plant, d / "Similar.fmu", rename("tau_a1", "tau_1")),
        "no_tau": variant(plant, d / "NoTau.fmu", drop("tau_a1")),
        "no_payload": variant(plant, d / "NoPayload.fmu", drop("m_payload"), drop("q_b3")),
        "causality": variant(plant, d / "Causality.fmu", input_to_parameter("tau_a2")),
        "kg": variant(plant, d / "Kg.fmu", unit("y", "kg")),
        "loop": variant(plant, d / "Loop.fmu", add_dependency("x", "tau_a1")),
        "no_loop": variant(plant, d / "NoLoop.fmu", add_dependency("q_a1", "f_ext_x")),
        "me": variant(plant, d / "ModelExchange.fmu", model_exchange_only),
        "anonymous": variant(plant, d / "Anonymous.fmu", model_name("TheirPlant")),
        "ctrl_nofeed": variant(ctrl, d / "CtrlNoFeedthrough.fmu", no_feedthrough),
    }


def _kinds(report, severity=None):
    return {(d.kind, d.port) for d in report.differences if severity is None or d.severity == severity}


def _quiet_run(system, **kw):
    from rapm_cosim.master import CosimWarning, RunOptions, run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CosimWarning)
        return run(system, RunOptions(**kw))


def test_an_fmu_can_replace_itself(plant, fmu_dir, capsys):
    report = check_swap(plant, plant)
    assert report.ok and report.differences == []
    assert report.component == "plant" and report.systems == ("rose-ctc", "rose-rafsmsc")
    assert set(report.connected) == {"x", "y", "vx", "vy", "tau_a1", "tau_a2", "tau_a3"}
    assert all(not m.renamed and m.transformation is None for m in report.mapping.values())
    for name in ("CtcController", "RafsmscController", "RoseTrajectory"):
        fmu = fmu_dir / f"{name}.fmu"
        assert check_swap(fmu, fmu).differences == [], name
    assert main(["check-swap", str(plant), str(plant)]) == 0
    assert "no differences" in capsys.readouterr().out


def test_renamed_ports_in_millimetres_get_a_mapping_with_unit_factors(plant, variants):
    report = check_swap(plant, variants["mm"])
    assert report.ok, report.format()
    m = report.mapping
    # an output: the value flows from B's connector (mm) to the controller's (m)
    assert (m["x"].b_port, m["x"].transformation.factor) == ("x_mm", 0.001)
    assert m["vx"].b_port == "vx" and m["vx"].transformation.factor == 0.001
    # an input: the value flows from the controller's connector (N.m) to B's (N.mm)
    assert (m["tau_a1"].b_port, m["tau_a1"].transformation.factor) == ("Tau_A1", 1000.0)
    # a bound parameter: the scenario's value in m is converted to B's mm
    assert m["x0"].transformation.factor == 1000.0
    assert m["y"].transformation is None and not m["y"].renamed
    assert {("renamed-port", "x"), ("renamed-port", "tau_a1"), ("unit", "x"), ("unit", "vx"),
            ("unit", "tau_a1")} <= _kinds(report, "note")
    text = report.format()
    assert "plant.x -> plant.x_mm (output, factor 0.001 (mm -> m)" in text
    assert "plant.tau_a1 -> plant.Tau_A1 (input, factor 1000.0 (N.m -> N.mm)" in text


def test_written_mapping_carries_the_transformations_to_the_master(plant, variants, fmu_dir, tmp_path):
    from rapm_cosim.master import check_system
    from rapm_cosim.master.ssp import read_ssd

    report = check_swap(plant, variants["mm"])
    path = write_mapping(report, tmp_path / "sub" / "mm.ssd", system="rose-rafsmsc", fmu_dir=fmu_dir)
    system = read_ssd(path)
    conns = {str(c): c.transformation for c in system.connections}
    assert conns["plant.x_mm -> controller.x"].factor == 0.001
    assert conns["plant.vx -> controller.vx"].factor == 0.001
    assert conns["controller.tau_a1 -> plant.Tau_A1"].factor == 1000.0
    assert conns["plant.y -> controller.y"] is None
    # the factor does the unit conversion: SSP tools must not convert mm -> m again
    suppressed = {str(c): c.suppress_unit_conversion for c in system.connections}
    assert suppressed["plant.x_mm -> controller.x"] and suppressed["controller.tau_a1 -> plant.Tau_A1"]
    assert not suppressed["plant.y -> controller.y"]
    values = {(c, v): p.value for (c, v), p in system.parameter_values().items()}
    from rapm_cosim.app.systems import scenario_parameters

    assert values[("plant", "x0")] == pytest.approx(1000.0 * scenario_parameters("nominal")["plant.x0"], rel=1e-15)
    with warnings.catch_warnings():
        from rapm_cosim.master import CosimWarning

        warnings.simplefilter("ignore", CosimWarning)
        plan = check_system(path)
    links = {}
    for comp in plan.components:
        vrs = {v.valueReference: v.name for v in comp.model_description.modelVariables}
        for ln in comp.inputs:
            links[(comp.name, vrs[ln.value_reference])] = ln.factor
    assert links[("controller", "x")] == 0.001 and links[("plant", "Tau_A1")] == 1000.0
    assert links[("controller", "y")] == 1.0


@pytest.mark.parametrize("system", ["rose-ctc", "rose-rafsmsc"])
def test_written_mapping_of_a_renamed_plant_runs_like_the_original(plant, variants, fmu_dir, tmp_path, system):
    from rapm_cosim.app.systems import named_system

    out = tmp_path / "swap.ssd"
    assert main(["check-swap", str(plant), str(variants["renamed"]), "--write-mapping", str(out),
                 "--system", system, "--scenario", "offset", "--fmu-dir", str(fmu_dir)]) == 0
    text = out.read_text()
    assert 'startConnector="X"' in text and 'endConnector="Tau_A_1"' in text and 'name="X_0"' in text
    # the FMUs are elsewhere: linked beside the .ssd, which names only files inside its folder
    sources = re.findall(r'<ssd:Component name="\w+" source="([^"]+)"', text)
    assert sorted(sources) == sorted(f"swap_fmus/{n}" for n in (
        variants["renamed"].name, "RoseTrajectory.fmu", "CtcController.fmu" if system == "rose-ctc"
        else "RafsmscController.fmu")), sources
    assert all((tmp_path / s).is_file() and not (tmp_path / s).is_symlink() for s in sources)
    swapped = _quiet_run(out)
    original = _quiet_run(named_system(system, fmu_dir, "offset"))
    assert len(swapped.time) == len(original.time) == 6284
    for a_col, b_col in (("plant.x", "plant.X"), ("plant.y", "plant.y"), ("plant.vx", "plant.v_x")):
        assert np.max(np.abs(swapped.columns[b_col] - original.columns[a_col])) <= 1e-9, b_col
    # the offset scenario's start (x0, bound under B's name X_0) was applied
    from rapm_cosim.app.systems import scenario_parameters

    x0 = scenario_parameters("offset")["plant.x0"]
    assert x0 != scenario_parameters("nominal")["plant.x0"]
    assert swapped.columns["plant.X"][0] == original.columns["plant.x"][0] == x0


def test_a_written_ssp_mapping_runs_like_the_ssd(plant, variants, fmu_dir, tmp_path, capsys):
    args = ["check-swap", str(plant), str(variants["renamed"]), "--scenario", "offset", "--fmu-dir", str(fmu_dir)]
    assert main([*args, "--write-mapping", str(tmp_path / "a" / "swap.ssd")]) == 0
    assert "FMUs from outside its folder linked into" in capsys.readouterr().out
    assert main([*args, "--write-mapping", str(tmp_path / "b" / "swap.ssp")]) == 0
    assert "linked" not in capsys.readouterr().out
    assert not (tmp_path / "b" / "swap_fmus").exists()  # the archive holds them
    ssd, ssp = _quiet_run(tmp_path / "a" / "swap.ssd", stop_time=0.05), _quiet_run(tmp_path / "b" / "swap.ssp",
                                                                                  stop_time=0.05)
    assert ssd.rows == ssp.rows == 51
    for col in ssd.columns:
        assert np.array_equal(ssd.columns[col], ssp.columns[col], equal_nan=True), col


def test_missing_connected_port_blocks_and_is_named(plant, variants, capsys, tmp_path):
    report = check_swap(plant, variants["no_tau"])
    assert not report.ok
    assert [(d.kind, d.port) for d in report.blocking] == [("missing-port", "tau_a1")]
    out = tmp_path / "x.ssd"
    assert main(["check-swap", str(plant), str(variants["no_tau"]), "--write-mapping", str(out)]) == 1
    captured = capsys.readouterr()
    assert "blocking: [missing-port] input 'tau_a1' (connected <- controller.tau_a1)" in captured.out
    assert "not written" in captured.err and not out.exists()


def test_a_similar_name_is_suggested_but_needs_confirming(plant, variants):
    report = check_swap(plant, variants["similar"])
    assert [(d.kind, d.port) for d in report.blocking] == [("missing-port", "tau_a1")]
    assert "--rename tau_a1=tau_1" in report.blocking[0].message
    confirmed = check_swap(plant, variants["similar"], renames={"tau_a1": "tau_1"})
    assert confirmed.ok and confirmed.mapping["tau_a1"].b_port == "tau_1"
    assert confirmed.mapping["tau_a1"].reason == "renamed by the user"


def test_missing_bound_parameter_is_a_warning_and_left_out_of_the_mapping(plant, variants, fmu_dir, tmp_path):
    from rapm_cosim.master import check_system

    report = check_swap(plant, variants["no_payload"])
    assert report.ok
    assert ("missing-parameter", "m_payload") in _kinds(report, "warning")
    assert ("missing-port", "q_b3") in _kinds(report, "note")  # unconnected output
    from rapm_cosim.master.ssp import read_ssd

    system = read_ssd(write_mapping(report, tmp_path / "p.ssd", fmu_dir=fmu_dir))
    assert system.component("plant").connector("m_payload") is None
    bound = system.parameter_values()
    assert ("plant", "m_payload") not in bound and ("plant", "m_a1") in bound
    path = system.origin
    with warnings.catch_warnings():
        from rapm_cosim.master import CosimWarning

        warnings.simplefilter("ignore", CosimWarning)
        check_system(path)  # validates: no binding B does not have


def test_causality_type_and_unit_mismatches_block(plant, variants):
    report = check_swap(plant, variants["causality"])
    assert [(d.kind, d.port, d.a, d.b) for d in report.blocking] == [("causality", "tau_a2", "input", "parameter")]
    report = check_swap(plant, variants["kg"])
    assert [(d.kind, d.port) for d in report.blocking] == [("unit", "y")]
    assert "other dimensions" in report.blocking[0].message


def test_a_new_dependency_blocks_only_when_it_closes_an_algebraic_loop(plant, variants, fmu_dir):
    report = check_swap(plant, variants["loop"])
    [d] = report.blocking
    assert (d.kind, d.port) == ("dependency", "x")
    assert "algebraic loop" in d.message and "controller.tau_a1 -> plant.tau_a1 -> plant.x" in d.message
    ok = check_swap(plant, variants["no_loop"])
    assert ok.ok and ("dependency", "q_a1") in _kinds(ok, "note")
    # a controller that declares no feedthrough: fewer dependencies, another Gauss-Seidel order
    ctrl = check_swap(fmu_dir / "CtcController.fmu", variants["ctrl_nofeed"])
    assert ctrl.ok and ctrl.systems == ("rose-ctc",)
    assert ("dependency", "tau_a1") in _kinds(ctrl, "note") and ("step-order", None) in _kinds(ctrl, "note")


def test_model_exchange_only_fmu_is_refused(plant, variants, capsys):
    report = check_swap(plant, variants["me"])
    assert ("co-simulation", None) in _kinds(report, "blocking")
    assert main(["check-swap", str(plant), str(variants["me"])]) == 1
    assert "no co-simulation interface" in capsys.readouterr().out


def test_component_found_by_ports_or_given(plant, variants, fmu_dir):
    anon = variants["anonymous"]
    assert check_swap(anon, anon).component == "plant"  # no shipped model name: by its ports
    report = check_swap(anon, plant)  # B's model name
    assert report.component == "plant" and ("model-name", None) in _kinds(report, "note")
    ctrl = check_swap(fmu_dir / "RafsmscController.fmu", fmu_dir / "RafsmscController.fmu", component="controller")
    assert ctrl.systems == ("rose-rafsmsc",)
    wrong = check_swap(plant, plant, component="trajectory")
    assert {d.port for d in wrong.blocking} == {"x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d"}


def test_cli_exit_codes(plant, variants, fmu_dir, tmp_path, capsys):
    assert main(["check-swap", str(plant), str(variants["renamed"])]) == 0
    assert "plant.x -> plant.X" in capsys.readouterr().out
    assert main(["check-swap", str(plant), str(variants["causality"])]) == 1
    capsys.readouterr()
    missing = tmp_path / "missing.fmu"
    assert main(["check-swap", str(plant), str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    assert main(["check-swap", str(junk), str(plant)]) == 2
    assert f"{junk}: cannot read" in capsys.readouterr().err
    assert main(["check-swap", str(plant), str(plant), "--rename", "x"]) == 2
    assert main(["check-swap", str(plant), str(plant), "--rename", "nope=x"]) == 2
    assert "A (" in capsys.readouterr().err
    assert main(["check-swap", str(plant), str(variants["renamed"]), "--rename", "x=nope"]) == 2
    # a plant is in no system as the trajectory's replacement... but the system name must fit
    ctc = fmu_dir / "CtcController.fmu"
    assert main(["check-swap", str(ctc), str(ctc), "--write-mapping", str(tmp_path / "c.ssd"),
                 "--system", "rose-rafsmsc"]) == 2
    assert "rose-ctc" in capsys.readouterr().err
    unknown = shutil.copy(fmu_dir / "RoseTrajectory.fmu", tmp_path / "Rt.fmu")
    other = variant(Path(unknown), tmp_path / "Odd.fmu", model_name("Odd"), rename("x_d", "p"), rename("y_d", "q"))
    assert main(["check-swap", str(other), str(other)]) == 2
    assert "--component" in capsys.readouterr().err
    # argparse's refusal is an exit code of main() too (no SystemExit out of main)
    assert main(["check-swap", str(plant), str(plant), "--component", "robot"]) == 2
