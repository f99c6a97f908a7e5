"""The system C compiler (the build's native FMUs and loaders, the master's C loop)."""

from __future__ import annotations

import os
import shlex
import shutil


def c_compiler() -> list[str] | None:
    """The system C compiler as a command: ``$CC`` (split as a shell would), else the first
    of cc, gcc, clang on PATH; None if there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shlex.split(cc)
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return [found]
    return None
