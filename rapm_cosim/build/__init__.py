"""Building the FMUs: pythonfmu post-processing, the native plant, ``build_all`` and ``ensure_fmus``.

May import: :mod:`rapm_cosim.common`, :mod:`rapm_cosim.model`, :mod:`rapm_cosim.fmu`, pythonfmu's
builder and fmpy (validation, headers). Never imports the simulation, the master or the
commands.
"""
