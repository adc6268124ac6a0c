"""Rollout buffers that also store per-step costs and compute cost returns and cost GAE.

The reward part is SB3's :class:`~stable_baselines3.common.buffers.RolloutBuffer` unchanged; the cost part runs the
same GAE recursion with its own discount ``cost_gamma`` (γ_C, paper: 1.0) and ``cost_gae_lambda`` (λ_C, paper: 0.9).
The algorithm applies the time-limit bootstrap to rewards before :meth:`add`, as SB3 does; costs get none (a
truncation ends the episode's cost, see ``CostTRPO._bootstrap_truncated``).
"""

from collections.abc import Generator
from typing import NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import DictRolloutBuffer, RolloutBuffer
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize

#: States per pass when the policy or the critic runs over a whole batch (the policy step's gradients and line
#: search, the values of a finished rollout): large enough to amortise the per-call cost, small enough for the
#: activations to stay in the CPU caches. A forward + backward pass over 10,000 states of the POLCO network took 1.5x
#: as long in one piece as in these chunks (benchmarks/bench_update.py).
CHUNK_SIZE = 2048


def index_observations(observations, index):
    """``observations[index]`` for an array/tensor or for each entry of a dict of them (Dict observation spaces)."""
    if isinstance(observations, dict):
        return {key: obs[index] for key, obs in observations.items()}
    return observations[index]


class CostRolloutBufferSamples(NamedTuple):
    """SB3's ``RolloutBufferSamples`` (same first six fields, so TRPO code can use it) plus the cost fields."""

    observations: th.Tensor | TensorDict
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    old_cost_values: th.Tensor
    cost_advantages: th.Tensor
    cost_returns: th.Tensor


def compute_gae(
    rewards: np.ndarray,
    values: np.ndarray,
    episode_starts: np.ndarray,
    last_values: np.ndarray,
    dones: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """
    Generalized Advantage Estimation (https://arxiv.org/abs/1506.02438) over a ``(n_steps, n_envs)`` rollout.

    The same recursion as SB3's ``RolloutBuffer.compute_returns_and_advantage``, as a pure function so that it can be
    reused for costs and checked against hand-computed values:
    ``δ_t = r_t + γ V(s_{t+1}) (1 − done_t) − V(s_t)``, ``A_t = δ_t + γ λ (1 − done_t) A_{t+1}``, returns ``A + V``.

    :param rewards: per-step signal (rewards or costs), shape ``(n_steps, n_envs)``; truncated steps must already
        contain the bootstrap ``γ V(terminal_obs)``
    :param values: critic estimates ``V(s_t)``, shape ``(n_steps, n_envs)``
    :param episode_starts: 1.0 where ``s_t`` is the first observation of an episode
    :param last_values: ``V(s_T)`` for the observation after the last step, shape ``(n_envs,)``
    :param dones: whether the last step ended an episode, shape ``(n_envs,)``
    :param gamma: discount factor
    :param gae_lambda: GAE λ (1.0: Monte-Carlo returns, 0.0: TD(0))
    :return: advantages and λ-returns, both of shape ``(n_steps, n_envs)``
    """
    n_steps = rewards.shape[0]
    advantages = np.zeros_like(rewards, dtype=np.float32)
    last_gae_lam = np.zeros_like(last_values, dtype=np.float32)
    for step in reversed(range(n_steps)):
        if step == n_steps - 1:
            next_non_terminal = 1.0 - dones.astype(np.float32)
            next_values = last_values
        else:
            next_non_terminal = 1.0 - episode_starts[step + 1]
            next_values = values[step + 1]
        delta = rewards[step] + gamma * next_values * next_non_terminal - values[step]
        last_gae_lam = delta + gamma * gae_lambda * next_non_terminal * last_gae_lam
        advantages[step] = last_gae_lam
    return advantages, advantages + values


class CostBufferMixin:
    """
    Adds costs to an SB3 rollout buffer. Mixed in front of ``RolloutBuffer`` or ``DictRolloutBuffer``.

    :param cost_gamma: discount factor for costs (γ_C)
    :param cost_gae_lambda: GAE λ for costs (λ_C)
    """

    # Arrays of shape (buffer_size, n_envs), flattened like the reward arrays in ``get``.
    _cost_tensor_names = ("costs", "cost_values", "cost_advantages", "cost_returns")

    # The parents' attributes this mixin relies on.
    buffer_size: int
    n_envs: int
    pos: int
    generator_ready: bool
    episode_starts: np.ndarray

    def __init__(self, *args, cost_gamma: float = 1.0, cost_gae_lambda: float = 0.9, **kwargs):
        self.cost_gamma = cost_gamma
        self.cost_gae_lambda = cost_gae_lambda
        super().__init__(*args, **kwargs)

    def reset(self) -> None:
        shape = (self.buffer_size, self.n_envs)
        self.costs = np.zeros(shape, dtype=np.float32)
        self.cost_values = np.zeros(shape, dtype=np.float32)
        self.cost_advantages = np.zeros(shape, dtype=np.float32)
        self.cost_returns = np.zeros(shape, dtype=np.float32)
        super().reset()  # type: ignore[misc]

    def add(self, *args, cost: np.ndarray, cost_value: th.Tensor, **kwargs) -> None:
        """
        Store one step. Positional and other keyword arguments are those of SB3's ``RolloutBuffer.add``.

        :param cost: per-env cost of this step
        :param cost_value: cost critic estimate ``V_C(s_t)``
        """
        # Written before the parent's ``add`` because it advances ``self.pos``.
        self.costs[self.pos] = np.asarray(cost, dtype=np.float32).reshape(self.n_envs)
        self.cost_values[self.pos] = cost_value.cpu().numpy().reshape(-1)  # copied into the array
        super().add(*args, **kwargs)  # type: ignore[misc]

    def compute_returns_and_advantage(
        self, last_values: th.Tensor, dones: np.ndarray, last_cost_values: th.Tensor | None = None
    ) -> None:
        """
        Reward GAE as SB3 does, then cost GAE with ``cost_gamma`` and ``cost_gae_lambda``.

        :param last_values: reward value of the observation after the last step
        :param dones: if the last step was a terminal step (one bool for each env)
        :param last_cost_values: cost value of the observation after the last step
        """
        if last_cost_values is None:
            raise ValueError("A cost rollout buffer needs `last_cost_values` to compute cost returns")
        super().compute_returns_and_advantage(last_values, dones)  # type: ignore[misc]
        self.cost_advantages, self.cost_returns = compute_gae(
            self.costs,
            self.cost_values,
            self.episode_starts,
            last_cost_values.clone().cpu().numpy().flatten(),
            dones,
            self.cost_gamma,
            self.cost_gae_lambda,
        )

    def get(self, batch_size: int | None = None) -> Generator[CostRolloutBufferSamples, None, None]:
        # The parent flattens its own arrays the first time it is iterated; flatten the cost arrays alongside.
        if not self.generator_ready:
            for name in self._cost_tensor_names:
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])  # type: ignore[attr-defined]
        yield from super().get(batch_size)  # type: ignore[misc]

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> CostRolloutBufferSamples:
        reward_samples = super()._get_samples(batch_inds, env)  # type: ignore[misc]
        to_torch = self.to_torch  # type: ignore[attr-defined]
        return CostRolloutBufferSamples(
            *reward_samples,
            old_cost_values=to_torch(self.cost_values[batch_inds].flatten()),
            cost_advantages=to_torch(self.cost_advantages[batch_inds].flatten()),
            cost_returns=to_torch(self.cost_returns[batch_inds].flatten()),
        )


class CostRolloutBuffer(CostBufferMixin, RolloutBuffer):
    """
    SB3's ``RolloutBuffer`` for Box/Discrete observations, with per-step costs, cost values, cost GAE and returns.

    :param buffer_size: number of steps per env
    :param observation_space: observation space
    :param action_space: action space
    :param device: PyTorch device
    :param gae_lambda: GAE λ for rewards
    :param gamma: discount factor for rewards
    :param n_envs: number of parallel environments
    :param cost_gamma: discount factor for costs (γ_C, paper: 1.0)
    :param cost_gae_lambda: GAE λ for costs (λ_C, paper: 0.9)
    """


class DictCostRolloutBuffer(CostBufferMixin, DictRolloutBuffer):
    """
    SB3's ``DictRolloutBuffer`` (Dict observations) with per-step costs, cost values, cost GAE and returns.

    :param buffer_size: number of steps per env
    :param observation_space: observation space (``spaces.Dict``)
    :param action_space: action space
    :param device: PyTorch device
    :param gae_lambda: GAE λ for rewards
    :param gamma: discount factor for rewards
    :param n_envs: number of parallel environments
    :param cost_gamma: discount factor for costs (γ_C, paper: 1.0)
    :param cost_gae_lambda: GAE λ for costs (λ_C, paper: 0.9)
    """
