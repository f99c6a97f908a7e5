"""The FMU side: port names, interface declarations, the objects built from the parameters,
components, the pythonfmu slave adapter.

May import: :mod:`rapm_cosim.common`, :mod:`rapm_cosim.model`, :mod:`rapm_cosim.control`, numpy,
scipy and (in :mod:`rapm_cosim.fmu.slave` only) pythonfmu. Bundled in every FMU; never
imports the simulation, the master, the build or the commands, nor fmpy or matplotlib.
"""
