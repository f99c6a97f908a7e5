"""rapm-cosim: a redundantly actuated planar parallel manipulator as FMI co-simulation parts.

The Python API (:mod:`rapm_cosim.app.api`) is reachable from the package itself::

    import rapm_cosim as rc

    run = rc.run("rose-rafsmsc", scenario="uncertain")
    print(run.summary(), run.metrics.rms_e, run.results.unit("plant.x"))

Importing the package is cheap and side-effect free: the API's names are loaded on first
attribute access (module ``__getattr__``), so ``import rapm_cosim`` imports neither numpy,
fmpy nor matplotlib, nor any of its own modules.

The package logs through the standard :mod:`logging` module, under the ``rapm_cosim`` logger
(what is being built, each run of a comparison, a lock taken over; the FMUs' own messages
under ``rapm_cosim.master.fmu``). A :class:`logging.NullHandler` on that logger keeps it
silent unless the application configures logging; the command line shows INFO and above.

One exception to "side-effect free": when this process is the ``rapm-cosim`` command itself
(the console script, or ``python -m rapm_cosim``), the package's first lines set the
command's start-up handlers (:func:`rapm_cosim.common.interrupts.start_command`): SIGINT and
SIGTERM end it at once with 130/143 and no output until the command installs its real
handlers; the import of the command line would otherwise end by the signal's default
(SIGTERM) or with a KeyboardInterrupt traceback (SIGINT). What comes before these lines is
CPython's own start-up; see docs/cosimulation.md, "Signals".
"""

from __future__ import annotations

import sys as _sys

# python -m rapm_cosim (argv[0] is "-m" while the package is imported), or the console script
if (_sys.argv[:1] == ["-m"] and any(a == "-m" and b.split(".")[0] == "rapm_cosim"
                                    for a, b in zip(_sys.orig_argv, _sys.orig_argv[1:]))) \
        or _sys.argv[0].replace("\\", "/").rsplit("/", 1)[-1].split(".")[0] == "rapm-cosim":
    try:  # the signal module imports nothing CPython has not loaded at start-up
        from rapm_cosim.common.interrupts import start_command as _start_command

        _start_command()
    except KeyboardInterrupt:  # a SIGINT before the handlers: nothing exists yet, leave quietly
        import os as _os  # loaded at start-up

        _os._exit(130)

import importlib as _importlib
import logging as _logging

_logging.getLogger(__name__).addHandler(_logging.NullHandler())

__version__ = "0.1.0"

#: the names of :mod:`rapm_cosim.app.api`, loaded on first access
API_NAMES = (
    "Metrics", "MissingDependencyError", "Results", "Run", "RunFailedError", "build", "check_swap",
    "compare", "export", "montecarlo_plants", "paper", "plot_fuzzy", "plot_runs", "read_run", "run", "simulate",
)

__all__ = ["__version__", *API_NAMES]


def __getattr__(name: str) -> object:
    if name in API_NAMES:
        value = getattr(_importlib.import_module("rapm_cosim.app.api"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rapm_cosim' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The package's public names and its dunders: not the modules and helpers it imports."""
    return sorted({*(n for n in globals() if n.startswith("__")), *__all__, "API_NAMES"})
