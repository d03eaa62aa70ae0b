"""scripts/limit.py --replay: learned policies measured under noise raise the limit."""

import json
import shutil

import numpy as np
import pytest

from rlsnac.cli.limit import limit_main
from rlsnac.cli.train import train_main
from rlsnac.core.limits_file import LIMITS_FILE, RefusedUpdate, update_limits_file
from rlsnac.experiments.limit.replay import (
    ReplaySettings,
    policy_folder,
    replay_record,
    replay_runs,
    store_replay,
)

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
