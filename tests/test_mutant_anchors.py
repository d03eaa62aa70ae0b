"""The mutation check's anchors (tests/mutants/run.py): every planted bug still finds its
code, and an anchor follows a definition that moves to another file.

The check itself takes minutes (`python -m tests.mutants`); this part is instant, so a
refactor that strands a mutant fails the ordinary suite at once.
"""

import pytest
from mutants.run import MUTANTS, ROOT, AnchorError, Mutant, index, resolve


def test_every_mutant_finds_its_code_once():
    defs = index()
    for m in MUTANTS:
        texts = resolve(m, defs)
        assert texts, m.name
        for rel, text in texts.items():
            assert text != (ROOT / rel).read_text(), (m.name, rel)


def _tree(tmp_path, files):
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return tmp_path


BODY = "def step(x):\n    return x + 1\n\n\nclass Box:\n    size: int = 3\n"
MUTANT = Mutant("m", "plus becomes minus", (("step", "x + 1", "x - 1"),), ("t",))


def test_an_anchor_follows_its_definition_to_another_file(tmp_path):
    here = _tree(tmp_path / "a", {"rlsnac/old.py": BODY, "rlsnac/other.py": "y = 1 + 1\n"})
    assert resolve(MUTANT, index(here), here) == {"rlsnac/old.py": BODY.replace("+", "-")}
    moved = _tree(tmp_path / "b", {"rlsnac/sims/new.py": "import os\n\n\n" + BODY})
    assert resolve(MUTANT, index(moved), moved) == {
        "rlsnac/sims/new.py": "import os\n\n\n" + BODY.replace("+", "-")
    }
    # A class-level field is a definition too.
    field = Mutant("f", "", (("Box.size", "= 3", "= 4"),), ("t",))
    assert resolve(field, index(moved), moved)["rlsnac/sims/new.py"].endswith("size: int = 4\n")


def test_a_renamed_definition_or_a_text_twice_is_refused(tmp_path):
    renamed = _tree(tmp_path / "a", {"rlsnac/m.py": BODY.replace("def step", "def advance")})
    with pytest.raises(AnchorError, match="no definition named 'step'"):
        resolve(MUTANT, index(renamed), renamed)
    twice = _tree(tmp_path / "b", {"rlsnac/m.py": BODY, "tools/t.py": BODY})
    with pytest.raises(AnchorError, match="occurs 2 times in step"):
        resolve(MUTANT, index(twice), twice)
    # Only the anchor's own text counts: the same text elsewhere in the file is left alone.
    other = _tree(tmp_path / "c", {"rlsnac/m.py": "z = 2\nw = z + 1\n\n\n" + BODY})
    assert resolve(MUTANT, index(other), other)["rlsnac/m.py"].startswith("z = 2\nw = z + 1\n")
