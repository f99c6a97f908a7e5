"""Make a pythonfmu FMU run in any host: put a C loader in front of pythonfmu's export library.

pythonfmu 0.7.0's ``binaries/linux64/<modelIdentifier>.so`` (a copy of its
``libpythonfmu-export.so``) has two defects that this module works around after the build:

* it leaves the Python C API unresolved (no ``DT_NEEDED`` on libpython), so it loads only
  into a process that already has libpython: a C host (Ecos, the tests' C host) that
  dlopens it crashes at the first call into Python;
* at process exit it uses freed memory. ``PySlaveInstance.cpp`` keeps the interpreter
  guard in a namespace-scope ``std::shared_ptr<PyState> pyState`` and resets it from
  ``finalizePythonInterpreter()``, an ELF destructor (``__attribute__((destructor))``).
  At ``exit()`` glibc first runs the ``__cxa_atexit`` handlers, among them the C++ static
  destructor of ``pyState`` (it deletes the ``PyState`` control block, 128 bytes, but
  leaves the pointer in place), and only then ``_dl_fini``, which runs the ELF destructor:
  ``pyState = nullptr`` releases the same control block a second time (a read and a
  write in freed memory, then possibly a second ``delete``), which corrupts the heap:
  ``free(): corrupted unsorted chunks`` or ``corrupted double-linked list`` (SIGABRT),
  at random, once per loaded pythonfmu binary.

:func:`install_python_loader` rewrites a built .fmu in place: pythonfmu's library is
kept as ``binaries/linux64/<modelIdentifier>.pythonfmu.so`` and the loader
(``fmu_src/loader/pythonfmu_loader.c``, compiled here with the system C compiler against
fmpy's FMI 2.0 headers) becomes ``binaries/linux64/<modelIdentifier>.so``. The loader

* at the first ``fmi2Instantiate`` in a process without Python, dlopens libpython
  (``RTLD_GLOBAL``) and starts the interpreter recorded here (the Python running the
  build: ``sys.executable``, a venv's ``bin/python``, so its ``pyvenv.cfg`` and
  site-packages, numpy and scipy, are used), then releases the GIL; the environment
  variable :data:`ENV_PYTHON` (``RAPM_COSIM_PYTHON``, a python executable) overrides the
  recorded one, and :data:`ENV_LIBPYTHON` (``RAPM_COSIM_LIBPYTHON``) its libpython, which is
  otherwise asked from that python; when neither exists (the FMU copied to another
  machine, its build venv deleted) the first ``python3`` on ``PATH`` of a supported version
  (:data:`SUPPORTED_PYTHON`) that imports numpy is used (probed with :data:`PATH_PROBE` in a
  subprocess before it is started; relative ``PATH`` entries such as ``.`` are ignored, and a
  probe or libpython query that does not answer within 10 s, ``PROBE_TIMEOUT_S`` of the
  loader, is killed with its process group and counts as not working); the FMU log says which
  one runs and what was tried before it, as a warning when a candidate before it did not fit
  (each one named with why); the start is serialised across every FMU of the
  process (under stderr's stdio lock, the one lock all shared objects share);
* makes ``fmi2Instantiate`` return NULL, after logging through the host's logger what is
  missing and how to set :data:`ENV_PYTHON`, when that interpreter, its libpython or numpy
  is missing (never a crash);
* forwards every FMI 2.0 function to pythonfmu's library unchanged (pythonfmu takes the
  GIL with ``PyGILState_Ensure`` in every call, instance destruction included, so any
  host thread may call);
* registers, right after loading pythonfmu's library, an ``atexit`` handler that calls
  its ``finalizePythonInterpreter()``: handlers run in reverse order of registration, so
  this one runs before pythonfmu's static destructors, resets ``pyState`` while it is
  alive, and the later ELF destructor finds a null pointer. An interpreter the loader
  started is left alive at exit on purpose (finalising it would run Python finalizers
  over the slaves whose references pythonfmu over-releases, see :mod:`rapm_cosim.slave`).

The FMI 3.0 builds (pythonfmu3 0.3.4, ``rapm-cosim build --fmi-version 3``) get the same
loader for FMI 3.0 (``fmu_src/loader/pythonfmu3_loader.c``, which includes the FMI 2.0 source for
everything but the FMI functions) in front of ``binaries/x86_64-linux/<modelIdentifier>.so``:
pythonfmu3's library is a fork of pythonfmu's with the same two defects
(``install_python_loader(..., fmi_version=3)``).

In a process that already runs Python, nothing else changes: the same library does the
same calls (one indirect call more per FMI call).

Where it was built is written to ``resources/python_env.json`` too, for people (the
loader has the values compiled in). Only Linux is handled (the other platforms'
binaries stay pythonfmu's). Without a C compiler the build fails with
:class:`LoaderBuildError` naming what is missing (no silent fallback: an FMU that crashes
C hosts would be shipped otherwise).
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from rapm_cosim.build.sources import c_compiler, slave_dir
from rapm_cosim.common.errors import RapmError

__all__ = ["ENV_LIBPYTHON", "ENV_PYTHON", "LoaderBuildError", "install_python_loader", "python_env",
           "restore_pythonfmu_binary"]

#: a python executable whose interpreter the FMUs start in a host without Python
ENV_PYTHON = "RAPM_COSIM_PYTHON"
#: that python's libpython (optional: asked from it with :data:`LIBPYTHON_QUERY` otherwise)
ENV_LIBPYTHON = "RAPM_COSIM_LIBPYTHON"
PLATFORM_DIR = "binaries/linux64"
#: the FMI 3.0 platform folder (pythonfmu3's binary)
PLATFORM_DIR3 = "binaries/x86_64-linux"
#: suffix of pythonfmu's export library kept beside the loader
REAL_SUFFIX = ".pythonfmu.so"
ENV_FILE = "resources/python_env.json"
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c11", "-fvisibility=default", "-Wall", "-Wextra",
          "-Wno-unused-parameter")
#: Python code printing the path of the running Python's shared libpython (exit status 1
#: when there is none); run at build time and by the loader for :data:`ENV_PYTHON`
LIBPYTHON_QUERY = (
    "import os,sys,sysconfig\n"
    "v=sysconfig.get_config_var\n"
    "ver=v('LDVERSION') or v('VERSION') or '%d.%d'%sys.version_info[:2]\n"
    "names=[v('INSTSONAME'),v('LDLIBRARY'),'libpython%s.so.1.0'%ver,'libpython%s.so'%ver]\n"
    "dirs=[v('LIBDIR'),v('LIBPL'),os.path.join(sys.base_prefix,'lib')]\n"
    "m=v('MULTIARCH')\n"
    "dirs+=[os.path.join(d,m) for d in dirs if d and m]\n"
    "found=[os.path.join(d,n) for d in dirs if d for n in names if n and n.endswith(('.so','.so.1.0'))"
    " and os.path.isfile(os.path.join(d,n))]\n"
    "print(found[0]) if found else sys.exit(1)\n"
)

#: the Python versions the loader starts (PyStatus's layout is known from 3.8 to 3.13; the
#: bundled code needs 3.10+), as (major, minor) bounds
SUPPORTED_PYTHON = ((3, 10), (3, 13))
#: Python code probing a python3 found on PATH: prints sys.executable, the version and the
#: libpython; exit status 3: unsupported version, 4: numpy does not import (its message on
#: the third line), 1: no shared libpython
PATH_PROBE = (
    "import sys\n"
    "print(sys.executable)\n"
    "print('%d.%d'%sys.version_info[:2])\n"
    f"{SUPPORTED_PYTHON[0]!r}<=sys.version_info[:2]<={SUPPORTED_PYTHON[1]!r} or sys.exit(3)\n"
    "try:\n"
    " import numpy\n"
    "except BaseException as e:\n"
    " print(str(e).replace(chr(10),' ')); sys.exit(4)\n"
    + LIBPYTHON_QUERY
)


def supported_python_words() -> str:
    """The supported versions in words (``3.10 to 3.13``), as the loader's messages say them."""
    (a, b), (c, d) = SUPPORTED_PYTHON
    return f"{a}.{b} to {c}.{d}"


class LoaderBuildError(RapmError, RuntimeError):
    """Installing the loader into an FMU failed; the message names the FMU and the cause."""


def _c_string(text: str) -> str:
    out = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{out}"'


@functools.lru_cache(maxsize=4)
def _libpython(executable: str) -> str:
    proc = subprocess.run([executable, "-I", "-c", LIBPYTHON_QUERY], capture_output=True, text=True,
                          check=False, timeout=60)
    return proc.stdout.strip() if proc.returncode == 0 else ""


def python_env(executable: str | None = None) -> dict[str, str]:
    """What the loader records of ``executable`` (default: the running Python):
    executable, libpython (empty when it has no shared libpython), version, prefix."""
    exe = executable or sys.executable
    if not exe:
        raise LoaderBuildError("sys.executable is empty: cannot record which Python the FMUs need")
    if exe == sys.executable:
        version, prefix = f"{sys.version_info[0]}.{sys.version_info[1]}", sys.prefix
    else:
        version = prefix = ""
    return {"executable": exe, "libpython": _libpython(exe), "version": version, "prefix": prefix}


def fmi_headers() -> Path:
    """fmpy's FMI 2.0 headers directory (found without importing fmpy)."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or not spec.submodule_search_locations:
        raise LoaderBuildError("fmpy is not installed: its FMI 2.0 headers (fmpy/c-code) are needed to "
                               "compile the Python loader")
    d = Path(next(iter(spec.submodule_search_locations))) / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise LoaderBuildError(f"fmpy's FMI 2.0 headers not found (no {d / 'fmi2Functions.h'})")
    return d


def _compiler() -> list[str]:
    found = c_compiler()
    if found:
        return found
    raise LoaderBuildError("no C compiler found (looked for $CC, cc, gcc, clang on PATH): the Python FMUs "
                           "need one to compile their loader (fmu_src/loader/pythonfmu_loader.c); install "
                           "one, e.g. apt-get install gcc, or set CC")


def loader_source(fmi_version: int = 2) -> Path:
    """The C source of the loader (``fmu_src/loader/pythonfmu_loader.c``; FMI 3.0:
    ``pythonfmu3_loader.c``)."""
    return slave_dir() / "loader" / ("pythonfmu3_loader.c" if fmi_version == 3 else "pythonfmu_loader.c")


def compile_loader(model_identifier: str, output: Path, env: dict[str, str], fmi_version: int = 2) -> list[str]:
    """Compile the loader for ``model_identifier`` into ``output``; returns the command."""
    source = loader_source(fmi_version)
    if not source.is_file():
        raise LoaderBuildError(f"{source} not found: reinstall rapm-cosim")
    config = output.parent / "python_loader_config.h"
    config.write_text("\n".join([
        "/* generated by rapm_cosim.build.python_loader: the Python this FMU was built with */",
        f"#define RAPM_MODEL_IDENTIFIER {_c_string(model_identifier)}",
        f"#define RAPM_REAL_LIBRARY {_c_string(model_identifier + REAL_SUFFIX)}",
        f"#define RAPM_PY_EXECUTABLE {_c_string(env['executable'])}",
        f"#define RAPM_PY_LIBRARY {_c_string(env['libpython'])}",
        f"#define RAPM_PY_VERSION {_c_string(env['version'])}",
        f"#define RAPM_LIBPYTHON_QUERY {_c_string(LIBPYTHON_QUERY)}",
        f"#define RAPM_PATH_PROBE {_c_string(PATH_PROBE)}",
        f"#define RAPM_PY_SUPPORTED {_c_string(supported_python_words())}",
        ""]), encoding="utf-8")
    cmd = [*_compiler(), *CFLAGS, f"-I{fmi_headers()}", f'-DRAPM_LOADER_CONFIG="{config}"',
           str(source), "-o", str(output), "-ldl", "-pthread"]
    pretty = " ".join(shlex.quote(c) for c in cmd)
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise LoaderBuildError(f"cannot run the C compiler: {pretty}: {exc}") from exc
    if proc.returncode != 0 or not output.is_file():
        raise LoaderBuildError(f"compiling the Python loader failed (exit {proc.returncode}): {pretty}\n"
                               f"compiler stderr:\n{proc.stderr.strip() or '(empty)'}")
    return cmd


def _rewrite(fmu_path: Path, replace: dict[str, bytes], drop: tuple[str, ...] = ()) -> None:
    tmp = fmu_path.with_name(fmu_path.name + ".part")
    with zipfile.ZipFile(fmu_path) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename in replace or info.filename in drop:
                continue
            dst.writestr(info, src.read(info.filename))
        for name, data in replace.items():
            zi = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = 0o755 << 16 if name.endswith(".so") else 0o644 << 16
            dst.writestr(zi, data)
    os.replace(tmp, fmu_path)


def install_python_loader(fmu_path: Path, model_identifier: str, executable: str | None = None,
                          fmi_version: int = 2) -> None:
    """Put the loader in front of pythonfmu's Linux binary of ``fmu_path`` (in place); FMI 3.0
    (``fmi_version=3``): in front of pythonfmu3's.

    ``executable`` is the Python the FMU starts in a host without Python (default: the one
    running this build). Installing twice replaces the loader and keeps pythonfmu's original.
    Raises :class:`LoaderBuildError` when the FMU has no pythonfmu Linux binary, when no C
    compiler is found or when compiling fails.
    """
    if platform.system() != "Linux":
        return
    fmu_path = Path(fmu_path)
    platform_dir = PLATFORM_DIR3 if fmi_version == 3 else PLATFORM_DIR
    binary = f"{platform_dir}/{model_identifier}.so"
    kept = f"{platform_dir}/{model_identifier}{REAL_SUFFIX}"
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
        source = kept if kept in names else binary
        if source not in names:
            raise LoaderBuildError(f"{fmu_path}: no {binary} (not a pythonfmu FMU for Linux)")
        original = zf.read(source)
    if b"finalizePythonInterpreter" not in original:
        raise LoaderBuildError(f"{fmu_path}: {source} is not pythonfmu's export library")
    env = python_env(executable)
    with tempfile.TemporaryDirectory(prefix="rapm-loader-") as tmp:
        out = Path(tmp) / f"{model_identifier}.so"
        compile_loader(model_identifier, out, env, fmi_version)
        loader = out.read_bytes()
    record = {**env, "env_override": ENV_PYTHON, "libpython_override": ENV_LIBPYTHON,
              "loader": binary, "pythonfmu_library": kept,
              "note": "written for inspection; the loader has these values compiled in"}
    _rewrite(fmu_path, {binary: loader, kept: original,
                        ENV_FILE: (json.dumps(record, indent=2) + "\n").encode("utf-8")})


def restore_pythonfmu_binary(fmu_path: Path, model_identifier: str, fmi_version: int = 2) -> None:
    """Undo :func:`install_python_loader` in place: pythonfmu's (FMI 3.0: pythonfmu3's) library
    back as the binary."""
    fmu_path = Path(fmu_path)
    platform_dir = PLATFORM_DIR3 if fmi_version == 3 else PLATFORM_DIR
    binary = f"{platform_dir}/{model_identifier}.so"
    kept = f"{platform_dir}/{model_identifier}{REAL_SUFFIX}"
    with zipfile.ZipFile(fmu_path) as zf:
        if kept not in zf.namelist():
            raise LoaderBuildError(f"{fmu_path}: no {kept} (the loader is not installed)")
        original = zf.read(kept)
    _rewrite(fmu_path, {binary: original}, drop=(kept, ENV_FILE))
