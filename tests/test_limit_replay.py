"""scripts/limit.py --replay: learned policies measured under noise raise the limit."""

import json
import shutil

import numpy as np
import pytest

from rlsnac.cli.limit import limit_main
from rlsnac.cli.train import train_main
from rlsnac.core.errors import UsageError
from rlsnac.core.limits_file import LIMITS_FILE, RefusedUpdate
from rlsnac.experiments.limit.replay import (
    ReplaySettings,
    policy_folder,
    remeasure_records,
    replay_record,
    replay_runs,
    store_replay,
)
from rlsnac.sims.registry import engine_versions
from tools.limit.store import update_limits_file

SMALL = ReplaySettings(screen_seeds=2, final_seeds=3, steps=400, warmup=40, workers=1)


@pytest.fixture(scope="module")
def planted_run(tmp_path_factory):
    """A 2-trial kinematic run whose trial 0 holds the best logistic theta on file (1.7066
    cm/step) and trial 1 a uniform random policy (theta = 0: ~0 cm/step)."""
    run = tmp_path_factory.mktemp("replay") / "run"
    assert train_main(["--sim", "kinematic", "--trials", "2", "--steps", "10", "--quiet",
                       "--out", str(run)]) == 0  # fmt: skip
    with np.load(run / "policy.npz") as f:
        arrays = dict(f)
    best = json.loads(LIMITS_FILE.read_text())["kinematic"]["logistic_theta"]
    arrays["theta"] = np.stack([np.array(best), np.zeros((2, 3))])
    np.savez(run / "policy.npz", **arrays)
    return run


def test_replay_measures_each_policy_and_re_measures_the_best(planted_run):
    r = replay_runs([planted_run], "kinematic", SMALL, seed=3)
    fast, rand = r["runs"][str(planted_run)]["per_trial"]
    assert fast == pytest.approx(1.7066, abs=0.03) and abs(rand) < 0.3
    b = r["best"]
    assert b["trial"] == 0 and len(b["per_seed"]) == 3
    assert b["mean"] == pytest.approx(1.7066, abs=0.03)
    # fresh seeds: not the screening's numbers
    assert b["per_seed"][0] != fast
    assert replay_runs([planted_run], "kinematic", SMALL, seed=3) == r  # seeded


def test_store_replay_raises_the_limit_only_when_faster(planted_run, tmp_path):
    r = replay_runs([planted_run], "kinematic", SMALL, seed=0)
    path = tmp_path / "limits.json"
    shutil.copy(LIMITS_FILE, path)
    data = json.loads(path.read_text())
    data["kinematic"]["limit"] = 1.0  # slower than the planted policy: raised
    path.write_text(json.dumps(data))
    entry = store_replay(r, path)
    assert entry["limit"] == r["best"]["mean"] and entry["limit_source"] == "learned_nac"
    assert json.loads(path.read_text())["kinematic"]["replays"]["learned_nac"]["trial"] == 0
    data = json.loads(path.read_text())
    data["kinematic"]["limit"], data["kinematic"]["limit_source"] = 9.0, "x"
    del data["kinematic"]["replays"]["learned_nac"]  # a new record, but slower than the limit
    path.write_text(json.dumps(data))
    entry = store_replay(r, path)
    assert entry["limit"] == 9.0 and entry["limit_source"] == "x"  # faster on file: kept


def test_stored_replay_keeps_the_best_trials_policy_and_replays_exactly(planted_run, tmp_path):
    """The record names a one-trial copy of the best trial's policy beside the limits file
    (here trial 1 of a run whose trials are swapped), and playing it again over the
    record's seeds gives the record's per-seed values bit for bit."""
    swapped = tmp_path / "swapped"
    shutil.copytree(planted_run, swapped)
    with np.load(swapped / "policy.npz") as f:
        arrays = dict(f)
    arrays["theta"] = arrays["theta"][::-1].copy()
    np.savez(swapped / "policy.npz", **arrays)
    r = replay_runs([swapped], "kinematic", SMALL, seed=2)
    assert r["best"]["trial"] == 1
    path = tmp_path / "data" / "limits.json"
    path.parent.mkdir()
    shutil.copy(LIMITS_FILE, path)
    store_replay(r, path)
    rec = json.loads(path.read_text())["kinematic"]["replays"]["learned_nac"]
    folder = policy_folder(rec["policy"])
    assert folder == (path.parent / "policies" / "kinematic_learned_nac").resolve()
    assert json.loads((folder / "config.json").read_text())["config"]["trials"] == 1
    assert rec["trained"]["trial"] == 1 and rec["per_seed"] == r["best"]["per_seed"]
    assert replay_record("kinematic", rec) == rec["per_seed"]
    assert replay_record("kinematic", rec, seeds=[2]) == rec["per_seed"][2:]


def test_replay_bad_input_is_one_line(planted_run, tmp_path, capsys):
    assert limit_main(["--sim", "kinematic", "--replay", str(tmp_path / "nope")]) == 2
    assert "nope" in capsys.readouterr().err
    assert limit_main(["--sim", "kinematic", "--replay", str(planted_run),
                       "--update-limits"]) == 2  # fmt: skip
    assert "exact" in capsys.readouterr().err
    assert limit_main(["--sim", "mujoco", "--replay", str(planted_run)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--sim kinematic run" in err


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--sim", "mujoco"], "give --replay RUN_DIR... or --remeasure"),
        (["--sim", "kinematic", "--update-limits"], "the limit searches are the repository's"),
        (["--sim", "mujoco", "--quick"], "unrecognized arguments: --quick"),
        (["--sim", "mujoco", "--remeasure", "--json", "x.json"], "drop --json"),
    ],
)
def test_the_package_command_replays_and_refuses_a_search_in_one_line(argv, needle, capsys):
    """`rlsnac.cli.limit` (installed with the package) runs no search: without --replay or
    --remeasure, or with a search's flag, it refuses in one line before anything runs."""
    assert limit_main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("limit.py: error:")
    assert needle in err


def test_the_scripts_search_flags_are_refused_by_a_replay(planted_run, capsys):
    """scripts/limit.py (tools/) runs the package's replay; its search flags are refused."""
    from tools.limit.cli import limit_main as script_main

    assert script_main(["--sim", "kinematic", "--replay", str(planted_run), "--quick"]) == 2
    assert "--replay runs no search: drop --quick" in capsys.readouterr().err
    assert script_main(["--sim", "mujoco", "--remeasure", "--kinematic-json", "k.json"]) == 2
    assert "drop --kinematic-json" in capsys.readouterr().err


def test_greedy_replay_plays_the_likelier_action(planted_run, tmp_path):
    """A softened copy of the best theta (x 0.05: it samples the wrong turn often) is slow
    sampled but as fast as the best theta greedily: greedy keeps only the sign of each
    logit. Stored under its own key."""
    soft = tmp_path / "soft"
    shutil.copytree(planted_run, soft)
    with np.load(soft / "policy.npz") as f:
        arrays = dict(f)
    arrays["theta"] = arrays["theta"] * 0.05
    np.savez(soft / "policy.npz", **arrays)
    sampled = replay_runs([soft], "kinematic", SMALL, seed=1)["runs"][str(soft)]["per_trial"]
    greedy = ReplaySettings(**{**SMALL.__dict__, "greedy": True})
    r = replay_runs([soft], "kinematic", greedy, seed=1)
    fast = r["runs"][str(soft)]["per_trial"][0]
    assert sampled[0] < 1.5 and fast == pytest.approx(1.7066, abs=0.03)
    path = tmp_path / "limits.json"
    shutil.copy(LIMITS_FILE, path)
    store_replay(r, path)
    stored = json.loads(path.read_text())["kinematic"]["replays"]["learned_nac_greedy"]
    assert stored["greedy"] is True and stored["noisy"] == r["best"]["mean"]


def test_a_lower_replay_is_refused_and_says_what_the_file_holds(planted_run, tmp_path, capsys):
    """Committed data only improve: a replay slower than the record under its key (a weak
    run replayed with --update-limits) is refused, the file is unchanged, and the message
    names the value on file."""
    r = replay_runs([planted_run], "kinematic", SMALL, seed=0)
    path = tmp_path / "limits.json"
    shutil.copy(LIMITS_FILE, path)
    data = json.loads(path.read_text())
    data["kinematic"].setdefault("replays", {})["learned_nac"] = {
        "noisy": 1.74,
        "noisy_se": 0.001,
        "run": "best-run",
        "trial": 3,
    }
    path.write_text(json.dumps(data))
    before = path.read_bytes()
    with pytest.raises(RefusedUpdate, match=r"holds the replay learned_nac = 1\.7400.*best-run"):
        store_replay(r, path)
    assert path.read_bytes() == before


def test_a_lower_search_result_is_refused(tmp_path):
    """`update_limits_file`: a search that finds less than the limit on file (other
    settings, a coarser grid) is refused; the replays on file survive a faster one."""
    path = tmp_path / "limits.json"
    shutil.copy(LIMITS_FILE, path)
    entry = json.loads(path.read_text())["kinematic"]
    result = {"sim": "kinematic", "limit_noisy": entry["limit"] - 0.01,
              "limit_noise_free": 1.75, "limit_noisy_simulated": 1.74, "limit_logistic": 1.7,
              "logistic": {"theta": []}, "noise_free": {"cycle": []}, "seed": 0,
              "settings": {}}  # fmt: skip
    before = path.read_bytes()
    with pytest.raises(RefusedUpdate, match=r"holds the kinematic limit = 1\.7421"):
        update_limits_file(result, path)
    assert path.read_bytes() == before
    result["limit_noisy"] = entry["limit"] + 0.01
    stored = update_limits_file(result, path)
    assert json.loads(path.read_text())["kinematic"]["limit"] == stored["limit"] > entry["limit"]


OLD_ENGINE = {"mujoco": "0.0.1", "dm-control": "0.0.1"}


def _short_mujoco_file(tmp_path, engine: dict, value: float = 9.9):
    """A limits file whose MuJoCo entry holds one short record of a committed policy (one
    seed, 30 steps), claiming `value` under `engine`, and one record that kept no policy."""
    data = json.loads(LIMITS_FILE.read_text())
    mj = data["mujoco"]
    rec = dict(mj["replays"]["learned_mbie"], seeds=1, steps=30, warmup=5, per_seed=[value],
               noisy=value, engine_versions=engine)  # fmt: skip
    gone = {"noisy": value + 1, "noisy_se": 0.1, "policy": None, "engine_versions": engine}
    mj["replays"] = {"learned_mbie": rec, "learned_gone": gone}
    mj["limit"], mj["limit_source"] = value + 1, "learned_gone"
    path = tmp_path / "limits.json"
    path.write_text(json.dumps(data))
    return path, rec


def test_remeasure_after_an_engine_upgrade_takes_the_new_values_even_if_lower(tmp_path):
    """A record made under another MuJoCo is replayed over its own seeds and takes the new
    value and releases, although lower; a record that kept no policy cannot be remade and
    goes; the limit is the best that remains."""
    path, rec = _short_mujoco_file(tmp_path, OLD_ENGINE)
    truth = replay_record("mujoco", rec)
    rows = remeasure_records("mujoco", path, write=True)
    assert {r["key"]: r["new"] for r in rows} == {"learned_mbie": truth[0], "learned_gone": None}
    mj = json.loads(path.read_text())["mujoco"]
    stored = mj["replays"]["learned_mbie"]
    assert stored["per_seed"] == truth and stored["noisy"] == truth[0] < 9.9
    assert stored["engine_versions"] == engine_versions("mujoco")
    assert "learned_gone" not in mj["replays"]
    assert (mj["limit"], mj["limit_source"]) == (truth[0], "learned_mbie")


def test_remeasure_refuses_a_record_of_this_engine_that_no_longer_replays(tmp_path):
    """Under the same releases a record must replay bit for bit: if not, something other
    than the engine changed, and the file is left as it is."""
    path, _ = _short_mujoco_file(tmp_path, engine_versions("mujoco"))
    before = path.read_bytes()
    with pytest.raises(UsageError, match="no longer replays to its values"):
        remeasure_records("mujoco", path, write=True)
    assert path.read_bytes() == before


def test_a_replay_replaces_a_record_of_another_engine_even_if_lower(tmp_path):
    """`store_replay`: the no-lowering rule holds within one engine release; a record made
    under another MuJoCo measured another physics and is replaced, with the releases."""
    path, _ = _short_mujoco_file(tmp_path, OLD_ENGINE)
    folder = policy_folder(json.loads(LIMITS_FILE.read_text())["mujoco"]["replays"]
                           ["learned_mbie"]["policy"])  # fmt: skip
    result = {"sim": "mujoco", "seed": 0, "settings": {"greedy": False, "steps": 30, "warmup": 5},
              "best": {"run": str(folder), "trial": 0, "algo": "mbie", "mean": 1.0, "se": 0.1,
                       "per_seed": [1.0]}}  # fmt: skip
    entry = store_replay(result, path)
    rec = entry["replays"]["learned_mbie"]
    assert rec["noisy"] == 1.0 and rec["engine_versions"] == engine_versions("mujoco")
    result["best"] = dict(result["best"], mean=0.5, per_seed=[0.5])  # now the same engine
    with pytest.raises(RefusedUpdate, match="learned_mbie = 1.0000"):
        store_replay(result, path)


def test_remeasure_needs_a_simulator_with_an_engine(tmp_path):
    path = tmp_path / "limits.json"
    shutil.copy(LIMITS_FILE, path)
    with pytest.raises(UsageError, match="sim='kinematic' has no engine release"):
        remeasure_records("kinematic", path, write=True)
    assert path.read_bytes() == LIMITS_FILE.read_bytes()
