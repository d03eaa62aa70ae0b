"""One trial of a finished run as a run directory of its own: a few kB to commit or share.

`export_trial(run_dir, k, dest)` keeps trial k's policy (and SB3 zip) and the run's config
with `trials` 1, so `scripts/limit.py --replay dest`, `scripts/render.py --policy dest`
and `rlsnac.experiments.videos.run_policy_actions(dest, 0)` play it exactly as trial k of
the original run (the replays that set the limits keep theirs this way: docs/robot.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rlsnac.core.atomic_files import write_bytes_atomic, write_json_atomic, write_npz_atomic
from rlsnac.core.errors import UsageError
from rlsnac.training.run_dir import SB3_ZIP_KEY, sb3_policy_name

__all__ = ["RUN_POLICY_KEYS", "export_trial"]

#: policy.npz's keys that describe the run, not a trial (every other key is per trial).
RUN_POLICY_KEYS = ("sim", "algo", "seed", "features", "joint_lower_deg", "joint_upper_deg")


def export_trial(run_dir: str | Path, trial: int, dest: str | Path) -> Path:
    """Writes trial `trial` of a finished run as a one-trial run directory `dest`
    (config.json with trials 1 and where it came from, policy.npz, policy-0.zip for SB3):
    a few kB that `scripts/limit.py --replay`, `scripts/render.py --policy` and
    `run_policy_actions(dest, 0)` play exactly as the trial of the original run."""
    src, out = Path(run_dir), Path(dest)
    cfg_path, pol_path = src / "config.json", src / "policy.npz"
    if not cfg_path.is_file() or not pol_path.is_file():
        raise UsageError(
            f"{src} is not a finished scripts/train.py run (no config.json/policy.npz)"
        )
    saved = json.loads(cfg_path.read_text())
    trials = int(saved["config"]["trials"])
    if not 0 <= trial < trials:
        raise UsageError(f"trial={trial} is outside 0..{trials - 1} for {src}")
    with np.load(pol_path) as f:
        arrays = {}
        for key in f.files:
            if key in RUN_POLICY_KEYS:
                arrays[key] = f[key]
            elif key.startswith(SB3_ZIP_KEY):
                if key == f"{SB3_ZIP_KEY}{trial}":
                    arrays[f"{SB3_ZIP_KEY}0"] = f[key]
            else:  # per trial, (trials, ...): see rlsnac.learners.base.policy_arrays
                arrays[key] = f[key][trial : trial + 1]
    saved["config"]["trials"] = 1
    saved["exported_from"] = {"trial": trial, "trials": trials}
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "config.json", saved)
    write_npz_atomic(out / "policy.npz", **arrays)
    if f"{SB3_ZIP_KEY}0" in arrays:
        write_bytes_atomic(
            out / sb3_policy_name(0), np.asarray(arrays[f"{SB3_ZIP_KEY}0"]).tobytes()
        )
    return out
