"""One extraction per FMU and process: the folders the master loads FMU binaries from.

Why not a fresh temporary folder per run: a shared library loaded from a new path is a new
mapping, and the libraries of pythonfmu FMUs (pythonfmu's export
library has ``STB_GNU_UNIQUE`` symbols, and the C loader in front of it) are never unloaded:
each run then left about 0.8 MB mapped for good (measured with benchmarks/bench_memory.py:
+33 MB over 40 runs with the loader, +0.35 MB with one extraction per FMU). So an FMU is
extracted once per process and file version (:func:`rapm_cosim.common.reading.file_version`:
its stat identity, shared by the names of one file; hashing the content instead cost about 5 ms per run
for the three shipped FMUs, callgrind of ``rapm-cosim run``), reused by every later run of
the same FMU file, and removed at process exit.

The Python modules a pythonfmu FMU imported from its folder are forgotten when the last
instance using the folder is released (:func:`rapm_cosim.common.python_modules.forget_fmu_modules`),
so a later run of another build of the same model imports its own copy.
"""

from __future__ import annotations

import atexit
import collections
import errno
import hashlib
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Any

from rapm_cosim.common import interrupts
from rapm_cosim.common.archives import extract_bounded
from rapm_cosim.common.python_modules import forget_fmu_modules, release_pending
from rapm_cosim.common.reading import file_version

_LOCK = threading.Lock()
_ROOT: Path | None = None
_BY_VERSION: dict[tuple[Any, ...], Path] = {}
_USERS: collections.Counter[Path] = collections.Counter()


def _root() -> Path:
    global _ROOT
    if _ROOT is None:
        _ROOT = Path(tempfile.mkdtemp(prefix="rapm_cosim_fmus_"))
        atexit.register(shutil.rmtree, _ROOT, True)
        interrupts.remove_at_end(_ROOT)  # and when a second signal ends the process at once
    return _ROOT


def acquire(fmu: Path | str, name: str, limit: int | None = None, where: str | None = None) -> Path:
    """The folder ``fmu`` is extracted in (extracted now if this process has not yet);
    counted as used until :func:`release`.

    The extraction counts the bytes it writes (:func:`~rapm_cosim.common.archives.extract_bounded`):
    at most ``limit`` (the plan passes the uncompressed size the archive declared when the
    run's budget was counted, so what a run writes is under ``max_archive_bytes`` in all
    whatever the archive's headers say), else :class:`~rapm_cosim.common.errors.LimitError`
    naming ``where`` (default: the file) and nothing is left behind."""
    fmu = Path(fmu)
    release_pending()  # what the FMUs of earlier runs leaked, before this one loads
    version = file_version(fmu)
    with _LOCK:
        folder = _BY_VERSION.get(version)
        if folder is None or not folder.is_dir():
            tag = hashlib.sha256(repr(version).encode()).hexdigest()[:16]
            folder = _root() / f"{name}_{tag}"
            shutil.rmtree(folder, ignore_errors=True)
            try:
                folder = extract_bounded(fmu, folder, limit, where or str(fmu))
            except BaseException as exc:
                shutil.rmtree(folder, ignore_errors=True)  # nothing half-extracted left behind
                if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT) \
                        and exc.filename is None:
                    raise OSError(exc.errno, exc.strerror, str(folder)) from exc  # name the path
                raise
            _BY_VERSION[version] = folder
        _USERS[folder] += 1
        return folder


def release(*folders: Path) -> None:
    """One user less of each of ``folders``; the Python modules loaded from those that have
    no user left are forgotten, in one pass for all (the run's FMUs are released together:
    the pass walks every object the collector tracks, about 3 ms a pass, cProfile of
    ``rapm-cosim run``)."""
    unused = []
    with _LOCK:
        for folder in folders:
            _USERS[folder] -= 1
            if _USERS[folder] <= 0:
                del _USERS[folder]
                unused.append(folder)
    if unused:
        forget_fmu_modules(*unused)
