"""rapm-cosim: a redundantly actuated planar parallel manipulator as FMI co-simulation parts.

Importing the package is cheap and side-effect free: it imports neither fmpy nor
matplotlib (those live in :mod:`rapm_cosim.master`, :mod:`rapm_cosim.app.plot` and
:mod:`rapm_cosim.app.cli`).
"""

__version__ = "0.1.0"
