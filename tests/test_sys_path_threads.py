"""An import under way in another thread sees every ``sys.path`` entry while our code takes
FMU folders off it.

importlib's path finder iterates the list it read from ``sys.path``. Two Python FMUs
instantiated at once from two threads (tests/c_host/two_fmus.c) failed with "No module named
'threading'" when one FMU's prelude removed its folder in place, or swapped the list's content
by a slice assignment, while the other's import iterated it. Each test below starts such an
iteration, runs the code that takes a folder off, and checks that the iteration still yields
every entry it had not reached."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from rapm_cosim.common.python_modules import forget_modules_under, remove_from_sys_path
from rapm_cosim.fmu.components import COMPONENTS

PRELUDE = Path(__file__).resolve().parents[1] / "fmu_src" / "rapm_cosim_bundle.py"


@pytest.fixture
def path_with(tmp_path, monkeypatch):
    """``sys.path`` with an FMU folder in front (twice, as pythonfmu and the slave script put
    it), an iterator over it that has read the first entry, and the entries it has yet to give."""
    folder = tmp_path / "resources"
    folder.mkdir()
    monkeypatch.setattr(sys, "path", [str(folder), str(folder), *sys.path])
    under_way = iter(sys.path)
    next(under_way)
    return folder, under_way, sys.path[1:]


def _prelude():
    spec = importlib.util.spec_from_file_location("rapm_cosim_bundle_under_test", PRELUDE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_slave_prelude_leaves_an_import_under_way_every_entry(path_with):
    folder, under_way, rest = path_with
    _prelude().import_rapm_cosim(str(folder))
    assert list(under_way) == rest
    assert sys.path == rest  # the script's own entry is off; pythonfmu's is the slave's to take off


def test_a_slave_taking_its_resources_folder_off_leaves_an_import_under_way_every_entry(path_with):
    from rapm_cosim.fmu.slave import ComponentSlave

    folder, under_way, rest = path_with
    cls = type("RoseTrajectory", (ComponentSlave,), {"component_class": COMPONENTS["RoseTrajectory"]})
    cls(instance_name="inst", resources=str(folder))
    assert list(under_way) == rest
    assert str(folder) not in sys.path


def test_forgetting_an_fmu_folder_leaves_an_import_under_way_every_entry(path_with):
    folder, under_way, rest = path_with
    forget_modules_under([folder.parent])
    assert list(under_way) == rest
    assert str(folder) not in sys.path


def test_an_entry_inserted_while_the_entries_to_drop_are_found_is_kept(monkeypatch):
    """The entries to drop are found first (which may wait on the disk, letting another thread
    run) and then taken off the list ``sys.path`` is at that moment: an FMU folder another
    thread inserted meanwhile stays."""
    host = list(sys.path)  # kept whole: pytest itself imports from it during the test
    monkeypatch.setattr(sys, "path", ["/drop", *host, "/last"])

    def drop(entry: object) -> bool:
        if entry == "/last" and "/inserted-meanwhile" not in sys.path:
            sys.path.insert(0, "/inserted-meanwhile")
        return entry == "/drop"

    remove_from_sys_path(drop)
    assert sys.path == ["/inserted-meanwhile", *host, "/last"]
