"""SB3's ``evaluate_policy`` with the episode costs: J_R and J_C of a model on any env that reports a cost."""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv

from sb3_polco.algos.common.costs import read_cost_limits, read_costs


class CostEvaluation(NamedTuple):
    """Per-episode results of :func:`evaluate_policy_with_costs` (arrays of one value per episode)."""

    rewards: np.ndarray
    lengths: np.ndarray
    costs: np.ndarray
    cost_limits: np.ndarray

    @property
    def mean_reward(self) -> float:
        """J_R"""
        return float(np.mean(self.rewards))

    @property
    def mean_cost(self) -> float:
        """J_C (OmniSafe ``Metrics/EpCost``)"""
        return float(np.mean(self.costs))

    @property
    def cost_violation(self) -> float:
        """Δ_C, the mean over episodes of episode cost − that episode's limit (PCPO keeps it <= 0)"""
        return float(np.mean(self.costs - self.cost_limits))

    @property
    def violation_rate(self) -> float:
        """The share of episodes whose cost exceeds their limit"""
        return float(np.mean(self.costs > self.cost_limits))


def evaluate_policy_with_costs(
    model,
    env: gym.Env | VecEnv,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    render: bool = False,
    warn: bool = True,
    cost_limit: float | None = None,
    cost_info_key: str = "cost",
    cost_limit_info_key: str = "cost_limit",
) -> CostEvaluation:
    """
    Run ``n_eval_episodes`` episodes as SB3's ``evaluate_policy`` does (the same episodes, split over the envs the
    same way) and also sum each episode's ``info[cost_info_key]``.

    :param model: the agent (anything with SB3's ``predict``)
    :param env: the environment (a gymnasium env is wrapped in a ``DummyVecEnv``)
    :param n_eval_episodes: number of episodes
    :param deterministic: greedy actions instead of samples
    :param render: render the env at each step
    :param warn: warn when the env is not wrapped in a ``Monitor``
    :param cost_limit: a fixed per-episode limit, or ``None`` to read it from ``info[cost_limit_info_key]``
    :param cost_info_key: info key of the per-step cost
    :param cost_limit_info_key: info key of the per-episode limit
    :return: rewards, lengths, costs and limits per episode
    """
    running: dict[int, float] = {}
    costs, limits = [], []

    def count(locals_: dict[str, Any], _globals: dict[str, Any]) -> None:
        i, info = locals_["i"], locals_["info"]
        running[i] = running.get(i, 0.0) + float(read_costs([info], cost_info_key)[0])
        if locals_["done"]:
            # evaluate_policy counts an episode at "done" (with a Monitor: only where it reports one)
            if not locals_["is_monitor_wrapped"] or "episode" in info:
                costs.append(running[i])
                limits.append(float(read_cost_limits([info], cost_limit, cost_limit_info_key)[0]))
            running[i] = 0.0

    rewards, lengths = evaluate_policy(model, env, n_eval_episodes=n_eval_episodes, deterministic=deterministic,
                                       render=render, return_episode_rewards=True, warn=warn, callback=count)
    return CostEvaluation(np.asarray(rewards, dtype=np.float64), np.asarray(lengths), np.asarray(costs),
                          np.asarray(limits))
