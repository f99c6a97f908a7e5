"""Every module of the package is at most :data:`MAX_LINES` lines long: a longer one holds more
than one topic, and is split by topic."""

from __future__ import annotations

from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rapm_cosim"
MAX_LINES = 500

#: the modules over the limit today (package-relative paths); the list only shrinks
OVER_THE_LIMIT: frozenset[str] = frozenset()


def line_counts(root: Path) -> dict[str, int]:
    """package-relative path -> its number of lines, for every ``.py`` file under ``root``."""
    return {p.relative_to(root).as_posix(): len(p.read_text(encoding="utf-8").splitlines())
            for p in root.rglob("*.py") if "__pycache__" not in p.parts}


def test_no_module_is_over_the_limit():
    counts = line_counts(PACKAGE)
    over = {name: n for name, n in counts.items() if n > MAX_LINES and name not in OVER_THE_LIMIT}
    assert over == {}, f"split these by topic (at most {MAX_LINES} lines each): {over}"


def test_the_list_of_exceptions_names_only_modules_still_over_the_limit():
    counts = line_counts(PACKAGE)
    assert sorted(name for name in OVER_THE_LIMIT if counts.get(name, 0) <= MAX_LINES) == []


def test_the_count_sees_a_long_module(tmp_path: Path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "long.py").write_text("x = 1\n" * (MAX_LINES + 1))
    (tmp_path / "short.py").write_text("x = 1\n" * MAX_LINES)
    assert line_counts(tmp_path) == {"sub/long.py": MAX_LINES + 1, "short.py": MAX_LINES}
