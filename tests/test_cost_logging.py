"""Cost metrics in TensorBoard: PCPO's own keys and tb_log_name, FPO, and CostLoggerCallback for SB3 baselines."""

import glob
import os

import numpy as np
import pytest
from sb3_contrib import TRPO
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_polco.algos import FPO, PCPO, CostLoggerCallback
from sb3_polco.algos.common.costs import EpisodeCostTracker
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv

SMALL = dict(n_steps=64, batch_size=64, seed=0, policy_kwargs=dict(net_arch=[16]))
ROLLOUT_KEYS = {"rollout/ep_cost_mean", "rollout/ep_cost_violation", "rollout/ep_rew_mean"}
PCPO_KEYS = {"train/cost_value_loss", "train/pcpo_nu", "train/pcpo_b", "train/kl", "train/step_accepted"}


def bandit_env(**env_kwargs):
    return make_vec_env(RiskyBanditEnv, n_envs=2, seed=0, env_kwargs=env_kwargs)


def scalars(log_dir, run_name):
    (run_dir,) = glob.glob(os.path.join(log_dir, f"{run_name}_*"))
    accumulator = EventAccumulator(run_dir)
    accumulator.Reload()
    tags = accumulator.Tags()["scalars"]
    return {tag: [event.value for event in accumulator.Scalars(tag)] for tag in tags}


def test_pcpo_tensorboard_event_file_has_cost_metrics(tmp_path):
    model = PCPO("MlpPolicy", bandit_env(), cost_limit=3.0, tensorboard_log=str(tmp_path), **SMALL)
    model.learn(3 * 128)
    values = scalars(tmp_path, "PCPO")  # PCPO's own tb_log_name
    assert set(values) >= ROLLOUT_KEYS | PCPO_KEYS
    assert len(values["train/pcpo_b"]) == 2  # SB3 dumps before train(): the last update is not written
    # ep_cost_violation is ep_cost − limit for a fixed limit.
    np.testing.assert_allclose(
        np.array(values["rollout/ep_cost_violation"]), np.array(values["rollout/ep_cost_mean"]) - 3.0, atol=1e-5
    )
    assert set(values["train/step_accepted"]) <= {0.0, 1.0}


def test_fpo_logs_rollout_cost_metrics(tmp_path):
    FPO("MlpPolicy", bandit_env(), cost_limit=3.0, tensorboard_log=str(tmp_path), **SMALL).learn(2 * 128)
    assert set(scalars(tmp_path, "FPO")) >= ROLLOUT_KEYS


@pytest.mark.parametrize("algo", [TRPO, PPO])
def test_cost_logger_callback_gives_baselines_the_same_metrics(tmp_path, algo):
    env = bandit_env(cost_limits=(2.0, 4.0))
    model = algo("MlpPolicy", env, tensorboard_log=str(tmp_path), **SMALL)
    callback = CostLoggerCallback()  # cost_limit=None: per-episode limit from info["cost_limit"]
    model.learn(2 * 128, callback=callback)
    values = scalars(tmp_path, algo.__name__)
    assert set(values) >= ROLLOUT_KEYS
    episodes = callback.tracker.episodes
    assert {ep.limit for ep in episodes} <= {2.0, 4.0}
    assert values["rollout/ep_cost_violation"][-1] == pytest.approx(np.mean([ep.cost - ep.limit for ep in episodes]))


def test_cost_logger_callback_missing_key():
    env = make_vec_env(RiskyBanditEnv, n_envs=1)
    with pytest.raises(KeyError, match="'unsafe'"):
        PPO("MlpPolicy", env, **SMALL).learn(64, callback=CostLoggerCallback(cost_limit=1.0, cost_info_key="unsafe"))


def test_episode_cost_tracker():
    tracker = EpisodeCostTracker(n_envs=2, window=2)
    limits = np.array([1.0, 2.0])
    tracker.update(np.array([1.0, 0.0]), limits, np.array([False, False]))
    assert tracker.constraint_value() == (pytest.approx(((1 - 1) + (0 - 2)) / 2), 1.0)  # partial episodes
    tracker.update(np.array([1.0, 3.0]), limits, np.array([True, False]))
    tracker.update(np.array([0.0, 1.0]), limits, np.array([False, True]))
    assert [tuple(ep) for ep in tracker.episodes] == [(2.0, 1.0, 2), (4.0, 2.0, 3)]
    assert tracker.constraint_value() == (pytest.approx(((2 - 1) + (4 - 2)) / 2), 2.5)
    tracker.start_rollout()
    tracker.update(np.array([5.0, 0.0]), limits, np.array([True, False]))  # env 0: 0 + 5 over two steps
    assert tracker.constraint_value() == (pytest.approx(5.0 - 1.0), 2.0)  # this rollout's episodes only
    assert len(tracker.episodes) == 2  # window

    logger = configure(None, [])
    tracker.record(logger)
    assert logger.name_to_value["rollout/ep_cost_mean"] == pytest.approx((4.0 + 5.0) / 2)
    assert logger.name_to_value["rollout/ep_cost_violation"] == pytest.approx((2.0 + 4.0) / 2)
