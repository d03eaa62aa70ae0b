"""Every number in the docs comes from the data: `scripts/docs.py --check` on the pages.

The generated parts of README.md and docs/*.md (`<!-- generated: ... -->` blocks and
`<!-- n: ... -->` numbers, tools/docs/numbers.py) must equal what the
committed data give; a changed figure in renders/ or rlsnac/data/limits.json without
regenerated pages fails here, naming each stale part.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tools.docs.cli import docs_main
from tools.docs.numbers import NOT_MEASURED, check_pages, load_data, render_page, value

ROOT = Path(__file__).resolve().parents[1]


def test_the_docs_match_the_committed_data(capsys):
    """`python scripts/docs.py --check` exits 0 on the committed pages and data."""
    assert check_pages(ROOT) == []
    assert docs_main(["--check"]) == 0, capsys.readouterr().err


def _copy_tree(tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    shutil.copytree(ROOT / "docs", root / "docs")
    shutil.copytree(ROOT / "renders", root / "renders",
                    ignore=shutil.ignore_patterns("*.meta.json", "*.png", "*.gif"))  # fmt: skip
    (root / "rlsnac" / "data").mkdir(parents=True)
    shutil.copy(ROOT / "rlsnac" / "data" / "limits.json", root / "rlsnac" / "data")
    shutil.copy(ROOT / "README.md", root)
    return root


def test_check_names_each_stale_block_and_number(tmp_path, capsys):
    """A changed figure (nac-robust's 100k-step mean in the kinematic comparison) makes
    --check exit 1 and name the stale block and numbers; a regeneration fixes them."""
    root = _copy_tree(tmp_path)
    path = root / "renders" / "compare_kinematic.json"
    meta = json.loads(path.read_text())
    meta["learners"]["nac-robust"]["at"]["100000"]["mean"] = 1.6
    path.write_text(json.dumps(meta))
    assert docs_main(["--check", "--root", str(root)]) == 1
    err = capsys.readouterr().err
    assert "README.md: stale: <!-- generated: compare-headline -->" in err
    assert "<!-- n: compare/kinematic/learners/nac-robust/at/100000#mean3 -->" in err
    assert "docs/comparison.md: stale: <!-- generated: compare-table kinematic -->" in err
    assert docs_main(["--root", str(root)]) == 0
    assert docs_main(["--check", "--root", str(root)]) == 0
    assert "1.600" in (root / "README.md").read_text()


def test_a_placeholder_timing_reads_not_yet_measured():
    """The timings the user fills in later are null in renders/timings.json and render as
    "not yet measured" until they are."""
    d = load_data(ROOT)
    for key in ("commands.test_suite", "commands.first_command"):
        assert key in d["timings"], key
        entry = d["timings"][key]
        expected = NOT_MEASURED if entry["value"] is None else f"{entry['value']:.3g}"
        assert value(f"timings/{key}#t", d) == expected


def test_a_constant_marker_reads_the_code(monkeypatch):
    """`calc/const/MODULE/NAME` is the package's constant or a config field's default, so
    a page's default cannot drift from the code: a changed constant makes its marker stale."""
    from rlsnac.learners.nac import NACConfig
    from rlsnac.sims import gym_env
    from tools.docs.numbers import render_page

    d = load_data()
    spec = "calc/const/rlsnac.sims.gym_env/MAX_EPISODE_STEPS"
    assert value(spec, d) == f"{gym_env.MAX_EPISODE_STEPS:,}"
    assert value("calc/const/rlsnac.learners.nac/NACConfig.lam", d) == f"{NACConfig().lam:g}"
    page = (ROOT / "docs" / "reference.md").read_text()
    assert f"<!-- n: {spec} -->" in page
    assert render_page(page, d)[1] == []
    monkeypatch.setattr(gym_env, "MAX_EPISODE_STEPS", 500)
    text, changed = render_page(page, d)
    assert f"n: {spec}" in changed and f"<!-- n: {spec} -->500<!-- /n -->" in text


def test_a_timings_table_of_several_machines_names_each_once():
    """Rows measured on different machines get a letter each, and each machine's line is
    printed once below the table (the benchmark table must fit its page)."""
    from tools.docs.blocks import block_timings_table

    one, two = "CPU X, load average 0.1 at start", "CPU X, load average 2.0 at start"
    entry = {"unit": "s", "date": "2026-01-01"}
    d = {"timings": {
        "t.a": {**entry, "value": 1.0, "what": "first", "machine": one},
        "t.b": {**entry, "value": 2.0, "what": "second", "machine": two},
        "t.c": {**entry, "value": 3.0, "what": "third", "machine": one},
    }}  # fmt: skip
    table = block_timings_table(d, "t.")
    rows = [r for r in table.splitlines() if r.startswith("| ") and "---" not in r][1:]
    assert [r.rsplit("|", 2)[1].strip() for r in rows] == ["A", "B", "A"]
    assert table.count(one) == 1 and table.count(two) == 1
    assert f"Machine A: {one}." in table and f"Machine B: {two}." in table
    shared = block_timings_table(d, "t.a")
    assert "machine |" not in shared and f"Machine: {one}." in shared


def test_every_timing_has_a_machine_and_a_date():
    for key, e in load_data(ROOT)["timings"].items():
        if e["value"] is not None:
            assert e["machine"] and e["date"] and e["unit"], key


def test_window_noise_in_robot_md_is_the_tests_constant():
    """docs/robot.md's σ of one 1,000-step window is the one tests/test_compare.py
    allows for (its WINDOW_NOISE is 5 σ)."""
    from tests.test_compare import WINDOW_NOISE

    assert f"σ ≈ {WINDOW_NOISE / 5:.3f}" in (ROOT / "docs" / "robot.md").read_text()


@pytest.mark.parametrize(
    "page", ["README.md", *sorted(p.name for p in (ROOT / "docs").glob("*.md"))]
)
def test_every_page_states_its_data(page):
    """Each page says the date and commit of the data its numbers come from (a page whose
    only markers are the code's constants, `calc/const/...`, has no data to date)."""
    path = ROOT / page if page == "README.md" else ROOT / "docs" / page
    text = path.read_text().replace("<!-- n: calc/const/", "")
    if "<!-- n: " in text or "<!-- generated: " in text:
        assert "<!-- generated: data-line" in text, page


def test_the_tables_columns_are_the_registrys_simulators_with_data(monkeypatch):
    """A simulator in `SIMULATORS` with committed data gets its column, by its label; one
    with data but no registry entry gets none: the tables know no simulator by name."""
    import dataclasses

    from rlsnac.sims import registry
    from tools.docs import blocks as doc_blocks

    d = load_data()
    d["compare"] = {**d["compare"], "toy": d["compare"]["kinematic"], "gone": {}}
    with np.load(ROOT / "renders" / "compare_kinematic.npz") as f:  # its trials' curves
        d["curves"] = {"toy": {k: f[k] for k in f.files}}
    toy = dataclasses.replace(registry.SIMULATORS["kinematic"], label="Toy")
    monkeypatch.setitem(registry.SIMULATORS, "toy", toy)
    header = doc_blocks.block_cost_table(d).splitlines()[0]
    assert header == "| learner | kinematic | MuJoCo | Toy | measured |", header
    headline = doc_blocks.block_compare_headline(d)
    assert ", kinematic / MuJoCo / Toy |" in headline and "gone" not in headline


def test_config_and_robot_markers_read_the_codes_values():
    """`config/<algo>/<field>` is that learner's config default (`LEARNERS`), `config/train/`
    `TrainConfig`'s, and `robot/<NAME>` `rlsnac.core.robot`'s number: a default changed in
    the code makes the page that quotes it stale."""
    import dataclasses

    from rlsnac.core import robot
    from rlsnac.learners.registry import LEARNERS
    from rlsnac.training.run_config import TrainConfig

    d = load_data(ROOT)
    assert set(d["config"]) == {"train", *LEARNERS}
    for algo, entry in LEARNERS.items():
        for f in dataclasses.fields(entry.config):
            assert value(f"config/{algo}/{f.name}#str", d) == str(f.default), (algo, f.name)
    assert value("config/sga/alpha#g", d) == f"{LEARNERS['sga'].config().alpha:g}"
    assert value("config/train/window#int", d) == f"{TrainConfig().window:,}"
    assert value("robot/JOINT_LOWER_DEG/1#g", d) == f"{robot.JOINT_LOWER_DEG[1]:g}"
    assert value("robot/SHOULDER_CM/0#g", d) == f"{robot.SHOULDER_CM[0]:g}"
    d["config"]["nac"]["alpha"] = 0.5
    text, changed = render_page("α = <!-- n: config/nac/alpha#g -->0.0003<!-- /n -->", d)
    assert changed == ["n: config/nac/alpha#g"] and "-->0.5<" in text
