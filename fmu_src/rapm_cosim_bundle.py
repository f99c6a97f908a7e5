"""Bundled next to each Python FMU's slave script (in ``resources/``), imported by the script
before it imports ``rapm_cosim``.

pythonfmu runs every Python FMU of a process in one interpreter, so a slave script's
``import rapm_cosim`` gets the copy already in ``sys.modules`` if there is one. When that
copy came from another FMU's extraction folder which the host has since deleted (as
``fmpy.simulate_fmu`` does after each run), its modules that were not loaded yet and its
data files (the fuzzy surface table) are gone: the FMU failed at initialisation
("no shipped fuzzy control surface ..."). :func:`forget_deleted_rapm_cosim` forgets such a
copy, so that this FMU imports its own from ``resources/``. A copy that still exists (the
host's own, or a live FMU's) is left alone: the version check of
``rapm_cosim.fmu.slave`` deals with those.
"""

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
