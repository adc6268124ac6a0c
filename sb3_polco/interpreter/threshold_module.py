"""Constraint threshold module: text encoder -> dense layers -> ĥ_C (paper §4.1, eq. 3)."""

from __future__ import annotations

import torch
from torch import nn

from sb3_polco.interpreter.text_encoder import make_text_encoder


class ThresholdModule(nn.Module):
    """Predict the cost budget h_C of a constraint text, trained with MSE (eq. 3).

    The last dense layer scores each budget 0..``max_budget`` and ĥ_C is the softmax-weighted mean of
    the budgets, so ĥ_C always lies in [0, max_budget]. On the crowd-sourced budgetary texts this gave
    a lower cross-validated MSE than a plain linear output (docs/INTERPRETER.md).

    :param vocab_size: number of dense token ids
    :param embed_dim: token embedding size
    :param hidden_dim: LSTM size
    :param mlp_dim: hidden size of the dense layers
    :param max_budget: largest budget (5 in Hazard World)
    :param text_encoder: "default" or "minilm" (:mod:`.text_encoder`)
    """

    def __init__(self, vocab_size: int, embed_dim: int, hidden_dim: int, mlp_dim: int, max_budget: int = 5,
                 text_encoder: str = "default") -> None:
        super().__init__()
        self.text = make_text_encoder(text_encoder, vocab_size, embed_dim, hidden_dim, "last")
        self.head = nn.Sequential(nn.Linear(hidden_dim, mlp_dim), nn.ReLU(), nn.Linear(mlp_dim, max_budget + 1))
        self.register_buffer("budgets", torch.arange(max_budget + 1, dtype=torch.float32), persistent=False)

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        """:param ids: (B, L) dense token ids
        :return: (B,) ĥ_C
        """
        return (self.head(self.text(ids)).softmax(dim=-1) * self.budgets).sum(dim=-1)
