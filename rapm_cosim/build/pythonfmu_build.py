"""Build FMI 2.0 co-simulation FMUs from pythonfmu slave scripts, and fix their modelDescription.

:func:`build_fmu` wraps ``pythonfmu.builder.FmuBuilder.build_FMU`` (the function behind
``pythonfmu build``) and then rewrites the FMU's ``modelDescription.xml``
(:func:`patch_model_description`) so that the FMU passes ``fmpy.validation.validate_fmu``
and tells importers what its outputs depend on.

What pythonfmu 0.7.0 does (read in its sources, ``pythonfmu/builder.py``,
``pythonfmu/fmi2slave.py`` and the C++ export library ``PySlaveInstance.cpp`` at the
commit tagged 0.7.0, and checked on FMUs built here):

* **Project files.** ``build_FMU(script, dest, project_files, **options)`` copies the
  script, pythonfmu's own ``*.py`` files and every project file or directory
  (``shutil.copytree``, so ``__pycache__`` directories come along and only the files whose
  parent is named ``__pycache__`` are left out of the zip) under ``resources/``, and writes
  ``resources/slavemodule.txt`` with the script's module name. A project directory equal to
  the script's own directory is special-cased (its contents are copied, not the directory),
  so :func:`build_fmu` stages filtered copies of the project files in a temporary directory
  first (excluding ``__pycache__``, ``*.pyc`` and any ``exclude`` pattern).
* **sys.path.** At ``fmi2Instantiate`` the export library inserts the FMU's
  ``resources`` directory at ``sys.path[0]`` (once per instance, never removed) and imports
  the slave module with ``PyImport_ImportModule``. A bundled package directory such as
  ``resources/rapm_cosim/`` is therefore importable by the slave without any
  ``sys.path.insert`` in the slave, *unless* a module of that name is already in
  ``sys.modules`` of the host process (then the host's copy wins, for the slave module
  itself too).
* **The build imports the script** (``importlib.import_module`` after inserting the
  script's directory in ``sys.path``) and instantiates the class to read every variable's
  start value; it leaves both the module in ``sys.modules`` and the directory in
  ``sys.path``. :func:`build_fmu` undoes both, so that an FMU run later in the same process
  imports its bundled copy. Measured here on the trivial test slaves: pythonfmu's build
  takes about 8 ms in-process (0.1 s through the ``pythonfmu build`` command, interpreter
  start-up included); :func:`build_fmu` with the post-processing and fmpy's validation
  about 25 ms per FMU, plus about 0.2 s once per process to import fmpy.
* **ModelStructure.** pythonfmu lists every output under ``Outputs`` without a
  ``dependencies`` attribute (FMI 2.0: depends on every input) and writes no
  ``InitialUnknowns``; fmpy's validation then reports that the initial unknowns (outputs
  with ``initial`` calculated, the default) are missing. Integer/Boolean variables without a
  ``variability`` default to continuous, which is illegal (give them
  ``variability=Fmi2Variability.discrete``). Reals have no ``unit`` attribute. Start values
  are written with ``%.16g`` (not always round-trip; a master that does not set a parameter
  uses the slave's own default, not the XML's start value).
* **Options.** The keyword options of ``build_FMU`` become ``CoSimulation`` attributes:
  ``needsExecutionTool`` (default true; ``--no-external-tool`` on the command line),
  ``canGetAndSetFMUstate`` (``--handle-state``), ``canSerializeFMUstate``
  (``--serialize-state``), ``canHandleVariableCommunicationStepSize``,
  ``canInterpolateInputs``, ``canBeInstantiatedOnlyOncePerProcess``. They only change the
  XML: the binary implements ``fmi2GetFMUstate`` etc. whatever the flags say.
* **State.** ``fmi2GetFMUstate`` calls the slave's ``_get_fmu_state()`` and keeps the
  returned Python object (a new reference) as the opaque state; ``fmi2SetFMUstate`` calls
  ``_set_fmu_state(state)``; ``fmi2FreeFMUstate`` drops the reference. The default
  ``_get_fmu_state`` returns ``{name: getter()}`` for the registered variables only, and the
  default ``_set_fmu_state`` calls each variable's setter (or ``setattr`` for names that are
  not variables), so internal state (integrator memory, integrals, estimates, filters, the
  step counter) is lost unless the slave overrides both, e.g.
  ``def _get_fmu_state(self): return {"vars": super()._get_fmu_state(), "x": self._x.copy()}``
  and the matching ``_set_fmu_state``. Serialization (``fmi2SerializeFMUstate``) calls the
  class's static ``_fmu_state_to_bytes(state)`` / ``_fmu_state_from_bytes(bytes)``, by
  default ``json.dumps`` / ``json.loads``: it fails on numpy values, so a slave holding
  arrays overrides those two as well (``pickle`` or ``tolist()``).
* **Failures.** An exception escaping a slave method makes the call return ``fmi2Fatal``
  and logs "Fatal py exception encountered: [doStep] ..." with the exception's repr; the
  export library has then already released the Python instance, so the FMU must not be
  called again (not even ``fmi2FreeInstance``). ``do_step`` returning False makes
  ``fmi2DoStep`` return ``fmi2Discard``. Log messages (``Fmi2Slave.log``) reach the
  importer's logger callback only when the FMU was instantiated with ``loggingOn=True``.
"""

from __future__ import annotations

import fnmatch
import os
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from rapm_cosim.build.errors import FmuBuildError
from rapm_cosim.build.model_description import Experiment, declare, read, serialise
from rapm_cosim.common.atomic import apply_umask
from rapm_cosim.common.python_modules import forget_modules_under

__all__ = [
    "Experiment",
    "FmuBuildError",
    "build_fmu",
    "patch_model_description",
]

#: Patterns never bundled into an FMU's resources.
ALWAYS_EXCLUDED = ("__pycache__", "*.pyc", "*.pyo", "*.egg-info", ".pytest_cache", ".mypy_cache")


def build_fmu(
    slave_script: Path,
    out_dir: Path,
    project_files: Iterable[Path] = (),
    *,
    dependencies: Mapping[str, Sequence[str]] | None,
    handle_state: bool = True,
    serialize_state: bool = False,
    needs_execution_tool: bool = False,
    default_experiment: Experiment | None = None,
    units: Mapping[str, str] | None = None,
    exclude: Sequence[str] = (),
    validate: bool = True,
    description: str | None = None,
) -> Path:
    """Build ``slave_script`` into ``out_dir/<modelName>.fmu`` and patch its modelDescription.

    Parameters:
        slave_script: a Python file defining exactly one ``Fmi2Slave`` subclass (its module
            name must be unique among the FMUs used in one process).
        out_dir: destination directory (created if missing).
        project_files: files or directories bundled under ``resources/`` (a directory such
            as ``rapm_cosim/`` becomes ``resources/rapm_cosim/``, importable by the slave).
            ``__pycache__``, ``*.pyc`` and the ``exclude`` glob patterns (matched against
            each file or directory name) are left out.
        dependencies: output name -> names of the inputs it depends on, written as
            ``ModelStructure/Outputs/Unknown/@dependencies``; ``[]`` means "depends on no
            input" (``dependencies=""``). Outputs not in the mapping, or every output if the
            mapping is None, keep the FMI default (depends on every input).
        handle_state: set ``canGetAndSetFMUstate`` (see the module docstring for what the
            default state holds).
        serialize_state: set ``canSerializeFMUstate``.
        needs_execution_tool: value of ``needsExecutionTool`` (pythonfmu's default is true).
        default_experiment: written as ``DefaultExperiment`` (replacing pythonfmu's).
        units: variable name -> unit, written on the ``Real`` elements with matching
            ``UnitDefinitions``.
        description: the modelDescription ``description`` (None: the slave's own).
        exclude: extra glob patterns left out of the bundled project files.
        validate: run ``fmpy.validation.validate_fmu`` on the result and raise
            :class:`FmuBuildError` listing every problem (the FMU is then deleted, as it is
            when post-processing fails).

    Returns:
        The path of the built ``.fmu``.
    """
    from pythonfmu.builder import FmuBuilder

    slave_script = Path(slave_script).resolve()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    patterns = (*ALWAYS_EXCLUDED, *exclude)

    modules_before = set(sys.modules)
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="rapm_fmu_stage_") as stage:
        staged = [_stage(Path(p), Path(stage), patterns, slave_script) for p in project_files]
        try:
            fmu = FmuBuilder.build_FMU(
                slave_script,
                dest=out_dir,
                project_files=staged,
                needsExecutionTool=needs_execution_tool,
                canGetAndSetFMUstate=handle_state,
                canSerializeFMUstate=serialize_state,
            )
        except Exception as exc:
            raise FmuBuildError(slave_script, [f"pythonfmu could not build it: {exc!r}"]) from exc
        finally:
            # Undo the builder's import side effects: the script's directory in sys.path and
            # the script (and modules next to it) in sys.modules. Otherwise an FMU run later
            # in this process would use these copies instead of the bundled ones.
            sys.path[:] = saved_path
            forget_modules_under((slave_script.parent, Path(stage)), names=set(sys.modules) - modules_before,
                                 sys_path=False)
    fmu = Path(fmu)
    try:
        patch_model_description(
            fmu, dependencies=dependencies, default_experiment=default_experiment, units=units,
            description=description,
        )
        if validate:
            from fmpy.validation import validate_fmu

            problems = validate_fmu(str(fmu))
            if problems:
                raise FmuBuildError(fmu, problems)
    except BaseException:
        fmu.unlink(missing_ok=True)  # no half-finished FMU is left behind
        raise
    return fmu


def _stage(src: Path, stage: Path, patterns: Sequence[str], script: Path) -> Path:
    """Copy one project file or directory into ``stage``, leaving out excluded names."""
    if not src.exists():
        raise FmuBuildError(script, [f"project file {src} does not exist"])
    dest = stage / src.name
    if dest.exists():
        raise FmuBuildError(script, [f"two project files are named {src.name!r}"])
    if src.is_dir():
        shutil.copytree(src, dest, ignore=shutil.ignore_patterns(*patterns))
    else:
        if any(fnmatch.fnmatch(src.name, p) for p in patterns):
            raise FmuBuildError(script, [f"project file {src} matches an excluded pattern"])
        if src.resolve() == script:
            raise FmuBuildError(script, ["the slave script is listed among its project files"])
        shutil.copy2(src, dest)
    return dest


# --------------------------------------------------------------------------------------
# modelDescription post-processing
# --------------------------------------------------------------------------------------

def patch_model_description(
    fmu: Path,
    *,
    dependencies: Mapping[str, Sequence[str]] | None = None,
    default_experiment: Experiment | None = None,
    units: Mapping[str, str] | None = None,
    description: str | None = None,
) -> None:
    """Rewrite the ``modelDescription.xml`` pythonfmu or pythonfmu3 wrote inside ``fmu`` in
    place, through the one generator (:mod:`rapm_cosim.build.model_description`: read, declare,
    serialise for the FMU's FMI version):

    * ``description`` (what ``fmpy info`` prints) when given;
    * ``ModelStructure``: every output (ordered by index) with its ``dependencies`` where given,
      and the initial unknowns (every output with ``initial`` approx/calculated, explicit or by
      the FMI default, and every calculatedParameter); an initial unknown with declared
      dependencies gets those inputs plus every parameter (the knowns of initialization mode it
      may depend on); otherwise the attribute is left out (depends on every known);
    * ``DefaultExperiment``, and ``unit`` attributes with ``UnitDefinitions``, if given.

    Raises :class:`FmuBuildError` naming unknown outputs/inputs/variables.
    """
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as zf:
        md = read(zf.read("modelDescription.xml"), str(fmu))
        version = 3 if ET.fromstring(zf.read("modelDescription.xml")).get("fmiVersion") == "3.0" else 2
    md = declare(md, where=str(fmu), dependencies=dependencies, units=units, experiment=default_experiment,
                 description=description)
    _replace_member(fmu, "modelDescription.xml", serialise(md, version))


def _replace_member(archive: Path, member: str, data: bytes) -> None:
    """Rewrite ``archive`` with ``member`` replaced by ``data`` (atomic rename)."""
    fd, tmp = tempfile.mkstemp(suffix=".fmu", dir=archive.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(archive) as src, zipfile.ZipFile(
            tmp, "w", compression=zipfile.ZIP_DEFLATED
        ) as dst:
            for info in src.infolist():
                if info.filename == member:
                    continue
                dst.writestr(info, src.read(info.filename))
            dst.writestr(member, data)
        os.replace(tmp, archive)
        apply_umask(archive)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
