"""The master's stepping loop in C, for the runs it can take: the same FMI calls as the Python
loop, in the same order, with the same arithmetic, so the same results to the bit.

:func:`prepare_c_loop` gives a :class:`CLoop` for a run whose components are all FMI 2.0 or
FMI 3.0 FMUs that exchange Real (Float64) values only and record no value read at the inputs
(no continuous feedthrough read before the step); otherwise None, and the Python loop runs (:mod:`rapm_cosim.master.stepping`).
The loop (``c_loop.c``, beside this module) is compiled once with the system's C compiler into
a per-user cache (``$RAPM_COSIM_CACHE``, else ``$XDG_CACHE_HOME/rapm-cosim``, else
``~/.cache/rapm-cosim``), keyed by the source's hash; without a compiler, the Python loop runs.
``RAPM_COSIM_LOOP=python`` chooses the Python loop whatever the run.

Only what this process compiled or verified is loaded: the cache folder must be a directory (not
a link) owned by this user and writable by no one else, the library a regular file in it opened
without following links (same owner and mode rules), and its bytes must have the SHA-256 that
the sidecar ``<library>.sha256`` (``sha256sum``'s format, written atomically after the library)
recorded when it was compiled; else it is compiled again. A folder that fails those rules is not
touched: the loop is compiled for this process only (in a private temporary folder; a warning
names the folder and why). The bytes checked are the bytes loaded: they are copied into a sealed
memory file (``memfd_create``) that ctypes loads through ``/proc/self/fd``, so a cached file
changed or truncated afterwards can neither be loaded nor fault the process. What the loop
returns is checked as well (:class:`CLoopError`).

Why: the Python loop costs the master about 14 us a step of its own (eight ctypes calls and the
loop), against 2.4 us for the FMUs of the all-native rose-ctc stepped by a C host
(``benchmarks/bench_c_host.py``); this loop adds about a tenth of the FMUs' own cost (instructions, benchmarks/callgrind_per_step.py).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import functools
import hashlib
import logging
import os
import stat
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common import interrupts
from rapm_cosim.common.compiler import c_compiler
from rapm_cosim.master.instances import converts

log = logging.getLogger(__name__)

SOURCE = Path(__file__).with_name("c_loop.c")
#: the exported functions of a step, per FMI version
_FUNCTIONS = {"fmi2": {"set": "fmi2SetReal", "step": "fmi2DoStep", "get": "fmi2GetReal"},
              "fmi3": {"set": "fmi3SetFloat64", "step": "fmi3DoStep", "get": "fmi3GetFloat64"}}
#: the call that failed, by the code the C loop returns (0: none failed)
CALLS = {1: "set", 2: "step", 3: "get"}
#: compiler flags: -ffp-contract=off keeps factor * value + offset from being fused, as Python
#: computes it
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra")

_c_long_p = ctypes.POINTER(ctypes.c_long)
_c_uint_p = ctypes.POINTER(ctypes.c_uint)
_c_double_p = ctypes.POINTER(ctypes.c_double)


class _Component(ctypes.Structure):
    _fields_ = [
        ("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p), ("fmi3", ctypes.c_long),
        ("event", ctypes.POINTER(ctypes.c_bool)), ("terminate", ctypes.POINTER(ctypes.c_bool)),
        ("early", ctypes.POINTER(ctypes.c_bool)), ("last", _c_double_p),
        ("n_in", ctypes.c_long), ("in_vr", _c_uint_p), ("in_src", _c_long_p), ("in_factor", _c_double_p),
        ("in_offset", _c_double_p),
        ("n_out", ctypes.c_long), ("out_vr", _c_uint_p), ("out_slot", _c_long_p),
        ("in_buf", _c_double_p), ("out_buf", _c_double_p),
    ]


class _Failure(ctypes.Structure):
    _fields_ = [("step", ctypes.c_long), ("component", ctypes.c_long), ("call", ctypes.c_long),
                ("status", ctypes.c_long)]


def cache_dir() -> Path:
    """Where the compiled loop is kept."""
    if os.environ.get("RAPM_COSIM_CACHE"):
        return Path(os.environ["RAPM_COSIM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rapm-cosim"


class CLoopError(RuntimeError):
    """The C loop's library returned what the loop in ``c_loop.c`` cannot return (more or
    fewer steps than asked without a failure, a failure it cannot report): the run stops."""


#: the largest library the cache holds (the loop compiles to about 16 kB)
_MAX_LIBRARY = 1 << 24
_OPEN = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def _private(st: os.stat_result) -> str | None:
    """Why a file or folder of the cache cannot be trusted (None: owned by this user,
    writable by no one else)."""
    if st.st_uid != os.geteuid():
        return f"owned by uid {st.st_uid}, not this user ({os.geteuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"writable by others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _open_folder(folder: Path) -> tuple[int | None, str | None]:
    """A descriptor of the cache folder (created private if missing) when what it holds can
    be trusted, else (None, why): it must be a directory, not a link, owned by this user and
    writable by no one else."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd = os.open(folder, _OPEN | os.O_DIRECTORY)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR):
            return None, "a link or not a directory"
        return None, f"cannot be opened ({exc.strerror or exc})"
    why = _private(os.fstat(fd))
    if why is not None:
        os.close(fd)
        return None, why
    return fd, None


def _read(name: str, folder_fd: int, limit: int) -> bytes | None:
    """The content of the regular file ``name`` in the folder (not followed if a link, owned
    by this user, writable by no one else, at most ``limit`` bytes), else None."""
    try:
        fd = os.open(name, _OPEN, dir_fd=folder_fd)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or _private(st) is not None or st.st_size > limit:
            return None
        with os.fdopen(os.dup(fd), "rb") as f:
            return f.read(limit + 1)
    except OSError:
        return None
    finally:
        os.close(fd)


def _write(name: str, folder_fd: int, data: bytes) -> None:
    """``name`` in the folder replaced atomically by ``data`` (a private temporary file of
    this process, renamed)."""
    tmp = f".{name}.{os.getpid()}.tmp"
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    fd = os.open(tmp, flags, 0o600, dir_fd=folder_fd)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, name, src_dir_fd=folder_fd, dst_dir_fd=folder_fd)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp, dir_fd=folder_fd)
        raise


def _remove_stale(folder_fd: int) -> None:
    """Remove the temporary files of processes that no longer exist (killed while writing)."""
    for entry in os.listdir(folder_fd):
        parts = entry.rsplit(".", 2)
        if not (entry.startswith(".c_loop-") and len(parts) == 3 and parts[2] == "tmp" and parts[1].isdigit()):
            continue
        try:
            os.kill(int(parts[1]), 0)
        except ProcessLookupError:
            with contextlib.suppress(OSError):
                os.unlink(entry, dir_fd=folder_fd)
        except OSError:
            pass  # alive (another user's pid cannot be here: the folder is private)


def _digest_line(name: str, data: bytes) -> bytes:
    """The sidecar's content: ``sha256sum``'s line for the library."""
    return f"{hashlib.sha256(data).hexdigest()}  {name}\n".encode()


def _compile(cc: Sequence[str]) -> bytes | None:
    """The loop compiled in a private temporary folder, or None (logged)."""
    with tempfile.TemporaryDirectory(prefix="rapm-cosim-c-loop-") as tmp:
        out = Path(tmp) / "c_loop.so"
        try:
            done = subprocess.run([*cc, *CFLAGS, str(SOURCE), "-o", str(out)], capture_output=True, text=True,
                                  timeout=120, check=False)
        except (OSError, subprocess.SubprocessError) as exc:
            log.warning("the master's C loop could not be compiled (%s): the master steps in Python", exc)
            return None
        if done.returncode != 0:
            log.warning("compiling the master's C loop failed (%s): the master steps in Python",
                        done.stderr.strip()[-500:])
            return None
        return out.read_bytes()


def _load(data: bytes) -> Any:
    """The library of exactly these bytes: written to a sealed memory file (Linux; else a
    file in a private temporary folder) and loaded from it, so nothing can change them
    between the check and the load, and a cached file truncated later cannot fault."""
    if hasattr(os, "memfd_create"):
        import fcntl

        fd = os.memfd_create("rapm-cosim-c-loop", os.MFD_CLOEXEC | os.MFD_ALLOW_SEALING)
        try:
            with os.fdopen(os.dup(fd), "wb") as f:
                f.write(data)
            fcntl.fcntl(fd, fcntl.F_ADD_SEALS,
                        fcntl.F_SEAL_SHRINK | fcntl.F_SEAL_GROW | fcntl.F_SEAL_WRITE | fcntl.F_SEAL_SEAL)
            return ctypes.CDLL(f"/proc/self/fd/{fd}")
        finally:
            os.close(fd)
    with tempfile.TemporaryDirectory(prefix="rapm-cosim-c-loop-") as tmp:
        path = Path(tmp) / "c_loop.so"
        path.write_bytes(data)
        return ctypes.CDLL(str(path))


@functools.cache
def _library(folder: str) -> Any:
    """The loaded loop function, or None. A library is loaded only if this process compiled
    it, or found it in a private cache folder (:func:`_open_folder`) with the digest its
    sidecar ``<name>.sha256`` recorded when it was compiled; otherwise it is compiled (and
    cached when the folder is private; else kept for this process only, with a warning)."""
    source = SOURCE.read_bytes()
    key = hashlib.sha256(source + " ".join(CFLAGS).encode() + sys.platform.encode()).hexdigest()[:16]
    name = f"c_loop-{key}.so"
    path = Path(folder)
    folder_fd: int | None = None
    why: str | None = "missing"
    if path.exists() or os.path.islink(path):  # created below only when there is a compiler
        folder_fd, why = _open_folder(path)
    try:
        data = None
        if folder_fd is not None:
            data = _read(name, folder_fd, _MAX_LIBRARY)
            if data is not None and _read(name + ".sha256", folder_fd, 4096) != _digest_line(name, data):
                log.info("the cached C loop %s does not match its recorded digest: compiled again", path / name)
                data = None
        if data is None:
            cc = c_compiler()
            if cc is None:
                log.debug("no C compiler ($CC, cc, gcc, clang): the master steps in Python")
                return None
            if folder_fd is None and why == "missing":
                folder_fd, why = _open_folder(path)
            if folder_fd is None:
                log.warning("the C loop cache %s cannot be trusted (%s): the loop is compiled for this process only "
                            "(make it a private folder of yours, or set RAPM_COSIM_CACHE)", path, why)
            data = _compile(cc)
            if data is None:
                return None
            if folder_fd is not None:
                try:
                    _remove_stale(folder_fd)
                    _write(name, folder_fd, data)  # the library first: a sidecar always follows it
                    _write(name + ".sha256", folder_fd, _digest_line(name, data))
                except OSError as exc:
                    log.warning("the master's C loop could not be cached in %s (%s)", path, exc)
        try:
            lib = _load(data)
        except OSError as exc:
            log.warning("the master's C loop does not load (%s): the master steps in Python", exc)
            return None
    finally:
        if folder_fd is not None:
            os.close(folder_fd)
    fn = lib.rapm_cosim_loop
    fn.restype = ctypes.c_long
    fn.argtypes = [ctypes.POINTER(_Component), ctypes.c_long, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                   ctypes.c_long, ctypes.c_long, _c_double_p, ctypes.c_long, _c_double_p, _c_long_p,
                   ctypes.c_long, ctypes.POINTER(_Failure), ctypes.POINTER(ctypes.c_int)]
    return fn


def library() -> Any:
    """The C loop function, or None (no compiler, or it does not build or load)."""
    return _library(str(cache_dir()))


def unsupported(order: Sequence[Any]) -> str | None:
    """Why the C loop cannot step these instances (in the step order), or None."""
    for inst in order:
        if inst.fmi not in _FUNCTIONS:
            return f"component {inst.name!r} is an {inst.fmi} FMU"
        if getattr(inst, "kind", "CoSimulation") != "CoSimulation":  # integrated by the master
            return f"component {inst.name!r} is a model-exchange FMU"
        cp = inst.plan
        if any(getattr(ln, "mapping", None) is not None for ln in cp.inputs):  # applied by Instance._make_setter
            return f"component {inst.name!r} has an input fed through a mapping transformation"
        if any(s.type != "Real" for s in cp.slots) or any(ln.type != "Real" for ln in cp.inputs):
            return f"component {inst.name!r} exchanges a value other than Real"
        if any(getattr(x, "element", -1) >= 0 for x in (*cp.slots, *cp.inputs)):
            return f"component {inst.name!r} exchanges an array"
        if any(s.read_at_inputs for s in cp.slots):
            return f"component {inst.name!r} has an output read at its inputs (continuous feedthrough)"
    return None


class CLoop:
    """The C loop bound to the instances of one run (after their initialization)."""

    def __init__(self, fn: Any, order: Sequence[Any], n_values: int, after: Sequence[int], block: int) -> None:
        self._fn = fn
        self.order = list(order)
        self._keep: list[Any] = []  # the arrays the structures point into
        comps = (_Component * len(self.order))()
        for c, inst in zip(comps, self.order, strict=True):
            cp = inst.plan
            dll = inst.fmu.dll
            c.component = inst.fmu.component
            names = _FUNCTIONS[inst.fmi]
            c.set_real = ctypes.cast(dll[names["set"]], ctypes.c_void_p).value
            c.get_real = ctypes.cast(dll[names["get"]], ctypes.c_void_p).value
            c.do_step = ctypes.cast(dll[names["step"]], ctypes.c_void_p).value
            if inst.fmi == "fmi3":
                # fmi3DoStep writes the instance's own flags, which the master reads after a
                # terminate request (Instance3.is_terminate_request, last_successful_time)
                c.fmi3 = 1
                c.event, c.terminate, c.early, c.last = (ctypes.pointer(f) for f in inst.step_flags())
            links = list(cp.inputs)
            c.n_in = len(links)
            c.in_vr = self._array(ctypes.c_uint, [ln.value_reference for ln in links])
            c.in_src = self._array(ctypes.c_long, [ln.source for ln in links])
            if converts(links):  # as Instance._make_setter
                c.in_factor = self._array(ctypes.c_double, [ln.factor for ln in links])
                c.in_offset = self._array(ctypes.c_double, [ln.offset for ln in links])
            c.in_buf = self._array(ctypes.c_double, [0.0] * len(links))
            slots = list(cp.slots)
            c.n_out = len(slots)
            c.out_vr = self._array(ctypes.c_uint, [s.value_reference for s in slots])
            c.out_slot = self._array(ctypes.c_long, [s.index for s in slots])
            c.out_buf = self._array(ctypes.c_double, [0.0] * len(slots))
        self._comps = comps
        self.n_values = n_values
        self._values = (ctypes.c_double * max(1, n_values))()
        self._width = 1 + n_values
        self._rows = (ctypes.c_double * (self._width * max(1, block)))()
        #: the row buffer as an array of rows (no copy)
        self._block = np.frombuffer(memoryview(self._rows), dtype=np.float64).reshape(max(1, block), self._width)
        self._after = self._array(ctypes.c_long, list(after))
        self._n_after = len(after)
        self._failure = _Failure()

    def _array(self, ctype: Any, items: Sequence[Any]) -> Any:
        arr = (ctype * max(1, len(items)))(*items)
        self._keep.append(arr)
        return ctypes.cast(arr, ctypes.POINTER(ctype))

    @staticmethod
    def take_signal() -> None:
        """After a block that a stop request ended early: raise the signal that asked for it
        (:func:`interrupts.check`); without one the master steps on."""
        interrupts.check()

    def steps(self, gauss_seidel: bool, t0: float, h: float, k0: int, k1: int,
              values: list[Any]) -> tuple[np.ndarray, tuple[int, int, str, int] | None, list[float]]:
        """Steps k0 .. k1 - 1 from ``values`` (updated in place): the rows of the completed
        steps (a view of the loop's buffer, valid until the next call; fewer than asked, and no
        failure, when a stop request, :data:`interrupts.stop_flag`, ended the block early), the
        failure (step, position in the order, function, status) or None, and the row of the
        failed step as far as it was made."""
        n = self.n_values
        self._values[:n] = values
        done = self._fn(self._comps, len(self.order), 1 if gauss_seidel else 0, t0, h, k0, k1, self._values, n,
                        self._rows, self._after, self._n_after, ctypes.byref(self._failure),
                        ctypes.byref(interrupts.stop_flag))
        values[:] = self._values[:n]
        w = self._width
        f = self._failure
        asked = k1 - k0
        # what c_loop.c returns: every step and no failure (or at least one when a stop request
        # ended the block early), or the steps before the failed one
        if not (0 <= done <= asked and ((done == asked or done > 0 and interrupts.stop_flag.value) if f.call == 0 else
                                        (f.call in CALLS and done == f.step - k0 and done < asked
                                         and 0 <= f.component < len(self.order)))):
            raise CLoopError(f"the master's C loop returned {done} steps of the {asked} asked from step {k0} "
                             f"(failed call code {f.call}): its library is not the loop compiled from "
                             f"{SOURCE.name}; the run is stopped (RAPM_COSIM_LOOP=python runs the Python loop)")
        rows = self._block[:done]
        if f.call == 0:
            return rows, None, []
        function = _FUNCTIONS[self.order[int(f.component)].fmi][CALLS[int(f.call)]]
        return rows, (int(f.step), int(f.component), function, int(f.status)), self._rows[done * w:(done + 1) * w]


def prepare_c_loop(order: Sequence[Any], n_values: int, after: Sequence[int], block: int) -> CLoop | None:
    """The C loop for these instances (initialized, in the step order), or None (the Python
    loop steps them; the reason is logged at debug level)."""
    if os.environ.get("RAPM_COSIM_LOOP", "").strip().lower() == "python":
        return None
    why = unsupported(order)
    if why is not None:
        log.debug("the master steps in Python: %s", why)
        return None
    fn = library()
    if fn is None:
        return None
    return CLoop(fn, order, n_values, after, block)
