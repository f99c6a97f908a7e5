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
from dataclasses import dataclass
from pathlib import Path

from rapm_cosim.common.atomic import apply_umask
from rapm_cosim.common.errors import RapmError
from rapm_cosim.common.python_modules import forget_modules_under

__all__ = [
    "Experiment",
    "FmuBuildError",
    "build_fmu",
    "patch_model_description",
]

#: Patterns never bundled into an FMU's resources.
ALWAYS_EXCLUDED = ("__pycache__", "*.pyc", "*.pyo", "*.egg-info", ".pytest_cache", ".mypy_cache")


class FmuBuildError(RapmError, RuntimeError):
    """Building or post-processing an FMU failed; the message names the FMU and the cause."""

    def __init__(self, fmu: str | os.PathLike[str], problems: Sequence[str]) -> None:
        self.fmu = str(fmu)
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{self.fmu}: {len(self.problems)} problem(s):\n{lines}")


@dataclass(frozen=True)
class Experiment:
    """The ``DefaultExperiment`` of a modelDescription (times in s); None leaves it out."""

    start_time: float | None = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    tolerance: float | None = None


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

# FMI 2.0 default of `initial` (table in section 2.2.7), by (causality, variability).
_INITIAL_DEFAULT = {
    ("parameter", "fixed"): "exact",
    ("parameter", "tunable"): "exact",
    ("calculatedParameter", "fixed"): "calculated",
    ("calculatedParameter", "tunable"): "calculated",
    ("output", "constant"): "exact",
    ("output", "discrete"): "calculated",
    ("output", "continuous"): "calculated",
    ("local", "constant"): "exact",
    ("local", "fixed"): "calculated",
    ("local", "tunable"): "calculated",
    ("local", "discrete"): "calculated",
    ("local", "continuous"): "calculated",
}

# Schema order of the children of fmiModelDescription (FMI 2.0).
_TOP_ORDER = (
    "ModelExchange",
    "CoSimulation",
    "UnitDefinitions",
    "TypeDefinitions",
    "LogCategories",
    "DefaultExperiment",
    "VendorAnnotations",
    "ModelVariables",
    "ModelStructure",
)


def patch_model_description(
    fmu: Path,
    *,
    dependencies: Mapping[str, Sequence[str]] | None = None,
    default_experiment: Experiment | None = None,
    units: Mapping[str, str] | None = None,
    description: str | None = None,
) -> None:
    """Rewrite ``modelDescription.xml`` inside ``fmu`` in place.

    * ``description`` (what ``fmpy info`` prints) when given.

    * ``ModelStructure/Outputs``: one ``Unknown`` per output (ordered by index), with
      ``dependencies`` from ``dependencies`` (1-based indices of the inputs in
      ``ModelVariables``) where given.
    * ``ModelStructure/InitialUnknowns``: every output with ``initial`` approx/calculated
      (explicit or by the FMI default) and every calculatedParameter, ordered by index. An
      output with declared dependencies gets, as initial unknown, those inputs plus every
      parameter (the knowns of initialization mode it may depend on); otherwise the
      attribute is left out (depends on every known).
    * ``DefaultExperiment`` and ``unit`` attributes with ``UnitDefinitions`` if given.

    Raises :class:`FmuBuildError` naming unknown outputs/inputs/variables.
    """
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    variables = root.findall("ModelVariables/ScalarVariable")
    deps = dict(dependencies or {})
    problems = _argument_problems(variables, deps, units or {})
    if problems:
        raise FmuBuildError(fmu, problems)
    if description is not None:
        root.set("description", description)
    _write_model_structure(root, variables, deps)
    if default_experiment is not None:
        _write_default_experiment(root, default_experiment)
    if units:
        _write_units(fmu, root, variables, units)
    ET.indent(root, space="  ")
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    _replace_member(fmu, "modelDescription.xml", xml)


def _names_by_causality(variables: Sequence[ET.Element], wanted: str) -> list[str]:
    return [str(v.get("name")) for v in variables if v.get("causality", "local") == wanted]


def _argument_problems(variables: Sequence[ET.Element], deps: Mapping[str, Sequence[str]],
                       units: Mapping[str, str]) -> list[str]:
    """What is wrong with the ``dependencies`` and ``units`` given for these variables."""
    causality = {v.get("name"): v.get("causality", "local") for v in variables}
    outputs = _names_by_causality(variables, "output")
    inputs = _names_by_causality(variables, "input")
    problems: list[str] = []
    for out, ins in deps.items():
        if out not in causality:
            problems.append(f"dependencies: no output {out!r} (outputs: {', '.join(outputs)})")
            continue
        if causality[out] != "output":
            problems.append(f"dependencies: {out!r} has causality {causality[out]!r}, not output")
        if isinstance(ins, str):
            problems.append(f"dependencies[{out!r}] must be a list of input names, not a string")
            continue
        for name in ins:
            if causality.get(name) != "input":
                problems.append(
                    f"dependencies[{out!r}]: {name!r} is not an input "
                    f"(inputs: {', '.join(inputs) or 'none'})"
                )
    for name in units:
        if name not in causality:
            problems.append(f"units: no variable {name!r}")
    return problems


def _write_model_structure(root: ET.Element, variables: Sequence[ET.Element],
                           deps: Mapping[str, Sequence[str]]) -> None:
    """``ModelStructure/Outputs`` and ``InitialUnknowns`` (see :func:`patch_model_description`)."""
    index = {v.get("name"): i + 1 for i, v in enumerate(variables)}
    outputs = _names_by_causality(variables, "output")
    parameters = _names_by_causality(variables, "parameter")

    def dep_attr(names: Iterable[str]) -> str:
        return " ".join(str(i) for i in sorted({index[n] for n in names}))

    def unknowns(tag: str, names: Sequence[str], extra: Sequence[str]) -> ET.Element:
        el = ET.Element(tag)
        for name in names:
            attrib = {"index": str(index[name])}
            if name in deps:
                attrib["dependencies"] = dep_attr([*deps[name], *extra])
            ET.SubElement(el, "Unknown", attrib)
        return el

    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    for tag in ("Outputs", "InitialUnknowns"):
        for old in structure.findall(tag):
            structure.remove(old)
    initial_unknowns = []
    for v in variables:
        name = str(v.get("name"))
        caus = v.get("causality", "local")
        initial = v.get("initial") or _INITIAL_DEFAULT.get((caus, v.get("variability", "continuous")))
        if (caus == "output" and initial in ("approx", "calculated")) or caus == "calculatedParameter":
            initial_unknowns.append(name)
    # Outputs first, then whatever else was there (Derivatives), then InitialUnknowns.
    rest = list(structure)
    for child in rest:
        structure.remove(child)
    if outputs:
        structure.append(unknowns("Outputs", outputs, ()))
    for child in rest:
        structure.append(child)
    if initial_unknowns:
        # an initial unknown with declared dependencies may also depend on every parameter
        structure.append(unknowns("InitialUnknowns", initial_unknowns, parameters))


def _write_default_experiment(root: ET.Element, experiment: Experiment) -> None:
    for old in root.findall("DefaultExperiment"):
        root.remove(old)
    attrib = {}
    for key, value in (
        ("startTime", experiment.start_time),
        ("stopTime", experiment.stop_time),
        ("tolerance", experiment.tolerance),
        ("stepSize", experiment.step_size),
    ):
        if value is not None:
            attrib[key] = repr(float(value))
    _insert_ordered(root, ET.Element("DefaultExperiment", attrib))


def _write_units(fmu: Path, root: ET.Element, variables: Sequence[ET.Element], units: Mapping[str, str]) -> None:
    """``unit`` attributes on the Real variables, and a ``UnitDefinitions`` entry per unit used."""
    by_name = {v.get("name"): v for v in variables}
    for name, unit in units.items():
        real = by_name[name].find("Real")
        if real is None:
            raise FmuBuildError(fmu, [f"units: {name!r} is not a Real variable"])
        real.set("unit", unit)
    used = sorted({str(r.get("unit")) for r in root.iter("Real") if r.get("unit")})
    unit_defs = root.find("UnitDefinitions")
    if unit_defs is None:
        unit_defs = ET.Element("UnitDefinitions")
        _insert_ordered(root, unit_defs)
    defined = {u.get("name") for u in unit_defs.findall("Unit")}
    for unit in used:
        if unit not in defined:
            ET.SubElement(unit_defs, "Unit", {"name": unit})


def _insert_ordered(root: ET.Element, element: ET.Element) -> None:
    """Insert ``element`` among root's children at its schema position."""
    rank = _TOP_ORDER.index(element.tag)
    for i, child in enumerate(root):
        if child.tag in _TOP_ORDER and _TOP_ORDER.index(child.tag) > rank:
            root.insert(i, element)
            return
    root.append(element)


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
