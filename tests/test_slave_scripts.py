"""The slave scripts of the Python FMUs are generated at build time from one template
(``fmu_src/component_slave.py.in``): one per component class of the FMU side, each defining
the model's slave class over that component, and the FMI 3.0 copy made from it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from rapm_cosim.build.sources import BUNDLE_PRELUDE, SLAVES, slave_dir, slave_script
from rapm_cosim.common.errors import ParameterError
from rapm_cosim.fmu.components import COMPONENTS


def _load(path: Path):  # type: ignore[no-untyped-def]
    name = f"generated_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(name, None)
    return module


def test_the_sources_hold_one_template_and_no_slave_script() -> None:
    assert not list(slave_dir().glob("*_fmu.py"))
    assert set(SLAVES) == set(COMPONENTS)
    assert SLAVES["RapmPlant"] == "rapm_plant_fmu.py" and SLAVES["CtcSampledController"] == "ctc_sampled_controller_fmu.py"


@pytest.mark.parametrize("model", sorted(COMPONENTS))
def test_a_generated_script_defines_the_model_s_slave_over_its_component(model: str, tmp_path: Path) -> None:
    from rapm_cosim.fmu.slave import ComponentSlave

    script = slave_script(model, tmp_path)
    assert script == tmp_path / SLAVES[model] and (tmp_path / BUNDLE_PRELUDE).is_file()
    saved = list(sys.path)
    module = _load(script)
    assert sys.path == saved  # the prelude takes the script's folder off sys.path again
    slaves = [v for v in vars(module).values() if isinstance(v, type) and issubclass(v, ComponentSlave)
              and v is not ComponentSlave]
    assert [s.__name__ for s in slaves] == [model]
    assert slaves[0].component_class is COMPONENTS[model]
    assert COMPONENTS[model].interface.description in (module.__doc__ or "")


def test_an_unknown_model_has_no_slave_script(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"model = 'RapmMotor' is invalid: expected a Python FMU: RapmPlant"):
        slave_script("RapmMotor", tmp_path)
    assert not list(tmp_path.iterdir())
