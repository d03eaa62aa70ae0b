"""The package's layers, lowest first; a module imports only from its own layer or below.

Parsed from the source (function-level imports included), so a lazy import that
reaches up a layer, or closes a cycle, fails here before it confuses anyone.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rlsnac"

#: module (dotted, without "rlsnac.") or package prefix ending in "." -> layer.
LAYERS = {
    # base: robot and config primitives
    "errors": 0, "spec": 0, "io": 0, "rng": 0, "validate": 0, "limit.store": 0,
    "statefile": 0,
    # simulators
    "kinematic": 1, "crawler": 1, "envs": 1, "stickfigure": 1, "gym_env": 1,
    # learners
    "policy": 2, "learner": 2, "nac": 2, "nac_robust": 2, "sga": 2, "qlearn": 2,
    "baselines": 2,
    # composition: the compiled loop, the registry, the run config
    "fused": 3, "registry": 3, "config": 3,
    # training
    "train": 4, "rundir": 4, "execution": 4, "workerinit": 4, "wholetrial": 4,
    # experiments
    "experiments": 5, "ablation": 5, "compare": 5, "sweep": 5, "plots": 5, "render": 5,
    "benchmark": 5, "limit": 5, "limit.": 5,
    # command line
    "cli": 6, "cli.": 6,
    # the package root only sets MUJOCO_GL, registers the Gymnasium env, re-exports make_env
    "__init__": 3,
}  # fmt: skip
NAMES = ["base", "simulators", "learners", "composition", "training", "experiments", "cli"]


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(name: str) -> int:
    if name in LAYERS:
        return LAYERS[name]
    prefixes = [p for p in LAYERS if p.endswith(".") and name.startswith(p)]
    if not prefixes:
        raise KeyError(f"rlsnac.{name} has no layer in tests/test_layers.py: add it")
    return LAYERS[max(prefixes, key=len)]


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
    assert layer_of("cli.train") > layer_of("spec")
    with pytest.raises(KeyError, match="no layer"):
        layer_of("brand_new_module")
