"""One run model: the co-simulation and the in-process loop return the same ``Results``,
built in memory while the CSV streams (nothing read back), with units, status and the FMUs
used; a run asked to keep no rows holds its last row only and reports the same metrics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import rapm_cosim as rc
from rapm_cosim.common.results import Results
from rapm_cosim.common.results_csv import read_results


def test_a_cosimulation_without_a_folder_writes_nothing_and_equals_one_with_files(fmu_dir: Path, tmp_path: Path,
                                                                                monkeypatch) -> None:
    scratch = tmp_path / "cwd"
    scratch.mkdir()
    monkeypatch.chdir(scratch)
    mem = rc.run("rose-ctc", stop_time=0.1, fmu_dir=fmu_dir)
    assert list(scratch.iterdir()) == [] and mem.out_dir is None and mem.csv_path is None
    files = rc.run("rose-ctc", tmp_path / "out", stop_time=0.1, fmu_dir=fmu_dir)
    assert isinstance(mem.results, Results) and type(mem.results) is type(files.results)
    assert mem.results.status == mem.status == "completed" and mem.results.rows == len(mem.results) == 101
    back = read_results(tmp_path / "out" / "results.csv")
    for name in mem.results.names:
        np.testing.assert_array_equal(mem.results[name], files.results[name])
        np.testing.assert_array_equal(back[name], mem.results[name])  # the file holds what memory holds
    assert mem.results.unit("plant.x") == "m" and mem.results.unit("controller.tau_a1") == "N.m"
    assert set(mem.results.fmus) == {"plant", "controller", "trajectory"}
    assert mem.metrics == files.metrics
    on_disk = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert on_disk == dict(files.info)  # the run's info is the file, not a second copy of it
    assert {k: v for k, v in on_disk.items() if k.startswith("rms_")} == \
        {k: v for k, v in mem.info.items() if k.startswith("rms_")}


def test_keep_rows_false_holds_the_last_row_and_the_same_metrics(fmu_dir: Path, tmp_path: Path) -> None:
    full = rc.run("rose-rafsmsc", stop_time=0.2, fmu_dir=fmu_dir)
    lean = rc.run("rose-rafsmsc", tmp_path / "lean", stop_time=0.2, fmu_dir=fmu_dir, keep_rows=False)
    assert len(lean.results) == 1 and lean.results.rows == 201 == len(full.results)
    assert lean.results["time"][0] == full.results["time"][-1]
    assert lean.metrics == full.metrics
    assert len(read_results(tmp_path / "lean" / "results.csv")["time"]) == 201


@pytest.mark.parametrize("keep_rows", [True, False])
def test_the_in_process_loop_returns_the_same_type_with_units(tmp_path: Path, keep_rows: bool) -> None:
    run = rc.simulate("ctc", "uncertain", tmp_path / "s", stop_time=0.05, keep_rows=keep_rows)
    assert isinstance(run.results, Results) and run.results.status == "completed"
    assert run.results.unit("plant.x") == "m" and run.results.rows == 51
    assert len(run.results) == (51 if keep_rows else 1)
    assert run.info == json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert run.metrics is not None and run.metrics.unit_of("tv_rate_tau") == "N.m/s"


def test_the_in_process_metrics_do_not_depend_on_keeping_the_rows() -> None:
    kept = rc.simulate("rafsmsc", "offset", stop_time=0.3)
    lean = rc.simulate("rafsmsc", "offset", stop_time=0.3, keep_rows=False)
    assert kept.metrics == lean.metrics and kept.metrics is not None
    assert lean.results.rows == kept.results.rows == 301


def test_a_failure_carries_its_phase_as_data(fmu_dir: Path) -> None:
    from rapm_cosim.app.systems import write_shipped_ssd
    from rapm_cosim.master import CosimError, RunOptions, run

    ssd = write_shipped_ssd("rose-ctc", fmu_dir)
    with pytest.raises(CosimError) as info:  # the master runs what the app would refuse before
        run(ssd, RunOptions(stop_time=0.01, parameters={"plant.m_a1": -1.0}))
    assert info.value.phase == "initialise" and info.value.component == "plant"
    assert info.value.result is not None and info.value.result.status == "failed"
    push = {"plant.dist_pulse_fx": 1e7, "plant.dist_pulse_duration": 1.0, "plant.dist_pulse_start": 0.01}
    with pytest.raises(CosimError) as info:
        run(ssd, RunOptions(stop_time=0.1, parameters=push))
    assert info.value.phase == "step" and info.value.function == "fmi2DoStep"
    assert info.value.time == 0.01 and info.value.result.rows == len(info.value.result) == 10  # t = 0 .. 0.009
