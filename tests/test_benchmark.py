"""The benchmark script runs and prints its table (a smoke test: no timing is asserted).

It renders offscreen (EGL): `gl` skips it, naming the reason, where no GL context can be made.
"""

import json
import os

import pytest

from tools.benchmark.cli import benchmark_main


def test_benchmark_quick_prints_table_and_json(gl, tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert benchmark_main(["--quick", "--repeats", "1", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    text = captured.out
    assert text.startswith("machine: ") and "env / raw rate" in text
    rows = json.loads(out.read_text())["rows"]
    names = [r["name"] for r in rows]
    for needle in (
        "mujoco env.step",
        "speed-up",
        "render 320x240",
        "kinematic + RLS-NAC, N=100",
        "mujoco.rollout lock-step",
        "PPO kinematic: defaults / one env",
    ):
        assert any(needle in n for n in names), needle
    assert all(r["median"] > 0 for r in rows)
    # PPO's timing pair: the defaults' seconds over one env's (its first row), same samples
    one_env, defaults = [r for r in rows if r["name"].startswith("PPO kinematic 1x")]
    assert "n_envs 1" in one_env["name"] and "defaults: n_envs 16" in defaults["name"]
    ratio = next(r for r in rows if r["name"] == "PPO kinematic: defaults / one env")
    assert ratio["median"] == pytest.approx(defaults["median"] / one_env["median"])
    assert ratio["target"] == "<= 0.35"
    # The progress lines count the rows against the number the time-left estimate expects.
    from tools.benchmark.table import _row_count

    err = captured.err
    assert len(rows) == _row_count(quick=True, cores=os.cpu_count() or 1)
    assert f"[{len(rows)}/{len(rows)}]" in err and "min left" in err


def test_benchmark_only_runs_the_sections_asked_for_and_what_they_need(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert benchmark_main(["--quick", "--repeats", "1", "--only", "learners",
                           "--json", str(out)]) == 0  # fmt: skip
    names = [r["name"] for r in json.loads(out.read_text())["rows"]]
    # the learners' share of a control step needs the env's rate: the simulators too
    assert any("mujoco env.step" in n for n in names)
    assert any("act+update" in n for n in names)
    assert not any(k in n for n in names for k in ("render", "speed-up", "Fig. 1", "checkpoint"))
    assert "/?]" in capsys.readouterr().err  # no time-left estimate for a partial table
    assert benchmark_main(["--only", "nope"]) == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err
