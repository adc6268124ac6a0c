"""The batch of one policy step and its two surrogates (reward and cost), evaluated in chunks of states."""

from collections.abc import Sequence
from typing import NamedTuple

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from sb3_polco.algos.common.buffers import CHUNK_SIZE, CostRolloutBufferSamples, index_observations

#: Passes of the policy step over the whole batch (gradients, line search) go in chunks of this many states; the
#: sums are the same (see CHUNK_SIZE).
POLICY_CHUNK_SIZE = CHUNK_SIZE


def every_kth(observations: th.Tensor | dict[str, th.Tensor], k: int) -> th.Tensor | dict[str, th.Tensor]:
    """Every k-th sample of a batch of (Dict) observations."""
    return observations if k <= 1 else index_observations(observations, slice(None, None, k))


def policy_chunks(n_samples: int, size: int = POLICY_CHUNK_SIZE) -> list[slice]:
    """Consecutive slices of at most ``size`` samples that cover ``n_samples``."""
    return [slice(start, min(start + size, n_samples)) for start in range(0, n_samples, size)]


def flat_gradient(grads: Sequence[th.Tensor | None], params: Sequence[nn.Parameter]) -> th.Tensor:
    """One flat vector of per-parameter gradients (zeros where a parameter got none)."""
    return th.cat([(th.zeros_like(p) if grad is None else grad).reshape(-1) for p, grad in zip(params, grads, strict=True)])


class Surrogates(NamedTuple):
    """The batch of one policy step and its surrogates, evaluated chunk by chunk.

    ``reward = mean(A · ratio)`` and ``cost = L̄ · mean(A_C · ratio)`` (L̄ the mean episode length, so the cost
    surrogate is per episode, like ``b``); :meth:`at` gives one chunk's share of both means.
    """

    data: CostRolloutBufferSamples
    actions: th.Tensor
    advantages: th.Tensor
    cost_advantages: th.Tensor
    episode_length: float
    chunks: list[slice]

    @property
    def n_samples(self) -> int:
        return len(self.actions)

    def at(self, policy: ActorCriticPolicy, chunk: slice, with_distribution: bool = False):
        distribution = policy.get_distribution(index_observations(self.data.observations, chunk))
        ratio = th.exp(distribution.log_prob(self.actions[chunk]) - self.data.old_log_prob[chunk])
        reward = (self.advantages[chunk] * ratio).sum() / self.n_samples
        cost = self.episode_length * (self.cost_advantages[chunk] * ratio).sum() / self.n_samples
        return (reward, cost, distribution) if with_distribution else (reward, cost)
