"""``python -m rapm_cosim``: the command line."""

import sys

from rapm_cosim.app.cli import main

sys.exit(main())
