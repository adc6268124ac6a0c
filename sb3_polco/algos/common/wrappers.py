"""Wrappers for envs that report a cost: the Safety-Gymnasium 6-tuple adapter, and a ``Monitor`` that writes the episode
cost."""

from typing import Any, SupportsFloat

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor


class CostInfoWrapper(gym.Wrapper):
    """
    Turn a Safety-Gymnasium style ``step`` that returns ``(obs, reward, cost, terminated, truncated, info)`` into the
    standard gymnasium 5-tuple, with the cost moved to ``info[cost_info_key]`` where PCPO and
    :class:`~sb3_polco.algos.CostLoggerCallback` read it. A standard 5-tuple is passed through unchanged, provided
    its info already has the key.

    :param env: environment whose ``step`` returns 6 elements
    :param cost_info_key: info key to store the cost under
    """

    def __init__(self, env: gym.Env, cost_info_key: str = "cost"):
        super().__init__(env)
        self.cost_info_key = cost_info_key

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        result = self.env.step(action)
        if len(result) == 6:
            obs, reward, cost, terminated, truncated, info = result
            info = {**info, self.cost_info_key: float(cost)}
        elif len(result) == 5:
            obs, reward, terminated, truncated, info = result
            if self.cost_info_key not in info:
                raise KeyError(f"The wrapped env returned a 5-tuple without info[{self.cost_info_key!r}]")
        else:
            raise ValueError(f"Expected `step` to return 6 (or 5) elements, got {len(result)}")
        return obs, reward, terminated, truncated, info


class EpisodeCost(gym.Wrapper):
    """
    Add the running episode cost and the episode's limit to every step's info (``info["episode_cost"]``, the sum of
    ``info[cost_info_key]`` so far; ``info["episode_cost_limit"]``, ``info[cost_limit_info_key]`` or NaN when the
    env reports none), so that SB3's ``Monitor`` can write them: see :class:`CostMonitor`.

    :param env: environment reporting a per-step cost in its info
    :param cost_info_key: info key of the per-step cost
    :param cost_limit_info_key: info key of the episode's cost limit
    """

    def __init__(self, env: gym.Env, cost_info_key: str = "cost", cost_limit_info_key: str = "cost_limit"):
        super().__init__(env)
        self.cost_info_key = cost_info_key
        self.cost_limit_info_key = cost_limit_info_key
        self.episode_cost = 0.0

    def reset(self, **kwargs):
        self.episode_cost = 0.0
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.episode_cost += float(info[self.cost_info_key])
        limit = float(info.get(self.cost_limit_info_key, float("nan")))
        return obs, reward, terminated, truncated, {**info, "episode_cost": self.episode_cost,
                                                    "episode_cost_limit": limit}


class CostMonitor(Monitor):
    """
    SB3's ``Monitor`` whose ``monitor.csv`` gains the columns ``episode_cost`` and ``episode_cost_limit`` beside
    ``r``, ``l`` and ``t`` (rl-zoo's and SB3's readers keep working: extra columns are allowed).

    :param env: environment reporting ``info[cost_info_key]`` each step
    :param filename: as ``Monitor``'s
    :param cost_info_key: info key of the per-step cost
    :param cost_limit_info_key: info key of the episode's cost limit (NaN in the file when absent)
    :param kwargs: the other arguments of ``Monitor``; its ``info_keywords`` are written after the cost columns
    """

    def __init__(self, env: gym.Env, filename: str | None = None, cost_info_key: str = "cost",
                 cost_limit_info_key: str = "cost_limit", **kwargs):
        keywords = tuple(kwargs.pop("info_keywords", ()))
        super().__init__(EpisodeCost(env, cost_info_key, cost_limit_info_key), filename,
                         info_keywords=("episode_cost", "episode_cost_limit", *keywords), **kwargs)
