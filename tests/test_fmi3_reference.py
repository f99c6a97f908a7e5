"""Third-party FMI 3.0 FMUs through the master against ``fmpy.simulate_fmu``: the Modelica
Reference FMUs built for FMI 3.0 co-simulation (their own CMake build, ``-DFMI_VERSION=3``).

Their source is not part of this project and not fetched by the tests: set
``RAPM_REFERENCE_FMUS3`` to a folder holding the built ``BouncingBall.fmu``, ``Dahlquist.fmu``,
``Stair.fmu``, ``VanDerPol.fmu`` and ``Feedthrough.fmu`` to run these tests (they are skipped
otherwise). Each FMU runs alone over its DefaultExperiment; every output the master records is
compared with fmpy's result at the same communication points. Feedthrough, whose inputs and
outputs include Float32, 8- to 64-bit integers, String, Binary and an Enumeration, passes every
value set on its inputs to its outputs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.master import Component, RunOptions, SystemDescription, run

pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")
RUNS = ("BouncingBall", "Dahlquist", "Stair", "VanDerPol")


@pytest.fixture(scope="module")
def reference_fmus3() -> Path:
    folder = os.environ.get("RAPM_REFERENCE_FMUS3")
    if not folder:
        pytest.skip("RAPM_REFERENCE_FMUS3 is not set (a folder of Reference FMUs built for FMI 3.0)")
    path = Path(folder)
    missing = [n for n in (*RUNS, "Feedthrough") if not (path / f"{n}.fmu").is_file()]
    if missing:
        pytest.fail(f"RAPM_REFERENCE_FMUS3={folder}: no {', '.join(m + '.fmu' for m in missing)}")
    return path


@pytest.mark.parametrize("name", RUNS)
def test_a_reference_fmu_through_the_master_agrees_with_fmpy(reference_fmus3: Path, name: str) -> None:
    import fmpy

    fmu = reference_fmus3 / f"{name}.fmu"
    md = fmpy.read_model_description(str(fmu))
    assert md.fmiVersion == "3.0"
    de = md.defaultExperiment
    step = float(de.stepSize) if de is not None and de.stepSize else 0.01
    stop = float(de.stopTime) if de is not None and de.stopTime else 1.0
    ours = run(SystemDescription(name, (Component("m", str(fmu)),)), RunOptions(step_size=step, stop_time=stop))
    assert ours.status in ("completed", "terminated")  # Stair asks to end the run
    outputs = [c.split(".", 1)[1] for c in ours.columns]
    assert outputs
    theirs = fmpy.simulate_fmu(str(fmu), step_size=step, output_interval=step, stop_time=stop, output=outputs)
    assert len(theirs) == len(ours.time)
    assert ours.time == pytest.approx(theirs["time"], rel=1e-12, abs=1e-12)
    for out in outputs:
        a, b = np.asarray(ours[f"m.{out}"], dtype=float), np.asarray(theirs[out], dtype=float)
        known = ~np.isnan(a)  # a discrete feedthrough output has no value at t_N (Gauss-Seidel)
        assert known.sum() >= len(a) - 1
        assert a[known] == pytest.approx(b[known], rel=1e-9, abs=1e-12), out


#: values for the Reference Feedthrough's inputs (its outputs are its inputs)
FEEDTHROUGH = {"Float32_continuous_input": 0.25, "Float32_discrete_input": -1.5, "Float64_continuous_input": 3.5,
               "Int8_input": -128, "UInt8_input": 255, "Int16_input": -32768, "UInt16_input": 65535,
               "Int32_input": -(2**31), "UInt32_input": 2**32 - 1, "Int64_input": -(2**63) + 1,
               "UInt64_input": 2**64 - 1, "Boolean_input": True, "String_input": "a,b", "Binary_input": "00ff10",
               "Enumeration_input": 2}


def test_the_reference_feedthrough_runs_with_every_fmi3_type(reference_fmus3: Path) -> None:
    """Its inputs of every FMI 3.0 type, set by bindings, come back unchanged as its outputs."""
    r = run(SystemDescription("f", (Component("f", str(reference_fmus3 / "Feedthrough.fmu")),)),
            RunOptions(step_size=0.1, stop_time=1.0, parameters={f"f.{k}": v for k, v in FEEDTHROUGH.items()}))
    assert r.status == "completed"
    for name, value in FEEDTHROUGH.items():
        out = r[f"f.{name.replace('_input', '_output')}"]
        known = [v for v in out if v is not None and not (isinstance(v, float) and np.isnan(v))]
        assert len(known) >= len(out) - 1
        assert known == [float(value) if isinstance(value, bool) else value] * len(known), name


def test_one_float64_connection_between_two_feedthroughs_runs(reference_fmus3: Path) -> None:
    """Their other ports, of every FMI 3.0 type, are unconnected: nothing to refuse."""
    from rapm_cosim.master import Connection

    fmu = str(reference_fmus3 / "Feedthrough.fmu")
    system = SystemDescription("ff", (Component("a", fmu), Component("b", fmu)),
                               (Connection("a", "Float64_continuous_output", "b", "Float64_continuous_input"),))
    r = run(system, RunOptions(step_size=0.1, stop_time=1.0, parameters={"a.Float64_continuous_input": 2.5}))
    assert r.status == "completed"
    assert list(r["b.Float64_continuous_output"]) == [2.5] * 11
