"""The user's surface: the Python API, units, Markdown tables that render, links that resolve,
the CLI's help pages, file modes, the auto-build, the FMUs' self-description."""

from __future__ import annotations

import json
import logging
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import rapm_cosim as rc
from rapm_cosim.app import api
from rapm_cosim.app.cli import build_parser, main
from rapm_cosim.app.compare import comparison_markdown
from rapm_cosim.common.units import read_units, units_path

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


# ----------------------------------------------------------------------- the API


def test_the_package_gives_the_api_lazily(run_process):
    """``import rapm_cosim`` loads none of its modules (nor numpy); the API names appear on use."""
    code = ("import sys, rapm_cosim as rc; "
            "assert not [m for m in sys.modules if m.startswith('rapm_cosim.') or m in ('numpy', 'fmpy')], "
            "sorted(sys.modules); rc.Metrics; assert 'rapm_cosim.app.api' in sys.modules; print(rc.__version__)")
    out = run_process([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == rc.__version__
    assert sorted(rc.API_NAMES) == sorted(api.__all__)
    assert rc.run is api.run
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        rc.nope  # noqa: B018


def test_simulate_returns_results_with_units_and_typed_metrics(tmp_path):
    run = rc.simulate("rafsmsc", "uncertain", tmp_path / "r", stop_time=0.6)
    assert run.completed and run.runner == "in-process"
    assert run.results.unit("plant.x") == "m" and run.results.unit("controller.tau_a1") == "N.m"
    assert run.results.unit("time") == "s" and run.results.unit("controller.eps_term_x") == "N"
    assert isinstance(run.metrics, rc.Metrics)
    assert rc.Metrics.unit_of("rms_e") == "m" and rc.Metrics.unit_of("tv_rate_tau1") == "N.m/s"
    assert run.stop_time == 0.6 and run.last_time == pytest.approx(0.6)
    # the files: the sidecar names every column, metrics.json carries units
    units = read_units(tmp_path / "r" / "results.csv")
    header = (tmp_path / "r" / "results.csv").read_text().splitlines()[0].split(",")
    assert list(units) == header and all(units[c] for c in header if c != "controller.rho_hat")
    info = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert info["units"]["rms_e"] == "m" and info["units"]["stop_time"] == "s"
    again = rc.read_run(tmp_path / "r")
    assert again.metrics == run.metrics
    np.testing.assert_array_equal(again.results["plant.x"], run.results["plant.x"])
    assert "uncertain" in run.summary() and "mm" in run.summary()


def test_to_pandas_round_trips_and_carries_units(tmp_path):
    pd = pytest.importorskip("pandas")
    run = rc.simulate("ctc", "nominal", tmp_path, stop_time=0.05)
    df = run.results.to_pandas()
    assert df.attrs["units"]["plant.y"] == "m"
    np.testing.assert_array_equal(df["plant.y"].to_numpy(), run.results["plant.y"])
    read = pd.read_csv(tmp_path / "results.csv")  # the CSV is plain: pandas reads it as it is
    np.testing.assert_array_equal(read["plant.vx"].to_numpy(), run.results["plant.vx"])


def test_to_pandas_without_pandas_raises_the_packages_error(monkeypatch):
    run = rc.simulate("ctc", "nominal", stop_time=0.01)
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(rc.MissingDependencyError, match="rapm-cosim\\[pandas\\]"):
        run.results.to_pandas()


def test_a_failed_run_raises_with_the_partial_run(tmp_path, monkeypatch):
    from rapm_cosim.model.disturbance import ForceProfile
    from rapm_cosim.sim.scenarios import SCENARIOS, Scenario

    monkeypatch.setitem(SCENARIOS, "shove", Scenario("shove", "a 300 N push", disturbance=ForceProfile(
        pulse_fx=300.0, pulse_start=0.1, pulse_duration=1.0)))
    with pytest.raises(rc.RunFailedError, match="plant failed") as info:
        rc.simulate("ctc", "shove", tmp_path, stop_time=1.0)
    partial = info.value.run
    assert not partial.completed and len(partial.results) > 100
    assert partial.last_time == partial.results.time[-1] < 1.0 == partial.stop_time
    assert not rc.simulate("ctc", "shove", stop_time=1.0, check=False).completed


def test_metrics_json_and_the_sidecar_units_are_in_si():
    from rapm_cosim.fmu.column_units import column_unit
    from rapm_cosim.sim.metrics import metric_unit

    assert column_unit("trajectory.ay_d") == "m/s2" and column_unit("plant.q_a1") == "rad"
    assert metric_unit("max_contour_settled") == "m" and metric_unit("tv_tau3") == "N.m"
    assert units_path("d/results.csv") == Path("d/results.units.json")


# ----------------------------------------------------------------------- README example


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- api example[^>]*-->\s*```python\n(.*?)```", text, re.S)
    assert m, "README.md has no ```python block after <!-- api example -->"
    return m.group(1)


def test_the_readme_example_runs(tmp_path, fmu_dir):
    """The README's Python example, as printed, in a folder whose ./fmus holds the built FMUs.
    In a child process: a Python FMU's library unloaded under a later garbage collection must
    fail this test, not the test session."""
    (tmp_path / "fmus").symlink_to(fmu_dir, target_is_directory=True)
    script = tmp_path / "example.py"
    script.write_text(_readme_example())
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "rose-rafsmsc / uncertain / gauss-seidel" in out.stdout
    assert (tmp_path / "out" / "api" / "figures" / "fig4.png").exists()
    assert (tmp_path / "out" / "api" / "run" / "results.units.json").exists()


# ----------------------------------------------------------------------- Markdown


def _cells(line: str) -> int:
    body = line.strip()
    body = body[1:] if body.startswith("|") else body
    body = body[:-1] if body.endswith("|") and not body.endswith("\\|") else body
    return len(re.split(r"(?<!\\)\|", body))


def _tables(text: str) -> list[tuple[int, int, list[int]]]:
    """(header cells, delimiter cells, cells of each body row) of each GFM table markdown-it finds."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark").enable("table")
    lines = text.splitlines()
    found = []
    for tok in md.parse(text):
        if tok.type == "table_open":
            a, b = tok.map
            rows = lines[a:b]
            found.append((_cells(rows[0]), _cells(rows[1]), [_cells(r) for r in rows[2:] if r.strip()]))
    return found


def _table_like_blocks(text: str) -> int:
    """Header-then-delimiter line pairs in the source (outside fenced code)."""
    n, fenced, prev = 0, False, ""
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        if not fenced and re.fullmatch(r"\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?", line.strip()) and "|" in prev:
            n += 1
        prev = line
    return n


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_every_markdown_table_in_the_docs_renders(path):
    text = path.read_text()
    tables = _tables(text)
    assert len(tables) == _table_like_blocks(text)
    for head, delim, rows in tables:
        assert head == delim and all(r == head for r in rows), (path, head, delim, rows)


def test_the_generated_comparison_table_renders():
    m = {"completed": True, "bounded": True, "rms_e": 1e-4, "max_e": 2e-4, "rms_e_settled": 1e-4,
         "rms_contour": 1e-5, "max_contour": 2e-5, "rms_contour_settled": 1e-5,
         **{f"max_tau{i}": 0.2 for i in (1, 2, 3)}, **{f"tv_rate_tau{i}": 0.3 for i in (1, 2, 3)}}
    text = comparison_markdown("t", "cmd", {"uncertain": {"ctc": m, "rafsmsc": dict(m, rms_e=2e-5)}})
    [(head, delim, rows)] = _tables(text)
    assert head == delim == 11 and rows == [11, 11]


def test_the_compare_log_has_enough_digits(tmp_path, caplog):
    from rapm_cosim.app.compare import run_comparison

    caplog.set_level(logging.INFO, logger="rapm_cosim")
    run_comparison(tmp_path, controllers=("rafsmsc",), scenarios=("nominal",), stop_time=0.05)
    lines = [r.getMessage() for r in caplog.records if r.name == "rapm_cosim.app.compare"]
    assert "0.0000 mm" not in lines[0] and re.search(r"RMS e +\d\.\d+e-\d+ mm", lines[0])


#: every page a link can be in or point to: the README, the reference docs, the studies' guide and reports
PAGES = [*DOCS, *sorted((ROOT / "docs" / "studies").glob("*.md"))]

_FENCED = re.compile(r"^```.*?^```", re.M | re.S)


def _anchors(path: Path) -> set[str]:
    """The fragments a link into a Markdown page can name: GitHub's slug of each heading (lower
    case, punctuation but ``-`` and ``_`` dropped, blanks as ``-``, ``-1``, ``-2`` for repeats)."""
    seen: dict[str, int] = {}
    anchors = set()
    for heading in re.findall(r"^#{1,6} +(.+?) *$", _FENCED.sub("", path.read_text()), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")
        anchors.add(slug if slug not in seen else f"{slug}-{seen[slug]}")
        seen[slug] = seen.get(slug, 0) + 1
    return anchors


def _broken_links(path: Path) -> list[str]:
    """Each relative link of a page whose file does not exist, lies outside the repository, or
    whose ``#fragment`` is no heading of the Markdown page it names."""
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", _FENCED.sub("", path.read_text())):
        if re.match(r"[a-z]+:", target):
            continue
        name, _, fragment = target.partition("#")
        resolved = (path.parent / name).resolve() if name else path
        if not resolved.exists():
            broken.append(f"{target}: no such file")
        elif ROOT not in resolved.parents and resolved != ROOT:
            broken.append(f"{target}: outside the repository")
        elif fragment and resolved.suffix == ".md" and fragment not in _anchors(resolved):
            broken.append(f"{target}: no heading #{fragment} in {resolved.name}")
    return broken


@pytest.mark.parametrize("path", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_in_the_docs_resolves_to_a_file_and_heading_inside_the_repository(path):
    assert not _broken_links(path), (path.name, _broken_links(path))
    assert "../shared" not in path.read_text()


#: a repository path in a code span (``rapm_cosim/master/c_loop.c``), with an optional ``::test_name``
_REPO_PATH = re.compile(r"`((?:rapm_cosim|tests|scripts|benchmarks|fmu_src|docs|\.ci)/[\w./-]+?)\.?(?:::(\w+)[^`]*)?`")


@pytest.mark.parametrize("path", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_repository_file_and_test_the_docs_name_exists(path):
    """The files the docs name in code spans are in the repository (what git ignores, the
    folders ``.ci/run`` makes, aside), and a ``tests/test_x.py::name`` names a test there."""
    ignored = {ln.strip().rstrip("/") for ln in (ROOT / ".gitignore").read_text().splitlines()}
    missing = []
    for name, test in _REPO_PATH.findall(path.read_text()):
        target = ROOT / name
        if name.rstrip("/") in ignored:
            continue
        if not target.exists():
            missing.append(name)
        elif test and not re.search(rf"^def {test}\(", target.read_text(), re.M):
            missing.append(f"{name}::{test}")
    assert not missing, (path.name, missing)


def _resolves(dotted: str) -> bool:
    """``rapm_cosim.a.b.name``: a module, or an attribute of the longest module prefix."""
    import importlib

    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for part in parts[i:]:
            if not hasattr(obj, part):
                return False
            obj = getattr(obj, part)
        return True
    return False


@pytest.mark.parametrize("path", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_python_name_the_docs_give_exists(path):
    """``rapm_cosim.study.engine.local_dask_cluster`` and ``rc.read_run`` in the docs are names
    of the package (a logger's name, "the `rapm_cosim.master.fmu` logger", aside)."""
    text = path.read_text()
    dotted = {m.group(1) for m in re.finditer(r"`(rapm_cosim(?:\.\w+)+)`(?!\s+logger)", text)}
    missing = sorted(n for n in dotted if not _resolves(n))
    missing += sorted({f"rc.{n}" for n in re.findall(r"\brc\.([A-Za-z_]\w*)", text) if not hasattr(rc, n)})
    assert not missing, (path.name, missing)


def test_the_readme_links_every_generated_study_report():
    reports = {p.name for p in (ROOT / "docs" / "studies").glob("*.md")} - {"README.md"}
    linked = {Path(t).name for t in re.findall(r"\]\(docs/studies/([^)#\s]+)", (ROOT / "README.md").read_text())}
    assert reports and reports <= linked, reports - linked


def test_the_link_check_sees_a_missing_file_a_missing_heading_and_a_way_out(tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "b.md").write_text("# The B page\n## Step 1: `run`, then?\n## Step 1: `run`, then?\n")
    page = tmp_path / "a.md"
    page.write_text("[ok](b.md#the-b-page) [ok](b.md#step-1-run-then-1) [ok](#the-a-page) [web](https://x.org/#y)\n"
                    "# The A page\n[x](c.md) [y](b.md#step-2) [z](#nowhere) [w](../outside.md)\n"
                    "```\n[not a link](d.md)\n```\n")
    (tmp_path.parent / "outside.md").write_text("")
    assert _broken_links(page) == ["c.md: no such file", "b.md#step-2: no heading #step-2 in b.md",
                                   "#nowhere: no heading #nowhere in a.md", "../outside.md: outside the repository"]


#: a reference to a section by its name, as the docs and the code write it: docs/x.md, "Name"
_SECTION_REFERENCE = re.compile(r"((?:docs/)?[\w/]+\.md)\)?,? \"([^\"]{3,80})\"")


def _section_leads(path: Path) -> list[str]:
    """What a reference to a section of a page can name: its headings, and the bold or plain
    first words of its paragraphs and list items (``**Which Python: ...**``, ``Signals before ...``)."""
    text = _FENCED.sub("", path.read_text())
    leads = re.findall(r"^#{1,6} +(.+?) *$", text, re.M) + re.findall(r"^(?:- )?\*\*([^*]+)\*\*", text, re.M)
    leads += re.findall(r"^([A-Z][^.\n]{2,80})\.", text, re.M)
    return [lead.replace("`", "").lower() for lead in leads]


def _section_references(source: Path) -> list[tuple[Path, str]]:
    refs = []
    for doc, name in _SECTION_REFERENCE.findall(source.read_text()):
        name = re.sub(r"\s+#?\s*", " ", name)  # a name wrapped onto a comment's next line
        beside = source.parent / doc
        refs.append((beside if beside.is_file() else ROOT / doc if doc.startswith("docs/") else ROOT / "docs" / doc, name))
    return refs


_SOURCES = [*PAGES, *sorted(ROOT.glob("rapm_cosim/**/*.py")), *sorted(ROOT.glob("tests/*.py")),
            *sorted(ROOT.glob("scripts/*.py")), *sorted(ROOT.glob("benchmarks/*.py"))]


def test_every_section_the_docs_and_the_code_name_is_a_section_of_that_page():
    """``docs/cosimulation.md, "Lenient reading"`` in a page, a docstring or a comment names a
    heading or a paragraph's lead of that page: a renamed section fails here."""
    refs = [(src, page, name) for src in _SOURCES if src.name != "test_surface.py"
            for page, name in _section_references(src) if page.suffix == ".md" and "out/" not in str(page)]
    assert len(refs) >= 15
    missing = [(src.relative_to(ROOT).as_posix(), page.name, name) for src, page, name in refs
               if not page.is_file() or not any(lead.startswith(name.lower()) for lead in _section_leads(page))]
    assert not missing, missing


# ----------------------------------------------------------------------- the CLI


def test_version(capsys):
    assert main(["--version"]) == 0  # main() returns argparse's exit code, it never raises
    assert capsys.readouterr().out.strip() == f"rapm-cosim {rc.__version__}"


def test_every_help_page_has_an_example_and_every_option_its_default():
    import argparse

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        page = p.format_help()
        assert "examples:\n  rapm-cosim " + name in page, name
        for action in p._actions:
            if not action.option_strings or action.help == argparse.SUPPRESS or "-h" in action.option_strings:
                continue
            text = p._get_formatter()._get_help_string(action) or ""
            assert action.required or "default" in text, (name, action.option_strings, text)


def test_fmu_swaps_are_looked_up_in_the_fmu_dir(tmp_path):
    from rapm_cosim.app.runs import resolve_fmus

    (tmp_path / "Their.fmu").write_bytes(b"")
    out = resolve_fmus({"plant": "Their.fmu", "controller": "missing.fmu"}, tmp_path)
    assert out == {"plant": str(tmp_path / "Their.fmu"), "controller": "missing.fmu"}


def test_the_auto_build_writes_what_build_writes(tmp_path, monkeypatch):
    """ensure_built (run, paper, export) writes the shipped .ssd files as build does."""
    import rapm_cosim.build.fmus as fmus
    from rapm_cosim.app.building import ensure_built, shipped_ssd_paths

    monkeypatch.setattr(fmus, "ensure_fmus", lambda d, models=None: None)
    written = ensure_built(tmp_path)
    # 2 x 5 shipped, 2 x 4 all-native, 3 x 5 controller variants (rafsmsc-sampled, ctc-integral, ctc-sampled)
    assert sorted(written) == sorted(shipped_ssd_paths(tmp_path)) and len(written) == 33
    assert all(p.exists() for p in written)
    assert ensure_built(tmp_path) == []  # nothing missing: nothing written


# ----------------------------------------------------------------------- file modes


def test_rewritten_fmu_archives_get_the_umask_mode(tmp_path):
    """The pythonfmu post-processing rewrites the archive through mkstemp (0600): the result
    must have the mode a plain open() gives."""
    from rapm_cosim.build.pythonfmu_build import patch_model_description

    fmu = tmp_path / "A.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="2.0"><ModelVariables/></fmiModelDescription>')
        zf.writestr("resources/other.txt", "kept")
    old = os.umask(0o022)
    try:
        patch_model_description(fmu, description="y")
        assert fmu.stat().st_mode & 0o777 == 0o644
        os.umask(0o007)
        patch_model_description(fmu, description="z")
        assert fmu.stat().st_mode & 0o777 == 0o660
    finally:
        os.umask(old)
    with zipfile.ZipFile(fmu) as zf:  # rewritten, the other members as they were
        assert 'description="z"' in zf.read("modelDescription.xml").decode() and zf.read("resources/other.txt") == b"kept"


def test_built_fmus_are_readable_by_others_and_describe_their_host(fmu_dir):
    from fmpy import read_model_description

    for fmu in fmu_dir.glob("*.fmu"):
        assert fmu.stat().st_mode & 0o044 == 0o044 or os.umask(os.umask(0)) & 0o044, fmu
        desc = read_model_description(str(fmu)).description
        if fmu.stem.endswith("Native"):
            assert "Python" not in desc
        else:
            assert "Python 3.10+" in desc and "numpy" in desc and "scipy" not in desc, desc  # what the bundled code imports


def test_a_controller_fmu_runs_alone_with_its_start_values(fmu_dir, tmp_path):
    """``fmpy simulate CtcController.fmu --output-interval 0.001``: no input given."""
    code = ("import fmpy, sys, numpy as np; "
            "r = fmpy.simulate_fmu(sys.argv[1], output_interval=0.001); "
            "assert len(r) == 6284 and np.isfinite(r['tau_a1']).all(); print(r['time'][-1])")
    out = subprocess.run([sys.executable, "-c", code, str(fmu_dir / "CtcController.fmu")], capture_output=True,
                         text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert float(out.stdout.strip()) == pytest.approx(6.283)


def test_a_run_records_units_fmus_and_both_stop_times(fmu_dir, tmp_path):
    run = rc.run("rose-ctc", tmp_path / "r", fmu_dir=fmu_dir, fmus={"plant": "RapmPlantNative.fmu"}, stop_time=0.2005)
    assert run.fmus["plant"] == str((fmu_dir / "RapmPlantNative.fmu").resolve())
    assert set(run.fmus) == {"trajectory", "controller", "plant"}
    assert run.stop_time == 0.2005 and run.last_time == pytest.approx(0.2)
    units = read_units(tmp_path / "r" / "results.csv")
    assert units["plant.x"] == "m" and units["controller.tau_a1"] == "N.m" and units["time"] == "s"
    header = (tmp_path / "r" / "results.csv").read_text().splitlines()[0].split(",")
    assert list(units) == header
    assert "rose-ctc / nominal / gauss-seidel" in run.summary() and str(tmp_path / "r") in run.summary()


def test_export_takes_an_ssd(fmu_dir, tmp_path):
    from rapm_cosim.app.building import write_systems

    [ssd] = [p for p in write_systems(fmu_dir) if p.name == "rose-ctc-offset.ssd"]
    ssp = rc.export(ssd, tmp_path / "a.ssp")
    with zipfile.ZipFile(ssp) as zf:
        assert "SystemStructure.ssd" in zf.namelist()
    run = rc.run(ssp, tmp_path / "r", stop_time=0.1)
    assert run.completed and run.fmus["plant"].startswith(str(ssp))
