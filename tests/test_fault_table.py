"""docs/howto-runs.md's table of faults names tests that exist."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tests_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {
        n.name for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.startswith("test")
    }


def test_every_test_the_fault_table_names_exists():
    page = (ROOT / "docs" / "howto-runs.md").read_text()
    table = page.split("### Faults tried, each with its test", 1)[1].split("\n## ", 1)[0]
    named = re.findall(r"`(tests/[\w/]+\.py)(?:::(\w+))?", table)
    assert len(named) >= 15
    for path, name in named:
        assert (ROOT / path).is_file(), path
        if name:
            assert name in _tests_of(ROOT / path), f"{path}::{name}"
