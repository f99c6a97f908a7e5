"""The FMUs in a clean environment, and FMUs of different rapm_cosim versions in one process.

A separate virtual environment (built once per module in a temporary directory) holds
only numpy, scipy, scikit-fuzzy, networkx, packaging and fmpy (at the versions installed
here, so that the comparison tests the FMUs and not a numpy upgrade) and no rapm_cosim
(nor pythonfmu: the FMUs bundle the part of it they need). pip runs with this machine's
configuration (configuration files and PIP_* variables are inherited). The closed loop runs
there from the built FMUs with plain fmpy calls (``tests/fmi_drive.py``, copied next to the
environment; it imports no rapm_cosim) and must equal the project's own co-simulation run.

Then two plant FMUs built from different rapm_cosim versions run in one clean process:
pythonfmu shares one interpreter and one ``sys.modules``, so the first ``rapm_cosim``
imported is the one every FMU runs; the slave refuses to instantiate on a version mismatch
(docs/cosimulation.md).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DRIVER = Path(__file__).with_name("fmi_drive.py")
PACKAGES = ("numpy", "scipy", "scikit-fuzzy", "networkx", "packaging", "fmpy")
MODELS = ("RapmPlant", "RoseTrajectory", "CtcController", "RafsmscController")
#: the modified copy of rapm_cosim: its plant reports x 1 mm further
OFFSET = 1e-3
PATCH_FROM = 'v["x"], v["y"], v["vx"], v["vy"] = self.plant.state\n'
PATCH_TO = PATCH_FROM + f'        v["x"] += {OFFSET!r}  # marker of the modified copy (tests/test_clean_env.py)\n'


@pytest.fixture(scope="module")
def clean_python(tmp_path_factory) -> Path:
    """A virtual environment with only PACKAGES (pinned to the versions installed here)."""
    where = tmp_path_factory.mktemp("clean_env")
    env_dir = where / "venv"
    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    pins = [f"{p}=={version(p)}" for p in PACKAGES]
    proc = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *pins],
                          capture_output=True, text=True, timeout=900, cwd=where, env=_clean_env())
    assert proc.returncode == 0, f"pip install {' '.join(pins)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return python


def _clean_env(**extra: str) -> dict[str, str]:
    """The environment for the clean interpreter: no PYTHONPATH, no virtualenv of ours."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory) -> Path:
    from rapm_cosim.build.fmus import build_all

    out = tmp_path_factory.mktemp("clean_fmus")
    build_all(out, models=MODELS)
    return out


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """Where the standalone script lives (a copy: nothing of the repository is on its path)."""
    d = tmp_path_factory.mktemp("clean_work")
    shutil.copy2(DRIVER, d / "fmi_drive.py")
    return d


def run_clean(python: Path, work: Path, command: str, tag: str, env: dict | None = None, **args) -> dict:
    args_file, out_file = work / f"{tag}.args.json", work / f"{tag}.out.json"
    args_file.write_text(json.dumps(args))
    proc = subprocess.run([str(python), str(work / "fmi_drive.py"), command, str(args_file), str(out_file)],
                          cwd=work, capture_output=True, text=True, timeout=600, env=_clean_env(**(env or {})))
    assert proc.returncode == 0, f"{command} in the clean environment exited with {proc.returncode}:\n" \
                                 f"{proc.stderr[-3000:]}"
    return json.loads(out_file.read_text())


def test_the_clean_environment_has_no_rapm_cosim(clean_python, work):
    proc = subprocess.run([str(clean_python), "-c", "import importlib.util as u, json; print(json.dumps("
                           "[u.find_spec(n) is not None for n in ('rapm_cosim', 'pythonfmu', 'fmpy', 'numpy')]))"],
                          cwd=work, capture_output=True, text=True, env=_clean_env(), timeout=60)
    assert json.loads(proc.stdout) == [False, False, True, True]
    assert "import rapm_cosim" not in DRIVER.read_text() and "from rapm_cosim" not in DRIVER.read_text()


@pytest.mark.parametrize("system,controller,scenario", [("rose-rafsmsc", "rafsmsc", "noise"),
                                                         ("rose-ctc", "ctc", "uncertain")])
def test_closed_loop_in_the_clean_environment_equals_the_project_run(
        tmp_path, clean_python, work, fmu_dir, system, controller, scenario):
    from rapm_cosim.app.runs import run_system
    from rapm_cosim.app.systems import STOP_TIME, scenario_parameters
    from rapm_cosim.common.results_csv import read_results

    params: dict[str, dict] = {"trajectory": {}, "controller": {}, "plant": {}}
    for key, value in scenario_parameters(scenario).items():
        comp, name = key.split(".", 1)
        params[comp][name] = value
    n_steps = round(STOP_TIME / 1e-3)
    csv = work / f"{system}-{scenario}.csv"
    info = run_clean(clean_python, work, "loop", f"loop-{system}-{scenario}", fmu_dir=str(fmu_dir),
                     controller=controller, params=params, n_steps=n_steps, csv=str(csv))
    # rapm_cosim was not importable before; after instantiation it is the bundled copy of the
    # first FMU instantiated (the trajectory)
    assert info["rapm_cosim_importable"] is False and info["rapm_cosim_loaded"] is None
    loaded = Path(info["rapm_cosim_loaded_after_init"])
    first = Path(info["unzip_dirs"]["trajectory"]).resolve()
    assert loaded.resolve() == first / "resources" / "rapm_cosim" / "__init__.py"

    assert run_system(system, tmp_path / "project", scenario=scenario, fmu_dir=fmu_dir).completed
    ref = read_results(tmp_path / "project" / "results.csv")
    clean = read_results(csv)
    assert len(clean["time"]) == len(ref["time"]) == n_steps + 1
    np.testing.assert_array_equal(clean["time"], ref["time"])
    for name in ("plant.x", "plant.y", "controller.tau_a1", "controller.tau_a2", "controller.tau_a3"):
        a, b = clean[name][:-1], ref[name][:-1]  # the torques are empty in the last row
        assert np.max(np.abs(a - b)) <= 1e-12, name
        # same FMUs, same numpy/scipy builds, same calls: bit for bit
        np.testing.assert_array_equal(a, b, err_msg=name)
    np.testing.assert_array_equal(clean["plant.x"], ref["plant.x"])


# ---------------------------------------------------------------------------- two versions
def _build_from_copy(tmp: Path, name: str, new_version: str | None) -> Path:
    """A plant FMU built from a copy of rapm_cosim whose plant reports x + OFFSET (and whose
    ``__version__`` is ``new_version`` if given), in a subprocess that imports the copy."""
    import rapm_cosim

    src = tmp / name
    shutil.copytree(ROOT / "rapm_cosim", src / "rapm_cosim", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(ROOT / "fmu_src", src / "fmu_src", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    comp = src / "rapm_cosim" / "fmu" / "components.py"
    text = comp.read_text()
    assert text.count(PATCH_FROM) == 1, "the plant's output line moved: update PATCH_FROM"
    comp.write_text(text.replace(PATCH_FROM, PATCH_TO))
    init = src / "rapm_cosim" / "__init__.py"
    text = init.read_text()
    if new_version is not None:
        old = f'__version__ = "{rapm_cosim.__version__}"'
        assert old in text
        text = text.replace(old, f'__version__ = "{new_version}"')
    init.write_text(text + f'\nMARKER = "{name}"\n')
    out = tmp / f"{name}_fmus"
    script = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "import rapm_cosim; assert rapm_cosim.__file__.startswith(sys.argv[1]), rapm_cosim.__file__\n"
        "from rapm_cosim.build.fmus import build_all\n"
        "build_all(sys.argv[2], models=('RapmPlant',))\n"
    )
    proc = subprocess.run([sys.executable, "-c", script, str(src), str(out)], cwd=tmp, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / "RapmPlant.fmu"


@pytest.fixture(scope="module")
def plant_versions(tmp_path_factory, fmu_dir) -> dict[str, Path]:
    """A: the project's plant FMU; B: built from a copy with another version and the x offset;
    C: built from a copy with the x offset but the same version."""
    import rapm_cosim

    tmp = tmp_path_factory.mktemp("versions")
    return {"A": fmu_dir / "RapmPlant.fmu",
            "B": _build_from_copy(tmp, "modified", f"{rapm_cosim.__version__}+collision-test"),
            "C": _build_from_copy(tmp, "samever", None)}


def _versions(python, work, tag, fmus, plants, allow_mixed=False, together=True) -> list[dict]:
    """Each FMU of ``fmus`` instantiated and stepped in one clean process, in order; ``together``:
    all alive until the last one has run, else each freed before the next."""
    specs = [{"path": str(plants[k]), "name": f"plant-{k}{i}", "n_steps": 20, "outputs": ["x", "y"],
              "inputs": {"tau_a1": 0.2, "tau_a2": -0.1, "tau_a3": 0.05}} for i, k in enumerate(fmus)]
    r = run_clean(python, work, "versions", tag, fmus=specs, allow_mixed=allow_mixed, together=together)
    assert r["rapm_cosim_importable"] is False
    return r["runs"]


def test_the_fmus_record_their_rapm_cosim_version(plant_versions):
    from fmpy import read_model_description

    import rapm_cosim

    assert read_model_description(str(plant_versions["A"])).version == rapm_cosim.__version__
    assert read_model_description(str(plant_versions["B"])).version == f"{rapm_cosim.__version__}+collision-test"
    assert read_model_description(str(plant_versions["C"])).version == rapm_cosim.__version__


def test_the_first_rapm_cosim_imported_runs_every_fmu(clean_python, work, plant_versions):
    import rapm_cosim

    # each alone: B's own code reports x + OFFSET
    (a_alone,) = _versions(clean_python, work, "A-alone", "A", plant_versions)
    (b_alone,) = _versions(clean_python, work, "B-alone", "B", plant_versions)
    assert b_alone["marker"] == "modified" and b_alone["rapm_cosim_version"].endswith("+collision-test")
    assert Path(b_alone["rapm_cosim_file"]).is_relative_to(b_alone["unzip_dir"])
    assert b_alone["outputs"][0] - a_alone["outputs"][0] == pytest.approx(OFFSET, abs=1e-12)
    assert b_alone["outputs"][1] == a_alone["outputs"][1]

    # A then B in one process, A still alive (the version check overridden): B runs A's rapm_cosim
    a, b = _versions(clean_python, work, "A-then-B", "AB", plant_versions, allow_mixed=True)
    assert a["outputs"] == a_alone["outputs"]
    assert b["instantiate"] == "ok" and b["outputs"] == a_alone["outputs"]  # no offset: not its own code
    assert b["marker"] is None and b["rapm_cosim_version"] == rapm_cosim.__version__
    assert Path(b["rapm_cosim_file"]).is_relative_to(a["unzip_dir"])
    assert any(s == 1 and "bundles rapm_cosim" in m and "running anyway" in m for s, m in b["log"])

    # B then A: A runs B's code
    b, a = _versions(clean_python, work, "B-then-A", "BA", plant_versions, allow_mixed=True)
    assert a["marker"] == "modified" and Path(a["rapm_cosim_file"]).is_relative_to(b["unzip_dir"])
    assert a["outputs"] == b_alone["outputs"]


def test_an_fmu_instantiated_after_the_last_one_was_freed_runs_its_own_code(clean_python, work, plant_versions):
    """A freed, then B: no instance of A is alive when B is instantiated, and A's modules
    (its copy of rapm_cosim) left sys.modules when it was freed, so B imports and runs its own
    bundle (no version refusal, its offset); and the same the other way round."""
    (a_alone,) = _versions(clean_python, work, "A-alone-again", "A", plant_versions)
    (b_alone,) = _versions(clean_python, work, "B-alone-again", "B", plant_versions)
    a, b = _versions(clean_python, work, "A-freed-then-B", "AB", plant_versions, together=False)
    assert a["outputs"] == a_alone["outputs"] and Path(a["rapm_cosim_file"]).is_relative_to(a["unzip_dir"])
    assert b["instantiate"] == "ok" and b["marker"] == "modified"
    assert Path(b["rapm_cosim_file"]).is_relative_to(b["unzip_dir"]) and b["outputs"] == b_alone["outputs"]
    b, a = _versions(clean_python, work, "B-freed-then-A", "BA", plant_versions, together=False)
    assert a["marker"] is None and a["outputs"] == a_alone["outputs"]


def test_a_second_rapm_cosim_version_is_refused_at_instantiation(clean_python, work, plant_versions):
    import rapm_cosim

    a, b, a2 = _versions(clean_python, work, "A-B-refused", "ABA", plant_versions)
    assert a["instantiate"] == "ok"
    assert b["instantiate"].startswith("exception: Failed to instantiate")
    (fatal,) = [m for s, m in b["log"] if s == 4]
    assert f"bundles rapm_cosim {rapm_cosim.__version__}+collision-test" in fatal
    assert f"already runs rapm_cosim {rapm_cosim.__version__}" in fatal and "separate processes" in fatal
    assert a2["instantiate"] == "ok" and a2["outputs"] == a["outputs"]  # the process carries on


def test_same_version_with_other_files_runs_with_a_warning(clean_python, work, plant_versions):
    a, c = _versions(clean_python, work, "A-then-C", "AC", plant_versions)
    assert c["instantiate"] == "ok" and c["outputs"] == a["outputs"]  # A's code, not C's offset
    warnings = [m for s, m in c["log"] if s == 1]
    assert any("whose files differ" in m and "components.py" in m for m in warnings), c["log"]


SIMULATE_ONE_AFTER_THE_OTHER = """
import json, sys
import fmpy
out = []
for fmu in sys.argv[2:]:
    r = fmpy.simulate_fmu(fmu, stop_time=0.05)  # extracts into a temporary folder, deletes it after
    out.append([[float(v) for v in row] for row in r])
open(sys.argv[1], "w").write(json.dumps(out))
"""


@pytest.mark.parametrize("first,second", [("RapmPlant", "RafsmscController"), ("RoseTrajectory", "CtcController")])
def test_fmpy_simulate_fmu_runs_two_of_our_fmus_one_after_the_other(clean_python, work, fmu_dir, first, second):
    """``fmpy.simulate_fmu`` deletes each FMU's extraction after its run. The second FMU then
    found the first one's rapm_cosim in sys.modules, imported from the deleted folder, and
    failed at initialisation (RafsmscController: "no shipped fuzzy control surface"); the
    slave scripts now forget a deleted copy (fmu_src/rapm_cosim_bundle.py). The second FMU's
    results must be those of a process that runs it alone."""
    script = work / "simulate_two.py"
    script.write_text(SIMULATE_ONE_AFTER_THE_OTHER)
    results = {}
    for tag, fmus in (("both", [first, second]), ("alone", [second])):
        out = work / f"{first}_{second}_{tag}.json"
        proc = subprocess.run([str(clean_python), str(script), str(out), *(str(fmu_dir / f"{m}.fmu") for m in fmus)],
                              cwd=work, capture_output=True, text=True, timeout=300, env=_clean_env())
        assert proc.returncode == 0, f"{tag}: exit {proc.returncode}\n{proc.stderr[-3000:]}"
        results[tag] = json.loads(out.read_text())
    assert len(results["both"][1]) == 51
    assert results["both"][1] == results["alone"][0]
