"""docs/reference.md's folder tree (a line per module) against the package: a module added
or moved shows up here until the tree is updated."""

from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rlsnac"


def test_the_readme_tree_lists_every_module():
    """docs/reference.md's folder tree names every module of the package, and nothing else."""
    readme = (PACKAGE.parent / "docs" / "reference.md").read_text()
    block = readme.split("```text\nrlsnac/\n", 1)[1].split("```", 1)[0]
    listed, folder = set(), ""
    for line in block.splitlines():
        name = line.strip().split()[0]
        depth = (len(line) - len(line.lstrip())) // 2
        if name.endswith("/") and depth == 1:
            folder = name
        elif name.endswith(".py"):
            listed.add(folder + name)
        elif name.endswith("/"):
            listed.add(folder + name)  # a sub-package, listed as a whole
    actual = {
        str(p.relative_to(PACKAGE))
        for p in PACKAGE.glob("*/*.py")
        if p.name != "__init__.py" and not p.parent.name.startswith("_")
    }
    subpackages = {
        f"{p.parent.parent.name}/{p.parent.name}/" for p in PACKAGE.glob("*/*/__init__.py")
    }
    cli = {m for m in actual if m.startswith("cli/")}  # the cli is listed as one line
    assert listed == (actual - cli) | subpackages
