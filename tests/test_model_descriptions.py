"""The master's per-process caches of FMU facts: model descriptions read once per file
version, and the module forgetting that resolves each folder once."""

from __future__ import annotations

import os
import shutil
import sys
import types

import pytest

from rapm_cosim.common.python_modules import forget_modules_under
from rapm_cosim.master import model_descriptions


def test_a_model_description_is_read_once_per_file_version(fmu_dir, tmp_path, monkeypatch):
    import fmpy

    calls = []
    real = fmpy.read_model_description

    def counting(path, *args, **kwargs):
        calls.append(path)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(fmpy, "read_model_description", counting)
    model_descriptions.clear()
    target = tmp_path / "component.fmu"
    shutil.copyfile(fmu_dir / "RoseTrajectory.fmu", target)
    first = model_descriptions.read_validated(target)
    assert first.modelName == "RoseTrajectory"
    assert model_descriptions.read_validated(target) is first
    assert len(calls) == 1
    # the same path, another FMU (as a rebuild would leave it): read again
    shutil.copyfile(fmu_dir / "CtcController.fmu", target)
    later = os.stat(target).st_mtime_ns + 10**9
    os.utime(target, ns=(later, later))
    second = model_descriptions.read_validated(target)
    assert second.modelName == "CtcController"
    assert len(calls) == 2
    # an FMU that cannot be read is not cached: the error comes every time
    target.write_bytes(b"not a zip")
    for _ in range(2):
        with pytest.raises(Exception, match="zip"):
            model_descriptions.read_validated(target)


def test_the_cache_is_bounded(tmp_path, monkeypatch):
    import fmpy

    monkeypatch.setattr(fmpy, "read_model_description", lambda path, validate=True: ("md", path))
    monkeypatch.setattr(model_descriptions, "MAX_ENTRIES", 3)
    model_descriptions.clear()
    files = []
    for i in range(5):
        f = tmp_path / f"m{i}.fmu"
        f.write_bytes(b"x" * i)
        files.append(f)
        model_descriptions.read_validated(f)
    assert len(model_descriptions._CACHE) == 3
    from rapm_cosim.common.reading import file_version

    assert list(model_descriptions._CACHE) == [file_version(f) for f in files[2:]]  # the newest three
    model_descriptions.clear()


def test_modules_reached_through_a_symbolic_link_are_forgotten(tmp_path):
    real = tmp_path / "real" / "resources"
    real.mkdir(parents=True)
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "real")
    inside = types.ModuleType("rapm_test_linked_module")
    inside.__file__ = str(link / "resources" / "rapm_test_linked_module.py")
    outside = types.ModuleType("rapm_test_outside_module")
    outside.__file__ = str(tmp_path / "elsewhere" / "rapm_test_outside_module.py")
    sys.modules[inside.__name__] = inside
    sys.modules[outside.__name__] = outside
    sys.path.append(str(link / "resources"))
    try:
        removed = forget_modules_under([tmp_path / "real"])
        assert removed == [inside.__name__]
        assert inside.__name__ not in sys.modules and outside.__name__ in sys.modules
        assert str(link / "resources") not in sys.path
    finally:
        sys.modules.pop(inside.__name__, None)
        sys.modules.pop(outside.__name__, None)
        if str(link / "resources") in sys.path:
            sys.path.remove(str(link / "resources"))
