"""Readable text tables of a limit result (what `scripts/limit.py` prints on stdout)."""

from __future__ import annotations

import json

import numpy as np

from rlsnac.experiments.limit.common import fmt_pm

__all__ = ["format_kinematic", "format_mujoco"]


def format_kinematic(r: dict) -> str:
    """A readable table of a `kinematic_limits` result."""
    nf, noisy, lg = r["noise_free"], r["noisy"], r["logistic"]
    lines = [
        "Kinematic crawler: best average forward velocity, cm per control step",
        "",
        f"noise-free, exact (Karp max mean cycle, {nf['n_states']} reachable states): "
        f"{nf['value']:.6f}",
        f"  cycle, {len(nf['cycle'])} steps (reached from (15.5, -55) by "
        f"{len(nf['prefix'])} steps):",
        "    shoulder  elbow    action    reward",
    ]
    for row, rew in zip(nf["cycle"], nf["cycle_rewards"], strict=True):
        (j1, j2), (a1, a2) = row["angles_deg"], row["action"]
        lines.append(f"    {j1:7.1f} {j2:7.1f}   ({a1:+d}, {a2:+d})  {rew:8.4f}")
    lines += [
        "",
        f"with noise eps ~ U[-{noisy['noise_deg']:g}, {noisy['noise_deg']:g}] deg "
        f"(relative value iteration): {noisy['value']:.5f}",
        "    grid deg   points    quad   gain at start   bounds               iters   time",
    ]
    for row in noisy["grid_convergence"] + [noisy["quadrature_check"]]:
        shape = "x".join(str(n) for n in row["grid_shape"])
        lines.append(
            f"    {row['resolution_deg']:8.3g}   {shape:>8s}  {row['quad_nodes']:2d}^2  "
            f"{row['gain_start']:13.5f}   [{row['gain_lower']:.5f}, {row['gain_upper']:.5f}]"
            f"  {row['iterations']:5d}  {row['time_s']:5.1f} s"
        )
    sim = noisy["simulated"]
    lines += [
        f"  greedy policy of the finest grid in KinematicCrawler: {fmt_pm(sim, 5)} "
        f"({sim['trials']} trials x {sim['steps']} steps after {sim['warmup']})",
        "",
        f"logistic policy class, theta in [-100, 100]^6 (CEM): {lg['value']:.4f} ± "
        f"{lg['se']:.4f} with noise, {fmt_pm(lg['noise_free'])} without",
        "  theta = " + json.dumps(np.round(np.array(lg["theta"]), 2).tolist()),
        "",
        f"seed {r['seed']}, wall time {r['wall_time_s']:.1f} s",
    ]
    return "\n".join(lines)


def format_mujoco(r: dict) -> str:
    """A readable table of a `mujoco_limits` result."""
    lg = r["logistic"]
    lines = ["MuJoCo crawler: best average forward velocity, cm per control step"]
    lines += ["", "replayed policies          noise-free      with noise"]
    for name, row in r["replays"].items():
        nf = row["noise_free"]
        nf_txt = f"{nf['mean']:.4f}" if nf["trials"] == 1 else fmt_pm(nf)
        lines.append(f"  {name:22s}  {nf_txt:>15s}  {fmt_pm(row['noisy']):>15s}")
    lines.append(
        f"  {'best logistic theta':22s}  {fmt_pm(lg['noise_free']):>15s}  "
        f"{fmt_pm(lg['noisy']):>15s}"
    )
    th = lg["threshold"]
    lines.append(
        f"  {'  its threshold limit':22s}  {th['noise_free']['mean']:>15.4f}  "
        f"{fmt_pm(th['noisy']):>15s}"
    )
    lines += [
        "  theta = " + json.dumps(np.round(np.array(lg["theta"]), 2).tolist()),
        "",
        f"seed {r['seed']}, wall time {r['wall_time_s']:.1f} s",
    ]
    return "\n".join(lines)
