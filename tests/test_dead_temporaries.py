"""The temporary files a process killed by SIGKILL leaves (the master's C loop compiled into
its cache folder): named with the pid (common.files.pid_temporary_prefix) and removed by the
next compile once that process is gone (common.files.remove_dead_temporaries)."""

from __future__ import annotations

import os
from pathlib import Path

from rapm_cosim.common.files import pid_temporary_prefix, remove_dead_temporaries


def _dead_pid() -> int:
    """A pid no process has (above the kernel's pid_max)."""
    return int(Path("/proc/sys/kernel/pid_max").read_text()) + 1


def test_only_the_temporaries_of_dead_processes_are_removed(tmp_path: Path) -> None:
    stem = "c_loop-6d031129e7708a66"
    dead = tmp_path / f".{stem}.{_dead_pid()}.zia2c9ux.so"
    mine = tmp_path / (pid_temporary_prefix(stem) + "abc.so")
    parent = tmp_path / f".{stem}.{os.getppid()}.def.so"  # a live process: its compile may be running
    other = tmp_path / f".other.{_dead_pid()}.x.so"  # another stem
    library = tmp_path / f"{stem}.so"
    folder = tmp_path / f".{stem}.{_dead_pid()}.dir"  # not a regular file
    folder.mkdir()
    for p in (dead, mine, parent, other, library):
        p.write_bytes(b"x")
    assert mine.name.startswith(f".{stem}.{os.getpid()}.")
    assert remove_dead_temporaries(tmp_path, stem) == [dead]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in (mine, parent, other, library, folder))
