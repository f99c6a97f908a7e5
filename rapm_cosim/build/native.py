"""Build the native (C) FMUs (``RapmPlantNative``, ``RoseTrajectoryNative``, ``CtcControllerNative``,
``RafsmscControllerNative``) and the model-exchange
test fixture.

``RoseTrajectoryNative`` is ``RoseTrajectory`` in C (``fmu_src/native/rose_trajectory_native.c``),
built the same way from :data:`rapm_cosim.fmu.interface.TRAJECTORY`.

``RapmPlantNative`` is ``RapmPlant`` (:class:`rapm_cosim.fmu.components.PlantComponent`)
written in C against the FMI 2.0 headers that fmpy ships (``fmpy/c-code``), compiled
with the system C compiler into ``binaries/<platform>/RapmPlantNative.so``: no
Python at run time. Its ports, parameters, units, defaults, output dependencies and
default experiment are those of :data:`rapm_cosim.fmu.interface.PLANT`, the one
source of truth: at build time this module generates from it

* ``rapm_plant_native_vars.h``: the value-reference table (``VR_<name>``, names,
  types, causalities, start values as exact hexadecimal doubles), the GUID and
  ``DEFAULT_MIN_SIN``, included by ``fmu_src/native/rapm_plant_native.c``
  (:mod:`rapm_cosim.build.native_headers`);
* ``modelDescription.xml`` with the same value references, from the one generator
  (:mod:`rapm_cosim.build.native_descriptions`, serialised for FMI 2.0: Outputs
  with their dependencies, InitialUnknowns, units and UnitDefinitions, DefaultExperiment).

The GUID is derived from the generated header and the C source (a uuid5), so it is
new whenever the interface or the code changes and the same for identical builds.
The FMU also carries its C sources under ``sources/``: its own ``.c``, the FMI 2.0 glue every
native FMU shares (``native_fmi2.c``, ``native_fmi2.h``: state machine, logging, Get/Set, FMU
state, serialization; the FMU's ``.c`` defines the table ``NATIVE_FMU`` of hooks it calls), the
manipulator model of the plant and the controllers (``rapm_model.h``) and the generated headers;
its two ``.c`` files are listed in ``SourceFiles``.

``build_model_exchange_fixture`` compiles ``tests/fixtures/native_me`` (x' = -x, one
state, one output) into a model-exchange-only FMU for the tests of what the master
does with one.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from rapm_cosim.build.errors import NativeBuildError
from rapm_cosim.build.native_descriptions import model_description
from rapm_cosim.build.native_headers import (
    FUZZY_HEADER,
    HEADER_NAME,
    MODEL_NAME,
    _c_string,
    generate_fuzzy_header,
    generate_header,
)
from rapm_cosim.build.sources import c_compiler, slave_dir
from rapm_cosim.common.atomic import apply_umask
from rapm_cosim.fmu.interface import CTC, PLANT, RAFSMSC, TRAJECTORY, FmuInterface


@dataclass(frozen=True)
class NativeTwin:
    """A native FMU: its model name, the interface it shares with its Python FMU, its C
    source in ``fmu_src/native/`` and the generated header that source includes;
    ``fuzzy_table``: it also includes the fuzzy surface generated from the shipped table
    (:data:`FUZZY_HEADER`, :func:`generate_fuzzy_header`)."""

    model_name: str
    interface: FmuInterface
    source: str
    header: str
    fuzzy_table: bool = False
    #: the twin holds the manipulator model (includes :data:`MODEL_HEADER`)
    model: bool = True

    @property
    def shared_files(self) -> tuple[str, ...]:
        """The shared files of ``fmu_src/native/`` this twin is built from and ships: the FMI
        glue (:data:`GLUE_SOURCES`, :data:`GLUE_HEADER`) and, with a model, :data:`MODEL_HEADER`."""
        return (*GLUE_SOURCES, GLUE_HEADER, *((MODEL_HEADER,) if self.model else ()))

    @property
    def c_sources(self) -> tuple[str, ...]:
        """The C files compiled into the binary and declared in ``SourceFiles``: its own first."""
        return (self.source, *GLUE_SOURCES)


#: every native twin, by model name
TWINS: dict[str, NativeTwin] = {t.model_name: t for t in (
    NativeTwin(MODEL_NAME, PLANT, "rapm_plant_native.c", HEADER_NAME),
    NativeTwin("RoseTrajectoryNative", TRAJECTORY, "rose_trajectory_native.c", "rose_trajectory_native_vars.h",
               model=False),
    NativeTwin("CtcControllerNative", CTC, "ctc_controller_native.c", "ctc_controller_native_vars.h"),
    NativeTwin("RafsmscControllerNative", RAFSMSC, "rafsmsc_controller_native.c", "rafsmsc_controller_native_vars.h",
               fuzzy_table=True),
)}
#: the FMI 2.0 glue every native FMU is built with (``fmu_src/native/``): its C source and header
GLUE_SOURCES = ("native_fmi2.c",)
GLUE_HEADER = "native_fmi2.h"
#: the manipulator model (static inline functions) of the plant and the controllers
MODEL_HEADER = "rapm_model.h"
#: compiler flags (besides -I and -o); -ffp-contract=off keeps the compiler from fusing
#: a * b + c into one rounding (fma), which would break bit-equality with the Python plant
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra")

__all__ = ["FUZZY_HEADER", "NativeBuildError", "NativeTwin", "TWINS", "build_model_exchange_fixture", "build_native",
           "build_native_plant", "fmi_headers", "generate_fuzzy_header", "generate_header", "MODEL_NAME"]


# ------------------------------------------------------------------------------ tools

def fmi_headers() -> Path:
    """The directory of the FMI 2.0 headers shipped with fmpy (``fmi2Functions.h`` ...)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise NativeBuildError(d, [f"fmpy's FMI 2.0 headers not found (no {d / 'fmi2Functions.h'})"])
    return d


def _platform() -> tuple[str, str]:
    """(FMI 2.0 binaries folder, shared library suffix) of this machine."""
    system = platform.system()
    bits64 = platform.architecture()[0] == "64bit"
    if system == "Linux":
        return ("linux64" if bits64 else "linux32"), ".so"
    if system == "Darwin":
        return "darwin64", ".dylib"
    if system == "Windows":
        return ("win64" if bits64 else "win32"), ".dll"
    raise NativeBuildError(system, [f"no FMI 2.0 platform name for {system}"])


def _compiler() -> list[str]:
    found = c_compiler()
    if found:
        return found
    raise NativeBuildError("cc", ["no C compiler found (looked for $CC, cc, gcc, clang on PATH): install one, "
                                  "e.g. apt-get install gcc, or set CC"])


def compile_shared(sources: list[Path], output: Path, include_dirs: list[Path],
                   defines: dict[str, str] | None = None) -> list[str]:
    """Compile ``sources`` into the shared library ``output``; returns the command run.

    Raises :class:`NativeBuildError` naming the command, with the compiler's stderr, when
    the compiler is missing or fails.
    """
    cmd = [*_compiler(), *CFLAGS]
    for d in include_dirs:
        cmd.append(f"-I{d}")
    for k, v in (defines or {}).items():
        cmd.append(f"-D{k}={v}")
    cmd += [str(s) for s in sources]
    cmd += ["-o", str(output), "-lm"]
    pretty = " ".join(shlex.quote(c) for c in cmd)
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise NativeBuildError(output.name, [f"cannot run the C compiler: {pretty}: {exc}"]) from exc
    if proc.returncode != 0 or not output.is_file():
        raise NativeBuildError(output.name, [f"compilation failed (exit {proc.returncode}): {pretty}",
                                             "compiler stderr:\n" + (proc.stderr.strip() or "(empty)")])
    return cmd


def _guid(header_without_guid: str, source: bytes, model_name: str = MODEL_NAME) -> str:
    digest = hashlib.sha256(header_without_guid.encode() + b"\0" + source).hexdigest()
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"rapm-cosim:{model_name}:{digest}")) + "}"


def _zip(fmu: Path, members: dict[str, bytes | Path]) -> None:
    tmp = fmu.with_suffix(".fmu.part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            if isinstance(data, Path):
                zf.write(data, name)
            else:
                zf.writestr(name, data)
    os.replace(tmp, fmu)
    apply_umask(fmu)


def _validate(fmu: Path) -> None:
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    if problems:
        fmu.unlink(missing_ok=True)
        raise NativeBuildError(fmu, problems)


# ---------------------------------------------------------------------------- builders

def native_source(model_name: str = MODEL_NAME) -> Path:
    """The C source of a native twin (default: the plant)."""
    return slave_dir() / "native" / TWINS[model_name].source


def build_native_plant(out_dir: Path | str, source: Path | str | None = None, validate: bool = True) -> Path:
    """Build ``out_dir/RapmPlantNative.fmu`` (:func:`build_native`)."""
    return build_native(MODEL_NAME, out_dir, source, validate)


def build_native(model_name: str, out_dir: Path | str, source: Path | str | None = None,
                 validate: bool = True, fuzzy_table: Path | str | None = None) -> Path:
    """Build ``out_dir/<model_name>.fmu`` from its C source in ``fmu_src/native/``; returns its path.

    Generates the value-reference header and the modelDescription from the twin's interface
    (:data:`TWINS`: that of its Python FMU), compiles with the system C compiler
    (``$CC``, else ``cc``/``gcc``/``clang``) against fmpy's FMI 2.0 headers, zips the FMU
    with its sources (``sources/``, declared in ``SourceFiles``) and checks it with
    ``fmpy.validation.validate_fmu``. Raises :class:`NativeBuildError` (with the compiler
    command and its stderr) on failure. A twin with a fuzzy surface also gets the header
    generated from ``fuzzy_table`` (default: the shipped table; a stale one is refused,
    :func:`generate_fuzzy_header`). The shared files (:attr:`NativeTwin.shared_files`) are
    taken beside ``source`` when they are there, else from ``fmu_src/native/``.
    """
    twin = TWINS[model_name]
    iface = twin.interface
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    source = native_source(model_name) if source is None else Path(source)
    if not source.is_file():
        raise NativeBuildError(source, [f"C source {source} not found: reinstall rapm-cosim"])
    src_bytes = source.read_bytes()
    shared: dict[str, bytes] = {}
    for name in twin.shared_files:
        path = source.parent / name if (source.parent / name).is_file() else native_source(model_name).parent / name
        if not path.is_file():
            raise NativeBuildError(path, [f"C source {path} not found: reinstall rapm-cosim"])
        shared[name] = path.read_bytes()
    extra: dict[str, str] = {}
    expected = None
    if twin.fuzzy_table:
        from rapm_cosim.control.fuzzy.rules import surface_fingerprint

        extra[FUZZY_HEADER], _table_fp = generate_fuzzy_header(fuzzy_table)
        expected = surface_fingerprint()
    bare = generate_header(iface, model_name=model_name, header_name=twin.header, fuzzy_fingerprint=expected)
    guid = _guid(bare + "".join(extra.values()), src_bytes + b"".join(shared[n] for n in sorted(shared)), model_name)
    header = generate_header(iface, guid, model_name, twin.header, fuzzy_fingerprint=expected)
    folder, suffix = _platform()
    fmu = out / f"{model_name}.fmu"
    with tempfile.TemporaryDirectory(prefix="rapm_native_") as tmp:
        work = Path(tmp)
        (work / twin.header).write_text(header)
        for name, text in extra.items():
            (work / name).write_text(text)
        for name, data in shared.items():
            (work / name).write_bytes(data)
        (work / source.name).write_bytes(src_bytes)
        c_sources = [source.name, *twin.c_sources[1:]]  # its own (as named), then the glue
        lib = work / f"{model_name}{suffix}"
        compile_shared([work / name for name in c_sources], lib, [work, fmi_headers()])
        xml = model_description(iface, guid, model_name, c_sources)
        _zip(fmu, {"modelDescription.xml": xml, f"binaries/{folder}/{lib.name}": lib,
                   f"sources/{source.name}": src_bytes, f"sources/{twin.header}": header.encode(),
                   **{f"sources/{name}": text.encode() for name, text in extra.items()},
                   **{f"sources/{name}": data for name, data in shared.items()}})
    if validate:
        _validate(fmu)
    return fmu


def build_model_exchange_fixture(out_dir: Path | str, src_dir: Path | str) -> Path:
    """Build the model-exchange-only test FMU of ``src_dir`` (the checkout's
    ``tests/fixtures/native_me``, x' = -x; a wheel has no tests) into
    ``out_dir/<modelIdentifier>.fmu``; returns its path (:func:`build_native_fixture`)."""
    return build_native_fixture(out_dir, src_dir, "ModelExchange")


def build_native_fixture(out_dir: Path | str, src_dir: Path | str, interface: str, validate: bool = True) -> Path:
    """Build a hand-written C test FMU (``src_dir``: its ``modelDescription.xml`` and ``*.c``)
    that declares ``interface`` (``ModelExchange`` or ``CoSimulation``) only, into
    ``out_dir/<modelIdentifier>.fmu``; returns its path. The GUID and model identifier are
    read from the modelDescription.xml and passed to the C code (``FIXTURE_GUID``,
    ``FIXTURE_IDENTIFIER``). ``validate=False``: no ``fmpy.validate_fmu`` (a fixture that
    reproduces a tool's invalid modelDescription)."""
    src_dir = Path(src_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path = src_dir / "modelDescription.xml"
    root = ET.parse(md_path).getroot()
    other = {"ModelExchange": "CoSimulation", "CoSimulation": "ModelExchange"}[interface]
    element = root.find(interface)
    if element is None or root.find(other) is not None:
        raise NativeBuildError(md_path, [f"the fixture must declare {interface} only"])
    ident = str(element.get("modelIdentifier"))
    guid = str(root.get("guid"))
    sources = sorted(src_dir.glob("*.c"))
    folder, suffix = _platform()
    fmu = out / f"{ident}.fmu"
    with tempfile.TemporaryDirectory(prefix="rapm_fixture_") as tmp:
        lib = Path(tmp) / f"{ident}{suffix}"
        compile_shared(sources, lib, [src_dir, fmi_headers()],
                       defines={"FIXTURE_GUID": _c_string(guid), "FIXTURE_IDENTIFIER": _c_string(ident)})
        members: dict[str, bytes | Path] = {"modelDescription.xml": md_path.read_bytes(),
                                            f"binaries/{folder}/{lib.name}": lib}
        for s in sources:
            members[f"sources/{s.name}"] = s
        _zip(fmu, members)
    if validate:
        _validate(fmu)
    return fmu


# ------------------------------------------------------------- FMI 3.0 builds

__all__ += ["build_all_native_fmi3", "build_native_fmi3", "build_native_fmu"]


def build_native_fmi3(model_name: str, out_dir: Path | str, source: Path | str | None = None,
                      validate: bool = True) -> Path:
    """Build ``out_dir/<model_name>-fmi3.fmu``, the FMI 3.0 co-simulation build of the native
    twin ``model_name`` (:data:`TWINS`) from its C source in
    ``fmu_src/native/`` (or ``source``) and the adapter; returns its path.

    Compiled with the build's C compiler and flags (:func:`compile_shared`)
    against fmpy's FMI headers into ``binaries/<platform tuple>/<model_name><suffix>`` and
    checked with ``fmpy.validation.validate_fmu`` (the FMI 3.0 schemas of the modelDescription
    and the buildDescription); the files are those of :mod:`rapm_cosim.build.native_fmi3`. The C
    sources are those of the FMI 2.0 build (:func:`build_native`, made first: the source and the
    headers generated for it, so whatever that build generates comes along) and the
    instantiation token is its GUID (the FMU state and its serialization are the same too).
    Raises :class:`NativeBuildError`.
    """
    import fmpy

    from rapm_cosim.build.native_descriptions import fmi3_model_description
    from rapm_cosim.build.native_fmi3 import (
        ADAPTER,
        adapter_source,
        build_description,
        fmi3_file_name,
        fmi3_unit,
        time_value_reference,
    )

    if model_name not in TWINS:
        raise NativeBuildError(model_name, [f"no native twin {model_name!r} (native twins: {', '.join(TWINS)})"])
    iface = TWINS[model_name].interface
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    adapter = adapter_source()
    if not adapter.is_file():
        raise NativeBuildError(adapter, [f"C source {adapter} not found: reinstall rapm-cosim"])
    _folder, suffix = _platform()
    fmu = out / fmi3_file_name(model_name)
    unit_name = f"{model_name}_fmi3.c"
    with tempfile.TemporaryDirectory(prefix="rapm_native3_") as tmp:
        work = Path(tmp)
        # the FMI 2.0 build's sources exactly (the C source, the generated headers), its GUID
        fmi2 = build_native(model_name, work / "fmi2", source, validate=False)
        with zipfile.ZipFile(fmi2) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
            files = {n[len("sources/"):]: zf.read(n) for n in zf.namelist()
                     if n.startswith("sources/") and not n.endswith("/") and "/" not in n[len("sources/"):]}
        token = str(root.get("guid"))
        declared = [str(f.get("name")) for f in root.findall("./CoSimulation/SourceFiles/File")]
        files[ADAPTER] = adapter.read_bytes()
        files[unit_name] = fmi3_unit(model_name, time_value_reference(iface), declared).encode()
        for name, data in files.items():
            (work / name).write_bytes(data)
        lib = work / f"{model_name}{suffix}"
        compile_shared([work / unit_name], lib, [work, fmi_headers()])
        members: dict[str, bytes | Path] = {
            "modelDescription.xml": fmi3_model_description(iface, token, model_name),
            f"binaries/{fmpy.platform_tuple}/{lib.name}": lib,
            "sources/buildDescription.xml": build_description(model_name, unit_name)}
        members.update({f"sources/{name}": data for name, data in files.items()})
        _zip(fmu, members)
    if validate:
        _validate(fmu)
    return fmu


def build_all_native_fmi3(out_dir: Path | str, models: list[str] | tuple[str, ...] | None = None) -> list[Path]:
    """Build the FMI 3.0 builds of the native twins ``models`` (default: every one of
    :data:`TWINS`) into ``out_dir`` (``<model>-fmi3.fmu``); returns their
    paths. The entry point of ``rapm-cosim build --fmi-version 3`` for the native FMUs."""
    return [build_native_fmi3(name, out_dir) for name in (TWINS if models is None else models)]

def build_native_fmu(model_name: str, out_dir: Path | str, fmi_version: int = 2, source: Path | str | None = None,
                     validate: bool = True) -> Path:
    """Build the native twin ``model_name`` as an FMI ``fmi_version`` co-simulation FMU from its C
    source; returns its path: 2 gives ``out_dir/<model_name>.fmu`` (:func:`build_native`), 3
    ``out_dir/<model_name>-fmi3.fmu`` (:func:`build_native_fmi3`: the
    same source behind the FMI 3.0 adapter). Raises :class:`NativeBuildError` (an unknown
    version included)."""
    if fmi_version == 2:
        return build_native(model_name, out_dir, source, validate)
    if fmi_version == 3:
        return build_native_fmi3(model_name, out_dir, source, validate)
    raise NativeBuildError(model_name, [f"fmi_version {fmi_version!r}: the native FMUs are built for FMI 2 or 3"])
