"""OMSimulator (OpenModelica's co-simulation engine, C++) loads and runs our exported ``.ssp``:
its SSP importer through its C API and its command line, against our master's Jacobi run.

OMSimulator is not a PyPI or Debian package that installs offline; it is built from source
(docs/cosimulation.md, "Interoperability", says how). The tests find its command line from
``$RAPM_OMSIMULATOR`` (the path of the ``OMSimulator`` executable), else ``OMSimulator`` on
PATH, and its library ``libOMSimulator.so`` beside it (``../lib/**``); without them they skip
and say so. CI does not build it.

Its importer needs the OpenModelica annotation on the root system
(``oms:SimulationInformation/oms:FixedStepMaster``): without it the import fails and the
command line aborts (exit 134), which the C-API test shows on the same archive with the
annotation removed. Its command line replaces the stop time of the file by its own
``--stopTime`` (default 1 s), so the run passes it; its CSV carries 12 significant digits."""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

STOP = 6.283


@pytest.fixture(scope="module")
def omsimulator() -> Path:
    found = os.environ.get("RAPM_OMSIMULATOR") or shutil.which("OMSimulator")
    if not found or not Path(found).is_file():
        pytest.skip("OMSimulator is not installed: set RAPM_OMSIMULATOR=/path/to/OMSimulator or put it on PATH "
                    "(it is built from source, see docs/cosimulation.md, Interoperability)")
    return Path(found).resolve()


def _library(exe: Path) -> Path:
    libs = sorted((exe.parent.parent / "lib").rglob("libOMSimulator.so"))
    if not libs:
        pytest.skip(f"no libOMSimulator.so under {exe.parent.parent / 'lib'} (OMSimulator's C API)")
    return libs[0]


C_API_SCRIPT = r'''
import ctypes, json, sys
lib = ctypes.CDLL(sys.argv[1])
cref = ctypes.c_char_p()
out = {"import": lib.oms_importFile(sys.argv[2].encode(), ctypes.byref(cref))}
if out["import"] == 0:
    model = cref.value.decode()
    stop, step = ctypes.c_double(), ctypes.c_double()
    out["model"] = model
    out["stop"] = [lib.oms_getStopTime(model.encode(), ctypes.byref(stop)), stop.value]
    out["step"] = [lib.oms_getFixedStepSize(f"{model}.{sys.argv[3]}".encode(), ctypes.byref(step)), step.value]
    lib.oms_delete(model.encode())
print("RESULT", json.dumps(out), flush=True)  # the library logs to stdout too, at exit
'''


def _c_api(run_process, lib: Path, ssp: Path, system: str, cwd: Path) -> dict[str, object]:  # type: ignore[no-untyped-def]
    """OMSimulator's C API in a process of its own: oms_importFile, the stop time and step it read."""
    proc = run_process([sys.executable, "-c", C_API_SCRIPT, str(lib), str(ssp), system], cwd=cwd,
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (line,) = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    result: dict[str, object] = json.loads(line.removeprefix("RESULT "))
    return result


def test_omsimulators_c_importer_reads_the_step_and_stop_time_we_export(omsimulator, fmu_dir, tmp_path,
                                                                       run_process):
    from rapm_cosim.app.export import export_system

    lib = _library(omsimulator)
    ssp = export_system("rose-ctc", tmp_path / "rose-ctc.ssp", fmu_dir)
    # the system is written as an identifier (OMSimulator refuses "rose-ctc")
    assert _c_api(run_process, lib, ssp, "rose_ctc", tmp_path) == {"import": 0, "model": "rose_ctc", "stop": [0, STOP],
                                                      "step": [0, 0.001]}
    # the same archive without the OpenModelica annotation: the importer refuses it
    bare = tmp_path / "bare" / "rose-ctc.ssp"
    bare.parent.mkdir()
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bare, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                data, n = re.subn(rb'<ssd:Annotations>\s*<ssc:Annotation type="org.openmodelica">.*?</ssd:Annotations>',
                                  b"", data, flags=re.S)
                assert n == 1
            dst.writestr(item, data)
    assert _c_api(run_process, lib, bare, "rose_ctc", bare.parent)["import"] != 0
    proc = run_process([str(omsimulator), str(bare), "--stopTime=0.01"], cwd=bare.parent, capture_output=True,
                       text=True, timeout=300, check=False)
    assert proc.returncode != 0


def _read_oms_csv(path: Path) -> dict[str, np.ndarray]:
    """OMSimulator's CSV: ``"time","<model>.<system>.<component>.<variable>",...``, as
    ``component.variable`` columns."""
    import csv

    with path.open(newline="") as f:
        reader = csv.reader(f, skipinitialspace=True)
        head = next(reader)
        rows = np.array([[float(x) for x in row] for row in reader])
    return {("time" if h == "time" else h.split(".", 2)[2]): rows[:, i] for i, h in enumerate(head)}


@pytest.mark.parametrize("system", ["rose-ctc", "rose-rafsmsc"])
def test_omsimulators_command_line_runs_the_exported_ssp_like_our_jacobi_master(omsimulator, fmu_dir, tmp_path,
                                                                                system, run_process):
    from rapm_cosim.app.export import export_system
    from rapm_cosim.app.runs import run_system
    from rapm_cosim.common.results_csv import read_results

    ssp = export_system(system, tmp_path / f"{system}.ssp", fmu_dir, "uncertain")
    result = tmp_path / "oms.csv"
    proc = run_process([str(omsimulator), str(ssp), f"--stopTime={STOP}", f"--resultFile={result}"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-2000:])
    assert "error:" not in proc.stdout + proc.stderr
    theirs = _read_oms_csv(result)
    assert run_system(str(ssp), tmp_path / "ours", algorithm="jacobi").completed
    ours = read_results(tmp_path / "ours" / "results.csv")
    # OMSimulator writes every communication point (some twice: before and after its step)
    k = np.rint(theirs["time"] / 1e-3).astype(int)
    np.testing.assert_allclose(theirs["time"], k * 1e-3, rtol=0, atol=1e-9)
    assert k[0] == 0 and k[-1] == round(STOP / 1e-3) and set(np.diff(k)) <= {0, 1}
    compared = 0
    for name, values in theirs.items():
        if name == "time" or name not in ours:
            continue
        mine = np.asarray(ours[name])[k]
        np.testing.assert_allclose(values, mine, rtol=1e-10, atol=1e-11, err_msg=name)  # its 12 digits
        compared += 1
    assert compared >= 20  # the plant's, the controller's and the trajectory's variables


def test_the_corpus_script_reads_omsimulators_results(omsimulator, fmu_dir, tmp_path):
    """scripts/ssp_corpus.py with OMSimulator as the engine: our exported archive agrees."""
    import argparse
    import importlib.util

    from rapm_cosim.app.export import export_system

    spec = importlib.util.spec_from_file_location("ssp_corpus", Path(__file__).parent.parent / "scripts" /
                                                  "ssp_corpus.py")
    assert spec is not None and spec.loader is not None
    corpus = importlib.util.module_from_spec(spec)
    sys.modules["ssp_corpus"] = corpus  # its dataclasses look their module up
    try:
        spec.loader.exec_module(corpus)
        folder = tmp_path / "corpus"
        folder.mkdir()
        ssp = export_system("rose-rafsmsc", folder / "rose-rafsmsc.ssp", fmu_dir)
        row = corpus.run_file(ssp, folder, argparse.Namespace(timeout=600.0, max_stop_time=0.2), None, omsimulator)
    finally:
        sys.modules.pop("ssp_corpus", None)
    assert (row.engine.engine, row.verdict) == ("OMSimulator", "agree")
    assert row.compared >= 20 and row.max_diff <= 1e-9
