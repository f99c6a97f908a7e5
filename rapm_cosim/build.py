"""Build the project's FMUs (what ``build_fmus.py`` and ``rapm-cosim build`` run).

Each FMU bundles the FMU-side part of the ``rapm_cosim`` package in its
``resources/`` folder, so it needs nothing of this repository at run time, only
the third-party packages (numpy, scipy; scikit-fuzzy is not imported at run time
because the fuzzy control surface is shipped precomputed). The modelDescription
gets units, output dependencies and a default experiment from
:mod:`rapm_cosim.fmi_interface`, and ``canGetAndSetFMUstate`` /
``canSerializeFMUstate`` (the slaves save their complete internal state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from .fmi_interface import INTERFACES
from .fmu_build import Experiment, build_fmu
from .python_loader import install_python_loader

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = Path(__file__).resolve().parent
SLAVES = {
    "RapmPlant": "rapm_plant_fmu.py",
    "RoseTrajectory": "rose_trajectory_fmu.py",
    "CtcController": "ctc_controller_fmu.py",
    "RafsmscController": "rafsmsc_controller_fmu.py",
}
#: native FMUs (C, compiled with the system C compiler by :mod:`rapm_cosim.native_build`)
NATIVE = ("RapmPlantNative",)
#: parts of the package that never run inside an FMU (they import fmpy, pythonfmu's
#: builder or matplotlib, or are command-line tools)
NOT_BUNDLED = ("master", "cli.py", "build.py", "fmu_build.py", "plot.py", "paper.py", "systems.py", "cosim_run.py",
               "export.py", "check_swap.py", "native_build.py", "python_loader.py",
               "compare.py", "*.egg-info")


def slave_dir() -> Path:
    d = ROOT / "fmu_src"
    if not d.is_dir():
        raise FileNotFoundError(f"{d} not found: build the FMUs from a source checkout of rapm-cosim "
                                "(pip install -e .)")
    return d


def build_all(out_dir: Path | str = "fmus", models: tuple[str, ...] = (*SLAVES, *NATIVE),
              log: Callable[[str], None] = lambda m: None) -> dict[str, Path]:
    """Build the FMUs named in ``models`` into ``out_dir``; returns model name -> .fmu path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    built = {}
    for name in models:
        if name in NATIVE:
            from .native_build import build_native_plant

            built[name] = build_native_plant(out)
            log(f"built {built[name]}")
            continue
        iface = INTERFACES[name]
        start, stop, step = iface.default_experiment
        path = build_fmu(
            slave_dir() / SLAVES[name], out, [PACKAGE],
            dependencies={o: list(d) for o, d in iface.dependencies.items()},
            units={v.name: v.unit for v in iface.variables if v.unit and v.type == "Real"},
            default_experiment=Experiment(start_time=start, stop_time=stop, step_size=step),
            handle_state=True, serialize_state=True, exclude=NOT_BUNDLED)
        install_python_loader(path, name)  # runs in hosts without Python, exits cleanly
        log(f"built {path}")
        built[name] = path
    return built
