"""Forgetting the Python modules that pythonfmu FMUs (or their builder) loaded into this process.

pythonfmu runs every Python FMU of a process in the host's interpreter: an FMU's
``resources`` folder goes onto ``sys.path`` and its slave module (and the packages it
bundles) into ``sys.modules``. A later FMU with a module of the same name would then
run the first one's code. The master, the FMU builder and the tests call
:func:`forget_modules_under` after they are done with an FMU.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from pathlib import Path


def forget_modules_under(roots: Iterable[str | os.PathLike[str]], *, names: Iterable[str] | None = None,
                         sys_path: bool = True) -> list[str]:
    """Remove from ``sys.modules`` the modules (all, or those among ``names``) whose file is
    under one of ``roots``, and (``sys_path``) the ``sys.path`` entries under them.

    Both the given and the resolved form of each root count (a temporary folder may be
    reached through a symbolic link). Returns the names removed.
    """
    prefixes: set[str] = set()
    for r in roots:
        prefixes.add(os.path.join(os.fspath(r), ""))
        prefixes.add(os.path.join(os.path.realpath(r), ""))
    starts = tuple(prefixes)

    def inside(p: object) -> bool:
        return isinstance(p, str) and (p.startswith(starts) or os.path.realpath(p).startswith(starts))

    if sys_path:
        sys.path[:] = [p for p in sys.path if not inside(p)]
    candidates = list(sys.modules) if names is None else [n for n in names if n in sys.modules]
    removed = [n for n in candidates if inside(getattr(sys.modules[n], "__file__", None))]
    for n in removed:
        del sys.modules[n]
    return removed


def forget_fmu_modules(root: Path | str) -> None:
    """Forget what a pythonfmu FMU extracted at ``root`` added to ``sys.path`` and ``sys.modules``."""
    forget_modules_under([root])
