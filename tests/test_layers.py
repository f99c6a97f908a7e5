"""The package's layers and the direction of their imports, read from the sources with ``ast``.

Every ``import`` and ``from ... import`` is counted, at module level or inside a function
(a lazy import is still a dependency). The rules are those of the subpackages'
docstrings:

- no import cycle between modules;
- ``common`` imports no other layer; ``model`` only ``common``; ``control`` only ``common``
  and ``model``; ``fmu`` only those three; ``sim`` those four; ``build`` not ``sim``,
  ``master`` or ``app``; ``master`` only ``common`` (it is a general SSP/FMI master and
  knows nothing of manipulators); ``execution`` (one run: its specification, parameters,
  backends and outcome; not ``run``, which is the API's function ``rapm_cosim.run``) ``common``, ``model``, ``control``, ``fmu``, ``sim`` and ``master``;
  ``study`` all but ``app``; ``app`` anything;
- the FMU side (``common``, ``model``, ``control``, ``fmu``, what :data:`BUNDLED` puts in an
  FMU) imports no fmpy, matplotlib or argparse, and pythonfmu only in ``fmu.slave`` (pythonfmu3 only in ``fmu.slave3``);
- an FMU bundles exactly the FMU-side layers.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

from rapm_cosim.build.fmus import BUNDLED

PACKAGE = Path(__file__).resolve().parents[1] / "rapm_cosim"

#: layer -> the layers it may import (itself included)
ALLOWED = {
    "common": {"common"},
    "model": {"common", "model"},
    "control": {"common", "model", "control"},
    "fmu": {"common", "model", "control", "fmu"},
    "sim": {"common", "model", "control", "fmu", "sim"},
    "build": {"common", "model", "control", "fmu", "build"},
    "master": {"common", "master"},
    "execution": {"common", "model", "control", "fmu", "sim", "master", "execution"},
    "study": {"common", "model", "control", "fmu", "sim", "build", "master", "execution", "study"},
    "app": {"common", "model", "control", "fmu", "sim", "build", "master", "execution", "study", "app"},
}
FMU_SIDE = ("common", "model", "control", "fmu")
BANNED_ON_FMU_SIDE = ("fmpy", "matplotlib", "argparse")


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, name: str) -> set[str]:
    """Every module ``path`` (module ``name``) imports, relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            # "from pkg import submodule" depends on the submodule
            found.update(f"{target}.{a.name}" for a in node.names)
    return found


def read_package(root: Path) -> dict[str, set[str]]:
    """module -> the package's modules it imports."""
    files = {module_name(p, root): p for p in root.rglob("*.py") if "__pycache__" not in p.parts}
    return {name: {m for m in imports_of(p, name) if m in files and m != name} for name, p in files.items()}


def external_imports(root: Path) -> dict[str, set[str]]:
    """module -> the top-level names of the packages outside ``root`` it imports."""
    out = {}
    for p in root.rglob("*.py"):
        if "__pycache__" in p.parts:
            continue
        name = module_name(p, root)
        out[name] = {m.split(".")[0] for m in imports_of(p, name) if not m.startswith(root.name)}
    return out


def layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ALLOWED else None


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in graph:
        if v not in index:
            visit(v)
    return out


def upward_imports(graph: Mapping[str, Iterable[str]]) -> list[str]:
    """Every import that breaks :data:`ALLOWED`, as 'importer -> imported'."""
    bad = []
    for mod, targets in sorted(graph.items()):
        src = layer(mod)
        for t in sorted(targets):
            dst = layer(t)
            if src is None:
                continue  # rapm_cosim/__init__.py, __main__.py
            if dst is None:
                if t != "rapm_cosim":  # the version, from the package's own __init__
                    bad.append(f"{mod} -> {t}")
            elif dst not in ALLOWED[src]:
                bad.append(f"{mod} -> {t} ({src} may import {', '.join(sorted(ALLOWED[src]))})")
    return bad


def banned_on_fmu_side(externals: Mapping[str, set[str]]) -> list[str]:
    bad = []
    for mod, names in sorted(externals.items()):
        if layer(mod) not in FMU_SIDE:
            continue
        for n in sorted(names):
            if n in BANNED_ON_FMU_SIDE or (n == "pythonfmu" and mod != "rapm_cosim.fmu.slave") or (
                    n == "pythonfmu3" and mod != "rapm_cosim.fmu.slave3"):
                bad.append(f"{mod} imports {n}")
    return bad


# ---------------------------------------------------------------- the package


def test_every_module_is_in_a_layer():
    graph = read_package(PACKAGE)
    loose = [m for m in graph if layer(m) is None and m not in ("rapm_cosim", "rapm_cosim.__main__")]
    assert loose == []


def test_no_import_cycle():
    assert cycles(read_package(PACKAGE)) == []


def test_no_upward_import():
    assert upward_imports(read_package(PACKAGE)) == []


def test_fmu_side_imports_no_host_tooling():
    assert banned_on_fmu_side(external_imports(PACKAGE)) == []


#: optional extras (``[project.optional-dependencies]``) that FMU-side code may import lazily,
#: inside a function an FMU never calls (``Results.to_pandas``)
LAZY_EXTRAS = {"pandas"}


def module_level_externals(root: Path) -> dict[str, set[str]]:
    """module -> the top-level names of the packages outside ``root`` it imports outside any
    function (at import time)."""
    out = {}
    for p in root.rglob("*.py"):
        if "__pycache__" in p.parts:
            continue
        tree = ast.parse(p.read_text(encoding="utf-8"))
        def deferred(node: ast.AST) -> bool:  # a function body, or an ``if TYPE_CHECKING:`` block
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                return True
            return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)

        nested = {id(n) for f in ast.walk(tree) if deferred(f) for n in ast.walk(f)}
        names: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in nested:
                continue
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names.add(node.module.split(".")[0])
        out[module_name(p, root)] = {n for n in names if n != root.name}
    return out


def test_fmu_side_imports_only_numpy_scipy_skfuzzy_and_the_standard_library():
    """At import time only numpy, scipy, scikit-fuzzy, pythonfmu and the standard library; an
    optional extra (pandas) only inside a function."""
    allowed = {"numpy", "scipy", "skfuzzy", "pythonfmu", "pythonfmu3", "rapm_cosim"} | set(sys.stdlib_module_names)
    externals = external_imports(PACKAGE)
    odd = {m: sorted(n - allowed - LAZY_EXTRAS) for m, n in externals.items()
           if layer(m) in FMU_SIDE and n - allowed - LAZY_EXTRAS}
    assert odd == {}
    eager = module_level_externals(PACKAGE)
    odd = {m: sorted(n - allowed) for m, n in eager.items() if layer(m) in FMU_SIDE and n - allowed}
    assert odd == {}


def test_the_module_level_check_sees_an_eager_import(tmp_path):
    pkg = tmp_path / "rapm_cosim"
    (pkg / "common").mkdir(parents=True)
    (pkg / "common" / "lazy.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                           "    import pandas\ndef f():\n    import pandas\n")
    (pkg / "common" / "eager.py").write_text("import pandas\n")
    found = module_level_externals(pkg)
    assert found["rapm_cosim.common.lazy"] == {"typing"} and found["rapm_cosim.common.eager"] == {"pandas"}


def test_the_fmus_bundle_exactly_the_fmu_side():
    assert set(BUNDLED) == {"__init__.py", *FMU_SIDE}


def test_the_package_init_is_light():
    """``import rapm_cosim`` imports nothing of the package and no third-party package; only the
    command's start-up (``rapm-cosim``, ``python -m rapm_cosim``) imports the signal module
    (tests/test_signals.py checks that a library import loads nothing and sets no handler)."""
    externals = external_imports(PACKAGE)["rapm_cosim"]
    assert externals <= set(sys.stdlib_module_names)
    assert read_package(PACKAGE)["rapm_cosim"] <= {"rapm_cosim.common.interrupts"}


# ---------------------------------------------------------------- the checker itself


def _fake_package(tmp_path: Path, files: Mapping[str, str]) -> Path:
    root = tmp_path / "rapm_cosim"
    for rel, text in files.items():
        f = root / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    for d in [root, *[p for p in root.rglob("*") if p.is_dir()]]:
        (d / "__init__.py").touch()
    return root


def test_the_checker_finds_an_upward_import(tmp_path):
    root = _fake_package(tmp_path, {
        "model/plant.py": "from rapm_cosim.control.ctc import X\n",
        "control/ctc.py": "X = 1\n",
        "master/cosim.py": "def f():\n    from rapm_cosim.model import plant\n",
    })
    bad = upward_imports(read_package(root))
    assert any(b.startswith("rapm_cosim.model.plant -> rapm_cosim.control.ctc") for b in bad)
    assert any(b.startswith("rapm_cosim.master.cosim -> rapm_cosim.model") for b in bad)  # lazy import too


def test_the_checker_finds_a_cycle_through_a_relative_import(tmp_path):
    root = _fake_package(tmp_path, {
        "app/a.py": "from .b import y\nx = 1\n",
        "app/b.py": "def g():\n    from rapm_cosim.app.a import x\ny = 2\n",
    })
    assert cycles(read_package(root)) == [["rapm_cosim.app.a", "rapm_cosim.app.b"]]


@pytest.mark.parametrize("banned", BANNED_ON_FMU_SIDE)
def test_the_checker_finds_host_tooling_on_the_fmu_side(tmp_path, banned):
    root = _fake_package(tmp_path, {"control/x.py": f"import {banned}\n", "app/y.py": f"import {banned}\n"})
    assert banned_on_fmu_side(external_imports(root)) == [f"rapm_cosim.control.x imports {banned}"]


def test_the_in_process_base_fingerprint_covers_what_its_runs_import():
    """A study resumes an in-process run only under the same fingerprint of the sources: every
    subpackage the in-process backend reaches (``execution.execute`` and what it imports, the
    master aside, which only the co-simulation backend uses) must be hashed, else a change
    there (the parameter chain in ``execution.spec``) would resume stale results."""
    from rapm_cosim.study.execute import INPROCESS_SOURCES

    graph = read_package(PACKAGE)
    seen: set[str] = set()
    todo = ["rapm_cosim.execution.execute", "rapm_cosim.execution.spec"]
    while todo:
        m = todo.pop()
        if m in seen or layer(m) == "master":
            continue
        seen.add(m)
        todo.extend(graph.get(m, ()))
    reached = {layer(m) for m in seen} - {None}
    assert reached <= set(INPROCESS_SOURCES), reached - set(INPROCESS_SOURCES)


def rapm_cosim_names_imported(path: Path) -> set[tuple[str, str | None]]:
    """``(module, name)`` for each ``from rapm_cosim... import name`` of a file, and
    ``(module, None)`` for each ``import rapm_cosim...``."""
    found: set[tuple[str, str | None]] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {(a.name, None) for a in node.names if a.name.split(".")[0] == "rapm_cosim"}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "rapm_cosim":
            found |= {(node.module, a.name) for a in node.names}
    return found


def missing_imports(files: Iterable[Path]) -> list[str]:
    """The ``rapm_cosim`` modules and names that ``files`` import and the package lacks."""
    import importlib

    missing = []
    for f in files:
        for module, name in sorted(rapm_cosim_names_imported(f), key=str):
            try:
                mod = importlib.import_module(module)
            except ImportError:
                missing.append(f"{f.name}: no module {module}")
                continue
            if name is not None and name != "*" and not hasattr(mod, name):
                try:
                    importlib.import_module(f"{module}.{name}")
                except ImportError:
                    missing.append(f"{f.name}: no {name} in {module}")
    return missing


def test_the_scripts_and_benchmarks_import_only_what_the_package_has():
    """The scripts and benchmarks are not imported by the suite; a module moved or renamed
    under them (benchmarks/bench_fuzzy.py once imported a ``rapm_cosim.fuzzy`` that no longer
    existed) is found here."""
    root = PACKAGE.parent
    files = sorted([*(root / "scripts").glob("*.py"), *(root / "benchmarks").glob("*.py"), root / "build_fmus.py"])
    assert len(files) > 10
    assert missing_imports(files) == []


def test_the_import_check_finds_a_missing_module_and_a_missing_name(tmp_path):
    script = tmp_path / "old.py"
    script.write_text("from rapm_cosim import fuzzy\nfrom rapm_cosim.common.errors import NoSuchError\n"
                      "import rapm_cosim.nowhere\n")
    assert set(missing_imports([script])) == {"old.py: no fuzzy in rapm_cosim", "old.py: no module rapm_cosim.nowhere",
                                              "old.py: no NoSuchError in rapm_cosim.common.errors"}
