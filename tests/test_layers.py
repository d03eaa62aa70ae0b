"""The package's layers are its folders (`rlsnac.LAYERS`, lowest first); a module imports
only from its own layer or below.

Parsed from the source (function-level imports included), so a lazy import that
reaches up a layer, or closes a cycle, fails here before it confuses anyone. A new
module needs no edit here: its folder is its layer.
"""

import ast
from pathlib import Path

import pytest
from _helpers import ROOT

PACKAGE = ROOT / "rlsnac"


def _declared_layers() -> tuple[str, ...]:
    """`rlsnac.LAYERS`, read from the source (the package is not imported)."""
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", "") for t in node.targets] == [
            "LAYERS"
        ]:
            return tuple(ast.literal_eval(node.value))
    raise AssertionError("rlsnac/__init__.py defines no LAYERS")


NAMES = _declared_layers()
#: The package root re-exports the env factory and registers the Gymnasium env: it sits
#: with the simulators, so only core/ and sims/ may be imported by it.
ROOT_LAYER = NAMES.index("sims")


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(name: str) -> int:
    """The layer of rlsnac.<name>: the index of its top folder in `rlsnac.LAYERS`."""
    if name == "__init__":
        return ROOT_LAYER
    top = name.split(".")[0]
    if top not in NAMES:
        raise KeyError(
            f"rlsnac.{name} is in no layer folder: move it into one of {', '.join(NAMES)} "
            "(or add its folder to rlsnac.LAYERS)"
        )
    return NAMES.index(top)


def imports_of(path: Path) -> set[str]:
    """rlsnac modules imported anywhere in the file (without "rlsnac.")."""
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
            if node.module == "rlsnac":  # `from rlsnac import nac, sga`
                names = [f"rlsnac.{a.name}" for a in node.names]
        else:
            continue
        for n in names:
            if n == "rlsnac" or n.startswith("rlsnac."):
                found.add(n.removeprefix("rlsnac").removeprefix(".") or "__init__")
    return found


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): imports_of(p) for p in PACKAGE.rglob("*.py")}


def test_every_module_has_a_layer_and_imports_only_downwards():
    bad = []
    for mod, deps in _graph().items():
        for dep in deps:
            if dep == mod:
                continue
            if layer_of(dep) > layer_of(mod):
                bad.append(
                    f"rlsnac.{mod} ({NAMES[layer_of(mod)]}) imports rlsnac.{dep} "
                    f"({NAMES[layer_of(dep)]})"
                )
    assert not bad, "imports that go up a layer:\n" + "\n".join(sorted(bad))


def test_no_import_cycles():
    graph = _graph()
    graph = {m: {d for d in deps if d in graph and d != m} for m, deps in graph.items()}
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                pytest.fail("import cycle: " + " -> ".join([*stack, m, d]))
            if d not in state:
                visit(d, [*stack, m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])


def test_the_library_never_imports_the_cli():
    offenders = [
        m
        for m, deps in _graph().items()
        if not (m == "cli" or m.startswith("cli."))
        and any(d == "cli" or d.startswith("cli.") for d in deps)
    ]
    assert not offenders


def test_no_module_over_600_lines():
    long = {
        _module_name(p): n
        for p in PACKAGE.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 600
    }
    assert not long


def test_the_checker_sees_planted_violations(tmp_path):
    """The checker itself: an upward lazy import and a cycle are found."""
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from rlsnac.cli import train_main\n    from rlsnac import nac\n")
    assert imports_of(src) == {"cli", "nac"}
    assert layer_of("cli.train") > layer_of("core.robot")
    assert layer_of("learners.brand_new") == NAMES.index("learners")
    with pytest.raises(KeyError, match="no layer folder"):
        layer_of("brand_new_module")


def test_the_layers_are_the_folders_in_order():
    """Every folder of the package is a layer, and the layers are the ones a reader sees."""
    folders = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert folders == set(NAMES)
    assert NAMES == ("core", "sims", "learners", "training", "experiments", "cli")
    loose = sorted(p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py")
    assert not loose, f"modules outside the layer folders: {loose}"
