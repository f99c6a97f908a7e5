"""The process-wide lifetime of the Python FMUs' slave objects: the reference pythonfmu's
export library over-releases (:func:`leak_reference`), and the count of live instances whose
end takes the modules imported from the FMUs' ``resources/`` folders out of ``sys.modules``
(:func:`track_instance`, :func:`forget_fmu_modules`)."""

from __future__ import annotations

import ctypes
import os
import sys
import weakref
from typing import Any

_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


def leak_reference(obj: Any) -> None:
    """Add one reference to ``obj`` that nothing ever releases.

    Compensates an over-release by pythonfmu's export library. A reference held in a Python
    container would not do: the container is freed at interpreter shutdown, which releases
    the reference a second time (measured: a segmentation fault while garbage-collecting at
    exit).
    """
    _incref(obj)


#: the live instances of this process's Python FMUs and the resources folders they run from
#: (:func:`track_instance`)
_LIVE: dict[str, Any] = {"count": 0, "folders": set()}


def track_instance(slave: object, resources: str) -> None:
    """Count ``slave`` (an instance of a Python FMU run from ``resources``) as live until it
    is freed; when the last live instance of the process is freed, the modules imported from
    the resources folders of its FMUs leave ``sys.modules`` (:func:`forget_fmu_modules`)."""
    _LIVE["count"] += 1
    _LIVE["folders"].update({resources, os.path.realpath(resources)})
    weakref.finalize(slave, _released).atexit = False


def _released() -> None:
    _LIVE["count"] -= 1
    if _LIVE["count"] == 0:
        folders, _LIVE["folders"] = _LIVE["folders"], set()
        forget_fmu_modules(folders)


def forget_fmu_modules(folders: set[str]) -> None:
    """Take every module imported from one of ``folders`` (FMUs' resources folders: the slave
    scripts, their prelude, an FMU's own copy of ``rapm_cosim``) out of ``sys.modules``, and
    the folders' entries out of ``sys.path_importer_cache``, so that the host's later
    ``import rapm_cosim`` finds its own package, not an FMU's lean copy (whose folder the host
    may also delete). Modules imported from elsewhere (the host's ``rapm_cosim``) stay. Objects
    still referenced (classes, functions) keep working: a module object is only unlisted."""
    prefixes = tuple(os.path.join(f, "") for f in folders)

    def inside(path: object) -> bool:
        return isinstance(path, str) and (path.startswith(prefixes) or path in folders)

    for name, module in list(sys.modules.items()):
        if inside(getattr(module, "__file__", None)):
            del sys.modules[name]
    for entry in [e for e in sys.path_importer_cache if inside(e)]:
        del sys.path_importer_cache[entry]
