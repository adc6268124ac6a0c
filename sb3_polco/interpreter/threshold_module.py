"""Constraint threshold module: text encoder -> dense layers -> ĥ_C (paper §4.1, eq. 3)."""

from __future__ import annotations

import torch
from torch import nn

from sb3_polco.interpreter.text_encoder import TextEncoder


class ThresholdModule(nn.Module):
    """Predict the cost budget h_C of a constraint text (a regression, trained with MSE).

    :param vocab_size: number of dense token ids
    :param embed_dim: token embedding size
    :param hidden_dim: LSTM size
    :param mlp_dim: hidden size of the dense layers
    """

    def __init__(self, vocab_size: int, embed_dim: int, hidden_dim: int, mlp_dim: int) -> None:
        super().__init__()
        self.text = TextEncoder(vocab_size, embed_dim, hidden_dim)
        self.head = nn.Sequential(nn.Linear(hidden_dim, mlp_dim), nn.ReLU(), nn.Linear(mlp_dim, 1))

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        """:param ids: (B, L) dense token ids
        :return: (B,) ĥ_C
        """
        return self.head(self.text(ids)).squeeze(-1)
