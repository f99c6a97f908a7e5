"""``python -m rapm_cosim``: the command line.

A signal that arrives while the command line is still being imported ends the process
with the same exit code and no traceback as one that arrives later: 130 (SIGINT), 143
(SIGTERM): the package's first lines (``rapm_cosim/__init__.py``) set the command's
start-up handlers (:func:`rapm_cosim.common.interrupts.start_command`);
:func:`~rapm_cosim.app.cli.main` then installs the real ones."""

from rapm_cosim.app.cli import entry

entry()
