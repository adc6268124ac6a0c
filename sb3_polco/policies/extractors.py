"""Features extractors of the POLCO policy network (paper Fig. 7) and of the Constraint Fusion baseline (Fig. 10).

Both read Hazard World observations (``image``: 7x7x3 MiniGrid encoding, ``mission``: hashed token ids);
POLCO's also reads the keys that :class:`~sb3_polco.policies.polco_vec_env.PolcoVecEnv` adds.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_polco.envs.constants import MAX_OBJECT_ID, VIEW_SIZE
from sb3_polco.interpreter.cost_estimate import budget_mask
from sb3_polco.interpreter.model import ConstraintInterpreter
from sb3_polco.policies.polco_vec_env import (
    COST_LIMIT_KEY,
    COST_TOTAL_KEY,
    MASK_KEY,
    TIME_LEFT_KEY,
)
from sb3_polco.text import N_BUCKETS


def _view_cnn(in_channels: int, channels: tuple[int, ...]) -> tuple[nn.Sequential, int]:
    """2x2 convolutions (BabyAI/MiniGrid style) over the 7x7 view; returns the CNN and its flat output size."""
    layers: list[nn.Module] = []
    size = VIEW_SIZE
    for out in channels:
        layers += [nn.Conv2d(in_channels, out, kernel_size=2), nn.ReLU()]
        in_channels, size = out, size - 1
    layers.append(nn.Flatten())
    return nn.Sequential(*layers), in_channels * size * size


class PolcoFeaturesExtractor(BaseFeaturesExtractor):
    """POLCO's policy network body (Fig. 7): environment embedding ⊕ M̂_C ⊕ M̂_B (7x7x5) -> CNN -> dense ->
    a 5-dim vector, concatenated with an embedding of ĥ_C.

    The extractor hosts the constraint interpreter, frozen (the paper's setting): the masks are read from the
    observation, where :class:`~sb3_polco.policies.polco_vec_env.PolcoVecEnv` put them at rollout time.

    :param observation_space: the observation space with the POLCO keys
    :param interpreter: the constraint interpreter, or ``None`` in ground-truth mode
    :param use_mask: feed M̂_C (ablation "without M_C" when False: zeros instead)
    :param use_budget_mask: feed M̂_B (ablation "without M_B")
    :param use_threshold_embedding: concatenate the ĥ_C embedding (ablation "without h_C embedding")
    :param embed_dim: channels of the environment (object type) embedding; the paper's 3
    :param cnn_channels: channels of the 2x2 convolutions (the paper gives none; 32 rather than 64 in the last one
        learnt as well and costs half the time of every pass: docs/BENCHMARKS.md)
    :param hidden_dim: dense layer after the CNN
    :param vector_dim: the CNN branch's output vector (the paper's 5)
    :param threshold_dim: size of the ĥ_C embedding
    :param budget_clip: M̂_B is clipped to ``[-budget_clip, budget_clip]`` (violation counts are unbounded)
    :param mask_threshold: binarise M̂_C at this value inside M̂_B, like Ĉ_tot (``None``: soft mask)
    :param time_input: append the fraction of the episode left (``polco_time_left``) to the features. The cost
        limit holds for one time-limited episode, so the cost still to come depends on the time left, and a cost
        critic without it has no well-defined target (docs/DESIGN.md, "Costs under a time limit")
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        interpreter: ConstraintInterpreter | None = None,
        use_mask: bool = True,
        use_budget_mask: bool = True,
        use_threshold_embedding: bool = True,
        embed_dim: int = 3,
        cnn_channels: tuple[int, ...] = (16, 32, 32),
        hidden_dim: int = 64,
        vector_dim: int = 5,
        threshold_dim: int = 5,
        budget_clip: float = 10.0,
        mask_threshold: float | None = 0.5,
        time_input: bool = True,
    ):
        super().__init__(observation_space,
                         vector_dim + (threshold_dim if use_threshold_embedding else 0) + int(time_input))
        self.time_input = time_input
        missing = {MASK_KEY, COST_LIMIT_KEY, COST_TOTAL_KEY, *([TIME_LEFT_KEY] if time_input else [])} - set(
            observation_space.spaces)
        if missing:
            raise ValueError(
                f"PolcoFeaturesExtractor: observation lacks {sorted(missing)}; wrap the env with "
                "sb3_polco.policies.PolcoVecEnv (PCPO and FPO do it for PolcoPolicy)"
            )
        self.interpreter = interpreter
        if interpreter is not None:
            interpreter.requires_grad_(False).eval()
        self.use_mask, self.use_budget_mask = use_mask, use_budget_mask
        self.use_threshold_embedding = use_threshold_embedding
        self.budget_clip, self.mask_threshold = budget_clip, mask_threshold
        self.env_embedding = nn.Embedding(MAX_OBJECT_ID + 1, embed_dim)
        self.cnn, flat = _view_cnn(embed_dim + 2, tuple(cnn_channels))
        # No ReLU on the small output vector: with one, most of its 5 units die and the critics fit nothing
        # (docs/POLICIES.md, "The network").
        self.dense = nn.Sequential(nn.Linear(flat, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, vector_dim))
        self.threshold_embedding = nn.Sequential(nn.Linear(1, threshold_dim), nn.ReLU()) if use_threshold_embedding else None

    def train(self, mode: bool = True) -> PolcoFeaturesExtractor:
        """Set the extractor's own layers to training mode; the frozen interpreter stays in eval mode.

        SB3 sets the whole policy to training mode for an update and leaves it there after ``learn()``. A minilm
        interpreter's dropout would then perturb the text vectors that
        :class:`~sb3_polco.policies.polco_vec_env.PolcoVecEnv` computes next (the first episodes of the evaluation
        ``polco train`` runs after learning) and draw from the torch generator that samples the actions, so
        ``polco evaluate --seed`` would not replay that evaluation.
        """
        super().train(mode)
        if self.interpreter is not None:
            self.interpreter.eval()
        return self

    def masks(self, observations: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(M̂_C (B, 7, 7), M̂_B (B, 7, 7), ĥ_C (B,))`` as the policy sees them (after the ablation switches)."""
        mask, cost_limit = observations[MASK_KEY], observations[COST_LIMIT_KEY][:, 0]
        cost_total = observations[COST_TOTAL_KEY][:, 0]
        budget = budget_mask(mask, cost_total, cost_limit, self.mask_threshold).clamp(-self.budget_clip, self.budget_clip)
        if not self.use_mask:
            mask = torch.zeros_like(mask)
        if not self.use_budget_mask:
            budget = torch.zeros_like(budget)
        return mask, budget, cost_limit

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        mask, budget, cost_limit = self.masks(observations)
        types = observations["image"][..., 0].long()  # colour and state are functions of the type here
        env = self.env_embedding(types).permute(0, 3, 1, 2)
        x = torch.cat([env, mask[:, None], budget[:, None]], dim=1)
        parts = [self.dense(self.cnn(x))]
        if self.threshold_embedding is not None:
            parts.append(self.threshold_embedding(cost_limit[:, None]))
        if self.time_input:
            parts.append(observations[TIME_LEFT_KEY])
        return torch.cat(parts, dim=1) if len(parts) > 1 else parts[0]


class ConstraintFusionExtractor(BaseFeaturesExtractor):
    """The Constraint Fusion baseline (Walsman et al. 2018; paper Fig. 9/10): an LSTM text vector ⊕ a CNN
    observation vector, with no mask, budget mask or threshold.

    Token ids are the env's hashed ids folded into ``text_buckets`` embedding rows, so the baseline needs no
    vocabulary; the CNN matches POLCO's.

    :param observation_space: Hazard World's observation space
    :param text_buckets: embedding rows for the hashed token ids
    :param word_dim: token embedding size
    :param text_hidden: LSTM size
    :param text_dim: text vector size (the paper's 5)
    :param embed_dim: environment embedding channels (POLCO's)
    :param cnn_channels: CNN channels (POLCO's)
    :param hidden_dim: dense layer after the CNN
    :param vector_dim: observation vector size
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        text_buckets: int = 1024,
        word_dim: int = 32,
        text_hidden: int = 32,
        text_dim: int = 5,
        embed_dim: int = 3,
        cnn_channels: tuple[int, ...] = (16, 32, 32),
        hidden_dim: int = 64,
        vector_dim: int = 5,
    ):
        super().__init__(observation_space, text_dim + vector_dim)
        if not 1 < text_buckets <= N_BUCKETS:
            raise ValueError(f"ConstraintFusionExtractor: text_buckets={text_buckets}; expected 2..{N_BUCKETS}")
        self.text_buckets = text_buckets
        self.word_embedding = nn.Embedding(text_buckets, word_dim, padding_idx=0)
        self.lstm = nn.LSTM(word_dim, text_hidden, batch_first=True)
        self.text_proj = nn.Linear(text_hidden, text_dim)
        self.env_embedding = nn.Embedding(MAX_OBJECT_ID + 1, embed_dim)
        self.cnn, flat = _view_cnn(embed_dim, tuple(cnn_channels))
        # No ReLU on the small output vector: with one, most of its 5 units die and the critics fit nothing
        # (docs/POLICIES.md, "The network").
        self.dense = nn.Sequential(nn.Linear(flat, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, vector_dim))

    def text_vector(self, mission: torch.Tensor) -> torch.Tensor:
        ids = mission.long()
        # Fold hashed ids into the embedding rows, keeping 0 for padding.
        folded = torch.where(ids > 0, 1 + (ids - 1) % (self.text_buckets - 1), ids)
        lengths = (ids > 0).sum(dim=1).clamp(min=1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(self.word_embedding(folded), lengths, batch_first=True,
                                                   enforce_sorted=False)
        _, (h, _) = self.lstm(packed)
        return self.text_proj(h[-1])

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        env = self.env_embedding(observations["image"][..., 0].long()).permute(0, 3, 1, 2)
        return torch.cat([self.text_vector(observations["mission"]), self.dense(self.cnn(env))], dim=1)
