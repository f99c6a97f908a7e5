"""``python -m rapm_cosim``: the command line."""

from rapm_cosim.app.cli import entry

entry()
