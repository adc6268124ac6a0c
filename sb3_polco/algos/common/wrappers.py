"""Adapter for environments that return the cost as a separate element of ``step`` (Safety-Gymnasium style)."""

from typing import Any, SupportsFloat

import gymnasium as gym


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
