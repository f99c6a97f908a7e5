"""Build the project's FMUs (what ``build_fmus.py`` and ``rapm-cosim build`` run).

Each Python FMU bundles the FMU-side packages of ``rapm_cosim`` (:data:`BUNDLED`: the
shared base, the model, the controllers and the FMU adapters) in its ``resources/``
folder, so it needs nothing of this repository at run time, only the third-party
packages (numpy, scipy; scikit-fuzzy is not imported at run time because the fuzzy
control surface is shipped precomputed). The modelDescription gets units, output
dependencies and a default experiment from :mod:`rapm_cosim.fmu.interface`, and
``canGetAndSetFMUstate`` / ``canSerializeFMUstate`` (the slaves save their complete
internal state).

The slave scripts come from ``fmu_src/`` of a source checkout, or from the copy that
travels in the installed distribution (``rapm_cosim/build/fmu_src``), so an installed
wheel can build FMUs too.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rapm_cosim.build.python_loader import install_python_loader
from rapm_cosim.build.pythonfmu_build import ALWAYS_EXCLUDED, Experiment, build_fmu
from rapm_cosim.build.sources import PACKAGE, SLAVES, slave_dir
from rapm_cosim.fmu.interface import INTERFACES

#: native FMUs (C, compiled with the system C compiler by :mod:`rapm_cosim.build.native`)
NATIVE = ("RapmPlantNative",)
#: what a pythonfmu FMU needs of its host, appended to its modelDescription ``description``
#: (what ``fmpy info`` prints); the native plant needs nothing
HOST_REQUIREMENTS = ("Python FMU (pythonfmu 0.7): needs a Python 3.10+ host environment with numpy and "
                     "scipy importable (pip install numpy scipy); the rest is bundled in resources/")
#: what of ``rapm_cosim`` goes into a Python FMU: the FMU-side layers, nothing else
BUNDLED = ("__init__.py", "common", "model", "control", "fmu")


@contextmanager
def staged_package() -> Iterator[Path]:
    """A temporary copy of ``rapm_cosim`` holding only :data:`BUNDLED`."""
    with tempfile.TemporaryDirectory(prefix="rapm_bundle_") as tmp:
        dest = Path(tmp) / PACKAGE.name
        dest.mkdir()
        for member in BUNDLED:
            src = PACKAGE / member
            if src.is_dir():
                shutil.copytree(src, dest / member, ignore=shutil.ignore_patterns(*ALWAYS_EXCLUDED))
            else:
                shutil.copy2(src, dest / member)
        yield dest


def build_all(out_dir: Path | str = "fmus", models: tuple[str, ...] = (*SLAVES, *NATIVE),
              log: Callable[[str], None] = lambda m: None) -> dict[str, Path]:
    """Build the FMUs named in ``models`` into ``out_dir``; returns model name -> .fmu path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    built = {}
    for name in models:
        if name in NATIVE:
            from rapm_cosim.build.native import build_native_plant

            built[name] = build_native_plant(out)
            log(f"built {built[name]}")
            continue
        iface = INTERFACES[name]
        start, stop, step = iface.default_experiment
        with staged_package() as package:
            path = build_fmu(
                slave_dir() / SLAVES[name], out, [package],
                dependencies={o: list(d) for o, d in iface.dependencies.items()},
                units={v.name: v.unit for v in iface.variables if v.unit and v.type == "Real"},
                default_experiment=Experiment(start_time=start, stop_time=stop, step_size=step),
                handle_state=True, serialize_state=True,
                description=f"{iface.description}. {HOST_REQUIREMENTS}")
        install_python_loader(path, name)  # runs in hosts without Python, exits cleanly
        log(f"built {path}")
        built[name] = path
    return built


def ensure_fmus(fmu_dir: Path, log: Callable[[str], None] = lambda m: None) -> None:
    """Build the Python FMUs the shipped systems use into ``fmu_dir`` unless they are there,
    and the native plant if it is missing and a C compiler is at hand (else a warning to ``log``)."""
    from rapm_cosim.build.native import NativeBuildError

    missing = [m for m in SLAVES if not (fmu_dir / f"{m}.fmu").exists()]
    if missing:
        log(f"building {', '.join(missing)} into {fmu_dir} (rapm-cosim build)")
        build_all(fmu_dir, tuple(missing))
    native = [m for m in NATIVE if not (fmu_dir / f"{m}.fmu").exists()]
    if native:
        try:
            build_all(fmu_dir, tuple(native))
        except NativeBuildError as exc:
            log(f"warning: the native plant was not built (the shipped systems do not need it): {exc}")
