"""Where the FMU sources are, and the slave scripts of the Python FMUs generated from them.

``fmu_src/`` holds the C sources (``native/``, ``loader/``), the prelude bundled beside each
slave script (``rapm_cosim_bundle.py``) and the one template of the slave scripts
(``component_slave.py.in``): :func:`slave_script` writes a Python FMU's script from it at build
time, for each component of :data:`rapm_cosim.fmu.components.COMPONENTS` (its model name, its
component class, its interface's description). In a source checkout they are ``fmu_src/``
beside the package; in an installed distribution the same files travel as
``rapm_cosim/build/fmu_src`` (see ``pyproject.toml``), so an installed wheel can build FMUs too.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from string import Template

from rapm_cosim.common.compiler import c_compiler
from rapm_cosim.fmu.components import COMPONENTS

__all__ = ["BUNDLE_PRELUDE", "PACKAGE", "SLAVES", "SLAVE_TEMPLATE", "c_compiler", "script_name", "slave_dir",
           "slave_script"]

#: the ``rapm_cosim`` package folder
PACKAGE = Path(__file__).resolve().parent.parent
#: the template of every slave script, in the FMU sources
SLAVE_TEMPLATE = "component_slave.py.in"
#: bundled beside each slave script: forgets a deleted copy of rapm_cosim before the script imports it
BUNDLE_PRELUDE = "rapm_cosim_bundle.py"


def script_name(model: str) -> str:
    """The file name of ``model``'s slave script (``RapmPlant`` -> ``rapm_plant_fmu.py``): its
    module name in the FMU (``resources/slavemodule.txt``)."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", model).lower() + "_fmu.py"


#: model name -> the file name of its slave script (one per component class)
SLAVES = {model: script_name(model) for model in COMPONENTS}


def slave_dir() -> Path:
    """The folder of the FMU sources (the slave template, the prelude, ``native/``, ``loader/``)."""
    for d in (PACKAGE.parent / "fmu_src", PACKAGE / "build" / "fmu_src"):
        if (d / SLAVE_TEMPLATE).is_file():
            return d
    raise FileNotFoundError(f"the FMU sources (fmu_src/) are neither in {PACKAGE.parent} nor in {PACKAGE / 'build'}: "
                            "reinstall rapm-cosim")


def slave_script(model: str, dest_dir: Path | str) -> Path:
    """Write the slave script of the Python FMU ``model`` (:data:`SLAVES`) into ``dest_dir``,
    with the prelude (:data:`BUNDLE_PRELUDE`) beside it, which the script imports; returns the
    script's path. An unknown model is refused naming the known ones."""
    from rapm_cosim.common.errors import ParameterError

    if model not in COMPONENTS:
        raise ParameterError("model", model, f"a Python FMU: {', '.join(COMPONENTS)}")
    component = COMPONENTS[model]
    text = Template((slave_dir() / SLAVE_TEMPLATE).read_text(encoding="utf-8")).substitute(
        model=model, component=component.__name__, summary=component.interface.description)
    dest = Path(dest_dir)
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy2(slave_dir() / BUNDLE_PRELUDE, dest / BUNDLE_PRELUDE)
    script = dest / SLAVES[model]
    script.write_text(text, encoding="utf-8")
    return script
