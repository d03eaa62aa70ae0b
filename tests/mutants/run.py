"""Mutation check of the test suite: each mutant is a bug planted as a textual patch.

For each mutant: copy the repository's files (git ls-files, symlinks kept) to a temp
folder, apply its patches (file, exact old text, new text; the old text must occur exactly
once, else this fails loudly, so a refactor that moves the code is noticed), run the named
tests there (`python -m pytest -q -x NODE...`, PYTHONPATH = the copy) and require them to
FAIL. First the same tests must pass on the unmutated copy (else a failure means nothing).

Prints a table `mutant | tests | caught?`; exits 1 if a mutant survives or errs.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@dataclasses.dataclass(frozen=True)
class Mutant:
    name: str
    what: str
    patches: tuple[tuple[str, str, str], ...]
    """(file relative to the repository, exact old text, new text)."""
    tests: tuple[str, ...]


MUTANTS = [
    # --- the audit's planted bugs --------------------------------------------------------
    Mutant(
        "mujoco-camera-black",
        "the MuJoCo camera returns a black image (the overlay still changes every frame)",
        (("rlsnac/sims/mujoco_camera.py",
          "img = physics.render(height=height, width=width, camera_id=cam)",
          "img = 0 * physics.render(height=height, width=width, camera_id=cam)"),),
        ("tests/test_render.py::test_mujoco_offscreen_video[.mp4]",),
    ),
    Mutant(
        "kinematic-figure-blank",
        "the kinematic stick figure draws no robot (the title still changes every frame)",
        (("rlsnac/sims/stick_figure.py",
          'color="#4a6fa5"))', 'color="#4a6fa5", visible=False))'),
         ("rlsnac/sims/stick_figure.py", 'color="#d08c2f", lw=4, ms=5)', 'color="#d08c2f", lw=0, ms=0)')),
        # .mp4: a GIF writer merges equal frames, which a frame count would notice instead
        ("tests/test_render.py::test_kinematic_stick_figure[.mp4]",),
    ),
    Mutant(
        "sweep-ignores-grid",
        "every sweep cell trains the default learner",
        (("rlsnac/experiments/sweep.py", "    res = train(config)\n",
          "    res = train(dataclasses.replace(config, learner=type(config.learner)()))\n"),),
        ("tests/test_experiments.py::test_sweep_cells_are_direct_runs_of_their_configs",),
    ),
    Mutant(
        "fig1-paper-nac-twice",
        "Fig. 1 trains the paper's RLS-NAC in both slots, ignoring --lam and SGA",
        (("rlsnac/experiments/fig1.py",
          "rewards = train(config, progress=progress, workers=workers).rewards",
          "rewards = train(TrainConfig(sim=config.sim, trials=config.trials, "
          "steps=config.steps, seed=config.seed), progress=progress, workers=workers).rewards"),),
        ("tests/test_experiments.py::test_fig1_curves_are_direct_runs_of_both_configs",),
    ),
    Mutant(
        "resume-from-zero-kinematic",
        "--resume ignores the checkpoint and retrains from step 0 (kinematic)",
        (("rlsnac/training/trainer.py", "    if job.restore_from is not None:\n", "    if False:\n"),),
        ("tests/test_resume.py::test_sigkill_then_resume_is_bit_identical[kinematic]",),
    ),
    Mutant(
        "resume-from-zero-mujoco",
        "--resume ignores the checkpoint and retrains from step 0 (MuJoCo)",
        (("rlsnac/training/trainer.py", "    if job.restore_from is not None:\n", "    if False:\n"),),
        ("tests/test_resume.py::test_sigkill_then_resume_is_bit_identical[mujoco]",
         "tests/test_resume.py::test_sigint_checkpoints_and_resumes[mujoco]"),
    ),
    Mutant(
        "warm-up-does-nothing",
        "kinematic_loop.warm_up compiles nothing",
        (("rlsnac/training/kinematic_loop.py",
          "    t0 = time.perf_counter()\n    # Two trials",
          '    return {"seconds": 0.0, "compiled": 0}\n    t0 = time.perf_counter()\n'
          "    # Two trials"),),
        ("tests/test_fused.py::test_warm_up_from_a_cold_cache",),
    ),
    Mutant(
        "row-kernels-compile-at-import",
        "every learner's row kernels compile when the registry imports it, not when first used",
        (("rlsnac/learners/base.py", "        functools.update_wrapper(self, py_func)\n",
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
        "sga-default-changed",
        "SGA's tuned default baseline rate changes (the README's results table moves)",
        (("rlsnac/learners/sga.py", "    baseline_rate: float = 0.003\n",
          "    baseline_rate: float = 0.01\n"),),
        ("tests/test_readme_claims.py::test_readme_kinematic_results_table",),
    ),
    Mutant(
        "no-noise-ignored",
        "train.py --no-noise trains with noise",
        (("rlsnac/cli/train.py", "noise=not args.no_noise,", "noise=True,"),),
        ("tests/test_readme_claims.py::test_no_noise_flag",),
    ),
    Mutant(
        "window-ignored",
        "train.py --window is ignored",
        (("rlsnac/cli/train.py", 'window=pick("window"),', "window=1000,"),),
        ("tests/test_readme_claims.py::test_window_flag",),
    ),
    Mutant(
        "checkpoint-every-ignored",
        "train.py --checkpoint-every is ignored (always 100)",
        (("rlsnac/cli/train.py", "checkpoint_every=args.checkpoint_every,",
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
        "no-compile-note",
        "train.py prints no note when numba compiled kernels",
        (("rlsnac/cli/train.py", 'if summary.get("kernels_compiled"):', "if False:"),),
        ("tests/test_fused.py::test_warm_up_from_a_cold_cache",),
    ),
    Mutant(
        "fixed-camera-is-tracking",
        "--camera fixed films with the tracking camera",
        (("rlsnac/sims/mujoco_camera.py", 'cam = physics.model.name2id(camera, "camera")',
          'cam = physics.model.name2id("tracking", "camera")'),),
        ("tests/test_render.py::test_fixed_camera_is_not_the_tracking_camera",),
    ),
    # --- the architecture pass: registry, layers, GL failure ---------------------------------
    Mutant(
        "learner-flags-ignored",
        "a learner flag built from the config dataclass is parsed but never applied",
        (("rlsnac/cli/train.py", "        overrides[flag] = value\n", "        pass\n"),),
        ("tests/test_registry.py::test_toy_learner_gets_cli_flags_from_its_config",),
    ),
    Mutant(
        "compiled-loop-ignores-learner-config",
        "the compiled kinematic loop hands the learner's kernel zeros for its constants",
        (("rlsnac/training/kinematic_loop.py", "        learner.cfg, float(limit),",
          "        learner.cfg * 0.0, float(limit),"),),
        ("tests/test_registry.py::test_toy_learner_runs_compiled_and_step_by_step_alike",),
    ),
    Mutant(
        "library-imports-cli",
        "a library module reaches up into the CLI with a function-level import",
        (("rlsnac/experiments/sweep.py", "    config, names = args\n",
          "    from rlsnac.cli import _args  # noqa: F401\n    config, names = args\n"),),
        ("tests/test_layers.py::test_every_module_has_a_layer_and_imports_only_downwards",
         "tests/test_layers.py::test_the_library_never_imports_the_cli"),
    ),
    Mutant(
        "gl-finalizer-traceback",
        "a failed GL context's finalizer prints its traceback after the one-line error",
        (("rlsnac/sims/mujoco_camera.py", "        _collect_failed_context(err)\n", ""),),
        ("tests/test_render.py::test_no_gl_backend_is_a_clear_one_line_error",),
    ),
    Mutant(
        "demo-preset-paper-lambda",
        "--preset demo trains with the paper's lambda = 0.5 (the arm freezes)",
        (("rlsnac/cli/train.py", '"lam": 0.9, "trials": 2', '"lam": 0.5, "trials": 2'),),
        ("tests/test_train.py::test_demo_preset_resolves_to_a_learning_config",),
    ),
    # --- the recipes: a learner or a simulator is one module plus one registry entry -----------
    Mutant(
        "recipe-sim-not-offered",
        "scripts/train.py offers only the simulators it was written with: --sim of a newly "
        "registered one is refused",
        (("rlsnac/cli/train.py", 'p.add_argument("--sim", choices=list(SIMULATORS),',
          'p.add_argument("--sim", choices=list(SIMULATORS)[:2],'),),
        ("tests/test_recipes.py::test_nac_on_recipe_simulator_one_and_two_workers_and_sigkill_resume",),
    ),
    Mutant(
        "recipe-learner-flags-missing",
        "the learner flags are built for the learners known so far: a new learner's own "
        "--alpha is refused for it",
        (("rlsnac/cli/_fields.py",
          "    flags: dict[str, list[str]] = {}\n    for algo, entry in LEARNERS.items():",
          "    flags: dict[str, list[str]] = {}\n    for algo, entry in list(LEARNERS.items())[:-1]:"),),
        ("tests/test_recipes.py::test_recipe_learner_trains_with_two_workers[kinematic]",),
    ),
    # --- the tests' script server: it must not hide what a script process did ---------------
    Mutant(
        "forked-script-exit-status-lost",
        "the script server reports every forked script as exiting 0",
        (("tests/_script_server.py",
          'conn.sendall(f"{os.waitstatus_to_exitcode(status)}\\n".encode())',
          'conn.sendall(b"0\\n")'),),
        ("tests/test_faults.py::test_exhausted_restarts_is_one_line_and_the_run_resumes",),
    ),
    Mutant(
        "forked-script-not-main",
        "the script server runs a script as a module, not as __main__: it does nothing",
        (("tests/_script_server.py", 'runpy.run_path(script, run_name="__main__")',
          'runpy.run_path(script, run_name="__script__")'),),
        ("tests/test_compare.py::test_bad_learner_name_is_one_line",),
    ),
    # --- the robust RLS-NAC ---------------------------------------------------------------
    Mutant(
        "robust-ridge-forgotten",
        "nac-robust forgets its regulariser like the paper (reg ignored): wind-up is back",
        (("rlsnac/learners/nac_robust.py", "ridge = (1.0 - beta) * reg * delta",
          "ridge = 0.0 * reg * delta"),),
        ("tests/test_nac_robust.py::test_critic_equals_direct_solve_of_its_normal_equations",
         "tests/test_nac_robust.py::test_no_wind_up_over_a_long_deterministic_stretch"),
    ),
    Mutant(
        "robust-paper-bound",
        "nac-robust's default bound on theta is back to the paper's M = 100 (it binds)",
        (("rlsnac/learners/nac_robust.py", "    bound: float = 1000.0", "    bound: float = 100.0"),),
        ("tests/test_nac_robust.py::test_default_bound_does_not_bind_where_the_papers_would",),
    ),
    Mutant(
        "robust-paper-beta",
        "nac-robust's default forgetting is back to the paper's beta = 0.99 (the docs' numbers)",
        (("rlsnac/learners/nac_robust.py", "    beta: float = 0.995", "    beta: float = 0.99"),),
        ("tests/test_nac_robust.py::test_readme_and_docs_headline_numbers",),
    ),
    Mutant(
        "robust-rbf-grid-transposed",
        "the RBF centres' second coordinate uses the first index (a diagonal, not a grid)",
        (("rlsnac/learners/nac_robust.py", "d2 = s[1] - (-1.0 + h * j)", "d2 = s[1] - (-1.0 + h * i)"),),
        ("tests/test_nac_robust.py::test_value_features_are_the_formula",),
    ),
    Mutant(
        "robust-next-state-width",
        "the next state's value features use width 1 whatever rbf_width says",
        (("rlsnac/learners/nac_robust.py", "value_features_row(s_tp1, n_rbf, width, phi1)",
          "value_features_row(s_tp1, n_rbf, 1.0, phi1)"),),
        ("tests/test_nac_robust.py::test_critic_equals_direct_solve_of_its_normal_equations",),
    ),
    Mutant(
        "robust-step-cap-length",
        "the capped step divides by |w|^2 instead of |w| (wrong length, right direction)",
        (("rlsnac/learners/nac_robust.py", "scale = max_step / np.sqrt(norm)", "scale = max_step / norm"),),
        ("tests/test_nac_robust.py::test_actor_step_length_is_capped",),
    ),
    Mutant(
        "robust-never-unhealthy",
        "nac-robust's health check always says yes: an overflowing critic runs on",
        (("rlsnac/learners/nac_robust.py", "return row_within(state[th : th + k * k + 2 * k], limit)",
          "return True"),),
        ("tests/test_fused.py::test_compiled_loop_equals_step_by_step[nac-robust-windup]",),
    ),
    Mutant(
        "robust-policy-grad-sign",
        "the RBF policy's compatible features have the wrong sign (p_i - (a_i + 1) / 2)",
        (("rlsnac/learners/nac_robust.py", "        logistic_policy.grad_row(psi, a, p, g)\n",
          "        logistic_policy.grad_row(psi, a, p, g)\n        g *= -1.0\n"),),
        ("tests/test_nac_robust.py::test_policy_compatible_features_are_finite_differences_of_log_pi"
         "[3-0.7]",),
    ),
    Mutant(
        "robust-policy-width-ignored",
        "the RBF policy acts with width 1 whatever policy_rbf_width says",
        (("rlsnac/learners/nac_robust.py", "value_features_row(s_t, n, cfg[POLICY_WIDTH], psi)",
          "value_features_row(s_t, n, 1.0, psi)"),),
        ("tests/test_nac_robust.py::test_policy_compatible_features_are_finite_differences_of_log_pi"
         "[3-0.7]",),
    ),
    # --- checkpoints, faults, concurrent runs, sweep resume, Ray ------------------------
    Mutant(
        "resume-falls-back-to-nothing",
        "a corrupt newest checkpoint generation makes the unit start again from step 0",
        (("rlsnac/training/run_dir.py", "            bad.append((gen, err))\n            continue\n",
          "            return None\n"),),
        ("tests/test_soak.py::test_thirty_kills_with_the_pool[kinematic]",
         "tests/test_checkpoints.py::test_corrupt_newest_generation_falls_back_bit_identical"
         "[truncate-kinematic]",),
    ),
    Mutant(
        "checkpoint-arrays-unpickled",
        "reading a checkpoint's arrays allows pickles (a crafted file runs code)",
        (("rlsnac/core/state_files.py",
          "a = np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)",
          "a = np.lib.format.read_array(io.BytesIO(data), allow_pickle=True)"),),
        ("tests/test_checkpoints.py::test_crafted_checkpoint_never_runs_code[object-array]",),
    ),
    Mutant(
        "checkpoint-rewrites-all-rewards",
        "every checkpoint writes all rewards so far again (O(t) per checkpoint)",
        # (a unit holds only the steps since its last checkpoint, so "all so far" is what
        # its buffer holds up to t, written into every generation)
        (("rlsnac/training/trainer.py", '            "t": t,\n',
          '            "t": t,\n            "rewards_so_far": self.rewards[:, :t].copy(),\n'),),
        ("tests/test_checkpoints.py::test_checkpoint_writes_only_the_new_steps",),
    ),
    Mutant(
        "reward-buffer-never-flushed",
        "with a run directory a unit still holds all steps' rewards (the buffer is never "
        "flushed: memory grows with the run; the rewards are unchanged)",
        (("rlsnac/training/trainer.py", "            width = min(width, int(job.chunk))\n",
          "            pass\n"),),
        ("tests/test_checkpoints.py::test_a_full_buffer_forces_a_checkpoint_and_rewards_stay_bit_identical[compiled]",),
    ),
    Mutant(
        "rewards-npy-wrong-order",
        "rewards.npy is assembled from the chunks in the wrong order (newest first)",
        (("rlsnac/training/run_dir.py", "            for part in parts:\n",
          "            for part in parts[::-1]:\n"),),
        ("tests/test_checkpoints.py::test_a_full_buffer_forces_a_checkpoint_and_rewards_stay_bit_identical[compiled]",
         "tests/test_checkpoints.py::test_resume_streams_the_chunks_and_is_bit_identical"),
    ),
    Mutant(
        "dead-worker-not-restarted",
        "a SIGKILLed pool worker ends the run instead of restarting its unit",
        (("rlsnac/training/backends.py",
          "_restart_or_fail(dead, unfinished, jobs, None if stop.is_set() else retry,",
          "_restart_or_fail(dead, unfinished, jobs, None,"),),
        ("tests/test_faults.py::test_killed_worker_restarts_from_its_checkpoint_bit_identical",),
    ),
    Mutant(
        "default-run-dirs-shared",
        "runs started at the same second without --out share one directory",
        (("rlsnac/training/run_dir.py", "            path.mkdir()\n",
          "            path.mkdir(exist_ok=True)\n"),),
        ("tests/test_faults.py::test_concurrent_runs_never_share_a_directory",),
    ),
    Mutant(
        "sweep-recomputes-finished-cells",
        "a rerun sweep ignores the cells a killed run finished",
        (("rlsnac/experiments/sweep.py", "            rows[i] = _saved_cell(path, config, names)",
          "            rows[i] = None"),),
        ("tests/test_sweep_resume.py::test_killed_sweep_recomputes_only_unfinished_cells",),
    ),
    Mutant(
        "sweep-fresh-reuses-cells",
        "--fresh keeps the cells an earlier sweep finished",
        (("rlsnac/cli/sweep.py", "resume=not args.fresh", "resume=True"),),
        ("tests/test_sweep_resume.py::test_fresh_recomputes_every_cell",),
    ),
    Mutant(
        "ray-backend-ignores-the-seed",
        "--backend ray trains every unit with seed 0",
        (("rlsnac/training/backends.py",
          "    refs = {task.remote(run_unit, job, i): i for i, job in enumerate(jobs)}",
          "    refs = {task.remote(run_unit, __import__('dataclasses').replace(job, config="
          "__import__('dataclasses').replace(job.config, seed=0)), i): i "
          "for i, job in enumerate(jobs)}"),),
        ("tests/test_ray.py::test_ray_backend_is_bit_identical_to_local[kinematic]",),
    ),
    Mutant(
        "ray-worker-death-fatal",
        "a SIGKILLed Ray worker ends the run instead of restarting its unit",
        (("rlsnac/training/backends.py",
          "_restart_or_fail(dead, [i], jobs, None if stop.is_set() else retry,",
          "_restart_or_fail(dead, [i], jobs, None,"),),
        ("tests/test_ray.py::test_sigkilled_ray_worker_restarts_from_its_checkpoint",),
    ),
    Mutant(
        "ray-node-death-fatal",
        "a Ray node that dies (NodeDiedError) ends the run instead of restarting its unit",
        (("rlsnac/training/backends.py", '"WorkerCrashedError", "NodeDiedError", ',
          '"WorkerCrashedError", '),),
        ("tests/test_ray.py::test_lost_ray_node_heals_bit_identical_with_one_line",),
    ),
    Mutant(
        "ray-resume-from-zero",
        "--resume --backend ray ignores the checkpoints and retrains from step 0",
        (("rlsnac/training/trainer.py", "select_checkpoint(folder, _warn) if resume else None",
          'select_checkpoint(folder, _warn) if resume and backend == "local" else None'),),
        ("tests/test_ray.py::test_exhausted_restarts_on_ray_then_resume_on_ray",),
    ),
    Mutant(
        "ray-ctrl-c-kills-units",
        "Ctrl-C on --backend ray kills the units instead of letting them checkpoint",
        (("rlsnac/training/backends.py", "ray.cancel(ref, force=False)\n",
          "ray.cancel(ref, force=True)\n"),),
        ("tests/test_ray.py::test_ctrl_c_on_ray_checkpoints_every_unit_and_leaves_no_ray_process",),
    ),
    Mutant(
        "ray-limit-jobs-out-of-order",
        "the MuJoCo limit search on Ray gets its episodes' results in the wrong order",
        (("rlsnac/training/backends.py", "        for ref in refs:\n            yield from ray.get(ref)",
          "        for ref in refs[::-1]:\n            yield from ray.get(ref)"),),
        ("tests/test_ray.py::test_mujoco_limit_search_on_ray_equals_local",),
    ),
    # --- the spec, the Gymnasium env, the new learners -----------------------------------
    Mutant(
        "spec-bounds-wider-than-step-accepts",
        "the action spec says [-2, 2] while step accepts only [-1, 1]",
        (("rlsnac/core/robot.py", "(NUM_JOINTS,), np.float64, ACTION_MIN, ACTION_MAX, name=ACTION_NAME",
          "(NUM_JOINTS,), np.float64, 2 * ACTION_MIN, 2 * ACTION_MAX, name=ACTION_NAME"),),
        ("tests/test_env_contract.py::test_spec_only_random_agent_never_errs[kinematic]",),
    ),
    Mutant(
        "gym-env-ignores-reset-seed",
        "the Gymnasium env's reset(seed=...) does not re-seed the motor noise",
        (("rlsnac/sims/gym_env.py", "ts = self._env.reset(seed=seed)", "ts = self._env.reset()"),),
        ("tests/test_gym_env.py::test_reset_seed_reproducible_and_matches_make_env[kinematic]",),
    ),
    Mutant(
        "qlearn-ignores-learning-rate",
        "Q-learning always uses the learning rate 0.5, whatever --alpha says",
        (("rlsnac/learners/qlearn.py", "self.q[rows, c, k] += cfg.alpha * (",
          "self.q[rows, c, k] += 0.5 * ("),),
        ("tests/test_baselines.py::test_qlearn_update_is_the_textbook_rule",
         "tests/test_baselines.py::test_qlearn_learns_and_its_parameters_matter"),
    ),
    Mutant(
        "whole-trial-learners-share-one-seed",
        "every SB3 trial gets trial 0's seeds",
        (("rlsnac/training/whole_trials.py", "trial_seeds(job.config.seed, job.config.trials)[k]",
          "trial_seeds(job.config.seed, job.config.trials)[0]"),),
        ("tests/test_baselines.py::test_every_new_algo_runs_on_both_sims[ppo-kinematic]",),
    ),
    Mutant(
        "render-ignores-registry-policy",
        "scripts/render.py --policy loads every run as a logistic theta",
        (("rlsnac/experiments/videos.py", "if entry is not None and entry.policy_actions is not None:",
          "if False:"),),
        ("tests/test_baselines.py::test_render_films_the_new_learners[qlearn]",),
    ),
    Mutant(
        "compare-reach-before-full-window",
        "the comparison's steps-to-90 % counts from the first step, before a full window",
        (("rlsnac/experiments/comparison.py", "        hit[:, : WINDOW - 1] = 0\n", ""),),
        ("tests/test_compare.py::test_row_stats_steps_to_target",),
    ),
    Mutant(
        "compare-retrains-finished-learner",
        "a comparison ignores a finished learner's run directory and trains it again",
        (("rlsnac/experiments/comparison.py", '    if same and (run / "summary.json").is_file():\n',
          "    if False:\n"),),
        ("tests/test_compare.py::test_learner_runs_are_run_dirs_reused_when_finished",),
    ),
    Mutant(
        "replay-lowers-the-limit",
        "limit.py --replay stores its best as the limit even when the limit on file is faster",
        (("rlsnac/experiments/limit/replay.py", '    if best["mean"] > entry["limit"]:', "    if True:"),),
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
        "doc-tables-name-the-simulators",
        "the cost table lists the two simulators by name, not the registry's with data",
        (("rlsnac/experiments/doc_blocks.py", '    sims = _sims(d, "compare")\n    keys = list(',
          '    sims = ["kinematic", "mujoco"]\n    keys = list('),),
        ("tests/test_docs.py::test_the_tables_columns_are_the_registrys_simulators_with_data",),
    ),
    Mutant(
        "limits-record-lowered",
        "limit.py --replay --update-limits overwrites a replay's record with a lower value",
        (("rlsnac/experiments/limit/replay.py",
          '        refuse_if_lower(f"the replay {key}", best["mean"], old["noisy"], path, holds)\n',
          ""),),
        ("tests/test_limit_replay.py::test_a_lower_replay_is_refused_and_says_what_the_file_holds",),
    ),
    Mutant(
        "limits-search-lowered",
        "limit.py --update-limits stores a search result below the limit on file",
        (("rlsnac/core/limits_file.py",
          '    refuse_if_lower(f"the {result[\'sim\']} limit", entry["limit"], old.get("limit"), path, src)\n',
          ""),),
        ("tests/test_limit_replay.py::test_a_lower_search_result_is_refused",),
    ),
    Mutant(
        "results-keep-wall-times",
        "a result file keeps its wall times (regenerating identical results dirties git)",
        (("rlsnac/core/result_files.py", '"wall_time_s", "wall_s", ', ""),),
        ("tests/test_experiments.py::test_identical_results_rewrite_identical_bytes",),
    ),
    Mutant(
        "replay-plays-trial-zero",
        "limit.py --replay plays trial 0's policy for every trial",
        (("rlsnac/experiments/limit/replay.py", "run_policy_actions(Path(run_dir), trial,",
          "run_policy_actions(Path(run_dir), 0,"),),
        ("tests/test_limit_replay.py::test_replay_measures_each_policy_and_re_measures_the_best",),
    ),
    Mutant(
        "greedy-replay-samples",
        "limit.py --replay --greedy still samples the logistic policies",
        (("rlsnac/learners/logistic_policy.py", "    if greedy:\n        return lambda: np.full",
          "    if False:\n        return lambda: np.full"),),
        ("tests/test_limit_replay.py::test_greedy_replay_plays_the_likelier_action",),
    ),
    # --- issue "The crawler where RL users already work" -----------------------------------
    Mutant(
        "task-random-keeps-old-block",
        "replacing the MuJoCo task's random (as converters do) keeps the old stream's queued "
        "turns (the block behaviour before the fix: only reseed() flushed)",
        (("rlsnac/sims/task_random.py", "        self._rng = random\n        self._flush_turns()\n",
          "        self._rng = random\n"),
         ("rlsnac/sims/mujoco_crawler.py",
          "        self._random = np.random.RandomState(np.random.MT19937(robot.as_seed_sequence(seed)))\n",
          "        self._random = np.random.RandomState(np.random.MT19937(robot.as_seed_sequence(seed)))\n"
          "        self._flush_turns()\n"),
         ("rlsnac/sims/mujoco_crawler.py", "        self.flush_if_reseeded()", "        pass")),
        ("tests/test_mujoco_model.py::test_replacing_the_task_random_like_converters_is_deterministic"
         "[assign-private]",),
    ),
    Mutant(
        "task-random-seeded-in-place-keeps-old-block",
        "an in-place task.random.seed(s) before reset keeps the old stream's queued turns",
        (("rlsnac/sims/mujoco_crawler.py", "        self.flush_if_reseeded()", "        pass"),),
        ("tests/test_mujoco_model.py::test_replacing_the_task_random_like_converters_is_deterministic"
         "[seed-in-place]",),
    ),
    Mutant(
        "entry-point-ignores-kernel",
        "the cached entry points are keyed without the kernel: one learner runs another's",
        (("rlsnac/learners/base.py", "    key = (dispatcher, *map(_arg_kind, args))",
          "    key = (dispatcher, *map(_arg_kind, args[1:]))"),),
        ("tests/test_learners.py::test_cached_entry_points_equal_the_dispatcher_bit_for_bit",),
    ),
    # --- the machine's limits ----------------------------------------------------------
    Mutant(
        "memory-need-unchecked",
        "a run too big for the memory is started (and fails later in the allocator)",
        (("rlsnac/training/resources.py", "    if mem is not None and need.memory > mem:",
          "    if False:"),),
        ("tests/test_resources.py::test_too_much_memory_is_refused",
         "tests/test_resources.py::test_a_resumed_config_too_big_is_refused"),
    ),
    Mutant(
        "disk-need-unchecked",
        "a run too big for the disk is started (and ends in ENOSPC)",
        (("rlsnac/training/resources.py", "    if free is not None and disk > free:",
          "    if False:"),),
        ("tests/test_resources.py::test_a_full_disk_is_refused_and_no_run_directory_is_made",),
    ),
    Mutant(
        "full-disk-error-unnamed",
        "a failed write is reported without the file it was writing",
        (("rlsnac/core/atomic_files.py",
          "    if err.filename is not None and str(err.filename) == str(path):\n        return err\n",
          "    return err\n"),),
        ("tests/test_full_disk.py::test_a_full_disk_stops_the_run_in_one_line_and_resume_is_bit_identical[kinematic]",),
    ),
    Mutant(
        "ray-node-loss-silent",
        "a unit restarted after a lost Ray node is not reported",
        (("rlsnac/training/trainer.py",
          '        _warn(f"restart: {dead}; unit {i} continues from step {_start_step(job):,}")\n',
          ""),),
        ("tests/test_ray.py::test_lost_ray_node_heals_bit_identical_with_one_line",),
    ),
    Mutant(
        "ray-logs-unfiltered",
        "Ray's raylet log lines reach the user's terminal",
        (("rlsnac/training/backends.py", '        if data.get("pid") == "raylet":\n            return\n',
          ""),),
        ("tests/test_ray.py::test_lost_ray_node_heals_bit_identical_with_one_line",
         "tests/test_ray.py::test_a_raylets_last_log_lines_stay_off_the_terminal"),
    ),
    Mutant(
        "ray-logs-at-shutdown",
        "Ray's messages printed while it shuts down reach the terminal",
        (("rlsnac/training/backends.py",
          "    with quiet:  # around the shutdown too: Ray's error listener prints until it is joined\n"
          "        try:\n            yield\n        finally:\n            ray.shutdown()\n",
          "    try:\n        with quiet:\n            yield\n    finally:\n        ray.shutdown()\n"),),
        ("tests/test_ray.py::test_a_raylet_line_printed_while_ray_shuts_down_stays_off_the_terminal",),
    ),
    Mutant(
        "rename-before-write",
        "the atomic writer renames its temp file into place before the data is in it",
        (("rlsnac/core/atomic_files.py", "        with os.fdopen(fd, \"wb\") as f:\n",
          "        os.replace(tmp, path)\n        tmp = str(path)\n        with os.fdopen(fd, \"wb\") as f:\n"),),
        ("tests/test_full_disk.py::test_a_failed_write_leaves_the_old_file_whole",),
    ),
    # --- the model-based learner (rlsnac/learners/mbie.py) -------------------------------
    Mutant(
        "mbie-stale-model",
        "mbie plans once, at its first planning step, and then acts on that stale model",
        (("rlsnac/learners/mbie.py", "    if (t + 1) % int(cfg[PLAN_EVERY]) == 0:\n",
          "    if t + 1 == int(cfg[PLAN_EVERY]):\n"),),
        ("tests/test_mbie.py::test_planned_q_is_the_fixed_point_of_the_current_model",
         "tests/test_mbie.py::test_factored_plan_is_the_fixed_point_of_the_factored_model",
         "tests/test_mbie.py::test_learns_quickly_on_the_kinematic_crawler"),
    ),
    Mutant(
        "mbie-no-exploration",
        "mbie's exploration switched off: no bonus, and an untried pair is worth 0, not V_max",
        (("rlsnac/learners/mbie.py", "        return (c.gamma, c.beta, c.v_max,",
          "        return (c.gamma, 0.0, 0.0,"),),
        ("tests/test_mbie.py::test_optimism_prefers_untried_actions",
         "tests/test_mbie.py::test_learns_quickly_on_the_kinematic_crawler"),
    ),
    Mutant(
        "zoo-yaml-stale-default",
        "PPO's batch_size default changes but the shipped RL Zoo file keeps the old value",
        (("rlsnac/learners/sb3.py", "    batch_size: int = 256\n", "    batch_size: int = 128\n"),),
        ("tests/test_zoo.py::test_zoo_files_equal_the_cli_defaults[ppo-kinematic]",),
    ),
    Mutant(
        "zoo-translation-drops-gamma",
        "the Zoo translation writes SB3's default gamma instead of ours (file regenerated)",
        (("rlsnac/learners/sb3.py", '        **kw,\n    }\n', '        **kw,\n        "gamma": 0.9,\n    }\n'),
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
        (("rlsnac/experiments/limit/replay.py", 'steps, warmup, record["greedy"]))',
          "steps, warmup, False))"),),
        ("tests/test_limit.py::test_the_policy_that_sets_the_limit_is_committed_and_replays_to_it",),
    ),
    Mutant(
        "export-keeps-trial-0",
        "export_trial keeps trial 0's policy, whichever trial was asked for",
        (("rlsnac/training/trial_export.py", "arrays[key] = f[key][trial : trial + 1]",
          "arrays[key] = f[key][0:1]"),),
        ("tests/test_limit_replay.py::test_stored_replay_keeps_the_best_trials_policy_and_replays_exactly",),
    ),
    Mutant(
        "tensorboard-velocity-window",
        "the logged velocity averages the last 100 steps instead of the run's window",
        (("rlsnac/training/tensorboard_logs.py", "w = min(window, t)", "w = min(every, t)"),),
        ("tests/test_tensorboard.py::test_every_trial_logs_its_velocity_and_reward_and_results_do_not_change",),
    ),
    Mutant(
        "compare-restarts-sb3",
        "the comparison starts an unfinished SB3 run again instead of resuming it",
        (("rlsnac/experiments/comparison.py", 'resume = same and (run / "checkpoints").is_dir()',
          "resume = False"),),
        ("tests/test_compare.py::test_ctrl_c_is_one_line_and_the_same_command_resumes_sb3_bit_for_bit",),
    ),
    Mutant(
        "compare-ctrl-c-traceback",
        "Ctrl-C on compare.py ends in a traceback",
        (("rlsnac/cli/compare.py", "    except Interrupted as stop:\n", "    except KeyError as stop:\n"),),
        ("tests/test_compare.py::test_ctrl_c_is_one_line_and_the_same_command_resumes_sb3_bit_for_bit",),
    ),
    Mutant(
        "benchmark-sb3-ratio-inverted",
        "the PPO timing pair's ratio is one env over the defaults",
        (("rlsnac/experiments/benchmark_sb3.py",
          'ratio, target = seconds["defaults"] / seconds["one env"], PPO_BATCH_TARGET[sim]',
          'ratio, target = seconds["one env"] / seconds["defaults"], PPO_BATCH_TARGET[sim]'),),
        ("tests/test_benchmark.py::test_benchmark_quick_prints_table_and_json",),
    ),
    Mutant(
        "vector-threads-skip-an-env",
        "each thread's share of the MuJoCo vector env leaves out its last env",
        (("rlsnac/sims/gym_vector_env.py",
          "chunks = [range(k * n // threads, (k + 1) * n // threads) for k in range(threads)]",
          "chunks = [range(k * n // threads, (k + 1) * n // threads - 1) for k in range(threads)]"),),
        ("tests/test_gym_vector_env.py::test_mujoco_threads_give_the_one_thread_results_bit_for_bit",),
    ),
    Mutant(
        "sb3-tensorboard-ignored",
        "--tensorboard does not reach SB3's logger",
        (("rlsnac/learners/sb3.py", 'configure(tensorboard, ["tensorboard"]) if tensorboard',
          "configure(tensorboard, []) if tensorboard"),),
        ("tests/test_tensorboard.py::test_sb3_trials_log_sb3s_scalars_too_and_keep_their_rewards",),
    ),
    Mutant(
        "readme-timing-hides-failures",
        "the README's test command is timed as good when some of its tests failed",
        (("rlsnac/cli/time_readme.py",
          'return count.get("passed", 0), count.get("failed", 0) + count.get("error", 0)',
          'return count.get("passed", 0), count.get("error", 0)'),),
        ("tests/test_readme_claims.py::test_ci_runs_the_readmes_test_command_and_its_timing_is_of_it",),
    ),
    Mutant(
        "readme-timing-machine-speed-one-probe",
        "the machine's speed beside the README's times is one probe's, not the runs' median",
        (("rlsnac/cli/time_readme.py", "return statistics.median(rates) if rates else None",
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
        (("rlsnac/experiments/fig1.py", "        **engine_field(sim),\n", ""),),
        ("tests/test_experiments.py::test_a_mujoco_fig1_names_the_engine_it_ran_on",),
    ),
    Mutant(
        "compare-merge-mixes-engines",
        "compare --merge adds learners to a table made under another MuJoCo release",
        (("rlsnac/experiments/comparison.py",
          'if old.get("engine_versions") != meta.get("engine_versions"):', "if False:"),),
        ("tests/test_compare.py::test_a_mujoco_comparison_names_its_engine_and_merges_only_with_the_same",),
    ),
    Mutant(
        "remeasure-trusts-a-stale-record",
        "limit.py --remeasure rewrites a record of the same MuJoCo that no longer replays",
        (("rlsnac/experiments/limit/replay.py",
          'if was == versions and per_seed != rec["per_seed"]:', "if False:"),),
        ("tests/test_limit_replay.py::test_remeasure_refuses_a_record_of_this_engine_that_no_longer_replays",),
    ),
    Mutant(
        "remeasure-keeps-unmade-records",
        "limit.py --remeasure keeps a record of another MuJoCo that it could not make again",
        (("rlsnac/experiments/limit/replay.py", 'del entry["replays"][key]', "pass"),),
        ("tests/test_limit_replay.py::test_remeasure_after_an_engine_upgrade_takes_the_new_values_even_if_lower",),
    ),
    Mutant(
        "replay-lowers-within-an-engine",
        "store_replay lets a lower value replace a record made under the same MuJoCo",
        (("rlsnac/experiments/limit/replay.py", '.get("engine_versions", {}) == versions', '.get("engine_versions", {}) == "never"'),),
        ("tests/test_limit_replay.py::test_a_replay_replaces_a_record_of_another_engine_even_if_lower",),
    ),
    Mutant(
        "from-data-ignores-out",
        "compare.py --from-data redraws beside the data, whatever --out says (renders/ rewritten)",
        (("rlsnac/cli/compare.py", "draw(args.from_data, args.out)", "draw(args.from_data)"),),
        ("tests/test_compare.py::test_compare_writes_and_redraws",),
    ),
    # --- the registered ids and their clients ------------------------------------------------
    Mutant(
        "sim-ids-without-time-limit",
        "the per-simulator ids are registered without their 1,000-step time limit",
        (("rlsnac/sims/gym_env.py", '({"id_sim": sim}, MAX_EPISODE_STEPS)', '({"id_sim": sim}, None)'),),
        ("tests/test_gym_ids.py::test_an_id_per_simulator_with_a_time_limit[kinematic]",),
    ),
    Mutant(
        "sim-ids-one-simulator",
        "both per-simulator ids build the kinematic crawler",
        (("rlsnac/sims/gym_env.py", '({"id_sim": sim}, MAX_EPISODE_STEPS)',
          '({"id_sim": "kinematic"}, MAX_EPISODE_STEPS)'),),
        ("tests/test_gym_ids.py::test_an_id_per_simulator_with_a_time_limit[mujoco]",),
    ),
    Mutant(
        "sim-id-overridden-by-sim",
        "gymnasium.make('rlsnac/CrawlerMujoco-v0', sim='kinematic') builds the kinematic crawler",
        (("rlsnac/sims/gym_env.py", "        if sim != id_sim:\n", "        if False:\n"),),
        ("tests/test_gym_ids.py::test_a_per_simulator_id_refuses_another_sim",),
    ),
    Mutant(
        "noise-string-read-as-true",
        'noise="false" is accepted (and, being a non-empty string, turns the noise on)',
        (("rlsnac/sims/gym_env.py", "if not isinstance(value, (bool, np.bool_)):", "if False:"),),
        ("tests/test_gym_ids.py::test_bad_options_are_refused_in_one_line[noise-str]",),
    ),
    Mutant(
        "frame-size-zero-accepted",
        "width=0 is accepted (a frame with no columns)",
        (("rlsnac/sims/gym_env.py", "or not isinstance(value, (int, np.integer)) or value < 1:",
          "or not isinstance(value, (int, np.integer)) or value < 0:"),),
        ("tests/test_gym_ids.py::test_bad_options_are_refused_in_one_line[width-0]",),
    ),
    Mutant(
        "human-render-through-pygame",
        "the ids' entry point is the class again: render_mode='human' gets Gymnasium's pygame wrapper",
        (("rlsnac/sims/gym_env.py", 'entry_point="rlsnac.sims.gym_env:make_crawler"',
          'entry_point="rlsnac.sims.gym_env:CrawlerGymEnv"'),),
        ("tests/test_gym_ids.py::test_bad_options_are_refused_in_one_line[human]",),
    ),
    Mutant(
        "unknown-option-not-a-typeerror",
        "an unknown keyword raises ValueError, so TorchRL's GymEnv cannot drop its frameskip probe",
        (("rlsnac/sims/gym_env.py", 'raise TypeError(f"{head}; allowed:', 'raise ValueError(f"{head}; allowed:'),),
        ("tests/test_clients.py::test_torchrl_gym_env_on_each_id[kinematic]",),
    ),
    Mutant(
        "xml-error-first-line-only",
        "a model file that does not parse reports only MuJoCo's first line (no reason, no line number)",
        (("rlsnac/sims/mujoco_crawler.py", 'reason = " ".join(lines) if lines else type(err).__name__',
          "reason = lines[0] if lines else type(err).__name__"),),
        ("tests/test_gym_ids.py::test_an_xml_error_keeps_mujocos_reason_and_line",),
    ),
    Mutant(
        "mujoco-pickle-drops-state",
        "an unpickled MuJoCo env starts from a fresh reset instead of where the original was",
        (("rlsnac/sims/gym_env.py", "            self._env.set_state(dm_state)\n", "            pass\n"),),
        ("tests/test_gym_ids.py::test_envs_pickle_and_continue_bit_for_bit[mujoco]",),
    ),
    Mutant(
        "kinematic-entry-lambda",
        "the kinematic simulator's entry holds a lambda again, so its env cannot be pickled",
        (("rlsnac/sims/registry.py", "KinematicEnv, _kinematic_env_options, KinematicBatch,",
          "KinematicEnv, lambda: _keyword_only(KinematicEnv), KinematicBatch,"),),
        ("tests/test_gym_ids.py::test_the_simulator_entries_and_the_kinematic_vector_env_pickle[kinematic]",),
    ),
    Mutant(
        "vector-reset-mask-ignored",
        "reset(options={'reset_mask': ...}) resets every env, not only the masked ones",
        (("rlsnac/sims/gym_vector_env.py", "            if not mask.all():\n", "            if False:\n"),),
        ("tests/test_gym_ids.py::test_autoreset_disabled_resets_only_the_masked_envs[kinematic]",),
    ),
    Mutant(
        "sb3-vec-truncation-as-terminal",
        "the SB3 VecEnv reports a time-limit truncation as a terminal state (no bootstrap)",
        (("rlsnac/learners/sb3_vec.py", 'infos[k]["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])',
          'infos[k]["TimeLimit.truncated"] = False'),),
        ("tests/test_clients.py::test_sb3_bootstraps_at_the_time_limit_on_the_batched_vec_env",),
    ),
    Mutant(
        "trainer-sb3-episodes-end",
        "the trainer's SB3 trials end episodes (a time limit of 200 steps per crawler: 3,200 of 16)",
        (("rlsnac/learners/sb3.py",
          "n_envs, train_config.sim, noise=train_config.noise, num_threads=1, dm_seed=env_seed",
          "n_envs, train_config.sim, noise=train_config.noise, num_threads=1, dm_seed=env_seed, "
          "max_episode_steps=200, autoreset_mode='Disabled'"),),
        ("tests/test_sb3_batch.py::test_the_committed_ppo_comparison_reruns_bit_for_bit",),
    ),
    Mutant(
        "ppo-minibatch-unclamped",
        "PPO's minibatch is passed larger than its rollout (SB3 warns on every trial)",
        (("rlsnac/learners/sb3.py", 'kw["batch_size"] = min(kw["batch_size"], kw["n_steps"] * n_envs)',
          'kw["batch_size"] = kw["batch_size"]'),),
        ("tests/test_sb3_batch.py::test_ppo_minibatch_larger_than_the_rollout_warns_not_and_changes_nothing",),
    ),
    Mutant(
        "help-first-line-only",
        "a learner flag's --help is its docstring's first line (cut mid-sentence)",
        (("rlsnac/cli/_fields.py", "docs[node.target.id] = first_paragraph(nxt.value.value)",
          "docs[node.target.id] = nxt.value.value.strip().splitlines()[0]"),),
        ("tests/test_help.py::test_no_help_text_is_cut_mid_sentence[train_main]",),
    ),
    Mutant(
        "watch-shows-another-trial",
        "the live view is fed the first trial of the watched trial's unit, not the watched one",
        (("rlsnac/training/watch.py", "return Feed(spec, trial_ids.index(spec.trial))",
          "return Feed(spec, 0)"),),
        ("tests/test_watch.py::test_the_view_follows_the_watched_trial[kinematic-400]",),
    ),
    Mutant(
        "watch-frozen",
        "the live view is fed once, then never again (a frozen picture)",
        (("rlsnac/training/watch.py", "self._next = now + self._period",
          'self._next = float("inf")'),),
        ("tests/test_watch.py::test_at_full_speed_the_view_is_throttled_but_moves",),
    ),
    Mutant(
        "watch-binds-every-interface",
        "the live view listens on every interface by default",
        (("rlsnac/sims/live_view.py", "private=host == LOOPBACK", "private=False"),),
        ("tests/test_watch.py::test_the_view_listens_on_loopback_only_by_default",),
    ),
    Mutant(
        "watch-delay-ignored",
        "--watch-delay is accepted but the watched trial is not slowed",
        (("rlsnac/training/watch.py", "self.delay = float(spec.delay)", "self.delay = 0.0"),),
        ("tests/test_watch.py::test_a_slowed_view_changes_no_reward",),
    ),
    Mutant(
        "sb3-rewards-counted-as-streamed",
        "the memory check counts an SB3 run's rewards as streamed: a run needing 3 x 32 GB starts",
        (("rlsnac/cli/train.py", "streamed=LEARNERS[config.algo].streams_rewards", "streamed=True"),),
        ("tests/test_resources.py::test_an_sb3_run_counts_its_rewards_in_memory",),
    ),
]  # fmt: skip


class AnchorError(RuntimeError):
    """A patch's old text is not in the file exactly once."""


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


def apply(mutant: Mutant, dest: Path) -> None:
    for rel, old, new in mutant.patches:
        path = dest / rel
        if not path.is_file():
            raise AnchorError(f"{mutant.name}: {rel} does not exist (was it moved?)")
        text = path.read_text()
        count = text.count(old)
        if count != 1:
            raise AnchorError(
                f"{mutant.name}: the anchor {old!r} occurs {count} times in {rel} (expected "
                "once); update the mutant to the refactored code"
            )
        path.write_text(text.replace(old, new))


def run_tests(dest: Path, nodes: tuple[str, ...], cache: Path, timeout: float) -> int:
    env = {**os.environ, "PYTHONPATH": str(dest), "NUMBA_CACHE_DIR": str(cache)}
    env.setdefault("MUJOCO_GL", "egl")
    # addopts overridden: the named tests run as they are, slow ones too, in one process
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
           "-o", "addopts=", *nodes]  # fmt: skip
    try:
        proc = subprocess.run(cmd, cwd=dest, env=env, capture_output=True, text=True,
                              timeout=timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        return -1
    run_tests.last_output = proc.stdout + proc.stderr
    return proc.returncode


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.mutants", description=__doc__.split("\n")[0])
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    p.add_argument("--list", action="store_true", help="list the mutants and exit")
    p.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    p.add_argument("--keep", action="store_true", help="keep the temporary folder")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per pytest run")
    p.add_argument("-v", "--verbose", action="store_true", help="print pytest's output")
    args = p.parse_args(argv)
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

    tmp = Path(tempfile.mkdtemp(prefix="rlsnac-mutants-"))
    dest, cache = tmp / "repo", tmp / "numba-cache"
    files = repository_files()
    rows, ok = [], True
    try:
        # Every anchor must be found before anything runs (a refactor is noticed at once).
        for m in mutants:
            copy_repository(dest, [rel for rel, _, _ in m.patches])
            apply(m, dest)
        if not args.no_baseline:
            nodes = tuple(dict.fromkeys(n for m in mutants for n in m.tests))
            copy_repository(dest, files)
            t0 = time.perf_counter()
            rc = run_tests(dest, nodes, cache, args.timeout)
            print(f"baseline (no mutant), {len(nodes)} tests: exit {rc} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
            if rc != 0:
                print(run_tests.last_output[-4000:])
                print("the named tests fail without a mutant: nothing can be concluded")
                return 1
        for m in mutants:
            copy_repository(dest, files)
            apply(m, dest)
            t0 = time.perf_counter()
            rc = run_tests(dest, m.tests, cache, args.timeout)
            verdict = {0: "NO (survived)", 1: "yes"}.get(rc, f"ERROR (pytest exit {rc})")
            ok &= rc == 1
            rows.append((m.name, m.tests, verdict))
            print(f"{m.name}: {verdict} ({time.perf_counter() - t0:.0f} s)", flush=True)
            if args.verbose or rc not in (0, 1):
                print(getattr(run_tests, "last_output", "(timed out)")[-3000:])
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
          + (f"; not caught: {', '.join(survived)}" if survived else ""))  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
