"""The master's stepping loop in C, for the runs it can take: the same FMI calls as the Python
loop, in the same order, with the same arithmetic, so the same results to the bit.

:func:`prepare_c_loop` gives a :class:`CLoop` for a run whose components are all FMI 2.0 or
FMI 3.0 FMUs that exchange Real (Float64) values only and record no value read at the inputs
(no continuous feedthrough read before the step); otherwise None, and the Python loop runs (:mod:`rapm_cosim.master.cosim`).
The loop (``c_loop.c``, beside this module) is compiled once with the system's C compiler into
a per-user cache (``$RAPM_COSIM_CACHE``, else ``$XDG_CACHE_HOME/rapm-cosim``, else
``~/.cache/rapm-cosim``), keyed by the source's hash; without a compiler, the Python loop runs.
``RAPM_COSIM_LOOP=python`` chooses the Python loop whatever the run.

Why: the Python loop costs the master about 14 us a step of its own (eight ctypes calls and the
loop), against 2.4 us for the FMUs of the all-native rose-ctc stepped by a C host
(``benchmarks/bench_c_host.py``); this loop adds about a tenth of the FMUs' own cost (instructions, benchmarks/callgrind_per_step.py).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rapm_cosim.common.compiler import c_compiler
from rapm_cosim.common.files import pid_temporary_prefix, remove_dead_temporaries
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


@functools.cache
def _library(folder: str) -> Any:
    """The loaded loop library (compiled into ``folder`` first if it is not there), or None."""
    source = SOURCE.read_bytes()
    key = hashlib.sha256(source + " ".join(CFLAGS).encode() + sys.platform.encode()).hexdigest()[:16]
    target = Path(folder) / f"c_loop-{key}.so"
    if not target.is_file():
        cc = c_compiler()
        if cc is None:
            log.debug("no C compiler ($CC, cc, gcc, clang): the master steps in Python")
            return None
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            remove_dead_temporaries(target.parent, target.stem)  # of a compile killed by SIGKILL
            fd, tmp = tempfile.mkstemp(prefix=pid_temporary_prefix(target.stem), suffix=".so", dir=target.parent)
            os.close(fd)
            try:
                done = subprocess.run([*cc, *CFLAGS, str(SOURCE), "-o", tmp], capture_output=True, text=True,
                                      timeout=120, check=False)
                if done.returncode != 0:
                    log.warning("compiling the master's C loop failed (%s): the master steps in Python",
                                done.stderr.strip()[-500:])
                    return None
                os.replace(tmp, target)  # atomic: a concurrent run sees the whole library or none
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
        except (OSError, subprocess.SubprocessError) as exc:
            log.warning("the master's C loop could not be built in %s (%s): the master steps in Python",
                        target.parent, exc)
            return None
    try:
        lib = ctypes.CDLL(str(target))
    except OSError as exc:
        log.warning("the master's C loop %s does not load (%s): the master steps in Python", target, exc)
        return None
    fn = lib.rapm_cosim_loop
    fn.restype = ctypes.c_long
    fn.argtypes = [ctypes.POINTER(_Component), ctypes.c_long, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                   ctypes.c_long, ctypes.c_long, _c_double_p, ctypes.c_long, _c_double_p, _c_long_p,
                   ctypes.c_long, ctypes.POINTER(_Failure)]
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

    def steps(self, gauss_seidel: bool, t0: float, h: float, k0: int, k1: int,
              values: list[Any]) -> tuple[np.ndarray, tuple[int, int, str, int] | None, list[float]]:
        """Steps k0 .. k1 - 1 from ``values`` (updated in place): the rows of the completed
        steps (a view of the loop's buffer, valid until the next call), the failure (step,
        position in the order, function, status) or None, and the row of the failed step as
        far as it was made."""
        n = self.n_values
        self._values[:n] = values
        done = self._fn(self._comps, len(self.order), 1 if gauss_seidel else 0, t0, h, k0, k1, self._values, n,
                        self._rows, self._after, self._n_after, ctypes.byref(self._failure))
        values[:] = self._values[:n]
        w = self._width
        rows = self._block[:done]
        f = self._failure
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
