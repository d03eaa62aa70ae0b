"""The package reads nothing of the checkout: no README.md, docs/, renders/ or scripts/, and
no source tree found through `Path(__file__).parents[k]`. Installed from a wheel there is no
checkout around it; what the package reads is its own (rlsnac/data/, rlsnac/sims/models/).
"""

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rlsnac"

#: Names of the checkout's files and folders outside the package.
CHECKOUT = ("README", "renders", "timings.json", "docs", "scripts", "tools", "models/")


def _path_strings(tree: ast.AST):
    """(line, text) of each string that is part of a path expression: an operand of `/`,
    or an argument of open(), Path(), glob() or a `.joinpath()`."""
    for node in ast.walk(tree):
        parts = []
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
            parts = [node.left, node.right]
        elif isinstance(node, ast.Call):
            f = node.func
            name = (
                f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            )
            if name in ("open", "Path", "glob", "rglob", "joinpath"):
                parts = list(node.args)
        for p in parts:
            if isinstance(p, ast.Constant) and isinstance(p.value, str):
                yield p.lineno, p.value


def test_no_package_module_finds_the_checkout():
    """No `.parents[k]` at all, and no path built from a name of the checkout."""
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        rel = path.relative_to(PACKAGE.parent)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute)
                    and node.value.attr == "parents"):  # fmt: skip
                bad.append(f"{rel}:{node.lineno}: .parents[...]")
        for line, text in _path_strings(tree):
            if any(name in text for name in CHECKOUT):
                bad.append(f"{rel}:{line}: a path of the checkout, {text!r}")
    assert bad == []


def test_the_check_sees_a_checkout_read():
    """The check above finds the reads it is for (so it cannot pass by finding nothing)."""
    code = (
        'TIMINGS = Path(__file__).parents[2] / "renders" / "timings.json"\n'
        'text = open("README.md").read()\n'
        'pages = ROOT.glob("docs/*.md")\n'
    )
    tree = ast.parse(code)
    assert {t for _, t in _path_strings(tree)} == {
        "renders",
        "timings.json",
        "README.md",
        "docs/*.md",
    }
    assert any(isinstance(n, ast.Subscript) and getattr(n.value, "attr", "") == "parents"
               for n in ast.walk(tree))  # fmt: skip


def test_the_package_alone_imports_and_reads_its_own_data(tmp_path):
    """A copy of the package (links followed, as a wheel holds it) in a folder without the
    checkout: every module imports, and the committed limits, the comparison's seconds and
    the MuJoCo model are read from the copy."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "rlsnac", symlinks=False,
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    modules = sorted(
        ".".join(p.relative_to(site).with_suffix("").parts).removesuffix(".__init__")
        for p in (site / "rlsnac").rglob("*.py")
    )
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        "import rlsnac\n"
        "from rlsnac.core.limits_file import known_limit\n"
        "from rlsnac.experiments.comparison import COMPARE_SECONDS, expected_seconds\n"
        "from rlsnac.sims.mujoco_model import MODEL_PATH\n"
        "print(rlsnac.__file__)\n"
        "print(known_limit('kinematic'), known_limit('mujoco'))\n"
        "print(expected_seconds('kinematic', ['nac'], {'nac': 1}, 100_000)['nac'])\n"
        "print(MODEL_PATH, MODEL_PATH.stat().st_size > 1000)\n"
        "try:\n"
        "    import tools\n"
        "    print('tools importable')\n"
        "except ImportError:\n"
        "    print('no tools')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    where, limits, eta, model, tools = out.stdout.splitlines()[-5:]
    assert Path(where).is_relative_to(site)
    from rlsnac.core.limits_file import known_limit
    from rlsnac.experiments.comparison import expected_seconds

    assert limits == f"{known_limit('kinematic')} {known_limit('mujoco')}" != "None None"
    assert eta == str(expected_seconds("kinematic", ["nac"], {"nac": 1}, 100_000)["nac"])
    assert eta != "None"
    assert Path(model.split()[0]).is_relative_to(site) and model.endswith("True")
    assert tools == "no tools"
