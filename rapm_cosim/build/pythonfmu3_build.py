"""Build FMI 3.0 co-simulation FMUs from the same slave scripts with pythonfmu3, and fix their
modelDescription (the FMI 3.0 twin of :mod:`rapm_cosim.build.pythonfmu_build`).

* **One slave script.** :func:`fmi3_script` stages ``fmu_src/<name>.py`` as ``<name>_fmi3.py``:
  the import of :mod:`rapm_cosim.fmu.slave` becomes one of :mod:`rapm_cosim.fmu.slave3` and
  ``Fmi3Slave`` is added to the slave class's bases (pythonfmu3's builder and export library
  find the class with the regular expression ``class (\\w+)\\(([^)]*\\bFmi3Slave(?:Base)?\\b[^)]*)\\)``
  and import the module by its file name: the other module name keeps an FMI 2.0 and an FMI 3.0
  build of one component apart in one process, where Python imports a module once). The script
  must have exactly one such import and one class statement, or the build is refused.
* **What pythonfmu3 0.3.4 writes** (``pythonfmu3/fmi3slave.py``, ``builder.py``): ``Float64``,
  ``Int32``, ``Boolean`` variables with ``unit`` where given but no ``UnitDefinitions``; every
  output as ``ModelStructure/Output`` and every output as ``InitialUnknown``, without
  ``dependencies`` (FMI 3.0: depends on every input); ``canHandleVariableCommunicationStepSize``
  set from the last common option's value (a bug: it copies ``canSerializeFMUState``); start values
  with ``%.16g``; the binary as ``binaries/x86_64-linux/<modelIdentifier>.so`` (FMI 3.0's
  platform tuple) and pythonfmu3's own Python files under ``resources/pythonfmu3/``.
* :func:`rapm_cosim.build.pythonfmu_build.patch_model_description` rewrites it through the one
  generator (:mod:`rapm_cosim.build.model_description`, its FMI 3.0 serialiser): the
  ``dependencies`` of each ``Output`` and ``InitialUnknown`` (value references; an initial
  unknown with declared dependencies may also depend on every parameter, as for FMI 2.0),
  ``UnitDefinitions`` for the units used, the ``DefaultExperiment`` and the ``description``.
"""

from __future__ import annotations

import re
import sys
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from rapm_cosim.build.pythonfmu_build import (
    ALWAYS_EXCLUDED,
    Experiment,
    FmuBuildError,
    _stage,
    patch_model_description,
)
from rapm_cosim.common.python_modules import forget_modules_under

__all__ = ["FMI3_SUFFIX", "build_fmu3", "fmi3_script"]

#: what the staged FMI 3.0 copy of a slave script adds to its module name
FMI3_SUFFIX = "_fmi3"
_IMPORT = "from rapm_cosim.fmu.slave import ComponentSlave, keep_module_globals"
_IMPORT3 = "from rapm_cosim.fmu.slave3 import ComponentSlave, Fmi3Slave, keep_module_globals"
_CLASS = re.compile(r"^class (\w+)\(ComponentSlave\):", re.MULTILINE)


def fmi3_script(script: Path, dest_dir: Path) -> Path:
    """Write the FMI 3.0 copy of ``script`` into ``dest_dir`` (see the module docstring)."""
    text = Path(script).read_text(encoding="utf-8")
    classes = _CLASS.findall(text)
    if text.count(_IMPORT) != 1 or len(classes) != 1:
        raise FmuBuildError(script, [f"a slave script must import {_IMPORT!r} once and define one class "
                                     f"'class <Model>(ComponentSlave):' (found {text.count(_IMPORT)} import(s), "
                                     f"{len(classes)} class(es))"])
    text = text.replace(_IMPORT, _IMPORT3)
    text = _CLASS.sub(lambda m: f"class {m.group(1)}(ComponentSlave, Fmi3Slave):", text)
    text = (f"# FMI 3.0 copy of {Path(script).name}, written by rapm_cosim.build.pythonfmu3_build.fmi3_script\n"
            + text)
    out = Path(dest_dir) / f"{Path(script).stem}{FMI3_SUFFIX}.py"
    out.write_text(text, encoding="utf-8")
    return out


def build_fmu3(
    slave_script: Path,
    out_dir: Path,
    project_files: Iterable[Path] = (),
    *,
    dependencies: Mapping[str, Sequence[str]] | None,
    handle_state: bool = True,
    serialize_state: bool = False,
    default_experiment: Experiment | None = None,
    description: str | None = None,
    exclude: Sequence[str] = (),
    validate: bool = True,
) -> Path:
    """Build ``slave_script`` (written against :mod:`rapm_cosim.fmu.slave`) as an FMI 3.0
    co-simulation FMU ``out_dir/<modelName>.fmu`` and patch its modelDescription; the
    arguments are those of :func:`rapm_cosim.build.pythonfmu_build.build_fmu` (units come from
    the slave's variables). ``validate`` runs ``fmpy.validation.validate_fmu`` (the FMI 3.0
    schema and fmpy's checks) and raises :class:`FmuBuildError` listing every problem."""
    from pythonfmu3.builder import FmuBuilder

    slave_script = Path(slave_script).resolve()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    patterns = (*ALWAYS_EXCLUDED, *exclude)
    modules_before = set(sys.modules)
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="rapm_fmu3_stage_") as stage:
        script_dir = Path(stage) / "script"
        script_dir.mkdir()
        script = fmi3_script(slave_script, script_dir)
        files = Path(stage) / "files"
        files.mkdir()
        staged = [_stage(Path(p), files, patterns, slave_script) for p in project_files]
        try:
            fmu = FmuBuilder.build_FMU(
                script, dest=out_dir, project_files=staged, needsExecutionTool=False,
                canGetAndSetFMUState=handle_state, canSerializeFMUState=serialize_state,
                canHandleVariableCommunicationStepSize=True)
        except Exception as exc:
            raise FmuBuildError(slave_script, [f"pythonfmu3 could not build it: {exc!r}"]) from exc
        finally:
            sys.path[:] = saved_path  # undo the builder's import side effects (see build_fmu)
            forget_modules_under((Path(stage),), names=set(sys.modules) - modules_before, sys_path=False)
    fmu = Path(fmu)
    try:
        patch_model_description(fmu, dependencies=dependencies, default_experiment=default_experiment,
                                description=description)
        if validate:
            from fmpy.validation import validate_fmu

            problems = validate_fmu(str(fmu))
            if problems:
                raise FmuBuildError(fmu, problems)
    except BaseException:
        fmu.unlink(missing_ok=True)
        raise
    return fmu
