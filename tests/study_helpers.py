"""Helpers of the batch-engine tests (tests/test_study_engine.py, tests/test_study_dask.py)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from rapm_cosim.study.run_log import read_table


def table_rows(path: Path) -> list[dict[str, str]]:
    """A study table's rows without ``wall_s`` (the one column that differs between runs)."""
    rows = read_table(path)
    for r in rows:
        r.pop("wall_s")
    return rows


class WorkerKiller:
    """A ``progress`` callback that SIGKILLs one worker process (a ``spawn_main`` child of
    this process: a pool worker or a Dask worker) once the first run is in; ``killed``
    holds its pid."""

    def __init__(self) -> None:
        self.killed: list[int] = []

    def __call__(self, done: int, failed: int, total: int) -> None:
        import psutil

        if done >= 1 and not self.killed:
            kids = [p for p in psutil.Process().children(recursive=True) if "spawn_main" in " ".join(p.cmdline())]
            if kids:
                self.killed.append(kids[0].pid)
                os.kill(kids[0].pid, signal.SIGKILL)
