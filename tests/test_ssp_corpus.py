"""scripts/ssp_corpus.py: a run that completes with a different result is flagged, never silent;
a bad file is a row of the table, never a crash; our exported archive agrees with libcosim."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).parent.parent / "scripts" / "ssp_corpus.py"


@pytest.fixture(scope="module")
def corpus():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("ssp_corpus", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["ssp_corpus"] = module  # its dataclasses look their module up
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop("ssp_corpus", None)


def _outcome(corpus, times, **columns):  # type: ignore[no-untyped-def]
    data = {"time": np.asarray(times, dtype=float), **{k: np.asarray(v, dtype=float) for k, v in columns.items()}}
    return corpus.Outcome("x", "completed", "", data, stop_time=float(times[-1]), step=0.1)


def test_compare_flags_a_difference_and_names_where(corpus) -> None:  # type: ignore[no-untyped-def]
    ours = _outcome(corpus, [0.0, 0.1, 0.2], **{"a.y": [1.0, 2.0, 3.0], "a.z": [0.0, 0.0, 0.0]})
    same = _outcome(corpus, [0.0, 0.1, 0.1, 0.2], **{"a.y": [1.0, 2.0, 2.0, 3.0 + 1e-9], "b.q": [5, 5, 5, 5]})
    assert corpus.compare(ours, same)[:2] == ("agree", pytest.approx(1e-9))
    off = _outcome(corpus, [0.1, 0.2], **{"a.y": [2.0, 3.001], "a.z": [0.0, 0.0]})
    verdict, diff, where, n = corpus.compare(ours, off)
    assert (verdict, n) == ("DISAGREE", 2) and diff == pytest.approx(1e-3)
    assert where == "a.y at t=0.2: ours 3.0, theirs 3.001"
    assert corpus.compare(ours, _outcome(corpus, [0.0, 0.1], **{"b.q": [1, 2]}))[0] == "unchecked (no common column)"
    assert corpus.compare(ours, _outcome(corpus, [0.05, 0.15], **{"a.y": [1, 2]}))[0] == "unchecked (no common time)"


def test_a_folder_of_good_and_bad_files_gives_a_row_each(corpus, fmu_dir, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from rapm_cosim.app.export import export_system

    folder = tmp_path / "corpus"
    folder.mkdir()
    export_system("rose-ctc", folder / "rose-ctc.ssp", fmu_dir)
    (folder / "not_xml.ssd").write_text("this is not XML")
    (folder / "not_a_zip.ssp").write_bytes(b"PK\x03\x04 truncated")
    args = argparse.Namespace(timeout=600.0, max_stop_time=0.05)
    ecos = None  # libcosim is the engine here
    rows = {r.file: r for r in (corpus.run_file(p, folder, args, ecos, None) for p in sorted(folder.iterdir()))}
    good = rows["rose-ctc.ssp"]
    assert (good.ours.status, good.engine.engine, good.verdict) == ("completed", "libcosim", "agree")
    assert good.compared >= 20 and good.max_diff is not None and good.max_diff <= 1e-9
    assert rows["not_xml.ssd"].ours.status == "refused" and "not well-formed" in rows["not_xml.ssd"].ours.message
    assert rows["not_a_zip.ssp"].ours.status == "refused"
    text = corpus.table(list(rows.values())) + corpus.summary(list(rows.values()))
    assert "3 files: 1 run by the master (1 agree with an engine, 0 DISAGREE, 0 unchecked), 2 refused" in text
