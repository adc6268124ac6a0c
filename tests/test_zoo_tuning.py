"""rl-zoo's -optimize for sb3_polco's algorithms (sb3_polco/zoo/tuning.py): samplers, the Δ_RC objective, and one
tiny study through the launcher."""

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import gym_patches_undone

from sb3_polco import PCPO
from sb3_polco.envs.vec_env import HazardWorldVecEnv
from sb3_polco.zoo.tuning import BATCH_STEPS, CostTrialEvalCallback, register_tuning, sample_params

optuna = pytest.importorskip("optuna")


@pytest.fixture(autouse=True)
def _undo_rl_zoo_gym_patches():
    """Importing rl_zoo3 patches gymnasium for the whole process: the other test files of this worker must not see it."""
    pytest.importorskip("rl_zoo3")
    with gym_patches_undone():
        yield


def test_the_sampler_keeps_to_its_ranges():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(20):
        params = sample_params(study.ask(), n_actions=4, n_envs=50, additional_args={})
        assert params["n_steps"] * 50 in BATCH_STEPS
        assert 0.005 <= params["target_kl"] <= 0.05 and params["gae_lambda"] in (0.9, 0.95, 0.98)
        assert 3 <= params["n_critic_updates"] <= 10 and 5 <= params["cg_max_steps"] <= 15
        assert "policy_kwargs" not in params  # the entry's policy and interpreter stay


def test_the_trial_objective_is_delta_rc_with_sampled_actions():
    study = optuna.create_study(direction="maximize")
    trial = study.ask()
    eval_env = HazardWorldVecEnv("budgetary", 1, seed=1, text_source="synthetic")
    callback = CostTrialEvalCallback(eval_env, trial, n_eval_episodes=2, eval_freq=16, deterministic=True)
    assert callback.deterministic is False  # a greedy Hazard World policy turns in place
    model = PCPO("CFPolicy", HazardWorldVecEnv("budgetary", 2, seed=0, text_source="synthetic"), n_steps=16,
                 batch_size=32, seed=0)
    model.learn(32, callback=callback)
    result = callback.last_evaluation
    assert callback.last_mean_reward == pytest.approx(result.mean_reward - max(0.0, result.cost_violation))
    assert study.trials[0].intermediate_values[1] == pytest.approx(callback.last_mean_reward)
    assert np.isfinite(callback.last_mean_reward)


def test_register_tuning_puts_rl_zoo_back():
    from rl_zoo3 import exp_manager, hyperparams_opt

    before = dict(hyperparams_opt.HYPERPARAMS_SAMPLER), exp_manager.TrialEvalCallback
    with register_tuning():
        assert hyperparams_opt.HYPERPARAMS_SAMPLER["pcpo"] is sample_params
        assert exp_manager.TrialEvalCallback is CostTrialEvalCallback
    assert (dict(hyperparams_opt.HYPERPARAMS_SAMPLER), exp_manager.TrialEvalCallback) == before


def test_a_tiny_study_through_the_launcher(tmp_path):
    cmd = [sys.executable, "-m", "sb3_polco.zoo", "train", "--algo", "pcpo_cf", "--env", "HazardWorld-Budgetary-v0",
           "-n", "100", "-optimize", "--n-trials", "1", "--n-jobs", "1", "--sampler", "random", "--pruner", "none",
           "--n-evaluations", "1", "--eval-episodes", "2", "-params", "n_envs:2", "batch_size:500", "--seed", "0",
           "-f", str(tmp_path / "logs"), "--no-optim-plots"]
    env = {**os.environ, "PYTHONPATH": os.getcwd(), "OMP_NUM_THREADS": "1", "POLCO_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("POLCO_DATA_DIR", None)
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Trial 0 finished with value" in proc.stdout + proc.stderr and "target_kl" in proc.stdout
