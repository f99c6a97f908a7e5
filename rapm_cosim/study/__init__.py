"""Batch studies: many runs of one base system, one per variation, in parallel.

A study is a table of variations (parameter grids, seeded distributions, scenario and
controller lists) over a base (the in-process loop of :mod:`rapm_cosim.sim` or an
``.ssd``/``.ssp`` co-simulated by :mod:`rapm_cosim.master`); the engine runs them serially,
in a process pool or on Dask, records each run's parameters and metrics (or its failure)
in one table and resumes a rerun where it stopped.

May import: :mod:`rapm_cosim.common`, :mod:`rapm_cosim.model`, :mod:`rapm_cosim.control`,
:mod:`rapm_cosim.fmu`, :mod:`rapm_cosim.sim`, :mod:`rapm_cosim.build`,
:mod:`rapm_cosim.master` and itself (never :mod:`rapm_cosim.app`). Only its plotting module
imports matplotlib; nothing here prints.
"""
