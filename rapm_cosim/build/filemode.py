"""File modes of what the builds write: an FMU is created with the user's umask.

The builds write to a temporary file and rename it into place; ``tempfile.mkstemp`` makes
that file ``-rw-------`` whatever the umask, so a shared FMU folder would be unreadable to
others. :func:`apply_umask` gives the file the mode a plain ``open(path, "w")`` would
(``-rw-r--r--`` with the usual umask 022).
"""

from __future__ import annotations

import os
from pathlib import Path


def current_umask() -> int:
    """The process's umask (read by setting it and setting it back).

    Returns
    -------
    int
        The umask, e.g. ``0o022``.
    """
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def apply_umask(path: Path | str) -> Path:
    """Set ``path``'s mode to ``0o666`` less the umask (a regular, non-executable file).

    Parameters
    ----------
    path : Path or str
        The file.

    Returns
    -------
    Path
        ``path``.
    """
    p = Path(path)
    os.chmod(p, 0o666 & ~current_umask())
    return p
