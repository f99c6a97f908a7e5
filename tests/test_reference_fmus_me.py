"""The Modelica Reference FMUs' model-exchange builds integrated by the master, against their
co-simulation builds and ``fmpy.simulate_fmu``, for FMI 1.0, 2.0 and 3.0.

Their source is not part of this project and not fetched by the tests: set
``RAPM_REFERENCE_FMUS`` to a folder holding the builds as ``1.0/me/*.fmu``, ``1.0/cs/*.fmu``,
``2.0/*.fmu`` and ``3.0/*.fmu`` (the 2.0 and 3.0 ones have both interfaces; FMI 1.0's are two
builds, v0.0.39 being the last release with FMI 1.0) to run these tests; they are skipped
otherwise. The stated tolerances:

* the co-simulation builds integrate with forward Euler at their ``FIXED_SOLVER_STEP``; the
  master's Euler at the same step (``solver="euler"``, ``solver_step``) gives the same numbers
  within 1e-10 (the events at the same steps: the same floating-point operations but for the
  order of a few additions);
* with CVode (relative tolerance 1e-8) the master agrees with fmpy's CVode integration of the
  same FMU within 1e-5 absolute (both locate the state events; the integrators' steps differ).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rapm_cosim.master import Component, RunOptions, SystemDescription, run

pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")
#: model -> (communication step, stop time, the co-simulation build's FIXED_SOLVER_STEP)
MODELS = {"BouncingBall": (0.01, 3.0, 1e-3), "Dahlquist": (0.1, 10.0, 0.1), "VanDerPol": (0.01, 20.0, 1e-2),
          "Stair": (0.2, 10.0, 0.2)}
VERSIONS = ("1.0", "2.0", "3.0")


@pytest.fixture(scope="module")
def reference_fmus() -> Path:
    folder = os.environ.get("RAPM_REFERENCE_FMUS")
    if not folder:
        pytest.skip("RAPM_REFERENCE_FMUS is not set (a folder of Reference FMUs: 1.0/me, 1.0/cs, 2.0, 3.0)")
    path = Path(folder)
    missing = [str(f) for v in VERSIONS for n in MODELS for f in _builds(path, v, n) if not f.is_file()]
    if missing:
        pytest.fail(f"RAPM_REFERENCE_FMUS={folder}: no {', '.join(missing)}")
    return path


def _builds(folder: Path, version: str, name: str) -> tuple[Path, Path]:
    """(model-exchange build, co-simulation build)."""
    if version == "1.0":
        return folder / "1.0" / "me" / f"{name}.fmu", folder / "1.0" / "cs" / f"{name}.fmu"
    return folder / version / f"{name}.fmu", folder / version / f"{name}.fmu"


def _run(fmu: Path, implementation: str, h: float, stop: float, **options: object):
    return run(SystemDescription("ref", (Component("m", str(fmu), implementation=implementation),)),
               RunOptions(step_size=h, stop_time=stop, **options))  # type: ignore[arg-type]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", list(MODELS))
def test_model_exchange_with_euler_equals_the_co_simulation_build(reference_fmus: Path, version: str,
                                                                   name: str) -> None:
    me, cs = _builds(reference_fmus, version, name)
    h, stop, fixed = MODELS[name]
    ours = _run(me, "ModelExchange", h, stop, solver="euler", solver_step=fixed)
    theirs = _run(cs, "CoSimulation", h, stop)
    if name == "Stair":  # it asks to end the run at 9 s, in an event iteration (model exchange)
        assert (ours.status, ours.end_time) == ("terminated", 9.0)
        assert "returned terminateSimulation = true" in str(ours.reason)
    n = min(len(ours.time), len(theirs.time))  # FMI 1.0 co-simulation has no terminate request (Stair)
    assert n >= 0.9 * round(stop / h)
    assert list(ours.columns) == list(theirs.columns) and ours.columns
    for col in ours.columns:
        a, b = np.asarray(ours[col], dtype=float)[:n], np.asarray(theirs[col], dtype=float)[:n]
        known = ~np.isnan(a) & ~np.isnan(b)
        assert known.sum() >= n - 1
        assert a[known] == pytest.approx(b[known], rel=0, abs=1e-10), col


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", ["BouncingBall", "Dahlquist", "VanDerPol"])
def test_model_exchange_with_cvode_agrees_with_fmpy(reference_fmus: Path, version: str, name: str) -> None:
    import fmpy

    me, _ = _builds(reference_fmus, version, name)
    h, stop, _ = MODELS[name]
    ours = _run(me, "ModelExchange", h, stop, tolerance=1e-8)
    assert ours.status == "completed"
    theirs = fmpy.simulate_fmu(str(me), fmi_type="ModelExchange", stop_time=stop, output_interval=h,
                               relative_tolerance=1e-8)
    for col in ours.columns:
        var = col.split(".", 1)[1]
        if var not in theirs.dtype.names:
            continue
        # fmpy records event instants twice: take the last row at each communication point
        rows = [np.flatnonzero(np.isclose(theirs["time"], t, rtol=0, atol=1e-9)) for t in ours.time]
        b = np.array([theirs[var][r[-1]] if r.size else np.nan for r in rows], dtype=float)
        a = np.asarray(ours[col], dtype=float)
        known = ~np.isnan(a) & ~np.isnan(b)
        assert known.sum() >= len(a) - 1
        assert a[known] == pytest.approx(b[known], rel=0, abs=1e-5), col


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_an_fmu_with_both_interfaces_runs_co_simulation_unless_the_system_says_model_exchange(
        reference_fmus: Path, version: str) -> None:
    from rapm_cosim.master import check_system

    fmu, _ = _builds(reference_fmus, version, "Dahlquist")
    kinds = [check_system(SystemDescription("ref", (Component("m", str(fmu), implementation=i),)),
                          RunOptions(step_size=0.1, stop_time=1.0)).components[0].kind
             for i in ("any", "CoSimulation", "ModelExchange")]
    assert kinds == ["CoSimulation", "CoSimulation", "ModelExchange"]


@pytest.mark.parametrize("implementation", ["CoSimulation", "ModelExchange"])
def test_the_state_space_arrays_agree_with_fmpy(reference_fmus: Path, implementation: str) -> None:
    """StateSpace (FMI 3.0): arrays whose dimensions are structural parameters (m = n = r = 3, their
    start values): y has one column per element, equal to fmpy's y[i] (its co-simulation build:
    bit for bit; model exchange: the CVode tolerance)."""
    import fmpy

    fmu = reference_fmus / "3.0" / "StateSpace.fmu"
    if not fmu.is_file():
        pytest.skip(f"no {fmu}")
    ours = _run(fmu, implementation, 0.1, 10.0, tolerance=1e-8)
    assert list(ours.columns) == ["m.y[1]", "m.y[2]", "m.y[3]"]
    theirs = fmpy.simulate_fmu(str(fmu), stop_time=10.0, output_interval=0.1, relative_tolerance=1e-8,
                               fmi_type=implementation)
    rows = [np.flatnonzero(np.isclose(theirs["time"], t, rtol=0, atol=1e-9))[-1] for t in ours.time]
    for i in range(3):
        a, b = np.asarray(ours[f"m.y[{i + 1}]"]), theirs["y"][rows, i]
        if implementation == "CoSimulation":
            assert np.array_equal(a, b)
        else:
            assert a == pytest.approx(b, rel=1e-6)
    # the arrays set by bindings: A = 0, so x' = B u, x(1) = u, y = C x + D u = 2 u
    bound = _run(fmu, implementation, 0.1, 1.0, parameters={"m.u": "1 -2 0.5", "m.A": [0.0] * 9})
    assert [bound[f"m.y[{i}]"][-1] for i in (1, 2, 3)] == pytest.approx([2.0, -4.0, 1.0], rel=1e-6)


def test_a_structural_parameter_is_not_set(reference_fmus: Path) -> None:
    """The arrays' sizes are the structural parameters' start values: a binding on one is refused."""
    from rapm_cosim.master import SystemValidationError

    fmu = reference_fmus / "3.0" / "StateSpace.fmu"
    if not fmu.is_file():
        pytest.skip(f"no {fmu}")
    with pytest.raises(SystemValidationError, match="m.n has causality 'structuralParameter'"):
        _run(fmu, "any", 0.1, 1.0, parameters={"m.n": 2})
