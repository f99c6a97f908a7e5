"""FMU slave CtcIntegralController: the computed-torque controller with integral action on the tracking error.

A thin adapter: the FMI interface (inputs, outputs, parameters with units) is
declared by ``rapm_cosim.fmu.interface`` (see the README's port tables), the
work is done by ``rapm_cosim.fmu.components.CtcIntegralComponent``. The ``rapm_cosim`` package is
bundled in this FMU's resources folder, next to this script.
"""

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
sys.path.insert(0, _HERE)  # for the prelude beside this script: import_rapm_cosim takes it out again

from rapm_cosim_bundle import import_rapm_cosim  # noqa: E402

import_rapm_cosim(_HERE)  # the host's rapm_cosim if it has one, else this FMU's; sys.path as it was
from rapm_cosim.fmu.components import CtcIntegralComponent  # noqa: E402
from rapm_cosim.fmu.slave import ComponentSlave, keep_module_globals  # noqa: E402

keep_module_globals(globals())  # pythonfmu over-releases this namespace once per instantiation


class CtcIntegralController(ComponentSlave):
    component_class = CtcIntegralComponent
