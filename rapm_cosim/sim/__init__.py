"""The in-process simulation: closed loop, scenarios, metrics, the run folder.

May import: :mod:`rapm_cosim.common`, :mod:`rapm_cosim.model`, :mod:`rapm_cosim.control` and
the port names of :mod:`rapm_cosim.fmu.ports` (the loop names its columns as the FMUs do).
Never runs inside an FMU; no fmpy, no FMI.
"""
