"""check-swap and ``--fmu`` between FMI 2.0 and FMI 3.0: Pd3Si (tests/fixtures/native3_pd_si) is
the FMI 3.0 build of the hand-written PD controller PdSi (tests/fixtures/native_pd_si), the
same C body (native_common/pd_body.h) behind the other interface. check-swap maps their port
types (Float64 to Real) and finds nothing blocking; swapped into the shipped rose-ctc system,
the two give the same columns, bit for bit."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmi3_helpers import FIXTURES, build_fmi3_fixture

from rapm_cosim.app.check_swap import check_swap

pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


@pytest.fixture(scope="module")
def fmi3_fmus(tmp_path_factory) -> dict[str, Path]:
    from rapm_cosim.build.native import build_native_fixture

    out = tmp_path_factory.mktemp("fmi3_pd")
    return {"pd3": build_fmi3_fixture(out, FIXTURES / "native3_pd_si"),
            "pd2": build_native_fixture(out, FIXTURES / "native_pd_si", "CoSimulation")}


def _blocking(report) -> list[str]:
    return [d.message for d in report.differences if d.severity == "blocking"]


def test_check_swap_compares_an_fmi2_and_an_fmi3_fmu_with_the_types_mapped(fmi3_fmus: dict[str, Path]) -> None:
    report = check_swap(fmi3_fmus["pd2"], fmi3_fmus["pd3"], component="controller")
    assert report.a.fmi_version == "2.0" and report.b.fmi_version == "3.0"
    assert _blocking(report) == [] and report.ok
    kinds = {d.kind for d in report.differences}
    assert "type" not in kinds and "unit" not in kinds and "causality" not in kinds
    note = [d.message for d in report.differences if d.kind == "fmi-version"]
    assert note and "Float64 as Real" in note[0]
    assert report.b.ports["tau_a1"].type == "Real" and report.b.ports["kp"].type == "Real"
    # and the other way round
    assert check_swap(fmi3_fmus["pd3"], fmi3_fmus["pd2"], component="controller").ok


def test_check_swap_blocks_what_the_master_cannot_run_in_an_fmi3_fmu(
        fmi3_fmus: dict[str, Path], tmp_path: Path) -> None:
    bad = tmp_path / "Pd3Clock.fmu"
    with zipfile.ZipFile(fmi3_fmus["pd3"]) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"  </ModelVariables>", b'    <Clock name="tick" valueReference="30" '
                                    b'causality="input" intervalVariability="triggered"/>\n  </ModelVariables>')
            dst.writestr(item, data)
    report = check_swap(fmi3_fmus["pd2"], bad, component="controller")
    assert not report.ok
    assert any("variable 'tick' is a clock" in m for m in _blocking(report))


def test_check_swap_accepts_the_fmi3_controller_for_the_shipped_one(fmu_dir: Path, fmi3_fmus: dict[str, Path]) -> None:
    shipped = fmu_dir / "CtcController.fmu"
    two, three = check_swap(shipped, fmi3_fmus["pd2"]), check_swap(shipped, fmi3_fmus["pd3"])
    assert three.component == two.component == "controller"
    assert _blocking(three) == _blocking(two) and three.ok == two.ok
    from rapm_cosim.app.cli import main

    codes = [main(["check-swap", str(shipped), str(fmi3_fmus[k]), "--fmu-dir", str(fmu_dir)]) for k in ("pd2", "pd3")]
    assert codes[0] == codes[1] == (0 if two.ok else 1)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_fmi3_controller_swapped_in_gives_the_fmi2_columns_bit_for_bit(
        fmu_dir: Path, fmi3_fmus: dict[str, Path], tmp_path: Path, algorithm: str) -> None:
    from rapm_cosim.app.runs import run_system

    runs = {k: run_system("rose-ctc", tmp_path / k, fmus={"controller": str(fmi3_fmus[k])}, fmu_dir=fmu_dir,
                          stop_time=0.5, algorithm=algorithm) for k in ("pd2", "pd3")}
    r2, r3 = runs["pd2"].results, runs["pd3"].results
    assert list(r2.columns) == list(r3.columns) and len(r2.time) == len(r3.time) > 100
    for col in ("time", *r2.columns):
        assert np.array_equal(np.asarray(r2[col]), np.asarray(r3[col]), equal_nan=True), col
    assert runs["pd3"].metrics is not None and runs["pd2"].metrics is not None
    assert runs["pd3"].metrics.as_dict() == runs["pd2"].metrics.as_dict()
    assert runs["pd3"].metrics.rms_e < 1e-3  # it tracks
    assert runs["pd3"].info["fmus"]["controller"].endswith("Pd3Si.fmu")
