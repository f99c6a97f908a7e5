"""The shipped tuning report (docs/studies/tune.md), its document (tune.json), its parameter
sets (tuned-*.ssv) and README.md's answer section are one: the markdown is what
:func:`rapm_cosim.study.tune_report.markdown` writes for the document, the README's section
is what :func:`~rapm_cosim.study.tune_report.readme_section` writes for it, and every set the
document names is shipped with its values (docs/studies/fingerprints.json ties tune.md to the
command that regenerates all of it)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rapm_cosim.study.tune_report import (
    README_BEGIN,
    README_END,
    README_SECTION,
    markdown,
    readme_difference,
    readme_section,
    with_readme_section,
)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "studies"


@pytest.fixture(scope="module")
def doc() -> dict:
    return json.loads((DOCS / "tune.json").read_text())


def test_the_documented_report_is_what_the_generator_writes_for_its_document(doc: dict) -> None:
    assert markdown(doc) == (DOCS / "tune.md").read_text(), "regenerate: rapm-cosim tune --out out/tune --workers 2"


def test_the_readme_answer_is_what_the_generator_writes_for_the_shipped_report(doc: dict) -> None:
    readme = (ROOT / "README.md").read_text()
    assert readme_difference(readme, doc) is None, readme_difference(readme, doc)
    assert readme_section(doc) in readme
    # after `rapm-cosim tune --out out/tune`, the section it wrote is the README's
    produced = ROOT / "out" / "tune" / README_SECTION
    if produced.exists():
        assert produced.read_text() in readme, "copy out/tune/readme_section.md into README.md"


def test_a_readme_whose_answer_differs_is_caught(doc: dict) -> None:
    readme = (ROOT / "README.md").read_text()
    section = readme_section(doc)
    first = section.splitlines()[5]  # the table's first row: condition, noise, winner, margin, ...
    edited = readme.replace(section, section.replace(first, first.replace(" | ", " | and more ", 1), 1))
    assert edited != readme and readme_difference(edited, doc) is not None
    assert readme_difference(readme.replace(README_END, ""), doc) is not None
    assert readme_difference(readme.replace(section, section.replace("\n", "\n\n", 1)), doc) is not None
    assert README_BEGIN in section and README_END in section
    assert with_readme_section(edited, doc) == readme  # what fixes it


def test_every_set_the_report_names_is_shipped_with_its_values(doc: dict) -> None:
    from rapm_cosim.master.ssp.reader import read_parameter_values

    files = {r["file"] for r in doc["reproduce"]}
    assert files == {p.name for p in DOCS.glob("tuned-*.ssv")}
    assert len(files) == len(doc["results"]) == len(doc["controllers"]) * len(doc["weights"]) * len(doc["conditions"])
    by_file = {f"tuned-{r['controller']}-{r['condition']}-w_tv{r['w_tv']:g}.ssv": r for r in doc["results"]}
    for f in files:
        values = read_parameter_values(DOCS / f)
        assert {k: float(v) for k, v in values.items()} == pytest.approx(by_file[f]["params"], rel=1e-12), f


def test_the_report_answers_for_every_condition_and_noise_level_and_says_where_rafsmsc_loses(doc: dict) -> None:
    conds = {c["tag"] for c in doc["conditions"]}
    assert {"h1ms-omega1", "h4ms-omega1", "h1ms-omega2.5"} <= conds
    assert {(a["condition"], a["noise"]) for a in doc["answer"]} == {(c, n) for c in conds for n in (False, True)}
    text = (DOCS / "tune.md").read_text()
    for a in doc["answer"]:
        assert a["winners"] in text
        assert any(s.startswith("rafsmsc ") for s in a["rafsmsc"])
    assert all(r["status"] in ("converged", "budget", "infeasible") for r in doc["results"])


def test_an_answer_found_by_another_weights_search_is_named_and_is_no_worse_than_that_searchs_own_best(
        doc: dict) -> None:
    """Every answer is at most the J its own search reached (its curve's last point); one that is
    another weight's point says whose, in tune.md's searches table."""
    md = (DOCS / "tune.md").read_text()
    taken = [r for r in doc["results"] if r.get("found_by") is not None]
    assert taken, "the shipped tuning pools no answer: this test checks nothing"
    for r in doc["results"]:
        assert r["objective"] <= r["history"][-1][1]
        row = f"| {r['condition']} | {r['controller']} | {r['w_tv']:g} | {r['default_objective']:.4g} | {r['objective']:.4g}"
        note = "" if r.get("found_by") is None else f" (a point of the w_tv {r['found_by']:g} search)"
        assert row + note + " |" in md, row
    for r in taken:
        assert r["found_by"] != r["w_tv"] and r["objective"] < r["history"][-1][1]


def test_the_shipped_check_is_of_the_shipped_tuning_and_its_restart_rows_add_up(doc: dict) -> None:
    """docs/studies/tune_check.md checks the tuning tune.json records: each restart row's first seed
    is the training seed and its J the J tune.json gives that search; every search of a
    restarted controller has a row; the verdict, the tuner's excess over the best seed and the
    counts under the table follow from the row's J (5 %)."""
    from rapm_cosim.study.tune import KNOBS, TRAINING
    from rapm_cosim.study.tune_check import AGREE, GRID_MAX_KNOBS

    md = (DOCS / "tune_check.md").read_text()
    tags = {c["describe"]: c["tag"] for c in doc["conditions"]}
    js = {(r["controller"], r["condition"], r["w_tv"]): r["objective"] for r in doc["results"]}
    restarted = {k for k in js if len(KNOBS[k[0]]) > GRID_MAX_KNOBS}
    rows = [line.strip("|").split(" | ") for line in md.splitlines()
            if line.startswith("| ") and line.count(" | ") == 7 and not line.startswith("| controller")]
    assert rows, "tune_check.md has no restart table"
    seen = set()
    for controller, condition, w_tv, seeds, objectives, stops, excess, verdict in (
            [c.strip() for c in row] for row in rows):
        key = (controller, tags[condition], float(w_tv))
        seen.add(key)
        j = [float(x) for x in objectives.split(", ")]
        assert int(seeds.split(", ")[0]) == TRAINING.seed and len(j) == len(seeds.split(", ")) >= 3
        assert j[0] == pytest.approx(js[key], rel=5e-4), key
        assert all(s in ("converged", "budget", "infeasible") for s in stops.split(", ")), key
        spread = max(j) / min(j) - 1  # of J rounded to 4 digits: 1e-3 either side of the 5 %
        if verdict == "agree":
            assert spread <= AGREE + 1e-3, key
        else:
            assert verdict.startswith("disagree (") and spread >= AGREE - 1e-3, key
        if excess == "0 (the best)":
            assert j[0] == min(j), key
        else:  # J printed to 4 digits: the excess to 0.1 % either side
            assert j[0] / min(j) - 1 == pytest.approx(float(excess.rstrip("%")) / 100, abs=1e-3), key
    assert seen == restarted
    agree = sum(r[-1].strip() == "agree" for r in rows)
    own = sum(r[-2].strip() == "0 (the best)" or float(r[-2].strip().rstrip("%")) <= 100 * AGREE for r in rows)
    assert (f"The seeds agree within 5% in {agree} of {len(rows)} searches; the tuner's own answer is within 5% "
            f"of the best seed's J in {own} of {len(rows)}.") in md
