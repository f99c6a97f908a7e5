"""Forgetting the Python modules that pythonfmu FMUs (or their builder) loaded into this process.

pythonfmu runs every Python FMU of a process in the host's interpreter: an FMU's
``resources`` folder goes onto ``sys.path`` and its slave module (and the packages it
bundles) into ``sys.modules``. A later FMU with a module of the same name would then
run the first one's code. The master, the FMU builder and the tests call
:func:`forget_modules_under` after they are done with an FMU.
"""

from __future__ import annotations

import itertools
import os
import sys
import threading
from collections.abc import Callable, Iterable
from pathlib import Path


def remove_from_sys_path(drop: Callable[[object], bool]) -> None:
    """Take the ``sys.path`` entries for which ``drop`` is true off by binding a new list to
    ``sys.path``, never by changing the list in place: another thread's import iterates the
    list it read from ``sys.path`` (importlib's path finder), and an entry removed from under
    that loop shifts the rest, so that it skips one. Two Python FMUs instantiated at once from
    two threads failed that way with "No module named 'threading'" (tests/c_host/two_fmus.c).
    The slave scripts' prelude (fmu_src/rapm_cosim_bundle.py) applies the same rule."""
    gone = [p for p in sys.path if drop(p)]  # ``drop`` may wait on the disk: the GIL may change hands
    if gone:
        # one C-level pass over the current list: an entry another thread inserted meanwhile is kept
        sys.path = list(itertools.filterfalse(gone.__contains__, sys.path))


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
    # the resolved form of each file's folder, once per folder: resolving every module's file
    # (some 2500 in a study worker) cost 40 ms per call, most of the setup of a run with kept
    # instances (cProfile, benchmarks/bench_studies.py's FMU runs); the folders are a few hundred
    real_dirs: dict[str, str] = {}

    def inside(p: object) -> bool:
        if not isinstance(p, str):
            return False
        if p.startswith(starts):
            return True
        folder, name = os.path.split(p)
        real = real_dirs.get(folder)
        if real is None:
            real = real_dirs[folder] = os.path.realpath(folder)
        return os.path.join(real, name).startswith(starts)

    if sys_path:
        remove_from_sys_path(inside)
    candidates = list(sys.modules) if names is None else [n for n in names if n in sys.modules]
    removed = [n for n in candidates if inside(getattr(sys.modules[n], "__file__", None))]
    for n in removed:
        del sys.modules[n]
    return removed


def forget_fmu_modules(*roots: Path | str) -> None:
    """Forget what pythonfmu FMUs extracted under ``roots`` added to ``sys.path``,
    ``sys.path_importer_cache`` and ``sys.modules``, and release what pythonfmu 0.7.0 keeps
    alive of their slave scripts (measured by benchmarks/bench_memory.py: memory per run).

    pythonfmu keeps each slave script's namespace for good (one reference never released per
    module, see :func:`rapm_cosim.fmu.slave.keep_module_globals`): it is emptied, so that only
    the empty dict stays, not its classes; and the ``cls.mro()`` lists its export library
    obtains for each slave class and never releases are emptied (:func:`release_leaked_mro_lists`)
    by :func:`release_pending`, which the master calls before it loads the next FMU: that pass
    walks every object the garbage collector tracks, work a process that ends after its run
    (the command line) need not do.
    """
    prefixes = tuple({p for root in roots
                      for p in (os.path.join(os.fspath(root), ""), os.path.join(os.path.realpath(root), ""))})

    def inside(p: object) -> bool:
        return isinstance(p, str) and p.startswith(prefixes)

    for entry in [p for p in sys.path_importer_cache if inside(os.path.join(p, ""))]:
        del sys.path_importer_cache[entry]
    slave_scripts = [m for n, m in sys.modules.items() if inside(getattr(m, "__file__", None))
                     and os.path.basename(os.path.dirname(str(m.__file__))) == "resources" and "." not in n]
    forget_modules_under(roots)
    classes: list[type] = []
    for module in slave_scripts:
        name = module.__name__
        classes += [v for v in vars(module).values() if isinstance(v, type) and v.__module__ == name]
        module.__dict__.clear()
    with _PENDING_LOCK:
        _PENDING.extend(classes)


#: slave classes forgotten whose leaked ``mro()`` lists are still to be emptied
_PENDING: list[type] = []
_PENDING_LOCK = threading.Lock()


def release_pending() -> None:
    """Empty the leaked ``mro()`` lists of the slave classes forgotten so far
    (:func:`release_leaked_mro_lists`), in one pass."""
    with _PENDING_LOCK:
        classes, _PENDING[:] = list(_PENDING), []
    if classes:
        release_leaked_mro_lists(classes)


def release_leaked_mro_lists(classes: list[type]) -> None:
    """Empty the ``cls.mro()`` lists that pythonfmu 0.7.0's export library obtains for each
    slave class (when it looks for the class at instantiation) and never releases: each
    keeps a forgotten slave class, its methods and its ABC data alive for good. Only the
    lists stay (a few dozen bytes each)."""
    import gc

    # every class of the script's executions (pythonfmu runs the script again at each
    # instantiation), found through the bases' subclass lists (weak references)
    every: set[type] = set()
    for cls in classes:
        for base in cls.__bases__:
            subs: list[type] = base.__subclasses__()
            every.update(s for s in subs if s.__module__ == cls.__module__ and s.__qualname__ == cls.__qualname__)
    if not every:
        return
    mros = {cls.__mro__ for cls in every}
    for ref in gc.get_referrers(*every):  # one pass over the tracked objects
        if type(ref) is list and ref and ref[0] in every and tuple(ref) in mros:
            ref.clear()
