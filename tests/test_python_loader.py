"""rapm_cosim.build.python_loader without building FMUs: the recorded Python, the compiled loader's
exports, and the build errors (no compiler, not a pythonfmu FMU)."""

from __future__ import annotations

import ast
import shutil
import sys
import zipfile
from pathlib import Path

import pytest

from rapm_cosim.build import python_loader
from rapm_cosim.build.python_loader import LoaderBuildError

#: what pythonfmu 0.7.0's export library exports, less its finalizePythonInterpreter
PYTHONFMU_FMI2 = {
    "fmi2CancelStep", "fmi2DeSerializeFMUstate", "fmi2DoStep", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2FreeFMUstate", "fmi2FreeInstance", "fmi2GetBoolean",
    "fmi2GetBooleanStatus", "fmi2GetDirectionalDerivative", "fmi2GetFMUstate", "fmi2GetInteger",
    "fmi2GetIntegerStatus", "fmi2GetReal", "fmi2GetRealOutputDerivatives", "fmi2GetRealStatus", "fmi2GetStatus",
    "fmi2GetString", "fmi2GetStringStatus", "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate",
    "fmi2Reset", "fmi2SerializeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SetBoolean", "fmi2SetDebugLogging",
    "fmi2SetFMUstate", "fmi2SetInteger", "fmi2SetReal", "fmi2SetRealInputDerivatives", "fmi2SetString",
    "fmi2SetupExperiment", "fmi2Terminate",
}


def test_module_imports_only_the_standard_library_errors_and_sources():
    tree = ast.parse(Path(python_loader.__file__).read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0 and (node.module in sys.stdlib_module_names or node.module in (
                "rapm_cosim.common.errors", "rapm_cosim.build.sources", "__future__")), node.module
        elif isinstance(node, ast.Import):
            for alias in node.names:
                assert alias.name.split(".")[0] in sys.stdlib_module_names, alias.name


@pytest.fixture(scope="module")
def python_env() -> dict[str, str]:
    """``python_loader.python_env()``: it asks this Python for its libpython in a subprocess."""
    return python_loader.python_env()


def test_records_this_python_and_its_libpython(python_env):
    env = python_env
    assert env["executable"] == sys.executable
    assert env["version"] == f"{sys.version_info[0]}.{sys.version_info[1]}"
    if env["libpython"]:
        assert Path(env["libpython"]).is_file()
        assert "libpython" in Path(env["libpython"]).name


def test_loader_exports_every_pythonfmu_function_and_nothing_else(tmp_path, c_compiler, run_process, python_env):
    nm = shutil.which("nm")
    if not nm:
        pytest.skip("no nm")
    out = tmp_path / "M.so"
    python_loader.compile_loader("M", out, python_env)
    proc = run_process([nm, "-D", "--defined-only", str(out)], capture_output=True, text=True, check=True)
    exported = {line.split()[-1] for line in proc.stdout.splitlines() if line.strip()}
    exported = {s for s in exported if not s.startswith("_")}  # _init/_fini, if listed
    assert exported == PYTHONFMU_FMI2


#: an environment for compile_loader where the compiler is looked for before it is used
NO_PYTHON_ENV = {"executable": sys.executable, "libpython": "", "version": "3", "prefix": sys.prefix}


def test_no_compiler_is_a_clear_build_error(monkeypatch, tmp_path):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(LoaderBuildError, match="no C compiler found"):
        python_loader.compile_loader("M", tmp_path / "M.so", NO_PYTHON_ENV)


def test_not_a_pythonfmu_fmu_is_refused(tmp_path):
    fmu = tmp_path / "X.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("binaries/linux64/X.so", b"\x7fELF not pythonfmu")
        zf.writestr("modelDescription.xml", "<fmiModelDescription/>")
    with pytest.raises(LoaderBuildError, match="not pythonfmu's export library"):
        python_loader.install_python_loader(fmu, "X")
    with pytest.raises(LoaderBuildError, match="no binaries/linux64/Y.so"):
        python_loader.install_python_loader(fmu, "Y")
