"""Mutation check of the test suite: each mutant is a bug planted as a textual patch.

A patch is (anchor, exact old text, new text). The anchor names the function, class or
module-level assignment that holds the old text (`"train_trial"`, `"StickFigure.__init__"`),
wherever it is defined in rlsnac/, tools/, scripts/ or tests/_*.py, so moving code between
files keeps the mutant valid; an anchor that is a path of the repository (data, config) is
that file. The old text must
occur exactly once in the anchor's definitions, else the check stops before anything runs and
says which mutant to update.

For each mutant: copy the repository's files (git ls-files, symlinks kept) to a temp folder,
apply its patches, run the named tests there (`python -m pytest -q -x NODE...`, PYTHONPATH =
the copy) and require them to FAIL. First the same tests must pass on the unmutated copy (else
a failure means nothing). Mutants run `--jobs` at a time (default: one per core), each in a
copy of its own; those that start Ray run one at a time.

Prints a table `mutant | tests | caught?`; exits 1 if a mutant survives or errs.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Where anchors are looked up: the package, the tooling, the scripts, the tests' helpers.
SOURCE_DIRS = ("rlsnac", "tools", "scripts")


@dataclasses.dataclass(frozen=True)
class Mutant:
    name: str
    what: str
    patches: tuple[tuple[str, str, str], ...]
    """(anchor: a definition's qualified name, or a file relative to the repository;
    exact old text; new text)."""
    tests: tuple[str, ...]


MUTANTS = [
    # --- the audit's planted bugs --------------------------------------------------------
    Mutant(
        "mujoco-camera-black",
        "the MuJoCo camera returns a black image (the overlay still changes every frame)",
        (("mujoco_frames.frame",
          "img = physics.render(height=height, width=width, camera_id=cam)",
          "img = 0 * physics.render(height=height, width=width, camera_id=cam)"),),
        ("tests/test_render.py::test_mujoco_offscreen_video[.mp4]",),
    ),
    Mutant(
        "kinematic-figure-blank",
        "the kinematic stick figure draws no robot (the title still changes every frame)",
        (("StickFigure.__init__",
          'color="#4a6fa5"))', 'color="#4a6fa5", visible=False))'),
         ("StickFigure.__init__", 'color="#d08c2f", lw=4, ms=5)', 'color="#d08c2f", lw=0, ms=0)')),
        # .mp4: a GIF writer merges equal frames, which a frame count would notice instead
        ("tests/test_render.py::test_kinematic_stick_figure[.mp4]",),
    ),
    Mutant(
        "sweep-ignores-grid",
        "every sweep cell trains the default learner",
        (("_run_one", "    res = train(config)\n",
          "    res = train(dataclasses.replace(config, learner=type(config.learner)()))\n"),),
        ("tests/test_experiments.py::test_sweep_cells_are_direct_runs_of_their_configs",),
    ),
    Mutant(
        "fig1-paper-nac-twice",
        "Fig. 1 trains the paper's RLS-NAC in both slots, ignoring --lam and SGA",
        (("_timed_train",
          "rewards = train(config, progress=progress, workers=workers).rewards",
          "rewards = train(TrainConfig(sim=config.sim, trials=config.trials, "
          "steps=config.steps, seed=config.seed), progress=progress, workers=workers).rewards"),),
        ("tests/test_experiments.py::test_fig1_curves_are_direct_runs_of_both_configs",),
    ),
    Mutant(
        "resume-from-zero-kinematic",
        "--resume ignores the checkpoint and retrains from step 0 (kinematic)",
        (("run_unit", "    if job.restore_from is not None:\n", "    if False:\n"),),
        ("tests/test_resume.py::test_sigkill_then_resume_is_bit_identical[kinematic]",),
    ),
    Mutant(
        "resume-from-zero-mujoco",
        "--resume ignores the checkpoint and retrains from step 0 (MuJoCo)",
        (("run_unit", "    if job.restore_from is not None:\n", "    if False:\n"),),
        ("tests/test_resume.py::test_sigkill_then_resume_is_bit_identical[mujoco]",
         "tests/test_resume.py::test_sigint_checkpoints_and_resumes[mujoco]"),
    ),
    Mutant(
        "warm-up-does-nothing",
        "kinematic_loop.warm_up compiles nothing",
        (("warm_up",
          "    t0 = time.perf_counter()\n    # Two trials",
          '    return {"seconds": 0.0, "compiled": 0}\n    t0 = time.perf_counter()\n'
          "    # Two trials"),),
        ("tests/test_fused.py::test_warm_up_from_a_cold_cache",),
    ),
    Mutant(
        "row-kernels-compile-at-import",
        "every learner's row kernels compile when the registry imports it, not when first used",
        (("RowKernel.__init__", "        functools.update_wrapper(self, py_func)\n",
          "        functools.update_wrapper(self, py_func)\n        self.cfunc  # eager\n"),),
        ("tests/test_fused.py::test_warm_up_from_a_cold_cache",),
    ),
    # --- the other findings and README claims --------------------------------------------
    Mutant(
        "wheel-without-model",
        "the wheel does not carry rlsnac/sims/models/crawler.xml",
        (("pyproject.toml", 'rlsnac = ["data/*.json", "data/zoo/*.yml", "data/policies/*/*", "sims/models/*.xml"]',
          'rlsnac = ["data/*.json", "data/zoo/*.yml", "data/policies/*/*"]  # models'),),
        ("tests/test_mujoco_model.py::test_packaged_model_is_the_repository_model",),
    ),
    Mutant(
        "mujoco-limit-changed",
        "the committed MuJoCo limit changes",
        (("rlsnac/data/limits.json", '"limit": 1.911031476518335,', '"limit": 1.9,'),),
        ("tests/test_limit.py::test_known_limit_reads_the_committed_file",),
    ),
    Mutant(
        "no-noise-ignored",
        "train.py --no-noise trains with noise",
        (("config_from_args", "noise=not args.no_noise,", "noise=True,"),),
        ("tests/test_readme_claims.py::test_no_noise_flag",),
    ),
    Mutant(
        "window-ignored",
        "train.py --window is ignored",
        (("config_from_args", 'window=pick("window"),', "window=1000,"),),
        ("tests/test_readme_claims.py::test_window_flag",),
    ),
    Mutant(
        "checkpoint-every-ignored",
        "train.py --checkpoint-every is ignored (always 100)",
        (("_run_options", "checkpoint_every=args.checkpoint_every,",
          "checkpoint_every=100,"),),
        ("tests/test_readme_claims.py::test_checkpoint_every",),
    ),
    Mutant(
        "mujoco-gl-overrides-user",
        "import rlsnac overrides a MUJOCO_GL the user set",
        (("rlsnac/__init__.py", 'os.environ.setdefault("MUJOCO_GL", "egl")',
          'os.environ["MUJOCO_GL"] = "egl"'),),
        ("tests/test_readme_claims.py::test_import_rlsnac_sets_mujoco_gl_default",),
    ),
    Mutant(
        "fixed-camera-is-tracking",
        "--camera fixed films with the tracking camera",
        (("mujoco_frames", 'cam = physics.model.name2id(camera, "camera")',
          'cam = physics.model.name2id("tracking", "camera")'),),
        ("tests/test_render.py::test_fixed_camera_is_not_the_tracking_camera",),
    ),
    # --- the architecture pass: registry, layers, GL failure ---------------------------------
    Mutant(
        "learner-flags-ignored",
        "a learner flag built from the config dataclass is parsed but never applied",
        (("config_from_args", "        overrides[flag] = value\n", "        pass\n"),),
        ("tests/test_registry.py::test_toy_learner_gets_cli_flags_from_its_config",),
    ),
    Mutant(
        "compiled-loop-ignores-learner-config",
        "the compiled kinematic loop hands the learner's kernel zeros for its constants",
        (("advance", "        learner.cfg, float(limit),",
          "        learner.cfg * 0.0, float(limit),"),),
        ("tests/test_registry.py::test_toy_learner_runs_compiled_and_step_by_step_alike",),
    ),
    Mutant(
        "library-imports-cli",
        "a library module reaches up into the CLI with a function-level import",
        (("_run_one", "    config, names = args\n",
          "    from rlsnac.cli import arguments  # noqa: F401\n    config, names = args\n"),),
        ("tests/test_layers.py::test_every_module_has_a_layer_and_imports_only_downwards",
         "tests/test_layers.py::test_the_library_never_imports_the_cli"),
    ),
    Mutant(
        "gl-finalizer-traceback",
        "a failed GL context's finalizer prints its traceback after the one-line error",
        (("check_gl", "        _collect_failed_context(err)\n", ""),),
        ("tests/test_render.py::test_no_gl_backend_is_a_clear_one_line_error",),
    ),
    Mutant(
        "demo-preset-paper-lambda",
        "--preset demo trains with the paper's lambda = 0.5 (the arm freezes)",
        (("PRESETS", '"lam": 0.9, "trials": 2', '"lam": 0.5, "trials": 2'),),
        ("tests/test_train.py::test_demo_preset_resolves_to_a_learning_config",),
    ),
    # --- the recipes: a learner or a simulator is one module plus one registry entry -----------
    Mutant(
        "recipe-sim-not-offered",
        "scripts/train.py offers only the simulators it was written with: --sim of a newly "
        "registered one is refused",
        (("train_parser", 'p.add_argument("--sim", choices=list(SIMULATORS),',
          'p.add_argument("--sim", choices=list(SIMULATORS)[:2],'),),
        ("tests/test_recipes.py::test_nac_on_recipe_simulator_one_and_two_workers_and_sigkill_resume",),
    ),
    Mutant(
        "recipe-learner-flags-missing",
        "the learner flags are built for the learners known so far: a new learner's own "
        "--alpha is refused for it",
        (("hyper_flags",
          "    flags: dict[str, list[str]] = {}\n    for algo, entry in LEARNERS.items():",
          "    flags: dict[str, list[str]] = {}\n    for algo, entry in list(LEARNERS.items())[:-1]:"),),
        ("tests/test_recipes.py::test_recipe_learner_trains_with_two_workers[kinematic]",),
    ),
    # --- the tests' script server: it must not hide what a script process did ---------------
    Mutant(
        "forked-script-exit-status-lost",
        "the script server reports every forked script as exiting 0",
        (("_reap",
          'conn.sendall(f"{os.waitstatus_to_exitcode(status)}\\n".encode())',
          'conn.sendall(b"0\\n")'),),
        ("tests/test_faults.py::test_exhausted_restarts_is_one_line_and_the_run_resumes",),
    ),
    Mutant(
        "forked-script-not-main",
        "the script server runs a script as a module, not as __main__: it does nothing",
        (("_run", 'runpy.run_path(script, run_name="__main__")',
          'runpy.run_path(script, run_name="__script__")'),),
        ("tests/test_compare.py::test_bad_learner_name_is_one_line",),
    ),
    # --- the robust RLS-NAC ---------------------------------------------------------------
    Mutant(
        "robust-ridge-forgotten",
        "nac-robust forgets its regulariser like the paper (reg ignored): wind-up is back",
        (("robust_row", "ridge = (1.0 - beta) * reg * delta",
          "ridge = 0.0 * reg * delta"),),
        ("tests/test_nac_robust.py::test_critic_equals_direct_solve_of_its_normal_equations",
         "tests/test_nac_robust.py::test_no_wind_up_over_a_long_deterministic_stretch"),
    ),
    Mutant(
        "robust-paper-bound",
        "nac-robust's default bound on theta is back to the paper's M = 100 (it binds)",
        (("RobustNACConfig.bound", "    bound: float = 1000.0", "    bound: float = 100.0"),),
        ("tests/test_nac_robust.py::test_default_bound_does_not_bind_where_the_papers_would",),
    ),
    Mutant(
        "robust-paper-beta",
        "nac-robust's default forgetting is back to the paper's beta = 0.99 (the docs' numbers)",
        (("RobustNACConfig.beta", "    beta: float = 0.995", "    beta: float = 0.99"),),
        ("tests/test_nac_robust.py::test_readme_and_docs_headline_numbers",),
    ),
    Mutant(
        "robust-rbf-grid-transposed",
        "the RBF centres' second coordinate uses the first index (a diagonal, not a grid)",
        (("value_features_row", "d2 = s[1] - (-1.0 + h * j)", "d2 = s[1] - (-1.0 + h * i)"),),
        ("tests/test_nac_robust.py::test_value_features_are_the_formula",),
    ),
    Mutant(
        "robust-next-state-width",
        "the next state's value features use width 1 whatever rbf_width says",
        (("robust_row", "value_features_row(s_tp1, n_rbf, width, phi1)",
          "value_features_row(s_tp1, n_rbf, 1.0, phi1)"),),
        ("tests/test_nac_robust.py::test_critic_equals_direct_solve_of_its_normal_equations",),
    ),
    Mutant(
        "robust-step-cap-length",
        "the capped step divides by |w|^2 instead of |w| (wrong length, right direction)",
        (("robust_row", "scale = max_step / np.sqrt(norm)", "scale = max_step / norm"),),
        ("tests/test_nac_robust.py::test_actor_step_length_is_capped",),
    ),
    Mutant(
        "robust-never-unhealthy",
        "nac-robust's health check always says yes: an overflowing critic runs on",
        (("robust_healthy", "return row_within(state[th : th + k * k + 2 * k], limit)",
          "return True"),),
        ("tests/test_fused.py::test_compiled_loop_equals_step_by_step[nac-robust-windup]",),
    ),
    Mutant(
        "robust-policy-grad-sign",
        "the RBF policy's compatible features have the wrong sign (p_i - (a_i + 1) / 2)",
        (("compatible_row", "        logistic_policy.grad_row(psi, a, p, g)\n",
          "        logistic_policy.grad_row(psi, a, p, g)\n        g *= -1.0\n"),),
        ("tests/test_nac_robust.py::test_policy_compatible_features_are_finite_differences_of_log_pi"
         "[3-0.7]",),
    ),
    Mutant(
        "robust-policy-width-ignored",
        "the RBF policy acts with width 1 whatever policy_rbf_width says",
        (("robust_act", "value_features_row(s_t, n, cfg[POLICY_WIDTH], psi)",
          "value_features_row(s_t, n, 1.0, psi)"),),
        ("tests/test_nac_robust.py::test_policy_compatible_features_are_finite_differences_of_log_pi"
         "[3-0.7]",),
    ),
    # --- checkpoints, faults, concurrent runs, sweep resume, Ray ------------------------
    Mutant(
        "resume-falls-back-to-nothing",
        "a corrupt newest checkpoint generation makes the unit start again from step 0",
        (("select_checkpoint", "            bad.append((gen, err))\n            continue\n",
          "            return None\n"),),
        ("tests/test_soak.py::test_thirty_kills_with_the_pool[kinematic]",
         "tests/test_checkpoints.py::test_corrupt_newest_generation_falls_back_bit_identical"
         "[truncate-kinematic]",),
    ),
    Mutant(
        "checkpoint-arrays-unpickled",
        "reading a checkpoint's arrays allows pickles (a crafted file runs code)",
        (("parse_npy",
          "a = np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)",
          "a = np.lib.format.read_array(io.BytesIO(data), allow_pickle=True)"),),
        ("tests/test_checkpoints.py::test_crafted_checkpoint_never_runs_code[object-array]",),
    ),
    Mutant(
        "checkpoint-rewrites-all-rewards",
        "every checkpoint writes all rewards so far again (O(t) per checkpoint)",
        # (a unit holds only the steps since its last checkpoint, so "all so far" is what
        # its buffer holds up to t, written into every generation)
        (("_Unit.state_at", '            "t": t,\n',
          '            "t": t,\n            "rewards_so_far": self.rewards[:, :t].copy(),\n'),),
        ("tests/test_checkpoints.py::test_checkpoint_writes_only_the_new_steps",),
    ),
    Mutant(
        "reward-buffer-never-flushed",
        "with a run directory a unit still holds all steps' rewards (the buffer is never "
        "flushed: memory grows with the run; the rewards are unchanged)",
        (("_Unit.__init__", "            width = min(width, int(job.chunk))\n",
          "            pass\n"),),
        ("tests/test_checkpoints.py::test_a_full_buffer_forces_a_checkpoint_and_rewards_stay_bit_identical[compiled]",),
    ),
    Mutant(
        "rewards-npy-wrong-order",
        "rewards.npy is assembled from the chunks in the wrong order (newest first)",
        (("assemble_rewards.write", "            for part in parts:\n",
          "            for part in parts[::-1]:\n"),),
        ("tests/test_checkpoints.py::test_a_full_buffer_forces_a_checkpoint_and_rewards_stay_bit_identical[compiled]",
         "tests/test_checkpoints.py::test_resume_streams_the_chunks_and_is_bit_identical"),
    ),
    Mutant(
        "dead-worker-not-restarted",
        "a SIGKILLed pool worker ends the run instead of restarting its unit",
        (("run_pool",
          "restart_or_fail(dead, unfinished, jobs, None if stop.is_set() else retry,",
          "restart_or_fail(dead, unfinished, jobs, None,"),),
        ("tests/test_faults.py::test_killed_worker_restarts_from_its_checkpoint_bit_identical",),
    ),
    Mutant(
        "default-run-dirs-shared",
        "runs started at the same second without --out share one directory",
        (("create_unique", "            path.mkdir()\n",
          "            path.mkdir(exist_ok=True)\n"),),
        ("tests/test_faults.py::test_concurrent_runs_never_share_a_directory",),
    ),
    Mutant(
        "sweep-recomputes-finished-cells",
        "a rerun sweep ignores the cells a killed run finished",
        (("sweep", "            rows[i] = _saved_cell(path, config, names)",
          "            rows[i] = None"),),
        ("tests/test_sweep_resume.py::test_killed_sweep_recomputes_only_unfinished_cells",),
    ),
    Mutant(
        "sweep-fresh-reuses-cells",
        "--fresh keeps the cells an earlier sweep finished",
        (("sweep_main", "resume=not args.fresh", "resume=True"),),
        ("tests/test_sweep_resume.py::test_fresh_recomputes_every_cell",),
    ),
    Mutant(
        "ray-backend-ignores-the-seed",
        "--backend ray trains every unit with seed 0",
        (("run_ray",
          "    refs = {task.remote(run_unit, job, i): i for i, job in enumerate(jobs)}",
          "    refs = {task.remote(run_unit, __import__('dataclasses').replace(job, config="
          "__import__('dataclasses').replace(job.config, seed=0)), i): i "
          "for i, job in enumerate(jobs)}"),),
        ("tests/test_ray.py::test_ray_backend_is_bit_identical_to_local[kinematic]",),
    ),
    Mutant(
        "ray-worker-death-fatal",
        "a SIGKILLed Ray worker ends the run instead of restarting its unit",
        (("run_ray",
          "restart_or_fail(dead, [i], jobs, None if stop.is_set() else retry,",
          "restart_or_fail(dead, [i], jobs, None,"),),
        ("tests/test_ray.py::test_sigkilled_ray_worker_restarts_from_its_checkpoint",),
    ),
    Mutant(
        "ray-node-death-fatal",
        "a Ray node that dies (NodeDiedError) ends the run instead of restarting its unit",
        (("_ray_died", '"WorkerCrashedError", "NodeDiedError", ',
          '"WorkerCrashedError", '),),
        ("tests/test_ray.py::test_lost_ray_node_heals_bit_identical_with_one_line",),
    ),
    Mutant(
        "ray-resume-from-zero",
        "--resume --backend ray ignores the checkpoints and retrains from step 0",
        (("_train", "select_checkpoint(folder, _warn) if resume else None",
          'select_checkpoint(folder, _warn) if resume and backend == "local" else None'),),
        ("tests/test_ray.py::test_exhausted_restarts_on_ray_then_resume_on_ray",),
    ),
    Mutant(
        "ray-ctrl-c-kills-units",
        "Ctrl-C on --backend ray kills the units instead of letting them checkpoint",
        (("run_ray", "ray.cancel(ref, force=False)\n",
          "ray.cancel(ref, force=True)\n"),),
        ("tests/test_ray.py::test_ctrl_c_on_ray_checkpoints_every_unit_and_leaves_no_ray_process",),
    ),
    Mutant(
        "ray-limit-jobs-out-of-order",
        "the MuJoCo limit search on Ray gets its episodes' results in the wrong order",
        (("ray_imap", "        for ref in refs:\n            yield from ray.get(ref)",
          "        for ref in refs[::-1]:\n            yield from ray.get(ref)"),),
        ("tests/test_ray.py::test_mujoco_limit_search_on_ray_equals_local",),
    ),
    # --- the spec, the Gymnasium env, the new learners -----------------------------------
    Mutant(
        "spec-bounds-wider-than-step-accepts",
        "the action spec says [-2, 2] while step accepts only [-1, 1]",
        (("action_spec", "(NUM_JOINTS,), np.float64, ACTION_MIN, ACTION_MAX, name=ACTION_NAME",
          "(NUM_JOINTS,), np.float64, 2 * ACTION_MIN, 2 * ACTION_MAX, name=ACTION_NAME"),),
        ("tests/test_env_contract.py::test_spec_only_random_agent_never_errs[kinematic]",),
    ),
    Mutant(
        "gym-env-ignores-reset-seed",
        "the Gymnasium env's reset(seed=...) does not re-seed the motor noise",
        (("CrawlerGymEnv.reset", "ts = self._env.reset(seed=seed)", "ts = self._env.reset()"),),
        ("tests/test_gym_env.py::test_reset_seed_reproducible_and_matches_make_env[kinematic]",),
    ),
    Mutant(
        "qlearn-ignores-learning-rate",
        "Q-learning always uses the learning rate 0.5, whatever --alpha says",
        (("QLearner.update", "self.q[rows, c, k] += cfg.alpha * (",
          "self.q[rows, c, k] += 0.5 * ("),),
        ("tests/test_baselines.py::test_qlearn_update_is_the_textbook_rule",
         "tests/test_baselines.py::test_qlearn_learns_and_its_parameters_matter"),
    ),
    Mutant(
        "whole-trial-learners-share-one-seed",
        "every SB3 trial gets trial 0's seeds",
        (("_run_trial", "trial_seeds(job.config.seed, job.config.trials)[k]",
          "trial_seeds(job.config.seed, job.config.trials)[0]"),),
        ("tests/test_baselines.py::test_every_new_algo_runs_on_both_sims[ppo-kinematic]",),
    ),
    Mutant(
        "render-ignores-registry-policy",
        "scripts/render.py --policy loads every run as a logistic theta",
        (("run_policy_actions", "if entry is not None and entry.policy_actions is not None:",
          "if False:"),),
        ("tests/test_baselines.py::test_render_films_the_new_learners[qlearn]",),
    ),
    Mutant(
        "compare-reach-before-full-window",
        "the comparison's steps-to-90 % counts from the first step, before a full window",
        (("row_stats", "        hit[:, : WINDOW - 1] = 0\n", ""),),
        ("tests/test_compare.py::test_row_stats_steps_to_target",),
    ),
    Mutant(
        "compare-retrains-finished-learner",
        "a comparison ignores a finished learner's run directory and trains it again",
        (("_run_learner", '    if same and (run / "summary.json").is_file():\n',
          "    if False:\n"),),
        ("tests/test_compare.py::test_learner_runs_are_run_dirs_reused_when_finished",),
    ),
    Mutant(
        "replay-lowers-the-limit",
        "limit.py --replay stores its best as the limit even when the limit on file is faster",
        (("store_replay", '    if best["mean"] > entry["limit"]:', "    if True:"),),
        ("tests/test_limit_replay.py::test_store_replay_raises_the_limit_only_when_faster",),
    ),
    Mutant(
        "committed-figure-changed",
        "a committed figure changes (nac-robust's 100k-step mean in the kinematic comparison) "
        "and the docs are not regenerated",
        (("renders/compare_kinematic.json", '          "mean": 1.7267102934471859,',
          '          "mean": 1.7167102934471859,'),),
        ("tests/test_docs.py::test_the_docs_match_the_committed_data",),
    ),
    Mutant(
        "limits-record-lowered",
        "limit.py --replay --update-limits overwrites a replay's record with a lower value",
        (("store_replay",
          '        refuse_if_lower(f"the replay {key}", best["mean"], old["noisy"], path, holds)\n',
          ""),),
        ("tests/test_limit_replay.py::test_a_lower_replay_is_refused_and_says_what_the_file_holds",),
    ),
    Mutant(
        "limits-search-lowered",
        "limit.py --update-limits stores a search result below the limit on file",
        (("update_limits_file",
          '    refuse_if_lower(f"the {result[\'sim\']} limit", entry["limit"], old.get("limit"), path, src)\n',
          ""),),
        ("tests/test_limit_replay.py::test_a_lower_search_result_is_refused",),
    ),
    Mutant(
        "results-keep-wall-times",
        "a result file keeps its wall times (regenerating identical results dirties git)",
        (("VOLATILE_KEYS", '"wall_time_s", "wall_s", ', ""),),
        ("tests/test_experiments.py::test_identical_results_rewrite_identical_bytes",),
    ),
    Mutant(
        "replay-plays-trial-zero",
        "limit.py --replay plays trial 0's policy for every trial",
        (("_measure", "run_policy_actions(Path(run_dir), trial,",
          "run_policy_actions(Path(run_dir), 0,"),),
        ("tests/test_limit_replay.py::test_replay_measures_each_policy_and_re_measures_the_best",),
    ),
    Mutant(
        "greedy-replay-samples",
        "limit.py --replay --greedy still samples the logistic policies",
        (("greedy_uniforms", "    if greedy:\n        return lambda: np.full",
          "    if False:\n        return lambda: np.full"),),
        ("tests/test_limit_replay.py::test_greedy_replay_plays_the_likelier_action",),
    ),
    # --- issue "The crawler where RL users already work" -----------------------------------
    Mutant(
        "task-random-keeps-old-block",
        "replacing the MuJoCo task's random (as converters do) keeps the old stream's queued "
        "turns (the block behaviour before the fix: only reseed() flushed)",
        (("BlockDrawnRandom._random", "        self._rng = random\n        self._flush_turns()\n",
          "        self._rng = random\n"),
         ("CrawlerTask.reseed",
          "        self._random = np.random.RandomState(np.random.MT19937(robot.as_seed_sequence(seed)))\n",
          "        self._random = np.random.RandomState(np.random.MT19937(robot.as_seed_sequence(seed)))\n"
          "        self._flush_turns()\n"),
         ("CrawlerTask.initialize_episode", "        self.flush_if_reseeded()", "        pass")),
        ("tests/test_mujoco_model.py::test_replacing_the_task_random_like_converters_is_deterministic"
         "[assign-private]",),
    ),
    Mutant(
        "task-random-seeded-in-place-keeps-old-block",
        "an in-place task.random.seed(s) before reset keeps the old stream's queued turns",
        (("CrawlerTask.initialize_episode", "        self.flush_if_reseeded()", "        pass"),),
        ("tests/test_mujoco_model.py::test_replacing_the_task_random_like_converters_is_deterministic"
         "[seed-in-place]",),
    ),
    Mutant(
        "entry-point-ignores-kernel",
        "the cached entry points are keyed without the kernel: one learner runs another's",
        (("_call_batch", "    key = (dispatcher, *map(_arg_kind, args))",
          "    key = (dispatcher, *map(_arg_kind, args[1:]))"),),
        ("tests/test_learners.py::test_cached_entry_points_equal_the_dispatcher_bit_for_bit",),
    ),
    # --- the machine's limits ----------------------------------------------------------
    Mutant(
        "memory-need-unchecked",
        "a run too big for the memory is started (and fails later in the allocator)",
        (("check_fits", "    if mem is not None and need.memory > mem:",
          "    if False:"),),
        ("tests/test_resources.py::test_too_much_memory_is_refused",
         "tests/test_resources.py::test_a_resumed_config_too_big_is_refused"),
    ),
    Mutant(
        "disk-need-unchecked",
        "a run too big for the disk is started (and ends in ENOSPC)",
        (("check_fits", "    if free is not None and disk > free:",
          "    if False:"),),
        ("tests/test_resources.py::test_a_full_disk_is_refused_and_no_run_directory_is_made",),
    ),
    Mutant(
        "full-disk-error-unnamed",
        "a failed write is reported without the file it was writing",
        (("_naming",
          "    if err.filename is not None and str(err.filename) == str(path):\n        return err\n",
          "    return err\n"),),
        ("tests/test_full_disk.py::test_a_full_disk_stops_the_run_in_one_line_and_resume_is_bit_identical[kinematic]",),
    ),
    Mutant(
        "ray-node-loss-silent",
        "a unit restarted after a lost Ray node is not reported",
        (("_train.retry",
          '        _warn(f"restart: {dead}; unit {i} continues from step {_start_step(job):,}")\n',
          ""),),
        ("tests/test_ray.py::test_lost_ray_node_heals_bit_identical_with_one_line",),
    ),
    Mutant(
        "ray-logs-unfiltered",
        "Ray's raylet log lines reach the user's terminal",
        (("quiet_ray_errors.filtered", '        if data.get("pid") == "raylet":\n            return\n',
          ""),),
        ("tests/test_ray.py::test_lost_ray_node_heals_bit_identical_with_one_line",
         "tests/test_ray.py::test_a_raylets_last_log_lines_stay_off_the_terminal"),
    ),
    Mutant(
        "ray-logs-at-shutdown",
        "Ray's messages printed while it shuts down reach the terminal",
        (("ray_session",
          "    with quiet:  # around the shutdown too: Ray's error listener prints until it is joined\n"
          "        try:\n            yield\n        finally:\n            ray.shutdown()\n",
          "    try:\n        with quiet:\n            yield\n    finally:\n        ray.shutdown()\n"),),
        ("tests/test_ray.py::test_a_raylet_line_printed_while_ray_shuts_down_stays_off_the_terminal",),
    ),
    Mutant(
        "rename-before-write",
        "the atomic writer renames its temp file into place before the data is in it",
        (("write_stream_atomic", "        with os.fdopen(fd, \"wb\") as f:\n",
          "        os.replace(tmp, path)\n        tmp = str(path)\n        with os.fdopen(fd, \"wb\") as f:\n"),),
        ("tests/test_full_disk.py::test_a_failed_write_leaves_the_old_file_whole",),
    ),
    # --- the model-based learner (rlsnac/learners/mbie.py) -------------------------------
    Mutant(
        "mbie-stale-model",
        "mbie plans once, at its first planning step, and then acts on that stale model",
        (("mbie_step", "    if (t + 1) % int(cfg[PLAN_EVERY]) == 0:\n",
          "    if t + 1 == int(cfg[PLAN_EVERY]):\n"),),
        ("tests/test_mbie.py::test_planned_q_is_the_fixed_point_of_the_current_model",
         "tests/test_mbie.py::test_factored_plan_is_the_fixed_point_of_the_factored_model",
         "tests/test_mbie.py::test_learns_quickly_on_the_kinematic_crawler"),
    ),
    Mutant(
        "mbie-no-exploration",
        "mbie's exploration switched off: no bonus, and an untried pair is worth 0, not V_max",
        (("MBIELearner.kernel_config", "        return (c.gamma, c.beta, c.v_max,",
          "        return (c.gamma, 0.0, 0.0,"),),
        ("tests/test_mbie.py::test_optimism_prefers_untried_actions",
         "tests/test_mbie.py::test_learns_quickly_on_the_kinematic_crawler"),
    ),
    Mutant(
        "zoo-yaml-stale-default",
        "PPO's batch_size default changes but the shipped RL Zoo file keeps the old value",
        (("PPOConfig.batch_size", "    batch_size: int = 256\n", "    batch_size: int = 128\n"),),
        ("tests/test_zoo.py::test_zoo_files_equal_the_cli_defaults[ppo-kinematic]",),
    ),
    Mutant(
        "zoo-translation-drops-gamma",
        "the Zoo translation writes SB3's default gamma instead of ours (file regenerated)",
        (("zoo_hyperparams", '        **kw,\n    }\n', '        **kw,\n        "gamma": 0.9,\n    }\n'),
         ("rlsnac/data/zoo/a2c_mujoco.yml", "0.003\n  gamma: 0.99\n  n_steps: 32\n  gae_lambda: 1.0\n"
          "  ent_coef: 0.0\nrlsnac/Crawler-v0:",
          "0.003\n  gamma: 0.9\n  n_steps: 32\n  gae_lambda: 1.0\n  ent_coef: 0.0\nrlsnac/Crawler-v0:"),
         ("rlsnac/data/zoo/a2c_mujoco.yml", "0.003\n  gamma: 0.99\n  n_steps: 32\n  gae_lambda: 1.0\n"
          "  ent_coef: 0.0\n", "0.003\n  gamma: 0.9\n  n_steps: 32\n  gae_lambda: 1.0\n  ent_coef: 0.0\n")),
        ("tests/test_zoo.py::test_zoo_files_equal_the_cli_defaults[a2c-mujoco]",),
    ),
    Mutant(
        "limit-policy-replayed-sampled",
        "the kept policy of a replay record is played sampled, whatever the record says",
        (("replay_record", 'steps, warmup, record["greedy"]))',
          "steps, warmup, False))"),),
        ("tests/test_limit.py::test_the_policy_that_sets_the_limit_is_committed_and_replays_to_it",),
    ),
    Mutant(
        "export-keeps-trial-0",
        "export_trial keeps trial 0's policy, whichever trial was asked for",
        (("export_trial", "arrays[key] = f[key][trial : trial + 1]",
          "arrays[key] = f[key][0:1]"),),
        ("tests/test_limit_replay.py::test_stored_replay_keeps_the_best_trials_policy_and_replays_exactly",),
    ),
    Mutant(
        "tensorboard-velocity-window",
        "the logged velocity averages the last 100 steps instead of the run's window",
        (("write_scalars", "w = min(window, t)", "w = min(every, t)"),),
        ("tests/test_tensorboard.py::test_every_trial_logs_its_velocity_and_reward_and_results_do_not_change",),
    ),
    Mutant(
        "compare-restarts-sb3",
        "the comparison starts an unfinished SB3 run again instead of resuming it",
        (("_run_learner", 'resume = same and (run / "checkpoints").is_dir()',
          "resume = False"),),
        ("tests/test_compare.py::test_ctrl_c_is_one_line_and_the_same_command_resumes_sb3_bit_for_bit",),
    ),
    Mutant(
        "compare-ctrl-c-traceback",
        "Ctrl-C on compare.py ends in a traceback",
        (("compare_main", "    except Interrupted as stop:\n", "    except KeyError as stop:\n"),),
        ("tests/test_compare.py::test_ctrl_c_is_one_line_and_the_same_command_resumes_sb3_bit_for_bit",),
    ),
    Mutant(
        "benchmark-sb3-ratio-inverted",
        "the PPO timing pair's ratio is one env over the defaults",
        (("sb3_rows",
          'ratio, target = seconds["defaults"] / seconds["one env"], PPO_BATCH_TARGET[sim]',
          'ratio, target = seconds["one env"] / seconds["defaults"], PPO_BATCH_TARGET[sim]'),),
        ("tests/test_benchmark.py::test_benchmark_quick_prints_table_and_json",),
    ),
    Mutant(
        "vector-threads-skip-an-env",
        "each thread's share of the MuJoCo vector env leaves out its last env",
        (("CrawlerVectorEnv._step_mujoco",
          "chunks = [range(k * n // threads, (k + 1) * n // threads) for k in range(threads)]",
          "chunks = [range(k * n // threads, (k + 1) * n // threads - 1) for k in range(threads)]"),),
        ("tests/test_gym_vector_env.py::test_mujoco_threads_give_the_one_thread_results_bit_for_bit",),
    ),
    Mutant(
        "sb3-tensorboard-ignored",
        "--tensorboard does not reach SB3's logger",
        (("train_trial", 'configure(tensorboard, ["tensorboard"]) if tensorboard',
          "configure(tensorboard, []) if tensorboard"),),
        ("tests/test_tensorboard.py::test_sb3_trials_log_sb3s_scalars_too_and_keep_their_rewards",),
    ),
    Mutant(
        "readme-timing-hides-failures",
        "the README's test command is timed as good when some of its tests failed",
        (("pytest_summary",
          'return count.get("passed", 0), count.get("failed", 0) + count.get("error", 0)',
          'return count.get("passed", 0), count.get("error", 0)'),),
        ("tests/test_readme_claims.py::test_ci_runs_the_readmes_test_command_and_its_timing_is_of_it",),
    ),
    Mutant(
        "readme-timing-machine-speed-one-probe",
        "the machine's speed beside the README's times is one probe's, not the runs' median",
        (("_median_rate", "return statistics.median(rates) if rates else None",
          "return rates[0] if rates else None"),),
        ("tests/test_readme_claims.py::test_time_readme_records_the_medians_and_the_pytest_part_apart",),
    ),
    Mutant(
        "ci-runs-another-test-command",
        "CI runs a test command other than the README's",
        ((".ci/run", "\npython -m pytest -q -n logical\n", "\npython -m pytest -q -n 1\n"),),
        ("tests/test_readme_claims.py::test_ci_runs_the_readmes_test_command_and_its_timing_is_of_it",),
    ),
    # --- results name their engine: MuJoCo results are bit-identical under one release -------
    Mutant(
        "result-engine-unrecorded",
        "a MuJoCo Fig. 1 no longer records the MuJoCo and dm_control releases it ran on",
        (("reproduce_fig1", "        **engine_field(sim),\n", ""),),
        ("tests/test_experiments.py::test_a_mujoco_fig1_names_the_engine_it_ran_on",),
    ),
    Mutant(
        "compare-merge-mixes-engines",
        "compare --merge adds learners to a table made under another MuJoCo release",
        (("compare",
          'if old.get("engine_versions") != meta.get("engine_versions"):', "if False:"),),
        ("tests/test_compare.py::test_a_mujoco_comparison_names_its_engine_and_merges_only_with_the_same",),
    ),
    Mutant(
        "remeasure-trusts-a-stale-record",
        "limit.py --remeasure rewrites a record of the same MuJoCo that no longer replays",
        (("remeasure_records",
          'if was == versions and per_seed != rec["per_seed"]:', "if False:"),),
        ("tests/test_limit_replay.py::test_remeasure_refuses_a_record_of_this_engine_that_no_longer_replays",),
    ),
    Mutant(
        "remeasure-keeps-unmade-records",
        "limit.py --remeasure keeps a record of another MuJoCo that it could not make again",
        (("remeasure_records", 'del entry["replays"][key]', "pass"),),
        ("tests/test_limit_replay.py::test_remeasure_after_an_engine_upgrade_takes_the_new_values_even_if_lower",),
    ),
    Mutant(
        "replay-lowers-within-an-engine",
        "store_replay lets a lower value replace a record made under the same MuJoCo",
        (("store_replay", '.get("engine_versions", {}) == versions', '.get("engine_versions", {}) == "never"'),),
        ("tests/test_limit_replay.py::test_a_replay_replaces_a_record_of_another_engine_even_if_lower",),
    ),
    Mutant(
        "from-data-ignores-out",
        "compare.py --from-data redraws beside the data, whatever --out says (renders/ rewritten)",
        (("compare_main", "draw(args.from_data, args.out)", "draw(args.from_data)"),),
        ("tests/test_compare.py::test_compare_writes_and_redraws",),
    ),
    # --- the registered ids and their clients ------------------------------------------------
    Mutant(
        "sim-ids-without-time-limit",
        "the per-simulator ids are registered without their 1,000-step time limit",
        (("register", '({"id_sim": sim}, MAX_EPISODE_STEPS)', '({"id_sim": sim}, None)'),),
        ("tests/test_gym_ids.py::test_an_id_per_simulator_with_a_time_limit[kinematic]",),
    ),
    Mutant(
        "sim-ids-one-simulator",
        "both per-simulator ids build the kinematic crawler",
        (("register", '({"id_sim": sim}, MAX_EPISODE_STEPS)',
          '({"id_sim": "kinematic"}, MAX_EPISODE_STEPS)'),),
        ("tests/test_gym_ids.py::test_an_id_per_simulator_with_a_time_limit[mujoco]",),
    ),
    Mutant(
        "sim-id-overridden-by-sim",
        "gymnasium.make('rlsnac/CrawlerMujoco-v0', sim='kinematic') builds the kinematic crawler",
        (("id_kwargs", "        if sim != id_sim:\n", "        if False:\n"),),
        ("tests/test_gym_ids.py::test_a_per_simulator_id_refuses_another_sim",),
    ),
    Mutant(
        "noise-string-read-as-true",
        'noise="false" is accepted (and, being a non-empty string, turns the noise on)',
        (("check_values", "if not isinstance(value, (bool, np.bool_)):", "if False:"),),
        ("tests/test_gym_ids.py::test_bad_options_are_refused_in_one_line[noise-str]",),
    ),
    Mutant(
        "frame-size-zero-accepted",
        "width=0 is accepted (a frame with no columns)",
        (("check_values", "or not isinstance(value, (int, np.integer)) or value < 1:",
          "or not isinstance(value, (int, np.integer)) or value < 0:"),),
        ("tests/test_gym_ids.py::test_bad_options_are_refused_in_one_line[width-0]",),
    ),
    Mutant(
        "human-render-through-pygame",
        "the ids' entry point is the class again: render_mode='human' gets Gymnasium's pygame wrapper",
        (("register", 'entry_point="rlsnac.sims.gym_env:make_crawler"',
          'entry_point="rlsnac.sims.gym_env:CrawlerGymEnv"'),),
        ("tests/test_gym_ids.py::test_bad_options_are_refused_in_one_line[human]",),
    ),
    Mutant(
        "unknown-option-not-a-typeerror",
        "an unknown keyword raises ValueError, so TorchRL's GymEnv cannot drop its frameskip probe",
        (("check_kwargs", 'raise TypeError(f"{head}; allowed:', 'raise ValueError(f"{head}; allowed:'),),
        ("tests/test_clients.py::test_torchrl_gym_env_on_each_id[kinematic]",),
    ),
    Mutant(
        "xml-error-first-line-only",
        "a model file that does not parse reports only MuJoCo's first line (no reason, no line number)",
        (("_load_physics", 'reason = " ".join(lines) if lines else type(err).__name__',
          "reason = lines[0] if lines else type(err).__name__"),),
        ("tests/test_gym_ids.py::test_an_xml_error_keeps_mujocos_reason_and_line",),
    ),
    Mutant(
        "mujoco-pickle-drops-state",
        "an unpickled MuJoCo env starts from a fresh reset instead of where the original was",
        (("CrawlerGymEnv.__setstate__", "            self._env.set_state(dm_state)\n", "            pass\n"),),
        ("tests/test_gym_ids.py::test_envs_pickle_and_continue_bit_for_bit[mujoco]",),
    ),
    Mutant(
        "kinematic-entry-lambda",
        "the kinematic simulator's entry holds a lambda again, so its env cannot be pickled",
        (("SIMULATORS", "KinematicEnv, _kinematic_env_options, KinematicBatch,",
          "KinematicEnv, lambda: _keyword_only(KinematicEnv), KinematicBatch,"),),
        ("tests/test_gym_ids.py::test_the_simulator_entries_and_the_kinematic_vector_env_pickle[kinematic]",),
    ),
    Mutant(
        "vector-reset-mask-ignored",
        "reset(options={'reset_mask': ...}) resets every env, not only the masked ones",
        (("CrawlerVectorEnv.reset", "            if not mask.all():\n", "            if False:\n"),),
        ("tests/test_gym_ids.py::test_autoreset_disabled_resets_only_the_masked_envs[kinematic]",),
    ),
    Mutant(
        "sb3-vec-truncation-as-terminal",
        "the SB3 VecEnv reports a time-limit truncation as a terminal state (no bootstrap)",
        (("CrawlerSB3VecEnv.step_wait", 'infos[k]["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])',
          'infos[k]["TimeLimit.truncated"] = False'),),
        ("tests/test_clients.py::test_sb3_bootstraps_at_the_time_limit_on_the_batched_vec_env",),
    ),
    Mutant(
        "trainer-sb3-episodes-end",
        "the trainer's SB3 trials end episodes (a time limit of 200 steps per crawler: 3,200 of 16)",
        (("train_trial",
          "n_envs, train_config.sim, noise=train_config.noise, num_threads=1, dm_seed=env_seed",
          "n_envs, train_config.sim, noise=train_config.noise, num_threads=1, dm_seed=env_seed, "
          "max_episode_steps=200, autoreset_mode='Disabled'"),),
        ("tests/test_sb3_batch.py::test_the_committed_ppo_comparison_reruns_bit_for_bit",),
    ),
    Mutant(
        "ppo-minibatch-unclamped",
        "PPO's minibatch is passed larger than its rollout (SB3 warns on every trial)",
        (("sb3_kwargs", 'kw["batch_size"] = min(kw["batch_size"], kw["n_steps"] * n_envs)',
          'kw["batch_size"] = kw["batch_size"]'),),
        ("tests/test_sb3_batch.py::test_ppo_minibatch_larger_than_the_rollout_warns_not_and_changes_nothing",),
    ),
    Mutant(
        "watch-shows-another-trial",
        "the live view is fed the first trial of the watched trial's unit, not the watched one",
        (("feed_for", "return Feed(spec, trial_ids.index(spec.trial))",
          "return Feed(spec, 0)"),),
        ("tests/test_watch.py::test_the_view_follows_the_watched_trial[kinematic-400]",),
    ),
    Mutant(
        "watch-frozen",
        "the live view is fed once, then never again (a frozen picture)",
        (("Feed.chunk", "self._next = now + self._period",
          'self._next = float("inf")'),),
        ("tests/test_watch.py::test_at_full_speed_the_view_is_throttled_but_moves",),
    ),
    Mutant(
        "watch-binds-every-interface",
        "the live view listens on every interface by default",
        (("LiveView.start", "private=host == LOOPBACK", "private=False"),),
        ("tests/test_watch.py::test_the_view_listens_on_loopback_only_by_default",),
    ),
    Mutant(
        "watch-delay-ignored",
        "--watch-delay is accepted but the watched trial is not slowed",
        (("Feed.__init__", "self.delay = float(spec.delay)", "self.delay = 0.0"),),
        ("tests/test_watch.py::test_a_slowed_view_changes_no_reward",),
    ),
    Mutant(
        "sb3-rewards-counted-as-streamed",
        "the memory check counts an SB3 run's rewards as streamed: a run needing 3 x 32 GB starts",
        (("parse_command", "streamed=LEARNERS[config.algo].streams_rewards", "streamed=True"),),
        ("tests/test_resources.py::test_an_sb3_run_counts_its_rewards_in_memory",),
    ),
    # --- the library's shape: flags scoped to their learner, the registry, the wheel ---------
    Mutant(
        "foreign-flag-accepted",
        "a flag of another learner (--lam with --algo mbie) is accepted, and ignored",
        (("foreign_flag", "        if name in owners and name not in own:", "        if False:"),),
        ("tests/test_help.py::test_a_flag_of_another_learner_is_refused_in_one_line",),
    ),
    Mutant(
        "learner-flags-of-nac",
        "every learner's flags carry nac's help and defaults (mbie's --beta is the forgetting factor)",
        (("add_learner_flags", "docs, defaults = field_docs(entry.config), entry.config()",
          'docs, defaults = field_docs(LEARNERS["nac"].config), entry.config()'),),
        ("tests/test_help.py::test_a_shared_flag_name_has_each_learners_own_help",),
    ),
    Mutant(
        "run-options-no-restarts",
        "the resolved run options restart no failed trial (the default of 3 is lost)",
        (("RunOptions.resolved", "max_restarts=MAX_RESTARTS if restartable else 0)",
          "max_restarts=0)"),),
        ("tests/test_train.py::test_the_run_options_are_built_once_frozen_and_saved_resolved",),
    ),
    Mutant(
        "recipe-vector-env-stands-still",
        "the vector env reports x = 0 for a simulator stepped through its own batch",
        (("CrawlerVectorEnv._positions",
          "return self._travelled.copy()  # the body's x since the reset, from the rewards",
          "return np.zeros(self.num_envs)"),),
        ("tests/test_recipes.py::test_recipe_simulator_runs_through_gymnasium_make_check_env_and_make_vec",),
    ),
    Mutant(
        "sb3-checkpoint-state-of-the-wrapper",
        "an SB3 checkpoint saves the env wrapper's state, not the simulator's that holds it",
        (("_state_holder", "    holder = simulator_entry(sim).env_state_holder(env.dm_env)",
          "    holder = env.dm_env"),),
        ("tests/test_sb3_batch.py::test_sb3_resume_is_bit_identical[ppo-kinematic-1]",),
    ),
    Mutant(
        "sb3-resume-drops-env-state",
        "an SB3 resume restores the model but not the simulator's state",
        (("load", '        _state_holder(env, sim).set_state(st["env"])', "        _state_holder(env, sim)"),),
        ("tests/test_recipes.py::test_ppo_trains_on_recipe_simulator_and_resumes_bit_identical[1]",),
    ),
    Mutant(
        "cli-package-imports-a-command",
        "rlsnac.cli imports a command: python -m rlsnac.cli.train warns and runs nothing",
        (("rlsnac/cli/__init__.py", 'would make runpy warn and run the other one.\n"""\n',
          'would make runpy warn and run the other one.\n"""\n\n'
          "from rlsnac.cli.train import train_main  # noqa: F401\n"),),
        ("tests/test_wheel.py::test_python_m_runs_the_command",),
    ),
    Mutant(
        "limit-command-searches-silently",
        "the package's limit command, given neither --replay nor --remeasure, does nothing and exits 0",
        (("limit_main", "        if args.replay is None and not args.remeasure:", "        if False:"),),
        ("tests/test_limit_replay.py::test_the_package_command_replays_and_refuses_a_search_in_one_line",),
    ),
    # --- the docs' comparative claims --------------------------------------------------------
    Mutant(
        "comparative-bold-without-interval",
        "the comparatives table bolds the highest IQM even where its interval does not separate it",
        (("_column", "return cis, top if lead else None, sentence", "return cis, top, sentence"),),
        ("tests/test_doc_stats.py::test_a_learner_is_bold_only_where_it_is_ahead_of_every_other",),
    ),
    Mutant(
        "prob-improvement-ties-win",
        "the probability of improvement counts a tie as a win",
        (("prob_improvement", "return ((x > y) + 0.5 * (x == y)).mean(axis=(-2, -1))",
          "return ((x >= y) + 0.0 * (x == y)).mean(axis=(-2, -1))"),),
        ("tests/test_doc_stats.py::test_probability_of_improvement_is_mann_whitneys_u_over_the_pairs",),
    ),
    Mutant(
        "spread-claim-without-interval",
        "the Fig. 1 verdict says 'a smaller spread' whatever the std ratio's interval",
        (("block_fig1_verdict", '-1: "a smaller spread"}[stats.separated(rlo, rhi, at=1.0)]',
          '-1: "a smaller spread"}[-1]'),),
        ("tests/test_doc_stats.py::test_the_fig1_verdict_says_smaller_spread_only_when_its_interval_is_below_one",),
    ),
]  # fmt: skip


class AnchorError(RuntimeError):
    """A patch's old text is not in its anchor exactly once."""


def definitions(text: str) -> list[tuple[str, int, int]]:
    """(qualified name, start, end) character spans of every def and class in a module's
    `text`, and of every assignment to a name at module or class level (a constant, a
    dataclass field)."""
    starts = [0]
    for line in text.splitlines(keepends=True):
        starts.append(starts[-1] + len(line))
    out: list[tuple[str, int, int]] = []

    def span(node: ast.stmt) -> tuple[int, int]:
        first = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])
        return starts[first - 1], starts[node.end_lineno]

    def visit(body: list[ast.stmt], prefix: str, in_def: bool) -> None:
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                out.append((prefix + node.name, *span(node)))
                visit(node.body, prefix + node.name + ".",
                      in_def or not isinstance(node, ast.ClassDef))  # fmt: skip
            elif isinstance(node, (ast.Assign, ast.AnnAssign)) and not in_def:
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                out.extend((prefix + t.id, *span(node)) for t in targets if isinstance(t, ast.Name))

    visit(ast.parse(text).body, "", False)
    return out


def index(root: Path = ROOT) -> dict[str, list[str]]:
    """Qualified name -> the files (relative to root) that define it, over SOURCE_DIRS."""
    files = [
        f for d in SOURCE_DIRS if (root / d).is_dir() for f in sorted((root / d).rglob("*.py"))
    ]
    files += sorted((root / "tests").glob("_*.py"))
    out: dict[str, list[str]] = {}
    for f in files:
        rel = f.relative_to(root).as_posix()
        for name in dict.fromkeys(name for name, _, _ in definitions(f.read_text())):
            out.setdefault(name, []).append(rel)
    return out


def resolve(mutant: Mutant, defs: dict[str, list[str]], root: Path = ROOT) -> dict[str, str]:
    """The mutated text of every file the mutant patches. Its patches apply in order, each
    old text found exactly once in its anchor (after the patches before it)."""
    texts: dict[str, str] = {}
    patched: set[str] = set()

    def text_of(rel: str) -> str:
        if rel not in texts:
            texts[rel] = (root / rel).read_text()
        return texts[rel]

    for anchor, old, new in mutant.patches:
        if "/" in anchor or (root / anchor).is_file():
            if not (root / anchor).is_file():
                raise AnchorError(f"{mutant.name}: {anchor} does not exist (was it moved?)")
            spans = [(anchor, 0, len(text_of(anchor)))]
        elif anchor not in defs:
            raise AnchorError(f"{mutant.name}: no definition named {anchor!r} (renamed?)")
        else:
            spans = [(rel, a, b) for rel in defs[anchor]
                     for name, a, b in definitions(text_of(rel)) if name == anchor]  # fmt: skip
        hits = [(rel, a + i) for rel, a, b in spans
                for i in _find_all(text_of(rel)[a:b], old)]  # fmt: skip
        if len(hits) != 1:
            raise AnchorError(
                f"{mutant.name}: the text {old!r} occurs {len(hits)} times in {anchor} "
                "(expected once); update the mutant to the refactored code"
            )
        ((rel, at),) = hits
        texts[rel] = texts[rel][:at] + new + texts[rel][at + len(old) :]
        patched.add(rel)
    return {rel: texts[rel] for rel in patched}


def _find_all(text: str, old: str) -> list[int]:
    out, i = [], text.find(old)
    while i >= 0:
        out.append(i)
        i = text.find(old, i + 1)
    return out


def repository_files(root: Path = ROOT) -> list[str]:
    """Tracked and untracked-but-not-ignored files (uncommitted tests count too)."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root, capture_output=True, check=True,
    )  # fmt: skip
    return sorted({p for p in out.stdout.decode().split("\0") if p})


def copy_repository(dest: Path, files: list[str], root: Path = ROOT) -> None:
    """Copies `files` to `dest`, symlinks as symlinks and with their times (numba's cache
    keys on the source's mtime, so unpatched modules load the shared cache)."""
    if dest.exists():
        shutil.rmtree(dest)
    for rel in files:
        src, dst = root / rel, dest / rel
        if not src.exists() and not src.is_symlink():  # deleted in the work tree
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        else:
            shutil.copy2(src, dst)


def apply(texts: dict[str, str], dest: Path) -> None:
    for rel, text in texts.items():
        (dest / rel).write_text(text)


def clone_cache(cache: Path, src: Path, dst: Path) -> None:
    """numba files its cache under the source's absolute folder: a copy at another path
    starts cold, so the baseline's cache is copied to each further copy's place."""
    here = cache / src.relative_to(src.anchor)
    if here.is_dir():
        shutil.copytree(here, cache / dst.relative_to(dst.anchor), dirs_exist_ok=True)


def run_tests(
    dest: Path, nodes: tuple[str, ...], cache: Path, timeout: float, workers: int = 0
) -> tuple[int, str]:
    """pytest's exit status on `nodes` in the copy `dest` (-1: timed out), and its output."""
    env = {**os.environ, "PYTHONPATH": str(dest), "NUMBA_CACHE_DIR": str(cache)}
    env.setdefault("MUJOCO_GL", "egl")
    # addopts overridden: the named tests run as they are, slow ones too
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
           "-o", "addopts=", *nodes]  # fmt: skip
    if workers:
        cmd += ["-n", str(workers), "--dist", "loadgroup"]
    try:
        proc = subprocess.run(cmd, cwd=dest, env=env, capture_output=True, text=True,
                              timeout=timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        return -1, "(timed out)"
    return proc.returncode, proc.stdout + proc.stderr


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.mutants", description=__doc__.split("\n")[0])
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    p.add_argument("--list", action="store_true", help="list the mutants and exit")
    p.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    p.add_argument("--keep", action="store_true", help="keep the temporary folder")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per pytest run")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="mutants run at once (default: one per core)")  # fmt: skip
    p.add_argument("-v", "--verbose", action="store_true", help="print pytest's output")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs must be at least 1, got {args.jobs}")
    mutants = MUTANTS
    if args.only:
        unknown = set(args.only) - {m.name for m in MUTANTS}
        if unknown:
            p.error(f"unknown mutant(s): {', '.join(sorted(unknown))}")
        mutants = [m for m in MUTANTS if m.name in args.only]
    if args.list:
        for m in mutants:
            print(f"{m.name}: {m.what}\n    " + "\n    ".join(m.tests))
        return 0
    # Every anchor must be found before anything runs (a refactor is noticed at once).
    defs = index()
    try:
        patches = {m.name: resolve(m, defs) for m in mutants}
    except AnchorError as e:
        print(f"python -m tests.mutants: error: {e}", file=sys.stderr)
        return 2

    tmp = Path(tempfile.mkdtemp(prefix="rlsnac-mutants-"))
    cache = tmp / "numba-cache"
    copies = [tmp / f"repo{k}" for k in range(min(args.jobs, len(mutants)))]
    files = repository_files()
    t_start = time.perf_counter()
    try:
        if not args.no_baseline:
            nodes = tuple(dict.fromkeys(n for m in mutants for n in m.tests))
            copy_repository(copies[0], files)
            t0 = time.perf_counter()
            rc, output = run_tests(copies[0], nodes, cache, args.timeout, workers=len(copies))
            print(f"baseline (no mutant), {len(nodes)} tests: exit {rc} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
            if rc != 0:
                print(output[-4000:])
                print("the named tests fail without a mutant: nothing can be concluded")
                return 1
            for dest in copies[1:]:
                clone_cache(cache, copies[0], dest)
        free = list(copies)
        lock, ray_lock = threading.Lock(), threading.Lock()

        def one(m: Mutant) -> tuple[str, tuple[str, ...], str]:
            with lock:
                dest = free.pop()
            # Ray's tests each start a cluster of their own: one at a time.
            ray = any(n.startswith("tests/test_ray.py") for n in m.tests)
            try:
                if ray:
                    ray_lock.acquire()
                copy_repository(dest, files)
                apply(patches[m.name], dest)
                t0 = time.perf_counter()
                rc, output = run_tests(dest, m.tests, cache, args.timeout)
            finally:
                if ray:
                    ray_lock.release()
                with lock:
                    free.append(dest)
            verdict = {0: "NO (survived)", 1: "yes"}.get(rc, f"ERROR (pytest exit {rc})")
            print(f"{m.name}: {verdict} ({time.perf_counter() - t0:.0f} s)", flush=True)
            if args.verbose or rc not in (0, 1):
                print(output[-3000:], flush=True)
            return m.name, m.tests, verdict

        with concurrent.futures.ThreadPoolExecutor(len(copies)) as pool:
            rows = list(pool.map(one, mutants))
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    print()
    print("| mutant | tests | caught? |")
    print("|---|---|---|")
    for name, tests, verdict in rows:
        short = "<br>".join(t.removeprefix("tests/") for t in tests)
        print(f"| {name} | {short} | {verdict} |")
    survived = [r[0] for r in rows if r[2] != "yes"]
    print(f"\n{len(rows) - len(survived)}/{len(rows)} mutants caught"
          + (f"; not caught: {', '.join(survived)}" if survived else "")
          + f" in {time.perf_counter() - t_start:.0f} s")  # fmt: skip
    return 0 if not survived else 1


if __name__ == "__main__":
    sys.exit(main())
