"""Build every FMU of rapm-cosim into one folder (default ./fmus), with the shipped systems.

    python build_fmus.py [--out DIR]

Same as ``rapm-cosim build``.
"""

import sys

from rapm_cosim.app.cli import main

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))
