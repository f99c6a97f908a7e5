"""The controllers: contour error, computed torque (eq. 26), RAFSMSC (eqs. 9-24), fuzzy system.

May import: :mod:`rapm_cosim.common`, :mod:`rapm_cosim.model`, numpy, scipy and (offline, to
rebuild the fuzzy table) scikit-fuzzy. Bundled in the controller FMUs.
"""
