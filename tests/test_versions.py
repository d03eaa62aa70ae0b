"""Every committed MuJoCo result names the MuJoCo and dm_control releases it was made with,
and they are the releases pyproject.toml pins: a result is bit-identical only under them."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

from rlsnac.core.limits_file import LIMITS_FILE
from rlsnac.sims.registry import SIMULATORS, engine_versions

ROOT = Path(__file__).resolve().parents[1]
RESULTS = sorted(p for p in (ROOT / "renders").glob("*.json")
                 if not p.name.endswith(".meta.json") and p.name != "timings.json")  # fmt: skip


def pinned() -> dict[str, str]:
    """{distribution: version} of pyproject.toml's exact (==) dependency pins."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    return {m[1]: m[2] for d in deps if (m := re.fullmatch(r"([A-Za-z0-9_.-]+)==(\S+)", d))}


def sims_in(obj) -> set[str]:
    """Every value of a "sim" key anywhere in a result's tree."""
    if isinstance(obj, dict):
        found = {obj["sim"]} if isinstance(obj.get("sim"), str) else set()
        return found.union(*(sims_in(v) for v in obj.values()))
    if isinstance(obj, list):
        return set().union(*(sims_in(v) for v in obj))
    return set()


def expected(sims: set[str]) -> dict[str, str]:
    pins = pinned()
    return {e: pins[e] for s in sorted(sims) for e in SIMULATORS[s].engines}


def test_every_engine_is_pinned_exactly_and_installed_as_pinned():
    pins = pinned()
    engines = {e for entry in SIMULATORS.values() for e in entry.engines}
    assert engines == {"mujoco", "dm-control"}
    assert engines <= set(pins), f"not pinned with ==: {sorted(engines - set(pins))}"
    # What this venv runs is what the results were made with: else every regenerated
    # MuJoCo number differs in its last digits.
    assert engine_versions("mujoco") == {e: pins[e] for e in ("mujoco", "dm-control")}


@pytest.mark.parametrize("path", RESULTS, ids=[p.name for p in RESULTS])
def test_a_committed_result_names_the_pinned_engines_of_its_simulators(path):
    data = json.loads(path.read_text())
    want = expected(sims_in(data))
    # At the top level, or in "meta" for the tables whose top level is their rows.
    got = data.get("engine_versions", data.get("meta", {}).get("engine_versions"))
    if want:
        assert got == want, f"{path.name} was made with {got}, pyproject pins {want}"
    else:
        assert got is None, f"{path.name}: a kinematic result names engines"


def test_the_mujoco_results_are_all_checked():
    # The parametrized test above must see every MuJoCo result, not pass vacuously.
    mujoco = {p.name for p in RESULTS if "mujoco" in sims_in(json.loads(p.read_text()))}
    assert {"fig1_mujoco.json", "fig1_mujoco_lam0.9.json", "fig1_robust_mujoco.json",
            "compare_mujoco.json", "ablation_nac-robust.json"} <= mujoco  # fmt: skip


def test_the_mujoco_limits_and_every_replay_on_record_were_made_with_the_pins():
    entry = json.loads(LIMITS_FILE.read_text())["mujoco"]
    want = expected({"mujoco"})
    assert entry.get("engine_versions") == want, "the searches' values"
    stale = {k: r.get("engine_versions") for k, r in entry["replays"].items()
             if r.get("engine_versions", entry["engine_versions"]) != want}  # fmt: skip
    assert not stale, f"replays made with other releases: {stale}"
    learned = [k for k in entry["replays"] if k.startswith("learned_")]
    assert learned and all("engine_versions" in entry["replays"][k] for k in learned)
