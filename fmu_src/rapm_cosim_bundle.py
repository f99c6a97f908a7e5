"""Bundled next to each Python FMU's slave script (in ``resources/``), imported by the script
before it imports ``rapm_cosim``: :func:`import_rapm_cosim` chooses which ``rapm_cosim`` the
FMU runs and leaves the host's ``sys.path`` as it was.

pythonfmu runs every Python FMU of a process in one interpreter, so a slave script's
``import rapm_cosim`` gets the copy already in ``sys.modules`` if there is one. Which one:

* a copy already imported (the host's, or another FMU's), unless the folder it came from no
  longer exists: when that copy came from another FMU's extraction folder which the host has
  since deleted (as ``fmpy.simulate_fmu`` does after each run), its modules that were not
  loaded yet and its data files (the fuzzy surface table) are gone (the FMU failed at
  initialisation, "no shipped fuzzy control surface ..."), so it is forgotten
  (:func:`forget_deleted_rapm_cosim`);
* else the host's own package, when the host's ``sys.path`` (without this FMU's resources)
  finds one (an installed ``rapm_cosim``): the host and every FMU then run that one, and the
  host's later ``import rapm_cosim.study`` finds the whole package, not this FMU's lean copy;
* else this FMU's bundle, from ``resources/``.

The version check of ``rapm_cosim.fmu.slave`` deals with a copy of another version. This
FMU's resources folder is taken off ``sys.path`` again once ``rapm_cosim`` is imported (the
package's submodules are found through its own ``__path__``), here for the entry the script
added and by the slave's instantiation for the one pythonfmu adds, so a process the host
spawns later (a multiprocessing worker inherits ``sys.path``) never imports an FMU's copy.

``sys.path`` is never changed in place, only rebound to a new list
(:func:`remove_entry`): two FMUs instantiated at once from two threads import at the
same time, and importlib's path finder iterates the list it read from ``sys.path``. An entry
removed from under that loop, or the whole list swapped by a slice assignment, makes it skip
entries: the other FMU's import failed with "No module named 'threading'" (or ``string``,
``__future__``, its own slave module), 5 of 400 runs of tests/c_host/two_fmus.c under load.
"""

import importlib
import importlib.machinery
import itertools
import os
import sys


def forget_deleted_rapm_cosim() -> bool:
    """Forget ``rapm_cosim`` and its submodules if the folder they were imported from no
    longer exists; True if they were forgotten."""
    running = sys.modules.get("rapm_cosim")
    path = getattr(running, "__file__", None)
    if running is None or not path or os.path.exists(path):
        return False
    for name in [n for n in sys.modules if n == "rapm_cosim" or n.startswith("rapm_cosim.")]:
        del sys.modules[name]
    return True


def _same(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a or ".", b)
    except OSError:
        return False


def remove_entry(entry: str) -> None:
    """Take the first ``entry`` off ``sys.path`` (what ``sys.path.remove`` does) by binding a
    new list to ``sys.path``: a thread iterating the old one (an import under way) goes on
    undisturbed. Other code of ours that takes entries off follows the same rule
    (``rapm_cosim.common.python_modules.remove_from_sys_path``, which this prelude cannot
    import: it runs before the ``rapm_cosim`` to import is chosen)."""
    if entry in sys.path:
        path = sys.path.copy()
        path.remove(entry)
        sys.path = path


def import_rapm_cosim(here: str) -> None:
    """Import ``rapm_cosim`` for the slave script in the folder ``here`` (the module
    docstring says which copy), then take ``here`` off ``sys.path`` (the first entry, the
    one the script added)."""
    try:
        forget_deleted_rapm_cosim()
        if "rapm_cosim" not in sys.modules:
            ours = [p for p in sys.path if isinstance(p, str) and _same(p, here)]
            host = list(itertools.filterfalse(ours.__contains__, sys.path))
            if importlib.machinery.PathFinder.find_spec("rapm_cosim", host) is not None:
                sys.path = host  # the host's copy, not the one beside this script
                try:
                    importlib.import_module("rapm_cosim")
                finally:
                    # back in front, where pythonfmu and the script put them; what other
                    # threads inserted meanwhile stays
                    sys.path = ours + sys.path
            else:
                importlib.import_module("rapm_cosim")
    finally:
        remove_entry(here)
