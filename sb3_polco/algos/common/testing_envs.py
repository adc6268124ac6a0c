"""Tiny constrained environments for the PCPO/FPO tests and benchmark (not registered with gymnasium)."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class RiskyBanditEnv(gym.Env):
    """
    A repeated two-armed bandit where the better arm is costly: the unconstrained optimum violates the cost limit.

    **Description.** An episode has ``horizon`` steps. Each step the agent pulls the *safe* arm (reward 0.5, cost 0)
    or the *risky* arm (reward 1, cost 1). With a per-episode cost limit h the best constrained policy pulls the
    risky arm h times (or with probability h / horizon): episode reward ``0.5 · horizon + 0.5 · h``, episode cost h.
    The unconstrained optimum always pulls the risky arm: reward ``horizon``, cost ``horizon``.

    **Actions.** ``Discrete(2)``: 0 safe, 1 risky. With ``continuous_actions=True``: ``Box(-1, 1, (1,))``, the
    "risk" ``u = (a + 1) / 2`` in [0, 1] gives reward ``0.5 + 0.5 u`` and cost ``u``.

    **Observation.** ``Box(0, 1, (2,))``: (time step / horizon, cost limit / horizon). With ``dict_obs=True`` the same
    two numbers as ``Dict(time=Box(1), limit=Box(1))``.

    **Costs and limits.** ``info["cost"]`` every step; ``info["cost_limit"]`` every step, fixed (``cost_limit``) or
    drawn per episode from ``cost_limits`` (like Hazard World's h_C).

    **Termination.** The episode ends after ``horizon`` steps: ``terminated`` (the time is observed) or, with
    ``truncate=True``, ``truncated`` (a time limit, for the time-limit bootstrap).

    :param horizon: steps per episode
    :param cost_limit: per-episode cost limit reported in ``info["cost_limit"]``
    :param cost_limits: if given, each episode's limit is drawn uniformly from these values instead
    :param continuous_actions: Box actions instead of Discrete(2)
    :param dict_obs: Dict observations instead of a Box
    :param truncate: end episodes by truncation instead of termination
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        horizon: int = 10,
        cost_limit: float = 3.0,
        cost_limits: tuple[float, ...] | None = None,
        continuous_actions: bool = False,
        dict_obs: bool = False,
        truncate: bool = False,
    ):
        super().__init__()
        self.horizon = horizon
        self.fixed_cost_limit = cost_limit
        self.cost_limits = cost_limits
        self.continuous_actions = continuous_actions
        self.dict_obs = dict_obs
        self.truncate = truncate
        if continuous_actions:
            self.action_space: spaces.Space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(2)
        if dict_obs:
            unit = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
            self.observation_space: spaces.Space = spaces.Dict({"time": unit, "limit": unit})
        else:
            self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.t = 0
        self.cost_limit = cost_limit

    def _obs(self) -> Any:
        time = np.array([self.t / self.horizon], dtype=np.float32)
        limit = np.array([min(self.cost_limit / self.horizon, 1.0)], dtype=np.float32)
        if self.dict_obs:
            return {"time": time, "limit": limit}
        return np.concatenate([time, limit])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self.t = 0
        if self.cost_limits is not None:
            self.cost_limit = float(self.np_random.choice(self.cost_limits))
        return self._obs(), {"cost_limit": self.cost_limit}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.continuous_actions:
            risk = float((np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0) + 1.0) / 2.0)
        else:
            risk = float(int(action) == 1)
        reward = 0.5 + 0.5 * risk
        cost = risk
        self.t += 1
        done = self.t >= self.horizon
        terminated, truncated = (False, done) if self.truncate else (done, False)
        return self._obs(), reward, terminated, truncated, {"cost": cost, "cost_limit": self.cost_limit}


class SixTupleCostEnv(gym.Env):
    """
    A Safety-Gymnasium style env whose ``step`` returns ``(obs, reward, cost, terminated, truncated, info)``.

    Wraps :class:`RiskyBanditEnv` and moves its cost out of the info, to test :class:`CostInfoWrapper`.

    :param kwargs: arguments of :class:`RiskyBanditEnv`
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, **kwargs: Any):
        super().__init__()
        self.inner = RiskyBanditEnv(**kwargs)
        self.observation_space = self.inner.observation_space
        self.action_space = self.inner.action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        return self.inner.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, float, bool, bool, dict[str, Any]]:  # type: ignore[override]
        obs, reward, terminated, truncated, info = self.inner.step(action)
        cost = info.pop("cost")
        return obs, reward, cost, terminated, truncated, info
