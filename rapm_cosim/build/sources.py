"""Where the FMU sources are: the slave scripts and the C sources of ``fmu_src/``.

In a source checkout they are ``fmu_src/`` beside the package; in an installed
distribution the same files travel as ``rapm_cosim/build/fmu_src`` (see
``pyproject.toml``), so an installed wheel can build FMUs too.
"""

from __future__ import annotations

from pathlib import Path

from rapm_cosim.common.compiler import c_compiler

__all__ = ["PACKAGE", "SLAVES", "c_compiler", "slave_dir"]

#: the ``rapm_cosim`` package folder
PACKAGE = Path(__file__).resolve().parent.parent
#: model name -> slave script in the FMU sources
SLAVES = {
    "RapmPlant": "rapm_plant_fmu.py",
    "RoseTrajectory": "rose_trajectory_fmu.py",
    "CtcController": "ctc_controller_fmu.py",
    "RafsmscController": "rafsmsc_controller_fmu.py",
    "CtcIntegralController": "ctc_integral_controller_fmu.py",
    "CtcSampledController": "ctc_sampled_controller_fmu.py",
    "RafsmscSampledController": "rafsmsc_sampled_controller_fmu.py",
}


def slave_dir() -> Path:
    """The folder of the FMU sources (slave scripts, ``native/``)."""
    for d in (PACKAGE.parent / "fmu_src", PACKAGE / "build" / "fmu_src"):
        if (d / SLAVES["RapmPlant"]).is_file():
            return d
    raise FileNotFoundError(f"the FMU sources (fmu_src/) are neither in {PACKAGE.parent} nor in {PACKAGE / 'build'}: "
                            "reinstall rapm-cosim")
