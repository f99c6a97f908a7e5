"""Build the project's FMUs (what ``build_fmus.py`` and ``rapm-cosim build`` run).

Each Python FMU bundles the FMU-side packages of ``rapm_cosim`` (:data:`BUNDLED`: the
shared base, the model, the controllers and the FMU adapters) in its ``resources/``
folder, so it needs nothing of this repository at run time, only the third-party
packages (numpy, scipy; scikit-fuzzy is not imported at run time because the fuzzy
control surface is shipped precomputed). The modelDescription gets units, output
dependencies and a default experiment from :mod:`rapm_cosim.fmu.interface`, and
``canGetAndSetFMUstate`` / ``canSerializeFMUstate`` (the slaves save their complete
internal state).

The slave scripts are generated at build time from the one template of ``fmu_src/``
(:func:`rapm_cosim.build.sources.slave_script`), of a source checkout or of the copy that
travels in the installed distribution (``rapm_cosim/build/fmu_src``), so an installed
wheel can build FMUs too.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rapm_cosim.build.python_loader import install_python_loader
from rapm_cosim.build.pythonfmu_build import ALWAYS_EXCLUDED, Experiment, build_fmu
from rapm_cosim.build.sources import BUNDLE_PRELUDE, PACKAGE, SLAVES, slave_script
from rapm_cosim.common.atomic import apply_umask
from rapm_cosim.fmu.interface import INTERFACES

log = logging.getLogger(__name__)

#: native FMUs (C, compiled with the system C compiler by :mod:`rapm_cosim.build.native`)
NATIVE = ("RapmPlantNative", "RoseTrajectoryNative", "CtcControllerNative", "RafsmscControllerNative")
#: what a pythonfmu FMU needs of its host, appended to its modelDescription ``description``
#: (what ``fmpy info`` prints); the native plant needs nothing
#: (what the bundled code imports when it runs: numpy; scipy and scikit-fuzzy only build the
#: fuzzy table offline, which is bundled; tests/test_tool_fmus.py runs the FMUs in a host without them)
HOST_REQUIREMENTS = ("Python FMU (pythonfmu 0.7): needs a Python 3.10+ host environment with numpy "
                     "importable (pip install numpy); the rest is bundled in resources/. In a host without "
                     "Python it starts Python 3.10 to 3.13: RAPM_COSIM_PYTHON, else the Python that built it, "
                     "else the first python3 on PATH that imports numpy (its log says which)")
#: the FMI 3.0 builds' host requirements (the same loader, for FMI 3.0)
HOST_REQUIREMENTS3 = HOST_REQUIREMENTS.replace("(pythonfmu 0.7)", "(pythonfmu3 0.3.4, FMI 3.0)") + (
    "; it starts at time 0 only (pythonfmu3 drops fmi3EnterInitializationMode's startTime)")
#: what ``rapm-cosim build --fmi-version 3`` adds to each FMU's file name (``RapmPlant-fmi3.fmu``):
#: the FMI 3.0 builds sit beside the FMI 2.0 ones in one folder and never replace them
FMI3_SUFFIX = "-fmi3"
#: the FMI versions ``build_all`` builds
FMI_VERSIONS = (2, 3)
#: what of ``rapm_cosim`` goes into a Python FMU: the FMU-side layers, nothing else
BUNDLED = ("__init__.py", "common", "model", "control", "fmu")


@contextmanager
def staged_package() -> Iterator[Path]:
    """A temporary copy of ``rapm_cosim`` holding only :data:`BUNDLED`."""
    with tempfile.TemporaryDirectory(prefix="rapm_bundle_") as tmp:
        dest = Path(tmp) / PACKAGE.name
        dest.mkdir()
        for member in BUNDLED:
            src = PACKAGE / member
            if src.is_dir():
                shutil.copytree(src, dest / member, ignore=shutil.ignore_patterns(*ALWAYS_EXCLUDED))
            else:
                shutil.copy2(src, dest / member)
        yield dest


#: how long a build waits for a concurrent build of the same folder [s]
BUILD_WAIT = 600.0


def fmu_file_name(model: str, fmi_version: int = 2) -> str:
    """The file name of ``model``'s FMU as built for ``fmi_version`` (``RapmPlant.fmu``,
    ``RapmPlant-fmi3.fmu``)."""
    return f"{model}{FMI3_SUFFIX if fmi_version == 3 else ''}.fmu"


def default_models(fmi_version: int = 2) -> tuple[str, ...]:
    """What ``rapm-cosim build --fmi-version N`` builds: every FMU for FMI 2.0; for FMI 3.0 the
    Python FMUs, and the native ones once :mod:`rapm_cosim.build.native` builds them as FMI 3.0
    (:func:`_build_native3`)."""
    if fmi_version == 3:
        from rapm_cosim.build import native

        return (*SLAVES, *NATIVE) if hasattr(native, "build_native_fmu") else tuple(SLAVES)
    return (*SLAVES, *NATIVE)


def build_all(out_dir: Path | str = "fmus", models: tuple[str, ...] | None = None,
              wait: float | None = BUILD_WAIT, fmi_version: int = 2) -> dict[str, Path]:
    """Build the FMUs named in ``models`` (default :func:`default_models`) into ``out_dir`` as
    FMI ``fmi_version`` (2 or 3) co-simulation FMUs; returns model name -> .fmu path. The FMI 3.0
    builds are named ``<model>-fmi3.fmu`` (:func:`fmu_file_name`) and leave the FMI 2.0 ones alone.

    Atomic and concurrency-safe: ``out_dir`` is locked for the build (a concurrent build
    waits up to ``wait`` seconds, then :class:`~rapm_cosim.common.errors.BusyError` names
    the holder), each FMU is built in a temporary folder inside ``out_dir`` and moved into
    place with ``os.replace`` once complete, so a reader never sees a half-written ``.fmu``
    and an interrupted or failed build leaves the previous FMUs as they were. Each FMU built
    is logged (``rapm_cosim.build.fmus``, INFO).
    """
    from rapm_cosim.common.errors import ParameterError
    from rapm_cosim.common.locks import DirLock

    if fmi_version not in FMI_VERSIONS:
        raise ParameterError("fmi_version", fmi_version, " or ".join(map(str, FMI_VERSIONS)))
    models = default_models(fmi_version) if models is None else tuple(models)
    unknown = [m for m in models if m not in SLAVES and m not in NATIVE]
    if unknown:
        raise ParameterError("models", ", ".join(unknown), f"FMUs this project builds: {', '.join((*SLAVES, *NATIVE))}")
    out = _checked_dir(out_dir)
    with DirLock(out, "build", wait=wait):
        return _build_locked(out, models, fmi_version=fmi_version)


def _checked_dir(out_dir: Path | str) -> Path:
    from rapm_cosim.common.errors import ANOTHER_OUT, Message, RefusedError

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise RefusedError(Message(f"{out}: exists and is not a directory; choose ", ANOTHER_OUT))
    return out


def _build_native3(name: str, stage: Path) -> Path:
    """[fmi3-native] THE place where the native FMUs are built as FMI 3.0: by
    ``rapm_cosim.build.native.build_native_fmu(name, out_dir, fmi_version=3)``, written by the
    FMI 3.0 native work; until it is there this refuses (and :func:`default_models` leaves the
    native FMUs out of an FMI 3.0 build)."""
    from rapm_cosim.build import native

    build = getattr(native, "build_native_fmu", None)
    if build is None:
        raise native.NativeBuildError(name, ["no FMI 3.0 build of the native FMUs in this version "
                                             "(rapm_cosim.build.native.build_native_fmu is missing)"])
    return Path(build(name, stage, fmi_version=3))


def _build_python(name: str, stage: Path, fmi_version: int = 2) -> Path:
    """The Python FMU ``name`` from its slave script (generated, :func:`slave_script`) and
    interface: FMI 2.0 (pythonfmu) or FMI 3.0 (pythonfmu3, whose units come from the slave's
    variables), with the C loader that runs it in hosts without Python and exits cleanly."""
    iface = INTERFACES[name]
    start, stop, step = iface.default_experiment
    deps = {o: list(d) for o, d in iface.dependencies.items()}
    experiment = Experiment(start_time=start, stop_time=stop, step_size=step)
    with staged_package() as package, tempfile.TemporaryDirectory(prefix="rapm_slave_") as scripts:
        script = slave_script(name, scripts)
        files = [package, script.parent / BUNDLE_PRELUDE]
        if fmi_version == 3:
            from rapm_cosim.build.pythonfmu3_build import build_fmu3

            path = build_fmu3(script, stage, files, dependencies=deps,
                              default_experiment=experiment, handle_state=True, serialize_state=True,
                              description=f"{iface.description}. {HOST_REQUIREMENTS3}")
        else:
            path = build_fmu(script, stage, files, dependencies=deps,
                             default_experiment=experiment, handle_state=True, serialize_state=True,
                             units={v.name: v.unit for v in iface.variables if v.unit and v.type == "Real"},
                             description=f"{iface.description}. {HOST_REQUIREMENTS}")
    install_python_loader(path, name, fmi_version=fmi_version)
    return path


def _build_locked(out: Path, models: tuple[str, ...], announce: bool = True,
                  fmi_version: int = 2) -> dict[str, Path]:
    built = {}
    stage_root = Path(tempfile.mkdtemp(prefix=".build-", dir=out))
    try:
        for name in models:
            stage = stage_root / name
            stage.mkdir()
            if name not in NATIVE:
                path = _build_python(name, stage, fmi_version)
            elif fmi_version == 3:
                path = _build_native3(name, stage)
            else:
                from rapm_cosim.build.native import build_native

                path = build_native(name, stage)
            final = out / fmu_file_name(name, fmi_version)
            apply_umask(path)
            os.replace(path, final)  # atomic: readers see the old FMU or the new one
            if announce:
                log.info("built %s", final)
            built[name] = final
    finally:
        shutil.rmtree(stage_root, ignore_errors=True)
    return built


def ensure_fmus(fmu_dir: Path, models: tuple[str, ...] | None = None, wait: float | None = BUILD_WAIT) -> None:
    """Build the FMI 2.0 FMUs ``models`` (default: every one this project builds) into
    ``fmu_dir`` unless they are there: the Python ones, and the native ones if a C compiler is
    at hand (else a logged warning: the shipped systems do not need them).

    Concurrent callers on one folder build once: each takes the folder's build lock (waiting
    for another build to finish) and looks again for what is missing."""
    from rapm_cosim.build.native import NativeBuildError
    from rapm_cosim.common.locks import DirLock

    fmu_dir = Path(fmu_dir)
    wanted = default_models(2) if models is None else tuple(models)

    def missing(native: bool) -> list[str]:
        return [m for m in wanted if (m in NATIVE) == native and not (fmu_dir / fmu_file_name(m)).is_file()]

    if not missing(False) and not missing(True):
        return
    out = _checked_dir(fmu_dir)
    with DirLock(out, "build", wait=wait):
        todo = missing(False)
        if todo:
            log.info("building %s into %s (rapm-cosim build)", ", ".join(todo), fmu_dir)
            _build_locked(out, tuple(todo), announce=False)
        native = missing(True)
        if native:
            try:
                _build_locked(out, tuple(native), announce=False)
            except NativeBuildError as exc:
                log.warning("the native plant was not built (the shipped systems do not need it): %s", exc)
