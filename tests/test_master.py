"""The FMU build helpers and the co-simulation master, on trivial pythonfmu slaves.

Fixture slaves (tests/fixtures/, one unique module name each):

* ``FxSource``: no inputs; ``y = offset + slope * t`` (updated to the end of each step),
  Integer ``count`` of steps; outputs depend on no input.
* ``FxGain``: sampled feedthrough ``y = k1 * u1 + k2 * u2`` computed in ``do_step(t, h)``
  from the inputs valued at t; fails from ``fail_at`` on (``fail_mode`` 1: raise -> fatal,
  2: return False -> discard).
* ``FxIntegrator``: state ``x_{k+1} = x_k + h u_k`` (``x0`` initial), via the bundled
  package ``fx_helpers``; x depends on no input.
* ``FxRamp``: ``y = t`` with no parameters (a stand-in for FMU swaps).

The loop "trajectory -> controller <- plant, controller -> plant" mirrors the shipped
systems: with k1 = 1, k2 = -1 the controller outputs ``u = r - x``.
"""

from __future__ import annotations

import math
import shutil
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.common.results import Results
from rapm_cosim.master import (
    Component,
    Connection,
    Connector,
    CosimError,
    CosimWarning,
    DefaultExperiment,
    LinearTransformation,
    Parameter,
    ParameterBinding,
    RunOptions,
    SspError,
    SystemDescription,
    SystemValidationError,
    Unit,
    check_system,
    gauss_seidel_order,
    read_ssd,
    read_ssp,
    read_system,
    run,
    write_ssd,
    write_ssp,
)

FIXTURES = Path(__file__).parent / "fixtures"


# ------------------------------------------------------------------------------------
# fixtures
# ------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The four fixture FMUs, built once (about 25 ms each)."""
    from rapm_cosim.build.pythonfmu_build import Experiment, build_fmu

    out = tmp_path_factory.mktemp("fmus")
    return {
        "source": build_fmu(
            FIXTURES / "fx_source.py",
            out,
            dependencies={"y": [], "count": []},
            default_experiment=Experiment(start_time=0.0, stop_time=1.0, step_size=0.1),
        ),
        "gain": build_fmu(
            FIXTURES / "fx_gain.py", out, dependencies={"y": ["u1", "u2"]}, units={"y": "m/s"}
        ),
        "integrator": build_fmu(
            FIXTURES / "fx_integrator.py",
            out,
            [FIXTURES / "fx_helpers"],
            dependencies={"x": []},
            units={"x": "m", "u": "m/s"},
        ),
        "ramp": build_fmu(FIXTURES / "fx_ramp.py", out, dependencies={"y": []}),
    }


def loop_system(
    fmus: dict[str, Path], *, bindings: tuple[ParameterBinding, ...] = (), **kw: object
) -> SystemDescription:
    """trajectory (FxSource) -> controller (FxGain) <- plant (FxIntegrator)."""
    return SystemDescription(
        name="loop",
        components=(
            Component("trajectory", str(fmus["source"])),
            Component("controller", str(fmus["gain"])),
            Component("plant", str(fmus["integrator"])),
        ),
        connections=(
            Connection("trajectory", "y", "controller", "u1"),
            Connection("plant", "x", "controller", "u2"),
            Connection("controller", "y", "plant", "u"),
        ),
        parameter_bindings=bindings,
        **kw,  # type: ignore[arg-type]
    )


def expected_loop(
    t0: float, h: float, n: int, *, offset: float, slope: float, k1: float, k2: float,
    x0: float, jacobi: bool,
) -> dict[str, list[float]]:
    """The loop's rows by hand, with the fixtures' own float operations.

    r_0 = offset + slope t0, r_{k+1} = offset + slope (t_k + h); u_k = k1 r_k + k2 x_k.
    Gauss-Seidel: x_{k+1} = x_k + h u_k; the controller's row k holds u_k (after its step),
    the final row none. Jacobi: the plant sees the controller's output before the step,
    x_{k+1} = x_k + h u_{k-1} with u_{-1} = k1 r_0 + k2 x_0 (initialization); the
    controller's row k holds u_{k-1}.
    """
    t = [t0 + k * h for k in range(n + 1)]
    r = [offset + slope * t0]
    x = [x0]
    u_prev = k1 * r[0] + k2 * x0
    ctrl = []
    for k in range(n):
        u = k1 * r[k] + k2 * x[k]
        if jacobi:
            ctrl.append(u_prev)
            x.append(x[k] + h * u_prev)
        else:
            ctrl.append(u)
            x.append(x[k] + h * u)
        u_prev = u
        r.append(offset + slope * (t[k] + h))
    ctrl.append(u_prev if jacobi else math.nan)
    return {"time": t, "trajectory.y": r, "controller.y": ctrl, "plant.x": x,
            "trajectory.count": list(range(n + 1))}


def assert_same(actual: np.ndarray, expected: list[float]) -> None:
    """Bitwise equality, NaN equal to NaN."""
    np.testing.assert_array_equal(actual, np.array(expected, dtype=float), strict=True)


# ------------------------------------------------------------------------------------
# the package root stays light
# ------------------------------------------------------------------------------------


def test_importing_the_package_does_not_import_fmpy(run_process) -> None:
    code = (
        "import sys, rapm_cosim, rapm_cosim.master, rapm_cosim.build.pythonfmu_build; "
        "bad = [m for m in ('fmpy', 'pythonfmu', 'libcosimpy') if m in sys.modules]; "
        "print(', '.join(bad)); sys.exit(1 if bad else 0)"
    )
    proc = run_process([sys.executable, "-c", code], capture_output=True, text=True,
                       check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


# ------------------------------------------------------------------------------------
# build helpers
# ------------------------------------------------------------------------------------


def test_built_fmus_pass_fmpy_validation_and_declare_dependencies(fmus: dict[str, Path]) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for path in fmus.values():
        assert validate_fmu(str(path)) == [], path.name
    md = read_model_description(str(fmus["gain"]))
    (y,) = md.outputs
    assert [d.name for d in y.dependencies] == ["u1", "u2"]
    assert md.coSimulation.needsExecutionTool is False
    assert md.coSimulation.canGetAndSetFMUstate is True
    assert {v.name: v.unit for v in md.modelVariables}["y"] == "m/s"
    md = read_model_description(str(fmus["source"]))
    assert [u.dependencies for u in md.outputs] == [[], []]
    assert {u.variable.name for u in md.initialUnknowns} == {"y", "count"}
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 1.0, 0.1)


def test_build_bundles_a_package_without_caches_and_undoes_its_imports(
    fmus: dict[str, Path],
) -> None:
    names = zipfile.ZipFile(fmus["integrator"]).namelist()
    assert "resources/fx_helpers/__init__.py" in names
    assert "resources/fx_integrator.py" in names
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
    # the builder imported the script and its helper package: build_fmu undid that
    assert "fx_integrator" not in sys.modules
    assert "fx_helpers" not in sys.modules
    assert str(FIXTURES) not in sys.path


def test_the_slave_imports_the_bundled_package(fmus: dict[str, Path]) -> None:
    seen: list[str] = []

    def progress(t: float, stop: float) -> None:
        seen.append(sys.modules["fx_helpers"].__file__)

    run(loop_system(fmus), RunOptions(step_size=0.5, stop_time=1.0, report_every=1),
        progress=progress)
    assert seen
    assert all(Path(f).parent.parent.name == "resources" for f in seen)
    assert "fx_helpers" not in sys.modules  # the master forgets the FMUs' modules afterwards


def test_build_rejects_unknown_dependency_names(tmp_path: Path, build_fmu) -> None:
    from rapm_cosim.build.pythonfmu_build import FmuBuildError

    with pytest.raises(FmuBuildError, match=r"FxGain\.fmu: 3 problem\(s\):\n  - dependencies: no output 'z'") as info:
        build_fmu(FIXTURES / "fx_gain.py", tmp_path, dependencies={"z": [], "y": ["u3", "k1"]})
    text = str(info.value)
    assert "no output 'z'" in text
    assert "'u3' is not an input" in text
    assert "'k1' is not an input" in text
    assert len(info.value.problems) == 3
    assert not list(tmp_path.glob("*.fmu"))  # no half-finished FMU left


# ------------------------------------------------------------------------------------
# Gauss-Seidel order (pure)
# ------------------------------------------------------------------------------------


def test_order_controller_before_plant_and_trajectory() -> None:
    # ssd order T, C, P; C.tau feeds through -> C before P; P.x, T.ref state -> C before both
    order, note = gauss_seidel_order(
        ["trajectory", "controller", "plant"],
        {("controller", "plant"), ("controller", "trajectory")},
    )
    assert order == ["controller", "trajectory", "plant"]
    assert note is None


def test_order_breaks_cycles_by_description_order_and_names_them() -> None:
    order, note = gauss_seidel_order(["a", "b", "c", "d"], {("b", "c"), ("c", "b"), ("d", "a")})
    assert order == ["d", "a", "b", "c"]
    assert note is not None
    assert "b <-> c" in note


# ------------------------------------------------------------------------------------
# SSP reading and writing (pure)
# ------------------------------------------------------------------------------------


def _full_system() -> SystemDescription:
    return SystemDescription(
        name="sys",
        components=(
            Component(
                "a",
                "resources/A.fmu",
                connectors=(Connector("y", "output", "Real", "m"), Connector("n", "output",
                                                                             "Integer")),
                parameter_bindings=(
                    ParameterBinding(
                        (Parameter("k", "Real", 0.1), Parameter("on", "Boolean", True),
                         Parameter("mode", "Integer", -1), Parameter("label", "String", "x<y")),
                        prefix="p.",
                        name="set1",
                    ),
                ),
            ),
            Component("b", "B.fmu", connectors=(Connector("u", "input", "Real"),)),
        ),
        connections=(
            Connection("a", "y", "b", "u", LinearTransformation(factor=2.5, offset=-1.0 / 3.0)),
        ),
        parameter_bindings=(ParameterBinding((Parameter("b.g", "Real", 1e-17),)),),
        default_experiment=DefaultExperiment(0.5, 2.0, 1e-3),
        description_name="described",
        units=(Unit("m", (0, 1, 0, 0, 0, 0, 0, 0)),),  # what the writer defines for "m"
    )


def test_ssd_round_trip(tmp_path: Path) -> None:
    system = _full_system()
    path = write_ssd(system, tmp_path / "s.ssd", flatten_parameters=False)
    back = read_ssd(path)
    assert back == system
    assert back.origin == path.resolve()


def test_flattened_ssd_puts_every_binding_on_its_component(tmp_path: Path) -> None:
    back = read_ssd(write_ssd(_full_system(), tmp_path / "s.ssd"))
    assert back.parameter_bindings == ()
    (b_binding,) = back.component("b").parameter_bindings
    assert b_binding.parameters == (Parameter("g", "Real", 1e-17),)
    (a_binding,) = back.component("a").parameter_bindings
    assert a_binding.names() == ("p.k", "p.on", "p.mode", "p.label")
    def values(system: SystemDescription) -> dict[tuple[str, str], object]:
        return {k: p.value for k, p in system.parameter_values().items()}

    assert values(back) == values(_full_system())


def test_ssv_source_and_prefix(tmp_path: Path) -> None:
    (tmp_path / "values.ssv").write_text(
        '<?xml version="1.0"?>\n'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' version="1.0" name="nominal"><ssv:Parameters>'
        '<ssv:Parameter name="gain"><ssv:Real value="3.5"/></ssv:Parameter>'
        '<ssv:Parameter name="x0"><ssv:Real value="-2"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet>"
    )
    (tmp_path / "s.ssd").write_text(
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
        'SystemStructureDescription" name="n" version="1.0"><ssd:System name="s">'
        '<ssd:Elements><ssd:Component name="controller" source="c.fmu"/>'
        '<ssd:Component name="plant" source="p.fmu"/></ssd:Elements>'
        '<ssd:ParameterBindings><ssd:ParameterBinding source="values.ssv" prefix="controller."/>'
        "</ssd:ParameterBindings></ssd:System></ssd:SystemStructureDescription>"
    )
    system = read_ssd(tmp_path / "s.ssd")
    values = system.parameter_values()
    assert values[("controller", "gain")].value == 3.5
    assert values[("controller", "x0")].value == -2.0
    (binding,) = system.parameter_bindings
    assert (binding.source, binding.name) == ("values.ssv", "nominal")


@pytest.mark.parametrize(
    ("text", "element", "reason"),
    [
        ("<ssd:System", "XML", "not well-formed"),
        ('<ssd:SystemStructureDescription xmlns:ssd="urn:other" name="n" version="1.0"/>',
         "ssd:SystemStructureDescription", "root element"),
        ("<S><ssd:System name='s'><ssd:Elements><ssd:Component name='a'/></ssd:Elements>"
         "</ssd:System></S>", '<ssd:Component name="a">', "'source' is missing"),
        ("<S><ssd:System name='s'><ssd:Elements><ssd:System name='inner'/></ssd:Elements>"
         "</ssd:System></S>", '<ssd:System name="s">', "has no ssd:Component"),
        ("<S><ssd:System name='s'><ssd:Elements><ssd:Component name='a' source='a.fmu'/>"
         "</ssd:Elements><ssd:Connections><ssd:Connection startConnector='y' endElement='a' "
         "endConnector='u'/></ssd:Connections></ssd:System></S>",
         "<ssd:Connection", "the system has no connector 'y'"),
        ("<S><ssd:System name='s'><ssd:Elements><ssd:Component name='a' source='a.fmu'>"
         "<ssd:ParameterBindings><ssd:ParameterBinding source='missing.ssv'/>"
         "</ssd:ParameterBindings></ssd:Component></ssd:Elements></ssd:System></S>",
         "file", "cannot be read"),
        ("<S><ssd:System name='s'><ssd:Elements><ssd:Component name='a' source='a.fmu'>"
         "<ssd:Connectors><ssd:Connector name='c' kind='sideways'/></ssd:Connectors>"
         "</ssd:Component></ssd:Elements></ssd:System></S>",
         '<ssd:Connector name="c">', "kind 'sideways'"),
    ],
)
def test_bad_ssd_errors_name_file_element_and_reason(
    tmp_path: Path, text: str, element: str, reason: str
) -> None:
    ns = 'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
    text = text.replace("<S>", f'<ssd:SystemStructureDescription {ns} name="n" version="1.0">')
    text = text.replace("</S>", "</ssd:SystemStructureDescription>")
    path = tmp_path / "bad.ssd"
    path.write_text(text)
    with pytest.raises(SspError, match=r"/(bad\.ssd|missing\.ssv): ") as info:
        read_ssd(path)
    message = str(info.value)
    assert "bad.ssd" in message or "missing.ssv" in message
    assert element in message
    assert reason in message


# ------------------------------------------------------------------------------------
# running: algorithms, parameters, CSV
# ------------------------------------------------------------------------------------


def test_gauss_seidel_gives_the_hand_computed_sequence(
    fmus: dict[str, Path], tmp_path: Path
) -> None:
    system = loop_system(
        fmus,
        bindings=(ParameterBinding((Parameter("controller.k2", "Real", -1.0),
                                    Parameter("trajectory.slope", "Real", 0.5))),),
    )
    t0, h, n = 0.2, 0.1, 30
    csv = tmp_path / "gs.csv"
    result = run(
        system,
        RunOptions(step_size=h, start_time=t0, stop_time=t0 + n * h,
                   parameters={"plant.x0": 0.3, "trajectory.offset": 0.7, "controller.k1": 2.0}),
        csv_path=csv,
    )
    assert result.step_order == ("controller", "trajectory", "plant")
    exp = expected_loop(t0, h, n, offset=0.7, slope=0.5, k1=2.0, k2=-1.0, x0=0.3, jacobi=False)
    for name, values in exp.items():
        assert_same(result[name], values)
    assert math.isnan(result["controller.y"][-1])
    assert result.csv_path == csv


def test_jacobi_gives_the_one_step_delayed_sequence(fmus: dict[str, Path]) -> None:
    system = loop_system(fmus, bindings=(ParameterBinding((Parameter("k2", "Real", -1.0),),
                                                          prefix="controller."),))
    h, n = 0.125, 16
    result = run(system, RunOptions(step_size=h, stop_time=n * h, algorithm="jacobi",
                                    parameters={"plant.x0": 1.0}))
    exp = expected_loop(0.0, h, n, offset=0.0, slope=1.0, k1=1.0, k2=-1.0, x0=1.0, jacobi=True)
    for name, values in exp.items():
        assert_same(result[name], values)
    gs = expected_loop(0.0, h, n, offset=0.0, slope=1.0, k1=1.0, k2=-1.0, x0=1.0, jacobi=False)
    assert result["plant.x"][3] != gs["plant.x"][3]  # the delay matters


def test_csv_round_trips_to_full_precision_with_the_documented_layout(
    fmus: dict[str, Path], tmp_path: Path
) -> None:
    csv = tmp_path / "out" / "results.csv"
    h, n = 0.1, 7
    result = run(loop_system(fmus), RunOptions(step_size=h, stop_time=n * h,
                                               parameters={"controller.k2": -1 / 3}),
                 csv_path=csv)
    lines = csv.read_text().splitlines()
    assert lines[0] == "time,trajectory.y,trajectory.count,controller.y,plant.x"
    assert len(lines) == n + 2
    rows = [line.split(",") for line in lines[1:]]
    assert [float(r[0]) for r in rows] == [k * h for k in range(n + 1)]  # t_k = t0 + k h
    assert [r[2] for r in rows] == [str(k) for k in range(n + 1)]  # Integer count, as an integer
    assert rows[-1][3] == ""  # no feedthrough value at the stop time (Gauss-Seidel)
    assert all(r[3] for r in rows[:-1])
    back = Results.read(csv)
    time, columns = back.time, back.columns
    assert_same(time, list(result.time))
    for name in result.columns:
        assert_same(columns[name], list(result[name]))
    # every value is written as repr(float): parsing gives back the very same double
    columns_but_last = [result[c][:-1] for c in result.columns]
    for r, values in zip(rows[:-1], zip(*columns_but_last, strict=True), strict=True):
        assert [float(x) for x in r[1:]] == [float(v) for v in values]


def test_linear_transformation_parameter_connection_extras_and_progress(
    fmus: dict[str, Path],
) -> None:
    base = loop_system(fmus)
    system = SystemDescription(
        name="loop2",
        components=base.components,
        connections=(
            Connection("trajectory", "y", "controller", "u1", LinearTransformation(2.0, 1.0)),
            Connection("plant", "x", "controller", "u2"),
            Connection("controller", "y", "plant", "u"),
            Connection("trajectory", "y", "plant", "x0"),  # a parameter connection
        ),
    )
    calls: list[tuple[float, float]] = []
    result = run(
        system,
        RunOptions(step_size=0.25, stop_time=2.0, report_every=3, record=("controller.k1",),
                   parameters={"trajectory.offset": 0.5, "controller.k1": 0.5}),
        progress=lambda t, stop: calls.append((t, stop)),
    )
    assert result["plant.x"][0] == 0.5  # x0 = trajectory's initial y, set in initialization
    r = result["trajectory.y"]
    x = result["plant.x"]
    u = result["controller.y"]
    np.testing.assert_array_equal(u[:-1], 0.5 * (2.0 * r[:-1] + 1.0))  # k2 = 0
    np.testing.assert_array_equal(x[1:], x[:-1] + 0.25 * u[:-1])
    assert (result["controller.k1"][:-1] == 0.5).all()
    assert calls == [(0.75, 2.0), (1.5, 2.0), (2.0, 2.0)]


# ------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------


def test_validation_reports_every_problem_at_once(fmus: dict[str, Path]) -> None:
    base = loop_system(fmus)
    system = SystemDescription(
        name="broken",
        components=base.components,
        connections=(
            Connection("trajectory", "y", "controller", "u1"),
            Connection("trajectory", "y", "ghost", "u"),  # unknown component
            Connection("trajectory", "why", "controller", "u2"),  # unknown variable
            Connection("controller", "u1", "plant", "u"),  # start is an input
            Connection("trajectory", "y", "plant", "x"),  # end is an output
            Connection("trajectory", "count", "plant", "u"),  # Integer -> Real
            Connection("plant", "x", "controller", "u1"),  # second source of controller.u1
        ),
        parameter_bindings=(
            ParameterBinding((Parameter("controller.kk", "Real", 1.0),  # unknown
                              Parameter("plant.x", "Real", 1.0))),  # an output
        ),
    )
    with pytest.raises(SystemValidationError, match=r"^system 'broken' has 11 problem\(s\):\n  1\. connection trajectory\.y -> ghost\.u: no component 'ghost'") as info:
        check_system(system, RunOptions(step_size=0.1, stop_time=1.0,
                                        parameters={"plant.nope": 1.0,
                                                    "controller.fail_mode": 1.5}))
    problems = info.value.problems
    text = "\n".join(problems)
    assert "no component 'ghost'" in text and "components: trajectory, controller, plant" in text
    assert "trajectory has no variable 'why'" in text and "has outputs: y, count" in text
    assert "the start controller.u1 has causality 'input'" in text
    assert "the end plant.x has causality 'output'" in text
    assert "type mismatch, trajectory.count is Integer but plant.u is Real" in text
    assert "input controller.u1 has 2 sources (trajectory.y, plant.x)" in text
    assert "input plant.u has 2 sources (controller.u1, trajectory.count)" in text
    assert "has no variable 'kk' (did you mean k1, k2?)" in text
    assert "plant.x has causality 'output'" in text and "only parameters and inputs" in text
    assert "parameter override plant.nope" in text
    assert "1.5 is not a valid Integer value" in text
    assert len(problems) == 11, text


def test_unconnected_input_warns_and_keeps_its_start_value(fmus: dict[str, Path]) -> None:
    system = SystemDescription(
        name="open",
        components=(Component("controller", str(fmus["gain"])),),
    )
    with pytest.warns(CosimWarning, match=r"unconnected inputs of 'controller'.*u1, u2"):
        result = run(system, RunOptions(step_size=0.5, stop_time=1.0))
    assert_same(result["controller.y"], [0.0, 0.0, math.nan])


def test_algebraic_loop_warns_naming_the_components(fmus: dict[str, Path]) -> None:
    system = SystemDescription(
        name="ring",
        components=(Component("g1", str(fmus["gain"])), Component("g2", str(fmus["gain"]))),
        connections=(Connection("g1", "y", "g2", "u1"), Connection("g2", "y", "g1", "u1")),
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plan = check_system(system, RunOptions(step_size=0.5, stop_time=1.0))
    messages = [str(w.message) for w in caught if issubclass(w.category, CosimWarning)]
    assert any("algebraic loop between components g1 <-> g2" in m for m in messages)
    assert plan.order == ["g1", "g2"]


def test_swapped_fmu_unknown_bindings_error_or_skip_with_warning(
    fmus: dict[str, Path],
) -> None:
    system = loop_system(
        fmus,
        bindings=(ParameterBinding((Parameter("trajectory.offset", "Real", 1.0),
                                    Parameter("trajectory.slope", "Real", 2.0),
                                    Parameter("controller.k2", "Real", -1.0))),),
    )
    options = RunOptions(step_size=0.25, stop_time=1.0, fmus={"trajectory": fmus["ramp"]})
    with pytest.raises(SystemValidationError, match=r"^system 'loop' has 2 problem\(s\):\n  1\. parameter binding trajectory\.offset") as info:
        check_system(system, options)
    assert len(info.value.problems) == 2
    assert "FxRamp.fmu of 'trajectory' has no variable 'offset'" in info.value.problems[0]
    skip = RunOptions(step_size=0.25, stop_time=1.0, fmus={"trajectory": fmus["ramp"]},
                      skip_unknown_parameters=True)
    with pytest.warns(CosimWarning, match=r"FxRamp.fmu of 'trajectory' does not have: "
                                          r"offset, slope"):
        result = run(system, skip)
    assert_same(result["trajectory.y"], [0.0, 0.25, 0.5, 0.75, 1.0])
    assert "trajectory.count" not in result.columns
    # connections must still resolve: a swapped-in FMU without the port is a problem
    with pytest.raises(SystemValidationError, match=r"plant has no variable 'x'.*has outputs: y"):
        check_system(system, RunOptions(step_size=0.25, stop_time=1.0,
                                        fmus={"plant": fmus["ramp"]},
                                        skip_unknown_parameters=True))


def test_fmu_override_by_path(fmus: dict[str, Path], tmp_path: Path) -> None:
    copy = tmp_path / "OtherGain.fmu"
    shutil.copy(fmus["gain"], copy)
    plan = check_system(loop_system(fmus), RunOptions(step_size=0.5, stop_time=1.0,
                                                      fmus={"controller": copy}))
    assert plan.components[1].fmu == copy
    with pytest.raises(SystemValidationError, match="no such component"):
        check_system(loop_system(fmus), RunOptions(step_size=0.5, stop_time=1.0,
                                                   fmus={"ctrl": copy}))


# ------------------------------------------------------------------------------------
# failures
# ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("mode", "status", "message"),
    [(1, "fatal", "RuntimeError('FxGain deliberate failure at t=0.75')"),
     (2, "discard", "FxGain refuses to step at t=0.75")],
)
def test_failure_mid_run_names_component_time_and_message(
    fmus: dict[str, Path], tmp_path: Path, mode: int, status: str, message: str
) -> None:
    csv = tmp_path / "fail.csv"
    system = loop_system(fmus)
    opts = RunOptions(step_size=0.25, stop_time=2.0, report_every=2,
                      parameters={"controller.fail_at": 0.75, "controller.fail_mode": mode,
                                  "controller.k2": -1.0})
    with pytest.raises(CosimError, match=r"^component 'controller' failed at t = 0\.75 s: fmi2DoStep returned (discard|fatal)") as info:
        run(system, opts, csv_path=csv)
    err = info.value
    assert (err.component, err.time, err.function, err.status) == (
        "controller", 0.75, "fmi2DoStep", status)
    assert message in err.message
    assert "'controller'" in str(err) and "0.75" in str(err)
    assert err.phase == "step" and err.result.status == "failed"
    # the CSV keeps every row before the failing step (t = 0, 0.25, 0.5) and is closed
    back = Results.read(csv)
    time, columns = back.time, back.columns
    assert_same(time, [0.0, 0.25, 0.5])
    exp = expected_loop(0.0, 0.25, 2, offset=0.0, slope=1.0, k1=1.0, k2=-1.0, x0=0.0,
                        jacobi=False)
    assert_same(columns["plant.x"], exp["plant.x"])
    assert_same(columns["controller.y"], exp["controller.y"][:2] + [0.4375])
    assert_same(err.result["plant.x"], exp["plant.x"])  # type: ignore[index]
    # the process is fine: the same system runs again
    result = run(system, RunOptions(step_size=0.25, stop_time=0.5))
    assert len(result.time) == 3


# ------------------------------------------------------------------------------------
# .ssp archives, libcosim
# ------------------------------------------------------------------------------------


def _ssp_system() -> SystemDescription:
    return SystemDescription(
        name="loop",
        components=(
            Component("trajectory", "FxSource.fmu"),
            Component("controller", "FxGain.fmu"),
            Component("plant", "FxIntegrator.fmu",
                      parameter_bindings=(ParameterBinding((Parameter("x0", "Real", 1.0),)),)),
        ),
        connections=(
            Connection("trajectory", "y", "controller", "u1"),
            Connection("plant", "x", "controller", "u2"),
            Connection("controller", "y", "plant", "u"),
        ),
        parameter_bindings=(ParameterBinding((Parameter("controller.k2", "Real", -1.0),
                                              Parameter("trajectory.slope", "Real", 2.0))),),
        default_experiment=DefaultExperiment(0.0, 1.0, 0.125),
    )


@pytest.fixture(scope="session")
def ssp_file(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ssp") / "loop.ssp"
    return write_ssp(_ssp_system(), {"trajectory": fmus["source"], "controller": fmus["gain"],
                                     "plant": fmus["integrator"]}, path)


def test_written_ssp_holds_the_fmus_and_declared_connectors(ssp_file: Path) -> None:
    names = zipfile.ZipFile(ssp_file).namelist()
    assert names[0] == "SystemStructure.ssd"
    assert {"resources/FxSource.fmu", "resources/FxGain.fmu",
            "resources/FxIntegrator.fmu"} <= set(names)
    system = read_ssp(ssp_file)
    assert system.component("plant").source == "resources/FxIntegrator.fmu"
    assert system.component("controller").connector("u2") == Connector("u2", "input", "Real")
    assert system.default_experiment == DefaultExperiment(0.0, 1.0, 0.125)
    assert system.parameter_values()[("controller", "k2")].value == -1.0


def test_written_ssp_runs_in_our_master(ssp_file: Path) -> None:
    result = run(ssp_file, RunOptions())  # step and stop from the .ssp
    exp = expected_loop(0.0, 0.125, 8, offset=0.0, slope=2.0, k1=1.0, k2=-1.0, x0=1.0,
                        jacobi=False)
    for name, values in exp.items():
        assert_same(result[name], values)
    same = run(read_system(ssp_file), RunOptions())
    assert_same(same["plant.x"], list(result["plant.x"]))


def test_written_ssp_runs_in_libcosim_like_our_jacobi(ssp_file: Path) -> None:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp_file))  # step from the OSP annotation
    observer = CosimObserver.create_time_series()
    assert execution.add_observer(observer)
    plant = execution.slave_index_from_instance_name("plant")
    controller = execution.slave_index_from_instance_name("controller")
    refs = {(v.name.decode(), i): v.reference
            for i in (plant, controller) for v in execution.slave_variables(i)}
    assert observer.start_time_series(plant, refs[("x", plant)], CosimVariableType.REAL)
    assert observer.start_time_series(controller, refs[("y", controller)],
                                      CosimVariableType.REAL)
    assert execution.simulate_until(int(1e9))
    times, _, x = observer.time_series_real_samples(plant, refs[("x", plant)], 0, 20)
    _, _, y = observer.time_series_real_samples(controller, refs[("y", controller)], 0, 20)
    del execution
    ours = run(ssp_file, RunOptions(algorithm="jacobi"))
    n = len(times)
    assert n >= 8
    assert [t / 1e9 for t in times] == list(ours.time[:n])
    assert_same(np.array(x), list(ours["plant.x"][:n]))
    assert_same(np.array(y), list(ours["controller.y"][:n]))


def test_written_ssd_with_relative_sources_runs(fmus: dict[str, Path]) -> None:
    system = SystemDescription(
        name="loop",
        components=(Component("trajectory", fmus["source"].name),
                    Component("controller", fmus["gain"].name),
                    Component("plant", fmus["integrator"].name)),
        connections=loop_system(fmus).connections,
        default_experiment=DefaultExperiment(0.0, 1.0, 0.25),
    )
    ssd = write_ssd(system, fmus["source"].parent / "loop.ssd")  # next to the FMUs
    result = run(ssd, RunOptions(parameters={"controller.k2": -1.0}))
    exp = expected_loop(0.0, 0.25, 4, offset=0.0, slope=1.0, k1=1.0, k2=-1.0, x0=0.0,
                        jacobi=False)
    assert_same(result["plant.x"], exp["plant.x"])


def test_archive_errors_name_the_archive(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("Other.ssd", "<x/>")
    with pytest.raises(SspError, match=r"bad.ssp: SystemStructure.ssd: not in the archive "
                                       r"\(.ssd files: Other.ssd\)"):
        read_ssp(bad)
    not_zip = tmp_path / "plain.ssp"
    not_zip.write_text("hello")
    with pytest.raises(SspError, match="plain.ssp: archive: is not a readable zip file"):
        read_system(not_zip)


def test_missing_fmus_are_reported_with_the_other_problems(tmp_path: Path) -> None:
    system = SystemDescription(
        name="ghosts",
        components=(Component("a", "nowhere/A.fmu"), Component("b", "B.fmu")),
        connections=(Connection("a", "y", "c", "u"),),
    )
    ssd = write_ssd(system, tmp_path / "ghosts.ssd")
    with pytest.raises(SystemValidationError, match=r"^system 'ghosts' has 3 problem\(s\):\n  1\. .*nowhere/A\.fmu does not exist") as info:
        check_system(ssd, RunOptions(step_size=0.1, stop_time=0.35))
    text = "\n".join(info.value.problems)
    assert "A.fmu does not exist" in text and "B.fmu does not exist" in text
    assert "no component 'c'" in text
    # a stop time off the step grid is not a problem (the run ends at the last point before it)
    assert "whole number of steps" not in text
    assert len(info.value.problems) == 3


def test_pythonfmu_default_state_holds_the_registered_variables(fmus: dict[str, Path]) -> None:
    """What --handle-state gives: get/set FMU state of the registered variables."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmus["source"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fmus["source"]))
    try:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for k in range(3):
            slave.doStep(k * 0.5, 0.5)
        state = slave.getFMUstate()
        assert bytes(slave.serializeFMUstate(state)) == (
            b'{"offset": 0.0, "slope": 1.0, "y": 1.5, "count": 3}')
        for k in range(3, 5):
            slave.doStep(k * 0.5, 0.5)
        slave.setFMUstate(state)
        assert (slave.getReal([vr["y"]]), slave.getInteger([vr["count"]])) == ([1.5], [3])
        slave.freeFMUstate(state)
        slave.terminate()
        slave.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
        sys.modules.pop("fx_source", None)
        sys.path[:] = [p for p in sys.path if not p.startswith(str(unzip))]
