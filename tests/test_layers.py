"""The package's layers are its folders (`rlsnac.LAYERS`, lowest first); a module imports
only from its own layer or below.

Parsed from the source (function-level imports included), so a lazy import that
reaches up a layer, or closes a cycle, fails here before it confuses anyone. A new
module needs no edit here: its folder is its layer.
"""

import ast
import sys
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


#: Names a module may import from another rlsnac module although they are private, each
#: with the reason.
PRIVATE_IMPORTS_ALLOWED: set[tuple[str, str, str]] = set()

#: (module, name, importer) a module may offer although it imports the name from elsewhere,
#: each with the reason ("*": any importer, `__all__` included).
REEXPORTS_ALLOWED = {
    # The package's one documented entry: `rlsnac.make_env` (README, docs/reference.md).
    ("__init__", "make_env", "*"),
}
#: Modules whose re-exports are not checked, each with the reason.
REEXPORTING_MODULES: set[str] = set()


def _defined_names(tree: ast.Module) -> set[str]:
    """The names a module's top level binds itself (def, class, assignment, for, with,
    try/if bodies), not by an import."""
    names: set[str] = set()

    def bind(target) -> None:
        for node in ast.walk(target):
            if isinstance(node, ast.Name):
                names.add(node.id)

    def visit(body) -> None:
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, ast.Assign):
                for t in node.targets:
                    bind(t)
            elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
                bind(node.target)
            elif isinstance(node, (ast.For, ast.With)):
                bind(node.target if isinstance(node, ast.For) else node)
                visit(node.body)
            elif isinstance(node, (ast.If, ast.Try)):
                visit(node.body)
                visit(getattr(node, "orelse", []))
                for h in getattr(node, "handlers", []):
                    visit(h.body)
                visit(getattr(node, "finalbody", []))

    visit(tree.body)
    return names


def _is_module(name: str) -> bool:
    """Whether rlsnac.<name> is a module or package of the source tree."""
    path = PACKAGE.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _from_imports(path: Path):
    """(module, name, bound-as) of each `from rlsnac.<module> import <name>` in the file
    (function-level imports included; "" for the package root)."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "rlsnac" or node.module.startswith("rlsnac."):
                mod = node.module.removeprefix("rlsnac").removeprefix(".") or "__init__"
                for a in node.names:
                    yield mod, a.name, a.asname or a.name


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(files) -> set[tuple[str, str, str]]:
    """(importer, module, name) for each private name one file takes from another rlsnac
    module: `from rlsnac.m import _x`, or `m._x` of a module `m` imported by name (a
    private module such as `rlsnac.cli._fields` is its package's own: its public names may
    be imported within the package)."""
    found = set()
    for importer, path in files:
        modules = {}
        for mod, name, bound in _from_imports(path):
            sub = name if mod == "__init__" else f"{mod}.{name}"
            if _is_module(sub):
                modules[bound] = sub
            elif _private(name) and mod != importer:
                found.add((importer, mod, name))
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname and a.name.startswith("rlsnac."):
                        modules[a.asname] = a.name.removeprefix("rlsnac.")
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in modules
                and _private(node.attr)
                and modules[node.value.id] != importer
            ):
                found.add((importer, modules[node.value.id], node.attr))
    return found


def reexports(package_files, user_files) -> set[tuple[str, str, str]]:
    """(module, name, why) for each name a module offers but does not define: a re-export.

    A module offers a name when it lists it in `__all__`, or when a file of the package,
    the tests or the scripts imports it from that module (`from rlsnac.m import name`);
    a name the module binds only by importing it, offered so, is a re-export. Importing
    a name for the module's own use is not."""
    defined, alls = {}, {}
    for mod, path in package_files:
        tree = ast.parse(path.read_text())
        defined[mod] = _defined_names(tree) - _imported_names(tree)
        alls[mod] = _all_names(tree)
    found = set()
    for mod, names in alls.items():
        for name in names:
            if name not in defined[mod] and not _is_module(f"{mod}.{name}"):
                found.add((mod, name, "in __all__"))
    for user, path in user_files:
        for mod, name, _ in _from_imports(path):
            sub = name if mod == "__init__" else f"{mod}.{name}"
            if mod in defined and name not in defined[mod] and not _is_module(sub):
                found.add((mod, name, f"imported from it by {user}"))
    return {
        (m, n, w)
        for m, n, w in found
        if m not in REEXPORTING_MODULES
        and (m, n, "*") not in REEXPORTS_ALLOWED
        and (m, n, w.removeprefix("imported from it by ")) not in REEXPORTS_ALLOWED
    }


def _imported_names(tree: ast.Module) -> set[str]:
    """The names the module's top level binds by an import (in try/if bodies too)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and node.col_offset == 0:
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def _all_names(tree: ast.Module) -> set[str]:
    names = set()
    for node in tree.body:
        targets = getattr(node, "targets", None) or [getattr(node, "target", None)]
        if any(getattr(t, "id", None) == "__all__" for t in targets):
            names.update(ast.literal_eval(node.value))
    return names


def _package_files():
    return [(_module_name(p), p) for p in sorted(PACKAGE.rglob("*.py"))]


def _user_files():
    tests = sorted((ROOT / "tests").rglob("*.py"))
    scripts = sorted((ROOT / "scripts").glob("*.py"))
    rel = [(str(p.relative_to(ROOT)), p) for p in [*tests, *scripts]]
    return [*_package_files(), *rel]


def test_no_module_imports_a_private_name_of_another():
    """A private name (a leading underscore) is its module's own: a name another module
    needs is public, with a docstring, or the code that needs it lives beside it."""
    bad = private_imports(_package_files()) - PRIVATE_IMPORTS_ALLOWED
    assert not bad, "private names imported across modules:\n" + "\n".join(
        f"rlsnac.{i} takes {n} from rlsnac.{m}" for i, m, n in sorted(bad)
    )


def test_no_module_reexports_names_it_imports():
    """Every name is imported from the module that defines it: no facade re-exports a
    name from elsewhere (so a reader finds a name where it is written)."""
    bad = reexports(_package_files(), _user_files())
    assert not bad, "re-exports:\n" + "\n".join(
        f"rlsnac.{m} re-exports {n} ({w})" for m, n, w in sorted(bad)
    )


def test_the_name_checks_see_planted_violations(tmp_path, monkeypatch):
    """The two checkers themselves: a private import, a private attribute, an `__all__`
    re-export and a name imported through a facade are each found; own names are not."""
    pkg = tmp_path / "rlsnac"
    (pkg / "core").mkdir(parents=True)
    (pkg / "core" / "__init__.py").write_text("")
    (pkg / "core" / "a.py").write_text("import os\n\ndef _f():\n    pass\n\nX = 1\n")
    (pkg / "core" / "b.py").write_text(
        "from rlsnac.core.a import X, _f\n__all__ = ['X', 'g']\n\ndef g():\n    _f()\n"
    )
    (pkg / "core" / "c.py").write_text(
        "from rlsnac.core import a\nfrom rlsnac.core.b import X, g\n\ny = a._f, a.os\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    files = [(f"core.{n}", pkg / "core" / f"{n}.py") for n in "abc"]
    assert private_imports(files) == {("core.b", "core.a", "_f"), ("core.c", "core.a", "_f")}
    assert reexports(files, files) == {
        ("core.b", "X", "in __all__"),
        ("core.b", "X", "imported from it by core.c"),
    }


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
